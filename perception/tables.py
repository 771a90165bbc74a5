"""Table pose from one external camera view (paper Sec. III-B, "Smart Edge Sensor Network").

Pipeline, one named function per step (:func:`estimate_table_pose` chains them):

1. :func:`mask_outer_contour` - the tabletop instance mask's outer contour (``cv2.findContours``).
2. :func:`douglas_peucker_vertices` - Douglas-Peucker simplification (``cv2.approxPolyDP``).
3. :func:`best_iou_quadrilateral` - the 4 of those vertices whose quadrilateral maximises the IoU
   with the mask (exhaustive over the 4-subsets).
4. :func:`fit_edge_lines` / :func:`intersect_edge_lines` - each quadrilateral edge re-fitted to
   the contour points near it (``cv2.fitLine``), neighbouring lines intersected: 4 sub-pixel
   tabletop corner keypoints. :func:`mark_occluded_edges` flags edges where something nearer
   (another table, a person) borders the mask; edges along the image border are flagged too.
5. :func:`ground_plane_pnp` - PnP restricted to 3 DoF ``(x, y, theta)`` on the ground plane (the
   tabletop height is known): corner rays meet the plane ``z = h``, a 2D Procrustes fit of the
   known rectangle gives the start and the corner correspondence, Gauss-Newton on the corner
   reprojection error, then on the distances of the model's projected edges to the fitted edge
   lines (the slab's side faces, part of the tabletop mask, are modelled: on the edges facing
   the camera the silhouette is the slab's bottom edge); theta is folded into [0, pi).
6. :func:`check_table_estimate` - outlier rejection: side lengths against the known size, RMS
   reprojection error, IoU of the quadrilateral (a merged blob of two tables fails here).
   The tabletop height is the model's resting height unless :func:`estimate_tabletop_height`
   finds the top surface elsewhere in the instance's depth points (a table being carried is
   lifted): then PnP, the outlier test and ICP use the measured height.
7. :func:`icp_refine_table` - 3-DoF ICP of the tabletop mesh (a trimesh box's top face) against
   the instance point cloud from depth.
8. :func:`table_confidence` - a 0..1 confidence from the above.

Masks cut by the image border (or by an occluder) give an estimate from the reliable corners and
edges only, with lower confidence, or nothing when fewer than two adjacent corners are reliable.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.geometry import fold_pi, rectangle_corners, wrap_angle
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.perception.detector import Detection
from anticipate.perception.fusion import ObjectObservation
from anticipate.perception.icp import icp_se2, rectangle_closest_points, rigid_fit_2d
from anticipate.perception.pointcloud import (
    frame_point_cloud,
    intersect_rays_with_plane,
)

__all__ = [
    "TableDetection",
    "mask_outer_contour",
    "douglas_peucker_vertices",
    "best_iou_quadrilateral",
    "EdgeLine",
    "fit_edge_lines",
    "intersect_edge_lines",
    "mark_occluded_edges",
    "occluders_in_front",
    "refine_quadrilateral_edges",
    "visible_side_faces",
    "reliable_corners",
    "PlanePnPResult",
    "ground_plane_pnp",
    "check_table_estimate",
    "icp_refine_table",
    "estimate_tabletop_height",
    "table_confidence",
    "estimate_table_pose",
    "detect_tables",
]

_MIN_MASK_AREA = 150
_MAX_DP_VERTICES = 8
_IOU_SEARCH_SIDE = 128


@dataclass
class TableDetection:
    """One table estimated in one view.

    Attributes:
        pose: ``(x, y, theta)`` in the frame's parent frame (``map``), theta in [0, pi).
        corners_px: ``(4, 2)`` refined corner keypoints, counter-clockwise on the ground.
        reliable: ``(4,)`` bool, corners off the image border.
        confidence: 0..1.
        reproj_rms_px: RMS reprojection error of the reliable corners, px.
        iou: IoU of the best quadrilateral with the mask.
        truncated: The mask touches the image border.
        icp_applied: Whether ICP changed the pose.
        icp_rms: ICP residual, m (inf when not run).
        camera: Name of the camera.
        object_hint: Object id the detector knew (simulation only).
        size: ``(length, width, height)`` model used.
    """

    pose: np.ndarray
    corners_px: np.ndarray
    reliable: np.ndarray
    confidence: float
    reproj_rms_px: float
    iou: float
    truncated: bool
    icp_applied: bool = False
    icp_rms: float = float("inf")
    camera: str = ""
    object_hint: str | None = None
    size: tuple[float, float, float] = (1.6, 0.8, 0.75)
    side_error: float = 0.0
    top_height: float = float("nan")
    """Top-surface height used for PnP and ICP: the model's, or the measured one of a lifted
    table, m."""
    notes: list[str] = field(default_factory=list)

    def to_observation(self, stamp: float) -> ObjectObservation:
        """This estimate as a fusion input; its std grows as the confidence falls."""
        k = 1.0 / max(self.confidence, 0.05)
        return ObjectObservation(cls="table", pose=self.pose.copy(), confidence=self.confidence,
                                 size=self.size, stamp=stamp, object_hint=self.object_hint,
                                 camera=self.camera, sigma=0.01 * k, sigma_yaw=math.radians(0.5) * k)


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
    return v[list(best)].copy(), float(best_iou)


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


def _line_intersection(p1, d1, p2, d2) -> np.ndarray | None:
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


class _Projector:
    """Projection of ground-plane model points, with the camera transform computed once."""

    def __init__(self, intrinsics: CameraIntrinsics, camera_pose: np.ndarray):
        T = np.asarray(camera_pose, dtype=float)
        self.R = T[:3, :3].T
        self.t = -self.R @ T[:3, 3]
        self.f = np.array([intrinsics.fx, intrinsics.fy])
        self.c = np.array([intrinsics.cx, intrinsics.cy])

    def __call__(self, pose, local: np.ndarray, z) -> np.ndarray:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pts = np.empty((len(local), 3))
        pts[:, 0] = pose[0] + c * local[:, 0] - s * local[:, 1]
        pts[:, 1] = pose[1] + s * local[:, 0] + c * local[:, 1]
        pts[:, 2] = z
        pc = pts @ self.R.T + self.t
        zc = pc[:, 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.f * pc[:, :2] / zc + self.c
        uv[pc[:, 2] <= 1e-9] = np.nan
        return uv


@dataclass
class PlanePnPResult:
    """Outcome of :func:`ground_plane_pnp`.

    Attributes:
        pose: ``(x, y, theta)``, theta in [0, pi).
        rms_px: RMS reprojection error of the reliable corners, px.
        shift: Correspondence: model corner ``(i + shift) % 4`` is corner ``i`` below.
        ground: ``(4, 3)`` corner rays on the plane ``z = h``, counter-clockwise.
        corners_px: ``(4, 2)`` the corner pixels in that counter-clockwise order.
        reliable: ``(4,)`` the reliability flags in that order.
    """

    pose: np.ndarray
    rms_px: float
    shift: int
    ground: np.ndarray
    corners_px: np.ndarray
    reliable: np.ndarray


def _gauss_newton(residual, pose: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-damped Gauss-Newton over ``(x, y, theta)`` with a numeric Jacobian."""
    lam = 1e-3
    r = residual(pose)
    cost = float(r @ r)
    steps = np.array([1e-4, 1e-4, 1e-5])
    for _ in range(iterations):
        J = np.empty((len(r), 3))
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = steps[k]
            J[:, k] = (residual(pose + dp) - r) / steps[k]
        H = J.T @ J
        g = J.T @ r
        try:
            delta = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), g)
        except np.linalg.LinAlgError:
            break
        cand = pose + delta
        r_new = residual(cand)
        c_new = float(r_new @ r_new)
        if c_new < cost:
            pose, r, cost = cand, r_new, c_new
            lam *= 0.3
            if np.abs(delta).max() < 1e-7:
                break
        else:
            lam *= 10.0
    return pose, r


