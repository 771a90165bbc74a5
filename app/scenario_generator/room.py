"""The room of a generated scenario: its outline, outer walls and interior walls.

A room is a rectangle or an L (a rectangle less one corner), each side of its bounding rectangle
drawn from ``--size``, with its corner at the origin. Its outer walls run along the outline (the
walls' centre lines, counter-clockwise, each wall's end the next one's start: a closed loop).
Interior walls are the occluders (stubs from a wall or free-standing, each leaving
:data:`PASSAGE` m of floor to every other wall so that a carried table passes), and, for
``--unreachable``, the walls that cut a slot off (:func:`enclose`) or the partition with a gap
narrower than the robot (:func:`add_partition`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from anticipate.app.scenario_generator.shapes import XY, Box, any_overlap, distance_to_boxes, inside_polygon
from anticipate.geometry import point_in_polygon
from anticipate.scenario_specs import DEFAULT_WALL_HEIGHT, DEFAULT_WALL_THICKNESS, WallSpec

__all__ = [
    "PASSAGE",
    "LOW_WALL_HEIGHT",
    "LOW_WALL_THICKNESS",
    "InteriorWall",
    "Partition",
    "Room",
    "make_room",
    "add_occluders",
    "add_partition",
    "enclose",
]

PASSAGE = 3.2
"""Floor an occluder leaves to every other wall, m: a table carried across its way (the robot and
the person at its ends, about 2.9 m) passes."""

LOW_WALL_HEIGHT = 0.6
"""Height of the walls that cut a slot off: they block the robot, not the cameras (lower than
the coverage grid), m."""

LOW_WALL_THICKNESS = 0.1
"""Thickness of those walls, m."""

_ROUND = 0.1
"""Room dimensions are multiples of this, m."""


@dataclass(frozen=True)
class InteriorWall:
    """A wall inside the room (``room.occluders`` of the file)."""

    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float = DEFAULT_WALL_THICKNESS
    height: float = DEFAULT_WALL_HEIGHT

    def spec(self) -> WallSpec:
        return WallSpec(self.start, self.end, self.thickness, self.height, occluder=True)


@dataclass(frozen=True)
class Partition:
    """A wall across the room along ``x = at`` (``axis`` 0) or ``y = at`` (``axis`` 1) with a gap."""

    axis: int
    at: float
    gap: float

    def side(self, box: Box, margin: float = 0.5) -> int | None:
        """-1 or +1: the side of the partition ``box`` (grown by ``margin``) lies on; None across it."""
        coords = box.grown(margin).corners()[:, self.axis]
        if np.all(coords < self.at - 0.5 * DEFAULT_WALL_THICKNESS):
            return -1
        if np.all(coords > self.at + 0.5 * DEFAULT_WALL_THICKNESS):
            return 1
        return None

    def side_of_point(self, xy: XY) -> int:
        """-1 or +1: the side of the partition a point lies on."""
        return -1 if float(xy[self.axis]) < self.at else 1


@dataclass
class Room:
    """A room's outline and walls.

    Attributes:
        shape: ``rect`` or ``L``.
        outline: ``(N, 2)`` counter-clockwise vertices of the outer walls' centre lines.
        interior: Interior walls, in the order they were added.
        partition: The wall with a narrow gap, when there is one.
    """

    shape: str
    outline: np.ndarray
    interior: list[InteriorWall] = field(default_factory=list)
    partition: Partition | None = None
    _boxes: tuple[int, list[np.ndarray]] | None = field(default=None, repr=False)

    @property
    def size(self) -> tuple[float, float]:
        """Sides of the bounding rectangle, m."""
        lo, hi = self.outline.min(axis=0), self.outline.max(axis=0)
        return float(hi[0] - lo[0]), float(hi[1] - lo[1])

    @property
    def area(self) -> float:
        """Floor area within the walls' centre lines, m^2."""
        x, y = self.outline[:, 0], self.outline[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def outer_segments(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        pts = [(float(x), float(y)) for x, y in self.outline]
        return [(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]

    def wall_specs(self) -> list[WallSpec]:
        """Outer walls (the room's thickness and height), then interior walls."""
        outer = [WallSpec(a, b) for a, b in self.outer_segments()]
        return outer + [w.spec() for w in self.interior]

    def wall_boxes(self) -> list[np.ndarray]:
        """The walls' footprints (outer walls, then interior walls), as :meth:`wall_specs`."""
        if self._boxes is None or self._boxes[0] != len(self.interior):
            self._boxes = (len(self.interior), [w.corners() for w in self.wall_specs()])
        return self._boxes[1]

    def fits(self, box: Box, margin: float = 0.0) -> bool:
        """Whether ``box`` grown by ``margin`` lies in the room clear of every wall."""
        grown = box.grown(margin) if margin else box
        return inside_polygon(grown, self.outline) and not any_overlap(grown, self.wall_boxes())

    def clearance(self, xy: XY) -> float:
        """Distance from a point to the nearest wall's box (0 in one; negative never), m."""
        return distance_to_boxes(xy, self.wall_boxes())

    def contains(self, xy: XY) -> bool:
        """Whether a point lies within the outline."""
        return point_in_polygon(xy, self.outline)


def make_room(rng: np.random.Generator, shape: str, size: tuple[float, float],
              least: tuple[float, float] = (0.0, 0.0), tries: int = 50) -> Room | None:
    """A rectangle or an L with sides drawn uniformly from ``size``, of which the longer is at
    least ``least[0]`` and the shorter ``least[1]`` (None: no draw of ``tries`` is)."""
    for _ in range(tries):
        w = _round(rng.uniform(*size))
        h = _round(rng.uniform(*size))
        if max(w, h) >= least[0] and min(w, h) >= least[1]:
            return _outline(rng, shape, w, h)
    return None


def _outline(rng: np.random.Generator, shape: str, w: float, h: float) -> Room:
    if shape == "rect":
        return Room("rect", np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]))
    a = _round(w * rng.uniform(0.35, 0.6))
    b = _round(h * rng.uniform(0.35, 0.6))
    pts = np.array([[0.0, 0.0], [w, 0.0], [w, h - b], [w - a, h - b], [w - a, h], [0.0, h]])
    corner = int(rng.integers(4))  # which corner is cut: mirror the north-east cut
    if corner in (1, 2):
        pts[:, 0] = w - pts[:, 0]
    if corner in (2, 3):
        pts[:, 1] = h - pts[:, 1]
    if corner in (1, 3):  # one mirror reverses the orientation
        pts = pts[::-1]
    start = int(np.lexsort((pts[:, 0], pts[:, 1]))[0])  # begin at the lowest, then leftmost vertex
    return Room("L", np.roll(pts, -start, axis=0))


def _round(x: float) -> float:
    return round(round(x / _ROUND) * _ROUND, 3)


def _inward_normal(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = (b - a) / np.linalg.norm(b - a)
    return np.array([-d[1], d[0]])  # counter-clockwise outline: the inside is on the left


def _keeps_passage(room: Room, a: np.ndarray, b: np.ndarray, parent: int | None) -> bool:
    """Whether every point of segment a-b (beyond 0.5 m from ``a`` when it stands on the outer
    wall ``parent``) lies in the room and keeps :data:`PASSAGE` from every other wall."""
    boxes = [c for k, c in enumerate(room.wall_boxes()) if k != parent]
    length = float(np.linalg.norm(b - a))
    start = 0.5 if parent is not None else 0.0
    for t in np.arange(start, length + 1e-9, 0.25):
        p = a + (b - a) * (t / length)
        if not room.contains(p) or distance_to_boxes(p, boxes) < PASSAGE:
            return False
    return True


def add_occluders(rng: np.random.Generator, room: Room, count: int, tries: int = 60) -> int:
    """Adds up to ``count`` occluders: stubs 1.5-4 m long from an outer wall, or free-standing
    walls 1.5-3.5 m long; returns how many fitted."""
    added = 0
    for _ in range(count):
        for _ in range(tries):
            parent: int | None = None
            if rng.uniform() < 0.7:
                segs = room.outer_segments()
                lengths = np.array([math.dist(a, b) for a, b in segs])
                parent = int(rng.choice(len(segs), p=lengths / lengths.sum()))
                a, b = np.asarray(segs[parent][0]), np.asarray(segs[parent][1])
                if lengths[parent] < 2.0 * PASSAGE + 1.0:
                    continue
                t = _round(rng.uniform(PASSAGE, lengths[parent] - PASSAGE))
                p0 = np.round(a + (b - a) * (t / lengths[parent]), 3)
                p1 = np.round(p0 + _inward_normal(a, b) * _round(rng.uniform(1.5, 4.0)), 3)
            else:
                lo, hi = room.outline.min(axis=0), room.outline.max(axis=0)
                c = np.array([_round(rng.uniform(lo[0], hi[0])), _round(rng.uniform(lo[1], hi[1]))])
                yaw = float(rng.choice([0.0, 0.5 * math.pi])) if rng.uniform() < 0.6 else rng.uniform(0, math.pi)
                d = np.array([math.cos(yaw), math.sin(yaw)]) * 0.5 * _round(rng.uniform(1.5, 3.5))
                p0, p1 = np.round(c - d, 3), np.round(c + d, 3)
            if _keeps_passage(room, p0, p1, parent):
                room.interior.append(InteriorWall((float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1]))))
                added += 1
                break
    return added


