"""What :class:`~anticipate.robot.ros2.backend.Ros2Robot` knows of the robot: its state
subscriptions and what is derived from them.

Subscribed, all inbound (names from :class:`~anticipate.robot.ros2.config.TopicNames`; QoS
profiles of :mod:`~anticipate.robot.ros2.qos`, *sensor* being ``qos.sensor_reliability``):

- ``joint_states`` (``sensor_msgs/JointState``, sensor): joint positions merged over messages,
  the speeds that tell a stalled finger;
- ``odom`` (``nav_msgs/Odometry``, ``odom`` -> ``base_link``, sensor): the velocity, dead
  reckoning of the ``map`` pose, freshness;
- ``map_pose`` (``geometry_msgs/PoseWithCovarianceStamped`` in ``map``, latched when
  ``qos.map_pose_transient_local``: AMCL publishes ``/amcl_pose`` so, and only after motion): the
  fix of the ``map`` pose;
- ``persons`` (``sensor_msgs/PointCloud2``, sensor), ``objects`` + ``objects_meta``
  (``geometry_msgs/PoseArray`` + ``std_msgs/String`` JSON, reliable), ``robot_estimate``
  (``geometry_msgs/PoseWithCovarianceStamped``, reliable): the scene model (see
  :mod:`~anticipate.robot.ros2.scene_codec`);
- ``rgb``, ``depth`` (``sensor_msgs/Image``, sensor; depth ``32FC1`` m or ``16UC1`` mm, invalid
  pixels NaN, REP-118) and ``camera_info`` (``sensor_msgs/CameraInfo``, sensor):
  :meth:`StateSubscriptions.rgbd`, the camera's pose in ``base_link`` at the colour image's stamp
  in its ``frame_id`` (the optical frame) from TF, or from the URDF's forward kinematics on the
  joint states where TF lacks it;
- ``tf``, ``tf_static`` (``tf2_msgs/TFMessage``; static: transient local) and
  ``robot_description`` (``std_msgs/String``, latched): :attr:`StateSubscriptions.frames`
  (:mod:`~anticipate.robot.ros2.robot_frames`);
- ``scan`` (``sensor_msgs/LaserScan``, sensor): :attr:`StateSubscriptions.scan`;
- ``map`` (``nav_msgs/OccupancyGrid`` in ``map``, latched): :attr:`StateSubscriptions.static_map`;
- ``touchscreen`` (``std_msgs/String``, JSON, latched): :attr:`StateSubscriptions.touchscreen`.

Every callback runs under the backend's lock. A malformed or wrong-frame message is dropped,
counted in :attr:`StateSubscriptions.dropped` and warned about (throttled); a bad message never
stops the executor.

Freshness uses the *receipt* time on the node clock, so a robot whose clock is offset from this
machine's is still judged correctly. The ``map`` pose is the last fix composed with the odometry
travelled since it (``fix ⊕ (odom_at_fix⁻¹ ⊕ odom_now)``), so it is as fresh as the odometry.
"""

from __future__ import annotations

import collections
import json
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from sensor_msgs.msg import LaserScan as LaserScanMsg
from std_msgs.msg import String

from anticipate.config import Config
from anticipate.geometry import se2_between, se2_compose
from anticipate.robot.interface import LaserScan, RGBDFrame, RobotState
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.arm_kinematics import ArmKinematics
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    check_frame,
    parse_joint_state,
    parse_odometry,
    parse_pose_with_covariance,
    stamp_to_sec,
)
from anticipate.robot.ros2.node_base import ThrottledWarnings
from anticipate.robot.ros2.robot_frames import FrameUnavailable, RobotFrames
from anticipate.robot.ros2.scene_codec import SceneAssembler
from anticipate.robot.ros2.sensor_messages import (
    camera_info_to_intrinsics,
    grid_to_static_map,
    image_to_depth,
    image_to_rgb,
    msg_to_laser_scan,
)
from anticipate.scene import SceneModel, StaticMap

__all__ = ["StateSubscriptions", "parse_touchscreen"]


