"""A person's route over the static map: a shortest path on a visibility graph of rectangles.

Pure numpy (no simulator). The obstacles are rectangles ``[x, y, theta, length, width]`` (walls
and occluders as their boxes, furniture as its footprint, a blocking robot or person as a square
round it); each is grown by a clearance (the body's radius and a margin), and a walk from
``start`` to ``goal`` passes them at their grown corners (:func:`plan_walk`): the shortest path of
the visibility graph whose nodes are the start, the goal and the corners of the grown rectangles
(a little outside them) and whose edges are the segments that touch no grown rectangle. A* finds
it, with the straight distance to the goal as its (consistent) heuristic; the visibility of a node
to the others is tested for all of them and all rectangles at once (:func:`segments_clear`).

A rectangle whose grown box holds the start or the goal (a person standing at a table it is going
to grip, or has just set down) is grown only as far as that point allows, less a hair, so the walk
can leave or reach it and still keeps its distance from it on the way.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import point_in_polygon

__all__ = ["BODY_CLEARANCE", "NODE_MARGIN", "segment_hits_polygon", "segments_clear",
           "rectangle_distances", "plan_walk"]

BODY_CLEARANCE = 0.4
"""A walking person keeps its centre this far from the obstacles it walks round (body radius
0.25 m and a margin), m."""

NODE_MARGIN = 0.05
"""The graph's corner nodes lie this far outside a grown rectangle (on both of its axes), m: the
legs between them then run clear of it."""

_HAIR = 0.02
"""What a rectangle holding the start or the goal is grown less than that point's distance, m."""