def add_partition(rng: np.random.Generator, room: Room) -> Partition:
    """A wall across the room (x = c or y = c, c at 35-65 % of its extent) whose only gap,
    0.3-0.45 m wide, is narrower than any robot (``--unreachable narrow_gap``)."""
    axis = int(rng.integers(2))
    lo, hi = room.outline.min(axis=0), room.outline.max(axis=0)
    at = _round(lo[axis] + (hi[axis] - lo[axis]) * rng.uniform(0.35, 0.65))
    other = 1 - axis
    # an L is orthogonally convex: the line meets the inside in one interval, between the
    # outline's edges that cross it
    crossings = []
    for a, b in room.outer_segments():
        if (a[axis] - at) * (b[axis] - at) < 0 or (a[axis] == at and b[axis] != at):
            t = (at - a[axis]) / (b[axis] - a[axis])
            crossings.append(a[other] + t * (b[other] - a[other]))
    s0, s1 = min(crossings), max(crossings)
    gap = round(float(rng.uniform(0.3, 0.45)), 2)
    centre = _round(rng.uniform(s0 + 1.5, s1 - 1.5))
    half = 0.5 * (gap + DEFAULT_WALL_THICKNESS)  # wall boxes reach half a thickness past their ends

    def point(along: float) -> tuple[float, float]:
        p = [0.0, 0.0]
        p[axis], p[other] = at, round(along, 3)
        return (p[0], p[1])

    room.interior += [InteriorWall(point(s0), point(centre - half)), InteriorWall(point(centre + half), point(s1))]
    room.partition = Partition(axis, at, gap)
    return room.partition


def enclose(room: Room, box: Box) -> None:
    """Low walls along the edges of ``box`` (a slot and the floor round it): the robot cannot
    reach it, the cameras see over them (``--unreachable walled_slot``)."""
    c = [tuple(float(round(v, 3)) for v in p) for p in box.corners()]
    for k in range(4):
        a, b = c[k], c[(k + 1) % 4]
        room.interior.append(InteriorWall((a[0], a[1]), (b[0], b[1]), LOW_WALL_THICKNESS, LOW_WALL_HEIGHT))
