"""The robot seen from outside: its SE(2) pose from keypoints on its body (paper Sec. III-B).

Keypoints on the robot are detected in the external views like a person's joints
(:class:`~anticipate.perception.keypoint_views.KeypointView`) and triangulated. Their reference
positions in ``base_link`` come from the robot's kinematic model at the joint configuration the
robot reports: fixed ones on the base and articulated ones (torso top, head) that move with the
joints (the paper's extension of Bultmann et al. 2023). :func:`robot_pose_from_keypoints` fits
the SE(2) pose by weighted 2D Procrustes of the reference points onto the triangulated ones,
with a covariance from the residuals, :func:`refine_pose_multiview` refines it on the pixels of
every view (Huber-weighted) and :func:`robot_pose_from_views` chains both and drops views that
do not agree with the others (:func:`view_residuals_px`). The fits are filtered over time by
:class:`~anticipate.perception.robot_pose_tracker.RobotPoseTracker`.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np

from anticipate.geometry import wrap_angle
from anticipate.perception.icp import rigid_fit_2d
from anticipate.perception.keypoint_views import KeypointView, ViewBatch
from anticipate.perception.triangulation import triangulate_batch
from anticipate.robot.interface import CameraIntrinsics

__all__ = ["RobotPoseFit", "robot_pose_from_keypoints", "refine_pose_multiview", "view_residuals_px",
           "robot_pose_from_views"]


@dataclass
class RobotPoseFit:
    """One SE(2) robot pose measurement.

    Attributes:
        pose: ``(x, y, theta)`` in ``map``.
        covariance: ``(3, 3)``.
        n_keypoints: Keypoints used.
        rms: RMS ground-plane residual, m.
        n_views: Views used (0 for a fit from 3D points alone).
        rejected_views: Views dropped as outliers.
    """

    pose: np.ndarray
    covariance: np.ndarray
    n_keypoints: int
    rms: float
    n_views: int = 0
    rejected_views: tuple[str, ...] = ()


def robot_pose_from_keypoints(observed: np.ndarray, reference: np.ndarray,
                              weights: np.ndarray | None = None, min_keypoints: int = 3,
                              sigma_floor: float = 0.01) -> RobotPoseFit | None:
    r"""SE(2) pose by 2D Procrustes of reference keypoints (``base_link``) onto observed (``map``).

    Only the ground-plane coordinates enter (the height is known from the model). The covariance
    is the Gauss-Newton one, with :math:`\tilde w_i = w_i / \bar w` the normalised weights, the
    ground-plane residuals :math:`r_i` of the :math:`n` keypoints and :math:`J` the Jacobian of
    the predicted points w.r.t. ``(x, y, theta)``:

    .. math:: \Sigma = \sigma^2 \big(J^T \tilde W J\big)^{-1}, \qquad
              \sigma = \max\Big(\sigma_{floor}, \sqrt{\textstyle\sum_i \tilde w_i \lVert r_i \rVert^2
              / (2n - 3)}\Big)

    Args:
        observed: ``(K, 3)`` triangulated keypoints in ``map``, NaN rows where unseen.
        reference: ``(K, 3)`` the same keypoints in ``base_link`` at the current joints.
        weights: ``(K,)`` optional weights (e.g. number of views).
        min_keypoints: Fewer valid keypoints give None.
    """
    obs = np.asarray(observed, float)
    ref = np.asarray(reference, float)
    if obs.shape != ref.shape or obs.ndim != 2:
        return None
    ok = np.all(np.isfinite(obs), axis=1) & np.all(np.isfinite(ref), axis=1)
    if ok.sum() < max(2, min_keypoints):
        return None
    w = np.ones(len(obs)) if weights is None else np.asarray(weights, float)
    ok &= w > 0
    if ok.sum() < max(2, min_keypoints):
        return None
    src, dst, wk = ref[ok, :2], obs[ok, :2], w[ok]
    pose = rigid_fit_2d(src, dst, wk)
    if not np.all(np.isfinite(pose)):
        return None
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pred = src @ np.array([[c, s], [-s, c]]) + pose[:2]
    res = dst - pred
    n = len(src)
    dof = max(1, 2 * n - 3)
    sigma = max(sigma_floor, math.sqrt(float((wk[:, None] * res ** 2).sum() / wk.mean()) / dof))
    # Jacobian of the predicted points w.r.t. (x, y, theta)
    J = np.zeros((2 * n, 3))
    J[0::2, 0] = 1.0
    J[1::2, 1] = 1.0
    J[0::2, 2] = -s * src[:, 0] - c * src[:, 1]
    J[1::2, 2] = c * src[:, 0] - s * src[:, 1]
    W = np.repeat(wk / wk.mean(), 2)
    JtJ = J.T @ (W[:, None] * J)
    try:
        cov = sigma ** 2 * np.linalg.inv(JtJ)
    except np.linalg.LinAlgError:
        return None
    pose[2] = wrap_angle(pose[2])
    return RobotPoseFit(pose, cov, int(n), float(np.sqrt(np.mean(np.sum(res ** 2, axis=1)))))


_ViewObservation = tuple[np.ndarray, np.ndarray, CameraIntrinsics, np.ndarray, np.ndarray]
"""One view's keypoints: the map-to-optical-frame ``(R, t)``, the intrinsics, the indices of the
keypoints it sees and their pixels ``(n, 2)``."""

_Stacked = dict[str, np.ndarray]
"""Observations one row per (view, keypoint) (:func:`_stack_observations`)."""

_Refined = tuple[np.ndarray, np.ndarray, float, int, np.ndarray]
"""``(pose, covariance, rms_px, n_observations, pixel residuals (2N,))``."""


def _view_observations(views: list[KeypointView], reference: np.ndarray) -> list[_ViewObservation]:
    """Per view that sees any keypoint: ``(R, t, intrinsics, keypoint indices, pixels)``."""
    return [o[1:] for o in _indexed_view_observations(views, reference)]


_WORLD_TO_CAMERA: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def _world_to_camera(camera_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` of the map-to-optical-frame transform of a camera pose, cached (the external
    cameras do not move)."""
    T = np.asarray(camera_pose, float)
    key = T.tobytes()
    Rt = _WORLD_TO_CAMERA.get(key)
    if Rt is None:
        if len(_WORLD_TO_CAMERA) >= 256:
            _WORLD_TO_CAMERA.clear()
        Rt = _WORLD_TO_CAMERA[key] = (T[:3, :3].T.copy(), -T[:3, :3].T @ T[:3, 3])
    return Rt