def segment_hits_polygon(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> bool:
    """Whether the segment ``a-b`` touches the convex polygon ``poly`` ``(n, 2)``."""
    if point_in_polygon(a, poly) or point_in_polygon(b, poly):
        return True
    d = b - a
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        e = q - p
        den = d[0] * e[1] - d[1] * e[0]
        if abs(den) < 1e-12:
            continue
        w = p - a
        t = (w[0] * e[1] - w[1] * e[0]) / den
        u = (w[0] * d[1] - w[1] * d[0]) / den
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return True
    return False


def _local(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """``(K, M, 2)``: the points ``(K, 2)`` in the frame of each rectangle ``(M, >=3)``."""
    d = points[:, None, :] - rects[None, :, :2]
    c, s = np.cos(rects[:, 2]), np.sin(rects[:, 2])
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def rectangle_distances(points: ArrayLike, rects: ArrayLike) -> np.ndarray:
    """``(K, M)`` distances of the points ``(K, 2)`` to the rectangles ``(M, 5)`` (0 inside)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    r = np.atleast_2d(np.asarray(rects, dtype=float))
    if r.size == 0:
        return np.zeros((len(pts), 0))
    q = np.abs(_local(pts, r)) - 0.5 * r[None, :, 3:5]
    return np.hypot(*np.moveaxis(np.maximum(q, 0.0), -1, 0))


def segments_clear(a: ArrayLike, b: ArrayLike, rects: ArrayLike, grow: ArrayLike | float = 0.0) -> np.ndarray:
    """Which segments ``a[k]-b[k]`` touch none of the rectangles (slab test, all at once).

    Args:
        a: ``(K, 2)`` segment starts (or one ``(2,)`` start for every segment).
        b: ``(K, 2)`` segment ends.
        rects: ``(M, 5)`` rectangles ``[x, y, theta, length, width]``.
        grow: Growth of each rectangle on every side, m (a number or ``(M,)``).

    Returns:
        ``(K,)`` booleans, True where the segment is clear.
    """
    b = np.atleast_2d(np.asarray(b, dtype=float))[:, :2]
    a = np.broadcast_to(np.asarray(a, dtype=float)[..., :2], b.shape)
    r = np.atleast_2d(np.asarray(rects, dtype=float))
    if r.size == 0 or len(b) == 0:
        return np.ones(len(b), dtype=bool)
    half = 0.5 * r[:, 3:5] + np.asarray(grow, dtype=float).reshape(-1, 1)   # (M, 2)
    pa, pb = _local(a, r), _local(b, r)                                       # (K, M, 2)
    d = pb - pa
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - pa) / d
        t2 = (half - pa) / d
    flat = np.abs(d) < 1e-12
    inside = np.abs(pa) <= half
    lo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_in, t_out = lo.max(axis=-1), hi.min(axis=-1)
    hit = (t_in <= t_out) & (t_out >= 0.0) & (t_in <= 1.0)
    return ~hit.any(axis=1)


def _corners(rects: np.ndarray, grow: np.ndarray) -> np.ndarray:
    """``(4M, 2)`` corners of the rectangles grown by ``grow`` (M,) on every side."""
    hx = 0.5 * rects[:, 3] + grow
    hy = 0.5 * rects[:, 4] + grow
    c, s = np.cos(rects[:, 2]), np.sin(rects[:, 2])
    out = []
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        u, v = sx * hx, sy * hy
        out.append(np.stack([rects[:, 0] + c * u - s * v, rects[:, 1] + s * u + c * v], axis=-1))
    return np.concatenate(out, axis=0)


def plan_walk(start: ArrayLike, goal: ArrayLike, footprints: Sequence[np.ndarray] | np.ndarray,
              clearance: float = BODY_CLEARANCE) -> list[np.ndarray]:
    """A shortest walk from ``start`` to ``goal`` round rectangular obstacles (visibility graph).

    Args:
        start: ``(x, y)``.
        goal: ``(x, y)``.
        footprints: The obstacles, each ``[x, y, theta, length, width]`` (an ``(M, 5)`` array or a
            sequence of them).
        clearance: Distance kept from every obstacle, m; an obstacle nearer than that to the start
            or the goal is kept out of by that point's distance less 2 cm (module docstring).

    Returns:
        The waypoints after ``start``, ending with ``goal`` (just ``[goal]`` when the straight
        line is clear or no way round is found).
    """
    a = np.asarray(start, dtype=float)[:2]
    g = np.asarray(goal, dtype=float)[:2]
    rects = np.asarray(footprints, dtype=float).reshape(-1, 5)
    if len(rects) == 0:
        return [g.copy()]
    near = rectangle_distances(np.stack([a, g]), rects).min(axis=0)
    grow = np.minimum(float(clearance), np.maximum(near - _HAIR, 0.0))
    if segments_clear(a, g[None], rects, grow)[0]:
        return [g.copy()]
    corners = _corners(rects, grow + NODE_MARGIN)
    # a corner node is usable when it lies outside every grown rectangle
    local = np.abs(_local(corners, rects)) - (0.5 * rects[:, 3:5] + grow[:, None])[None]
    ok = ~(np.all(local < 0.0, axis=-1).any(axis=1))
    nodes = np.vstack([a, g, corners[ok]])
    n = len(nodes)
    h = np.hypot(*(nodes - g).T)
    cost = np.full(n, math.inf)
    cost[0] = 0.0
    prev = np.full(n, -1)
    closed = np.zeros(n, dtype=bool)
    heap = [(h[0], 0)]
    while heap:
        _, i = heapq.heappop(heap)
        if closed[i]:
            continue
        closed[i] = True
        if i == 1:
            break
        todo = np.nonzero(~closed)[0]
        step = np.hypot(*(nodes[todo] - nodes[i]).T)
        better = cost[i] + step < cost[todo]
        todo, step = todo[better], step[better]
        if len(todo) == 0:
            continue
        seen = segments_clear(nodes[i], nodes[todo], rects, grow)
        for j, s in zip(todo[seen], step[seen], strict=True):
            cost[j] = cost[i] + s
            prev[j] = i
            heapq.heappush(heap, (cost[j] + h[j], int(j)))
    if not math.isfinite(cost[1]):
        return [g.copy()]
    path, k = [], 1
    while k != 0:
        path.append(nodes[k].copy())
        k = int(prev[k])
    return path[::-1]
