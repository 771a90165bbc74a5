"""The robot side of localization: an EKF of the pose in ``map`` from odometry and external fixes.

:class:`LocalizationFilter` predicts the robot's ``(x, y, theta)`` by odometry increments (whose
noise grows with the distance driven and the angle turned) and updates it by the sensor
network's external fixes weighted by their covariance, with a chi-square gate. The simulator's
bounded localization correction is driven by it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import PerceptionConfig
from anticipate.geometry import se2_compose, wrap_angle

__all__ = ["LocalizationFilter"]


class LocalizationFilter:
    r"""EKF of the robot's pose in ``map`` from odometry increments and external fixes.

    The state is ``x = (x, y, theta)`` with covariance ``P``. :meth:`predict` composes an
    odometry increment :math:`u = (\delta x, \delta y, \delta\theta)` (``base_link`` of the
    previous pose; :math:`d = \lVert(\delta x, \delta y)\rVert` the distance driven, :math:`\Delta t`
    the time elapsed) and adds process noise that grows with it, propagated through the motion's
    Jacobian :math:`F` so that a heading error turns into a position error as the robot drives on:

    .. math:: x \leftarrow x \oplus u, \qquad P \leftarrow F P F^T
              + \operatorname{diag}(\sigma_{lin}^2, \sigma_{lin}^2, \sigma_{yaw}^2),

    .. math:: \sigma_{lin}^2 = (k_{lin} d)^2 + q_{lin}^2 \Delta t, \qquad
              \sigma_{yaw}^2 = (k_{rot} |\delta\theta|)^2 + (k_{yaw/m} d)^2 + q_{yaw}^2 \Delta t

    (``localization_odom_noise_lin``, ``_rot``, ``_yaw_per_m``, ``localization_time_noise_lin``,
    ``_yaw``). :meth:`update` fuses an external fix :math:`z` with covariance :math:`R`
    (Joseph form); a fix whose :math:`y^T S^{-1} y` (:math:`y = z - x`, :math:`S = P + R`)
    exceeds ``localization_gate`` is rejected, and after ``localization_reset_after``
    rejections in a row the filter restarts on the fix.

    Args:
        cfg: The ``perception`` config (``localization_*`` fields).
        pose: Initial belief (the robot's start pose), ``(x, y, theta)``.
        covariance: Initial covariance; default from ``localization_initial_std_*``.
    """

    def __init__(self, cfg: PerceptionConfig, pose: ArrayLike, covariance: np.ndarray | None = None) -> None:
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

    def predict(self, increment: ArrayLike, dt: float = 0.0) -> None:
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

    def update(self, pose: ArrayLike, covariance: ArrayLike) -> bool:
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
