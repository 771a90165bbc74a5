"""``Ros2Robot``: the robot interface over ROS 2 Jazzy, for a TIAGo++ with ros2_control and Nav2.

One rclpy context, one node, one ``SingleThreadedExecutor``. Callbacks run in :meth:`Ros2Robot.spin`
(the runner calls it between ticks) or, with ``background=True``, in a thread of their own.

Subscribed: the robot's state (joint states, odometry, the ``map`` pose, the scene model, the head
camera, the laser, the static map, the touchscreen), see :mod:`~anticipate.robot.ros2.state`.

Published, called and sent, all outbound (names from
:class:`~anticipate.robot.ros2.config.TopicNames`, ``NavigationConfig`` and ``ControllerConfig``;
reliable QoS, :mod:`~anticipate.robot.ros2.qos`; actions with rclpy's default action QoS):

- ``cmd_vel`` (``geometry_msgs/TwistStamped``, or ``Twist`` with ``cmd_vel_stamped: false``):
  every :meth:`~Ros2Robot.set_base_velocity`, clipped, and again at ``behaviour.command_rate``
  while a command is active;
- Nav2 goals: the action ``navigation.action`` (``nav2_msgs/NavigateToPose``, client), or with
  ``navigation.interface: goal_pose`` the topic ``goal_pose`` (``geometry_msgs/PoseStamped`` in
  ``map``), see :mod:`~anticipate.robot.ros2.navigation`;
- ``virtual_cloud`` (``sensor_msgs/PointCloud2`` in ``base_link``): Alg. 1's cloud at
  ``alg1.publish_rate``, empty once ``behaviour.virtual_cloud_stale`` old;
- arm, head and gripper trajectories: the actions ``controllers.arm[arm]``,
  ``controllers.head``, ``controllers.gripper[arm]`` (``control_msgs/FollowJointTrajectory``,
  one client per controller), or with ``controllers.interface: topic`` the topics
  ``arm_trajectory[arm]``, ``head_trajectory``, ``gripper_trajectory[arm]``
  (``trajectory_msgs/JointTrajectory``): see :mod:`~anticipate.robot.ros2.trajectory_sender`,
  :mod:`~anticipate.robot.ros2.arm_motion`, :mod:`~anticipate.robot.ros2.grippers` and
  :mod:`~anticipate.robot.ros2.joint_goal`. Only the interface the config selects is created (a
  preflight then asks for exactly that);
- ``compliance_payload`` (``std_msgs/Float64``), then the service ``compliance_service``
  (``std_srvs/SetBool``, called): see :mod:`~anticipate.robot.ros2.compliance`.

Speed and separation (ISO/TS 15066): every published base command, each
:meth:`~Ros2Robot.set_base_velocity` and each re-send, passes through the backend's
:class:`~anticipate.robot.separation.SeparationGuard` (:meth:`Ros2Robot.separation_status`)
against the persons of the scene model (the sensor network's tracks, people the laser does not
see included), the ``map`` pose and the scene model's robot covariance. While Nav2 drives the base
(``NavigateToPose`` or ``goal_pose``) the guard cannot scale Nav2's velocity: the command timer
checks the odometry's velocity against it and pauses the navigation (goal cancelled, the handle
RUNNING with "paused for the separation guard: ..."), then sends the same goal again once the
base could drive at ``robot.max_lin`` toward everyone (``separation.resume_margin`` to spare).
Nav2's ``/speed_limit`` (``nav2_msgs/SpeedLimit``) is not published: that message is not among
the generated interfaces (``robot/ros2/interfaces/``), so "limiting" under Nav2 is a pause.

Safety: no fresh odometry (or no ``map`` pose at all) for ``safety.stale_state_timeout`` makes
every published base command zero (before the guard); a caller that stops commanding for
``safety.tick_stall_timeout`` gets the base stopped (a few zero commands, then ``cmd_vel`` is left
to Nav2), and a navigation nobody polls for that long is stopped; malformed or wrong-frame
messages are dropped with a throttled warning and counted in :attr:`Ros2Robot.dropped`;
:meth:`Ros2Robot.close` cancels the navigation and the trajectory goals still running.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import rclpy
from control_msgs.action import FollowJointTrajectory
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav2_msgs.action import NavigateToPose
from numpy.typing import ArrayLike
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2

from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.geometry import clip_planar_velocity
from anticipate.robot.interface import (
    ActionHandle,
    ActionState,
    ActionStatus,
    FinishedHandle,
    LaserScan,
    RGBDFrame,
    RobotInterface,
    RobotState,
)
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.arm_kinematics import ArmKinematics
from anticipate.robot.ros2.arm_motion import cartesian_motion, joint_motion, move_duration
from anticipate.robot.ros2.compliance import ComplianceSwitch
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.grippers import Grippers
from anticipate.robot.ros2.head import head_angles_for
from anticipate.robot.ros2.joint_goal import JointGoalHandle
from anticipate.robot.ros2.messages import make_navigate_to_pose_goal, make_pose_stamped, make_twist
from anticipate.robot.ros2.nav_action import NavigateToPoseNavigation
from anticipate.robot.ros2.nav_goal_pose import GoalPoseNavigation
from anticipate.robot.ros2.navigation import NavigationGoalHandle
from anticipate.robot.ros2.node_base import ThrottledWarnings, destroy_node, init_context
from anticipate.robot.ros2.preflight import Finding, check_graph
from anticipate.robot.ros2.sensor_messages import xyz_to_cloud
from anticipate.robot.ros2.state import StateSubscriptions
from anticipate.robot.ros2.trajectory_action import TrajectoryGoal
from anticipate.robot.ros2.trajectory_sender import TrajectorySender
from anticipate.robot.separation import SeparationGuard, SeparationStatus
from anticipate.scene import SceneModel, StaticMap

__all__ = ["Ros2TimeoutError", "Ros2Robot"]


class Ros2TimeoutError(UserError, TimeoutError):
    """Something the robot must publish did not arrive; the message names the topic(s)."""



class Ros2Robot(RobotInterface):
    """The robot interface over ROS 2.

    Args:
        config: Algorithm and safety parameters (limits, timeouts, rates).
        ros: Topics, frames, QoS, joint names.
        node_name: Name of the node.
        kinematics: Arm kinematics for ``ee_poses`` and Cartesian paths (None: no end-effector
            poses in the state and Cartesian motions fail with ``ik_unreachable``).
        domain_id: ROS domain id of the context (None: ``ROS_DOMAIN_ID`` or 0).
        background: Spin the executor in a thread of its own (``spin`` then only sleeps).
    """

    def __init__(self, config: Config | None = None, ros: Ros2Config | None = None,
                 node_name: str = "anticipate_robot", *, kinematics: ArmKinematics | None = None,
                 domain_id: int | None = None, background: bool = False) -> None:
        self.config = config or Config()
        self.ros = ros or Ros2Config()
        self.kinematics = kinematics
        self.arms = tuple(self.ros.joints.arms)
        self.footprint_radius = self.config.robot.radius
        self._lock = threading.RLock()
        self._closed = False
        self._cmd = np.zeros(3)
        self._cmd_time = -math.inf
        self._cmd_active = False
        self._zero_repeats = 0
        self._nav: NavigationGoalHandle | None = None
        self.separation = SeparationGuard.from_config(self.config, self.footprint_radius)
        """The speed-and-separation guard of every base command."""
        self._last_touch = -math.inf
        self._virtual_points = np.zeros((0, 3))
        self._virtual_time = -math.inf
        self.grippers = Grippers(self)
        """Gripper commands and grasp detection."""
        self.frame_filter: Callable[[RGBDFrame], RGBDFrame | None] | None = None
        """Applied to every frame :meth:`rgbd` returns (None: none); e.g. a simulator's camera
        feed attaches the renderer's segmentation to the frames."""

        self.context = init_context(domain_id)
        try:
            self.node = rclpy.create_node(node_name, context=self.context)
            self._warn = ThrottledWarnings(self.node, self.ros.behaviour.warn_throttle)
            self.warnings = self._warn.recent
            """The most recent warnings (also sent to the node's logger, throttled)."""
            self.subscriptions = StateSubscriptions(self.node, self.config, self.ros, self._lock,
                                                    self._warn, self.now)
            """The robot's state as its topics last told it."""
            self.dropped = self.subscriptions.dropped
            """Messages dropped as malformed, by topic."""
            self._make_interfaces()
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except Exception:
            self.context.try_shutdown()
            raise
        self._thread: threading.Thread | None = None
        if background:
            self._thread = threading.Thread(target=self._spin_forever, name=f"{node_name}_spin",
                                            daemon=True)
            self._thread.start()

    # ---- set-up -------------------------------------------------------------------------
    def _make_interfaces(self) -> None:
        t, node = self.ros.topics, self.node
        self.subscriptions.subscribe()
        reliable = qos.reliable(self.ros.qos.depth)
        cmd_type = TwistStamped if t.cmd_vel_stamped else Twist
        self._cmd_pub = node.create_publisher(cmd_type, t.cmd_vel, reliable)
        self._goal_pub = None
        self._nav_client: ActionClient | None = None
        if self.ros.navigation.interface == "goal_pose":
            self._goal_pub = node.create_publisher(PoseStamped, t.goal_pose, reliable)
        else:
            self._nav_client = ActionClient(node, NavigateToPose, self.ros.navigation.action)
        self._cloud_pub = node.create_publisher(PointCloud2, t.virtual_cloud, reliable)
        self.trajectories = TrajectorySender(node, self.ros, self._lock, self.now)
        """The controllers' trajectory action clients (or topics)."""
        self.compliance = ComplianceSwitch(node, self.ros, self._lock, self._warn, self.now)
        """The arms' compliance service and payload topic."""
        node.create_timer(1.0 / self.ros.behaviour.command_rate, self._on_command_timer)
        node.create_timer(1.0 / self.config.alg1.publish_rate, self._on_cloud_timer)

    # ---- timers ---------------------------------------------------------------------------
    def _touch(self) -> None:
        """Records that the caller (the tree) is alive."""
        self._last_touch = self.now()

    def _on_command_timer(self) -> None:
        with self._lock:
            nav = self._nav
            if nav is not None and nav.running:
                if self.now() - self._last_touch > self.config.safety.tick_stall_timeout:
                    self._warn("stall", "navigation not polled for "
                               f"{self.config.safety.tick_stall_timeout:.2f} s: stopping the base")
                    nav.finish(ActionStatus(ActionState.FAILED, 0.0, "ticks stalled: navigation stopped",
                                            failure="tick_stall"), stop=True)
                else:
                    nav.poll()  # stale state and lack of progress stop Nav2 between ticks too
                    if nav.running:
                        self._guard_navigation(nav)
            if not self._cmd_active:
                return
            now = self.now()
            if now - self._cmd_time > self.config.safety.tick_stall_timeout:
                self._warn("stall", "no base command for "
                           f"{self.config.safety.tick_stall_timeout:.2f} s: stopping the base")
                self._publish_cmd(np.zeros(3))
                self._zero_repeats += 1
                if self._zero_repeats >= 3:  # a few zeros, then leave cmd_vel to Nav2
                    self._cmd_active = False
                return
            self._publish_cmd(self._safe_command(self._cmd))

    def _on_cloud_timer(self) -> None:
        with self._lock:
            points = self._virtual_points
            if self.now() - self._virtual_time > self.ros.behaviour.virtual_cloud_stale:
                points = np.zeros((0, 3))
        self._cloud_pub.publish(xyz_to_cloud(points, self.ros.frames.base, self.now()))

    def _guard_inputs(self) -> tuple[np.ndarray, np.ndarray | None, list]:
        """The ``map`` pose (NaN before one), the robot covariance and the persons for the guard."""
        pose = self.subscriptions.map_pose()
        scene = self.subscriptions.scene_model()
        cov = scene.robot.covariance if scene.robot is not None else None
        return (np.full(3, np.nan) if pose is None else pose), cov, scene.persons

    def _guard_navigation(self, nav: NavigationGoalHandle) -> None:
        """Pauses or resumes Nav2's navigation for the separation guard (see the module docstring)."""
        pose, cov, persons = self._guard_inputs()
        odom = self.subscriptions.odom
        velocity = np.zeros(3) if odom is None else odom[1]
        if self.separation.hold_navigation(velocity, self.now(), pose, cov, persons, self.config.robot.max_lin):
            st = self.separation.status()
            who = "" if st.nearest_track is None else \
                f"track {st.nearest_track} at {st.distance:.2f} m (needs {st.required:.2f} m)"
            nav.pause(who or "no pose")
        elif nav.paused:
            nav.resume()

    # ---- publishing (the handles call these too) ----------------------------------------
    def _safe_command(self, cmd: np.ndarray) -> np.ndarray:
        if self.subscriptions.is_stale():
            self._warn("stale", "no fresh odometry / map pose: base command set to zero")
            return np.zeros(3)
        pose, cov, persons = self._guard_inputs()
        return self.separation.limit(cmd, self.now(), pose, cov, persons)

    def _publish_cmd(self, cmd: np.ndarray) -> None:
        msg = make_twist(cmd, self.ros.topics.cmd_vel_stamped, self.ros.frames.base, self.now())
        self._cmd_pub.publish(msg)

    def _publish_goal(self, goal: np.ndarray, on_feedback: Callable[[Any], None] | None = None
                      ) -> Future | None:
        """Sends the Nav2 goal ``goal`` in ``map``: a ``NavigateToPose`` goal (returns the goal
        response's future; ``on_feedback`` gets its feedback messages) or a ``goal_pose``
        message (returns None)."""
        if self._nav_client is None:
            assert self._goal_pub is not None  # created for the goal_pose interface
            self._goal_pub.publish(make_pose_stamped(goal, self.ros.frames.map, self.now()))
            return None
        msg = make_navigate_to_pose_goal(goal, self.ros.frames.map, self.now(),
                                         self.ros.navigation.behavior_tree)
        return self._nav_client.send_goal_async(msg, feedback_callback=on_feedback)

    def _send_trajectory(self, controller: str, names: list[str], waypoints: list[list[float]],
                         times: list[float], velocities: list[list[float]] | None = None
                         ) -> TrajectoryGoal | None:
        """See :meth:`TrajectorySender.send <anticipate.robot.ros2.trajectory_sender.TrajectorySender.send>`."""
        return self.trajectories.send(controller, names, waypoints, times, velocities)

    # ---- clock --------------------------------------------------------------------------
    def now(self) -> float:
        return float(self.node.get_clock().now().nanoseconds * 1e-9)

    def spin(self, duration: float) -> None:
        if self._closed:
            return
        if self._thread is not None:
            time.sleep(max(duration, 0.0))
            return
        end = time.monotonic() + max(duration, 0.0)
        while True:
            remaining = end - time.monotonic()
            try:
                self.executor.spin_once(timeout_sec=max(remaining, 0.0))
            except ExternalShutdownException:
                return
            if remaining <= 0:
                return

    def _spin_forever(self) -> None:
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def preflight(self, *, optional: Iterable[str] = (), sim_time: bool = False,
                  timeout: float = 5.0) -> list[Finding]:
        """Checks that the robot's graph serves everything this backend subscribes, commands and
        calls (:func:`anticipate.robot.ros2.preflight.check_graph`), moving nothing.

        Required: every state topic, ``cmd_vel``, the virtual cloud (Nav2's cost map reads it),
        the compliance service and payload, the NavigateToPose action (or the ``goal_pose``
        topic) and every controller's FollowJointTrajectory action (or trajectory topic), the
        ``base_link`` and camera frames in TF, and ``/clock`` with ``sim_time``. Optional: the
        robot description (the camera pose falls back on it only where TF lacks the camera), the
        touchscreen (the baseline's) and the names in ``optional``.
        """
        t = self.ros.topics
        actions: dict[str, tuple[Any, ActionClient]] = {}
        if self._nav_client is not None:
            actions[self.ros.navigation.action] = (NavigateToPose, self._nav_client)
        for key, client in self.trajectories.clients.items():
            actions[self.trajectories.controllers[key].action] = (FollowJointTrajectory, client)
        commands = [t.cmd_vel, t.virtual_cloud, t.compliance_payload,
                    *(pub.topic_name for pub in self.trajectories.publishers.values())]
        if self._goal_pub is not None:
            commands.append(self._goal_pub.topic_name)
        return check_graph(self.node, actions=actions,
                           optional=[t.robot_description, t.touchscreen, *optional],
                           commands=commands, frames=[self.ros.frames.base, self.ros.frames.camera],
                           known_frames=self.subscriptions.frames.frames, sim_time=sim_time,
                           spin=self.spin, timeout=timeout)

    def wait_for_state(self, timeout: float | None = None) -> bool:
        """Spins until odometry, joint states and the map pose have arrived; False on timeout."""
        timeout = self.ros.behaviour.state_timeout if timeout is None else timeout
        end = time.monotonic() + timeout
        while self.subscriptions.missing_topics():
            if time.monotonic() >= end:
                return False
            self.spin(0.02)
        return True

    def require_state(self, timeout: float | None = None) -> None:
        """Like :meth:`wait_for_state` but raises :class:`Ros2TimeoutError` naming the topics."""
        timeout = self.ros.behaviour.state_timeout if timeout is None else timeout
        if not self.wait_for_state(timeout):
            raise Ros2TimeoutError(self._timeout_text(self.subscriptions.missing_topics(), timeout))

    @staticmethod
    def _timeout_text(missing: list[str], timeout: float | None = None) -> str:
        within = f" within {timeout:.1f} s" if timeout is not None else " yet"
        return (f"no message on {', '.join(missing)}{within}: is the robot driver running and "
                f"are the topic names right (ros2 config 'topics')? The base stays still.")

    # ---- state --------------------------------------------------------------------------
    def joint_position(self, name: str) -> float | None:
        """The newest position of one joint (None before it was received)."""
        with self._lock:
            return self.subscriptions.joint_pos.get(name)

    def state(self) -> RobotState:
        """Latest state. Raises :class:`Ros2TimeoutError` before the first odometry, joint
        states and map pose have arrived (call :meth:`require_state` first)."""
        self._touch()
        missing = self.subscriptions.missing_topics()
        if missing:
            raise Ros2TimeoutError(self._timeout_text(missing))
        return self.subscriptions.robot_state(self.kinematics)

    def scene_model(self) -> SceneModel:
        self._touch()
        return self.subscriptions.scene_model()

    def static_map(self) -> StaticMap:
        with self._lock:
            if self.subscriptions.static_map is None:
                raise Ros2TimeoutError(self._timeout_text([self.ros.topics.map]))
            return self.subscriptions.static_map

    # ---- base ---------------------------------------------------------------------------
    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        cmd = clip_planar_velocity((vx, vy, omega), self.config.robot.max_lin, self.config.robot.max_rot)
        self._touch()
        with self._lock:
            self._cmd = cmd
            self._cmd_time = self.now()
            self._cmd_active = True
            self._zero_repeats = 0
            if self._nav is not None and not self._nav.done:
                self._nav.supersede(stop=True)  # a direct command takes the base from Nav2's goal
            sent = self._safe_command(cmd)
        self._publish_cmd(sent)
        return sent.copy()

    def separation_status(self) -> SeparationStatus:
        with self._lock:
            return self.separation.status()

    def set_separation_exempt(self, track_ids: Iterable[int]) -> None:
        with self._lock:
            self.separation.set_exempt(track_ids)

    def navigate_to(self, goal: ArrayLike, *, tolerance: float | None = None,
                    yaw_tolerance: float | None = None) -> ActionHandle:
        self._touch()
        target = np.asarray(goal, dtype=float).reshape(-1)
        if target.size < 3 or not np.all(np.isfinite(target[:3])):
            return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, f"bad goal {target.tolist()}",
                                               failure="bad_goal"))
        if self.subscriptions.map_pose() is None or self.subscriptions.is_stale():
            missing = self.subscriptions.missing_topics() or [self.ros.topics.odom]
            return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, self._timeout_text(missing),
                                               failure="stale_state"))
        with self._lock:
            if self._nav is not None:
                self._nav.supersede()  # the new goal preempts it in Nav2
            self._cmd_active = False  # leave cmd_vel to Nav2
            transport = GoalPoseNavigation if self._nav_client is None else NavigateToPoseNavigation
            self._nav = transport(
                self, target[:3], self.config.nav.goal_tolerance if tolerance is None else tolerance,
                self.config.nav.goal_yaw_tolerance if yaw_tolerance is None else yaw_tolerance)
            return self._nav

    def publish_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        """Keeps ``points`` for the fixed-rate cloud timer (stamped with the node clock at each
        publication); they are replaced by an empty cloud once ``stamp`` is older than
        ``behaviour.virtual_cloud_stale``."""
        pts = np.asarray(points, dtype=float)
        if pts.size == 0:
            pts = np.zeros((0, 3))
        if pts.ndim != 2 or pts.shape[1] != 3:
            self._warn("virtual_shape", f"virtual obstacles must be (N, 3), got {pts.shape}: ignored")
            return
        now = self.now()
        with self._lock:
            self._virtual_points = pts[np.all(np.isfinite(pts), axis=1)].copy()
            # the points expire relative to the time they were computed for (backend clock)
            self._virtual_time = min(float(stamp), now) if math.isfinite(stamp) else now

    # ---- arms and grippers ------------------------------------------------------------
    def virtual_obstacles(self) -> tuple[np.ndarray, float]:
        """The last cloud handed over by :meth:`publish_virtual_obstacles` (``base_link``) and its
        stamp."""
        with self._lock:
            return self._virtual_points.copy(), self._virtual_time

    def arm_joint_names(self, arm: str) -> list[str]:
        return list(self.ros.joints.arms[arm])

    def move_arm_joints(self, targets: Mapping[str, Sequence[float]],
                        duration: float | None = None) -> ActionHandle:
        return joint_motion(self, targets, duration)

    def move_arm_cartesian(self, paths: Mapping[str, Sequence[np.ndarray]],
                           speed: float | None = None) -> ActionHandle:
        return cartesian_motion(self, paths, speed)

    def set_grippers(self, arms: Sequence[str], closed: bool) -> ActionHandle:
        return self.grippers.command(arms, closed)

    def grasp_detected(self, arm: str) -> bool:
        """See :meth:`Grippers.grasp_detected <anticipate.robot.ros2.grippers.Grippers.grasp_detected>`."""
        return self.grippers.grasp_detected(arm)

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        """Publishes the payload, then calls the SetBool service asynchronously;
        :meth:`compliance_enabled` turns true once the robot confirms."""
        self.compliance.set(enabled, payload_kg)

    def compliance_request(self) -> ActionHandle | None:
        """The handle of the last :meth:`set_compliance` call (None before the first)."""
        return self.compliance.request

    def compliance_enabled(self) -> bool:
        return self.compliance.enabled()

    # ---- head and sensors ---------------------------------------------------------------
    def _to_base(self, point: ArrayLike, frame: str) -> np.ndarray | None:
        p = np.asarray(point, dtype=float).reshape(-1)[:3]
        if p.size != 3 or not np.all(np.isfinite(p)):
            return None
        if frame.lstrip("/") == self.ros.frames.base:
            return p
        if frame.lstrip("/") != self.ros.frames.map:
            return None
        pose = self.subscriptions.map_pose()
        if pose is None:
            return None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = p[0] - pose[0], p[1] - pose[1]
        return np.array([c * dx + s * dy, -s * dx + c * dy, p[2]])

    def look_at(self, point: ArrayLike, frame: str = "map") -> ActionHandle:
        target = self._to_base(point, frame)
        if target is None:
            return FinishedHandle(ActionStatus(
                ActionState.FAILED, 0.0, f"cannot look at {np.asarray(point).tolist()} in {frame!r}",
                failure="bad_target"))
        pan, tilt = head_angles_for(self.ros.head, target)
        names = list(self.ros.joints.head)
        goals = {names[0]: pan, names[1]: tilt}
        dur = move_duration(self, goals, None, minimum=0.3)
        sent = self._send_trajectory("head", names, [[pan, tilt]], [dur])
        return JointGoalHandle(self, [("head", names)], goals, dur,
                               goals=[] if sent is None else [sent], what="head")

    def rgbd(self) -> RGBDFrame | None:
        frame = self.subscriptions.rgbd()
        if frame is None or self.frame_filter is None:
            return frame
        return self.frame_filter(frame)

    def laser_scan(self) -> LaserScan | None:
        with self._lock:
            return self.subscriptions.scan

    def touchscreen_input(self) -> dict | None:
        """The newest entry of the touchscreen topic (``topics.touchscreen``), None while there
        is none (or no touchscreen publishes)."""
        with self._lock:
            entry = self.subscriptions.touchscreen
            return None if entry is None else dict(entry)

    # ---- life cycle ---------------------------------------------------------------------
    def close(self) -> None:
        """Stops the base if we were commanding it, cancels the navigation and the trajectory
        goals still running, destroys the node, shuts the context down."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._cmd_active:
                self._publish_cmd(np.zeros(3))
            with self._lock:
                if self._nav is not None:
                    self._nav.cancel()
            self.trajectories.cancel_all()
        except Exception:  # the context may already be gone; closing must not raise
            pass
        self.executor.shutdown(timeout_sec=1.0)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        destroy_node(self.node)
        self.context.try_shutdown()

    def __enter__(self) -> Ros2Robot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