def visible_side_faces(pose: np.ndarray, length: float, width: float, shift: int,
                       camera_position: np.ndarray) -> np.ndarray:
    """``(4,)`` bool per image edge: the camera sees the slab's side face below that edge.

    There the silhouette's edge is the slab's bottom edge (``thickness`` lower than the top).
    """
    model = np.roll(rectangle_corners(np.zeros(3), length, width), -shift, axis=0)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = model @ np.array([[c, s], [-s, c]]) + pose[:2]
    centre = pose[:2]
    out = np.zeros(4, bool)
    for k in range(4):
        a, b = world[k], world[(k + 1) % 4]
        mid = 0.5 * (a + b)
        n_out = mid - centre
        out[k] = float(n_out @ (np.asarray(camera_position)[:2] - mid)) > 0.0
    return out


def ground_plane_pnp(corners_px: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: np.ndarray,
                     length: float, width: float, height: float,
                     reliable: np.ndarray | None = None,
                     edge_lines: list[EdgeLine] | None = None, thickness: float = 0.0,
                     iterations: int = 10) -> "PlanePnPResult | None":
    """PnP restricted to 3 DoF on the ground plane: the table pose from its corner keypoints.

    1. Each corner pixel's ray meets the plane ``z = height`` (the known tabletop height).
    2. The ground points are put counter-clockwise; the known rectangle's corners are fitted by 2D
       Procrustes (:func:`rigid_fit_2d`) for each of the 4 cyclic correspondences, over the
       reliable corners; the best fit gives the start and the correspondence.
    3. Gauss-Newton (Levenberg-damped, numeric Jacobian) on the pixel reprojection error of the
       reliable corners over ``(x, y, theta)``.
    4. With ``edge_lines``: Gauss-Newton on the distances of the model's projected edges (end
       points) to the fitted edge lines (edges cut by the image border left out). A tabletop slab
       of ``thickness`` shows its side faces on the edges facing the camera; there the silhouette
       is the slab's bottom edge, which the model then uses (:func:`visible_side_faces`).

    Args:
        corners_px: ``(4, 2)`` corner pixels in polygon order.
        intrinsics, camera_pose: The camera (``camera_pose`` in the ground plane's frame).
        length, width, height: Known tabletop size and top-surface height.
        reliable: ``(4,)`` bool, which corners to trust (default all); at least 3, or 2 adjacent.
        edge_lines: The 4 fitted edge lines (edge i from corner i to i+1), optional.
        thickness: Tabletop slab thickness, m.
        iterations: Gauss-Newton iterations per stage.

    Returns:
        A :class:`PlanePnPResult` (theta folded into [0, pi)); None when the rays miss the plane
        or too few corners are reliable.
    """
    px = np.asarray(corners_px, dtype=float).reshape(4, 2)
    rel = np.ones(4, bool) if reliable is None else np.asarray(reliable, bool).copy()
    lines = list(edge_lines) if edge_lines is not None else None
    ground = intersect_rays_with_plane(px, intrinsics, camera_pose, height)
    if not np.all(np.isfinite(ground)):
        return None
    xy = ground[:, :2]
    signed = 0.5 * float(np.dot(xy[:, 0], np.roll(xy[:, 1], -1)) - np.dot(xy[:, 1], np.roll(xy[:, 0], -1)))
    if signed < 0:
        order = np.array([0, 3, 2, 1])
        px, xy, ground, rel = px[order], xy[order], ground[order], rel[order]
        if lines is not None:
            lines = [lines[k] for k in (3, 2, 1, 0)]
    n_rel = int(rel.sum())
    if n_rel < 2:
        return None
    if n_rel == 2:
        i = np.flatnonzero(rel)
        if (i[1] - i[0]) % 4 not in (1, 3):
            return None  # diagonal corners leave a mirror ambiguity
    model = rectangle_corners(np.zeros(3), length, width)
    best = None
    for shift in range(4):
        m = np.roll(model, -shift, axis=0)
        pose = rigid_fit_2d(m[rel], xy[rel])
        if not np.all(np.isfinite(pose)):
            continue
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pred = m @ np.array([[c, s], [-s, c]]) + pose[:2]
        err = float(np.sum((pred[rel] - xy[rel]) ** 2))
        if best is None or err < best[0]:
            best = (err, shift, pose)
    if best is None:
        return None
    _, shift, pose = best
    model_ccw = np.roll(model, -shift, axis=0)
    target = px[rel]
    proj = _Projector(intrinsics, camera_pose)

    def corner_residual(p):
        r = (proj(p, model_ccw[rel], height) - target).ravel()
        return np.where(np.isfinite(r), r, 1e3)

    pose, r = _gauss_newton(corner_residual, pose, iterations)
    rms = math.sqrt(float(r @ r) / max(1, len(target)))
    cam_pos = np.asarray(camera_pose, float)[:3, 3]
    side = np.zeros(4, bool)
    if lines is not None:
        use = [k for k in range(4) if lines[k].usable and (rel[k] or rel[(k + 1) % 4])]
        if len(use) >= 2:
            idx = np.array(use)
            ends_local = np.concatenate([model_ccw[idx], model_ccw[(idx + 1) % 4]])
            normals = np.array([lines[k].normal for k in use])
            normals = np.concatenate([normals, normals])
            points = np.array([lines[k].point for k in use])
            points = np.concatenate([points, points])
            for _ in range(2):  # the visible faces depend on the pose: settle them
                side = visible_side_faces(pose, length, width, shift, cam_pos) if thickness > 0 \
                    else np.zeros(4, bool)
                z_edge = np.where(side[idx], height - thickness, height)
                z_ends = np.concatenate([z_edge, z_edge])

                def line_residual(p, z_ends=z_ends):
                    res = np.sum((proj(p, ends_local, z_ends) - points) * normals, axis=1)
                    return np.where(np.isfinite(res), res, 1e3)

                pose, r = _gauss_newton(line_residual, pose, iterations)
            rms = math.sqrt(float(r @ r) / max(1, len(r)))
    # corner heights for the side check: the silhouette corner lies on the lower edge where a
    # side face shows
    zc = np.array([height - 0.5 * thickness * (side[(k - 1) % 4] + side[k]) for k in range(4)])
    ground = np.array([intersect_rays_with_plane(px[k:k + 1], intrinsics, camera_pose, zc[k])[0]
                       for k in range(4)])
    out = np.array([pose[0], pose[1], fold_pi(pose[2])])
    return PlanePnPResult(out, rms, shift, ground, px, rel)


