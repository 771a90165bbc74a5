"""The handle of a Nav2 navigation sent on the BT navigator's ``goal_pose`` topic.

Topics (published by :class:`~anticipate.robot.ros2.backend.Ros2Robot`, reliable QoS, out):

- ``topics.goal_pose`` (``geometry_msgs/PoseStamped`` in ``map``): the goal, again whenever
  :meth:`NavigationGoalHandle.update_goal` moves it, and the current pose to stop (Nav2 has no
  cancel topic);
- ``topics.cmd_vel`` (``geometry_msgs/TwistStamped`` or ``Twist``): one zero twist on a stop.

Without ``nav2_msgs`` there is no action feedback: the handle judges from the ``map`` pose of
:mod:`~anticipate.robot.ros2.state`. Statuses:

- ``RUNNING``: on the way; ``progress`` is the fraction of the start distance covered;
- ``SUCCEEDED``: within ``tolerance`` (m) and ``yaw_tolerance`` (rad) of the goal;
- ``FAILED`` ``stale_state``: no fresh ``map`` pose (``safety.stale_state_timeout``); Nav2 is
  stopped;
- ``FAILED`` ``no_progress``: the distance did not shrink by ``behaviour.nav_min_progress`` (nor,
  within the tolerance, the yaw error by 0.05 rad) for ``nav.progress_timeout``; Nav2 is stopped;
- ``FAILED`` ``tick_stall``: nobody polled the handle for ``safety.tick_stall_timeout`` (the
  backend's command timer finds that); Nav2 is stopped;
- ``CANCELLED``: :meth:`~NavigationGoalHandle.cancel` (Nav2 stopped), or superseded by a new
  goal or a direct base command (Nav2 left to the newer command).

The backend's command timer polls a running navigation between ticks too, so a stale state or
a lack of progress stops Nav2 even while the tree is busy.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import wrap_angle
from anticipate.robot.interface import ActionState, ActionStatus, NavigationHandle

if TYPE_CHECKING:  # the backend creates these handles: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["NavigationGoalHandle"]


class NavigationGoalHandle(NavigationHandle):
    """A Nav2 goal sent on ``goal_pose``; arrival and progress are judged from the map pose.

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
        self.update_goal(goal)

    @property
    def goal(self) -> np.ndarray:
        """The current goal ``(x, y, theta)`` in ``map``."""
        return self._goal.copy()

    @property
    def running(self) -> bool:
        """Not finished yet (without polling)."""
        return self._final is None

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal of the running navigation (re-published to Nav2).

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
        robot._publish_goal(self._goal)
        pose = robot.subscriptions.map_pose()
        self._start_dist = float(np.hypot(*(self._goal[:2] - pose[:2]))) if pose is not None \
            else float("inf")
        self._best = self._start_dist
        self._best_yaw = abs(wrap_angle(self._goal[2] - pose[2])) if pose is not None else math.pi
        self._last_progress = robot.now()

    def status(self) -> ActionStatus:
        self._robot._touch()
        return self.poll()

    def poll(self) -> ActionStatus:
        """The status, without counting as a poll of the tree (the backend's timer calls it)."""
        if self._final is not None:
            return self._final
        robot = self._robot
        now = robot.now()
        pose = robot.subscriptions.map_pose()
        if pose is None or robot.subscriptions.is_stale():
            return self.finish(ActionStatus(ActionState.FAILED, 0.0,
                                            "no fresh robot pose: navigation stopped",
                                            failure="stale_state"), stop=True)
        dist = float(np.hypot(*(self._goal[:2] - pose[:2])))
        yaw_err = abs(wrap_angle(self._goal[2] - pose[2]))
        if dist <= self._tolerance and yaw_err <= self._yaw_tolerance:
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, "goal reached")
            return self._final
        if dist < self._best - robot.ros.behaviour.nav_min_progress:
            self._best = dist
            self._last_progress = now
        elif dist <= self._tolerance and yaw_err < self._best_yaw - 0.05:
            self._best_yaw = yaw_err  # turning on the spot toward the goal yaw is progress
            self._last_progress = now
        if now - self._last_progress > robot.config.nav.progress_timeout:
            return self.finish(ActionStatus(ActionState.FAILED, self._progress(dist),
                                            f"no progress for {robot.config.nav.progress_timeout:.0f} s, "
                                            f"{dist:.2f} m to go", failure="no_progress"), stop=True)
        return ActionStatus(ActionState.RUNNING, self._progress(dist), f"{dist:.2f} m to go")

    def _progress(self, dist: float) -> float:
        if not math.isfinite(self._start_dist) or self._start_dist <= 0:
            return 0.0
        return float(np.clip(1.0 - dist / self._start_dist, 0.0, 1.0))

    def finish(self, status: ActionStatus, stop: bool) -> ActionStatus:
        """Ends the navigation with ``status`` (and stops Nav2 with ``stop``); returns ``status``."""
        self._final = status
        if stop:
            self._robot._stop_navigation()
        return status

    def cancel(self) -> None:
        if self._final is None:
            self.finish(ActionStatus(ActionState.CANCELLED, 0.0, "navigation cancelled"), True)

    def supersede(self) -> None:
        """Ends the navigation as CANCELLED without stopping Nav2 (a newer command took over)."""
        if self._final is None:
            self._final = ActionStatus(ActionState.CANCELLED, 0.0, "superseded by a new goal")
