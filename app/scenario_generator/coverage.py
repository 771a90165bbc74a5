"""Camera coverage of a scenario: which floor points at least two cameras see, no wall between.

The points (:func:`coverage_points`) lie on a :data:`GRID_STEP` grid (multiples of it in ``map``)
at :data:`GRID_HEIGHT` (a table top, a person's hips): every grid point in one of the three areas,
and every grid point of the free floor between them, i.e. in the convex hull of the areas, in
the room's outline (the outer walls' loop, :func:`room_outline`) and :data:`FLOOR_CLEARANCE` or
more from every wall. A camera sees a point (:func:`visibility`) when it projects into its image
between its clipping planes (:func:`anticipate.sim.view_geometry.points_in_view`, the simulator's
own camera model) and no wall's box (its full height) crosses the segment between them
(:func:`walls_block`); an optional range is stricter than the far plane.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from matplotlib.path import Path as PolygonPath

from anticipate.scenario_specs import Scenario, WallSpec
from anticipate.sim.view_geometry import CameraModel, camera_model, points_in_view

__all__ = [
    "GRID_STEP",
    "GRID_HEIGHT",
    "FLOOR_CLEARANCE",
    "REQUIRED_VIEWS",
    "CoverageReport",
    "room_outline",
    "wall_distance",
    "coverage_points",
    "walls_block",
    "visibility",
    "scenario_coverage",
]

GRID_STEP = 0.5
"""Spacing of the coverage grid, m."""

GRID_HEIGHT = 0.75
"""Height of the coverage grid above the floor, m."""

FLOOR_CLEARANCE = 0.3
"""Free floor is at least this far from every wall, m."""

REQUIRED_VIEWS = 2
"""Cameras that must see every grid point (two views triangulate a keypoint)."""

_EDGE = 1e-6
"""Points this close to a polygon's edge or to the clearance count as on the inside, m."""


@dataclass(frozen=True)
class CoverageReport:
    """How many cameras see each grid point.

    Attributes:
        points: ``(N, 3)`` grid points.
        views: ``(N,)`` cameras that see each.
        cameras: Number of cameras.
        max_range: The range a camera sees within, m (None: its far plane).
    """

    points: np.ndarray
    views: np.ndarray
    cameras: int
    max_range: float | None = None

    @property
    def short(self) -> int:
        """Grid points seen by fewer than :data:`REQUIRED_VIEWS` cameras."""
        return int(np.sum(self.views < REQUIRED_VIEWS))

    def describe(self) -> str:
        """One line: the grid, the cameras and the views per point."""
        v = self.views
        within = f"within {self.max_range:g} m" if self.max_range is not None else "within their range"
        if len(v) == 0:
            return f"{self.cameras} cameras; no grid points"
        verdict = (f"every point seen by >= {REQUIRED_VIEWS}" if self.short == 0
                   else f"{self.short} point{'s' * (self.short != 1)} seen by fewer than {REQUIRED_VIEWS}")
        return (f"{self.cameras} cameras; {len(v)} grid points ({GRID_STEP:g} m at {GRID_HEIGHT:g} m "
                f"height: the areas and the free floor between them): {verdict} cameras {within}, no wall "
                f"between (views per point: min {int(v.min())}, median {float(np.median(v)):g}, "
                f"max {int(v.max())})")


def room_outline(scenario: Scenario) -> np.ndarray | None:
    """``(N, 2)`` vertices of the outer walls when they form one closed loop in file order (as
    generated rooms do), else None."""
    walls = [w for w in scenario.walls if not w.occluder]
    if len(walls) < 3:
        return None
    for a, b in zip(walls, walls[1:] + walls[:1], strict=True):
        if math.dist(a.end, b.start) > 1e-6:
            return None
    return np.array([w.start for w in walls], dtype=float)


