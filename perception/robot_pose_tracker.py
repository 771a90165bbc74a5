"""The robot's external pose over time: a constant-velocity Kalman filter with an outlier gate.

:class:`RobotPoseTracker` filters the sensor network's single-step fits
(:class:`~anticipate.perception.robot_pose.RobotPoseFit`) into a
:class:`~anticipate.scene.RobotModelState`: a fit whose innovation fails the chi-square gate is
rejected, and a run of rejections restarts the track.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from anticipate.config import PerceptionConfig
from anticipate.geometry import wrap_angle
from anticipate.perception.robot_pose import RobotPoseFit
from anticipate.perception.tracking import CV3_MEASUREMENT, CVPredictor, kf_update, make_cv_filter
from anticipate.robot.model import TIAGO
from anticipate.scene import RobotModelState

__all__ = ["RobotPoseTracker"]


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
                 footprint_radius: float = TIAGO.footprint_radius) -> None:
        self.cfg = cfg
        q = float(cfg.robot_track_accel_noise if accel_noise is None else accel_noise)
        self.accel_noise = np.array([q, q, float(cfg.robot_track_yaw_accel_noise)])
        self.footprint_radius = footprint_radius
        self.kf: KalmanFilter | None = None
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
