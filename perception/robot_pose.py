"""The robot seen from outside: SE(2) pose from keypoints on its body (paper Sec. III-B).

Keypoints on the robot are detected in the external views like a person's joints
(:class:`anticipate.perception.persons.KeypointView`) and triangulated. Their reference positions
in ``base_link`` come from the robot's kinematic model at the joint configuration the robot
reports: fixed ones on the base and articulated ones (torso top, head) that move with the joints
(the paper's extension of Bultmann et al. 2023). :func:`robot_pose_from_keypoints` fits the SE(2)
pose by weighted 2D Procrustes of the reference points onto the triangulated ones, with a
covariance from the residuals, :func:`refine_pose_multiview` refines it on the pixels of every
view (Huber-weighted) and :func:`robot_pose_from_views` drops views that do not agree with the
others (:func:`view_residuals_px`). :class:`RobotPoseTracker` filters the fits (constant velocity,
chi-square gate against outliers) into a :class:`anticipate.scene.RobotModelState`.

:class:`LocalizationFilter` is the robot side: an EKF on the robot's ``(x, y, theta)`` in ``map``
predicted by odometry increments (whose noise grows with the distance driven and the angle
turned) and updated by the external fixes weighted by their covariance, with a chi-square gate;
it drives the bounded localization correction of :class:`anticipate.sim.lab.LocalizationCorrector`.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.geometry import se2_compose, wrap_angle
from anticipate.scene import RobotModelState
from anticipate.perception.icp import rigid_fit_2d
from anticipate.perception.persons import KeypointView, _triangulate_batch, _ViewBatch
from anticipate.perception.tracking import CV3_MEASUREMENT, CVPredictor, kf_update, make_cv_filter

__all__ = ["RobotPoseFit", "robot_pose_from_keypoints", "refine_pose_multiview", "view_residuals_px",
           "robot_pose_from_views", "RobotPoseTracker", "LocalizationFilter"]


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
    """SE(2) pose by 2D Procrustes of reference keypoints (``base_link``) onto observed (``map``).

    Only the ground-plane coordinates enter (the height is known from the model). The covariance
    is the Gauss-Newton one, ``sigma^2 (J^T J)^-1``, with ``sigma`` the residual std (at least
    ``sigma_floor``).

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


def _view_observations(views: list[KeypointView], reference: np.ndarray) -> list[tuple]:
    """Per view that sees any keypoint: ``(R, t, intrinsics, keypoint indices, pixels)``."""
    return [o[1:] for o in _indexed_view_observations(views, reference)]


_WORLD_TO_CAMERA: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def _world_to_camera(camera_pose) -> tuple[np.ndarray, np.ndarray]:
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


def _indexed_view_observations(views: list[KeypointView], reference: np.ndarray) -> list[tuple]:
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


def _project_reference(x: np.ndarray, ref: np.ndarray, R: np.ndarray, t: np.ndarray, K):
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


def _stack_observations(obs: list[tuple], ref: np.ndarray) -> dict:
    """The observations of :func:`_view_observations` as one row per (view, keypoint), in
    their order: camera rotation/translation, intrinsics, reference point and pixel per row."""
    counts = [len(o[3]) for o in obs]
    R = np.repeat(np.array([o[0] for o in obs]), counts, axis=0)
    t = np.repeat(np.array([o[1] for o in obs]), counts, axis=0)
    f = np.repeat(np.array([[o[2].fx, o[2].fy] for o in obs], float), counts, axis=0)
    c = np.repeat(np.array([[o[2].cx, o[2].cy] for o in obs], float), counts, axis=0)
    return {"R": R, "t": t, "f": f, "c": c, "ref": ref[np.concatenate([o[3] for o in obs])],
            "uv": np.vstack([o[4] for o in obs])}


