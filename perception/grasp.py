"""Onboard grasp perception from the head camera (paper Sec. III-B, "Robot").

Detector boxes + instance masks (:mod:`anticipate.perception.detector`) -> the closest object's
point cloud from depth, in ``base_link`` (z up, z = 0 on the floor) ->

* tables (:func:`table_grasps_from_points`): tabletop plane by RANSAC, the top's 4 corners
  (minimum-area rectangle of the plane inliers) sorted counter-clockwise, the front edge = the
  edge whose midpoint is nearest the ``base_link`` origin, two grasp poses symmetric about its
  centre, ``grasp_half_spacing`` either side along the edge, ``grasp_inset`` inside the edge and
  ``grasp_below_top`` below the top surface;
* chairs (:func:`chair_grasps_from_points`): backrest points (above the seat height), a line fitted
  to their horizontal cross-section, two grasp poses symmetric about its centre, projected into
  the backrest cross-section (onto the fitted line) at the height of the top bar.

Grasp-frame convention (every 4x4 returned here, in ``base_link``): **z = approach direction**
(horizontal, from the robot into the object: into the table across its front edge, through the
backrest), **y = finger opening direction** (vertical: the fingers close on the tabletop's edge or
on the backrest's top bar from above and below), x = y cross z. ``left`` gets the grasp with the
larger ``base_link`` y.

Also returned: the object's pose in ``base_link`` for the base re-alignment before grasping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import PerceptionConfig
from anticipate.geometry import fold_pi, wrap_angle
from anticipate.perception.chairs import chair_pose_from_points, fit_backrest_line, split_backrest
from anticipate.perception.detector import Detection, Detector, SegmentationDetector
from anticipate.perception.pointcloud import frame_point_cloud
from anticipate.robot.interface import RGBDFrame

__all__ = [
    "GraspPerception",
    "grasp_frame",
    "fit_plane_ransac",
    "tabletop_corners",
    "front_edge",
    "table_grasps_from_points",
    "chair_grasps_from_points",
    "select_closest_object",
    "perceive_grasp",
]


@dataclass
class GraspPerception:
    """What onboard perception gives the grasp behaviours.

    Attributes:
        cls: ``table`` or ``chair``.
        object_pose: ``(x, y, theta)`` of the object in ``base_link`` (tables: theta in [0, pi);
            chairs: the facing direction).
        grasps: ``{"left": T, "right": T}`` grasp-frame poses (4x4) in ``base_link``.
        edge: ``(2, 3)`` end points of the grasped edge (table front edge / backrest line).
        corners: ``(4, 3)`` tabletop corners counter-clockwise (tables only).
        top_height: Tabletop top surface / backrest top bar height, m.
        n_points: Points of the object's cloud.
        object_hint: Detector's id of the object (simulation only).
    """

    cls: str
    object_pose: np.ndarray
    grasps: dict[str, np.ndarray]
    edge: np.ndarray
    corners: np.ndarray | None
    top_height: float
    n_points: int
    object_hint: str | None = None
    notes: list[str] = field(default_factory=list)


def grasp_frame(position: np.ndarray, approach: np.ndarray, opening: np.ndarray) -> np.ndarray:
    """4x4 grasp pose: z = ``approach``, y = ``opening`` (orthogonalised), x = y cross z."""
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(opening, float)
    y = y - (y @ z) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, np.asarray(position, float)
    return T


_RANSAC_SCORE_POINTS = 3000
"""Points a plane hypothesis is scored on in :func:`fit_plane_ransac`."""


def fit_plane_ransac(points: np.ndarray, threshold: float = 0.01, iterations: int = 100,
                     max_tilt: float = math.radians(15.0),
                     rng: np.random.Generator | None = None) -> tuple[np.ndarray, float, np.ndarray] | None:
    """RANSAC of a near-horizontal plane ``n . p = d`` then a least-squares refit on the inliers.

    Only planes within ``max_tilt`` of horizontal are hypotheses (a tabletop). Returns
    ``(normal (3,) with n_z > 0, d, inlier mask)`` or None with too few points.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 10:
        return None
    rng = rng or np.random.default_rng(0)
    # Hypotheses are scored on a random subsample (a close-up tabletop has ~10^5 points); the
    # winner's inliers are then taken from the whole cloud.
    sample = p if len(p) <= _RANSAC_SCORE_POINTS else p[rng.choice(len(p), _RANSAC_SCORE_POINTS, replace=False)]
    triples = np.stack([rng.choice(len(sample), 3, replace=False) for _ in range(iterations)])
    a, b, c3 = sample[triples[:, 0]], sample[triples[:, 1]], sample[triples[:, 2]]
    normals = np.cross(b - a, c3 - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    normals[ok] /= norms[ok, None]
    normals *= np.where(normals[:, 2:3] < 0, -1.0, 1.0)
    ok &= normals[:, 2] >= math.cos(max_tilt)
    if not ok.any():
        return None
    normals, offsets = normals[ok], np.einsum("ij,ij->i", normals[ok], a[ok])
    counts = (np.abs(sample @ normals.T - offsets) < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    best_mask = np.abs(p @ normals[best] - offsets[best]) < threshold
    q = p[best_mask]
    c = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - c, full_matrices=False)
    n = vt[-1]
    if n[2] < 0:
        n = -n
    full = np.zeros(len(np.asarray(points).reshape(-1, 3)), bool)
    finite = np.all(np.isfinite(np.asarray(points, float).reshape(-1, 3)), axis=1)
    inl = np.abs(p @ n - n @ c) < threshold
    full[np.flatnonzero(finite)[inl]] = True
    return n, float(n @ c), full


def tabletop_corners(top_points: np.ndarray) -> np.ndarray:
    """``(4, 3)`` corners of the minimum-area rectangle around the tabletop points, CCW.

    Their height is the points' mean height.
    """
    p = np.asarray(top_points, float)
    rect = cv2.minAreaRect(p[:, :2].astype(np.float32))
    box = cv2.boxPoints(rect).astype(float)
    c = box.mean(axis=0)
    order = np.argsort(np.arctan2(box[:, 1] - c[1], box[:, 0] - c[0]))
    box = box[order]
    return np.column_stack([box, np.full(4, float(p[:, 2].mean()))])


def front_edge(corners: np.ndarray, origin: ArrayLike = (0.0, 0.0)) -> tuple[int, int]:
    """Indices ``(i, i+1)`` of the rectangle edge whose midpoint is nearest ``origin`` (the robot)."""
    c = np.asarray(corners, float)[:, :2]
    mids = 0.5 * (c + np.roll(c, -1, axis=0))
    i = int(np.argmin(np.linalg.norm(mids - np.asarray(origin, float), axis=1)))
    return i, (i + 1) % 4


def _assign_arms(points: list[np.ndarray], frames: list[np.ndarray]) -> dict[str, np.ndarray]:
    order = np.argsort([-p[1] for p in points])
    return {"left": frames[order[0]], "right": frames[order[1]]}


def table_grasps_from_points(points: np.ndarray, cfg: PerceptionConfig,
                             rng: np.random.Generator | None = None) -> GraspPerception | None:
    """Table grasps from the table's points in ``base_link`` (see the module docstring)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 30:
        return None
    # the top is the highest large horizontal surface: fit on the upper points
    upper = pts[pts[:, 2] > np.percentile(pts[:, 2], 30) - 0.02]
    plane = fit_plane_ransac(upper, rng=rng)
    if plane is None:
        return None
    n, d, inl = plane
    top = upper[inl]
    if len(top) < 20:
        return None
    corners = tabletop_corners(top)
    i, j = front_edge(corners)
    a, b = corners[i, :2], corners[j, :2]
    e = b - a
    edge_len = float(np.linalg.norm(e))
    if edge_len < 0.1:
        return None
    e /= edge_len
    centre2 = corners[:, :2].mean(axis=0)
    mid = 0.5 * (a + b)
    inward = np.array([-e[1], e[0]])
    if inward @ (centre2 - mid) < 0:
        inward = -inward
    top_z = float(top[:, 2].mean())
    half = min(cfg.grasp_half_spacing, 0.45 * edge_len)
    approach = np.array([inward[0], inward[1], 0.0])
    positions, frames = [], []
    for s in (-1.0, 1.0):
        xy = mid + s * half * e + cfg.grasp_inset * inward
        pos = np.array([xy[0], xy[1], top_z - cfg.grasp_below_top])
        positions.append(pos)
        frames.append(grasp_frame(pos, approach, np.array([0.0, 0.0, 1.0])))
    # table pose: length along the longer side
    side0 = corners[1, :2] - corners[0, :2]
    side1 = corners[2, :2] - corners[1, :2]
    long_side = side0 if np.linalg.norm(side0) >= np.linalg.norm(side1) else side1
    yaw = fold_pi(math.atan2(long_side[1], long_side[0]))
    return GraspPerception(cls="table", object_pose=np.array([centre2[0], centre2[1], yaw]),
                           grasps=_assign_arms(positions, frames),
                           edge=np.array([[a[0], a[1], top_z], [b[0], b[1], top_z]]),
                           corners=corners, top_height=top_z, n_points=len(pts))


def chair_grasps_from_points(points: np.ndarray, cfg: PerceptionConfig,
                             size: tuple[float, float, float] | None = None) -> GraspPerception | None:
    """Chair grasps on the backrest's top bar from the chair's points in ``base_link``.

    The backrest is a vertical panel: fingers closing vertically (the table convention) would
    slide along it. Chair grasps therefore come **from above**: z = approach pointing down onto
    the top bar, y = finger opening horizontal, through the panel (along its normal, away from
    the robot), so the fingers close on the panel's two faces. The Cartesian approach's last
    step moves straight down onto the bar.
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    back, _ = split_backrest(pts, cfg.chair_seat_height)
    line = fit_backrest_line(back)
    if line is None:
        return None
    centre, d, extent = line
    top_z = float(np.percentile(back[:, 2], 98))
    # the top bar: the upper part of the backrest; its cross-section fixes the grasp depth
    bar = back[back[:, 2] > top_z - 0.08]
    if len(bar) < 5:
        bar = back
    n = np.array([-d[1], d[0]])
    if n @ centre < 0:
        n = -n  # approach away from the robot, through the backrest
    half = min(cfg.grasp_half_spacing, cfg.chair_grasp_half_fraction * extent)
    positions, frames = [], []
    for s in (-1.0, 1.0):
        xy = centre + s * half * d
        # project into the cross-section: the bar points near this lateral position set the depth
        t = (bar[:, :2] - centre) @ d
        near = np.abs(t - s * half) < 0.05
        if np.count_nonzero(near) >= 3:
            depth_off = float(np.mean((bar[near, :2] - centre) @ n))
            xy = xy + depth_off * n
        pos = np.array([xy[0], xy[1], top_z - 0.02])
        positions.append(pos)
        frames.append(grasp_frame(pos, np.array([0.0, 0.0, -1.0]), np.array([n[0], n[1], 0.0])))
    pose_res = chair_pose_from_points(pts, cfg, size)
    if pose_res is not None:
        pose = pose_res[0]
    else:
        # without seat points the facing is taken as toward the robot's far side
        c = centre + 0.5 * (size[0] if size else cfg.chair_depth) * (-n)
        pose = np.array([c[0], c[1], wrap_angle(math.atan2(-n[1], -n[0]))])
    e0 = np.array([*(centre - 0.5 * extent * d), top_z])
    e1 = np.array([*(centre + 0.5 * extent * d), top_z])
    return GraspPerception(cls="chair", object_pose=pose, grasps=_assign_arms(positions, frames),
                           edge=np.stack([e0, e1]), corners=None, top_height=top_z,
                           n_points=len(pts))


def select_closest_object(frame: RGBDFrame, detections: list[Detection],
                          classes: tuple[str, ...] = ("table", "chair"),
                          stride: int = 2) -> tuple[Detection, np.ndarray] | None:
    """The detection whose point cloud (in ``frame.frame_id``) is nearest the origin, with it."""
    best = None
    for det in detections:
        if det.cls not in classes:
            continue
        if det.mask.shape != np.asarray(frame.depth).shape:
            continue
        pts = frame_point_cloud(frame, det.mask, stride=stride)
        if len(pts) < 30:
            continue
        dist = float(np.median(np.hypot(pts[:, 0], pts[:, 1])))
        if best is None or dist < best[0]:
            best = (dist, det, pts)
    if best is None:
        return None
    return best[1], best[2]


def perceive_grasp(frame: RGBDFrame | None, cfg: PerceptionConfig, cls: str | None = None,
                   detector: Detector | None = None,
                   sizes: dict[str, tuple[float, float, float]] | None = None) -> GraspPerception | None:
    """Onboard grasp perception on one head-camera frame (``frame_id`` ``base_link``).

    Args:
        frame: The head camera's RGB-D frame.
        cfg: Perception parameters.
        cls: Only objects of this class (``table``/``chair``); None: the closest of either.
        detector: Instance detector (default: the simulator's segmentation).
        sizes: Object model sizes by hint (chairs use the seat depth).

    Returns:
        The closest object's :class:`GraspPerception`, or None when nothing graspable is seen.
    """
    if frame is None:
        return None
    detector = detector or SegmentationDetector()
    classes = (cls,) if cls else ("table", "chair")
    try:
        dets = detector.detect(frame)
        sel = select_closest_object(frame, dets, classes)
        if sel is None:
            return None
        det, _ = sel
        pts = frame_point_cloud(frame, det.mask, stride=1)
        if det.cls == "table":
            res = table_grasps_from_points(pts, cfg)
        else:
            res = chair_grasps_from_points(pts, cfg, (sizes or {}).get(det.object_hint or ""))
    except (cv2.error, np.linalg.LinAlgError, ValueError):
        return None
    if res is not None:
        res.object_hint = det.object_hint
    return res
