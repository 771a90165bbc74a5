"""Rotated rectangles on the floor: the one shape the generator places.

Furniture, slots, areas, walls and the floor each of them keeps clear are all rectangles; a
:class:`Box` is one, with the overlap and containment tests the generator asks of it (the
separating-axis test of :func:`anticipate.scenario_checks.rectangles_overlap`, the same the
scenario loader applies).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from anticipate.geometry import point_in_polygon, rectangle_corners
from anticipate.scenario_checks import convex_distance, rectangles_overlap

__all__ = ["XY", "Box", "any_overlap", "inside_polygon", "distance_to_boxes"]

XY = Sequence[float] | np.ndarray
"""A point ``(x, y)`` on the floor (further items are ignored)."""


@dataclass(frozen=True)
class Box:
    """A rectangle centred at ``(x, y)``, ``length`` along its axis at ``yaw``, ``width`` across."""

    x: float
    y: float
    yaw: float
    length: float
    width: float

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)

    def corners(self) -> np.ndarray:
        """``(4, 2)`` corners, counter-clockwise (computed once: do not change them)."""
        return self._corners

    @cached_property
    def _corners(self) -> np.ndarray:
        return rectangle_corners(self.pose, self.length, self.width)

    def grown(self, along: float, across: float = math.nan) -> Box:
        """The box grown by ``along`` at each end and ``across`` (default: ``along``) at each side."""
        across = along if math.isnan(across) else across
        return Box(self.x, self.y, self.yaw, self.length + 2.0 * along, self.width + 2.0 * across)

    def shifted(self, forward: float, left: float = 0.0) -> Box:
        """The box moved ``forward`` along its axis and ``left`` across it."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Box(self.x + c * forward - s * left, self.y + s * forward + c * left, self.yaw,
                   self.length, self.width)

    def point(self, forward: float, left: float = 0.0) -> np.ndarray:
        """``(x, y)`` of the point ``forward`` along the axis and ``left`` across it from the centre."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([self.x + c * forward - s * left, self.y + s * forward + c * left])

    def overlaps(self, other: Box | np.ndarray, tolerance: float = 0.0) -> bool:
        """Whether the two overlap by more than ``tolerance`` m (``other``: a box or corners)."""
        b = other.corners() if isinstance(other, Box) else other
        return rectangles_overlap(self.corners(), b, tolerance)

    def contains(self, xy: XY) -> bool:
        """Whether the point lies in the box."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = float(xy[0]) - self.x, float(xy[1]) - self.y
        return (abs(c * dx + s * dy) <= 0.5 * self.length + 1e-9
                and abs(-s * dx + c * dy) <= 0.5 * self.width + 1e-9)


def any_overlap(box: Box, others: Iterable[Box | np.ndarray], tolerance: float = 0.0) -> bool:
    """Whether ``box`` overlaps any of ``others`` (boxes or corner arrays)."""
    return any(box.overlaps(o, tolerance) for o in others)


def inside_polygon(box: Box, polygon: np.ndarray) -> bool:
    """Whether every corner of ``box`` lies in ``polygon`` (a box crossing a wall of a
    non-convex room is caught by the walls' own overlap test)."""
    return all(point_in_polygon(c, polygon) for c in box.corners())


def distance_to_boxes(xy: XY, boxes: Iterable[Box | np.ndarray]) -> float:
    """Distance from a point to the nearest of ``boxes`` (0 inside one; inf without any), m."""
    p = np.asarray(xy, dtype=float)[:2]
    best = math.inf
    for b in boxes:
        corners = b.corners() if isinstance(b, Box) else b
        best = min(best, convex_distance(p, corners))
    return best
