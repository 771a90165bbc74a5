"""The jerk-limited velocity filter between the local planner and the base."""

from __future__ import annotations

import math

import numpy as np
import ruckig
from numpy.typing import ArrayLike, NDArray

from anticipate.config import RobotLimits

__all__ = ["VelocitySmoother"]

_Axis = tuple[ruckig.Ruckig, ruckig.InputParameter, ruckig.Trajectory, NDArray[np.float64]]
"""One ruckig problem: the generator, its input, its trajectory, the acceleration limit array."""


class VelocitySmoother:
    """Jerk-limited velocity filter for ``(v_x, v_y, omega)`` in ``base_link``.

    The linear axes are one 2-DoF ruckig problem with phase synchronisation (the velocity moves
    on a straight line between the current and target velocity, so the speed stays below the
    limit), the angular axis another. Each :meth:`step` re-solves from the current velocity and
    acceleration and samples the trajectory ``dt`` later, so a varying control period is fine.

    Args:
        limits: Velocity, acceleration and jerk limits of the base.
    """

    def __init__(self, limits: RobotLimits) -> None:
        self.limits = limits
        self.velocity: NDArray[np.float64] = np.zeros(3)
        self.acceleration: NDArray[np.float64] = np.zeros(3)
        self._lin = self._make(2, limits.max_lin, limits.max_lin_acc, limits.max_lin_jerk,
                               ruckig.Synchronization.Phase)
        self._rot = self._make(1, limits.max_rot, limits.max_rot_acc, limits.max_rot_jerk,
                               ruckig.Synchronization.Time)

    @staticmethod
    def _make(dofs: int, vmax: float, amax: float, jmax: float,
              sync: ruckig.Synchronization) -> _Axis:
        otg = ruckig.Ruckig(dofs)
        inp = ruckig.InputParameter(dofs)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.synchronization = sync
        inp.current_position = [0.0] * dofs
        inp.max_velocity = [vmax] * dofs
        inp.max_acceleration = [amax] * dofs
        inp.max_jerk = [jmax] * dofs
        inp.target_acceleration = [0.0] * dofs
        # The acceleration limit as an array, for clipping the state every step (ruckig hands
        # its list out as a new Python list on every read).
        return otg, inp, ruckig.Trajectory(dofs), np.asarray(inp.max_acceleration, dtype=float)

    def reset(self, velocity: ArrayLike | None = None) -> None:
        """Sets the filter state (default: at rest)."""
        self.velocity = np.zeros(3) if velocity is None else np.asarray(velocity, float).copy()
        self.acceleration = np.zeros(3)

    def clip_target(self, target: ArrayLike) -> NDArray[np.float64]:
        r"""The target within the limits, with room for the overshoot a running acceleration
        cannot avoid, so the smoothed velocity never exceeds the limits:

        .. math:: v_{cap} = \max\Big(v_{max} - \frac{\lVert a_{xy} \rVert^2}{2 j_{lin}}, 0\Big),
                  \qquad \omega_{cap} = \max\Big(\omega_{max} - \frac{a_\omega^2}{2 j_{rot}}, 0\Big)

        and the linear part scaled as a vector to at most :math:`v_{cap}`, :math:`\omega` clipped
        to :math:`\pm\omega_{cap}`. A non-finite component counts as zero (the others are kept).

        Not :func:`anticipate.geometry.clip_planar_velocity`: the caps follow the filter's
        acceleration state, a non-finite component zeroes only itself, and the speed is
        ``numpy.hypot`` (which can differ from ``math.hypot`` in the last bit).
        """
        t = np.array(target, dtype=float)
        if not (math.isfinite(t[0]) and math.isfinite(t[1]) and math.isfinite(t[2])):
            t = np.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0)
        lim = self.limits
        a_lin = float(np.hypot(*self.acceleration[:2]))
        vcap = max(lim.max_lin - a_lin ** 2 / (2.0 * lim.max_lin_jerk), 0.0)
        speed = float(np.hypot(t[0], t[1]))
        if speed > vcap:
            t[:2] *= vcap / speed
        wcap = max(lim.max_rot - self.acceleration[2] ** 2 / (2.0 * lim.max_rot_jerk), 0.0)
        t[2] = float(np.clip(t[2], -wcap, wcap))
        return t

    def _advance(self, block: _Axis, sl: slice, target: NDArray[np.float64], dt: float) -> None:
        otg, inp, traj, amax = block
        inp.current_velocity = self.velocity[sl].tolist()
        inp.current_acceleration = np.clip(self.acceleration[sl], -amax, amax).tolist()
        inp.target_velocity = target[sl].tolist()
        try:
            result = otg.calculate(inp, traj)
        except RuntimeError:
            result = ruckig.Result.Error
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return  # keep the state: a numerically odd input is retried next step
        if dt >= traj.duration:
            self.velocity[sl] = target[sl]
            self.acceleration[sl] = 0.0
        else:
            _, vel, acc = traj.at_time(dt)
            self.velocity[sl] = vel
            self.acceleration[sl] = acc

    def step(self, target: ArrayLike, dt: float) -> NDArray[np.float64]:
        """Advances the filter by ``dt`` seconds toward ``target``; returns the new velocity."""
        if not (dt > 0.0) or not math.isfinite(dt):
            return self.velocity.copy()
        t = self.clip_target(target)
        self._advance(self._lin, slice(0, 2), t, dt)
        self._advance(self._rot, slice(2, 3), t, dt)
        lim = self.limits
        speed = float(np.hypot(*self.velocity[:2]))
        if speed > lim.max_lin:  # numerical guard only; clip_target leaves room
            self.velocity[:2] *= lim.max_lin / speed
        self.velocity[2] = float(np.clip(self.velocity[2], -lim.max_rot, lim.max_rot))
        return self.velocity.copy()
