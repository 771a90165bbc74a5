"""Pure kinematic simulation helpers for the navigation tests (no physics engine)."""

from __future__ import annotations

import math

import numpy as np

from anticipate.robot.interface import LaserScan
from anticipate.scene import NUM_KEYPOINTS, Person, StaticMap


def empty_room(width: float = 15.0, height: float = 10.0, res: float = 0.05) -> StaticMap:
    """A rectangular room with one-cell walls and its corner at the origin."""
    occ = np.zeros((int(round(height / res)), int(round(width / res))), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return StaticMap(occ, res, (0.0, 0.0))


def standing_person(x: float, y: float, track_id: int = 1, stamp: float = 0.0,
                    velocity=(0.0, 0.0, 0.0)) -> Person:
    """A person of 17 keypoints within about 0.15 m of (x, y)."""
    kp = np.zeros((NUM_KEYPOINTS, 3))
    kp[:, 0] = x + np.linspace(-0.1, 0.1, NUM_KEYPOINTS)
    kp[:, 1] = y + 0.15 * np.sin(np.linspace(0.0, 2.0 * np.pi, NUM_KEYPOINTS))
    kp[:, 2] = np.linspace(0.1, 1.7, NUM_KEYPOINTS)
    return Person(track_id, kp, np.asarray(velocity, dtype=float), stamp)


def integrate(pose: np.ndarray, cmd, dt: float) -> np.ndarray:
    """Pose after applying the body twist ``cmd`` for ``dt`` (small-step Euler)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    vx, vy, w = cmd
    return pose + dt * np.array([c * vx - s * vy, s * vx + c * vy, w])


def circle_scan(pose: np.ndarray, centres: list[tuple[float, float]], radius: float,
                stamp: float, beams: int = 220, fov: float = math.radians(220.0),
                range_max: float = 10.0) -> LaserScan:
    """A scan in ``base_link`` of circular obstacles (exact ray-circle intersection)."""
    origin = (0.2, 0.0, 0.1)
    angle_min = -0.5 * fov
    inc = fov / (beams - 1)
    ang = angle_min + inc * np.arange(beams)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    ox = pose[0] + c * origin[0] - s * origin[1]
    oy = pose[1] + s * origin[0] + c * origin[1]
    dirs = np.stack([np.cos(ang + pose[2]), np.sin(ang + pose[2])], axis=1)
    ranges = np.full(beams, np.inf)
    for cx, cy in centres:
        m = np.array([ox - cx, oy - cy])
        b = dirs @ m
        disc = b ** 2 - (m @ m - radius ** 2)
        t = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
        hit = np.isfinite(t) & (t > 0)
        ranges = np.where(hit, np.minimum(ranges, np.where(hit, t, np.inf)), ranges)
    ranges[ranges >= range_max] = np.inf
    return LaserScan(ranges, angle_min, inc, 0.05, range_max, stamp, origin)
