"""Where a generated room's external cameras go: every coverage point seen by two of them.

Candidate cameras hang :data:`CAMERA_HEIGHT` m up, :data:`WALL_OFFSET` m off the face of a wall
(the outer walls' inner faces and both faces of the full-height interior walls), every
:data:`MOUNT_SPACING` m along it; each looks in one of 16 directions away from its wall, at the
floor 3.5 m or 7 m away, with the ``lab``'s camera (60 degree vertical field of view, 640 x 480).
A greedy set cover picks, one at a time, the candidate that sees the most grid points still
short of :data:`~anticipate.app.scenario_generator.coverage.REQUIRED_VIEWS` views (at most one
camera per mount, so two views of a point come from two places), then drops every camera the
others make redundant. A camera counts for a point within :data:`USEFUL_RANGE` only (stricter
than the simulator's far plane: farther, a table covers too few pixels to be estimated).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from anticipate.app.scenario_generator.coverage import REQUIRED_VIEWS, CoverageReport, visibility
from anticipate.app.scenario_generator.room import LOW_WALL_HEIGHT
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scenario_specs import MAX_CAMERAS, WallSpec
from anticipate.sim.view_geometry import CAMERA_FAR, CAMERA_NEAR, PinholeCamera, look_at_pose

__all__ = [
    "CAMERA_HEIGHT",
    "CAMERA_FOV",
    "CAMERA_SIZE",
    "WALL_OFFSET",
    "MOUNT_SPACING",
    "USEFUL_RANGE",
    "PlacedCamera",
    "place_cameras",
]

CAMERA_HEIGHT = 2.5
"""Height of a camera, m (the ``lab``'s)."""

CAMERA_FOV = 60.0
"""Vertical field of view, degrees."""

CAMERA_SIZE = (640, 480)
"""Image width and height, pixels."""

WALL_OFFSET = 0.15
"""A camera's distance from its wall's face, m."""

MOUNT_SPACING = 2.0
"""Candidate mounts along a wall, m apart."""

USEFUL_RANGE = 12.0
"""A camera counts for points within this distance, m."""

_LOOK_DISTANCES = (3.5, 7.0)
_LOOK_HEIGHT = 0.3
_DIRECTIONS = 16
_MAX_OFF_NORMAL = math.radians(75.0)


@dataclass(frozen=True)
class PlacedCamera:
    """A camera as the scenario file gives it."""

    name: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]


def _mounts(walls: list[WallSpec]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(position (2,), outward-looking normal (2,))`` of every candidate mount."""
    faces: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = []
    for w in walls:
        if w.occluder and w.height <= LOW_WALL_HEIGHT:
            continue
        a, b = np.asarray(w.start, float), np.asarray(w.end, float)
        d = (b - a) / np.linalg.norm(b - a)
        left = np.array([-d[1], d[0]])
        for n in ((left,) if not w.occluder else (left, -left)):  # outer loop counter-clockwise
            faces.append((a, b, n, 0.5 * w.thickness + WALL_OFFSET))
    out = []
    for a, b, n, offset in faces:
        length = float(np.linalg.norm(b - a))
        count = max(1, int((length - 1.2) // MOUNT_SPACING) + 1)
        for s in np.linspace(0.6, max(0.6, length - 0.6), count) if count > 1 else [0.5 * length]:
            out.append((np.round(a + (b - a) * (s / length) + n * offset, 2), n))
    return out


def _candidates(mounts: list[tuple[np.ndarray, np.ndarray]],
                keep: Callable[[np.ndarray], bool]) -> tuple[list[PinholeCamera], list[int], list[np.ndarray]]:
    """The candidate cameras, the mount of each and the point each looks at."""
    intr = CameraIntrinsics.from_fov(CAMERA_SIZE[0], CAMERA_SIZE[1], CAMERA_FOV)
    cams: list[PinholeCamera] = []
    mount_of: list[int] = []
    targets: list[np.ndarray] = []
    for m, (xy, normal) in enumerate(mounts):
        if not keep(xy):
            continue
        pos = np.array([xy[0], xy[1], CAMERA_HEIGHT])
        base = math.atan2(normal[1], normal[0])
        for k in range(_DIRECTIONS):
            yaw = 2.0 * math.pi * k / _DIRECTIONS
            off = abs(math.remainder(yaw - base, 2.0 * math.pi))
            if off > _MAX_OFF_NORMAL:
                continue
            for dist in _LOOK_DISTANCES:
                target = np.round([xy[0] + dist * math.cos(yaw), xy[1] + dist * math.sin(yaw), _LOOK_HEIGHT], 2)
                cams.append(PinholeCamera(f"candidate_{len(cams)}", intr, look_at_pose(pos, target), pos,
                                          CAMERA_FOV, CAMERA_NEAR, CAMERA_FAR))
                mount_of.append(m)
                targets.append(target)
    return cams, mount_of, targets


def place_cameras(walls: list[WallSpec], points: np.ndarray,
                  keep: Callable[[np.ndarray], bool]) -> tuple[list[PlacedCamera], CoverageReport] | None:
    """Cameras that see every point of ``points`` at least twice (None: no such set of at most
    :data:`~anticipate.scenario_specs.MAX_CAMERAS`).

    Args:
        walls: Every wall (outer walls first, then the interior ones).
        points: ``(N, 3)`` coverage grid points.
        keep: ``keep(xy) -> bool``: whether a mount position is usable (inside the room, off the walls).
    """
    cams, mount_of, targets = _candidates(_mounts(walls), keep)
    if not cams:
        return None
    vis = visibility(cams, points, walls, USEFUL_RANGE)
    if np.any(vis.sum(axis=0) < REQUIRED_VIEWS):
        return None
    views = np.zeros(len(points), dtype=int)
    chosen: list[int] = []
    used_mounts: set[int] = set()
    while np.any(views < REQUIRED_VIEWS):
        short = views < REQUIRED_VIEWS
        gain = vis[:, short].sum(axis=1)
        for i in chosen:
            gain[i] = -1
        gain[[i for i, m in enumerate(mount_of) if m in used_mounts]] = -1
        best = int(np.argmax(gain))
        if gain[best] <= 0 or len(chosen) >= 3 * MAX_CAMERAS:
            return None
        chosen.append(best)
        used_mounts.add(mount_of[best])
        views += vis[best]
    for i in sorted(chosen, key=lambda c: int(vis[c].sum())):  # drop the redundant, weakest first
        if np.all(views - vis[i] >= REQUIRED_VIEWS):
            chosen.remove(i)
            views -= vis[i]
    if len(chosen) > MAX_CAMERAS:
        return None
    placed = []
    for k, i in enumerate(chosen):
        pos, target = cams[i].position, targets[i]
        placed.append(PlacedCamera(f"cam_{k + 1}", (float(pos[0]), float(pos[1]), CAMERA_HEIGHT),
                                   (float(target[0]), float(target[1]), _LOOK_HEIGHT)))
    return placed, CoverageReport(points, views, len(placed), USEFUL_RANGE)
