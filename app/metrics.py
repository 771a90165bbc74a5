"""The experiments' metrics, computed from simulator ground truth (never fed back to the robot).

- Clearance: minimum over a run of (distance from the robot's centre to the nearest
  ground-projected keypoint of any person) - robot radius; a collision is clearance <= 0.
- Placement: translation error of the object (and of the robot, as the paper) to its goal, yaw
  error in degrees with the object's yaw symmetry (tables: 180 degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from anticipate.geometry import yaw_error_symmetric

__all__ = ["ClearanceMonitor", "PathMonitor", "placement_error", "summarise"]


@dataclass
class ClearanceMonitor:
    """Tracks the minimum robot-person clearance over a run.

    Args:
        robot_radius: Footprint radius subtracted from the centre distance, m.
    """

    robot_radius: float
    min_clearance: float = math.inf
    collisions: int = 0
    samples: int = 0
    _in_collision: bool = False

    def update(self, robot_xy, keypoints_per_person) -> float:
        """Adds one sample; ``keypoints_per_person`` is a list of ``(K, 3)`` arrays in map.

        Returns this sample's clearance (inf with nobody around). A collision is counted once per
        contiguous stretch of samples with clearance <= 0.
        """
        robot_xy = np.asarray(robot_xy, dtype=float)[:2]
        best = math.inf
        for kp in keypoints_per_person:
            kp = np.asarray(kp, dtype=float)
            ok = np.all(np.isfinite(kp[:, :2]), axis=1)
            if not ok.any():
                continue
            d = np.linalg.norm(kp[ok, :2] - robot_xy, axis=1).min()
            best = min(best, float(d))
        clearance = best - self.robot_radius
        self.samples += 1
        self.min_clearance = min(self.min_clearance, clearance)
        colliding = clearance <= 0.0
        if colliding and not self._in_collision:
            self.collisions += 1
        self._in_collision = colliding
        return clearance


@dataclass
class PathMonitor:
    """Path length and duration of a robot trajectory."""

    length: float = 0.0
    points: list = field(default_factory=list)

    def update(self, pose) -> None:
        p = np.asarray(pose, dtype=float)[:3].copy()
        if self.points:
            self.length += float(np.linalg.norm(p[:2] - self.points[-1][:2]))
        self.points.append(p)


def placement_error(actual_pose, goal_pose, symmetry: int = 1) -> tuple[float, float]:
    """``(translation error m, yaw error deg)`` between an achieved and a goal pose."""
    a = np.asarray(actual_pose, dtype=float)
    g = np.asarray(goal_pose, dtype=float)
    trans = float(np.linalg.norm(a[:2] - g[:2]))
    yaw = math.degrees(yaw_error_symmetric(a[2], g[2], symmetry))
    return trans, yaw


def summarise(values) -> dict[str, float]:
    """mean, sd, median, p95, min, max of a list of numbers (NaN-free); empty -> NaNs."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        nan = float("nan")
        return {"mean": nan, "sd": nan, "median": nan, "p95": nan, "min": nan, "max": nan, "n": 0}
    return {
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "min": float(v.min()),
        "max": float(v.max()),
        "n": int(v.size),
    }
