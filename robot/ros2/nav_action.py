"""Nav2 through the BT navigator's ``NavigateToPose`` action (``navigation.interface: action``, the
default).

Action (client, out, rclpy's default action QoS): ``navigation.action``
(``nav2_msgs/action/NavigateToPose``, default ``/navigate_to_pose``): the goal (``map``, stamped
now, ``navigation.behavior_tree``), a new goal whenever
:meth:`~anticipate.robot.ros2.navigation.NavigationGoalHandle.update_goal` moves it (Nav2
preempts the old one, whose result is then ignored), a cancel request to stop it. Topic (out,
reliable): ``topics.cmd_vel``, one zero twist on a stop.

Statuses, beyond the shared guards of :mod:`~anticipate.robot.ros2.navigation`:

- ``RUNNING``: waiting for the action server, or on the way; ``progress`` is the fraction of the
  feedback's first ``distance_remaining`` covered (the straight distance before any feedback);
- ``SUCCEEDED``: the action succeeded and the ``map`` pose is within ``tolerance`` and
  ``yaw_tolerance`` of the goal;
- ``FAILED`` ``not_at_goal``: the action succeeded but the pose stayed outside the tolerances
  for ``safety.stale_state_timeout`` after it (a tighter tolerance than Nav2's goal checker);
- ``FAILED`` ``nav_aborted`` / ``nav_canceled``: Nav2 aborted the goal, or cancelled it without
  our asking; the message has the result's ``error_code`` and ``error_msg``. It reaches the
  handle with the result, so the tree sees it at its next tick;
- ``FAILED`` ``nav_rejected``: Nav2 refused the goal;
- ``FAILED`` ``nav_unavailable``: no action server for ``navigation.server_timeout`` (robot
  clock); the goal is sent as soon as the server is there until then;
- ``FAILED`` ``no_progress``: the feedback's distance did not shrink for
  ``navigation.no_progress_timeout`` (an extra guard; Nav2's recoveries come first);
- ``RUNNING`` paused for the separation guard (see :mod:`~anticipate.robot.ros2.navigation`): the
  goal is cancelled (its CANCELED result ignored) and a zero twist sent; the resume sends the
  same goal anew.

Responses and feedback arrive in the executor's callbacks (the backend's ``spin``), under the
backend's lock.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.task import Future

from anticipate.robot.interface import ActionState, ActionStatus
from anticipate.robot.ros2.navigation import NavigationGoalHandle

if TYPE_CHECKING:  # the backend creates these handles: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["NavigateToPoseNavigation"]


class NavigateToPoseNavigation(NavigationGoalHandle):
    """A Nav2 ``NavigateToPose`` goal; feedback drives the progress, the result ends it.

    Args:
        robot: The backend (its action client, lock and clock).
        goal: ``(x, y, theta)`` in ``map``.
        tolerance: Distance to the goal that counts as arrived, m.
        yaw_tolerance: Yaw error that counts as arrived, rad.
    """

    def __init__(self, robot: Ros2Robot, goal: np.ndarray, tolerance: float,
                 yaw_tolerance: float) -> None:
        self._since = robot.now()
        self._waiting: np.ndarray | None = None  # a goal waiting for the action server
        self._generation = 0  # of the goal sent last: responses of older ones are ignored
        self._handle = None  # its ClientGoalHandle (the client keeps only a weak reference)
        self._remaining: float | None = None  # the last feedback's distance, m
        self._succeeded_at: float | None = None
        super().__init__(robot, goal, tolerance, yaw_tolerance)

    # ---- transport --------------------------------------------------------------------------
    def _client(self) -> ActionClient:
        client = self._robot._nav_client
        assert client is not None  # the backend creates it for the action interface
        return client

    def _send(self, goal: np.ndarray) -> None:
        robot = self._robot
        with robot._lock:
            self._generation += 1
            self._handle = None
            self._remaining = None
            if not self._client().server_is_ready():
                self._waiting = goal.copy()
                return
            self._waiting = None
            gen = self._generation
            future = robot._publish_goal(goal, lambda msg: self._on_feedback(gen, msg))
            if future is not None:
                future.add_done_callback(lambda f: self._on_response(gen, f))

    def _stop(self) -> None:
        robot = self._robot
        with robot._lock:
            if self._handle is not None:
                self._handle.cancel_goal_async()
            self._waiting = None  # a goal not accepted yet is cancelled when it is (_on_response)
        robot._publish_cmd(np.zeros(3))

    def _pause_transport(self) -> None:
        robot = self._robot
        with robot._lock:
            self._generation += 1  # the cancelled goal's result is not this navigation's end
            if self._handle is not None:
                self._handle.cancel_goal_async()
            self._handle = None
            self._remaining = None
            self._waiting = None
            self._succeeded_at = None
        robot._publish_cmd(np.zeros(3))

    def _poll_transport(self, now: float, pose: np.ndarray) -> ActionStatus:
        robot = self._robot
        with robot._lock:
            if self._final is not None:
                return self._final
            dist, yaw_err = self.errors(pose)
            if self._succeeded_at is not None:
                if self.arrived(pose):
                    self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, "goal reached")
                    return self._final
                if now - self._succeeded_at > robot.config.safety.stale_state_timeout:
                    return self.finish(ActionStatus(
                        ActionState.FAILED, 1.0, f"Nav2 reached its goal but the robot is {dist:.3f} m "
                        f"/ {math.degrees(yaw_err):.1f} deg from it (tolerance {self._tolerance:.3f} m "
                        f"/ {math.degrees(self._yaw_tolerance):.1f} deg)", failure="not_at_goal"), stop=False)
                return ActionStatus(ActionState.RUNNING, 1.0, "Nav2 reached its goal")
            nav = robot.ros.navigation
            if self._waiting is not None:
                if self._client().server_is_ready():
                    self._send(self._waiting)
                elif now - self._since > nav.server_timeout:
                    return self.finish(ActionStatus(
                        ActionState.FAILED, 0.0, f"no NavigateToPose server on {nav.action} within "
                        f"{nav.server_timeout:.1f} s: is Nav2 running?", failure="nav_unavailable"),
                        stop=False)
                else:
                    return ActionStatus(ActionState.RUNNING, 0.0, f"waiting for {nav.action}")
            remaining = dist if self._remaining is None else self._remaining
            failed = self.no_progress(now, remaining, yaw_err, nav.no_progress_timeout)
            if failed is not None:
                return failed
            return ActionStatus(ActionState.RUNNING, self.progress(remaining), f"{remaining:.2f} m to go")

    # ---- executor callbacks -----------------------------------------------------------------
    def _on_feedback(self, gen: int, msg) -> None:
        distance = float(msg.feedback.distance_remaining)
        with self._robot._lock:
            if gen != self._generation or not math.isfinite(distance):
                return
            # Nav2 reports 0 until it has a path: only a distance seen once counts down to 0
            if self._remaining is None and distance > 0:
                self.restart_progress(distance)
                self._remaining = distance
            elif self._remaining is not None:
                self._remaining = distance

    def _on_response(self, gen: int, future: Future) -> None:
        with self._robot._lock:
            handle = future.result()
            if handle is None:
                return
            if not handle.accepted:
                if gen == self._generation:
                    self.finish(ActionStatus(ActionState.FAILED, 0.0, "Nav2 rejected the goal",
                                             failure="nav_rejected"), stop=False)
                return
            if gen != self._generation:
                if self._paused is not None:
                    handle.cancel_goal_async()  # accepted after the separation guard paused it
                return  # else a goal moved since: Nav2 preempts this one with the newer
            if self._final is not None:
                handle.cancel_goal_async()  # stopped before Nav2 accepted it
                return
            self._handle = handle
            handle.get_result_async().add_done_callback(lambda f: self._on_result(gen, f))

    def _on_result(self, gen: int, future: Future) -> None:
        robot = self._robot
        with robot._lock:
            response = future.result()
            if gen != self._generation or self._final is not None or response is None:
                return
            code, text = int(response.result.error_code), response.result.error_msg
            detail = f"error {code}" + (f": {text}" if text else "")
            if response.status == GoalStatus.STATUS_SUCCEEDED:
                self._succeeded_at = robot.now()
                pose = robot.subscriptions.map_pose()
                if pose is not None and self.arrived(pose):
                    self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, "goal reached")
            elif response.status == GoalStatus.STATUS_CANCELED:
                self._final = ActionStatus(ActionState.FAILED, 0.0, f"Nav2 cancelled the goal ({detail})",
                                           failure="nav_canceled")
            else:
                self._final = ActionStatus(ActionState.FAILED, 0.0, f"Nav2 aborted the goal ({detail})",
                                           failure="nav_aborted")