def _project_stacked(x: np.ndarray, S: dict):
    """:func:`_project_reference` of every row of :func:`_stack_observations` at once: residuals
    ``(2N,)`` (u, v per row) and their Jacobian ``(2N, 3)``; ``(None, None)`` when a point is
    behind its camera."""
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
        return None, None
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
    """Multi-view 3-DoF PnP: ``(x, y, theta)`` minimising the pixel reprojection error of the
    reference keypoints (``base_link``, heights known) over every view that sees them.

    Gauss-Newton with an analytic Jacobian (rigid body on the ground plane), iteratively
    reweighted with Huber weights on each keypoint's pixel residual (``huber_px``; None: plain
    least squares) so that a single wrong detection pulls the pose only linearly; the covariance
    is ``sigma^2 (J^T W J)^-1`` with ``sigma`` the weighted RMS pixel residual (at least 0.5 px).

    Returns:
        ``(pose, covariance, rms_px, n_observations)`` or None with fewer than 3 observations.
    """
    ref = np.asarray(reference, float)
    obs = _view_observations(views, ref)
    if sum(len(o[3]) for o in obs) < 3:
        return None
    out = _refine_stacked(pose, _stack_observations(obs, ref), iterations, huber_px)
    return None if out is None else out[:4]


def _refine_stacked(pose: np.ndarray, stacked: dict, iterations: int = 8,
                    huber_px: float | None = 4.0):
    """:func:`refine_pose_multiview` on :func:`_stack_observations` rows; also returns the
    pixel residuals ``(2N,)`` at the refined pose (u, v per row)."""
    n_obs = len(stacked["ref"])
    if n_obs < 3:
        return None
    x = np.asarray(pose, float).copy()

    def weights(r):
        if huber_px is None:
            return np.ones(len(r))
        norm = np.repeat(np.hypot(r[0::2], r[1::2]), 2)  # per keypoint, both pixel axes
        return np.minimum(1.0, huber_px / np.maximum(norm, 1e-12))

    def cost(r, w):
        return float(np.sum(w * r ** 2))

    r, J = _project_stacked(x, stacked)
    if r is None:
        return None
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
        r_new, J_new = _project_stacked(x_new, stacked)
        if r_new is None or cost(r_new, w) > current:
            break
        x, r, J = x_new, r_new, J_new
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


def _batch_observations(batch: _ViewBatch, ref: np.ndarray) -> tuple[np.ndarray, dict]:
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


def _subset_stacked(stacked: dict, rows: np.ndarray) -> dict:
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
    batch = _ViewBatch(views)
    if len(views) and not batch.seen.any(axis=1).all():  # views that see nothing are dropped
        views = [v for v, s in zip(views, batch.seen.any(axis=1)) if s]
        batch = _ViewBatch(views)
    if not views:
        return None
    pts, n_views = _triangulate_batch(batch, [np.arange(len(views))])[0]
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
            kept = [v for v, b in zip(views, bad) if not b]
            again = _refine_stacked(ref[0], _subset_stacked(stacked, ~bad[obs_view]))
            if again is not None:
                ref = again
                rejected = tuple(v.camera for v, b in zip(views, bad) if b)
                views = kept
    pose, cov, rms, n_obs, _ = ref
    if np.hypot(*(pose[:2] - init.pose[:2])) > 0.5:  # diverged: keep the closed-form start
        return init
    return RobotPoseFit(pose, cov, init.n_keypoints, init.rms, len(views), rejected)