def check_table_estimate(ground_points: np.ndarray, reliable: np.ndarray, shift: int,
                         length: float, width: float, rms_px: float, iou: float,
                         cfg: PerceptionConfig) -> tuple[bool, float, str]:
    """Outlier rejection of one view's estimate.

    Rejects when the RMS reprojection error exceeds ``cfg.table_max_reproj_px``, when the IoU of
    the quadrilateral is below ``cfg.table_min_iou`` (a blob that is no quadrilateral, e.g. two
    tables merged), or when a measured side between two reliable corners differs from the known
    side by more than ``cfg.table_side_tolerance`` (relative).

    Returns:
        ``(ok, worst relative side error, reason)``.
    """
    if not np.isfinite(rms_px) or rms_px > cfg.table_max_reproj_px:
        return False, float("inf"), f"reprojection {rms_px:.1f} px"
    if iou < cfg.table_min_iou:
        return False, float("inf"), f"iou {iou:.2f}"
    worst = 0.0
    for i in range(4):
        j = (i + 1) % 4
        if not (reliable[i] and reliable[j]):
            continue
        measured = float(np.linalg.norm(ground_points[j, :2] - ground_points[i, :2]))
        expected = length if (i + shift) % 2 == 0 else width
        worst = max(worst, abs(measured - expected) / expected)
    if worst > cfg.table_side_tolerance:
        return False, worst, f"side error {worst:.2f}"
    return True, worst, ""


