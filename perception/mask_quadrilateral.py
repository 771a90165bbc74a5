"""A tabletop's quadrilateral from its instance mask: outer contour, Douglas-Peucker, max IoU.

:func:`mask_outer_contour` takes the mask's largest outer contour (``cv2.findContours``),
:func:`douglas_peucker_vertices` simplifies it (``cv2.approxPolyDP``) and
:func:`best_iou_quadrilateral` picks the 4 of those vertices whose quadrilateral overlaps the mask
best, exhaustively over the 4-subsets.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np

__all__ = ["mask_outer_contour", "douglas_peucker_vertices", "best_iou_quadrilateral"]

_MIN_MASK_AREA = 150
_MAX_DP_VERTICES = 8
_IOU_SEARCH_SIDE = 128


def mask_outer_contour(mask: np.ndarray, min_area: int = _MIN_MASK_AREA) -> np.ndarray | None:
    """The largest outer contour ``(N, 2)`` (u, v) of a boolean mask, or None if too small/empty."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        return None
    m8 = (m > 0).astype(np.uint8)
    if int(m8.sum()) < min_area:
        return None
    contours, _ = cv2.findContours(m8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    c = max(contours, key=cv2.contourArea)
    if len(c) < 4:
        return None
    return c.reshape(-1, 2)


def douglas_peucker_vertices(contour: np.ndarray, epsilon_frac: float,
                             max_vertices: int = _MAX_DP_VERTICES) -> np.ndarray:
    """Douglas-Peucker polygon ``(M, 2)`` of a closed contour, with at most ``max_vertices``.

    The epsilon starts at ``epsilon_frac`` of the perimeter and grows until the polygon is small
    enough for the exhaustive 4-subset search of :func:`best_iou_quadrilateral`.
    """
    c = np.asarray(contour, dtype=np.int32).reshape(-1, 1, 2)
    perimeter = cv2.arcLength(c, True)
    eps = max(epsilon_frac * perimeter, 0.5)
    poly = cv2.approxPolyDP(c, eps, True).reshape(-1, 2)
    while len(poly) > max_vertices:
        eps *= 1.5
        poly = cv2.approxPolyDP(c, eps, True).reshape(-1, 2)
    if len(poly) < 4:
        hull = cv2.convexHull(c).reshape(-1, 2)
        poly = hull if len(hull) >= 4 else poly
        while len(poly) > max_vertices:
            eps *= 1.5
            poly = cv2.approxPolyDP(hull.reshape(-1, 1, 2), eps, True).reshape(-1, 2)
    return poly.astype(float)


def best_iou_quadrilateral(vertices: np.ndarray, mask: np.ndarray,
                           ignore: np.ndarray | None = None) -> tuple[np.ndarray | None, float]:
    """The 4 of ``vertices`` (kept in contour order) whose quadrilateral best overlaps ``mask``.

    Exhaustive search over the 4-subsets; the IoU is computed on the mask's bounding box scaled
    down to at most 128 px a side (the ranking of candidates does not need full resolution).
    Quadrilateral pixels on ``ignore`` (occluders in front of the table) are not counted against
    it: the table may well continue behind them.

    Returns:
        ``(quad (4, 2), iou)``, or ``(None, 0.0)`` with fewer than 4 vertices.
    """
    v = np.asarray(vertices, dtype=float)
    if len(v) < 4:
        return None, 0.0
    m = np.asarray(mask) > 0
    rows = np.flatnonzero(m.any(axis=1))
    cols = np.flatnonzero(m.any(axis=0))
    if len(rows) == 0:
        return None, 0.0
    u0, u1, v0, v1 = cols[0], cols[-1], rows[0], rows[-1]
    pad = 2
    u0, v0 = max(u0 - pad, 0), max(v0 - pad, 0)
    roi = m[v0:v1 + pad + 1, u0:u1 + pad + 1]
    scale = min(1.0, _IOU_SEARCH_SIDE / max(roi.shape))
    size = (max(1, int(round(roi.shape[1] * scale))), max(1, int(round(roi.shape[0] * scale))))
    if scale < 1.0:
        small = cv2.resize(roi.astype(np.uint8), size, interpolation=cv2.INTER_AREA) > 0
    else:
        small = roi
    counted = None
    if ignore is not None and np.asarray(ignore).shape == m.shape:
        ig = np.asarray(ignore, bool)[v0:v1 + pad + 1, u0:u1 + pad + 1]
        if ig.any():
            if scale < 1.0:
                ig = cv2.resize(ig.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
            counted = ~ig | small
    mask_area = float(np.count_nonzero(small))
    canvas = np.zeros(small.shape, np.uint8)
    local = (v - np.array([u0, v0])) * scale
    shift = 4
    pts_fixed = np.round(local * (1 << shift)).astype(np.int32)
    best_iou, best = -1.0, None
    for idx in itertools.combinations(range(len(v)), 4):
        canvas[:] = 0
        cv2.fillPoly(canvas, [pts_fixed[list(idx)].reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8,
                     shift=shift)
        poly = canvas.astype(bool)
        inter = float(np.count_nonzero(poly & small))
        n_poly = float(np.count_nonzero(poly if counted is None else poly & counted))
        union = mask_area + n_poly - inter
        iou = inter / union if union > 0 else 0.0
        if iou > best_iou:
            best_iou, best = iou, idx
    assert best is not None  # (4 or more vertices: at least one subset scored)
    return v[list(best)].copy(), float(best_iou)
