"""The handle of a Nav2 navigation: what both ways of reaching Nav2 share.

``navigation.interface`` picks the transport (one module each):
:mod:`~anticipate.robot.ros2.nav_action` (``action``, the default: ``nav2_msgs/NavigateToPose``
with feedback and a result) and :mod:`~anticipate.robot.ros2.nav_goal_pose` (``goal_pose``: a
``PoseStamped`` topic, for stacks without the action). The transports' topics and actions are
listed there. This module holds what they share:

- the goal (``(x, y, theta)`` in ``map``) and :meth:`NavigationGoalHandle.update_goal`, which
  re-sends only a goal that moved at least ``behaviour.goal_update_threshold``;
- the guards, the same for both transports:

  - ``FAILED`` ``stale_state``: no fresh ``map`` pose (``safety.stale_state_timeout``); Nav2 is
    stopped;
  - ``FAILED`` ``tick_stall``: nobody polled the handle for ``safety.tick_stall_timeout`` (the
    backend's command timer finds that); Nav2 is stopped;
  - ``FAILED`` ``no_progress``: the distance to go did not shrink by
    ``behaviour.nav_min_progress`` (nor, within the tolerance, the yaw error by 0.05 rad) for the
    transport's timeout; Nav2 is stopped;
- ``CANCELLED``: :meth:`~NavigationGoalHandle.cancel` (Nav2 stopped), or superseded by a new
  goal or a direct base command;
- ``RUNNING`` "paused for the separation guard: ...": the backend's speed-and-separation guard
  (:meth:`~anticipate.robot.separation.SeparationGuard.hold_navigation`) stopped Nav2 (the
  transport's stop: the goal cancelled) because a person is too close for the speed Nav2
  drives at; :meth:`~NavigationGoalHandle.resume` sends the same goal again once they are clear
  (progress is measured afresh). A goal moved meanwhile is kept and sent on resume.

The backend's command timer polls a running navigation between ticks too, so a stale state or a
lack of progress stops Nav2 even while the tree is busy.
"""

from __future__ import annotations

import abc
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import wrap_angle
from anticipate.robot.interface import ActionState, ActionStatus, NavigationHandle

if TYPE_CHECKING:  # the backend creates these handles: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["NavigationGoalHandle"]


