"""The robot seen from outside: SE(2) pose from keypoints on its body (paper Sec. III-B).

Keypoints on the robot are detected in the external views like a person's joints
(:class:`anticipate.perception.persons.KeypointView`) and triangulated. Their reference positions
in ``base_link`` come from the robot's kinematic model at the joint configuration the robot
reports: fixed ones on the base and articulated ones (torso top, head) that move with the joints
(the paper's extension of Bultmann et al. 2023). :func:`robot_pose_from_keypoints` fits the SE(2)
pose by weighted 2D Procrustes of the reference points onto the triangulated ones, with a
covariance from the residuals; :class:`RobotPoseTracker` filters it (constant velocity) into a
:class:`anticipate.scene.RobotModelState`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.geometry import wrap_angle
from anticipate.scene import RobotModelState
from anticipate.perception.icp import rigid_fit_2d
from anticipate.perception.persons import KeypointView, triangulate_keypoints
from anticipate.perception.tracking import cv_process_noise, cv_transition, make_cv_filter

__all__ = ["RobotPoseFit", "robot_pose_from_keypoints", "refine_pose_multiview", "robot_pose_from_views",
           "RobotPoseTracker"]


@dataclass
class RobotPoseFit:
    """One SE(2) robot pose measurement.

    Attributes:
        pose: ``(x, y, theta)`` in ``map``.
        covariance: ``(3, 3)``.
        n_keypoints: Keypoints used.
        rms: RMS ground-plane residual, m.
    """

    pose: np.ndarray
    covariance: np.ndarray
    n_keypoints: int
    rms: float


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


def refine_pose_multiview(pose: np.ndarray, views: list[KeypointView], reference: np.ndarray,
                          iterations: int = 8) -> tuple[np.ndarray, np.ndarray, float, int] | None:
    """Multi-view 3-DoF PnP: ``(x, y, theta)`` minimising the pixel reprojection error of the
    reference keypoints (``base_link``, heights known) over every view that sees them.

    Gauss-Newton with an analytic Jacobian (rigid body on the ground plane); the covariance is
    ``sigma^2 (J^T J)^-1`` with ``sigma`` the RMS pixel residual.

    Returns:
        ``(pose, covariance, rms_px, n_observations)`` or None with fewer than 3 observations.
    """
    ref = np.asarray(reference, float)
    obs = []
    for v in views:
        ok = v.valid & np.all(np.isfinite(ref), axis=1)
        if ok.any():
            T = np.asarray(v.camera_pose, float)
            R, t = T[:3, :3].T, -T[:3, :3].T @ T[:3, 3]
            obs.append((R, t, v.intrinsics, np.flatnonzero(ok), np.asarray(v.keypoints_px, float)[ok]))
    n_obs = sum(len(o[3]) for o in obs)
    if n_obs < 3:
        return None
    x = np.asarray(pose, float).copy()

    def linearise(x):
        c, s = math.cos(x[2]), math.sin(x[2])
        rs, Js = [], []
        for R, t, K, idx, uv in obs:
            loc = ref[idx]
            pw = np.column_stack([x[0] + c * loc[:, 0] - s * loc[:, 1],
                                  x[1] + s * loc[:, 0] + c * loc[:, 1], loc[:, 2]])
            dpw = np.zeros((len(idx), 3, 3))  # d(world point)/d(x, y, theta)
            dpw[:, 0, 0] = 1.0
            dpw[:, 1, 1] = 1.0
            dpw[:, 0, 2] = -s * loc[:, 0] - c * loc[:, 1]
            dpw[:, 1, 2] = c * loc[:, 0] - s * loc[:, 1]
            pc = pw @ R.T + t
            dpc = np.einsum("ij,njk->nik", R, dpw)
            z = pc[:, 2]
            if np.any(z <= 1e-6):
                return None, None
            u = K.fx * pc[:, 0] / z + K.cx
            v = K.fy * pc[:, 1] / z + K.cy
            du = K.fx * (dpc[:, 0, :] / z[:, None] - pc[:, 0:1] * dpc[:, 2, :] / z[:, None] ** 2)
            dv = K.fy * (dpc[:, 1, :] / z[:, None] - pc[:, 1:2] * dpc[:, 2, :] / z[:, None] ** 2)
            rs.append(np.column_stack([u - uv[:, 0], v - uv[:, 1]]).ravel())
            Js.append(np.stack([du, dv], axis=1).reshape(-1, 3))
        return np.concatenate(rs), np.vstack(Js)

    r, J = linearise(x)
    if r is None:
        return None
    for _ in range(iterations):
        try:
            delta = -np.linalg.solve(J.T @ J + 1e-9 * np.eye(3), J.T @ r)
        except np.linalg.LinAlgError:
            return None
        x_new = x + delta
        r_new, J_new = linearise(x_new)
        if r_new is None or r_new @ r_new > r @ r:
            break
        x, r, J = x_new, r_new, J_new
        if np.abs(delta).max() < 1e-8:
            break
    rms = float(np.sqrt(np.mean(r ** 2)))
    dof = max(1, len(r) - 3)
    sigma2 = max(float(r @ r) / dof, 0.25)
    try:
        cov = sigma2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None
    x[2] = wrap_angle(x[2])
    return x, cov, rms, n_obs


def robot_pose_from_views(views: list[KeypointView], reference: np.ndarray,
                          min_keypoints: int = 3) -> RobotPoseFit | None:
    """The robot's SE(2) pose from its keypoint detections in the external views.

    Triangulates the keypoints (:func:`triangulate_keypoints`) for a start by 2D Procrustes
    (:func:`robot_pose_from_keypoints`, keypoints seen by two or more views weigh four times a
    single-view one), then refines by :func:`refine_pose_multiview` on the pixels of all views
    (far, noisy views no longer spoil the triangulated points' geometry).
    """
    views = [v for v in views if v is not None and np.any(v.valid)]
    if not views:
        return None
    pts, n_views = triangulate_keypoints(views)
    w = np.where(n_views >= 2, 1.0, np.where(n_views == 1, 0.25, 0.0))
    init = robot_pose_from_keypoints(pts, reference, w, min_keypoints)
    if init is None:
        return None
    ref = refine_pose_multiview(init.pose, views, reference)
    if ref is None:
        return init
    pose, cov, rms, n_obs = ref
    if np.hypot(*(pose[:2] - init.pose[:2])) > 0.5:  # diverged: keep the closed-form start
        return init
    return RobotPoseFit(pose, cov, init.n_keypoints, init.rms)


class RobotPoseTracker:
    """Constant-velocity Kalman filter on ``(x, y, theta)`` of the robot's external pose.

    Args:
        cfg: ``track_lost_after``: without measurements for this long, no state is given.
        accel_noise: Process noise, (m/s^2)^2 / Hz (yaw: (rad/s^2)^2 / Hz).
        footprint_radius: Radius reported in the :class:`RobotModelState`.
    """

    def __init__(self, cfg: PerceptionConfig, accel_noise: float = 0.3,
                 footprint_radius: float = 0.27):
        self.cfg = cfg
        self.accel_noise = accel_noise
        self.footprint_radius = footprint_radius
        self.kf = None
        self.last_update = -math.inf
        self.last_predict = -math.inf

    def _predict(self, now: float) -> None:
        dt = now - self.last_predict
        if self.kf is None or dt <= 0:
            return
        self.kf.F = cv_transition(3, dt)
        self.kf.Q = cv_process_noise(3, dt, self.accel_noise)
        self.kf.predict()
        self.last_predict = now

    def update(self, fit: RobotPoseFit | None, now: float) -> None:
        """Adds one measurement (None: only time passes)."""
        if fit is None or not np.all(np.isfinite(fit.pose)):
            return
        if self.kf is None or now - self.last_update > self.cfg.track_lost_after:
            self.kf = make_cv_filter(fit.pose, np.diag(fit.covariance) + 1e-6, 0.25)
            self.last_update = self.last_predict = now
            return
        self._predict(now)
        z = fit.pose.copy()
        z[2] = self.kf.x[2, 0] + wrap_angle(z[2] - self.kf.x[2, 0])
        self.kf.R = fit.covariance + np.eye(3) * 1e-6
        self.kf.update(z.reshape(3, 1))
        self.kf.x[2, 0] = wrap_angle(self.kf.x[2, 0])
        self.last_update = now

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