def parse_touchscreen(text: str) -> dict | None:
    """The touchscreen entry of a ``topics.touchscreen`` message: ``{"table": id, "side": +1|-1,
    ...}`` (extra keys kept), None for ``null`` / ``{}``.

    Raises:
        MalformedMessage: Not JSON, or an entry without a table id or with a side other than
            +1 / -1.
    """
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise MalformedMessage(f"touchscreen: not JSON ({type(exc).__name__}: {exc})") from None
    if data is None or data == {}:
        return None
    if not isinstance(data, dict) or not isinstance(data.get("table"), str) \
            or isinstance(data.get("side"), bool) or data.get("side") not in (1, -1):
        raise MalformedMessage(f"touchscreen: need {{'table': id, 'side': +1|-1}}, got {text[:80]!r}")
    return data


class StateSubscriptions:
    """The robot's state as its topics last told it.

    Args:
        node: The backend's node (subscriptions are made by :meth:`subscribe`).
        config: Algorithm and safety parameters (``robot.radius``, ``safety.stale_state_timeout``).
        ros: Topics, frames, QoS, joint names, timings.
        lock: The backend's lock: every callback and every read holds it.
        warn: The backend's throttled warnings.
        now: The node clock, s.
    """

    def __init__(self, node: Node, config: Config, ros: Ros2Config, lock: threading.RLock,
                 warn: ThrottledWarnings, now: Callable[[], float]) -> None:
        self.node = node
        self.config = config
        self.ros = ros
        self.dropped: collections.Counter[str] = collections.Counter()
        """Messages dropped as malformed, by topic."""
        self._lock = lock
        self._warn = warn
        self._now = now
        self.joint_pos: dict[str, float] = {}
        """The newest position of every joint received, rad or m."""
        self._joint_vel: dict[str, float] = {}
        self._joint_vel_est: dict[str, float] = {}
        self._joint_prev: dict[str, tuple[float, float]] = {}
        self.joint_recv = -math.inf
        """Receipt time of the newest joint states, s (node clock)."""
        self._joint_stamp = -math.inf
        self._still_since: dict[str, float] = {}
        self.odom: tuple[np.ndarray, np.ndarray, float] | None = None
        """The newest odometry ``(pose in odom, velocity in base_link, stamp)``."""
        self._odom_recv = -math.inf
        self._odom_history: collections.deque[tuple[float, np.ndarray]] = collections.deque()
        self.map_fix: tuple[np.ndarray, np.ndarray | None] | None = None
        """The newest ``map`` pose fix and the odometry pose at its stamp (None: none yet)."""
        self._map_recv = -math.inf
        self._scene = SceneAssembler(ros.frames.map, footprint_radius=config.robot.radius)
        self._rgb: Image | None = None
        self._depth: Image | None = None
        self._camera_info: CameraInfo | None = None
        self.scan: LaserScan | None = None
        """The newest laser scan."""
        self.static_map: StaticMap | None = None
        """The static map (None before it arrived)."""
        self.touchscreen: dict | None = None
        """The newest touchscreen entry (None: none, or ``null``)."""
        self.frames = RobotFrames(node, ros)
        """TF and the robot description: the camera pose of :meth:`rgbd`."""

    # ---- set-up -------------------------------------------------------------------------
    def subscribe(self) -> None:
        """Creates the subscriptions of the module docstring's table, in its order."""
        t, ros = self.ros.topics, self.ros
        sensor = qos.sensor(ros.qos.depth, ros.qos.sensor_reliability)
        reliable = qos.reliable(ros.qos.depth)
        latched = qos.latched(ros.qos.map_transient_local)
        subs: list[tuple[Any, str, Callable[[Any], None], QoSProfile]] = [
            (JointState, t.joint_states, self._on_joint_states, sensor),
            (Odometry, t.odom, self._on_odom, sensor),
            (PoseWithCovarianceStamped, t.map_pose, self._on_map_pose,
             qos.latched(ros.qos.map_pose_transient_local)),
            (PointCloud2, t.persons, self._scene.on_persons, sensor),
            (PoseArray, t.objects, self._scene.on_objects, reliable),
            (String, t.objects_meta, self._scene.on_objects_meta, reliable),
            (PoseWithCovarianceStamped, t.robot_estimate, self._scene.on_robot, reliable),
            (Image, t.rgb, self._on_rgb, sensor),
            (Image, t.depth, self._on_depth, sensor),
            (CameraInfo, t.camera_info, self._on_camera_info, sensor),
            (LaserScanMsg, t.scan, self._on_scan, sensor),
            (OccupancyGrid, t.map, self._on_map, latched),
            (String, t.touchscreen, self._on_touchscreen, latched),
        ]
        for msg_type, topic, handler, profile in subs:
            self.node.create_subscription(msg_type, topic, self._guarded(topic, handler), profile)
        self.frames.subscribe(self._guarded)

    def _guarded(self, topic: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                with self._lock:
                    handler(msg)
            except MalformedMessage as exc:
                self.dropped[topic] += 1
                self._warn(f"drop:{topic}", f"dropped a message on {topic}: {exc}")
            except Exception as exc:  # a bad message must never stop the executor
                self.dropped[topic] += 1
                self._warn(f"drop:{topic}", f"dropped a message on {topic}: "
                           f"{type(exc).__name__}: {exc}")
        return callback

    # ---- callbacks ------------------------------------------------------------------------
    def _on_joint_states(self, msg: JointState) -> None:
        positions, velocities, stamp = parse_joint_state(msg)
        now = self._now()
        for name, q in positions.items():
            prev = self._joint_prev.get(name)
            if prev is not None and now - prev[1] > 1e-3:
                self._joint_vel_est[name] = (q - prev[0]) / (now - prev[1])
            self._joint_prev[name] = (q, now)
        self.joint_pos.update(positions)
        self._joint_vel.update(velocities)
        self.joint_recv = now
        # how long each joint has been still, on the driver's stamps (a burst of queued
        # messages received at once still spans the time they were measured over)
        self._joint_stamp = stamp if math.isfinite(stamp) and stamp > 0 else now
        limit = self.ros.behaviour.grasp_stall_velocity
        for name in positions:
            if self.joint_speed(name) < limit:
                self._still_since.setdefault(name, self._joint_stamp)
            else:
                self._still_since.pop(name, None)

    def _on_odom(self, msg: Odometry) -> None:
        pose, vel, stamp = parse_odometry(msg, self.ros.frames.odom, self.ros.frames.base)
        now = self._now()
        self.odom = (pose, vel, stamp)
        self._odom_recv = now
        self._odom_history.append((stamp, pose))
        if self.map_fix is not None and self.map_fix[1] is None:
            self.map_fix = (self.map_fix[0], pose)  # a fix that came before any odometry
        while self._odom_history and self._odom_history[0][0] < stamp - self.ros.behaviour.odom_history:
            self._odom_history.popleft()

    def _on_map_pose(self, msg: PoseWithCovarianceStamped) -> None:
        pose, _, stamp = parse_pose_with_covariance(msg, self.ros.frames.map)
        odom_then = None
        if self._odom_history:
            stamps = np.array([s for s, _ in self._odom_history])
            odom_then = self._odom_history[int(np.argmin(np.abs(stamps - stamp)))][1]
        self.map_fix = (pose, odom_then)
        self._map_recv = self._now()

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
        origin = self.ros.laser_origin
        self.scan = msg_to_laser_scan(msg, (origin[0], origin[1], origin[2]))

    def _on_touchscreen(self, msg: String) -> None:
        self.touchscreen = parse_touchscreen(msg.data)

    def _on_map(self, msg: OccupancyGrid) -> None:
        check_frame(msg.header, self.ros.frames.map, "OccupancyGrid")
        self.static_map = grid_to_static_map(msg)

    # ---- joints -------------------------------------------------------------------------
    def joint_positions(self) -> dict[str, float]:
        """A copy of the newest joint positions."""
        with self._lock:
            return dict(self.joint_pos)

    def joint_speed(self, name: str) -> float:
        """The joint's reported speed, else its speed estimated from the last two positions
        (inf before there are two)."""
        if name in self._joint_vel:
            return abs(self._joint_vel[name])
        return abs(self._joint_vel_est.get(name, math.inf))

    def joints_stalled(self, names: list[str]) -> bool:
        """The joints have moved slower than ``behaviour.grasp_stall_velocity`` for
        ``behaviour.grasp_stall_time`` (one slow sample is not a stall: fingers closing on an
        object pause and bounce before they rest on it, and the gripper has not got hold of it
        until they do)."""
        with self._lock:
            fresh = self._now() - self.joint_recv < self.config.safety.stale_state_timeout
            hold = self.ros.behaviour.grasp_stall_time
            return fresh and all(n in self._still_since
                                 and self._joint_stamp - self._still_since[n] >= hold - 1e-9
                                 for n in names)

    # ---- the map pose and its freshness ------------------------------------------------
    def map_pose(self) -> np.ndarray | None:
        """The ``map`` pose: the last fix dead-reckoned with the odometry since it (the odometry
        pose with ``behaviour.use_odom_as_map``); None before there is one."""
        with self._lock:
            odom = None if self.odom is None else self.odom[0]
            if self.ros.behaviour.use_odom_as_map:
                return None if odom is None else odom.copy()
            if self.map_fix is None:
                return None
            pose, odom_then = self.map_fix
            if odom is None or odom_then is None:
                return pose.copy()
            return np.asarray(se2_compose(pose, se2_between(odom_then, odom)), dtype=float)

    def pose_recv(self) -> float:
        """Receipt time of what the ``map`` pose is made of, s (node clock; -inf: none)."""
        if self.ros.behaviour.use_odom_as_map or self.map_fix is None:
            return self._odom_recv if self.ros.behaviour.use_odom_as_map else -math.inf
        # the map fix is dead-reckoned with odometry: fresh as long as odometry is
        return self._odom_recv if self.map_fix[1] is not None else self._map_recv

    def is_stale(self) -> bool:
        """No fresh ``map`` pose for ``safety.stale_state_timeout``."""
        with self._lock:
            return self._now() - self.pose_recv() > self.config.safety.stale_state_timeout

    def missing_topics(self) -> list[str]:
        """The state topics (odometry, joint states, the map pose) nothing arrived on yet."""
        t = self.ros.topics
        missing = []
        with self._lock:
            if self.odom is None:
                missing.append(t.odom)
            if not self.joint_pos:
                missing.append(t.joint_states)
            if not self.ros.behaviour.use_odom_as_map and self.map_fix is None:
                missing.append(t.map_pose)
        return missing

    # ---- what the backend hands out ----------------------------------------------------
    def robot_state(self, kinematics: ArmKinematics | None) -> RobotState:
        """The newest state, with end-effector poses when ``kinematics`` is given (call only
        once :meth:`missing_topics` is empty)."""
        with self._lock:
            pose = self.map_pose()
            assert pose is not None and self.odom is not None  # not missing: see missing_topics
            vel = self.odom[1].copy()
            joints = dict(self.joint_pos)
            pose_recv = self.pose_recv()
            stamp = max(pose_recv, self.joint_recv)
        ee = {}
        if kinematics is not None:
            for arm, names in self.ros.joints.arms.items():
                if all(n in joints for n in names):
                    ee[arm] = np.asarray(kinematics.forward(
                        arm, np.array([joints[n] for n in names])), dtype=float)
        return RobotState(pose=pose, velocity=vel, joint_positions=joints, ee_poses=ee,
                          stamp=stamp, pose_stamp=pose_recv)

    def scene_model(self) -> SceneModel:
        """The scene model of the newest persons, objects and robot estimate."""
        with self._lock:
            return self._scene.scene_model()

    def camera_pose(self, frame_id: str, stamp: float) -> np.ndarray:
        """``(4, 4)`` pose of the optical frame ``frame_id`` in ``base_link`` at ``stamp``: from TF,
        else from the URDF on the newest joint states
        (:meth:`~anticipate.robot.ros2.robot_frames.RobotFrames.pose`).

        Raises:
            FrameUnavailable: Neither gives it.
        """
        return self.frames.pose(self.ros.frames.base, frame_id or self.ros.frames.camera, stamp,
                                self.joint_positions())[0]

    def rgbd(self) -> RGBDFrame | None:
        """The newest colour and depth images as one frame, None (with a warning) while there is
        no pair of one instant or the images and the camera info disagree."""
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
        try:
            pose = self.camera_pose(rgb_msg.header.frame_id.lstrip("/"), rgb_stamp)
        except FrameUnavailable as exc:
            self._warn("rgbd", f"no pose of the head camera at {rgb_stamp:.3f} s: {exc}")
            return None
        return RGBDFrame(rgb=rgb, depth=depth, intrinsics=intr, camera_pose=pose,
                         frame_id=self.ros.frames.base, stamp=rgb_stamp, camera="head")
