"""The robot's local obstacle cost map: a rolling grid around the robot fed by several sources.

Each sensor source ("laser", "virtual" for Algorithm 1's predicted person cloud, anything else)
keeps its own layer of mark timestamps, so a source can be cleared or expire on its own. The
static map (walls) is a permanent layer. Obstacles are inflated by the robot footprint: a cell
is lethal when the robot centre there would put the footprint on an obstacle, and the cost decays
exponentially beyond it up to ``inflation_radius`` (Nav2's inflation layer semantics).

The grid is kept in ``map`` coordinates (axis-aligned), centred on the robot and shifted by whole
cells as it moves ("rolling window"), so marks stay where the world put them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import distance_transform_edt

from anticipate.config import NavConfig
from anticipate.geometry import transform_points
from anticipate.robot.interface import LaserScan
from anticipate.scene import StaticMap

__all__ = ["LETHAL_COST", "MAX_INFLATED_COST", "LocalCostmap"]

LETHAL_COST = 1.0
"""Cost of a cell where the robot centre would put the footprint on an obstacle."""

MAX_INFLATED_COST = 0.9
"""Cost just outside the lethal band; it decays exponentially to 0 at the inflation radius."""

_NEVER = -np.inf


class LocalCostmap:
    """Rolling multi-source obstacle grid with footprint inflation.

    Args:
        cfg: Navigation parameters (size, resolution, expiry, inflation).
        footprint_radius: Robot base radius, m.
        static_map: Walls and fixed obstacles to include as a permanent layer (optional; cells
            off the static map count as occupied).

    Attributes:
        resolution: Metres per cell.
        shape: ``(rows, cols)``; row is y, column is x.
        origin: ``(x, y)`` in ``map`` of the corner of cell (0, 0).
        cost: ``(rows, cols)`` float cost of the last :meth:`update` (0 free .. 1 lethal).
        occupancy: ``(rows, cols)`` bool obstacles (all sources and static) of the last update.
        distance: ``(rows, cols)`` distance from each cell to the nearest obstacle, m (inf when
            there is none).
    """

    def __init__(self, cfg: NavConfig, footprint_radius: float,
                 static_map: StaticMap | None = None) -> None:
        self.cfg = cfg
        self.footprint_radius = float(footprint_radius)
        self.resolution = float(cfg.costmap_resolution)
        n = max(int(round(cfg.costmap_size / self.resolution)), 3)
        self.shape = (n, n)
        self.static_map = static_map
        self.origin = np.array([-0.5 * n * self.resolution, -0.5 * n * self.resolution])
        self._layers: dict[str, np.ndarray] = {}
        self._static = np.zeros(self.shape, dtype=bool)
        self.cost = np.zeros(self.shape)
        self.distance = np.full(self.shape, np.inf)
        self.occupancy = np.zeros(self.shape, dtype=bool)
        self._now = 0.0
        self._dirty = True
        self._static_dirty = True
        self._recentre_threshold = 5 * self.resolution

    # ---- geometry ----------------------------------------------------------------------
    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the window in ``map`` (for imshow)."""
        rows, cols = self.shape
        return (float(self.origin[0]), float(self.origin[0] + cols * self.resolution),
                float(self.origin[1]), float(self.origin[1] + rows * self.resolution))

    @property
    def centre(self) -> np.ndarray:
        return self.origin + 0.5 * np.array(self.shape[::-1]) * self.resolution

    @property
    def sources(self) -> list[str]:
        return sorted(self._layers)

    def world_to_cell(self, xy: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """Rows, cols and an in-window mask of world points ``(..., 2)``."""
        p = np.asarray(xy, dtype=float)
        with np.errstate(invalid="ignore"):
            col = np.floor((p[..., 0] - self.origin[0]) / self.resolution)
            row = np.floor((p[..., 1] - self.origin[1]) / self.resolution)
            inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        row = np.where(inside, row, 0).astype(np.intp)
        col = np.where(inside, col, 0).astype(np.intp)
        return row, col, inside

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xs, ys)`` 1-D centres of the columns and rows."""
        xs = self.origin[0] + (np.arange(self.shape[1]) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(self.shape[0]) + 0.5) * self.resolution
        return xs, ys

    def recentre(self, xy: ArrayLike) -> bool:
        """Moves the window (by whole cells) to centre on ``xy`` if it drifted away.

        Marks keep their world position; cells that enter the window start empty.

        Returns:
            True if the window moved.
        """
        xy = np.asarray(xy, dtype=float)[:2]
        if not np.all(np.isfinite(xy)):
            return False
        offset = xy - self.centre
        if np.max(np.abs(offset)) < self._recentre_threshold and not self._static_dirty:
            return False
        shift = np.round(offset / self.resolution).astype(int)  # (dx cells, dy cells)
        if shift[0] == 0 and shift[1] == 0 and not self._static_dirty:
            return False
        self.origin = self.origin + shift * self.resolution
        for name, layer in self._layers.items():
            self._layers[name] = _shifted(layer, int(shift[1]), int(shift[0]), _NEVER)
        self._refresh_static()
        self._dirty = True
        return True

    def _refresh_static(self) -> None:
        self._static_dirty = False
        if self.static_map is None:
            self._static[:] = False
            return
        xs, ys = self.cell_centres()
        gx, gy = np.meshgrid(xs, ys)
        rc = self.static_map.world_to_cell(np.stack([gx, gy], axis=-1))
        h, w = self.static_map.occupancy.shape
        inside = (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)
        occ = np.ones(self.shape, dtype=bool)
        occ[inside] = self.static_map.occupancy[rc[..., 0][inside], rc[..., 1][inside]]
        self._static = occ

    # ---- sources -----------------------------------------------------------------------
    def _layer(self, source: str) -> np.ndarray:
        layer = self._layers.get(source)
        if layer is None:
            layer = np.full(self.shape, _NEVER)
            self._layers[source] = layer
        return layer

    def mark(self, source: str, points_map: ArrayLike, stamp: float,
             sensor_origin: ArrayLike | None = None) -> int:
        """Marks obstacle points of ``source`` observed at ``stamp``.

        Args:
            source: Layer name ("laser", "virtual", ...).
            points_map: ``(N, 2)`` (or ``(N, 3)``, z ignored) points in ``map``; non-finite rows
                are ignored.
            stamp: Observation time, s.
            sensor_origin: If given, ``(x, y)`` of the sensor in ``map``: cells along the rays
                from it to each point are cleared first (the points themselves stay marked).

        Returns:
            Number of points that fell inside the window.
        """
        pts = np.asarray(points_map, dtype=float)
        if pts.ndim != 2 or pts.shape[1] < 2:
            pts = np.zeros((0, 2))
        pts = pts[:, :2]
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if not math.isfinite(stamp):
            return 0
        layer = self._layer(source)
        if sensor_origin is not None and len(pts):
            self._clear_rays(layer, np.asarray(sensor_origin, dtype=float)[:2], pts)
        row, col, inside = self.world_to_cell(pts)
        layer[row[inside], col[inside]] = np.maximum(layer[row[inside], col[inside]], stamp)
        self._now = max(self._now, float(stamp))
        self._dirty = True
        return int(inside.sum())

    def mark_scan(self, scan: LaserScan, robot_pose: ArrayLike, source: str = "laser") -> int:
        """Integrates a :class:`~anticipate.robot.interface.LaserScan` taken at ``robot_pose``.

        Every beam clears the cells it passes (up to its return, or up to ``range_max``/the
        window edge when it has none); the returns are marked.

        Returns:
            Number of returns inside the window.
        """
        pose = np.asarray(robot_pose, dtype=float).reshape(-1)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)) or not math.isfinite(scan.stamp):
            return 0
        ranges = np.asarray(scan.ranges, dtype=float)
        ang = scan.angle_min + scan.angle_increment * np.arange(len(ranges))
        hit = np.isfinite(ranges) & (ranges >= scan.range_min) & (ranges < scan.range_max)
        reach = 0.75 * math.hypot(*self.shape) * self.resolution  # beyond the window's corner
        clear_len = np.where(hit, ranges, min(float(scan.range_max), reach))
        clear_len = np.where(np.isnan(ranges) | (ranges < scan.range_min), 0.0, clear_len)
        clear_len = np.minimum(np.nan_to_num(clear_len, posinf=reach), reach)
        ox, oy = scan.origin[0], scan.origin[1]
        ends_base = np.stack([ox + clear_len * np.cos(ang), oy + clear_len * np.sin(ang)], axis=1)
        origin_map = transform_points(pose, np.array([[ox, oy]]))[0]
        ends_map = transform_points(pose, ends_base)
        layer = self._layer(source)
        self._clear_rays(layer, origin_map, ends_map,
                         uniform=(float(scan.angle_min) + float(pose[2]), float(scan.angle_increment)))
        row, col, inside = self.world_to_cell(ends_map[hit])
        layer[row[inside], col[inside]] = np.maximum(layer[row[inside], col[inside]], scan.stamp)
        self._now = max(self._now, float(scan.stamp))
        self._dirty = True
        return int(inside.sum())

    def _clear_rays(self, layer: np.ndarray, origin: np.ndarray, ends: np.ndarray,
                    uniform: tuple[float, float] | None = None) -> None:
        """Frees the cells that the rays origin -> end pass through, stopping a cell short of
        each end.

        Equivalent to tracing every ray (a supercover of the cells), but computed per cell in
        polar coordinates about the sensor, so the cost does not grow with the number of beams:
        a cell is cleared when the ray nearest to it in angle crosses its square.

        Args:
            layer: The source's stamp layer.
            origin: Ray origin ``(x, y)``.
            ends: ``(N, 2)`` ray ends.
            uniform: ``(first angle, increment)`` when ray ``i`` is at ``first + i * increment``
                (a laser scan): the nearest ray is then found by arithmetic.
        """
        d = ends - origin
        length = np.hypot(d[:, 0], d[:, 1])
        if len(length) == 0 or not np.any(length > self.resolution):
            return
        xs, ys = self.cell_centres()
        cx = xs[None, :] - origin[0]
        cy = ys[:, None] - origin[1]
        cell_r = np.hypot(cx, cy)
        cell_a = np.arctan2(cy, cx)
        two_pi = 2.0 * np.pi
        n = len(length)
        if uniform is not None and uniform[1] > 0.0:
            first, inc = uniform
            rel = (cell_a - first) % two_pi
            j = np.rint(rel / inc).astype(np.intp)
            inside = j < n
            wrapped = np.rint((rel - two_pi) / inc).astype(np.intp)  # just below the first ray
            j = np.where(inside, j, np.where(wrapped >= 0, wrapped, 0))
            ray_a = first + j * inc
            valid = inside | (wrapped >= 0)
        else:
            ang = np.arctan2(d[:, 1], d[:, 0])
            order = np.argsort(ang)
            ang_sorted = ang[order]
            i = np.searchsorted(ang_sorted, cell_a)
            lo, hi = (i - 1) % n, i % n
            gap_lo = np.abs((cell_a - ang_sorted[lo] + np.pi) % two_pi - np.pi)
            gap_hi = np.abs((cell_a - ang_sorted[hi] + np.pi) % two_pi - np.pi)
            j = order[np.where(gap_hi < gap_lo, hi, lo)]
            ray_a = ang[j]
            valid = np.ones(cell_r.shape, dtype=bool)
        gap = np.abs((cell_a - ray_a + np.pi) % two_pi - np.pi)
        # The ray crosses the square cell if the centre is within the square's half-extent
        # across the ray: 0.5 res (|cos a| + |sin a|) for a ray at angle a.
        half = 0.5 * self.resolution * (np.abs(np.cos(ray_a)) + np.abs(np.sin(ray_a))) + 1e-9
        on_ray = valid & (gap < 0.5 * np.pi) & (cell_r * np.sin(gap) <= half)
        layer[on_ray & (cell_r < length[j] - self.resolution)] = _NEVER

    def clear_source(self, source: str) -> None:
        """Forgets every mark of ``source``."""
        if source in self._layers:
            self._layers[source][:] = _NEVER
            self._dirty = True

    def clear(self) -> None:
        """Forgets every sensor mark (the static layer stays)."""
        for name in self._layers:
            self.clear_source(name)

    # ---- cost --------------------------------------------------------------------------
    def active_marks(self, source: str, now: float | None = None) -> np.ndarray:
        """``(rows, cols)`` bool: cells of ``source`` marked within ``mark_expiry`` of ``now``."""
        now = self._now if now is None else float(now)
        layer = self._layers.get(source)
        if layer is None:
            return np.zeros(self.shape, dtype=bool)
        return layer >= now - self.cfg.mark_expiry

    def update(self, now: float) -> np.ndarray:
        """Recomputes occupancy (expiring old marks) and the inflated cost at time ``now``.

        Returns:
            The cost array.
        """
        self._now = float(now)
        if self._static_dirty:
            self._refresh_static()
        occ = self._static.copy()
        for name in self._layers:
            occ |= self.active_marks(name, now)
        self.occupancy = occ
        self.cost = self._inflate(occ)
        self._dirty = False
        return self.cost

    def _inflate(self, occ: np.ndarray) -> np.ndarray:
        if not occ.any():
            self.distance = np.full(self.shape, np.inf)
            return np.zeros(self.shape)
        # Distance from each cell centre to the nearest obstacle cell, less half a cell because
        # the obstacle can be anywhere in its cell.
        dist = distance_transform_edt(~occ) * self.resolution - 0.5 * self.resolution
        self.distance = dist
        r = self.footprint_radius
        cost = np.where(dist <= r, LETHAL_COST,
                        MAX_INFLATED_COST * np.exp(-self.cfg.cost_scaling * (dist - r)))
        cost[dist > r + self.cfg.inflation_radius] = 0.0
        return cost

    def refresh(self) -> None:
        """Brings :attr:`cost` up to date when marks changed since the last :meth:`update`."""
        if self._dirty or self._static_dirty:
            self.update(self._now)

    def cost_at(self, xy: ArrayLike) -> NDArray[np.float64] | float:
        """Cost at world points ``(..., 2)`` (a float for one point); 0 outside the window."""
        self.refresh()
        p = np.asarray(xy, dtype=float)
        row, col, inside = self.world_to_cell(p)
        out = np.where(inside, self.cost[row, col], 0.0)
        return float(out) if out.ndim == 0 else out

    def distance_at(self, xy: ArrayLike) -> NDArray[np.float64] | float:
        """Distance to the nearest obstacle at world points, m (inf outside the window)."""
        self.refresh()
        row, col, inside = self.world_to_cell(np.asarray(xy, dtype=float))
        out = np.where(inside, self.distance[row, col], np.inf)
        return float(out) if out.ndim == 0 else out

    def is_free(self, xy: ArrayLike) -> NDArray[np.bool_] | bool:
        """True where the robot centre may be (cost below lethal)."""
        c = self.cost_at(xy)
        return bool(c < LETHAL_COST) if np.ndim(c) == 0 else c < LETHAL_COST

    def occupied_points(self, source: str | None = None) -> np.ndarray:
        """``(N, 2)`` centres of occupied cells (all sources and static, or one source)."""
        self.refresh()
        occ = self.occupancy if source is None else self.active_marks(source)
        rows, cols = np.nonzero(occ)
        return np.stack([self.origin[0] + (cols + 0.5) * self.resolution,
                         self.origin[1] + (rows + 0.5) * self.resolution], axis=1)


def _shifted(arr: np.ndarray, drow: int, dcol: int, fill: float) -> np.ndarray:
    """``arr`` seen from a window moved by (drow, dcol) cells: out[i, j] = arr[i + drow, j + dcol]."""
    out = np.full_like(arr, fill)
    rows, cols = arr.shape
    if abs(drow) >= rows or abs(dcol) >= cols:
        return out
    src_r = slice(max(drow, 0), rows + min(drow, 0))
    dst_r = slice(max(-drow, 0), rows + min(-drow, 0))
    src_c = slice(max(dcol, 0), cols + min(dcol, 0))
    dst_c = slice(max(-dcol, 0), cols + min(-dcol, 0))
    out[dst_r, dst_c] = arr[src_r, src_c]
    return out
