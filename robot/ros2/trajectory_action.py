"""One ``control_msgs/FollowJointTrajectory`` goal of :class:`~anticipate.robot.ros2.backend.Ros2Robot`
to one joint trajectory controller.

Actions (client, out; one ``rclpy.action.ActionClient`` per controller, names from
:class:`~anticipate.robot.ros2.config.ControllerConfig`, rclpy's default action QoS):
``controllers.arm[arm]``, ``controllers.head``, ``controllers.gripper[arm]``. Each goal carries
the trajectory (a zero header stamp: start now), a position ``goal_tolerance`` per joint, the
configured ``path_tolerance`` and ``goal_time_tolerance`` (see
:func:`~anticipate.robot.ros2.messages.make_follow_joint_trajectory_goal`).

The outcome of a :class:`TrajectoryGoal` (None while it runs):

- ``SUCCEEDED``: the controller reported success;
- ``FAILED`` with the name of the result's ``error_code`` (:data:`ERROR_FAILURES`:
  ``invalid_goal``, ``invalid_joints``, ``old_header_timestamp``, ``path_tolerance_violated``,
  ``goal_tolerance_violated``; ``trajectory_aborted`` for another code) and its
  ``error_string`` in the message, when the controller aborted the goal;
- ``FAILED`` ``trajectory_preempted``: the controller cancelled it without our asking (a newer
  goal from someone else took the controller);
- ``FAILED`` ``trajectory_rejected``: the controller refused the goal;
- ``FAILED`` ``controller_unavailable``: no action server for ``controllers.server_timeout``
  (robot clock); the goal is sent as soon as the server is there until then;
- ``CANCELLED``: :meth:`TrajectoryGoal.cancel` (the controller is asked to cancel; it holds
  the joints where they are).

The goal's responses arrive in the executor's callbacks (the backend's ``spin``), under the
backend's lock.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable

from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient
from rclpy.task import Future

from anticipate.robot.interface import ActionState, ActionStatus

__all__ = ["ERROR_FAILURES", "TrajectoryGoal"]

_Result = FollowJointTrajectory.Result
ERROR_FAILURES: dict[int, str] = {
    _Result.INVALID_GOAL: "invalid_goal",
    _Result.INVALID_JOINTS: "invalid_joints",
    _Result.OLD_HEADER_TIMESTAMP: "old_header_timestamp",
    _Result.PATH_TOLERANCE_VIOLATED: "path_tolerance_violated",
    _Result.GOAL_TOLERANCE_VIOLATED: "goal_tolerance_violated",
}
"""The failure name of each ``FollowJointTrajectory`` result error code."""

_ORDER = itertools.count(1)


class TrajectoryGoal:
    """A ``FollowJointTrajectory`` goal sent to one controller (outcomes in the module docstring).

    Args:
        client: The controller's action client.
        controller: The controller's key, for the messages.
        action: The client's action name, for the messages.
        goal: The goal.
        now: The robot clock, s.
        server_timeout: How long to wait for the action server, s.
        lock: The backend's lock (the responses arrive in executor callbacks).
    """

    def __init__(self, client: ActionClient, controller: str, action: str,
                 goal: FollowJointTrajectory.Goal, now: Callable[[], float], server_timeout: float,
                 lock: threading.RLock) -> None:
        self.controller = controller
        self.action = action
        self._client = client
        self._goal = goal
        self._now = now
        self._timeout = server_timeout
        self._lock = lock
        self._since = now()
        self._sent = False
        self._handle = None  # the ClientGoalHandle: the client keeps only a weak reference
        self._cancel_on_accept = False
        self.outcome: ActionStatus | None = None
        """The final status (None while the goal runs)."""
        self.order = 0
        """When it ended, in the order of all goals' outcomes (0 while it runs)."""
        self.poll()

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def poll(self) -> ActionStatus | None:
        """Sends the goal once the server is there (or fails after the timeout); the outcome."""
        with self._lock:
            if self.outcome is None and not self._sent:
                if self._client.server_is_ready():
                    self._sent = True
                    self._client.send_goal_async(self._goal).add_done_callback(self._on_response)
                elif self._now() - self._since > self._timeout:
                    self._end(ActionState.FAILED, f"{self.controller}: no FollowJointTrajectory "
                              f"server on {self.action} within {self._timeout:.1f} s",
                              "controller_unavailable")
            return self.outcome

    def cancel(self) -> None:
        """Ends the goal as CANCELLED and asks the controller to cancel it (once accepted)."""
        with self._lock:
            if self.outcome is not None:
                return
            self._end(ActionState.CANCELLED, f"{self.controller}: cancelled")
            if self._handle is not None:
                self._handle.cancel_goal_async()
            else:
                self._cancel_on_accept = True

    def _end(self, state: ActionState, message: str, failure: str | None = None) -> None:
        self.outcome = ActionStatus(state, 1.0 if state is ActionState.SUCCEEDED else 0.0, message,
                                    failure=failure)
        self.order = next(_ORDER)

    def _on_response(self, future: Future) -> None:
        with self._lock:
            handle = future.result()
            if handle is None or not handle.accepted:
                if self.outcome is None:
                    self._end(ActionState.FAILED, f"{self.controller}: the controller rejected "
                              "the trajectory", "trajectory_rejected")
                return
            self._handle = handle
            if self._cancel_on_accept:
                handle.cancel_goal_async()
                return
            handle.get_result_async().add_done_callback(self._on_result)

    def _on_result(self, future: Future) -> None:
        with self._lock:
            response = future.result()
            if self.outcome is not None or response is None:
                return
            status, result = response.status, response.result
            text = f" ({result.error_string})" if result.error_string else ""
            if status == GoalStatus.STATUS_SUCCEEDED:
                self._end(ActionState.SUCCEEDED, f"{self.controller}: done")
            elif status == GoalStatus.STATUS_CANCELED:
                self._end(ActionState.FAILED, f"{self.controller}: cancelled by the controller{text}",
                          "trajectory_preempted")
            else:
                failure = ERROR_FAILURES.get(result.error_code, "trajectory_aborted")
                self._end(ActionState.FAILED, f"{self.controller}: aborted, error {result.error_code} "
                          f"{failure}{text}", failure)