class RobotPoseTracker:
    """Constant-velocity Kalman filter on ``(x, y, theta)`` of the robot's external pose.

    A fit whose innovation lies outside the chi-square gate (``cfg.robot_track_gate``) is
    rejected as an outlier; after three rejections in a row the track restarts on the fit (the
    robot was moved, not the fits wrong). The last valid fit is kept for the robot side's own
    fusion with odometry (:meth:`latest_measurement`): the filtered state's errors are correlated
    in time, the single fits' are not.

    Args:
        cfg: ``track_lost_after``: without measurements for this long, no state is given;
            ``robot_track_gate``.
        accel_noise: Process noise of the position, (m/s^2)^2 / Hz; None: the config's
            ``robot_track_accel_noise`` (the yaw's is ``robot_track_yaw_accel_noise``).
        footprint_radius: Radius reported in the :class:`RobotModelState`.
    """

    restart_after_rejections = 3

    def __init__(self, cfg: PerceptionConfig, accel_noise: float | None = None,
                 footprint_radius: float = 0.27):
        self.cfg = cfg
        q = float(cfg.robot_track_accel_noise if accel_noise is None else accel_noise)
        self.accel_noise = np.array([q, q, float(cfg.robot_track_yaw_accel_noise)])
        self.footprint_radius = footprint_radius
        self.kf = None
        self.last_update = -math.inf
        self.last_predict = -math.inf
        self.rejected = 0
        self._rejected_in_row = 0
        self._latest: tuple[RobotPoseFit, float] | None = None
        self._predictor = CVPredictor(3, self.accel_noise)

    def _predict(self, now: float) -> None:
        dt = now - self.last_predict
        if self.kf is None or dt <= 0:
            return
        self._predictor.predict(self.kf, dt)
        self.last_predict = now

    def _start(self, fit: RobotPoseFit, now: float) -> None:
        self.kf = make_cv_filter(fit.pose, np.diag(fit.covariance) + 1e-6, 0.25)
        self.kf.H = CV3_MEASUREMENT  # (the same [I 0]: lets the update use its structure)
        self.last_update = self.last_predict = now
        self._rejected_in_row = 0

    def update(self, fit: RobotPoseFit | None, now: float) -> None:
        """Adds one measurement (None: only time passes)."""
        if fit is None or not np.all(np.isfinite(fit.pose)) or not np.all(np.isfinite(fit.covariance)):
            return
        self._latest = (fit, float(now))
        if self.kf is None or now - self.last_update > self.cfg.track_lost_after:
            self._start(fit, now)
            return
        self._predict(now)
        z = fit.pose.copy()
        z[2] = self.kf.x[2, 0] + wrap_angle(z[2] - self.kf.x[2, 0])
        R = fit.covariance + np.eye(3) * 1e-6
        innovation = z - self.kf.x[:3, 0]
        S = self.kf.P[:3, :3] + R
        try:
            d2 = float(innovation @ np.linalg.solve(S, innovation))
        except np.linalg.LinAlgError:
            return
        if d2 > self.cfg.robot_track_gate:
            self.rejected += 1
            self._rejected_in_row += 1
            if self._rejected_in_row >= self.restart_after_rejections:
                self._start(fit, now)
            return
        self._rejected_in_row = 0
        self.kf.R = R
        kf_update(self.kf, z.reshape(3, 1))
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])
        self.last_update = now

    def latest_measurement(self) -> tuple[RobotPoseFit, float] | None:
        """The last valid fit given to :meth:`update` and its stamp (gated or not), or None."""
        return self._latest

    def state(self, now: float) -> RobotModelState | None:
        """The filtered robot model (velocity in ``base_link``), None if unseen too long."""
        if self.kf is None or now - self.last_update > self.cfg.track_lost_after:
            return None
        self._predict(now)
        x = self.kf.x.ravel()
        c, s = math.cos(x[2]), math.sin(x[2])
        v_base = np.array([c * x[3] + s * x[4], -s * x[3] + c * x[4], x[5]])
        return RobotModelState(pose=np.array([x[0], x[1], wrap_angle(x[2])]), velocity=v_base,
                               stamp=now, covariance=np.array(self.kf.P[:3, :3]),
                               footprint_radius=self.footprint_radius)


