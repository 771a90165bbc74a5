"""The backend's commands carried out on the simulated robot: what the controllers and Nav2 of a
real robot would do with them.

Subscribed on the bridge's ``sim_robot`` node (reliable QoS, inbound; names from
:class:`~anticipate.robot.ros2.config.TopicNames`):

- ``topics.cmd_vel`` (``geometry_msgs/TwistStamped`` or ``Twist``): the simulated base's velocity
  (its own stale-state and stall guards stay active); a ``TwistStamped`` older than the newest goal
  is ignored, so a zero command queued before a goal cannot cancel it. Taken here rather than by
  the robot-side node because the stamps order it against the goals. As a real base controller
  does, the base is stopped when no command arrived for ``controllers.cmd_vel_timeout``
  (simulated time) while no navigation drives it;
- ``topics.goal_pose`` (``geometry_msgs/PoseStamped`` in ``map``): the lab's cost-map navigator
  goes there; a new goal while one runs moves it (a
  :class:`~anticipate.robot.interface.NavigationHandle`), else restarts the navigation.

This is also the target of the robot-side node's action servers: the ``NavigateToPose`` server
(:mod:`~anticipate.sim.ros2.navigate_server`) drives the same navigator, and the
``FollowJointTrajectory`` servers (:mod:`~anticipate.sim.ros2.trajectory_servers`) move the
simulated joints, as the ``JointTrajectory`` topics do through ``on_trajectory``: arm, head and
torso trajectories are played on the simulated joints (clipped to the model's limits, see
:mod:`~anticipate.sim.ros2.playback`); a gripper's final target below half open closes it, else
opens it, and the sim's grasp attachment does the rest. It also takes the compliance service and
the virtual obstacle cloud (handed to the lab's navigator, as to Nav2's local cost map).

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

from anticipate.control.global_planner import path_length
from anticipate.robot.interface import ActionHandle, ActionStatus, NavigationHandle
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.controllers import Controller, controllers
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
        clock: The robot clock the messages are stamped with (None: simulated time), s.
    """

    def __init__(self, lab: SimLab, ros: Ros2Config, stats: BridgeStats, sim_clock: bool,
                 clock: Callable[[], float] | None = None) -> None:
        self.lab = lab
        self.ros = ros
        self.stats = stats
        self.sim_clock = sim_clock
        self.clock = clock or (lambda: float(lab.world.time))
        self.applied_payload = 0.0
        """The payload of the last compliance request carried out, kg."""
        self.watchdog_stops = 0
        """Times the base was stopped because ``cmd_vel`` stopped coming."""
        self._sim = lab.robot.robot  # the SimRobot: joints, head, grippers
        self._nav: ActionHandle | None = None
        self._goal: np.ndarray | None = None
        self._last_goal_stamp = -math.inf
        self._cmd_time = -math.inf  # simulated time of the last cmd_vel
        self._cmd_moving = False  # the last cmd_vel was not zero
        self._node: Node | None = None
        self._controllers = controllers(ros)
        self._motions: dict[str, ArmMotion] = {}
        self._report: tuple[dict[str, float], dict[str, float]] | None = None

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

    def count_rejected(self, text: str) -> None:
        """Counts a command the robot-side node rejected."""
        self.stats.rejected += 1

    def _guard(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                fn(msg)
            except (MalformedMessage, ValueError) as exc:
                self.stats.rejected += 1
                self._warn(f"ignored a malformed command: {exc}")
        return callback

    # ---- base -------------------------------------------------------------------------------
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
        self._cmd_time = float(self.lab.world.time)
        self._cmd_moving = bool(np.any(v != 0.0))
        self._nav = None

    def update(self) -> None:
        """The base controller's watchdog (call every simulation step): stops a base that
        ``cmd_vel`` drives when no command came for ``controllers.cmd_vel_timeout``."""
        timeout = self.ros.controllers.cmd_vel_timeout
        if self._cmd_moving and self._nav is None and self.lab.world.time - self._cmd_time > timeout:
            self.lab.robot.set_base_velocity(0.0, 0.0, 0.0)
            self._cmd_moving = False
            self.watchdog_stops += 1
            self._warn(f"no cmd_vel for {timeout:.2f} s: base stopped")

    # ---- navigation (goal_pose, and the NavigateToPose server's target) ---------------------
    def on_goal(self, msg: PoseStamped) -> None:
        """A navigation goal on ``goal_pose``."""
        goal, stamp = parse_pose_stamped(msg, self.ros.frames.map)
        self.start_navigation(goal, stamp)

    def start_navigation(self, goal: np.ndarray, stamp: float) -> None:
        """Drives the lab's navigator to ``goal``; a running navigation moves there."""
        self._last_goal_stamp = max(self._last_goal_stamp, stamp)
        self.stats.goals += 1
        self._cmd_moving = False
        self._goal = np.asarray(goal, dtype=float)
        target = self._goal.tolist()
        if self._nav is not None and not self._nav.done and isinstance(self._nav, NavigationHandle):
            self._nav.update_goal(target)
        else:
            self._nav = self.lab.robot.navigate_to(target)

    def cancel_navigation(self) -> None:
        """Stops the lab's navigation."""
        if self._nav is not None:
            self._nav.cancel()

    def navigation_status(self) -> ActionStatus | None:
        """Status of the navigation the last goal started (None before any goal, or after a base
        command took the base)."""
        return None if self._nav is None else self._nav.status()

    def navigation_feedback(self) -> tuple[np.ndarray, float, float]:
        """``(estimated pose, distance remaining along the navigator's path, planar speed)``."""
        pose = np.asarray(self._sim.estimated_pose(), dtype=float)
        path, goal = self.lab.navigator.path, self._goal
        if path is not None and len(path) >= 2:
            i = int(np.argmin(np.hypot(path[:, 0] - pose[0], path[:, 1] - pose[1])))
            remaining = path_length(path[i:]) + float(np.hypot(*(path[i] - pose[:2])))
        elif goal is not None:
            remaining = float(np.hypot(*(goal[:2] - pose[:2])))
        else:
            remaining = 0.0
        speed = float(np.hypot(*np.asarray(self._sim.measured_velocity(), dtype=float)[:2]))
        return pose, remaining, speed

    # ---- joints (JointTrajectory topics, and the FollowJointTrajectory servers' target) -----
    def set_joint_report(self, positions: dict[str, float], velocities: dict[str, float]) -> None:
        """The joint states the bridge published last (what the servers judge against)."""
        self._report = (positions, velocities)

    def joint_states(self) -> tuple[dict[str, float], dict[str, float]]:
        """The joint states as reported (the simulated joints before the first report)."""
        if self._report is None:
            return self._sim.joint_positions(), self._sim.joint_velocities()
        return self._report

    def has_joints(self, names: tuple[str, ...]) -> bool:
        """All of ``names`` are simulated joints (not base joints)."""
        return all(n in self._sim.joint_index and n not in BASE_JOINTS for n in names)

    def tracks(self, name: str) -> bool:
        """Joint ``name`` follows its position command (a compliant arm's does not)."""
        return not (self._sim.compliant and self._sim.compliance.holds(name))

    def on_trajectory(self, topic: str, names: list[str], positions: np.ndarray,
                      times: np.ndarray) -> None:
        """A controller's ``JointTrajectory``: ``(P, J)`` positions of ``names`` at ``times`` from now."""
        controller = next((c for c in self._controllers.values() if c.topic == topic), None)
        unknown = [n for n in names if controller is None or n not in controller.joints
                   or not self.has_joints((n,))]
        if controller is None or unknown:
            self.stats.rejected += 1
            self._warn(f"{topic}: trajectory ignored (unknown joints {unknown})")
            return
        self.play(controller, names, positions, times, self.clock())

    def play(self, controller: Controller, names: list[str], positions: np.ndarray,
             times: np.ndarray, start: float) -> None:
        """Executes a trajectory of ``controller``'s joints ``names`` from ``start`` (robot clock)."""
        sim = self._sim
        self.stats.trajectories[controller.kind] = self.stats.trajectories.get(controller.kind, 0) + 1
        if controller.kind == "gripper":
            j = self.ros.joints
            closed = float(np.mean(positions[-1])) < 0.5 * (j.gripper_open + j.gripper_closed)
            sim.set_gripper(str(controller.arm), closed)
            return
        lo = np.array([sim.joint_limits[n][0] for n in names])
        hi = np.array([sim.joint_limits[n][1] for n in names])
        target = np.clip(positions, np.minimum(lo, hi), np.maximum(lo, hi))
        now = sim.joint_positions()
        traj = PlaybackTrajectory(names, np.array([now[n] for n in names]), target, times)
        start_sim = sim.time + (start - self.clock())
        self._motions[controller.key] = sim.start_motion(
            ArmMotion(traj, start_sim, tolerance=self.ros.behaviour.joint_tolerance))

    def hold(self, controller: Controller, names: list[str]) -> None:
        """Stops ``controller``'s motion: its joints hold where they are (a gripper keeps its
        last command)."""
        motion = self._motions.pop(controller.key, None)
        if motion is not None:
            self._sim.cancel_motion(motion)

    # ---- compliance and the virtual cloud ---------------------------------------------------
    def on_compliance(self, enabled: bool, payload_kg: float) -> bool:
        """The compliance service; True when the sim's compliance is now as asked."""
        self.lab.robot.set_compliance(bool(enabled), float(payload_kg))
        self.applied_payload = float(payload_kg)
        return bool(self.lab.robot.compliance_enabled() == bool(enabled))

    def on_virtual_cloud(self, points: np.ndarray) -> None:
        """Alg. 1's cloud, handed to the lab's navigator."""
        self.lab.robot.publish_virtual_obstacles(np.asarray(points, dtype=float),
                                                 float(self.lab.world.time))
