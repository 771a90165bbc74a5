"""The robot's joint trajectory controllers as both halves of the wire see them: one per arm, the
head, the torso and one gripper per arm, each with its joints, its ``FollowJointTrajectory``
action and its ``JointTrajectory`` topic.

Pure Python (no rclpy): the backend's trajectory clients
(:mod:`~anticipate.robot.ros2.trajectory_action`) and the simulator's trajectory servers
(:mod:`anticipate.sim.ros2.trajectory_servers`) build their lists from the same
:class:`~anticipate.robot.ros2.config.Ros2Config`, so their names always match. Controller keys:
``arm_<arm>``, ``gripper_<arm>``, ``head``, ``torso``.
"""

from __future__ import annotations

from dataclasses import dataclass

from anticipate.robot.ros2.config import Ros2Config

__all__ = ["Controller", "controllers", "arm_controller", "gripper_controller", "goal_tolerances"]


@dataclass(frozen=True)
class Controller:
    """One joint trajectory controller.

    Attributes:
        key: ``arm_left``, ``gripper_right``, ``head``, ``torso``...
        kind: ``arm``, ``gripper``, ``head`` or ``torso``.
        arm: The arm of an arm or gripper controller (None otherwise).
        joints: Its joints, in the config's order.
        action: Its ``control_msgs/FollowJointTrajectory`` action.
        topic: Its ``trajectory_msgs/JointTrajectory`` topic (None: it has none in the config).
    """

    key: str
    kind: str
    arm: str | None
    joints: tuple[str, ...]
    action: str
    topic: str | None


def arm_controller(arm: str) -> str:
    """The key of ``arm``'s controller."""
    return f"arm_{arm}"


def gripper_controller(arm: str) -> str:
    """The key of ``arm``'s gripper controller."""
    return f"gripper_{arm}"


def controllers(ros: Ros2Config) -> dict[str, Controller]:
    """Every controller of ``ros`` by key: an arm or gripper needs its joints and its action in
    the config (its topic is optional); the head and the torso are always there."""
    t, c, j = ros.topics, ros.controllers, ros.joints
    out: dict[str, Controller] = {}
    for arm, names in j.arms.items():
        if arm in c.arm:
            key = arm_controller(arm)
            out[key] = Controller(key, "arm", arm, tuple(names), c.arm[arm], t.arm_trajectory.get(arm))
    out["head"] = Controller("head", "head", None, tuple(j.head), c.head, t.head_trajectory)
    out["torso"] = Controller("torso", "torso", None, tuple(j.torso), c.torso, None)
    for arm, names in j.grippers.items():
        if arm in c.gripper:
            key = gripper_controller(arm)
            out[key] = Controller(key, "gripper", arm, tuple(names), c.gripper[arm],
                                  t.gripper_trajectory.get(arm))
    return out


def goal_tolerances(ros: Ros2Config, controller: Controller, names: list[str]) -> dict[str, float]:
    """The goal position tolerance of each of ``names``: ``controllers.goal_tolerance`` of the
    joint, else ``behaviour.gripper_tolerance`` for a gripper's and ``behaviour.joint_tolerance``
    for any other, rad or m."""
    default = (ros.behaviour.gripper_tolerance if controller.kind == "gripper"
               else ros.behaviour.joint_tolerance)
    return {n: ros.controllers.goal_tolerance.get(n, default) for n in names}
