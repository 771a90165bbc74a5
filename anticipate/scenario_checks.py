"""Geometric checks of a scenario: things that are well-formed but impossible.

Furniture, slots, the robot (start and goal), people (starts and waypoints) and cameras are
checked against the walls and occluders, furniture against furniture, and bodies at the start
against each other; a slot's class needs its pickup area. :func:`check_scenario` raises
:class:`~anticipate.validation.Invalid` with the dotted key of the first problem, which the
scenario loader turns into its one-line error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.furniture import FURNITURE_SIZE
from anticipate.geometry import rectangle_corners
from anticipate.scenario_specs import PERSON_RADIUS, Scenario, WallSpec
from anticipate.validation import Invalid

__all__ = ["OVERLAP_TOLERANCE", "PICKUP_AREA", "check_scenario", "rectangles_overlap", "point_in_convex",
           "convex_distance"]

OVERLAP_TOLERANCE = 0.005
"""Two pieces of furniture may stand this close without counting as overlapping, m."""

PICKUP_AREA: dict[str, str] = {"table": "table_pickup", "chair": "chair_pickup"}
"""The area a slot of each class is filled from."""

_WallBox = tuple[int, WallSpec, np.ndarray]


def check_scenario(s: Scenario) -> None:
    """Raises :class:`Invalid` (``key``: the dotted key from the file's top) at the first problem."""
    wall_boxes = [(i, w, w.corners()) for i, w in enumerate(s.walls)]
    for i, f in enumerate(s.furniture):
        _clear_of_walls(f.corners(), f"furniture[{i}].pose", f"{f.cls} {f.object_id!r}", wall_boxes)
    for i, a in enumerate(s.furniture):
        for j in range(i + 1, len(s.furniture)):
            b = s.furniture[j]
            if rectangles_overlap(a.corners(), b.corners(), OVERLAP_TOLERANCE):
                raise Invalid(f"furniture[{j}].pose",
                              f"{b.cls} {b.object_id!r} overlaps {a.cls} {a.object_id!r} (furniture[{i}])")
    for i, slot in enumerate(s.slots):
        size = FURNITURE_SIZE[slot.cls]
        corners = rectangle_corners(slot.pose, size[0], size[1])
        _clear_of_walls(corners, f"slots[{i}].pose", f"slot {slot.slot_id!r}", wall_boxes)
        area = PICKUP_AREA[slot.cls]
        if area not in s.area_polygons:
            raise Invalid(f"slots[{i}].class", f"a {slot.cls} slot needs a pickup area: add areas.{area}")
    robot = s.robot
    _circle_clear(robot.start[:2], robot.radius, "robot.start", "the robot", wall_boxes)
    if robot.goal is not None:
        _circle_clear(robot.goal[:2], robot.radius, "robot.goal", "the robot goal", wall_boxes)
    furniture_boxes = [(f, f.corners()) for f in s.furniture]
    for f, corners in furniture_boxes:
        if convex_distance(np.asarray(robot.start[:2]), corners) < robot.radius:
            raise Invalid("robot.start", f"the robot overlaps {f.cls} {f.object_id!r}")
    for i, p in enumerate(s.people):
        _circle_clear(p.start[:2], PERSON_RADIUS, f"people[{i}].start", f"person {p.person_id!r}", wall_boxes)
        for f, corners in furniture_boxes:
            if convex_distance(np.asarray(p.start[:2]), corners) < PERSON_RADIUS:
                raise Invalid(f"people[{i}].start", f"person {p.person_id!r} overlaps {f.cls} {f.object_id!r}")
        if math.dist(p.start[:2], robot.start[:2]) < PERSON_RADIUS + robot.radius:
            raise Invalid(f"people[{i}].start", f"person {p.person_id!r} overlaps the robot's start")
        for j in range(i):
            q = s.people[j]
            if math.dist(p.start[:2], q.start[:2]) < 2 * PERSON_RADIUS:
                raise Invalid(f"people[{i}].start", f"person {p.person_id!r} overlaps person {q.person_id!r}")
        for k, wp in enumerate(p.waypoints):
            _circle_clear(wp.xy, PERSON_RADIUS * 0.5, f"people[{i}].waypoints[{k}].xy",
                          f"waypoint of person {p.person_id!r}", wall_boxes)
    for i, c in enumerate(s.cameras):
        for _, w, corners in wall_boxes:
            if c.position[2] < w.height and point_in_convex(c.position[:2], corners):
                raise Invalid(f"cameras[{i}].position", f"camera {c.name!r} is inside a wall")
    unreachable = s.generator.unreachable if s.generator is not None else None
    if unreachable is not None:
        known = {slot.slot_id for slot in s.slots}
        for k, slot_id in enumerate(unreachable.slots):
            if slot_id not in known:
                raise Invalid(f"generator.unreachable.slots[{k}]", f"no slot {slot_id!r}")


def _clear_of_walls(corners: np.ndarray, key: str, what: str, wall_boxes: Sequence[_WallBox]) -> None:
    for i, w, wc in wall_boxes:
        if rectangles_overlap(corners, wc, 0.0):
            raise Invalid(key, f"{what} overlaps {_wall_name(w, i)}")


def _circle_clear(xy: Sequence[float], radius: float, key: str, what: str,
                  wall_boxes: Sequence[_WallBox]) -> None:
    for i, w, wc in wall_boxes:
        if convex_distance(np.asarray(xy, dtype=float), wc) < radius:
            raise Invalid(key, f"{what} at ({xy[0]:g}, {xy[1]:g}) is in or within {radius:g} m of "
                               f"{_wall_name(w, i)}")


def _wall_name(w: WallSpec, index: int) -> str:
    kind = "occluder" if w.occluder else "wall"
    return (f"{kind} [[{w.start[0]:g}, {w.start[1]:g}], [{w.end[0]:g}, {w.end[1]:g}]]")


def rectangles_overlap(a: np.ndarray, b: np.ndarray, tolerance: float) -> bool:
    """Separating-axis test of two convex polygons ``(N, 2)`` (rectangles: furniture, walls,
    areas); ``tolerance`` m of overlap is allowed."""
    for poly in (a, b):
        for k in range(len(poly)):
            edge = poly[(k + 1) % len(poly)] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            n = np.linalg.norm(axis)
            if n < 1e-12:
                continue
            axis /= n
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() + tolerance or pb.max() <= pa.min() + tolerance:
                return False
    return True


def point_in_convex(p: ArrayLike, poly: np.ndarray) -> bool:
    """Whether ``p`` lies in (or on) the convex polygon ``poly`` ``(N, 2)``."""
    p = np.asarray(p, dtype=float)
    sign = 0.0
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        if cross != 0.0:
            if sign == 0.0:
                sign = np.sign(cross)
            elif np.sign(cross) != sign:
                return False
    return True


def convex_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from point ``p`` to the convex polygon ``poly`` ``(N, 2)`` (0 inside), m."""
    if point_in_convex(p, poly):
        return 0.0
    best = math.inf
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best