def _indexed_view_observations(views: list[KeypointView],
                               reference: np.ndarray) -> list[tuple[int, *_ViewObservation]]:
    """:func:`_view_observations` with each view's index in ``views`` first."""
    ref = np.asarray(reference, float)
    ref_ok = np.isfinite(ref).all(axis=1)
    obs = []
    for i, v in enumerate(views):
        px = np.asarray(v.keypoints_px, float)
        if px.shape != (len(ref), 2):
            continue
        ok = np.isfinite(px).all(axis=1) & ref_ok
        if ok.any():
            R, t = _world_to_camera(v.camera_pose)
            obs.append((i, R, t, v.intrinsics, np.flatnonzero(ok), px[ok]))
    return obs


def _project_reference(x: np.ndarray, ref: np.ndarray, R: np.ndarray, t: np.ndarray,
                       K: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray] | None:
    """Pixels ``(N, 2)`` of the reference points at pose ``x`` and their Jacobian ``(N, 2, 3)``
    w.r.t. ``(x, y, theta)``; None when a point is behind the camera."""
    c, s = math.cos(x[2]), math.sin(x[2])
    pw = np.column_stack([x[0] + c * ref[:, 0] - s * ref[:, 1],
                          x[1] + s * ref[:, 0] + c * ref[:, 1], ref[:, 2]])
    dpw = np.zeros((len(ref), 3, 3))  # d(world point)/d(x, y, theta)
    dpw[:, 0, 0] = 1.0
    dpw[:, 1, 1] = 1.0
    dpw[:, 0, 2] = -s * ref[:, 0] - c * ref[:, 1]
    dpw[:, 1, 2] = c * ref[:, 0] - s * ref[:, 1]
    pc = pw @ R.T + t
    dpc = np.einsum("ij,njk->nik", R, dpw)
    z = pc[:, 2]
    if np.any(z <= 1e-6):
        return None
    uv = np.column_stack([K.fx * pc[:, 0] / z + K.cx, K.fy * pc[:, 1] / z + K.cy])
    du = K.fx * (dpc[:, 0, :] / z[:, None] - pc[:, 0:1] * dpc[:, 2, :] / z[:, None] ** 2)
    dv = K.fy * (dpc[:, 1, :] / z[:, None] - pc[:, 1:2] * dpc[:, 2, :] / z[:, None] ** 2)
    return uv, np.stack([du, dv], axis=1)


