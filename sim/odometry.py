r"""Wheel odometry of the simulated base, with the errors of a real one, and the believed pose.

Each physics step integrates the measured body-frame velocity ``(v_x, v_y, omega)`` with this
run's errors: a scale error on translation ``e_l`` and on rotation ``e_r`` (``config.perception``
``odom_drift_lin`` and ``odom_drift_rot``: standard deviations of the sampled errors) and a heading
bias per metre driven forward ``b`` (``odom_yaw_drift``, a wheel-radius mismatch):

.. math:: s_x = (1 + e_l)\,v_x\,dt, \quad s_y = (1 + e_l)\,v_y\,dt, \quad
          \Delta\theta = (1 + e_r)\,\omega\,dt + b\,s_x

composed at the midpoint heading :math:`\theta + \Delta\theta / 2`. The pose the robot believes
(in ``map``) is a map->odom correction composed with the odometry; the sensor network sets the
correction (:meth:`Odometry.correct`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.geometry import se2_compose, se2_inverse

__all__ = ["Odometry"]


class Odometry:
    """Odometry with sampled errors and a map->odom correction.

    Args:
        config: The typed config (``perception.odom_drift_lin/rot``, ``odom_yaw_drift``).
        rng: Draws this run's errors (three normal draws, the last only when
            ``odom_yaw_drift > 0``).
        start: ``(x, y, theta)`` where the odometry starts (the odom frame starts equal to
            ``map``).
    """

    def __init__(self, config: Config, rng: np.random.Generator, start: Sequence[float] | np.ndarray) -> None:
        drift = config.perception
        self._scale_lin = 1.0 + float(rng.normal(0.0, drift.odom_drift_lin))
        self._scale_rot = 1.0 + float(rng.normal(0.0, drift.odom_drift_rot))
        self._yaw_per_m = float(rng.normal(0.0, drift.odom_yaw_drift)) if drift.odom_yaw_drift > 0 else 0.0
        self._odom = (float(start[0]), float(start[1]), float(start[2]))  # plain floats: per step
        self._map_from_odom = np.zeros(3)

    def integrate(self, velocity: tuple[float, float, float], dt: float) -> None:
        """Adds one step ``dt`` of the measured ``(vx, vy, omega)`` in ``base_link``."""
        vx, vy, w = velocity
        sx, sy = vx * self._scale_lin * dt, vy * self._scale_lin * dt
        dth = w * self._scale_rot * dt + self._yaw_per_m * sx
        # Midpoint integration of the body-frame increment.
        ox, oy, oth = self._odom
        mid = oth + 0.5 * dth
        c, s = math.cos(mid), math.sin(mid)
        self._odom = (ox + c * sx - s * sy, oy + s * sx + c * sy,
                      math.remainder(oth + dth, 2.0 * math.pi))

    @property
    def errors(self) -> tuple[float, float, float]:
        """This run's errors: ``(translation scale error, rotation scale error, heading bias per
        metre driven forward in rad/m)``."""
        return self._scale_lin - 1.0, self._scale_rot - 1.0, self._yaw_per_m

    def set_errors(self, lin: float, rot: float, yaw_per_m: float) -> None:
        """Replaces the sampled errors (see :attr:`errors`)."""
        self._scale_lin = 1.0 + float(lin)
        self._scale_rot = 1.0 + float(rot)
        self._yaw_per_m = float(yaw_per_m)

    def pose(self) -> np.ndarray:
        """Pose by odometry alone, in the odom frame."""
        return np.array(self._odom, dtype=float)

    def estimated_pose(self) -> np.ndarray:
        """The believed pose in ``map``: the correction composed with the odometry."""
        return se2_compose(self._map_from_odom, np.array(self._odom, dtype=float))

    def correct(self, pose: ArrayLike) -> bool:
        """Sets the map->odom correction so that the believed pose becomes ``pose``; returns
        False (and changes nothing) unless ``pose`` is three finite numbers."""
        target = np.asarray(pose, dtype=float)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            return False
        self._map_from_odom = se2_compose(target, se2_inverse(np.array(self._odom, dtype=float)))
        return True
