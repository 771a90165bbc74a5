"""The handle of a motion sent to ``ros2_control`` controllers as ``trajectory_msgs/JointTrajectory``.

Topics (published by :class:`~anticipate.robot.ros2.backend.Ros2Robot`, reliable QoS, out):
``topics.arm_trajectory[arm]``, ``topics.head_trajectory``, ``topics.gripper_trajectory[arm]``.
Arrival is judged from ``joint_states`` (see :mod:`~anticipate.robot.ros2.state`): the
controllers' action interface is not used (no ``control_msgs`` here).

Statuses of :class:`JointGoalHandle`:

- ``RUNNING``: some joint is farther than the tolerance from its target; ``progress`` is the
  fraction of the trajectory's duration elapsed;
- ``SUCCEEDED``: every joint within ``tolerance`` (``behaviour.joint_tolerance`` by default) of
  its target, or, with ``stall_succeeds`` (grippers), the joints stopped (moving slower than
  ``behaviour.grasp_stall_velocity`` for ``grasp_stall_time``) more than 0.3 s after the start;
- ``FAILED`` (``not_reached``): not there ``behaviour.trajectory_time_tolerance`` s after the
  trajectory's duration (or no joint state of some joint);
- ``CANCELLED``: :meth:`JointGoalHandle.cancel` sent each controller its joints' current
  positions to hold.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus

if TYPE_CHECKING:  # the backend creates these handles: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["JointGoalHandle"]


class JointGoalHandle(ActionHandle):
    """A trajectory sent to controllers: done when the joint states reach the final point.

    Args:
        robot: The backend that sent it.
        topics_names: ``(controller topic, joint names)`` of each controller involved.
        targets: The final position of every joint, by name.
        duration: The trajectory's duration, s.
        stall_succeeds: Stopped joints count as arrived (a gripper closing on an object).
        what: What moves, for the messages.
        tolerance: Joint tolerance (None: ``behaviour.joint_tolerance``), rad or m.
    """

    def __init__(self, robot: Ros2Robot, topics_names: list[tuple[str, list[str]]],
                 targets: dict[str, float], duration: float, stall_succeeds: bool = False,
                 what: str = "trajectory", tolerance: float | None = None) -> None:
        self._robot = robot
        self._topics_names = topics_names
        self._targets = targets
        self._duration = duration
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
        if missing:
            errors = np.array([np.inf])
        else:
            errors = np.array([abs(positions[n] - t) for n, t in self._targets.items()])
        err = float(np.max(errors))
        progress = min(elapsed / self._duration, 1.0) if self._duration > 0 else 1.0
        if err <= self._tolerance:
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what} reached")
        elif self._stall_succeeds and elapsed > 0.3 and not missing \
                and robot.subscriptions.joints_stalled(list(self._targets)):
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0,
                                       f"{self._what} stopped {err:.3f} from the target")
        elif elapsed > self._duration + robot.ros.behaviour.trajectory_time_tolerance:
            what = "no joint state" if missing else f"max error {err:.3f}"
            self._final = ActionStatus(ActionState.FAILED, progress,
                                       f"{self._what} not reached after {elapsed:.1f} s ({what})",
                                       failure="not_reached")
        else:
            return ActionStatus(ActionState.RUNNING, progress, f"{self._what}: max error {err:.3f}")
        return self._final

    def cancel(self) -> None:
        if self.status().state.done:
            return
        positions = self._robot.subscriptions.joint_positions()
        for topic, names in self._topics_names:
            if all(n in positions for n in names):
                self._robot._send_trajectory(topic, names, [[positions[n] for n in names]], [0.2])
        self._final = ActionStatus(ActionState.CANCELLED, 0.0, f"{self._what} cancelled")