def icp_refine_table(pose: np.ndarray, points_world: np.ndarray, length: float, width: float,
                     height: float, iterations: int, max_shift: float = 0.08,
                     max_turn: float = math.radians(4.0)):
    """3-DoF ICP of the tabletop mesh's top surface against the instance point cloud.

    The cloud's points within 5 cm of the tabletop height are projected on the ground plane and
    matched by :func:`anticipate.perception.icp.icp_se2` to their exact closest points on the
    top face of the tabletop box (:func:`~anticipate.perception.icp.rectangle_closest_points`;
    the KD-tree over :func:`~anticipate.perception.icp.box_top_surface_points` gives the same
    result, slower). The refinement is kept only when it
    converges with most points matched and stays near the PnP pose (ICP on a partly seen,
    featureless surface can slide; PnP then stays).

    Returns:
        ``(pose, applied, rms)``.
    """
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    top = pts[np.abs(pts[:, 2] - height) < 0.05]
    if len(top) < 30:
        return pose, False, float("inf")
    if len(top) > 400:
        top = top[np.linspace(0, len(top) - 1, 400).astype(int)]
    res = icp_se2(None, None, top[:, :2], pose, iterations=iterations, max_corr=0.08,
                  closest=rectangle_closest_points(length, width))
    dpos = float(np.hypot(*(res.pose[:2] - pose[:2])))
    dyaw = abs(wrap_angle(res.pose[2] - pose[2]))
    if res.inlier_fraction < 0.8 or dpos > max_shift or dyaw > max_turn or not np.isfinite(res.rms):
        return pose, False, res.rms
    return np.array([res.pose[0], res.pose[1], fold_pi(res.pose[2])]), True, res.rms


