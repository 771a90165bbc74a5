"""How :class:`~anticipate.robot.ros2.backend.Ros2Robot` sends trajectories to the joint trajectory
controllers it commands (the arms', the head's, the grippers'; the robot interface has no torso
motion).

Out, per ``controllers.interface``: ``action`` (the default), one
``control_msgs/FollowJointTrajectory`` action client per controller (``controllers.arm[arm]``,
``.head``, ``.gripper[arm]``; rclpy's default action QoS), each goal a
:class:`~anticipate.robot.ros2.trajectory_action.TrajectoryGoal` with a position
``goal_tolerance`` per joint (:func:`~anticipate.robot.ros2.controllers.goal_tolerances`), the
``path_tolerance`` of the joints ``controllers.path_tolerance`` names and ``goal_time_tolerance``
= ``behaviour.trajectory_time_tolerance``; ``topic``, one ``trajectory_msgs/JointTrajectory``
publisher per controller on its ``topics.*_trajectory`` (reliable QoS). Only the selected interface
is created, so a preflight asks for exactly that.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.controllers import Controller, controllers, goal_tolerances
from anticipate.robot.ros2.messages import make_follow_joint_trajectory_goal, make_joint_trajectory
from anticipate.robot.ros2.trajectory_action import TrajectoryGoal

__all__ = ["TrajectorySender"]


class TrajectorySender:
    """The backend's trajectory publishers or action clients (see the module docstring).

    Args:
        node: The backend's node.
        ros: Controllers, topics, tolerances.
        lock: The backend's lock (goals' responses arrive in executor callbacks).
        now: The robot clock, s.
    """

    def __init__(self, node: Node, ros: Ros2Config, lock: threading.RLock,
                 now: Callable[[], float]) -> None:
        self.ros = ros
        self._lock = lock
        self._now = now
        self.controllers: dict[str, Controller] = {
            k: c for k, c in controllers(ros).items() if c.kind != "torso"}
        """The controllers the robot interface commands, by key."""
        self.publishers: dict[str, Any] = {}
        self.clients: dict[str, ActionClient] = {}
        """The action clients by controller key (none with ``controllers.interface: topic``)."""
        for key, c in self.controllers.items():
            if ros.controllers.interface == "topic" and c.topic is not None:
                self.publishers[key] = node.create_publisher(JointTrajectory, c.topic,
                                                             qos.reliable(ros.qos.depth))
            elif ros.controllers.interface == "action":
                self.clients[key] = ActionClient(node, FollowJointTrajectory, c.action)
        self._goals: list[TrajectoryGoal] = []

    def send(self, controller: str, names: list[str], waypoints: list[list[float]],
             times: list[float], velocities: list[list[float]] | None = None) -> TrajectoryGoal | None:
        """Sends a trajectory of ``names`` to ``controller`` (a key of :attr:`controllers`):
        returns its action goal, or None when it went out on the topic."""
        trajectory = make_joint_trajectory(names, waypoints, times, velocities=velocities)
        if controller in self.publishers:
            self.publishers[controller].publish(trajectory)
            return None
        cfg, target = self.ros.controllers, self.controllers[controller]
        goal = make_follow_joint_trajectory_goal(
            trajectory, goal_tolerances(self.ros, target, names),
            {n: cfg.path_tolerance[n] for n in names if n in cfg.path_tolerance},
            self.ros.behaviour.trajectory_time_tolerance)
        sent = TrajectoryGoal(self.clients[controller], controller, target.action, goal, self._now,
                              cfg.server_timeout, self._lock)
        with self._lock:
            self._goals = [g for g in self._goals if not g.done] + [sent]
        return sent

    def cancel_all(self) -> None:
        """Cancels every goal still running (the backend closes)."""
        with self._lock:
            for goal in self._goals:
                goal.cancel()
