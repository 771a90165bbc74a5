"""``control_msgs/FollowJointTrajectory`` action servers, one per joint trajectory controller, over
joints of the robot side's own (the sim bridge's simulated joints), judging tolerances as
ros2_control's ``joint_trajectory_controller`` does.

Actions (server, in; rclpy's default action QoS): every controller of
:func:`~anticipate.robot.ros2.controllers.controllers` whose joints the :class:`JointTarget` has
(``controllers.arm[arm]``, ``.head``, ``.torso``, ``.gripper[arm]``). Every goal is accepted,
then executed or ended (``error_code`` and ``error_string`` in the result):

- ABORTED ``INVALID_JOINTS``: a joint not of this controller, or a joint named twice (Jazzy's
  controller rejects such a goal; ending it with the code tells the client why);
- ABORTED ``INVALID_GOAL``: no points, a point with the wrong number of positions or a non-finite
  one, times not increasing; also the running goal when a new goal arrives ("Current goal
  preempted by new incoming action.", as the Jazzy controller ends it);
- ABORTED ``OLD_HEADER_TIMESTAMP``: a header stamp after which the whole trajectory is already
  over (a zero stamp means "start now"; a later one delays the start);
- during execution, feedback every :meth:`TrajectoryServers.update` (desired, actual, error), and
  ABORTED ``PATH_TOLERANCE_VIOLATED`` when a joint is farther than its ``path_tolerance`` from the
  desired position (0: none, the default);
- after the last point's time: SUCCEEDED once every joint is within its ``goal_tolerance`` of the
  last point (0: the default, ``behaviour.joint_tolerance``, fingers
  ``behaviour.gripper_tolerance``; -1: not checked), ABORTED ``GOAL_TOLERANCE_VIOLATED`` when not
  within ``goal_time_tolerance`` after it (0: ``behaviour.trajectory_time_tolerance``);
- CANCELED after a cancel request (always accepted).

An aborted or cancelled goal leaves its joints holding where they are. Tolerances are not
checked on a joint the target does not track (a compliant arm, which need not reach its
setpoint). Goals are taken in the executor's callbacks and finished by
:meth:`TrajectoryServers.update` (the host's loop) with
:func:`~anticipate.sim.ros2.action_goals.end_goal`; a running goal's status is ``ACCEPTED``
until it ends (see there why).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectoryPoint

from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.controllers import Controller, controllers, goal_tolerances
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    duration_to_sec,
    make_header,
    parse_joint_trajectory,
    parse_tolerances,
    stamp_to_sec,
)
from anticipate.sim.ros2.action_goals import end_goal, unexpected_execute
from anticipate.sim.ros2.playback import PlaybackTrajectory

__all__ = ["JointTarget", "TrajectoryServers"]

_Result = FollowJointTrajectory.Result


class JointTarget(Protocol):
    """The joints the servers move (the sim bridge's :class:`~anticipate.sim.ros2.actuation.SimActuation`)."""

    def has_joints(self, names: tuple[str, ...]) -> bool:
        """All of ``names`` exist."""

    def joint_states(self) -> tuple[dict[str, float], dict[str, float]]:
        """``(positions, velocities)`` by joint name, as the robot reports them."""

    def play(self, controller: Controller, names: list[str], positions: np.ndarray,
             times: np.ndarray, start: float) -> None:
        """Executes ``(P, J)`` positions of ``names`` at ``times`` after ``start`` (robot clock)."""

    def hold(self, controller: Controller, names: list[str]) -> None:
        """Stops the motion of ``names`` where they are."""

    def tracks(self, name: str) -> bool:
        """Joint ``name`` follows its position command now (False: a compliant arm's)."""


@dataclass
class _Goal:
    handle: ServerGoalHandle
    controller: Controller
    names: list[str]
    positions: np.ndarray
    times: np.ndarray
    trajectory: PlaybackTrajectory
    start: float
    goal_tolerance: dict[str, float]
    path_tolerance: dict[str, float]
    goal_time: float


class TrajectoryServers:
    """Serves ``FollowJointTrajectory`` for each controller ``target`` has (module docstring).

    Args:
        node: The node that serves them.
        ros: The controllers' names and joints, the default tolerances.
        target: The joints.
        clock: The robot clock (stamps, execution time), s.
        on_rejected: Called with the reason of every goal ended with an error before it moved.
    """

    def __init__(self, node: Node, ros: Ros2Config, target: JointTarget, clock: Callable[[], float],
                 on_rejected: Callable[[str], None] | None = None) -> None:
        self.ros = ros
        self.target = target
        self._clock = clock
        self._on_rejected = on_rejected
        self.controllers = {k: c for k, c in controllers(ros).items() if target.has_joints(c.joints)}
        """The controllers served, by key."""
        self._active: dict[str, _Goal] = {}
        self.outcomes: list[tuple[float, str, str, int, str]] = []
        """``(robot time, controller key, status, error_code, error_string)`` of every goal that
        ended, oldest first (``succeeded``, ``aborted``, ``canceled``)."""
        self.servers = [
            ActionServer(node, FollowJointTrajectory, c.action, unexpected_execute,
                         goal_callback=lambda _goal: GoalResponse.ACCEPT,
                         handle_accepted_callback=functools.partial(self._on_accepted, key),
                         cancel_callback=lambda _handle: CancelResponse.ACCEPT)
            for key, c in self.controllers.items()]

    # ---- executor callbacks -----------------------------------------------------------------
    def _on_accepted(self, key: str, handle: ServerGoalHandle) -> None:
        controller = self.controllers[key]
        if key in self._active:
            self._finish(self._active.pop(key), "aborted", _Result.INVALID_GOAL,
                         "Current goal preempted by new incoming action.")
        try:
            goal = self._goal(controller, handle)
        except _Refused as exc:
            if self._on_rejected is not None:
                self._on_rejected(f"{controller.action}: {exc.text}")
            self._end(controller, handle, "aborted", exc.code, exc.text)
            return
        self._active[key] = goal
        self.target.play(controller, goal.names, goal.positions, goal.times, goal.start)

    def _goal(self, controller: Controller, handle: ServerGoalHandle) -> _Goal:
        request = handle.request
        names = list(request.trajectory.joint_names)
        unknown = [n for n in names if n not in controller.joints]
        if unknown or len(set(names)) != len(names) or not names:
            raise _Refused(_Result.INVALID_JOINTS, f"joints {names} are not distinct joints of "
                           f"{controller.key} {list(controller.joints)}")
        try:
            _names, positions, times = parse_joint_trajectory(request.trajectory)
        except MalformedMessage as exc:
            raise _Refused(_Result.INVALID_GOAL, str(exc)) from None
        if np.any(np.diff(times) <= 0) or times[0] < 0:
            raise _Refused(_Result.INVALID_GOAL, f"times from start {times.tolist()} do not increase")
        now = self._clock()
        stamp = stamp_to_sec(request.trajectory.header.stamp)
        start = stamp if stamp > 0 else now
        if start + float(times[-1]) < now:
            raise _Refused(_Result.OLD_HEADER_TIMESTAMP,
                           f"the trajectory ended at {start + float(times[-1]):.3f} s, before now ({now:.3f} s)")
        actual = self.target.joint_states()[0]
        goal_tol = goal_tolerances(self.ros, controller, names)
        goal_tol.update({n: v for n, v in parse_tolerances(request.goal_tolerance).items() if v != 0})
        path_tol = {n: v for n, v in parse_tolerances(request.path_tolerance).items() if v != 0}
        goal_time = duration_to_sec(request.goal_time_tolerance) or self.ros.behaviour.trajectory_time_tolerance
        trajectory = PlaybackTrajectory(names, np.array([actual.get(n, 0.0) for n in names]),
                                        positions, times)
        return _Goal(handle, controller, names, positions, times, trajectory, start, goal_tol,
                     path_tol, goal_time)

    # ---- the host's loop --------------------------------------------------------------------
    def update(self) -> None:
        """Checks every running goal (module docstring): feedback, or its end."""
        if not self._active:
            return
        now = self._clock()
        positions, velocities = self.target.joint_states()
        for key, goal in list(self._active.items()):
            if goal.handle.is_cancel_requested:
                self.target.hold(goal.controller, goal.names)
                self._finish(self._active.pop(key), "canceled", _Result.SUCCESSFUL, "")
                continue
            ended = self._check(goal, now - goal.start, positions, velocities)
            if ended is not None:
                del self._active[key]
                if ended[0] != "succeeded":
                    self.target.hold(goal.controller, goal.names)
                self._finish(goal, *ended)

    def _check(self, goal: _Goal, t: float, positions: Mapping[str, float],
               velocities: Mapping[str, float]) -> tuple[str, int, str] | None:
        names = goal.names
        desired, desired_v = goal.trajectory.sample(t)
        actual = np.array([positions.get(n, np.nan) for n in names])
        error = desired - actual
        tracked = [self.target.tracks(n) for n in names]
        self._feedback(goal, desired, desired_v, actual,
                       np.array([velocities.get(n, 0.0) for n in names]))
        if t <= goal.trajectory.duration:
            for i, n in enumerate(names):
                tol = goal.path_tolerance.get(n, 0.0)
                if tracked[i] and tol > 0 and not abs(error[i]) <= tol:
                    return ("aborted", _Result.PATH_TOLERANCE_VIOLATED,
                            f"Aborted due to path tolerance violation: {n} is {abs(error[i]):.4f} from "
                            f"the desired position (tolerance {tol:g}) {t:.2f} s into the trajectory")
            return None
        final = goal.trajectory.sample(goal.trajectory.duration)[0]
        off = [(n, abs(final[i] - actual[i]), goal.goal_tolerance[n]) for i, n in enumerate(names)
               if tracked[i] and goal.goal_tolerance[n] > 0
               and not abs(final[i] - actual[i]) <= goal.goal_tolerance[n]]
        if not off:
            return ("succeeded", _Result.SUCCESSFUL, "Goal successfully reached!")
        if t > goal.trajectory.duration + goal.goal_time:
            what = ", ".join(f"{n} {err:.4f} from its goal (tolerance {tol:g})" for n, err, tol in off)
            return ("aborted", _Result.GOAL_TOLERANCE_VIOLATED,
                    f"Aborted due to goal tolerance violation: {what} {goal.goal_time:g} s after "
                    "the trajectory's end")
        return None

    def _feedback(self, goal: _Goal, desired: np.ndarray, desired_v: np.ndarray, actual: np.ndarray,
                  actual_v: np.ndarray) -> None:
        def point(q: np.ndarray, qd: np.ndarray) -> JointTrajectoryPoint:
            return JointTrajectoryPoint(positions=[float(v) for v in q], velocities=[float(v) for v in qd])
        fb = FollowJointTrajectory.Feedback(header=make_header("", self._clock()), joint_names=goal.names,
                                            desired=point(desired, desired_v), actual=point(actual, actual_v),
                                            error=point(desired - actual, desired_v - actual_v))
        goal.handle.publish_feedback(fb)

    def abort_all(self) -> None:
        """Aborts the running goals (the host stops); their results go out at the next spin."""
        for key in list(self._active):
            self._finish(self._active.pop(key), "aborted", _Result.INVALID_GOAL, "the controller stopped")

    def _finish(self, goal: _Goal, how: str, code: int, text: str) -> None:
        self._end(goal.controller, goal.handle, how, code, text)

    def _end(self, controller: Controller, handle: ServerGoalHandle, how: str, code: int,
             text: str) -> None:
        self.outcomes.append((self._clock(), controller.key, how, code, text))
        end_goal(handle, how, FollowJointTrajectory.Result(error_code=code, error_string=text))


class _Refused(Exception):
    """A goal ended before it moved: its error code and text."""

    def __init__(self, code: int, text: str) -> None:
        super().__init__(text)
        self.code = code
        self.text = text