def estimate_tabletop_height(points_world: np.ndarray, nominal: float, thickness: float,
                             tolerance: float, min_points: int = 30) -> float:
    """The tabletop's top-surface height from the instance point cloud, or ``nominal``.

    The mask holds the top surface and the slab's visible side faces (up to ``thickness``
    lower); the points above the cloud's median minus the thickness are mostly the top, and
    their median is its height (for a tilted, carried table: the height at about its centre).
    A measured height within ``tolerance`` of ``nominal`` is the resting table: ``nominal`` is
    returned so that depth noise does not perturb the resting case. Too few valid points also
    give ``nominal``.

    Args:
        points_world: ``(N, 3)`` instance points in ``map`` (NaN rows ignored).
        nominal: The model's resting top height, m.
        thickness: Slab thickness, m.
        tolerance: Deviation below which the nominal height stands, m.
        min_points: Fewest valid points for a measurement.

    Returns:
        Height of the top surface, m.
    """
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    z = pts[np.all(np.isfinite(pts), axis=1), 2]
    if len(z) < min_points:
        return float(nominal)
    top = z[z >= float(np.median(z)) - max(thickness, 0.01)]
    if len(top) < min_points:
        return float(nominal)
    measured = float(np.median(top))
    if abs(measured - nominal) <= tolerance:
        return float(nominal)
    return measured


def table_confidence(rms_px: float, iou: float, side_error: float, truncated: bool,
                     n_reliable: int, cfg: PerceptionConfig) -> float:
    """0..1 confidence of a view's estimate: reprojection, IoU and side-length agreement, and
    halved for a table cut by the image border (scaled by its share of reliable corners)."""
    conf = math.exp(-(rms_px / cfg.table_max_reproj_px) ** 2)
    conf *= max(0.0, (iou - cfg.table_min_iou) / max(1e-6, 1.0 - cfg.table_min_iou)) ** 0.5
    conf *= math.exp(-(side_error / cfg.table_side_tolerance) ** 2)
    if truncated:
        conf *= 0.5 * n_reliable / 4.0
    return float(np.clip(conf, 0.0, 1.0))