class NavigationGoalHandle(NavigationHandle, abc.ABC):
    """A Nav2 goal; a transport sends it, stops it and tells how it goes.

    Args:
        robot: The backend that sends the goal.
        goal: ``(x, y, theta)`` in ``map``.
        tolerance: Distance to the goal that counts as arrived, m.
        yaw_tolerance: Yaw error that counts as arrived, rad.
    """

    def __init__(self, robot: Ros2Robot, goal: np.ndarray, tolerance: float,
                 yaw_tolerance: float) -> None:
        self._robot = robot
        self._tolerance = tolerance
        self._yaw_tolerance = yaw_tolerance
        self._final: ActionStatus | None = None
        self._goal = np.full(3, np.nan)
        self._start_dist = float("inf")
        self._best = self._start_dist
        self._best_yaw = math.pi
        self._last_progress = -math.inf
        self._paused: str | None = None  # why the separation guard holds the navigation
        self.update_goal(goal)

    # ---- the transport's part --------------------------------------------------------------
    @abc.abstractmethod
    def _send(self, goal: np.ndarray) -> None:
        """Sends ``goal`` to Nav2 (a new one, or a moved one)."""

    @abc.abstractmethod
    def _stop(self) -> None:
        """Stops Nav2 (this navigation ended early)."""

    @abc.abstractmethod
    def _poll_transport(self, now: float, pose: np.ndarray) -> ActionStatus:
        """The status from the transport, at ``now`` with the fresh ``map`` pose ``pose``."""

    def _pause_transport(self) -> None:
        """Stops Nav2 for a pause (default: as :meth:`_stop`)."""
        self._stop()

    # ---- shared -----------------------------------------------------------------------------
    @property
    def goal(self) -> np.ndarray:
        """The current goal ``(x, y, theta)`` in ``map``."""
        return self._goal.copy()

    @property
    def running(self) -> bool:
        """Not finished yet (without polling)."""
        return self._final is None

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal of the running navigation (re-sent to Nav2).

        A goal that moved less than ``behaviour.goal_update_threshold`` (m, or rad of yaw) is
        kept: Alg. 2 re-evaluates the goal every tick, and re-sending it at the tick rate would
        make Nav2 replan all the time. A non-finite goal is ignored.
        """
        new = np.asarray(goal, dtype=float).reshape(-1)[:3]
        if self._final is not None or new.size < 3 or not np.all(np.isfinite(new)):
            return
        robot = self._robot
        threshold = robot.ros.behaviour.goal_update_threshold
        if np.all(np.isfinite(self._goal)) and np.hypot(*(new[:2] - self._goal[:2])) < threshold \
                and abs(wrap_angle(new[2] - self._goal[2])) < threshold:
            return
        self._goal = new.copy()
        if self._paused is not None:
            return  # sent on resume
        self._send(self._goal)
        pose = robot.subscriptions.map_pose()
        self.restart_progress(float(np.hypot(*(self._goal[:2] - pose[:2]))) if pose is not None
                              else float("inf"), pose)

    def restart_progress(self, distance: float, pose: np.ndarray | None = None) -> None:
        """Measures progress afresh from ``distance`` to go (a new goal, the first feedback)."""
        self._start_dist = distance
        self._best = distance
        if pose is not None:
            self._best_yaw = abs(wrap_angle(self._goal[2] - pose[2]))
        self._last_progress = self._robot.now()

    def status(self) -> ActionStatus:
        self._robot._touch()
        return self.poll()

    def poll(self) -> ActionStatus:
        """The status, without counting as a poll of the tree (the backend's timer calls it)."""
        if self._final is not None:
            return self._final
        robot = self._robot
        pose = robot.subscriptions.map_pose()
        if pose is None or robot.subscriptions.is_stale():
            return self.finish(ActionStatus(ActionState.FAILED, 0.0,
                                            "no fresh robot pose: navigation stopped",
                                            failure="stale_state"), stop=True)
        if self._paused is not None:
            return ActionStatus(ActionState.RUNNING, self.progress(self.errors(pose)[0]),
                                f"paused for the separation guard: {self._paused}")
        return self._poll_transport(robot.now(), pose)

    @property
    def paused(self) -> bool:
        """The separation guard holds this navigation (Nav2 stopped)."""
        return self._paused is not None and self._final is None

    def pause(self, reason: str) -> None:
        """Stops Nav2 for the separation guard (``reason``: what the status message says); the
        handle stays RUNNING. No-op once done; a paused one only takes the new reason."""
        if self._final is not None:
            return
        first = self._paused is None
        self._paused = reason
        if first:
            self._pause_transport()

    def resume(self) -> None:
        """Sends the goal to Nav2 again after :meth:`pause` (no-op when not paused or done)."""
        if self._final is not None or self._paused is None:
            return
        self._paused = None
        self._send(self._goal)
        pose = self._robot.subscriptions.map_pose()
        self.restart_progress(self.errors(pose)[0] if pose is not None else float("inf"), pose)

    def errors(self, pose: np.ndarray) -> tuple[float, float]:
        """``(distance, yaw error)`` of ``pose`` from the goal, m and rad."""
        return (float(np.hypot(*(self._goal[:2] - pose[:2]))),
                abs(float(wrap_angle(self._goal[2] - pose[2]))))

    def arrived(self, pose: np.ndarray) -> bool:
        """``pose`` is within the handle's tolerances of the goal."""
        dist, yaw_err = self.errors(pose)
        return dist <= self._tolerance and yaw_err <= self._yaw_tolerance

    def no_progress(self, now: float, remaining: float, yaw_err: float, timeout: float) -> ActionStatus | None:
        """The ``no_progress`` failure (Nav2 stopped) when ``remaining`` (m to go) did not shrink
        for ``timeout`` s (0: never), else None; records progress."""
        if remaining < self._best - self._robot.ros.behaviour.nav_min_progress:
            self._best = remaining
            self._last_progress = now
        elif remaining <= self._tolerance and yaw_err < self._best_yaw - 0.05:
            self._best_yaw = yaw_err  # turning on the spot toward the goal yaw is progress
            self._last_progress = now
        if timeout <= 0 or now - self._last_progress <= timeout:
            return None
        return self.finish(ActionStatus(ActionState.FAILED, self.progress(remaining),
                                        f"no progress for {timeout:.0f} s, {remaining:.2f} m to go",
                                        failure="no_progress"), stop=True)

    def progress(self, remaining: float) -> float:
        """The fraction of the start distance covered, 0..1."""
        if not math.isfinite(self._start_dist) or self._start_dist <= 0:
            return 0.0
        return float(np.clip(1.0 - remaining / self._start_dist, 0.0, 1.0))

    def finish(self, status: ActionStatus, stop: bool) -> ActionStatus:
        """Ends the navigation with ``status`` (and stops Nav2 with ``stop``); returns ``status``."""
        if self._final is None:
            self._final = status
            if stop:
                self._stop()
        return self._final

    def cancel(self) -> None:
        if self._final is None:
            self.finish(ActionStatus(ActionState.CANCELLED, 0.0, "navigation cancelled"), True)

    def supersede(self, stop: bool = False) -> None:
        """Ends the navigation as CANCELLED: a newer goal took over (``stop`` False: it preempts
        this one in Nav2) or a direct base command (``stop`` True: Nav2 is stopped)."""
        self.finish(ActionStatus(ActionState.CANCELLED, 0.0, "superseded by a newer command"), stop)
