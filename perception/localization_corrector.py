"""The robot's localization corrected by the sensor network: drifting odometry + external fixes.

The sensor network's external pose of the robot is noisy (its yaw above all) but drift-free;
odometry is smooth but drifts. :class:`LocalizationCorrector` predicts a
:class:`~anticipate.perception.localization.LocalizationFilter` (EKF) by the odometry increments
(read from the robot's own belief between two corrections), updates it by each new external fix,
weighted by its covariance, outliers gated out, and moves the robot's believed pose toward the
filter's estimate by at most ``localization_max_step_lin`` / ``localization_max_step_yaw`` per
fix, so navigation never sees a jump (a larger offset is taken up over the following fixes). On
the real robot AMCL plays this part with ``initialpose``.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from anticipate.config import Config
from anticipate.geometry import angle_diff, se2_between, wrap_angle
from anticipate.perception.localization import LocalizationFilter
from anticipate.robot.interface import RobotState
from anticipate.scene import SceneModel

__all__ = ["OdometryRobot", "BackendRobot", "ExternalPoseSource", "LocalizationCorrector"]


@runtime_checkable
class OdometryRobot(Protocol):
    """A robot whose believed pose is ``estimated_pose()`` (the simulated robot)."""

    def estimated_pose(self) -> np.ndarray: ...

    def correct_localization(self, pose: np.ndarray) -> None: ...


class BackendRobot(Protocol):
    """A robot backend whose believed pose is ``state().pose``."""

    def state(self) -> RobotState: ...

    def correct_localization(self, pose: np.ndarray) -> None: ...


class ExternalPoseSource(Protocol):
    """What gives the external robot pose: the sensor network.

    Its ``robot_tracker.latest_measurement()`` (the newest single fix and its stamp) is used when
    it has one, else the scene model's robot estimate; its ``stats.robot_updates`` (when present)
    tells whether there is anything new; its ``config`` (when present) is the default config.
    """

    def scene_model(self) -> SceneModel: ...


class LocalizationCorrector:
    """Fuses the sensor network's external robot pose into the robot's localization.

    Args:
        robot: The robot whose belief is corrected (``correct_localization``).
        sensors: The sensor network.
        config: The typed config (default: the sensor network's, else defaults).

    Attributes:
        filter: The EKF, None before the first fix.
        corrections: Fixes that moved the belief.
        rejected: Fixes gated out.
        max_step: Largest applied change of the belief, ``(m, rad)``.
    """

    def __init__(self, robot: OdometryRobot | BackendRobot, sensors: ExternalPoseSource,
                 config: Config | None = None) -> None:
        self.robot = robot
        self.sensors = sensors
        self.config = config or getattr(sensors, "config", None) or Config()
        self.cfg = self.config.perception
        self.filter: LocalizationFilter | None = None
        self._last_stamp = -math.inf
        self._seen_updates = -1
        self._belief_after: np.ndarray | None = None
        self._time_after = math.nan
        self.corrections = 0
        self.rejected = 0
        self.max_step = np.zeros(2)

    def _belief(self) -> np.ndarray:
        if isinstance(self.robot, OdometryRobot):
            return np.asarray(self.robot.estimated_pose(), dtype=float)
        return np.asarray(self.robot.state().pose, dtype=float)

    def _latest_fix(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """``(pose, covariance, stamp)`` of the newest external estimate, or None."""
        tracker = getattr(self.sensors, "robot_tracker", None)
        latest = getattr(tracker, "latest_measurement", None)
        if callable(latest):
            m = latest()
            return None if m is None else (m[0].pose, m[0].covariance, m[1])
        est = self.sensors.scene_model().robot
        return None if est is None else (est.pose, est.covariance, est.stamp)

    @property
    def estimate(self) -> np.ndarray | None:
        """The filter's pose estimate (the belief converges to it), None before the first fix."""
        return None if self.filter is None else self.filter.x.copy()

    @property
    def covariance(self) -> np.ndarray | None:
        """The filter's ``(3, 3)`` covariance, None before the first fix."""
        return None if self.filter is None else self.filter.P.copy()

    def update(self) -> None:
        """Call every physics step: acts only when the sensor network produced a new fix."""
        # Building a scene model costs far more than a physics step: look only when the sensor
        # network produced a new robot estimate.
        stats = getattr(self.sensors, "stats", None)
        updates = getattr(stats, "robot_updates", None)
        if updates is not None:
            if updates == self._seen_updates:
                return
            self._seen_updates = updates
        fix = self._latest_fix()
        if fix is None or fix[2] <= self._last_stamp:
            return
        pose, cov, stamp = fix
        self._last_stamp = stamp
        belief = self._belief()
        if not np.all(np.isfinite(belief)):
            return
        if self.filter is None:
            self.filter = LocalizationFilter(self.cfg, belief)
        elif self._belief_after is not None:
            # between two corrections the belief moved by odometry alone
            dt = stamp - self._time_after if math.isfinite(self._time_after) else 0.0
            self.filter.predict(se2_between(self._belief_after, belief), dt)
        if not self.filter.update(pose, cov):
            self.rejected += 1
        target = self.filter.x
        dxy = target[:2] - belief[:2]
        dth = float(angle_diff(target[2], belief[2]))
        dist = float(np.hypot(*dxy))
        if dist > self.cfg.localization_max_step_lin:
            dxy = dxy * (self.cfg.localization_max_step_lin / dist)
        dth = float(np.clip(dth, -self.cfg.localization_max_step_yaw, self.cfg.localization_max_step_yaw))
        applied = np.array([belief[0] + dxy[0], belief[1] + dxy[1], wrap_angle(belief[2] + dth)])
        self.robot.correct_localization(applied)
        self._belief_after = applied
        self._time_after = stamp
        self.max_step = np.maximum(self.max_step, [float(np.hypot(*dxy)), abs(dth)])
        self.corrections += 1
