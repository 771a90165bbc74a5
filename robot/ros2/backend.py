"""``Ros2Robot``: the robot interface over ROS 2 Jazzy (SPEC section 4), for a TIAGo++ with Nav2.

One rclpy context, one node, one ``SingleThreadedExecutor``. Callbacks run in :meth:`spin`
(the runner calls it between ticks) or, with ``background=True``, in a thread of their own.

What it speaks (names from :class:`~anticipate.robot.ros2.config.Ros2Config`):

- in: joint states, odometry, the ``map`` pose (AMCL), the scene model of the sensor network,
  head RGB-D + camera info, the laser, the static map (transient local);
- out: base velocity (Twist or TwistStamped, clipped, re-published at a fixed rate while a command
  is active), Nav2 goals on ``goal_pose``, the virtual obstacle cloud (fixed rate, ``base_link``),
  arm / head / gripper ``JointTrajectory`` to ros2_control controllers, the compliance
  ``std_srvs/SetBool`` service.

Safety (SPEC section 12): no fresh odometry (or no ``map`` pose at all) for
``safety.stale_state_timeout`` makes every published base command zero; a caller that stops
commanding for ``safety.tick_stall_timeout`` gets the base stopped; malformed or wrong-frame
messages are dropped with a throttled warning and counted in :attr:`Ros2Robot.dropped`.

Staleness uses the *receipt* time on the node clock, so a robot whose clock is offset from this
machine's is still judged correctly. The ``map`` pose is the last AMCL fix dead-reckoned with the
odometry since that fix, so it is as fresh as the odometry.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from typing import Callable, Mapping, Protocol, Sequence

import numpy as np

import anticipate.robot.ros2  # noqa: F401  (sets the DDS environment defaults first)
import rclpy
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState, LaserScan as LaserScanMsg, PointCloud2
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.geometry import se2_between, se2_compose, wrap_angle
from anticipate.robot.interface import (ActionHandle, ActionState, ActionStatus, LaserScan,
                                        RGBDFrame, RobotInterface, RobotState)
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import (MalformedMessage, camera_info_to_intrinsics,
                                            check_frame, grid_to_static_map, image_to_depth,
                                            image_to_rgb, make_joint_trajectory,
                                            make_pose_stamped, make_twist, msg_to_laser_scan,
                                            parse_joint_state, parse_odometry,
                                            parse_pose_with_covariance, stamp_to_sec,
                                            xyz_to_cloud)
from anticipate.robot.ros2.scene_codec import SceneAssembler
from anticipate.scene import SceneModel, StaticMap

__all__ = ["Ros2TimeoutError", "ArmKinematics", "PerArmKinematics", "Ros2Robot",
           "clip_base_velocity", "parse_touchscreen"]


class Ros2TimeoutError(UserError, TimeoutError):
    """Something the robot must publish did not arrive; the message names the topic(s)."""


class ArmKinematics(Protocol):
    """What the backend needs for end-effector poses and Cartesian paths (e.g. pinocchio)."""

    def forward(self, arm: str, q: np.ndarray) -> np.ndarray:
        """``(4, 4)`` grasp-frame pose in ``base_link`` for the 7 joint positions ``q``."""

    def inverse(self, arm: str, target: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """7 joint positions reaching ``target`` within joint limits, or None."""


class PerArmKinematics:
    """Adapts one solver per arm (``fk(q, torso=)`` and ``ik(target, seed, torso=)`` returning an
    object with ``q`` and ``ok``, as :class:`anticipate.control.kinematics.ArmKinematics`) to
    :class:`ArmKinematics`.

    Args:
        solvers: By arm name.
        torso: Returns the current torso lift (None: the solver's own value).
    """

    def __init__(self, solvers: Mapping[str, object],
                 torso: Callable[[], float | None] | None = None) -> None:
        self.solvers = dict(solvers)
        self.torso = torso

    def _torso(self) -> float | None:
        return None if self.torso is None else self.torso()

    def forward(self, arm: str, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.solvers[arm].fk(q, torso=self._torso()), dtype=float)

    def inverse(self, arm: str, target: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        result = self.solvers[arm].ik(target, seed, torso=self._torso())
        return np.asarray(result.q, dtype=float) if result.ok else None


def parse_touchscreen(text: str) -> dict | None:
    """The touchscreen entry of a ``topics.touchscreen`` message: ``{"table": id, "side": +1|-1,
    ...}`` (extra keys kept), None for ``null`` / ``{}``.

    Raises:
        MalformedMessage: Not JSON, or an entry without a table id or with a side other than
            +1 / -1.
    """
    import json

    try:
        data = json.loads(text)
    except ValueError as exc:
        raise MalformedMessage(f"touchscreen: not JSON ({exc})") from None
    if data is None or data == {}:
        return None
    if not isinstance(data, dict) or not isinstance(data.get("table"), str) \
            or data.get("side") not in (1, -1):
        raise MalformedMessage(f"touchscreen: need {{'table': id, 'side': +1|-1}}, got {text[:80]!r}")
    return data


def clip_base_velocity(vx: float, vy: float, omega: float, max_lin: float, max_rot: float
                       ) -> np.ndarray:
    """``(v_x, v_y, omega)`` with the planar speed and the yaw rate clipped; NaN gives zero.

    The linear part is scaled as a vector, so the direction of travel is kept.
    """
    cmd = np.array([vx, vy, omega], dtype=float)
    if not np.all(np.isfinite(cmd)):
        return np.zeros(3)
    speed = math.hypot(cmd[0], cmd[1])
    if speed > max_lin > 0:
        cmd[:2] *= max_lin / speed
    cmd[2] = float(np.clip(cmd[2], -max_rot, max_rot))
    return cmd


# ---- action handles -------------------------------------------------------------------------
class _DoneHandle(ActionHandle):
    """An action that ended when it was started (a failure found before moving)."""

    def __init__(self, status: ActionStatus) -> None:
        self._status = status

    def status(self) -> ActionStatus:
        return self._status

    def cancel(self) -> None:
        pass


class _JointGoalHandle(ActionHandle):
    """A trajectory sent to a controller: done when the joint states reach the final point."""

    def __init__(self, robot: "Ros2Robot", topics_names: list[tuple[str, list[str]]],
                 targets: dict[str, float], duration: float, stall_succeeds: bool = False,
                 what: str = "trajectory", tolerance: float | None = None) -> None:
        self._robot = robot
        self._topics_names = topics_names
        self._targets = targets
        self._duration = duration
        self._start = robot.now()
        self._stall_succeeds = stall_succeeds
        self._what = what
        self._tolerance = robot.ros.behaviour.joint_tolerance if tolerance is None else tolerance
        self._final: ActionStatus | None = None

    def status(self) -> ActionStatus:
        if self._final is not None:
            return self._final
        robot = self._robot
        elapsed = robot.now() - self._start
        positions = robot._joint_positions_copy()
        missing = [n for n in self._targets if n not in positions]
        if missing:
            errors = np.array([np.inf])
        else:
            errors = np.array([abs(positions[n] - t) for n, t in self._targets.items()])
        err = float(np.max(errors))
        progress = min(elapsed / self._duration, 1.0) if self._duration > 0 else 1.0
        if err <= self._tolerance:
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what} reached")
        elif self._stall_succeeds and elapsed > 0.3 and not missing \
                and robot._joints_stalled(list(self._targets)):
            self._final = ActionStatus(ActionState.SUCCEEDED, 1.0,
                                       f"{self._what} stopped {err:.3f} from the target")
        elif elapsed > self._duration + robot.ros.behaviour.trajectory_time_tolerance:
            what = "no joint state" if missing else f"max error {err:.3f}"
            self._final = ActionStatus(ActionState.FAILED, progress,
                                       f"{self._what} not reached after {elapsed:.1f} s ({what})",
                                       failure="not_reached")
        else:
            return ActionStatus(ActionState.RUNNING, progress, f"{self._what}: max error {err:.3f}")
        return self._final

    def cancel(self) -> None:
        if self.status().state.done:
            return
        positions = self._robot._joint_positions_copy()
        for topic, names in self._topics_names:
            if all(n in positions for n in names):
                self._robot._send_trajectory(topic, names, [[positions[n] for n in names]], [0.2])
        self._final = ActionStatus(ActionState.CANCELLED, 0.0, f"{self._what} cancelled")


class _NavHandle(ActionHandle):
    """A Nav2 goal sent on ``goal_pose``; arrival and progress are judged from the map pose."""

    def __init__(self, robot: "Ros2Robot", goal: np.ndarray, tolerance: float,
                 yaw_tolerance: float) -> None:
        self._robot = robot
        self._tolerance = tolerance
        self._yaw_tolerance = yaw_tolerance
        self._final: ActionStatus | None = None
        self._goal = np.full(3, np.nan)
        self.update_goal(goal)

    @property
    def goal(self) -> np.ndarray:
        return self._goal.copy()

    def update_goal(self, goal: Sequence[float]) -> None:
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
        pose = robot._map_pose_or_none()
        self._start_dist = float(np.hypot(*(self._goal[:2] - pose[:2]))) if pose is not None \
            else float("inf")
        self._best = self._start_dist
        self._best_yaw = abs(wrap_angle(self._goal[2] - pose[2])) if pose is not None else math.pi
        self._last_progress = robot.now()

    def status(self) -> ActionStatus:
        self._robot._touch()
        return self._poll()

    def _poll(self) -> ActionStatus:
        if self._final is not None:
            return self._final
        robot = self._robot
        now = robot.now()
        pose = robot._map_pose_or_none()
        if pose is None or robot._state_is_stale():
            self._finish(ActionStatus(ActionState.FAILED, 0.0,
                                      "no fresh robot pose: navigation stopped",
                                      failure="stale_state"), stop=True)
            return self._final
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
            self._finish(ActionStatus(ActionState.FAILED, self._progress(dist),
                                      f"no progress for {robot.config.nav.progress_timeout:.0f} s, "
                                      f"{dist:.2f} m to go", failure="no_progress"), stop=True)
            return self._final
        return ActionStatus(ActionState.RUNNING, self._progress(dist), f"{dist:.2f} m to go")

    def _progress(self, dist: float) -> float:
        if not math.isfinite(self._start_dist) or self._start_dist <= 0:
            return 0.0
        return float(np.clip(1.0 - dist / self._start_dist, 0.0, 1.0))

    def _finish(self, status: ActionStatus, stop: bool) -> None:
        self._final = status
        if stop:
            self._robot._stop_navigation()

    def cancel(self) -> None:
        if self._final is None:
            self._finish(ActionStatus(ActionState.CANCELLED, 0.0, "navigation cancelled"), True)

    def _supersede(self) -> None:
        if self._final is None:
            self._final = ActionStatus(ActionState.CANCELLED, 0.0, "superseded by a new goal")


class _ServiceHandle(ActionHandle):
    """An asynchronous service call; :meth:`status` polls the future."""

    def __init__(self, future, what: str, timeout: float, robot: "Ros2Robot") -> None:
        self._future = future
        self._what = what
        self._deadline = robot.now() + timeout
        self._robot = robot
        self._final: ActionStatus | None = None

    def status(self) -> ActionStatus:
        if self._final is not None:
            return self._final
        if self._future.done():
            exc = self._future.exception()
            res = None if exc is not None else self._future.result()
            if res is not None and res.success:
                self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what}: {res.message}")
            else:
                why = str(exc) if exc is not None else (res.message if res is not None else "")
                self._final = ActionStatus(ActionState.FAILED, 0.0, f"{self._what} refused: {why}",
                                           failure="service_refused")
        elif self._robot.now() > self._deadline:
            self._future.cancel()
            self._final = ActionStatus(ActionState.FAILED, 0.0, f"{self._what}: no answer",
                                       failure="service_timeout")
        else:
            return ActionStatus(ActionState.RUNNING, 0.0, f"{self._what} pending")
        return self._final

    def cancel(self) -> None:
        if self._final is None:
            self._future.cancel()
            self._final = ActionStatus(ActionState.CANCELLED, 0.0, f"{self._what} cancelled")


# ---- the backend ----------------------------------------------------------------------------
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
        self.dropped: collections.Counter[str] = collections.Counter()
        """Messages dropped as malformed, by topic."""
        self.warnings: collections.deque[str] = collections.deque(maxlen=200)
        """The most recent warnings (also sent to the node's logger, throttled)."""
        self._lock = threading.RLock()
        self._last_warn: dict[str, float] = {}
        self._closed = False
        # state
        self._joint_pos: dict[str, float] = {}
        self._joint_vel: dict[str, float] = {}
        self._joint_vel_est: dict[str, float] = {}
        self._joint_prev: dict[str, tuple[float, float]] = {}
        self._joint_recv = -math.inf
        self._joint_stamp = -math.inf
        self._still_since: dict[str, float] = {}
        self._odom: tuple[np.ndarray, np.ndarray, float] | None = None
        self._odom_recv = -math.inf
        self._odom_history: collections.deque[tuple[float, np.ndarray]] = collections.deque()
        self._map_fix: tuple[np.ndarray, np.ndarray] | None = None  # (map pose, odom pose then)
        self._map_recv = -math.inf
        self._scene = SceneAssembler(self.ros.frames.map, footprint_radius=self.config.robot.radius)
        self._rgb: Image | None = None
        self._depth: Image | None = None
        self._camera_info: CameraInfo | None = None
        self._scan: LaserScan | None = None
        self._static_map: StaticMap | None = None
        self._touchscreen: dict | None = None
        # commands
        self._cmd = np.zeros(3)
        self._cmd_time = -math.inf
        self._cmd_active = False
        self._zero_repeats = 0
        self._nav: _NavHandle | None = None
        self._last_touch = -math.inf
        self._virtual_points = np.zeros((0, 3))
        self._virtual_time = -math.inf
        self._gripper_closed: dict[str, float | None] = {arm: None for arm in self.arms}
        self._holding: dict[str, bool] = {arm: False for arm in self.arms}
        self._compliance_pending = None
        self._compliance = False
        self._compliance_request: ActionHandle | None = None

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        try:
            self.node = rclpy.create_node(node_name, context=self.context)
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
        t, node, depth = self.ros.topics, self.node, self.ros.qos.depth
        reliability = (ReliabilityPolicy.BEST_EFFORT if self.ros.qos.sensor_reliability == "best_effort"
                       else ReliabilityPolicy.RELIABLE)
        sensor = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=reliability)
        reliable = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL
                                         if self.ros.qos.map_transient_local
                                         else DurabilityPolicy.VOLATILE))

        def sub(msg_type, topic: str, handler: Callable, qos: QoSProfile) -> None:
            node.create_subscription(msg_type, topic, self._guarded(topic, handler), qos)

        sub(JointState, t.joint_states, self._on_joint_states, sensor)
        sub(Odometry, t.odom, self._on_odom, sensor)
        sub(PoseWithCovarianceStamped, t.map_pose, self._on_map_pose, reliable)
        sub(PointCloud2, t.persons, self._scene.on_persons, sensor)
        sub(PoseArray, t.objects, self._scene.on_objects, reliable)
        sub(String, t.objects_meta, self._scene.on_objects_meta, reliable)
        sub(PoseWithCovarianceStamped, t.robot_estimate, self._scene.on_robot, reliable)
        sub(Image, t.rgb, self._on_rgb, sensor)
        sub(Image, t.depth, self._on_depth, sensor)
        sub(CameraInfo, t.camera_info, self._on_camera_info, sensor)
        sub(LaserScanMsg, t.scan, self._on_scan, sensor)
        sub(OccupancyGrid, t.map, self._on_map, latched)
        sub(String, t.touchscreen, self._on_touchscreen, latched)

        cmd_type = TwistStamped if t.cmd_vel_stamped else Twist
        self._cmd_pub = node.create_publisher(cmd_type, t.cmd_vel, reliable)
        self._goal_pub = node.create_publisher(PoseStamped, t.goal_pose, reliable)
        self._cloud_pub = node.create_publisher(PointCloud2, t.virtual_cloud, reliable)
        self._payload_pub = node.create_publisher(Float64, t.compliance_payload, reliable)
        self._traj_pubs: dict[str, object] = {}
        for topic in [*t.arm_trajectory.values(), t.head_trajectory, *t.gripper_trajectory.values()]:
            self._traj_pubs[topic] = node.create_publisher(JointTrajectory, topic, reliable)
        self._compliance_client = node.create_client(SetBool, t.compliance_service)
        node.create_timer(1.0 / self.ros.behaviour.command_rate, self._on_command_timer)
        node.create_timer(1.0 / self.config.alg1.publish_rate, self._on_cloud_timer)

    def _guarded(self, topic: str, handler: Callable) -> Callable:
        def callback(msg) -> None:
            try:
                with self._lock:
                    handler(msg)
            except MalformedMessage as exc:
                self.dropped[topic] += 1
                self._warn(f"drop:{topic}", f"dropped a message on {topic}: {exc}")
            except Exception as exc:  # noqa: BLE001  a bad message must never stop the executor
                self.dropped[topic] += 1
                self._warn(f"drop:{topic}", f"dropped a message on {topic}: "
                           f"{type(exc).__name__}: {exc}")
        return callback

    def _warn(self, key: str, text: str) -> None:
        self.warnings.append(text)
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= self.ros.behaviour.warn_throttle:
            self._last_warn[key] = now
            self.node.get_logger().warning(text)

    # ---- callbacks ------------------------------------------------------------------------
    def _on_joint_states(self, msg: JointState) -> None:
        positions, velocities, stamp = parse_joint_state(msg)
        now = self.now()
        for name, q in positions.items():
            prev = self._joint_prev.get(name)
            if prev is not None and now - prev[1] > 1e-3:
                self._joint_vel_est[name] = (q - prev[0]) / (now - prev[1])
            self._joint_prev[name] = (q, now)
        self._joint_pos.update(positions)
        self._joint_vel.update(velocities)
        self._joint_recv = now
        # how long each joint has been still, on the driver's stamps (a burst of queued
        # messages received at once still spans the time they were measured over)
        self._joint_stamp = stamp if math.isfinite(stamp) and stamp > 0 else now
        limit = self.ros.behaviour.grasp_stall_velocity
        for name in positions:
            if self._joint_speed(name) < limit:
                self._still_since.setdefault(name, self._joint_stamp)
            else:
                self._still_since.pop(name, None)

    def _on_odom(self, msg: Odometry) -> None:
        pose, vel, stamp = parse_odometry(msg, self.ros.frames.odom, self.ros.frames.base)
        now = self.now()
        self._odom = (pose, vel, stamp)
        self._odom_recv = now
        self._odom_history.append((stamp, pose))
        if self._map_fix is not None and self._map_fix[1] is None:
            self._map_fix = (self._map_fix[0], pose)  # a fix that came before any odometry
        while self._odom_history and self._odom_history[0][0] < stamp - self.ros.behaviour.odom_history:
            self._odom_history.popleft()

    def _on_map_pose(self, msg: PoseWithCovarianceStamped) -> None:
        pose, _, stamp = parse_pose_with_covariance(msg, self.ros.frames.map)
        odom_then = None
        if self._odom_history:
            stamps = np.array([s for s, _ in self._odom_history])
            odom_then = self._odom_history[int(np.argmin(np.abs(stamps - stamp)))][1]
        self._map_fix = (pose, odom_then)
        self._map_recv = self.now()

    def _on_rgb(self, msg: Image) -> None:
        image_to_rgb(msg)  # validates
        self._rgb = msg

    def _on_depth(self, msg: Image) -> None:
        image_to_depth(msg)
        self._depth = msg

    def _on_camera_info(self, msg: CameraInfo) -> None:
        camera_info_to_intrinsics(msg)
        self._camera_info = msg

    def _on_scan(self, msg: LaserScanMsg) -> None:
        self._scan = msg_to_laser_scan(msg, tuple(self.ros.laser_origin))

    def _on_touchscreen(self, msg: String) -> None:
        self._touchscreen = parse_touchscreen(msg.data)

    def _on_map(self, msg: OccupancyGrid) -> None:
        check_frame(msg.header, self.ros.frames.map, "OccupancyGrid")
        self._static_map = grid_to_static_map(msg)

    # ---- timers ---------------------------------------------------------------------------
    def _touch(self) -> None:
        """Records that the caller (the tree) is alive."""
        self._last_touch = self.now()

    def _on_command_timer(self) -> None:
        with self._lock:
            nav = self._nav
            if nav is not None and nav._final is None:
                if self.now() - self._last_touch > self.config.safety.tick_stall_timeout:
                    self._warn("stall", "navigation not polled for "
                               f"{self.config.safety.tick_stall_timeout:.2f} s: stopping the base")
                    nav._finish(ActionStatus(ActionState.FAILED, 0.0,
                                             "ticks stalled: navigation stopped",
                                             failure="tick_stall"), stop=True)
                else:
                    nav._poll()  # stale state and lack of progress stop Nav2 between ticks too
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

    # ---- internals used by handles ----------------------------------------------------
    def _joint_positions_copy(self) -> dict[str, float]:
        with self._lock:
            return dict(self._joint_pos)

    def _joint_speed(self, name: str) -> float:
        if name in self._joint_vel:
            return abs(self._joint_vel[name])
        return abs(self._joint_vel_est.get(name, math.inf))

    def _joints_stalled(self, names: list[str]) -> bool:
        """The joints have moved slower than ``behaviour.grasp_stall_velocity`` for
        ``behaviour.grasp_stall_time`` (one slow sample is not a stall: fingers closing on an
        object pause and bounce before they rest on it, and the gripper has not got hold of it
        until they do)."""
        with self._lock:
            fresh = self.now() - self._joint_recv < self.config.safety.stale_state_timeout
            hold = self.ros.behaviour.grasp_stall_time
            return fresh and all(n in self._still_since
                                 and self._joint_stamp - self._still_since[n] >= hold - 1e-9
                                 for n in names)

    def _odom_pose(self) -> np.ndarray | None:
        return None if self._odom is None else self._odom[0]

    def _map_pose_or_none(self) -> np.ndarray | None:
        with self._lock:
            odom = self._odom_pose()
            if self.ros.behaviour.use_odom_as_map:
                return None if odom is None else odom.copy()
            if self._map_fix is None:
                return None
            pose, odom_then = self._map_fix
            if odom is None or odom_then is None:
                return pose.copy()
            return np.asarray(se2_compose(pose, se2_between(odom_then, odom)), dtype=float)

    def _pose_recv(self) -> float:
        if self.ros.behaviour.use_odom_as_map or self._map_fix is None:
            return self._odom_recv if self.ros.behaviour.use_odom_as_map else -math.inf
        # the map fix is dead-reckoned with odometry: fresh as long as odometry is
        return self._odom_recv if self._map_fix[1] is not None else self._map_recv

    def _state_is_stale(self) -> bool:
        with self._lock:
            return self.now() - self._pose_recv() > self.config.safety.stale_state_timeout

    def _safe_command(self, cmd: np.ndarray) -> np.ndarray:
        if self._state_is_stale():
            self._warn("stale", "no fresh odometry / map pose: base command set to zero")
            return np.zeros(3)
        return cmd

    def _publish_cmd(self, cmd: np.ndarray) -> None:
        msg = make_twist(cmd, self.ros.topics.cmd_vel_stamped, self.ros.frames.base, self.now())
        self._cmd_pub.publish(msg)

    def _publish_goal(self, goal: np.ndarray) -> None:
        self._goal_pub.publish(make_pose_stamped(goal, self.ros.frames.map, self.now()))

    def _stop_navigation(self) -> None:
        """Nav2 has no cancel topic: send the current pose as the goal, and a zero command."""
        pose = self._map_pose_or_none()
        if pose is not None:
            self._publish_goal(pose)
        self._publish_cmd(np.zeros(3))

    def _send_trajectory(self, topic: str, names: list[str], waypoints: list[list[float]],
                         times: list[float], velocities: list[list[float]] | None = None) -> None:
        self._traj_pubs[topic].publish(make_joint_trajectory(names, waypoints, times,
                                                             velocities=velocities))

    def _send_sampled(self, plan, groups: list[tuple[str, list[str]]]) -> None:
        """Samples a planned motion (``joint_names``, ``duration``, ``sample(t) -> (q, qd)``)
        every ``behaviour.trajectory_sample_period`` and sends one trajectory per controller."""
        period = self.ros.behaviour.trajectory_sample_period
        duration = max(float(plan.duration), 1e-3)
        times = np.append(np.arange(period, duration, period), duration)
        samples = [plan.sample(t) for t in times]
        index = {n: i for i, n in enumerate(plan.joint_names)}
        for topic, names in groups:
            cols = [index[n] for n in names]
            q = [[float(s[0][c]) for c in cols] for s in samples]
            qd = [[float(s[1][c]) if len(s[1]) else 0.0 for c in cols] for s in samples]
            qd[-1] = [0.0] * len(cols)
            self._send_trajectory(topic, names, q, times.tolist(), qd)

    def _move_duration(self, targets: dict[str, float], duration: float | None,
                       minimum: float = 0.5) -> float:
        if duration is not None and math.isfinite(duration) and duration > 0:
            return float(duration)
        current = self._joint_positions_copy()
        delta = max((abs(current[n] - q) for n, q in targets.items() if n in current), default=1.0)
        return max(minimum, delta / self.ros.behaviour.default_joint_speed)

    # ---- clock --------------------------------------------------------------------------
    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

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

    def _missing_state_topics(self) -> list[str]:
        t = self.ros.topics
        missing = []
        with self._lock:
            if self._odom is None:
                missing.append(t.odom)
            if not self._joint_pos:
                missing.append(t.joint_states)
            if not self.ros.behaviour.use_odom_as_map and self._map_fix is None:
                missing.append(t.map_pose)
        return missing

    def wait_for_state(self, timeout: float | None = None) -> bool:
        """Spins until odometry, joint states and the map pose have arrived; False on timeout."""
        timeout = self.ros.behaviour.state_timeout if timeout is None else timeout
        end = time.monotonic() + timeout
        while self._missing_state_topics():
            if time.monotonic() >= end:
                return False
            self.spin(0.02)
        return True

    def require_state(self, timeout: float | None = None) -> None:
        """Like :meth:`wait_for_state` but raises :class:`Ros2TimeoutError` naming the topics."""
        timeout = self.ros.behaviour.state_timeout if timeout is None else timeout
        if not self.wait_for_state(timeout):
            raise Ros2TimeoutError(self._timeout_text(self._missing_state_topics(), timeout))

    @staticmethod
    def _timeout_text(missing: list[str], timeout: float | None = None) -> str:
        within = f" within {timeout:.1f} s" if timeout is not None else " yet"
        return (f"no message on {', '.join(missing)}{within}: is the robot driver running and "
                f"are the topic names right (ros2 config 'topics')? The base stays still.")

    # ---- state --------------------------------------------------------------------------
    def joint_position(self, name: str) -> float | None:
        """The newest position of one joint (None before it was received)."""
        with self._lock:
            return self._joint_pos.get(name)

    def state(self) -> RobotState:
        """Latest state. Raises :class:`Ros2TimeoutError` before the first odometry, joint
        states and map pose have arrived (call :meth:`require_state` first)."""
        self._touch()
        missing = self._missing_state_topics()
        if missing:
            raise Ros2TimeoutError(self._timeout_text(missing))
        with self._lock:
            pose = self._map_pose_or_none()
            vel = self._odom[1].copy()
            joints = dict(self._joint_pos)
            pose_recv = self._pose_recv()
            stamp = max(pose_recv, self._joint_recv)
        ee = {}
        if self.kinematics is not None:
            for arm, names in self.ros.joints.arms.items():
                if all(n in joints for n in names):
                    ee[arm] = np.asarray(self.kinematics.forward(
                        arm, np.array([joints[n] for n in names])), dtype=float)
        return RobotState(pose=pose, velocity=vel, joint_positions=joints, ee_poses=ee,
                          stamp=stamp, pose_stamp=pose_recv)

    def scene_model(self) -> SceneModel:
        self._touch()
        with self._lock:
            return self._scene.scene_model()

    def static_map(self) -> StaticMap:
        with self._lock:
            if self._static_map is None:
                raise Ros2TimeoutError(self._timeout_text([self.ros.topics.map]))
            return self._static_map

    # ---- base ---------------------------------------------------------------------------
    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        cmd = clip_base_velocity(vx, vy, omega, self.config.robot.max_lin, self.config.robot.max_rot)
        self._touch()
        with self._lock:
            self._cmd = cmd
            self._cmd_time = self.now()
            self._cmd_active = True
            self._zero_repeats = 0
            if self._nav is not None and not self._nav.done:
                self._nav._supersede()  # a direct command takes the base from Nav2's goal
                self._stop_navigation()
            sent = self._safe_command(cmd)
        self._publish_cmd(sent)
        return sent.copy()

    def navigate_to(self, goal: Sequence[float], *, tolerance: float | None = None,
                    yaw_tolerance: float | None = None) -> ActionHandle:
        self._touch()
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if goal.size < 3 or not np.all(np.isfinite(goal[:3])):
            return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0, f"bad goal {goal.tolist()}",
                                            failure="bad_goal"))
        if self._map_pose_or_none() is None or self._state_is_stale():
            missing = self._missing_state_topics() or [self.ros.topics.odom]
            return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0, self._timeout_text(missing),
                                            failure="stale_state"))
        with self._lock:
            if self._nav is not None:
                self._nav._supersede()
            self._cmd_active = False  # leave cmd_vel to Nav2
            self._nav = _NavHandle(self, goal[:3],
                                   self.config.nav.goal_tolerance if tolerance is None else tolerance,
                                   self.config.nav.goal_yaw_tolerance if yaw_tolerance is None
                                   else yaw_tolerance)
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
    def arm_joint_names(self, arm: str) -> list[str]:
        return list(self.ros.joints.arms[arm])

    def move_arm_joints(self, targets: Mapping[str, Sequence[float]],
                        duration: float | None = None) -> ActionHandle:
        goals: dict[str, float] = {}
        sends = []
        for arm, q in targets.items():
            if arm not in self.ros.joints.arms:
                return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0, f"no arm {arm!r}",
                                                failure="bad_target"))
            q = np.asarray(q, dtype=float).reshape(-1)
            names = self.arm_joint_names(arm)
            if q.size != len(names) or not np.all(np.isfinite(q)):
                return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0,
                                                f"arm {arm}: need {len(names)} finite positions",
                                                failure="bad_target"))
            goals.update(zip(names, q.tolist()))
            sends.append((self.ros.topics.arm_trajectory[arm], names, q.tolist()))
        if not sends:
            return _DoneHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "nothing to move"))
        groups = [(t, n) for t, n, _ in sends]
        current = self._joint_positions_copy()
        plan = None
        if all(n in current for n in goals):
            try:  # jerk-limited and synchronised (ruckig), sampled for the controllers
                from anticipate.control.trajectory import JointTrajectory as JointMotion
                from anticipate.control.trajectory import MotionLimits
                names = list(goals)
                plan = JointMotion(names, [current[n] for n in names], [goals[n] for n in names],
                                   MotionLimits.from_config(self.config.grasp), duration=duration)
            except (ImportError, ValueError) as exc:
                self._warn("ruckig", f"no jerk-limited plan ({exc}): controller interpolation")
                plan = None
        if plan is not None:
            self._send_sampled(plan, groups)
            dur = float(plan.duration)
        else:
            dur = self._move_duration(goals, duration)
            for topic, names, q in sends:
                self._send_trajectory(topic, names, [q], [dur])
        return _JointGoalHandle(self, groups, goals, dur, what="arm motion")

    def move_arm_cartesian(self, paths: Mapping[str, Sequence[np.ndarray]],
                           speed: float | None = None) -> ActionHandle:
        if self.kinematics is None:
            return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0,
                                            "no arm kinematics given to Ros2Robot",
                                            failure="ik_unreachable"))
        speed = self.config.grasp.cartesian_speed if speed is None else float(speed)
        joints = self._joint_positions_copy()
        if isinstance(self.kinematics, PerArmKinematics):
            handle = self._cartesian_with_control(paths, speed, joints)
            if handle is not None:
                return handle
        plans = []
        for arm, path in paths.items():
            names = self.arm_joint_names(arm) if arm in self.ros.joints.arms else []
            if not names or not all(n in joints for n in names):
                return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0,
                                                f"arm {arm}: no joint state", failure="bad_target"))
            seed = np.array([joints[n] for n in names])
            prev_pos = np.asarray(self.kinematics.forward(arm, seed))[:3, 3]
            waypoints, times, t = [], [], 0.0
            for i, target in enumerate(path):
                q = self.kinematics.inverse(arm, np.asarray(target, dtype=float), seed)
                if q is None:
                    return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0,
                                                    f"IK failed for {arm} arm at waypoint {i}",
                                                    failure="ik_unreachable"))
                pos = np.asarray(target)[:3, 3]
                t += max(float(np.linalg.norm(pos - prev_pos)) / max(speed, 1e-3), 0.2)
                waypoints.append(np.asarray(q, dtype=float).tolist())
                times.append(t)
                seed, prev_pos = np.asarray(q, dtype=float), pos
            if waypoints:
                plans.append((arm, names, waypoints, times))
        if not plans:
            return _DoneHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "empty path"))
        total = max(p[3][-1] for p in plans)
        goals: dict[str, float] = {}
        for arm, names, waypoints, times in plans:
            scale = total / times[-1]  # all arms finish together
            self._send_trajectory(self.ros.topics.arm_trajectory[arm], names, waypoints,
                                  [tt * scale for tt in times])
            goals.update(zip(names, waypoints[-1]))
        return _JointGoalHandle(self, [(self.ros.topics.arm_trajectory[a], n) for a, n, _, _ in plans],
                                goals, total, what="Cartesian path")

    def _cartesian_with_control(self, paths: Mapping[str, Sequence[np.ndarray]], speed: float,
                                joints: dict[str, float]) -> ActionHandle | None:
        """Dense chained IK + jerk-limited timing by ``anticipate.control.trajectory``; None when
        that module or the solvers do not fit (then the simple waypoint IK is used)."""
        try:
            from anticipate.control.trajectory import CartesianPath, MotionLimits
        except ImportError:
            return None
        q_start = {}
        for arm in paths:
            names = self.ros.joints.arms.get(arm)
            if names is None or not all(n in joints for n in names) \
                    or arm not in self.kinematics.solvers:
                return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0,
                                                f"arm {arm}: no joint state or kinematics",
                                                failure="bad_target"))
            q_start[arm] = np.array([joints[n] for n in names])
        try:
            path = CartesianPath(self.kinematics.solvers,
                                 {a: [np.asarray(T, dtype=float) for T in p] for a, p in paths.items()},
                                 q_start, MotionLimits.from_config(self.config.grasp), speed=speed,
                                 torso=self.kinematics._torso(), gripper_symmetric=True)
        except (TypeError, ValueError, AttributeError, KeyError):
            return None
        if not path.ok:
            return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0, path.message,
                                            failure=path.failure or "ik_unreachable"))
        if list(path.joint_names) != [n for a in path.arms for n in self.ros.joints.arms[a]]:
            return None  # the solver's joint names differ from the robot's: use the simple path
        groups = [(self.ros.topics.arm_trajectory[a], list(self.ros.joints.arms[a])) for a in path.arms]
        if path.duration <= 0:
            return _DoneHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "already there"))
        self._send_sampled(path, groups)
        goals = {n: float(q) for a in path.arms
                 for n, q in zip(self.ros.joints.arms[a], path.final[a])}
        return _JointGoalHandle(self, groups, goals, float(path.duration), what="Cartesian path")

    def set_grippers(self, arms: Sequence[str], closed: bool) -> ActionHandle:
        j = self.ros.joints
        target = j.gripper_closed if closed else j.gripper_open
        goals: dict[str, float] = {}
        sends = []
        for arm in arms:
            if arm not in j.grippers:
                return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0, f"no gripper {arm!r}",
                                                failure="bad_target"))
            names = list(j.grippers[arm])
            goals.update({n: target for n in names})
            sends.append((self.ros.topics.gripper_trajectory[arm], names))
            with self._lock:
                self._gripper_closed[arm] = self.now() if closed else None
                self._holding[arm] = False
        dur = self.ros.behaviour.gripper_duration
        for topic, names in sends:
            self._send_trajectory(topic, names, [[target] * len(names)], [dur])
        # like a closing one, an opening gripper is done when its fingers stop (open, or against
        # whatever they rest on): the in-process backend judges both the same way
        return _JointGoalHandle(self, sends, goals, dur, stall_succeeds=True,
                                what="gripper " + ("close" if closed else "open"),
                                tolerance=self.ros.behaviour.gripper_tolerance)

    def grasp_detected(self, arm: str) -> bool:
        """Closing was commanded and the fingers stopped before closing fully; from then on the
        grasp holds while the fingers stay apart.

        The stall is asked for only once: a held object shakes the fingers while the base pushes
        or turns it (finger velocities of a few mm/s), which is not a lost grasp; fingers that
        close past ``grasp_min_opening`` are.
        """
        with self._lock:
            since = self._gripper_closed.get(arm)
            names = self.ros.joints.grippers.get(arm, [])
            if since is None or not names or self.now() - since < 0.3:
                return False
            if not all(n in self._joint_pos for n in names):
                return False
            opening = min(self._joint_pos[n] for n in names)
            apart = opening - self.ros.joints.gripper_closed > self.ros.behaviour.grasp_min_opening
            if not apart:
                self._holding[arm] = False
            elif not self._holding[arm]:
                self._holding[arm] = self._joints_stalled(names)
            return self._holding[arm]

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        """Publishes the payload, then calls the SetBool service asynchronously;
        :meth:`compliance_enabled` turns true once the robot confirms."""
        self._payload_pub.publish(Float64(data=float(payload_kg) if math.isfinite(payload_kg)
                                          else 0.0))
        name = self.ros.topics.compliance_service
        if not self._compliance_client.service_is_ready():
            self._warn("compliance", f"compliance service {name} is not available")
            self._compliance_request = _DoneHandle(ActionStatus(
                ActionState.FAILED, 0.0, f"service {name} not available",
                failure="service_unavailable"))
            return
        future = self._compliance_client.call_async(SetBool.Request(data=bool(enabled)))

        def done(fut) -> None:
            if not self._apply_compliance_result(fut, enabled):
                self._warn("compliance", f"compliance {'on' if enabled else 'off'} refused by {name}")

        with self._lock:
            self._compliance_pending = (future, bool(enabled))
        future.add_done_callback(done)
        self._compliance_request = _ServiceHandle(
            future, f"compliance {'on' if enabled else 'off'}", 5.0, self)

    def compliance_request(self) -> ActionHandle | None:
        """The handle of the last :meth:`set_compliance` call (None before the first)."""
        return self._compliance_request

    def _apply_compliance_result(self, fut, enabled: bool) -> bool:
        res = fut.result() if fut.done() and not fut.cancelled() and fut.exception() is None else None
        if res is None or not res.success:
            return False
        with self._lock:
            self._compliance = bool(enabled)
        return True

    def compliance_enabled(self) -> bool:
        # rclpy runs a future's done callbacks on a later executor pass: a caller that saw the
        # request's handle succeed must already see the new mode
        with self._lock:
            pending = self._compliance_pending
        if pending is not None and pending[0].done():
            self._apply_compliance_result(*pending)
        with self._lock:
            return self._compliance

    # ---- head and sensors ---------------------------------------------------------------
    def _to_base(self, point: Sequence[float], frame: str) -> np.ndarray | None:
        p = np.asarray(point, dtype=float).reshape(-1)[:3]
        if p.size != 3 or not np.all(np.isfinite(p)):
            return None
        if frame.lstrip("/") == self.ros.frames.base:
            return p
        if frame.lstrip("/") != self.ros.frames.map:
            return None
        pose = self._map_pose_or_none()
        if pose is None:
            return None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = p[0] - pose[0], p[1] - pose[1]
        return np.array([c * dx + s * dy, -s * dx + c * dy, p[2]])

    def head_angles_for(self, point_base: np.ndarray) -> tuple[float, float]:
        """Pan and tilt joint angles that point the head at ``point_base`` (clipped to limits)."""
        h = self.ros.head
        d = np.asarray(point_base, dtype=float) - np.asarray(h.pan_origin)
        pan = float(np.clip(math.atan2(d[1], d[0]), *h.pan_limits))
        tilt = h.tilt_sign * math.atan2(d[2], math.hypot(d[0], d[1]))
        return pan, float(np.clip(tilt, *h.tilt_limits))

    def look_at(self, point: Sequence[float], frame: str = "map") -> ActionHandle:
        target = self._to_base(point, frame)
        if target is None:
            return _DoneHandle(ActionStatus(ActionState.FAILED, 0.0,
                                            f"cannot look at {list(point)} in {frame!r}",
                                            failure="bad_target"))
        pan, tilt = self.head_angles_for(target)
        names = list(self.ros.joints.head)
        goals = {names[0]: pan, names[1]: tilt}
        dur = self._move_duration(goals, None, minimum=0.3)
        self._send_trajectory(self.ros.topics.head_trajectory, names, [[pan, tilt]], [dur])
        return _JointGoalHandle(self, [(self.ros.topics.head_trajectory, names)], goals, dur,
                                what="head")

    def camera_pose(self) -> np.ndarray:
        """``(4, 4)`` optical-frame pose in ``base_link`` from the head joints (approximate)."""
        h = self.ros.head
        joints = self._joint_positions_copy()
        pan = joints.get(self.ros.joints.head[0], 0.0)
        up = h.tilt_sign * joints.get(self.ros.joints.head[1], 0.0)
        cp, sp, cu, su = math.cos(pan), math.sin(pan), math.cos(-up), math.sin(-up)
        rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cu, 0.0, su], [0.0, 1.0, 0.0], [-su, 0.0, cu]])
        head_r = rz @ ry
        optical = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        pose = np.eye(4)
        pose[:3, :3] = head_r @ optical
        pose[:3, 3] = np.asarray(h.pan_origin) + head_r @ np.asarray(h.camera_offset)
        return pose

    def rgbd(self) -> RGBDFrame | None:
        with self._lock:
            rgb_msg, depth_msg, info = self._rgb, self._depth, self._camera_info
        if rgb_msg is None or depth_msg is None or info is None:
            missing = [name for name, msg in (("colour image", rgb_msg), ("depth image", depth_msg),
                                              ("camera info", info)) if msg is None]
            self._warn("rgbd", f"no head camera frame yet: no {', '.join(missing)} received")
            return None
        rgb_stamp, depth_stamp = stamp_to_sec(rgb_msg.header.stamp), stamp_to_sec(depth_msg.header.stamp)
        if abs(rgb_stamp - depth_stamp) > self.ros.behaviour.rgbd_sync_tolerance:
            # one image of a pair lost or late: a colour image of one instant with the depth of
            # another would place the object where neither saw it
            self._warn("rgbd", f"colour ({rgb_stamp:.3f} s) and depth ({depth_stamp:.3f} s) images "
                       "are not of the same instant: no RGB-D frame yet")
            return None
        try:
            rgb, depth = image_to_rgb(rgb_msg), image_to_depth(depth_msg)
            intr = camera_info_to_intrinsics(info)
        except MalformedMessage as exc:
            self._warn("rgbd", f"RGB-D frame unusable: {exc}")
            return None
        if rgb.shape[:2] != depth.shape or rgb.shape[:2] != (intr.height, intr.width):
            self._warn("rgbd", f"RGB {rgb.shape[:2]}, depth {depth.shape} and camera info "
                       f"{intr.height}x{intr.width} differ: no RGB-D frame")
            return None
        return RGBDFrame(rgb=rgb, depth=depth, intrinsics=intr, camera_pose=self.camera_pose(),
                         frame_id=self.ros.frames.base, stamp=stamp_to_sec(rgb_msg.header.stamp),
                         camera="head")

    def laser_scan(self) -> LaserScan | None:
        with self._lock:
            return self._scan

    def touchscreen_input(self) -> dict | None:
        """The newest entry of the touchscreen topic (``topics.touchscreen``), None while there
        is none (or no touchscreen publishes)."""
        with self._lock:
            return None if self._touchscreen is None else dict(self._touchscreen)

    # ---- life cycle ---------------------------------------------------------------------
    def close(self) -> None:
        """Stops the base if we were commanding it, destroys the node, shuts the context down."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._cmd_active:
                self._publish_cmd(np.zeros(3))
        except Exception:  # the context may already be gone; closing must not raise
            pass
        self.executor.shutdown(timeout_sec=1.0)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> "Ros2Robot":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
