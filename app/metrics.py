"""The experiments' metrics, computed from simulator ground truth (never fed back to the robot).

- Clearance: minimum over a run of (distance from the robot's centre to the nearest
  ground-projected keypoint of any person) - robot radius; a collision is clearance <= 0.
- Placement: translation error of the object (and of the robot, as the paper) to its goal, yaw
  error in degrees with the object's yaw symmetry (tables: 180 degrees).
- Furniture pushed by people (:class:`PeopleFurnitureMonitor`): the largest displacement of a
  piece of furniture that no gripper held while a person touched it, and the deepest penetration
  of a person's body into furniture (PyBullet's contact distance).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.geometry import rectangle_corners, wrap_angle, yaw_error_symmetric

__all__ = ["ClearanceMonitor", "PathMonitor", "PeopleFurnitureMonitor", "placement_error", "summarise"]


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


@dataclass
class PeopleFurnitureMonitor:
    """Furniture displaced by people and the deepest person-furniture penetration (ground truth).

    A piece of furniture counts as pushed by people while no gripper holds it (the robot's,
    ``held``, or a person's) and a person's body touches it, and for ``tail`` seconds after the
    last touch (a pushed table slides on). Its displacement is the largest distance a corner of
    its footprint moved from where it stood before the touch began (a table's yaw taken with its
    180 degree symmetry). :meth:`attach` samples it ``rate`` times a simulated second (the
    contacts of the physics step before each sample).

    Args:
        world: The :class:`~anticipate.sim.world.SimWorld`.
        held: ``held(object_id) -> bool``: the robot's grippers hold it (None: never).
        tail: Time after the last touch that a displacement still counts, s.
        rate: Samples per simulated second of :meth:`attach`, Hz.

    Attributes:
        displaced_m: Largest displacement so far, m.
        displaced_object: The object it was measured on (None while nothing was pushed).
        penetration_m: Deepest penetration of a person's body into furniture so far (>= 0), m.
        touches: Touches counted (a person's first contact with a piece it was not touching).
    """

    world: Any
    held: Callable[[str], bool] | None = None
    tail: float = 1.0
    rate: float = 30.0
    displaced_m: float = 0.0
    displaced_object: str | None = None
    penetration_m: float = 0.0
    touches: int = 0
    _rest: dict = field(default_factory=dict)       # object -> pose while nobody pushes it
    _since: dict = field(default_factory=dict)      # object -> (pose before the touch, last touch)
    _touching: set = field(default_factory=set)     # (person, object) pairs in contact

    def attach(self) -> PeopleFurnitureMonitor:
        """Samples at :attr:`rate` as a world step hook; returns itself."""
        self.world.add_step_hook(lambda dt: self.update(), rate=self.rate)
        return self

    def update(self) -> None:
        """One sample: the contacts of the last physics step and the furniture's poses."""
        import pybullet as p  # heavy, and only in-process runs (with a world) need it

        world = self.world
        by_body = {body: oid for oid, body in world.object_bodies.items()}
        gripped = {person.gripped_body for person in world.people.values()}
        now = float(world.time)
        touched, pairs = set(), set()
        for pid, person in world.people.items():
            for c in p.getContactPoints(bodyA=person.body_id, physicsClientId=world.client):
                oid = by_body.get(c[2])
                if oid is None:
                    continue
                touched.add(oid)
                pairs.add((pid, oid))
                self.penetration_m = max(self.penetration_m, -float(c[8]))
        self.touches += len(pairs - self._touching)
        self._touching = pairs
        for oid, body in world.object_bodies.items():
            pose = np.asarray(world.object_pose(oid), dtype=float)
            if body in gripped or (self.held is not None and self.held(oid)):
                self._since.pop(oid, None)
                self._rest[oid] = pose
                continue
            if oid in touched:
                before = self._since.get(oid, (self._rest.get(oid, pose), now))[0]
                self._since[oid] = (before, now)
            episode = self._since.get(oid)
            if episode is None:
                self._rest[oid] = pose
                continue
            moved = self._corner_displacement(oid, episode[0], pose)
            if moved > self.displaced_m:
                self.displaced_m, self.displaced_object = moved, oid
            if now - episode[1] > self.tail:
                del self._since[oid]
                self._rest[oid] = pose

    def _corner_displacement(self, oid: str, before: np.ndarray, now: np.ndarray) -> float:
        spec = self.world.object_specs[oid]
        turn = float(wrap_angle(now[2] - before[2]))
        if spec.cls == "table":  # theta and theta + pi are the same table
            turn = float(wrap_angle(2.0 * turn)) / 2.0
        moved = np.array([now[0], now[1], before[2] + turn])
        a = rectangle_corners(before, spec.size[0], spec.size[1])
        b = rectangle_corners(moved, spec.size[0], spec.size[1])
        return float(np.linalg.norm(b - a, axis=1).max())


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
