"""Table pose from one external camera view (paper Sec. III-B, "Smart Edge Sensor Network").

:func:`estimate_table_pose` chains the stages, one named function each; the stages live in
their own modules, this one holds the pipeline and its result :class:`TableDetection`:

1. :func:`~anticipate.perception.mask_quadrilateral.mask_outer_contour` - the tabletop instance
   mask's outer contour.
2. :func:`~anticipate.perception.mask_quadrilateral.douglas_peucker_vertices` - its
   Douglas-Peucker simplification.
3. :func:`~anticipate.perception.edge_lines.occluders_in_front` and
   :func:`~anticipate.perception.mask_quadrilateral.best_iou_quadrilateral` - the 4 of those
   vertices whose quadrilateral maximises the IoU with the mask (pixels of nearer instances not
   counted against it).
4. :func:`~anticipate.perception.edge_lines.fit_edge_lines`,
   :func:`~anticipate.perception.edge_lines.mark_occluded_edges`,
   :func:`~anticipate.perception.edge_lines.intersect_edge_lines` - each quadrilateral edge
   re-fitted to the contour points near it, edges along the image border or an occluder
   flagged, neighbouring lines intersected: 4 sub-pixel tabletop corner keypoints, and
   :func:`~anticipate.perception.edge_lines.reliable_corners` the ones not cut off.
5. :func:`~anticipate.perception.table_checks.estimate_tabletop_height` - the top-surface height:
   the model's resting height unless the instance's depth points put the top elsewhere (a table
   being carried is lifted); PnP, the outlier test and ICP then use the measured height.
6. :func:`~anticipate.perception.plane_pnp.ground_plane_pnp` - PnP restricted to
   ``(x, y, theta)`` on the plane of the tabletop, theta folded into [0, pi).
7. :func:`~anticipate.perception.table_checks.check_table_estimate` - outlier rejection: side
   lengths against the known size, RMS reprojection error, IoU of the quadrilateral (a merged
   blob of two tables fails here).
8. :func:`~anticipate.perception.table_checks.icp_refine_table` - 3-DoF ICP of the tabletop
   against the instance point cloud from depth (tables neither truncated nor occluded).
9. :func:`~anticipate.perception.table_checks.table_confidence` - a 0..1 confidence.

Masks cut by the image border (or by an occluder) give an estimate from the reliable corners and
edges only, with lower confidence, or nothing when fewer than two adjacent corners are reliable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.furniture import TABLE_SIZE
from anticipate.perception.detector import Detection
from anticipate.perception.edge_lines import (
    fit_edge_lines,
    intersect_edge_lines,
    mark_occluded_edges,
    occluders_in_front,
    reliable_corners,
)
from anticipate.perception.fusion import ObjectObservation
from anticipate.perception.mask_quadrilateral import (
    best_iou_quadrilateral,
    douglas_peucker_vertices,
    mask_outer_contour,
)
from anticipate.perception.plane_pnp import ground_plane_pnp
from anticipate.perception.pointcloud import frame_point_cloud
from anticipate.perception.table_checks import (
    check_table_estimate,
    estimate_tabletop_height,
    icp_refine_table,
    table_confidence,
)
from anticipate.robot.interface import RGBDFrame

__all__ = ["TableDetection", "estimate_table_pose", "detect_tables"]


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
    size: tuple[float, float, float] = TABLE_SIZE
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


def estimate_table_pose(mask: np.ndarray, frame: RGBDFrame, cfg: PerceptionConfig,
                        size: tuple[float, float, float] | None = None,
                        object_hint: str | None = None, use_icp: bool = True) -> TableDetection | None:
    """One table's pose from its tabletop instance mask in one external view (stages 1-9).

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