class LocalizationFilter:
    """EKF of the robot's pose in ``map`` from odometry increments and external fixes.

    The state is ``(x, y, theta)`` with covariance ``P``. :meth:`predict` composes an odometry
    increment (``base_link`` of the previous pose) and adds process noise that grows with it:
    position variance ``(noise_lin d)^2 + time_lin^2 dt``, heading variance
    ``(noise_rot |dtheta|)^2 + (noise_yaw_per_m d)^2 + time_yaw^2 dt`` (``d`` the distance
    driven, ``dt`` the time elapsed), propagated through the motion's Jacobian so that a heading
    error turns into a position error as the robot drives on. :meth:`update` fuses an external
    fix weighted by its covariance; a fix outside the chi-square gate is rejected, and after
    ``localization_reset_after`` rejections in a row the filter restarts on the fix.

    Args:
        cfg: The ``perception`` config (``localization_*`` fields).
        pose: Initial belief (the robot's start pose), ``(x, y, theta)``.
        covariance: Initial covariance; default from ``localization_initial_std_*``.
    """

    def __init__(self, cfg: PerceptionConfig, pose, covariance: np.ndarray | None = None) -> None:
        self.cfg = cfg
        self.x = np.asarray(pose, float).reshape(3).copy()
        if covariance is None:
            covariance = np.diag([cfg.localization_initial_std_lin ** 2] * 2
                                 + [cfg.localization_initial_std_yaw ** 2])
        self.P = np.asarray(covariance, float).reshape(3, 3).copy()
        self.accepted = 0
        self.rejected = 0
        self._rejected_in_row = 0
        self.last_mahalanobis2 = math.nan

    def predict(self, increment, dt: float = 0.0) -> None:
        """Moves the belief by an odometry increment ``(dx, dy, dtheta)`` in the previous pose's
        frame, over ``dt`` seconds."""
        inc = np.asarray(increment, float).reshape(3)
        if not np.all(np.isfinite(inc)):
            return
        dt = max(float(dt), 0.0) if math.isfinite(dt) else 0.0
        c, s = math.cos(self.x[2]), math.sin(self.x[2])
        dxm, dym = c * inc[0] - s * inc[1], s * inc[0] + c * inc[1]  # increment in map
        F = np.array([[1.0, 0.0, -dym], [0.0, 1.0, dxm], [0.0, 0.0, 1.0]])
        d = math.hypot(inc[0], inc[1])
        cfg = self.cfg
        var_lin = (cfg.localization_odom_noise_lin * d) ** 2 + cfg.localization_time_noise_lin ** 2 * dt
        var_yaw = ((cfg.localization_odom_noise_rot * abs(inc[2])) ** 2
                   + (cfg.localization_odom_noise_yaw_per_m * d) ** 2
                   + cfg.localization_time_noise_yaw ** 2 * dt)
        self.x = se2_compose(self.x, inc)
        self.P = F @ self.P @ F.T + np.diag([var_lin, var_lin, var_yaw])

    def update(self, pose, covariance) -> bool:
        """Fuses an external fix ``(x, y, theta)`` with covariance ``(3, 3)``.

        Returns:
            True when the fix was used (fused, or the filter restarted on it), False when it
            was invalid or gated out.
        """
        z = np.asarray(pose, float).reshape(-1)
        R = np.asarray(covariance, float)
        if z.shape != (3,) or R.shape != (3, 3) or not (np.all(np.isfinite(z)) and np.all(np.isfinite(R))):
            return False
        R = 0.5 * (R + R.T) + np.eye(3) * 1e-9
        y = z - self.x
        y[2] = wrap_angle(y[2])
        S = self.P + R
        try:
            S_inv_y = np.linalg.solve(S, y)
        except np.linalg.LinAlgError:
            return False
        self.last_mahalanobis2 = float(y @ S_inv_y)
        if self.last_mahalanobis2 > self.cfg.localization_gate:
            self.rejected += 1
            self._rejected_in_row += 1
            if self._rejected_in_row >= self.cfg.localization_reset_after:
                self.x, self.P = z.copy(), R.copy()
                self._rejected_in_row = 0
                return True
            return False
        self._rejected_in_row = 0
        K = np.linalg.solve(S, self.P).T  # P S^-1 (P and S symmetric)
        self.x = self.x + K @ y
        self.x[2] = wrap_angle(self.x[2])
        I_K = np.eye(3) - K
        self.P = I_K @ self.P @ I_K.T + K @ R @ K.T  # Joseph form: stays symmetric positive
        self.accepted += 1
        return True
