"""The backend's commands carried out on the simulated robot: what the controllers and Nav2 of a
real robot would do with them.

Subscribed on the bridge's ``sim_robot`` node (reliable QoS, inbound; names from
:class:`~anticipate.robot.ros2.config.TopicNames`):

- ``topics.cmd_vel`` (``geometry_msgs/TwistStamped`` or ``Twist``): the simulated base's velocity
  (its own stale-state and stall guards stay active); a ``TwistStamped`` older than the newest goal
  is ignored, so a zero command queued before a goal cannot cancel it. Taken here rather than by
  the robot-side node because the stamps order it against ``goal_pose``;
- ``topics.goal_pose`` (``geometry_msgs/PoseStamped`` in ``map``): the lab's cost-map navigator
  goes there; a new goal while one runs moves it (a
  :class:`~anticipate.robot.interface.NavigationHandle`), else restarts the navigation.

Called through :class:`~anticipate.sim.ros2.robot_side_node.RobotSideNode`: every controller's
``JointTrajectory`` (arm and head: played on the simulated joints, clipped to the model's limits,
see :mod:`~anticipate.sim.ros2.playback`; gripper: a final target below half open closes, else
opens, and the sim's grasp attachment does the rest), the compliance service, and the virtual
obstacle cloud (handed to the lab's navigator, as to Nav2's local cost map).

Malformed commands, unknown joints, base joints and stale ``cmd_vel`` are counted in
:attr:`~anticipate.sim.ros2.stats.BridgeStats.rejected`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.node import Node

from anticipate.robot.interface import ActionHandle, ActionStatus, NavigationHandle
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import MalformedMessage, parse_pose_stamped, parse_twist, stamp_to_sec
from anticipate.sim.robot_arms import ArmMotion
from anticipate.sim.robot_body import BASE_JOINTS
from anticipate.sim.ros2.playback import PlaybackTrajectory
from anticipate.sim.ros2.stats import BridgeStats

if TYPE_CHECKING:  # the lab module builds the whole simulation: only its type is needed here
    from anticipate.sim.lab import SimLab

__all__ = ["SimActuation"]


class SimActuation:
    """Carries out the backend's commands on the lab's robot.

    Args:
        lab: The simulated lab.
        ros: Topics, frames, joint names, tolerances (the backend's).
        stats: Where commands, goals, trajectories and rejections are counted.
        sim_clock: Messages are stamped in simulated time (no command latency is measured then).
    """

    def __init__(self, lab: SimLab, ros: Ros2Config, stats: BridgeStats, sim_clock: bool) -> None:
        self.lab = lab
        self.ros = ros
        self.stats = stats
        self.sim_clock = sim_clock
        self.applied_payload = 0.0
        """The payload of the last compliance request carried out, kg."""
        self._sim = lab.robot.robot  # the SimRobot: joints, head, grippers
        self._nav: ActionHandle | None = None
        self._last_goal_stamp = -math.inf
        self._node: Node | None = None

    def subscribe(self, node: Node) -> None:
        """Subscribes ``cmd_vel`` and ``goal_pose`` on ``node``, whose clock and logger it uses."""
        self._node = node
        t = self.ros.topics
        reliable = qos.reliable(self.ros.qos.depth)
        node.create_subscription(TwistStamped if t.cmd_vel_stamped else Twist, t.cmd_vel,
                                 self._guard(self.on_cmd_vel), reliable)
        node.create_subscription(PoseStamped, t.goal_pose, self._guard(self.on_goal), reliable)

    def _warn(self, text: str) -> None:
        if self._node is not None:
            self._node.get_logger().warning(text, throttle_duration_sec=2.0)

    def _guard(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                fn(msg)
            except (MalformedMessage, ValueError) as exc:
                self.stats.rejected += 1
                self._warn(f"ignored a malformed command: {exc}")
        return callback

    def on_cmd_vel(self, msg: Twist | TwistStamped) -> None:
        """A base command."""
        v = parse_twist(msg)
        if isinstance(msg, TwistStamped):
            stamp = stamp_to_sec(msg.header.stamp)
            if not self.sim_clock and stamp > 0 and self._node is not None:
                self.stats.cmd_latency.append(self._node.get_clock().now().nanoseconds * 1e-9 - stamp)
            if 0 < stamp < self._last_goal_stamp:
                self.stats.rejected += 1  # sent before the goal that followed it: stale
                return
        self.stats.commands += 1
        self.lab.robot.set_base_velocity(float(v[0]), float(v[1]), float(v[2]))
        self._nav = None

    def on_goal(self, msg: PoseStamped) -> None:
        """A navigation goal."""
        goal, stamp = parse_pose_stamped(msg, self.ros.frames.map)
        self._last_goal_stamp = max(self._last_goal_stamp, stamp)
        self.stats.goals += 1
        target = goal.tolist()
        if self._nav is not None and not self._nav.done and isinstance(self._nav, NavigationHandle):
            self._nav.update_goal(target)
        else:
            self._nav = self.lab.robot.navigate_to(target)

    def navigation_status(self) -> ActionStatus | None:
        """Status of the navigation the last goal started (None before any goal)."""
        return None if self._nav is None else self._nav.status()

    def _kind(self, topic: str) -> tuple[str, str | None]:
        t = self.ros.topics
        for arm, name in t.arm_trajectory.items():
            if name == topic:
                return "arm", arm
        for arm, name in t.gripper_trajectory.items():
            if name == topic:
                return "gripper", arm
        return ("head", None) if topic == t.head_trajectory else ("unknown", None)

    def on_trajectory(self, topic: str, names: list[str], positions: np.ndarray,
                      times: np.ndarray) -> None:
        """A controller's trajectory: ``(P, J)`` positions of ``names`` at ``times`` from now."""
        kind, arm = self._kind(topic)
        sim = self._sim
        unknown = [n for n in names if n not in sim.joint_index or n in BASE_JOINTS]
        if kind == "unknown" or unknown:
            self.stats.rejected += 1
            self._warn(f"{topic}: trajectory ignored (unknown joints {unknown})")
            return
        if kind == "gripper":
            if arm not in sim.arms:
                self.stats.rejected += 1
                return
            j = self.ros.joints
            closed = float(np.mean(positions[-1])) < 0.5 * (j.gripper_open + j.gripper_closed)
            sim.set_gripper(arm, closed)
            self.stats.trajectories["gripper"] += 1
            return
        lo = np.array([sim.joint_limits[n][0] for n in names])
        hi = np.array([sim.joint_limits[n][1] for n in names])
        target = np.clip(positions, np.minimum(lo, hi), np.maximum(lo, hi))
        now = sim.joint_positions()
        start = np.array([now[n] for n in names])
        traj = PlaybackTrajectory(names, start, target, times)
        sim.start_motion(ArmMotion(traj, sim.time, tolerance=self.ros.behaviour.joint_tolerance))
        self.stats.trajectories[kind] += 1

    def on_compliance(self, enabled: bool, payload_kg: float) -> bool:
        """The compliance service; True when the sim's compliance is now as asked."""
        self.lab.robot.set_compliance(bool(enabled), float(payload_kg))
        self.applied_payload = float(payload_kg)
        return bool(self.lab.robot.compliance_enabled() == bool(enabled))

    def on_virtual_cloud(self, points: np.ndarray) -> None:
        """Alg. 1's cloud, handed to the lab's navigator."""
        self.lab.robot.publish_virtual_obstacles(np.asarray(points, dtype=float),
                                                 float(self.lab.world.time))
