"""A tabletop quadrilateral's edges re-fitted to the mask contour, their occlusion, the corners.

:func:`fit_edge_lines` re-fits each quadrilateral edge to the contour points near it
(``cv2.fitLine``) and flags edges along the image border; :func:`mark_occluded_edges` flags
edges where something nearer (another table, a person, :func:`occluders_in_front`) borders the
mask; :func:`intersect_edge_lines` intersects neighbouring lines into 4 sub-pixel corner
keypoints and :func:`reliable_corners` tells which of them the image border did not cut.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from anticipate.robot.interface import CameraIntrinsics

__all__ = [
    "EdgeLine",
    "occluders_in_front",
    "fit_edge_lines",
    "mark_occluded_edges",
    "intersect_edge_lines",
    "refine_quadrilateral_edges",
    "reliable_corners",
]


def occluders_in_front(mask: np.ndarray, segmentation: np.ndarray | None,
                       depth: np.ndarray | None, margin: float = 0.03) -> np.ndarray | None:
    """Pixels of other instances nearer than the table's farthest pixel (what may hide it), or
    None without a segmentation. Without depth every other instance counts."""
    if segmentation is None:
        return None
    seg = np.asarray(segmentation)
    m = np.asarray(mask) > 0
    if seg.shape != m.shape:
        return None
    out = np.zeros(m.shape, bool)
    rows = np.flatnonzero(m.any(axis=1))
    if len(rows) == 0:
        return out
    cols = np.flatnonzero(m.any(axis=0))
    pad = 4  # only the mask's neighbourhood matters (the IoU search works on its bounding box)
    v0, v1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, m.shape[0])
    u0, u1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, m.shape[1])
    mr = m[v0:v1, u0:u1]
    other = (seg[v0:v1, u0:u1] > 0) & ~mr
    if depth is not None and np.asarray(depth).shape == m.shape:
        d = np.asarray(depth, dtype=float)[v0:v1, u0:u1]
        dm = d[mr]
        dm = dm[np.isfinite(dm) & (dm > 0)]
        if len(dm):
            with np.errstate(invalid="ignore"):
                other &= ~(np.isfinite(d) & (d > 0) & (d > dm.max() + margin))
    out[v0:v1, u0:u1] = other
    return out


def _line_intersection(p1: np.ndarray, d1: np.ndarray, p2: np.ndarray,
                       d2: np.ndarray) -> np.ndarray | None:
    """Where the lines ``p1 + s d1`` and ``p2 + t d2`` meet, or None when they are parallel."""
    a = np.array([[d1[0], -d2[0]], [d1[1], -d2[1]]])
    if abs(np.linalg.det(a)) < 1e-9:
        return None
    s = np.linalg.solve(a, np.asarray(p2) - np.asarray(p1))
    return np.asarray(p1) + s[0] * np.asarray(d1)


@dataclass
class EdgeLine:
    """A quadrilateral edge re-fitted to the mask contour, in pixels.

    Attributes:
        point: ``(2,)`` a point on the line.
        direction: ``(2,)`` unit direction (from the edge's first corner to its second).
        support: Contour points the line was fitted to.
        on_border: The support lies mostly on the image border (the image cut the table here:
            the line is no table edge).
        occluded: Something nearer borders the edge (another table, a person): the contour
            there is the occluder's outline (:func:`mark_occluded_edges`).
        support_points: ``(S, 2)`` the contour points fitted.
    """

    point: np.ndarray
    direction: np.ndarray
    support: int
    on_border: bool = False
    occluded: bool = False
    support_points: np.ndarray | None = None

    @property
    def usable(self) -> bool:
        """A true, unoccluded table edge with enough contour support."""
        return not self.on_border and not self.occluded and self.support >= 5

    @property
    def normal(self) -> np.ndarray:
        """``(2,)`` the direction turned by +90 degrees (its side depends on the direction)."""
        return np.array([-self.direction[1], self.direction[0]])


def fit_edge_lines(quad: np.ndarray, contour: np.ndarray, image_size: tuple[int, int] | None = None,
                   band_frac: float = 0.04, min_band_px: float = 2.0,
                   pixel_edge_offset: float = 0.0, border_margin: float = 2.0) -> list[EdgeLine]:
    """Each quadrilateral edge re-fitted to the contour points near it (``cv2.fitLine``, Huber).

    The contour points within a band of the edge, away from its two ends, are fitted; the line is
    moved outward by ``pixel_edge_offset`` pixels (contour points are the centres of the
    outermost mask pixels: half a pixel inside the true boundary for a pixel-centre rasteriser).
    An edge with too few contour points keeps the quadrilateral's own edge.
    """
    q = np.asarray(quad, dtype=float)
    c = np.asarray(contour, dtype=float).reshape(-1, 2)
    centre = q.mean(axis=0)
    lines: list[EdgeLine] = []
    for i in range(4):
        a, b = q[i], q[(i + 1) % 4]
        e = b - a
        length = float(np.linalg.norm(e))
        if length < 1e-6:
            lines.append(EdgeLine(a.copy(), np.array([1.0, 0.0]), 0))
            continue
        d = e / length
        n = np.array([-d[1], d[0]])
        rel = c - a
        t = rel @ d
        off = rel @ n
        band = max(min_band_px, band_frac * length)
        sel = (np.abs(off) < band) & (t > 0.1 * length) & (t < 0.9 * length)
        p0, dir_ = a, d
        pts = c[sel]
        if len(pts) >= 5:
            fit = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
            dir_ = np.array([fit[0], fit[1]], dtype=float)
            p0 = np.array([fit[2], fit[3]], dtype=float)
            if dir_ @ d < 0:
                dir_ = -dir_
        on_border = False
        if image_size is not None and len(pts):
            w, h = image_size
            near_border = ((pts[:, 0] < border_margin) | (pts[:, 0] > w - 1 - border_margin)
                           | (pts[:, 1] < border_margin) | (pts[:, 1] > h - 1 - border_margin))
            on_border = bool(near_border.mean() > 0.5)
        normal = np.array([-dir_[1], dir_[0]])
        if normal @ (p0 - centre) < 0:
            normal = -normal
        lines.append(EdgeLine(p0 + pixel_edge_offset * normal, dir_, int(len(pts)), on_border,
                              support_points=pts))
    return lines


def mark_occluded_edges(lines: list[EdgeLine], mask: np.ndarray, segmentation: np.ndarray | None,
                        depth: np.ndarray | None, offset_px: float = 2.5,
                        depth_margin: float = 0.03, fraction: float = 0.3,
                        others: np.ndarray | None = None) -> None:
    """Flags edges along which another instance is in front of the table (in place).

    Just outside each edge's support points, a pixel of another instance whose depth is nearer
    than the table's just inside (or without valid depth) is an occluder; an edge where more than
    ``fraction`` of the points are so bordered is ``occluded``. Two touching tables: the far one's
    near edge is the near one's outline, not its own. ``others`` (the pixels of other instances,
    e.g. from :func:`occluders_in_front`) saves recomputing them from ``segmentation``.
    """
    if segmentation is None:
        return
    seg = np.asarray(segmentation)
    m = np.asarray(mask) > 0
    if seg.shape != m.shape:
        return
    other = others if others is not None and np.shape(others) == m.shape else (seg > 0) & ~m
    h, w = m.shape
    d = None if depth is None else np.asarray(depth, dtype=float)
    centre = np.mean([ln.point for ln in lines], axis=0)
    for ln in lines:
        pts = ln.support_points
        if pts is None or len(pts) == 0:
            continue
        n = ln.normal
        if n @ (ln.point - centre) < 0:
            n = -n
        out = np.round(pts + offset_px * n).astype(int)
        inn = np.round(pts - offset_px * n).astype(int)
        ok = ((out[:, 0] >= 0) & (out[:, 0] < w) & (out[:, 1] >= 0) & (out[:, 1] < h)
              & (inn[:, 0] >= 0) & (inn[:, 0] < w) & (inn[:, 1] >= 0) & (inn[:, 1] < h))
        if not ok.any():
            continue
        out, inn = out[ok], inn[ok]
        occ = other[out[:, 1], out[:, 0]]
        if d is not None and d.shape == m.shape:
            do = d[out[:, 1], out[:, 0]]
            di = d[inn[:, 1], inn[:, 0]]
            with np.errstate(invalid="ignore"):
                nearer = ~(np.isfinite(do) & (do > 0) & np.isfinite(di) & (di > 0)) | (do < di - depth_margin)
            occ &= nearer
        ln.occluded = bool(occ.mean() > fraction)


def intersect_edge_lines(lines: list[EdgeLine], quad: np.ndarray) -> np.ndarray:
    """Corners ``(4, 2)``: neighbouring edge lines intersected (corner i = edges i-1 and i); a
    corner whose intersection jumps implausibly far keeps the quadrilateral's vertex."""
    q = np.asarray(quad, dtype=float)
    out = q.copy()
    diag = float(np.linalg.norm(q.max(axis=0) - q.min(axis=0)))
    for i in range(4):
        lp, lc = lines[(i - 1) % 4], lines[i]
        x = _line_intersection(lp.point, lp.direction, lc.point, lc.direction)
        if x is not None and np.linalg.norm(x - q[i]) < 0.15 * diag:
            out[i] = x
    return out


def refine_quadrilateral_edges(quad: np.ndarray, contour: np.ndarray,
                               band_frac: float = 0.04, min_band_px: float = 2.0,
                               pixel_edge_offset: float = 0.0) -> np.ndarray:
    """Sub-pixel corners: :func:`fit_edge_lines` then :func:`intersect_edge_lines`."""
    lines = fit_edge_lines(quad, contour, None, band_frac, min_band_px, pixel_edge_offset)
    return intersect_edge_lines(lines, quad)


def reliable_corners(corners_px: np.ndarray, intrinsics: CameraIntrinsics,
                     margin_px: float) -> np.ndarray:
    """``(4,)`` bool: corners at least ``margin_px`` inside the image (not cut by its border)."""
    c = np.asarray(corners_px, dtype=float)
    return ((c[:, 0] >= margin_px) & (c[:, 0] <= intrinsics.width - 1 - margin_px)
            & (c[:, 1] >= margin_px) & (c[:, 1] <= intrinsics.height - 1 - margin_px))