def wall_distance(xy: np.ndarray, walls: Sequence[WallSpec]) -> np.ndarray:
    """``(N,)`` distance of each ``(N, 2)`` point to the nearest wall's box (0 inside; inf without walls), m."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    best = np.full(len(p), np.inf)
    for w in walls:
        cx, cy, th = w.pose
        c, s = math.cos(th), math.sin(th)
        dx, dy = p[:, 0] - cx, p[:, 1] - cy
        ex = np.maximum(np.abs(c * dx + s * dy) - 0.5 * (w.length + w.thickness), 0.0)
        ey = np.maximum(np.abs(-s * dx + c * dy) - 0.5 * w.thickness, 0.0)
        best = np.minimum(best, np.hypot(ex, ey))
    return best


def coverage_points(scenario: Scenario) -> np.ndarray:
    """``(N, 3)`` grid points the cameras must cover (module docstring); none without areas."""
    polys = [np.asarray(p, dtype=float) for p in scenario.area_polygons.values()]
    if not polys:
        return np.zeros((0, 3))
    verts = np.vstack(polys)
    hull = cv2.convexHull(verts.astype(np.float32)).reshape(-1, 2).astype(float)
    lo = np.floor(verts.min(axis=0) / GRID_STEP) * GRID_STEP
    hi = np.ceil(verts.max(axis=0) / GRID_STEP) * GRID_STEP
    xs = np.arange(lo[0], hi[0] + 1e-9, GRID_STEP)
    ys = np.arange(lo[1], hi[1] + 1e-9, GRID_STEP)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    in_area = np.zeros(len(grid), dtype=bool)
    for poly in polys:
        in_area |= _inside(grid, poly)
    floor = _inside(grid, hull)
    outline = room_outline(scenario)
    if outline is not None:
        floor &= _inside(grid, outline)
    floor &= wall_distance(grid, scenario.walls) >= FLOOR_CLEARANCE - _EDGE
    keep = grid[in_area | floor]
    return np.column_stack([np.round(keep, 6), np.full(len(keep), GRID_HEIGHT)])


def _inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: in ``polygon`` or within :data:`_EDGE` of its boundary (a grid point on an
    area's edge counts, whichever way rounding goes)."""
    inside = PolygonPath(polygon).contains_points(points)
    a = np.asarray(polygon, dtype=float)
    b = np.roll(a, -1, axis=0)
    for p0, p1 in zip(a, b, strict=True):
        d = p1 - p0
        t = np.clip(((points - p0) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
        inside |= np.hypot(*(points - (p0 + t[:, None] * d)).T) <= _EDGE
    return inside


def walls_block(origin: np.ndarray, points: np.ndarray, walls: Sequence[WallSpec]) -> np.ndarray:
    """``(N,)`` bool: whether a wall's box (floor to its height) crosses the segment from
    ``origin`` ``(3,)`` to each of ``points`` ``(N, 3)`` (slab test in each wall's frame)."""
    a = np.asarray(origin, dtype=float)
    b = np.asarray(points, dtype=float).reshape(-1, 3)
    blocked = np.zeros(len(b), dtype=bool)
    eps = 1e-9
    for w in walls:
        cx, cy, th = w.pose
        c, s = math.cos(th), math.sin(th)
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        centre = np.array([cx, cy, 0.5 * w.height])
        half = np.array([0.5 * (w.length + w.thickness), 0.5 * w.thickness, 0.5 * w.height])
        la = rot @ (a - centre)
        d = (b - centre) @ rot.T - la
        t_lo = np.zeros(len(b))
        t_hi = np.ones(len(b))
        for k in range(3):
            dk = d[:, k]
            flat = np.abs(dk) < eps
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (-half[k] - la[k]) / dk
                t2 = (half[k] - la[k]) / dk
            near = np.where(flat, np.where(abs(la[k]) <= half[k], -np.inf, np.inf), np.minimum(t1, t2))
            far = np.where(flat, np.where(abs(la[k]) <= half[k], np.inf, -np.inf), np.maximum(t1, t2))
            t_lo = np.maximum(t_lo, near)
            t_hi = np.minimum(t_hi, far)
        blocked |= t_lo <= t_hi
    return blocked


def visibility(cameras: Sequence[CameraModel], points: np.ndarray, walls: Sequence[WallSpec],
               max_range: float | None = None) -> np.ndarray:
    """``(C, N)`` bool: camera ``c`` sees point ``n`` (in its view, no wall between, within
    ``max_range`` when given)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    out = np.zeros((len(cameras), len(pts)), dtype=bool)
    blocked_at: dict[tuple[float, ...], np.ndarray] = {}
    for i, cam in enumerate(cameras):
        seen = points_in_view(cam, pts)
        if max_range is not None:
            seen &= np.linalg.norm(pts - cam.position, axis=1) <= max_range
        key = tuple(np.round(cam.position, 6))
        if key not in blocked_at:  # occlusion depends on the position only
            blocked_at[key] = walls_block(cam.position, pts, walls)
        out[i] = seen & ~blocked_at[key]
    return out


def scenario_coverage(scenario: Scenario, max_range: float | None = None) -> CoverageReport:
    """The coverage of ``scenario``'s cameras (``anticipate scenario check``)."""
    points = coverage_points(scenario)
    cams = [camera_model(c) for c in scenario.cameras]
    vis = visibility(cams, points, scenario.walls, max_range)
    return CoverageReport(points, vis.sum(axis=0), len(cams), max_range)
