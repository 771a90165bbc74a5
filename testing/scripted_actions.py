"""The scripted world's actions: what :class:`~anticipate.testing.scripted.ScriptedRobot` returns
for its long actions (arm, gripper and head motions; navigation), advanced by its clock."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import wrap_angle
from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus, NavigationHandle

if TYPE_CHECKING:  # the robot creates these actions and passes itself in
    from anticipate.testing.scripted import ScriptedRobot

__all__ = ["ScriptedAction", "ScriptedNavigation"]


class ScriptedAction(ActionHandle):
    """An action that finishes ``duration`` seconds after it starts (robot clock).

    Args:
        robot: The world whose clock counts.
        duration: Seconds until done.
        failure: When set, the action FAILS with this name at the end instead of succeeding.
        on_success: Applied once when the action succeeds (e.g. the grippers close).
        kind: What it is (``arm``, ``cartesian``, ``gripper``, ``head``), for tests.
    """

    def __init__(self, robot: ScriptedRobot, duration: float, failure: str | None = None,
                 on_success: Callable[[], None] | None = None, kind: str = ""):
        self.robot = robot
        self.kind = kind
        self.start = robot.now()
        self.duration = max(0.0, float(duration))
        self.failure = failure
        self.on_success = on_success
        self.cancelled = False
        self._finished: ActionState | None = None

    def _advance(self) -> None:
        if self._finished is not None or self.cancelled:
            return
        if self.robot.now() - self.start + 1e-9 >= self.duration:
            if self.failure:
                self._finished = ActionState.FAILED
            else:
                self._finished = ActionState.SUCCEEDED
                if self.on_success is not None:
                    self.on_success()

    def status(self) -> ActionStatus:
        self._advance()
        if self.cancelled:
            return ActionStatus(ActionState.CANCELLED, message="cancelled")
        if self._finished is ActionState.FAILED:
            return ActionStatus(ActionState.FAILED, 1.0, f"{self.kind} failed: {self.failure}",
                                self.failure)
        if self._finished is ActionState.SUCCEEDED:
            return ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self.kind} done")
        progress = (self.robot.now() - self.start) / self.duration if self.duration else 1.0
        return ActionStatus(ActionState.RUNNING, float(progress), f"{self.kind} running")

    def cancel(self) -> None:
        self._advance()
        if self._finished is None:
            self.cancelled = True


class ScriptedNavigation(NavigationHandle):
    """Straight-line navigation of the scripted base (see :class:`ScriptedRobot`)."""

    def __init__(self, robot: ScriptedRobot, goal: ArrayLike, tolerance: float,
                 yaw_tolerance: float, failure: str | None, fail_after: float):
        self.robot = robot
        self.goal = np.asarray(goal, dtype=float).copy()
        self.tolerance = tolerance
        self.yaw_tolerance = yaw_tolerance
        self.failure = failure
        self.fail_at = robot.now() + fail_after
        self.state = ActionState.RUNNING
        self.goal_updates = 0

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal of the running navigation."""
        self.goal = np.asarray(goal, dtype=float).copy()
        self.goal_updates += 1

    def distance(self) -> float:
        return float(np.hypot(*(self.goal[:2] - self.robot.pose[:2])))

    def step(self, dt: float) -> None:
        if self.state is not ActionState.RUNNING:
            return
        if self.failure and self.robot.now() >= self.fail_at:
            self.state = ActionState.FAILED
            return
        r = self.robot
        delta = self.goal[:2] - r.pose[:2]
        dist = float(np.hypot(*delta))
        dyaw = wrap_angle(self.goal[2] - r.pose[2])
        if dist <= self.tolerance and abs(dyaw) <= self.yaw_tolerance:
            self.state = ActionState.SUCCEEDED
            r.measured_velocity = np.zeros(3)
            return
        if self.failure:  # a blocked path: the base does not get anywhere
            return
        move = min(dist, r.nav_speed * dt)
        turn = float(np.clip(dyaw, -r.nav_turn_rate * dt, r.nav_turn_rate * dt))
        old = r.pose.copy()
        if dist > 1e-9:
            r.pose[:2] += delta / dist * move
        r.pose[2] = wrap_angle(r.pose[2] + turn)
        c, s = np.cos(old[2]), np.sin(old[2])
        vw = (r.pose[:2] - old[:2]) / dt
        r.measured_velocity = np.array([c * vw[0] + s * vw[1], -s * vw[0] + c * vw[1], turn / dt])

    def status(self) -> ActionStatus:
        if self.state is ActionState.FAILED:
            return ActionStatus(self.state, 0.0, f"navigation failed: {self.failure}", self.failure)
        if self.state is ActionState.RUNNING:
            return ActionStatus(self.state, 0.0, f"{self.distance():.2f} m to go")
        return ActionStatus(self.state, 1.0, "")

    def cancel(self) -> None:
        if self.state is ActionState.RUNNING:
            self.state = ActionState.CANCELLED
            self.robot.measured_velocity = np.zeros(3)
