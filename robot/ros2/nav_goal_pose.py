"""Nav2 through the BT navigator's ``goal_pose`` topic (``navigation.interface: goal_pose``), for
stacks without the ``NavigateToPose`` action.

Topics (published by :class:`~anticipate.robot.ros2.backend.Ros2Robot`, reliable QoS, out):

- ``topics.goal_pose`` (``geometry_msgs/PoseStamped`` in ``map``): the goal, again whenever
  :meth:`~anticipate.robot.ros2.navigation.NavigationGoalHandle.update_goal` moves it, and the
  current pose to stop (the topic has no cancel);
- ``topics.cmd_vel`` (``geometry_msgs/TwistStamped`` or ``Twist``): one zero twist on a stop.

A topic has no feedback: the handle judges from the ``map`` pose of
:mod:`~anticipate.robot.ros2.state`. Statuses, beyond the shared guards of
:mod:`~anticipate.robot.ros2.navigation`:

- ``RUNNING``: on the way; ``progress`` is the fraction of the start distance covered;
- ``SUCCEEDED``: within ``tolerance`` (m) and ``yaw_tolerance`` (rad) of the goal;
- ``FAILED`` ``no_progress`` after ``nav.progress_timeout``.
"""

from __future__ import annotations

import numpy as np

from anticipate.robot.interface import ActionState, ActionStatus
from anticipate.robot.ros2.navigation import NavigationGoalHandle

__all__ = ["GoalPoseNavigation"]


class GoalPoseNavigation(NavigationGoalHandle):
    """A Nav2 goal sent on ``goal_pose``; arrival and progress are judged from the map pose."""

    def _send(self, goal: np.ndarray) -> None:
        self._robot._publish_goal(goal)

    def _stop(self) -> None:
        robot = self._robot
        pose = robot.subscriptions.map_pose()
        if pose is not None:
            robot._publish_goal(pose)
        robot._publish_cmd(np.zeros(3))

    def _poll_transport(self, now: float, pose: np.ndarray) -> ActionStatus:
        dist, yaw_err = self.errors(pose)
        if self.arrived(pose):
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, "goal reached")
            return self._final
        failed = self.no_progress(now, dist, yaw_err, self._robot.config.nav.progress_timeout)
        if failed is not None:
            return failed
        return ActionStatus(ActionState.RUNNING, self.progress(dist), f"{dist:.2f} m to go")
