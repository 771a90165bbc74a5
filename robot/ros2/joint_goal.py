"""The handle of a motion sent to ``ros2_control`` joint trajectory controllers, one trajectory
per controller involved.

With ``controllers.interface: action`` (the default) each controller gets a
``control_msgs/FollowJointTrajectory`` goal (:class:`~anticipate.robot.ros2.trajectory_action.TrajectoryGoal`)
and the controllers' results decide; with ``topic`` the trajectories go out as
``trajectory_msgs/JointTrajectory`` on ``topics.*_trajectory`` (reliable QoS, out) and arrival
is judged from ``joint_states`` (see :mod:`~anticipate.robot.ros2.state`).

Statuses of :class:`JointGoalHandle`:

- ``RUNNING``: on the way; ``progress`` is the fraction of the trajectory's duration elapsed;
- ``SUCCEEDED``: every controller succeeded (action), or every joint is within ``tolerance``
  (``behaviour.joint_tolerance`` by default) of its target (topic); with ``stall_succeeds``
  (grippers) also when the joints stopped (slower than ``behaviour.grasp_stall_velocity`` for
  ``grasp_stall_time``) more than 0.3 s after the start, closing on an object or opening against
  one, even if a controller then reports ``goal_tolerance_violated``;
- ``FAILED``: the first controller's failure (the other controllers' goals are cancelled), see
  :mod:`~anticipate.robot.ros2.trajectory_action`; over topics ``not_reached``: not there
  ``behaviour.trajectory_time_tolerance`` s after the trajectory's duration (or no joint state
  of some joint);
- ``CANCELLED``: :meth:`JointGoalHandle.cancel` cancelled every goal (action) or sent each
  controller its joints' current positions to hold (topic).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus
from anticipate.robot.ros2.trajectory_action import TrajectoryGoal

if TYPE_CHECKING:  # the backend creates these handles: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["JointGoalHandle"]


class JointGoalHandle(ActionHandle):
    """A trajectory sent to controllers (statuses in the module docstring).

    Args:
        robot: The backend that sent it.
        groups: ``(controller key, joint names)`` of each controller involved.
        targets: The final position of every joint, by name.
        duration: The trajectory's duration, s.
        goals: The controllers' action goals (empty: sent on topics).
        stall_succeeds: Stopped joints count as arrived (a gripper closing on an object).
        what: What moves, for the messages.
        tolerance: Joint tolerance of the topic transport (None: ``behaviour.joint_tolerance``),
            rad or m.
    """

    def __init__(self, robot: Ros2Robot, groups: list[tuple[str, list[str]]],
                 targets: dict[str, float], duration: float,
                 goals: Sequence[TrajectoryGoal] = (), stall_succeeds: bool = False,
                 what: str = "trajectory", tolerance: float | None = None) -> None:
        self._robot = robot
        self._groups = groups
        self._targets = targets
        self._duration = duration
        self._goals = list(goals)
        self._start = robot.now()
        self._stall_succeeds = stall_succeeds
        self._what = what
        self._tolerance = robot.ros.behaviour.joint_tolerance if tolerance is None else tolerance
        self._final: ActionStatus | None = None

    def status(self) -> ActionStatus:
        if self._final is not None:
            return self._final
        robot = self._robot
        elapsed = robot.now() - self._start
        positions = robot.subscriptions.joint_positions()
        missing = [n for n in self._targets if n not in positions]
        err = np.inf if missing else max(abs(positions[n] - t) for n, t in self._targets.items())
        progress = min(elapsed / self._duration, 1.0) if self._duration > 0 else 1.0
        stalled = (self._stall_succeeds and elapsed > 0.3 and not missing
                   and robot.subscriptions.joints_stalled(list(self._targets)))
        if self._goals:
            return self._action_status(progress, err, stalled)
        if err <= self._tolerance:
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what} reached")
        elif stalled:
            self._final = self._stopped(err)
        elif elapsed > self._duration + robot.ros.behaviour.trajectory_time_tolerance:
            what = "no joint state" if missing else f"max error {err:.3f}"
            self._final = ActionStatus(ActionState.FAILED, progress,
                                       f"{self._what} not reached after {elapsed:.1f} s ({what})",
                                       failure="not_reached")
        else:
            return ActionStatus(ActionState.RUNNING, progress, f"{self._what}: max error {err:.3f}")
        return self._final

    def _stopped(self, err: float) -> ActionStatus:
        return ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what} stopped {err:.3f} from the target")

    def _action_status(self, progress: float, err: float, stalled: bool) -> ActionStatus:
        outcomes = [g.poll() for g in self._goals]
        failed = sorted((g for g in self._goals if g.outcome is not None
                         and g.outcome.state is not ActionState.SUCCEEDED), key=lambda g: g.order)
        if failed:
            first = failed[0].outcome
            assert first is not None  # sorted from the finished goals
            if stalled and first.failure == "goal_tolerance_violated":
                self._final = self._stopped(err)
            else:
                self._final = ActionStatus(ActionState.FAILED, progress, f"{self._what}: {first.message}",
                                           failure=first.failure)
            for g in self._goals:
                g.cancel()
        elif all(o is not None for o in outcomes):
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what} done")
        elif stalled:
            self._final = self._stopped(err)
        else:
            return ActionStatus(ActionState.RUNNING, progress, f"{self._what}: max error {err:.3f}")
        return self._final

    def cancel(self) -> None:
        if self.status().state.done:
            return
        if self._goals:
            for g in self._goals:
                g.cancel()
        else:
            positions = self._robot.subscriptions.joint_positions()
            for controller, names in self._groups:
                if all(n in positions for n in names):
                    self._robot._send_trajectory(controller, names, [[positions[n] for n in names]], [0.2])
        self._final = ActionStatus(ActionState.CANCELLED, 0.0, f"{self._what} cancelled")
