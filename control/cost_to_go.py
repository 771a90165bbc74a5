"""A navigation function on the local cost map: the cheapest way from any cell to a target.

The local planner uses it to go around a blockage of the global path (see
:class:`anticipate.control.local_planner.LocalPlanner`): Dijkstra from the target over an
8-connected graph of a coarsened copy of :class:`~anticipate.control.costmap.LocalCostmap`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from anticipate.control.costmap import LETHAL_COST, LocalCostmap

__all__ = ["CostToGo"]

_EDGE_CACHE: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}


def _grid_edges(rows: int, cols: int) -> tuple[np.ndarray, ...]:
    """Directed 8-connected edges of a grid, sorted by source: ``(src, dst, length in cells,
    side_a, side_b)``; a diagonal edge is usable only if both cells beside it (``side_a``,
    ``side_b``) are free, so the path cannot squeeze between two lethal cells (straight edges use
    their own end cells there). Cached per grid shape."""
    key = (rows, cols)
    if key not in _EDGE_CACHE:
        idx = np.arange(rows * cols).reshape(rows, cols)
        parts = []
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                r0, r1 = max(0, -dr), rows - max(0, dr)
                c0, c1 = max(0, -dc), cols - max(0, dc)
                a = idx[r0:r1, c0:c1].ravel()
                b = idx[r0 + dr:r1 + dr, c0 + dc:c1 + dc].ravel()
                sa = idx[r0:r1, c0 + dc:c1 + dc].ravel()       # (r, c + dc)
                sb = idx[r0 + dr:r1 + dr, c0:c1].ravel()       # (r + dr, c)
                parts.append((a, b, np.full(len(a), math.hypot(dr, dc)), sa, sb))
        src, dst, length, sa, sb = (np.concatenate(x) for x in zip(*parts, strict=True))
        order = np.argsort(src, kind="stable")
        _EDGE_CACHE[key] = (src[order], dst[order], length[order], sa[order], sb[order])
    return _EDGE_CACHE[key]


class CostToGo:
    """Navigation function on a coarsened copy of a cost map: the cheapest cost (metres, weighted
    up near obstacles) from any cell to a target through non-lethal cells; inf where the target
    cannot be reached.

    Args:
        costmap: The cost map (its last :meth:`LocalCostmap.update`).
        target_xy: Target position in ``map``.
        coarsen: Cells of the cost map per side of one graph node.
        cost_weight: Extra cost per metre at the highest non-lethal cost.
    """

    def __init__(self, costmap: LocalCostmap, target_xy: ArrayLike, coarsen: int = 2,
                 cost_weight: float = 3.0) -> None:
        costmap.refresh()
        f = max(int(coarsen), 1)
        rows, cols = costmap.shape
        rc, cc = rows // f, cols // f
        cost = costmap.cost[: rc * f, : cc * f].reshape(rc, f, cc, f).max(axis=(1, 3))
        self.resolution = costmap.resolution * f
        self.origin = costmap.origin.copy()
        self.shape = (rc, cc)
        free = cost < LETHAL_COST
        node_cost = 1.0 + cost_weight * np.where(free, cost, 0.0)
        src, dst, step, side_a, side_b = _grid_edges(rc, cc)
        free_flat = free.ravel()
        ok = free_flat[src] & free_flat[dst] & free_flat[side_a] & free_flat[side_b]
        node_flat = node_cost.ravel()
        weight = 0.5 * self.resolution * step[ok] * (node_flat[src[ok]] + node_flat[dst[ok]])
        # The edge list is sorted by source, so the CSR structure is direct.
        kept_src = src[ok]
        indptr = np.searchsorted(kept_src, np.arange(rc * cc + 1))
        graph = csr_matrix((weight, dst[ok], indptr), shape=(rc * cc, rc * cc))
        cell = self._cell(np.asarray(target_xy, dtype=float)[:2])
        row, col, inside = int(cell[0]), int(cell[1]), bool(cell[2])
        if inside and not free[row, col]:
            # Coarsening can swallow a target at the edge of the lethal band: use the nearest
            # free node within two nodes.
            r0, r1 = max(row - 2, 0), min(row + 3, rc)
            c0, c1 = max(col - 2, 0), min(col + 3, cc)
            cand = np.argwhere(free[r0:r1, c0:c1])
            if len(cand):
                d2 = (cand[:, 0] + r0 - row) ** 2 + (cand[:, 1] + c0 - col) ** 2
                row, col = (int(v) for v in cand[int(np.argmin(d2))] + (r0, c0))
        if not inside or not free[row, col]:
            self.values = np.full(self.shape, np.inf)
            self.reachable_target = False
            return
        self.reachable_target = True
        self.values = dijkstra(graph, directed=True, indices=int(row * cc + col)).reshape(rc, cc)

    def _cell(self, xy: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        p = np.asarray(xy, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.resolution)
        row = np.floor((p[..., 1] - self.origin[1]) / self.resolution)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        return (np.where(inside, row, 0).astype(np.intp), np.where(inside, col, 0).astype(np.intp),
                inside)

    def at(self, xy: ArrayLike) -> NDArray[np.float64] | float:
        """Cost to go at world points ``(..., 2)`` (inf outside the grid or unreachable)."""
        row, col, inside = self._cell(xy)
        out = np.where(inside, self.values[row, col], np.inf)
        return float(out) if out.ndim == 0 else out
