"""A ``nav2_msgs/NavigateToPose`` action server over a navigator of the robot side's own (the sim
bridge's: the lab's cost-map navigator), serving what Nav2's BT navigator serves.

Action (server, in; rclpy's default action QoS): ``navigation.action`` (default
``/navigate_to_pose``) of :class:`~anticipate.robot.ros2.config.NavigationConfig`.

- a goal not in ``frames.map`` or not finite is rejected;
- an accepted goal drives the :class:`NavigationTarget` there; a new goal while one runs moves
  the navigation to it and ends the old goal ABORTED with an empty error code, as Nav2 does;
- feedback every :meth:`NavigateToPoseServer.update`: ``current_pose`` (``map``),
  ``distance_remaining`` (along the path), ``navigation_time``, ``estimated_time_remaining``
  (distance over the current speed);
- the result: SUCCEEDED when the navigator arrived; ABORTED with the error code of the
  navigator's failure (:data:`ERROR_CODES`, Nav2 Jazzy's planner and controller codes, which its
  BT navigator passes on) and ``"<failure>: <message>"`` as ``error_msg``: a goal inside a wall
  or an obstacle, no path, no progress for good; ABORTED :data:`INTERRUPTED` when a direct base
  command took the base; CANCELED after a cancel request (always accepted).

Nothing here blocks the caller's thread: goals and cancel requests are taken in the executor's
callbacks, and :meth:`NavigateToPoseServer.update` (the host's loop, e.g. once per simulation
step) finishes them with :func:`~anticipate.sim.ros2.action_goals.end_goal`; a running goal's
status is ``ACCEPTED`` until it ends (see there why).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from nav2_msgs.action import NavigateToPose
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node

from anticipate.robot.interface import ActionState, ActionStatus
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    make_pose_stamped,
    parse_pose_stamped,
    sec_to_duration,
)
from anticipate.sim.ros2.action_goals import end_goal, unexpected_execute

__all__ = ["ERROR_CODES", "INTERRUPTED", "NavigationTarget", "NavigateToPoseServer"]

ERROR_CODES: dict[str, int] = {
    "goal_in_collision": 206,  # ComputePathToPose GOAL_OCCUPIED
    "no_path": 208,  # ComputePathToPose NO_VALID_PATH
    "no_progress": 105,  # FollowPath FAILED_TO_MAKE_PROGRESS
}
"""The ``error_code`` of the result for each failure name of the navigator (another failure:
200, ComputePathToPose UNKNOWN)."""

UNKNOWN = 200
INTERRUPTED = 100
"""The ``error_code`` when a direct base command stopped the navigation (FollowPath UNKNOWN)."""


class NavigationTarget(Protocol):
    """The navigator the server drives (the sim bridge's :class:`~anticipate.sim.ros2.actuation.SimActuation`)."""

    def start_navigation(self, goal: np.ndarray, stamp: float) -> None:
        """Drives to ``goal`` ``(x, y, theta)`` in ``map`` (moves a running navigation there);
        ``stamp`` is the goal's header stamp."""

    def cancel_navigation(self) -> None:
        """Stops the navigation."""

    def navigation_status(self) -> ActionStatus | None:
        """Status of the navigation the last goal started (None: none, or a direct base command
        took the base)."""

    def navigation_feedback(self) -> tuple[np.ndarray, float, float]:
        """``(pose in map, distance remaining along the path in m, planar speed in m/s)``."""


@dataclass
class _Goal:
    handle: ServerGoalHandle
    started: float


class NavigateToPoseServer:
    """Serves ``NavigateToPose`` with ``target`` (see the module docstring).

    Args:
        node: The node that serves it.
        ros: The action's name (``navigation.action``) and the ``map`` frame.
        target: The navigator.
        clock: The robot clock (stamps and ``navigation_time``), s.
        on_rejected: Called with the reason of every rejected goal.
    """

    def __init__(self, node: Node, ros: Ros2Config, target: NavigationTarget,
                 clock: Callable[[], float], on_rejected: Callable[[str], None] | None = None) -> None:
        self.ros = ros
        self.target = target
        self._clock = clock
        self._on_rejected = on_rejected
        self._active: _Goal | None = None
        self.goals = 0
        """Goals accepted."""
        self.outcomes: list[tuple[float, str, int, str]] = []
        """``(robot time, status, error_code, error_msg)`` of every goal that ended, oldest first
        (``succeeded``, ``aborted``, ``canceled``)."""
        self.server = ActionServer(node, NavigateToPose, ros.navigation.action, unexpected_execute,
                                   goal_callback=self._on_goal,
                                   handle_accepted_callback=self._on_accepted,
                                   cancel_callback=lambda _handle: CancelResponse.ACCEPT)

    # ---- executor callbacks -----------------------------------------------------------------
    def _on_goal(self, goal: NavigateToPose.Goal) -> GoalResponse:
        try:
            parse_pose_stamped(goal.pose, self.ros.frames.map)
        except MalformedMessage as exc:
            if self._on_rejected is not None:
                self._on_rejected(f"{self.ros.navigation.action}: goal rejected ({exc})")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        if self._active is not None:
            self._finish(self._active, "aborted", 0, "preempted by a new goal")
        goal, stamp = parse_pose_stamped(handle.request.pose, self.ros.frames.map)
        self._active = _Goal(handle, self._clock())
        self.goals += 1
        self.target.start_navigation(goal, stamp if stamp > 0 else self._clock())

    # ---- the host's loop --------------------------------------------------------------------
    def update(self) -> None:
        """Publishes the running goal's feedback, or finishes it (cancel, arrival, failure)."""
        goal = self._active
        if goal is None:
            return
        if goal.handle.is_cancel_requested:
            self.target.cancel_navigation()
            self._finish(goal, "canceled", 0, "")
            return
        status = self.target.navigation_status()
        if status is None or status.state is ActionState.CANCELLED:
            self._finish(goal, "aborted", INTERRUPTED, "interrupted: a direct base command took the base")
        elif status.state is ActionState.SUCCEEDED:
            self._finish(goal, "succeeded", 0, "")
        elif status.state is ActionState.FAILED:
            failure = status.failure or "navigation_failed"
            self._finish(goal, "aborted", ERROR_CODES.get(failure, UNKNOWN), f"{failure}: {status.message}")
        else:
            self._feedback(goal)

    def abort_all(self) -> None:
        """Aborts the running goal (the host stops); its result goes out at the next spin."""
        if self._active is not None:
            self._finish(self._active, "aborted", UNKNOWN, "the navigator stopped")

    def _feedback(self, goal: _Goal) -> None:
        now = self._clock()
        pose, remaining, speed = self.target.navigation_feedback()
        fb = NavigateToPose.Feedback(current_pose=make_pose_stamped(pose, self.ros.frames.map, now),
                                     navigation_time=sec_to_duration(now - goal.started),
                                     distance_remaining=float(remaining))
        if speed > 0.01 and math.isfinite(remaining):
            fb.estimated_time_remaining = sec_to_duration(remaining / speed)
        goal.handle.publish_feedback(fb)

    def _finish(self, goal: _Goal, how: str, code: int, text: str) -> None:
        if goal is self._active:
            self._active = None
        self.outcomes.append((self._clock(), how, code, text))
        end_goal(goal.handle, how, NavigateToPose.Result(error_code=code, error_msg=text))