def estimate_table_pose(mask: np.ndarray, frame: RGBDFrame, cfg: PerceptionConfig,
                        size: tuple[float, float, float] | None = None,
                        object_hint: str | None = None, use_icp: bool = True) -> TableDetection | None:
    """One table's pose from its tabletop instance mask in one external view (steps 1-8).

    Args:
        mask: ``(H, W)`` boolean tabletop mask.
        frame: The RGB-D frame (intrinsics, camera pose in ``map``, depth for ICP).
        cfg: Perception parameters.
        size: ``(length, width, height)`` of the table model (default: the config's).
        object_hint: Object id from the detector, carried along.
        use_icp: Run the ICP refinement against the depth.

    Returns:
        A :class:`TableDetection`, or None for an empty/tiny mask, a blob that is no table, or
        an estimate that fails the outlier tests.
    """
    L, W, H = size if size is not None else (cfg.table_length, cfg.table_width, cfg.table_height)
    m = np.asarray(mask)
    if m.ndim != 2 or m.shape != (frame.intrinsics.height, frame.intrinsics.width):
        return None
    contour = mask_outer_contour(m)
    if contour is None:
        return None
    vertices = douglas_peucker_vertices(contour, cfg.dp_epsilon_frac)
    in_front = occluders_in_front(m, frame.segmentation, frame.depth)
    quad, iou = best_iou_quadrilateral(vertices, m, in_front)
    if quad is None:
        return None
    h_img, w_img = m.shape
    lines = fit_edge_lines(quad, contour, (w_img, h_img), pixel_edge_offset=cfg.mask_edge_offset_px,
                           border_margin=cfg.table_border_margin_px)
    mark_occluded_edges(lines, m, frame.segmentation, frame.depth, others=in_front)
    corners = intersect_edge_lines(lines, quad)
    rows = np.flatnonzero(m.any(axis=1))
    cols = np.flatnonzero(m.any(axis=0))
    truncated = bool(rows[0] == 0 or cols[0] == 0 or rows[-1] == h_img - 1 or cols[-1] == w_img - 1)
    rel = reliable_corners(corners, frame.intrinsics, cfg.table_border_margin_px)
    if truncated:
        # Corners on a border-hugging quadrilateral edge are where the image cut the table.
        margin = cfg.table_border_margin_px
        rel &= reliable_corners(quad, frame.intrinsics, margin)
    occluded = any(ln.occluded for ln in lines)
    for k, ln in enumerate(lines):
        if ln.occluded:  # a corner on an occluded edge is where the occluder cuts the table
            rel[k] = rel[(k + 1) % 4] = False
    cloud = None
    top_h = H
    if frame.depth is not None and cfg.table_height_tolerance > 0:
        cloud = frame_point_cloud(frame, m > 0, stride=2)
        top_h = estimate_tabletop_height(cloud, H, cfg.table_top_thickness,
                                         cfg.table_height_tolerance)
    fit = ground_plane_pnp(corners, frame.intrinsics, frame.camera_pose, L, W, top_h, reliable=rel,
                           edge_lines=lines, thickness=cfg.table_top_thickness)
    if fit is None:
        return None
    pose, rms, shift, ground = fit.pose, fit.rms_px, fit.shift, fit.ground
    corners, rel = fit.corners_px, fit.reliable
    ok, side_err, reason = check_table_estimate(ground, rel, shift, L, W, rms, iou, cfg)
    if not ok:
        return None
    icp_applied, icp_rms = False, float("inf")
    if use_icp and not truncated and not occluded:
        if cloud is None:
            cloud = frame_point_cloud(frame, m > 0, stride=2)
        pose, icp_applied, icp_rms = icp_refine_table(pose, cloud, L, W, top_h, cfg.icp_iters)
    conf = table_confidence(rms, iou, side_err, truncated or occluded, int(rel.sum()), cfg)
    return TableDetection(pose=pose, corners_px=corners, reliable=rel, confidence=conf,
                          reproj_rms_px=rms, iou=iou, truncated=truncated,
                          icp_applied=icp_applied, icp_rms=icp_rms, camera=frame.camera,
                          object_hint=object_hint, size=(L, W, H), side_error=side_err,
                          top_height=top_h)


def detect_tables(frame: RGBDFrame, detections: list[Detection], cfg: PerceptionConfig,
                  sizes: dict[str, tuple[float, float, float]] | None = None,
                  use_icp: bool = True) -> list[TableDetection]:
    """Every table estimate of one view: :func:`estimate_table_pose` per ``table`` detection.

    ``sizes`` maps an object hint to its model size (the scene's furniture models); others use
    the config's table size. Never raises on bad masks or depth: those tables are skipped.
    """
    out: list[TableDetection] = []
    for det in detections:
        if det.cls != "table":
            continue
        size = (sizes or {}).get(det.object_hint or "") or (sizes or {}).get(det.cls)
        try:
            est = estimate_table_pose(det.mask, frame, cfg, size=size,
                                      object_hint=det.object_hint, use_icp=use_icp)
        except (cv2.error, np.linalg.LinAlgError, ValueError):
            est = None
        if est is not None:
            out.append(est)
    return out
