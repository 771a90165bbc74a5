"""Walks of a simulated person round the furniture: a shortest path on a visibility graph.

Pure numpy (no simulator): people here do not push tables or chairs out of their way, so a walk
from ``start`` to ``goal`` passes the furniture's footprints, grown by the body's clearance, at
their corners (:func:`plan_walk`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import point_in_polygon, rectangle_corners

__all__ = ["BODY_CLEARANCE", "segment_hits_polygon", "plan_walk"]

BODY_CLEARANCE = 0.4
"""A walking person keeps its root this far from the furniture it walks round (body radius
0.25 m and a margin), m: people here do not push furniture out of their way."""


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


def plan_walk(start: ArrayLike, goal: ArrayLike, footprints: Sequence[np.ndarray],
              clearance: float = BODY_CLEARANCE) -> list[np.ndarray]:
    """A short walk from ``start`` to ``goal`` round rectangular furniture (visibility graph).

    Args:
        start: ``(x, y)``.
        goal: ``(x, y)``.
        footprints: Each piece of furniture as ``(pose (3,), length, width)`` packed in an array
            ``[x, y, theta, length, width]``.
        clearance: Distance kept from every footprint, m. A footprint that already contains the
            start or the goal (the person stands right at it) is only kept out of by a tenth of
            that, so it can walk away from or up to it.

    Returns:
        The waypoints after ``start``, ending with ``goal`` (just ``[goal]`` when the straight
        line is clear or no way round is found).
    """
    a = np.asarray(start, dtype=float)[:2]
    g = np.asarray(goal, dtype=float)[:2]
    blocks: list[np.ndarray] = []
    nodes: list[np.ndarray] = [a, g]
    for f in footprints:
        f = np.asarray(f, dtype=float)
        pose, length, width = f[:3], float(f[3]), float(f[4])
        poly = rectangle_corners(pose, length + 2 * clearance, width + 2 * clearance)
        if point_in_polygon(a, poly) or point_in_polygon(g, poly):
            small = 0.1 * clearance
            blocks.append(rectangle_corners(pose, length + 2 * small, width + 2 * small))
            continue
        blocks.append(poly)
        # corner nodes a little outside the kept-out rectangle, so legs between them are clear
        nodes.extend(rectangle_corners(pose, length + 2 * clearance + 0.1, width + 2 * clearance + 0.1))

    def clear(p: np.ndarray, q: np.ndarray) -> bool:
        return not any(segment_hits_polygon(p, q, poly) for poly in blocks)

    if clear(a, g):
        return [g]
    usable = [0, 1] + [i for i in range(2, len(nodes))
                       if not any(point_in_polygon(nodes[i], poly) for poly in blocks)]
    dist = {i: math.inf for i in usable}
    prev: dict[int, int] = {}
    dist[0] = 0.0
    todo = set(usable)
    while todo:
        i = min(todo, key=lambda k: dist[k])
        if dist[i] == math.inf or i == 1:
            break
        todo.discard(i)
        for j in todo:
            step = float(np.hypot(*(nodes[j] - nodes[i])))
            if dist[i] + step < dist[j] and clear(nodes[i], nodes[j]):
                dist[j] = dist[i] + step
                prev[j] = i
    if dist[1] == math.inf:
        return [g]
    path, k = [], 1
    while k != 0:
        path.append(nodes[k].copy())
        k = prev[k]
    return path[::-1]
