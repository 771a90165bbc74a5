"""Global path planner on the static map: inflated occupancy, 8-connected A*, shortcutting.

The static map is coarsened to ``NavConfig.global_resolution``; a coarse cell's clearance is a
lower bound of the distance from its centre to the walls, derived from the fine cells it covers,
so coarsening never makes the map look freer than it is. Cells where the footprint (plus a small
margin) would touch a wall are blocked; near walls an extra cost keeps the path in the middle of
free space. The raw A* path is shortcut only where the shortcut keeps at least the clearance the
raw path had.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import distance_transform_edt

from anticipate.config import NavConfig
from anticipate.scene import StaticMap

__all__ = ["PlanningError", "GlobalPlanner", "path_length", "resample_path"]

_SQRT2 = math.sqrt(2.0)


class PlanningError(Exception):
    """A named planning failure.

    Attributes:
        failure: ``goal_in_collision`` (goal on or too near a wall, or off the map) or ``no_path``.
    """

    def __init__(self, failure: str, message: str) -> None:
        super().__init__(message)
        self.failure = failure


def path_length(path: np.ndarray) -> float:
    """Length of a polyline ``(N, 2)``."""
    if len(path) < 2:
        return 0.0
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def resample_path(path: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline with points every ``spacing`` metres (ends kept)."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path.copy()
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return path[:1].copy()
    n = max(int(math.ceil(s[-1] / spacing)), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])], axis=1)


class GlobalPlanner:
    """A* on the inflated, coarsened static map.

    Args:
        static_map: Walls and fixed obstacles.
        cfg: Navigation parameters (``global_resolution``).
        footprint_radius: Robot base radius, m.
        margin: Extra clearance beyond the footprint that the path keeps from walls, m.
        wall_cost: Weight of the extra cost near walls (per metre travelled).
    """

    def __init__(self, static_map: StaticMap, cfg: NavConfig, footprint_radius: float,
                 margin: float = 0.05, wall_cost: float = 3.0) -> None:
        self.static_map = static_map
        self.cfg = cfg
        self.footprint_radius = float(footprint_radius)
        self.margin = float(margin)
        occ = np.asarray(static_map.occupancy, dtype=bool)
        fine_res = float(static_map.resolution)
        # Fine clearance: distance from a cell centre to the nearest occupied cell, less half a
        # cell (the obstacle can be anywhere in it). Off the map counts as occupied: pad a border.
        padded = np.pad(occ, 1, constant_values=True)
        fine = distance_transform_edt(~padded)[1:-1, 1:-1] * fine_res - 0.5 * fine_res
        self._fine_clearance = fine
        factor = max(int(round(cfg.global_resolution / fine_res)), 1)
        self.factor = factor
        self.resolution = fine_res * factor
        self.origin = (float(static_map.origin[0]), float(static_map.origin[1]))
        h, w = occ.shape
        hc, wc = -(-h // factor), -(-w // factor)
        block = np.full((hc * factor, wc * factor), -1.0)
        block[:h, :w] = fine
        # Lower bound of the clearance at each coarse cell centre from its fine cells:
        # max over the block of (fine clearance - distance of that fine centre from the centre).
        offs = (np.arange(factor) - 0.5 * (factor - 1)) * fine_res
        delta = np.hypot(offs[:, None], offs[None, :])                 # (f, f)
        blocks = block.reshape(hc, factor, wc, factor).transpose(0, 2, 1, 3)
        bound = np.where(blocks >= 0.0, blocks - delta, -1.0)
        self.clearance = bound.reshape(hc, wc, -1).max(axis=2)
        self.blocked = self.clearance < self.footprint_radius + self.margin
        near = np.clip(self.clearance - self.footprint_radius, 0.0, None)
        self._step_cost = 1.0 + wall_cost * np.exp(-cfg.cost_scaling * near)
        self._step_cost[self.blocked] = np.inf
        self.last_expanded = 0

    # ---- cells -------------------------------------------------------------------------
    def _cell(self, xy: Sequence[float] | NDArray[np.float64]) -> tuple[int, int]:
        col = int(math.floor((float(xy[0]) - self.origin[0]) / self.resolution))
        row = int(math.floor((float(xy[1]) - self.origin[1]) / self.resolution))
        return row, col

    def _centre(self, rc: ArrayLike) -> NDArray[np.float64]:
        rc = np.asarray(rc, dtype=float)
        return np.stack([self.origin[0] + (rc[..., 1] + 0.5) * self.resolution,
                         self.origin[1] + (rc[..., 0] + 0.5) * self.resolution], axis=-1)

    def _inside(self, rc: tuple[int, int]) -> bool:
        return 0 <= rc[0] < self.blocked.shape[0] and 0 <= rc[1] < self.blocked.shape[1]

    def clearance_at(self, xy: ArrayLike) -> NDArray[np.float64] | float:
        """Distance from world points to the nearest wall, m (fine map; negative off the map)."""
        p = np.asarray(xy, dtype=float)
        rc = self.static_map.world_to_cell(p)
        h, w = self._fine_clearance.shape
        inside = (rc[..., 0] >= 0) & (rc[..., 0] < h) & (rc[..., 1] >= 0) & (rc[..., 1] < w)
        r = np.where(inside, rc[..., 0], 0)
        c = np.where(inside, rc[..., 1], 0)
        out = np.where(inside, self._fine_clearance[r, c], -1.0)
        return float(out) if out.ndim == 0 else out

    def goal_in_collision(self, goal_xy: ArrayLike) -> bool:
        """True when the footprint at ``goal_xy`` overlaps a wall or leaves the map."""
        xy = np.asarray(goal_xy, dtype=float)[:2]
        if not np.all(np.isfinite(xy)):
            return True
        return self.exact_clearance(xy, self.footprint_radius + 0.1) < self.footprint_radius

    def exact_clearance(self, xy: Sequence[float] | NDArray[np.float64], search: float) -> float:
        """Distance from ``xy`` to the nearest occupied cell (as a square) or the map's edge,
        looked for within ``search`` metres (``search`` if there is none nearer)."""
        sm = self.static_map
        res = float(sm.resolution)
        x0, x1, y0, y1 = sm.extent
        px, py = float(xy[0]), float(xy[1])
        edge = min(px - x0, x1 - px, py - y0, y1 - py)
        if edge <= 0.0:
            return 0.0
        r_lo, c_lo = sm.world_to_cell(np.array([px - search, py - search]))
        r_hi, c_hi = sm.world_to_cell(np.array([px + search, py + search]))
        h, w = sm.occupancy.shape
        r_lo, c_lo = max(int(r_lo), 0), max(int(c_lo), 0)
        r_hi, c_hi = min(int(r_hi), h - 1), min(int(c_hi), w - 1)
        cells = np.argwhere(sm.occupancy[r_lo:r_hi + 1, c_lo:c_hi + 1])
        best = min(edge, search)
        if len(cells):
            lo_x = sm.origin[0] + (cells[:, 1] + c_lo) * res
            lo_y = sm.origin[1] + (cells[:, 0] + r_lo) * res
            dx = np.maximum(np.maximum(lo_x - px, px - (lo_x + res)), 0.0)
            dy = np.maximum(np.maximum(lo_y - py, py - (lo_y + res)), 0.0)
            best = min(best, float(np.min(np.hypot(dx, dy))))
        return best

    def _nearest_free(self, rc: tuple[int, int]) -> tuple[int, int] | None:
        free = np.argwhere(~self.blocked)
        if len(free) == 0:
            return None
        d2 = (free[:, 0] - rc[0]) ** 2 + (free[:, 1] - rc[1]) ** 2
        best = free[int(np.argmin(d2))]
        return int(best[0]), int(best[1])

    # ---- planning ----------------------------------------------------------------------
    def plan(self, start: ArrayLike, goal: ArrayLike, spacing: float | None = None) -> NDArray[np.float64]:
        """A path ``(N, 2)`` in ``map`` from ``start`` to ``goal`` (x, y[, theta]).

        The first point is the start, the last the goal. A start inside the inflated walls first
        escapes to the nearest free cell.

        Raises:
            PlanningError: ``goal_in_collision`` or ``no_path`` with a message.
        """
        start = np.asarray(start, dtype=float)[:2]
        goal = np.asarray(goal, dtype=float)[:2]
        if not np.all(np.isfinite(start)):
            raise PlanningError("no_path", f"start {start.tolist()} is not a finite position")
        if self.goal_in_collision(goal):
            raise PlanningError(
                "goal_in_collision",
                f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside a wall, within the robot "
                f"radius {self.footprint_radius:.2f} m of one, or off the map")
        s_rc, g_rc = self._cell(start), self._cell(goal)
        s_free = s_rc if self._inside(s_rc) and not self.blocked[s_rc] else self._nearest_free(s_rc)
        g_free = g_rc if self._inside(g_rc) and not self.blocked[g_rc] else self._nearest_free(g_rc)
        if s_free is None or g_free is None:
            raise PlanningError("no_path", "the map has no free cell for the robot footprint")
        cells = self._astar(s_free, g_free)
        if cells is None:
            raise PlanningError(
                "no_path", f"no collision-free path from ({start[0]:.2f}, {start[1]:.2f}) to "
                f"({goal[0]:.2f}, {goal[1]:.2f}) for a robot of radius "
                f"{self.footprint_radius:.2f} m")
        raw = np.vstack([start, self._centre(np.asarray(cells))[1:-1] if len(cells) > 2
                         else np.zeros((0, 2)), goal])
        smooth = self.shortcut(raw)
        return resample_path(smooth, spacing or 0.5 * self.resolution)

    def _astar(self, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
        rows, cols = self.blocked.shape
        cost = self._step_cost.ravel()
        s = start[0] * cols + start[1]
        g = goal[0] * cols + goal[1]
        gr, gc = goal
        best = np.full(rows * cols, np.inf)
        parent = np.full(rows * cols, -1, dtype=np.int64)
        closed = np.zeros(rows * cols, dtype=bool)
        best[s] = 0.0
        moves = ((-1, -1, _SQRT2), (-1, 0, 1.0), (-1, 1, _SQRT2), (0, -1, 1.0), (0, 1, 1.0),
                 (1, -1, _SQRT2), (1, 0, 1.0), (1, 1, _SQRT2))
        heap = [(0.0, 0.0, s)]
        expanded = 0
        while heap:
            _, g_here, idx = heapq.heappop(heap)
            if closed[idx]:
                continue
            closed[idx] = True
            expanded += 1
            if idx == g:
                break
            r, c = divmod(idx, cols)
            for dr, dc, step in moves:
                nr, nc = r + dr, c + dc
                if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                    continue
                n_idx = nr * cols + nc
                step_cost = cost[n_idx]
                if closed[n_idx] or step_cost == np.inf:
                    continue
                if dr and dc and (cost[r * cols + nc] == np.inf or cost[nr * cols + c] == np.inf):
                    continue  # no diagonal squeeze between two blocked cells
                cand = g_here + step * step_cost
                if cand < best[n_idx]:
                    best[n_idx] = cand
                    parent[n_idx] = idx
                    ddr, ddc = abs(nr - gr), abs(nc - gc)
                    h = (ddr + ddc) + (_SQRT2 - 2.0) * min(ddr, ddc)  # octile distance
                    heapq.heappush(heap, (cand + h, cand, n_idx))
        self.last_expanded = expanded
        if not closed[g]:
            return None
        out = [g]
        while out[-1] != s:
            out.append(int(parent[out[-1]]))
        return [divmod(i, cols) for i in reversed(out)]

    def _segment_clearance(self, a: np.ndarray, b: np.ndarray) -> float:
        n = max(int(math.ceil(np.hypot(*(b - a)) / (0.5 * self.static_map.resolution))), 1)
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        return float(np.min(self.clearance_at(a + t * (b - a))))

    def shortcut(self, path: np.ndarray) -> np.ndarray:
        """Greedy shortcutting: from each kept point, extend a straight segment forward for as
        long as it keeps the clearance of the raw sub-path it replaces (capped at footprint +
        margin + 0.3 m, the clearance the planner would like to keep anyway)."""
        path = np.asarray(path, dtype=float)
        if len(path) <= 2:
            return path.copy()
        clear = np.asarray(self.clearance_at(path))
        desired = self.footprint_radius + self.margin + 0.3
        out = [path[0]]
        i = 0
        n = len(path)
        while i < n - 1:
            j = i + 1
            while j + 1 < n:
                need = min(desired, float(np.min(clear[i:j + 2])))
                if self._segment_clearance(path[i], path[j + 1]) < need - 1e-9:
                    break
                j += 1
            out.append(path[j])
            i = j
        return np.asarray(out)