def _stack_observations(obs: list[_ViewObservation], ref: np.ndarray) -> _Stacked:
    """The observations of :func:`_view_observations` as one row per (view, keypoint), in
    their order: camera rotation/translation, intrinsics, reference point and pixel per row."""
    counts = [len(o[3]) for o in obs]
    R = np.repeat(np.array([o[0] for o in obs]), counts, axis=0)
    t = np.repeat(np.array([o[1] for o in obs]), counts, axis=0)
    f = np.repeat(np.array([[o[2].fx, o[2].fy] for o in obs], float), counts, axis=0)
    c = np.repeat(np.array([[o[2].cx, o[2].cy] for o in obs], float), counts, axis=0)
    return {"R": R, "t": t, "f": f, "c": c, "ref": ref[np.concatenate([o[3] for o in obs])],
            "uv": np.vstack([o[4] for o in obs])}


def _project_stacked(x: np.ndarray, S: _Stacked) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_project_reference` of every row of :func:`_stack_observations` at once: residuals
    ``(2N,)`` (u, v per row) and their Jacobian ``(2N, 3)``; None when a point is behind its
    camera."""
    ref, R = S["ref"], S["R"]
    if "r0" not in S:  # per-row constants (the stacked rows do not change during a fit)
        S["r0"], S["r1"] = ref[:, 0:1], ref[:, 1:2]
        S["R01"] = np.ascontiguousarray(R[:, :, :2])
    r0, r1 = S["r0"], S["r1"]
    c, s = math.cos(x[2]), math.sin(x[2])
    pw = np.empty_like(ref)
    # x + c r0 - s r1, y + s r0 + c r1 (the same operations as per axis)
    pw[:, :2] = x[:2] + r0 * np.array([c, s]) - r1 * np.array([s, -c])
    pw[:, 2] = ref[:, 2]
    dth = r0 * np.array([-s, c]) - r1 * np.array([c, s])  # d(world xy)/d theta
    pc = np.einsum("nij,nj->ni", R, pw) + S["t"]
    z = pc[:, 2]
    if (z <= 1e-6).any():
        return None
    # d(camera point)/d(x, y, theta): the first two columns of R, then R's xy part times dth
    dpc = np.empty((len(ref), 3, 3))
    dpc[:, :, :2] = S["R01"]
    dpc[:, :, 2] = R[:, :, 0] * dth[:, 0:1] + R[:, :, 1] * dth[:, 1:2]
    inv_z = 1.0 / z
    f = S["f"]
    r = f * pc[:, :2] * inv_z[:, None] + S["c"] - S["uv"]
    J = f[:, :, None] * (dpc[:, :2, :] * inv_z[:, None, None]
                         - (pc[:, :2] * (inv_z ** 2)[:, None])[:, :, None] * dpc[:, 2:3, :])
    return r.ravel(), J.reshape(-1, 3)


def view_residuals_px(pose: np.ndarray, views: list[KeypointView], reference: np.ndarray) -> np.ndarray:
    """RMS pixel reprojection residual of the reference keypoints at ``pose`` per view.

    Returns:
        ``(V,)`` one value per entry of ``views``: NaN for a view that sees none of the keypoints
        (or sees them behind its camera).
    """
    ref = np.asarray(reference, float)
    x = np.asarray(pose, float)
    out = np.full(len(views), np.nan)
    for i, v in enumerate(views):
        obs = _view_observations([v], ref)
        if not obs:
            continue
        R, t, K, idx, uv = obs[0]
        proj = _project_reference(x, ref[idx], R, t, K)
        if proj is not None:
            out[i] = float(np.sqrt(np.mean(np.sum((proj[0] - uv) ** 2, axis=1))))
    return out


def refine_pose_multiview(pose: np.ndarray, views: list[KeypointView], reference: np.ndarray,
                          iterations: int = 8, huber_px: float | None = 4.0
                          ) -> tuple[np.ndarray, np.ndarray, float, int] | None:
    r"""Multi-view 3-DoF PnP: ``(x, y, theta)`` minimising the pixel reprojection error of the
    reference keypoints (``base_link``, heights known) over every view that sees them.

    Gauss-Newton with an analytic Jacobian (rigid body on the ground plane), iteratively
    reweighted with Huber weights on each keypoint's pixel residual :math:`r_i` (``huber_px``
    :math:`= h`; None: plain least squares) so that a single wrong detection pulls the pose only
    linearly; the covariance follows from the weighted residual of the :math:`2N` pixel
    coordinates:

    .. math:: w_i = \min\Big(1, \frac{h}{\lVert r_i \rVert}\Big), \qquad
              \Sigma = \sigma^2 \big(J^T W J\big)^{-1}, \qquad
              \sigma^2 = \max\Big(\frac{\sum_i w_i \lVert r_i \rVert^2}{2N - 3}, 0.5^2\Big)

    Returns:
        ``(pose, covariance, rms_px, n_observations)`` or None with fewer than 3 observations.
    """
    ref = np.asarray(reference, float)
    obs = _view_observations(views, ref)
    if sum(len(o[3]) for o in obs) < 3:
        return None
    out = _refine_stacked(pose, _stack_observations(obs, ref), iterations, huber_px)
    return None if out is None else out[:4]


def _refine_stacked(pose: np.ndarray, stacked: _Stacked, iterations: int = 8,
                    huber_px: float | None = 4.0) -> _Refined | None:
    """:func:`refine_pose_multiview` on :func:`_stack_observations` rows; also returns the
    pixel residuals ``(2N,)`` at the refined pose (u, v per row)."""
    n_obs = len(stacked["ref"])
    if n_obs < 3:
        return None
    x = np.asarray(pose, float).copy()

    def weights(r: np.ndarray) -> np.ndarray:
        if huber_px is None:
            return np.ones(len(r))
        norm = np.repeat(np.hypot(r[0::2], r[1::2]), 2)  # per keypoint, both pixel axes
        return np.minimum(1.0, huber_px / np.maximum(norm, 1e-12))

    def cost(r: np.ndarray, w: np.ndarray) -> float:
        return float(np.sum(w * r ** 2))

    projected = _project_stacked(x, stacked)
    if projected is None:
        return None
    r, J = projected
    w = weights(r)
    current = cost(r, w)
    ridge = 1e-9 * np.eye(3)
    for _ in range(iterations):
        JtW = J.T * w
        try:
            delta = -np.linalg.solve(JtW @ J + ridge, JtW @ r)
        except np.linalg.LinAlgError:
            return None
        x_new = x + delta
        projected = _project_stacked(x_new, stacked)
        if projected is None or cost(projected[0], w) > current:
            break
        x, (r, J) = x_new, projected
        w = weights(r)
        current = cost(r, w)
        if np.abs(delta).max() < 1e-8:
            break
    rms = float(np.sqrt(np.mean(r ** 2)))
    dof = max(1, len(r) - 3)
    sigma2 = max(current / dof, 0.25)
    try:
        cov = sigma2 * np.linalg.inv((J.T * w) @ J)
    except np.linalg.LinAlgError:
        return None
    x[2] = wrap_angle(x[2])
    return x, cov, rms, n_obs, r


def _batch_observations(batch: ViewBatch, ref: np.ndarray) -> tuple[np.ndarray, _Stacked]:
    """:func:`_stack_observations` of :func:`_view_observations` of a batch of views: the view
    index of each row and the stacked rows (view by view, keypoints in order)."""
    K = len(ref)
    ok = np.zeros((len(batch.views), K), bool)
    k = min(K, batch.px.shape[1])
    ok[:, :k] = batch.seen[:, :k] & np.isfinite(ref[:k]).all(axis=1)
    ok &= (batch.k == K)[:, None]  # a view with another number of keypoints is not the robot's
    vi, ki = np.nonzero(ok)
    Rw, tw = batch.world_to_camera
    f = batch.intr[vi]
    return vi, {"R": Rw[vi], "t": tw[vi], "f": f[:, :2], "c": f[:, 2:], "ref": ref[ki],
                "uv": batch.px[vi, ki]}


def _subset_stacked(stacked: _Stacked, rows: np.ndarray) -> _Stacked:
    """The rows ``rows`` of :func:`_stack_observations` output (as if stacked from fewer views)."""
    return {k: v[rows] for k, v in stacked.items()}


def robot_pose_from_views(views: list[KeypointView], reference: np.ndarray,
                          min_keypoints: int = 3, outlier_px: float = 8.0) -> RobotPoseFit | None:
    """The robot's SE(2) pose from its keypoint detections in the external views.

    Triangulates the keypoints (:func:`triangulate_keypoints`) for a start by 2D Procrustes
    (:func:`robot_pose_from_keypoints`, keypoints seen by two or more views weigh four times a
    single-view one), then refines by :func:`refine_pose_multiview` on the pixels of all views
    (far, noisy views no longer spoil the triangulated points' geometry). With three or more
    views, a view whose RMS residual at the refined pose exceeds both ``outlier_px`` and three
    times the views' median (a wrong detection, another body taken for the robot) is dropped
    and the pose refined again without it.
    """
    views = [v for v in views if v is not None]
    batch = ViewBatch(views)
    if len(views) and not batch.seen.any(axis=1).all():  # views that see nothing are dropped
        views = [v for v, s in zip(views, batch.seen.any(axis=1), strict=True) if s]
        batch = ViewBatch(views)
    if not views:
        return None
    pts, n_views = triangulate_batch(batch, [np.arange(len(views))])[0]
    w = np.where(n_views >= 2, 1.0, np.where(n_views == 1, 0.25, 0.0))
    init = robot_pose_from_keypoints(pts, reference, w, min_keypoints)
    if init is None:
        return None
    init.n_views = len(views)
    ref_pts = np.asarray(reference, float)
    obs_view, stacked = _batch_observations(batch, ref_pts)
    ref = _refine_stacked(init.pose, stacked) if len(obs_view) else None
    if ref is None:
        return init
    rejected: tuple[str, ...] = ()
    if len(views) >= 3:
        # per view RMS pixel residual at the refined pose (NaN: the view sees no keypoint), from
        # the refinement's own residuals (:func:`view_residuals_px` of the same pose)
        sq = ref[4][0::2] ** 2 + ref[4][1::2] ** 2
        counts = np.bincount(obs_view, minlength=len(views))
        res = np.full(len(views), np.nan)
        has = counts > 0
        res[has] = np.sqrt(np.add.reduceat(sq, (np.cumsum(counts) - counts)[has]) / counts[has])
        finite = [r for r in res.tolist() if math.isfinite(r)]
        med = statistics.median(finite) if finite else math.inf
        bad = np.isfinite(res) & (res > outlier_px) & (res > 3.0 * med)
        if bad.any() and (~bad).sum() >= 2:
            kept = [v for v, b in zip(views, bad, strict=True) if not b]
            again = _refine_stacked(ref[0], _subset_stacked(stacked, ~bad[obs_view]))
            if again is not None:
                ref = again
                rejected = tuple(v.camera for v, b in zip(views, bad, strict=True) if b)
                views = kept
    pose, cov, rms, n_obs, _ = ref
    if np.hypot(*(pose[:2] - init.pose[:2])) > 0.5:  # diverged: keep the closed-form start
        return init
    return RobotPoseFit(pose, cov, init.n_keypoints, init.rms, len(views), rejected)
