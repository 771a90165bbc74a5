r"""A proportional omnidirectional goal controller: the simplest :class:`NavigatorProtocol`.

It drives straight at the goal in ``base_link`` (no obstacle avoidance): with :math:`e` the
goal's position in ``base_link``, :math:`\psi` the yaw error and the base's accelerations
:math:`a_{max}`, :math:`\alpha_{max}` (``config.robot``),

.. math:: v = \min\big(k_{lin} \lVert e \rVert,\ v_{cruise},\ \sqrt{1.6\,a_{max} \lVert e \rVert}\big)
          \,\frac{e}{\lVert e \rVert}, \qquad
          \omega = \operatorname{sign}(\psi)\,\min\big(k_{rot} |\psi|,\ \omega_{max},\
          \sqrt{1.6\,\alpha_{max} |\psi|}\big)

(the square roots: speeds that can still stop at 80 % of the base's deceleration). It succeeds
within the tolerances and nearly stopped, and fails with ``no_progress`` when the distance to go
plus :data:`ROTATION_WEIGHT` times the yaw error has not shrunk by 5 cm for
``nav.progress_timeout``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.geometry import inverse_transform_points, wrap_angle
from anticipate.robot.interface import ActionState, ActionStatus, RobotState

__all__ = ["ROTATION_WEIGHT", "DirectGoalNavigator"]

ROTATION_WEIGHT = 0.3
"""Metres of progress a radian of yaw error counts for (no-progress detection)."""

_PROGRESS_STEP = 0.05
"""The distance to go must shrink by this to count as progress, m."""

_STOPPED_SPEED = 0.05
"""Below this linear (m/s) and angular (rad/s) speed the base counts as stopped at the goal."""

_BRAKING_SHARE = 0.8
"""Share of the base's deceleration the stopping speeds plan with."""


class DirectGoalNavigator:
    """Proportional omnidirectional goal controller (see the module docstring).

    Args:
        config: The typed config (``nav`` and ``robot`` sections).
        k_lin: Linear gain, 1/s.
        k_rot: Angular gain, 1/s.

    Attributes:
        virtual_obstacles: The last cloud handed over (kept for inspection; not avoided).
    """

    def __init__(self, config: Config, k_lin: float = 1.2, k_rot: float = 1.5) -> None:
        self.config = config
        self.k_lin = k_lin
        self.k_rot = k_rot
        self._goal: np.ndarray | None = None
        self._state = ActionState.PENDING
        self._message = ""
        self._failure: str | None = None
        self._progress = 0.0
        self._start_dist = 0.0
        self._best = math.inf
        self._best_time = 0.0
        self._time = 0.0
        self._tolerance = config.nav.goal_tolerance
        self._yaw_tolerance = config.nav.goal_yaw_tolerance
        self.virtual_obstacles = np.zeros((0, 3))

    def start(self, goal: ArrayLike, tolerance: float, yaw_tolerance: float) -> None:
        """Begins driving to ``goal`` ``(x, y, theta)`` in ``map``."""
        self._goal = np.asarray(goal, dtype=float).copy()
        self._tolerance = tolerance
        self._yaw_tolerance = yaw_tolerance
        self._state = ActionState.RUNNING
        self._failure = None
        self._message = "started"
        self._start_dist = -1.0
        self._best = math.inf
        self._best_time = self._time

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal of a running navigation (the progress watch starts over)."""
        if self._state is ActionState.RUNNING:
            self._goal = np.asarray(goal, dtype=float).copy()
            self._best = math.inf
            self._best_time = self._time

    def set_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        """Kept for a planner that uses them; this controller does not avoid obstacles."""
        self.virtual_obstacles = np.asarray(points, dtype=float).reshape(-1, 3)

    def update(self, dt: float, state: RobotState) -> tuple[float, float, float]:
        """One control step of ``dt``: the base velocity in ``base_link``."""
        self._time += dt
        if self._state is not ActionState.RUNNING or self._goal is None:
            return 0.0, 0.0, 0.0
        pose = np.asarray(state.pose, dtype=float)
        err = inverse_transform_points(pose, self._goal[None, :2])[0, :2]
        dist = float(np.linalg.norm(err))
        yaw_err = wrap_angle(self._goal[2] - pose[2])
        if self._start_dist < 0:
            self._start_dist = max(dist, 1e-6)
        self._progress = float(np.clip(1.0 - dist / self._start_dist, 0.0, 1.0))
        self._message = f"{dist:.2f} m to go"
        speed = float(np.linalg.norm(state.velocity[:2]))
        if dist < self._tolerance and abs(yaw_err) < self._yaw_tolerance and speed < _STOPPED_SPEED \
                and abs(state.velocity[2]) < _STOPPED_SPEED:
            self._state = ActionState.SUCCEEDED
            self._progress = 1.0
            self._message = "goal reached"
            return 0.0, 0.0, 0.0
        remaining = dist + ROTATION_WEIGHT * abs(yaw_err)
        if remaining < self._best - _PROGRESS_STEP:
            self._best = remaining
            self._best_time = self._time
        if self._time - self._best_time > self.config.nav.progress_timeout:
            self._state = ActionState.FAILED
            self._failure = "no_progress"
            self._message = f"no progress for {self.config.nav.progress_timeout:.0f} s, {dist:.2f} m to go"
            return 0.0, 0.0, 0.0
        # Speed that can still stop within the remaining distance at the base's deceleration.
        lim = self.config.robot
        v_stop = math.sqrt(2.0 * lim.max_lin_acc * _BRAKING_SHARE * dist)
        v = min(self.k_lin * dist, self.config.nav.cruise_speed, v_stop)
        vx, vy = (err / dist * v) if dist > 1e-9 else (0.0, 0.0)
        w_stop = math.sqrt(2.0 * lim.max_rot_acc * _BRAKING_SHARE * abs(yaw_err))
        w = math.copysign(min(self.k_rot * abs(yaw_err), lim.max_rot, w_stop), yaw_err)
        return float(vx), float(vy), float(w)

    def status(self) -> ActionStatus:
        """Where the navigation is."""
        return ActionStatus(self._state, self._progress, self._message, self._failure)

    def cancel(self) -> None:
        """Stops the navigation (status CANCELLED; no-op once done)."""
        if not self._state.done:
            self._state = ActionState.CANCELLED
            self._message = "cancelled"
