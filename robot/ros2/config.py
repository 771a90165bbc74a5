"""ROS 2 wiring of the robot: topic names, frames, QoS, message variants, joint names.

The defaults are those of a PAL TIAGo++ running ROS 2 Jazzy with Nav2 (``ros2_control``
controllers and their ``FollowJointTrajectory`` actions, AMCL, the BT navigator's
``NavigateToPose`` action). A YAML file mirrors the
dataclass tree (see ``ros2_defaults.yaml`` next to this module, which holds the same values) and
overrides any of them::

    ros = load_ros2_config("my_robot.yaml")

Every number has finite bounds and every list its length, checked by the one validator
(:mod:`anticipate.validation`); a problem raises :class:`~anticipate.config.ConfigError` with ONE
line ``"<file>: <dotted.key>: <problem>"``. This module is pure Python: it imports no rclpy, so
configs can be built and validated anywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anticipate.config import ConfigError
from anticipate.validation import Rule, bounded, choice, from_mapping, mapping_of, sequence, vector
from anticipate.yaml_reader import load_yaml_mapping

__all__ = [
    "DEFAULTS_YAML",
    "TopicNames",
    "FrameNames",
    "QosConfig",
    "JointNames",
    "HeadGeometry",
    "BehaviourConfig",
    "RelayConfig",
    "NavigationConfig",
    "ControllerConfig",
    "Ros2Config",
    "load_ros2_config",
    "apply_ros2_overrides",
]

DEFAULTS_YAML = Path(__file__).with_name("ros2_defaults.yaml")
"""The TIAGo++ defaults as a YAML file (a template to copy and edit)."""

_MAX_ARMS = 4
_XYZ = "numbers [x, y, z]"
_RANGE = "numbers [min, max]"


@dataclass
class TopicNames:
    """Topic and service names (absolute names; remap here instead of on the command line)."""

    cmd_vel: str = "/mobile_base_controller/cmd_vel"
    """Base velocity command of the omni base controller."""
    cmd_vel_stamped: bool = True
    """Publish ``geometry_msgs/TwistStamped`` (Jazzy ros2_control default) or plain ``Twist``."""
    joint_states: str = "/joint_states"
    odom: str = "/mobile_base_controller/odom"
    map_pose: str = "/amcl_pose"
    """Localisation in ``map`` (``PoseWithCovarianceStamped``), e.g. from AMCL."""
    goal_pose: str = "/goal_pose"
    """Nav2 BT navigator goal topic (``PoseStamped``), with ``navigation.interface: goal_pose``."""
    virtual_cloud: str = "/anticipate/virtual_obstacles"
    """Alg. 1 cloud for the Nav2 obstacle layer (``PointCloud2`` in ``base_link``)."""
    arm_trajectory: dict[str, str] = mapping_of({
        "left": "/arm_left_controller/joint_trajectory",
        "right": "/arm_right_controller/joint_trajectory",
    }, max_items=_MAX_ARMS)
    """The controllers' ``JointTrajectory`` topics, with ``controllers.interface: topic``."""
    head_trajectory: str = "/head_controller/joint_trajectory"
    gripper_trajectory: dict[str, str] = mapping_of({
        "left": "/gripper_left_controller/joint_trajectory",
        "right": "/gripper_right_controller/joint_trajectory",
    }, max_items=_MAX_ARMS)
    compliance_service: str = "/arm_compliance/set_enabled"
    """``std_srvs/SetBool``: true = gravity compensation with low stiffness."""
    compliance_payload: str = "/arm_compliance/payload_kg"
    """``std_msgs/Float64`` payload held in compliance, published before each service call."""
    rgb: str = "/head_front_camera/rgb/image_raw"
    depth: str = "/head_front_camera/depth_registered/image_raw"
    camera_info: str = "/head_front_camera/rgb/camera_info"
    scan: str = "/scan_raw"
    map: str = "/map"
    persons: str = "/sensor_network/persons"
    """Scene model: persons as ``PointCloud2`` (one point per keypoint)."""
    objects: str = "/sensor_network/objects"
    """Scene model: object poses as ``PoseArray``."""
    objects_meta: str = "/sensor_network/objects_meta"
    """Scene model: ``std_msgs/String`` JSON sidecar of ``objects`` (ids, classes, sizes)."""
    robot_estimate: str = "/sensor_network/robot_pose"
    """The sensor network's robot pose estimate (``PoseWithCovarianceStamped`` in ``map``)."""
    initial_pose: str = "/initialpose"
    """AMCL's re-seed input (``PoseWithCovarianceStamped``): the relay's output (``relay``)."""
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    robot_description: str = "/robot_description"
    """The URDF (``std_msgs/String``, latched), as ``robot_state_publisher`` serves it."""
    markers: str = "/sensor_network/markers"
    anticipated_goal: str = "/anticipate/anticipated_goal"
    touchscreen: str = "/touchscreen/input"
    """The baseline's touchscreen (the robot's tablet app): ``std_msgs/String`` JSON
    ``{"table": id, "side": +1|-1, ...}`` of the person's entry, or ``null`` while there is none;
    latched (transient local)."""


@dataclass
class FrameNames:
    """REP-105 frames."""

    map: str = "map"
    odom: str = "odom"
    base: str = "base_link"
    camera: str = "head_front_camera_rgb_optical_frame"


@dataclass
class QosConfig:
    """Quality of service of the subscriptions and publishers."""

    sensor_reliability: str = choice("best_effort", ("best_effort", "reliable"))
    """Subscriptions to joint states, odometry, scan, images: ``best_effort`` (matches both
    reliable and best-effort publishers) or ``reliable``."""
    depth: int = bounded(10, 1, 1000)
    """History depth of every queue."""
    map_transient_local: bool = True
    """``/map`` is latched by the map server (transient-local durability)."""
    map_pose_transient_local: bool = True
    """``map_pose`` is latched (AMCL publishes ``/amcl_pose`` transient local, and only after
    the robot moved); false for a localisation that publishes it volatile."""


@dataclass
class JointNames:
    """Joint names of the TIAGo++ and gripper positions."""

    arms: dict[str, list[str]] = mapping_of({
        arm: [f"arm_{arm}_{i}_joint" for i in range(1, 8)] for arm in ("left", "right")
    }, max_items=_MAX_ARMS, item=Rule(length=7, what="joint names"))
    """Per arm, its 7 joints from shoulder to wrist."""
    torso: list[str] = sequence(["torso_lift_joint"], min_items=1, max_items=4, what="joint names")
    """The torso lift's joints (the torso controller's)."""
    head: list[str] = sequence(["head_1_joint", "head_2_joint"], length=2, what="joint names (pan, tilt)")
    """Pan, tilt."""
    grippers: dict[str, list[str]] = mapping_of({
        arm: [f"gripper_{arm}_left_finger_joint", f"gripper_{arm}_right_finger_joint"]
        for arm in ("left", "right")
    }, max_items=_MAX_ARMS, item=Rule(min_items=1, max_items=4, what="finger joint names"))
    """Per arm, its gripper's finger joints."""
    gripper_open: float = bounded(0.044, 0.0, 0.2, unit="m")
    """Finger joint position when open, m."""
    gripper_closed: float = bounded(0.0, 0.0, 0.2, unit="m")
    """Finger joint position when fully closed (nothing held), m."""


@dataclass
class HeadGeometry:
    """Approximate head geometry for aiming ``look_at`` (the camera pose of a frame comes from
    TF, see :mod:`~anticipate.robot.ros2.robot_frames`)."""

    pan_origin: list[float] = vector([0.18, 0.0, 1.25], -5.0, 5.0, length=3, what=_XYZ, unit="m")
    """Pan/tilt axes intersection in ``base_link`` (torso at mid height), m."""
    tilt_sign: float = bounded(1.0, -1.0, 1.0)
    """+1 when a positive tilt joint angle looks up (TIAGo's ``head_2_joint``), -1 otherwise."""
    pan_limits: list[float] = vector([-1.24, 1.24], -2.0 * math.pi, 2.0 * math.pi, length=2, what=_RANGE,
                                     unit="rad")
    """Pan joint limits ``[min, max]``, rad."""
    tilt_limits: list[float] = vector([-0.98, 0.79], -2.0 * math.pi, 2.0 * math.pi, length=2, what=_RANGE,
                                      unit="rad")
    """Tilt joint limits ``[min, max]``, rad."""


@dataclass
class BehaviourConfig:
    """Timing and tolerances of the backend's own logic."""

    command_rate: float = bounded(20.0, 0.1, 1000.0, unit="Hz")
    """The base command is re-published (or zeroed) at this rate, Hz."""
    joint_tolerance: float = bounded(0.02, 1e-4, 1.0)
    """A joint trajectory is done when every joint is within this of its target, rad or m."""
    trajectory_time_tolerance: float = bounded(1.0, 0.0, 60.0, unit="s")
    """... at the latest this long after the trajectory's duration (the goal's
    ``goal_time_tolerance``), else it fails, s."""
    trajectory_sample_period: float = bounded(0.1, 0.001, 1.0, unit="s")
    """Jerk-limited arm motions are sent as points this far apart (positions + velocities), s."""
    default_joint_speed: float = bounded(0.6, 0.01, 10.0, unit="rad/s")
    """Joint speed that sets a trajectory's duration when none is given, rad/s."""
    gripper_tolerance: float = bounded(0.002, 1e-5, 0.05, unit="m")
    """A gripper is open or closed when every finger is within this of its target, m."""
    gripper_duration: float = bounded(1.0, 0.01, 60.0, unit="s")
    """Duration of an open or close trajectory, s."""
    grasp_min_opening: float = bounded(0.003, 0.0, 0.1, unit="m")
    """Fingers that stop above this position (per finger) are holding something, m."""
    grasp_stall_velocity: float = bounded(0.002, 0.0, 1.0, unit="m/s")
    """Fingers moving slower than this are stopped, m/s."""
    grasp_stall_time: float = bounded(0.15, 0.0, 10.0, unit="s")
    """Fingers are stalled (a close done, an object held) once they stayed stopped this long, s."""
    goal_update_threshold: float = bounded(0.05, 0.0, 10.0)
    """``update_goal`` re-sends the Nav2 goal only when it moved this much (m, or rad), m."""
    nav_min_progress: float = bounded(0.05, 0.0, 10.0, unit="m")
    """Navigation must get this much closer within ``nav.progress_timeout``, m."""
    state_timeout: float = bounded(5.0, 0.01, 600.0, unit="s")
    """``wait_for_state`` default timeout, s."""
    warn_throttle: float = bounded(2.0, 0.0, 3600.0, unit="s")
    """Repeated warnings of one kind are printed at most this often, s."""
    rgbd_sync_tolerance: float = bounded(0.02, 0.0, 1.0, unit="s")
    """Colour and depth images whose stamps differ by more than this are not one RGB-D frame, s."""
    tf_cache_time: float = bounded(10.0, 0.5, 600.0, unit="s")
    """How long the TF buffer keeps each frame's transforms (tf2's default), s."""
    odom_history: float = bounded(3.0, 0.1, 60.0, unit="s")
    """Odometry kept to dead-reckon from the last map pose, s."""
    use_odom_as_map: bool = False
    """No localisation running: take the odometry pose as the ``map`` pose (odom == map)."""
    virtual_cloud_stale: float = bounded(1.0, 0.01, 60.0, unit="s")
    """The virtual cloud goes empty when ``publish_virtual_obstacles`` was not called for this
    long, s (a stopped producer must not leave phantom obstacles, nor hide real ones)."""


@dataclass
class RelayConfig:
    """The relay of the sensor network's robot estimate to AMCL's ``initial_pose``
    (:mod:`~anticipate.robot.ros2.initial_pose_relay`, run by the sensor network node)."""

    enabled: bool = True
    """Run the relay (false: AMCL is never re-seeded from the sensor network)."""
    distance: float = bounded(0.5, 0.01, 100.0, unit="m")
    """Re-seed when the estimate and AMCL's pose of the same instant are farther apart, m."""
    yaw: float = bounded(0.5, 0.01, math.pi, unit="rad")
    """... or their headings differ by more than this, rad."""
    consecutive: int = bounded(3, 1, 100)
    """... for this many estimates in a row (one outlier of the estimate is not a lost AMCL)."""
    min_interval: float = bounded(5.0, 0.0, 3600.0, unit="s")
    """At most one re-seed per this many seconds (robot clock), s."""


@dataclass
class NavigationConfig:
    """How ``navigate_to`` reaches Nav2 (:mod:`~anticipate.robot.ros2.navigation`)."""

    interface: str = choice("action", ("action", "goal_pose"))
    """``action``: a ``nav2_msgs/NavigateToPose`` goal on :attr:`action` (feedback, result,
    cancel); ``goal_pose``: a ``PoseStamped`` on ``topics.goal_pose``, for stacks without the
    action (arrival judged from the map pose)."""
    action: str = "/navigate_to_pose"
    """The BT navigator's ``NavigateToPose`` action."""
    behavior_tree: str | None = None
    """The goal's ``behavior_tree`` (None: the navigator's default tree)."""
    server_timeout: float = bounded(5.0, 0.0, 600.0, unit="s")
    """A goal fails with ``nav_unavailable`` when no action server is there for this long, s
    (robot clock)."""
    no_progress_timeout: float = bounded(60.0, 0.0, 3600.0, unit="s")
    """An extra guard over the action: the distance remaining did not shrink by
    ``behaviour.nav_min_progress`` for this long -> ``no_progress`` and the goal is cancelled
    (0: none). Longer than Nav2's own recoveries, which come first, s."""


@dataclass
class ControllerConfig:
    """The ``ros2_control`` controllers: the joint trajectory controllers'
    ``control_msgs/FollowJointTrajectory`` actions and their tolerances, and the base
    controller's command timeout."""

    interface: str = choice("action", ("action", "topic"))
    """``action``: trajectories as ``FollowJointTrajectory`` goals (results with error codes,
    tolerances, cancel); ``topic``: ``JointTrajectory`` on ``topics.*_trajectory``, for stacks
    without the action (arrival judged from the joint states)."""
    arm: dict[str, str] = mapping_of({
        "left": "/arm_left_controller/follow_joint_trajectory",
        "right": "/arm_right_controller/follow_joint_trajectory",
    }, max_items=_MAX_ARMS)
    head: str = "/head_controller/follow_joint_trajectory"
    torso: str = "/torso_controller/follow_joint_trajectory"
    gripper: dict[str, str] = mapping_of({
        "left": "/gripper_left_controller/follow_joint_trajectory",
        "right": "/gripper_right_controller/follow_joint_trajectory",
    }, max_items=_MAX_ARMS)
    goal_tolerance: dict[str, float] = mapping_of({}, max_items=64, item=Rule(low=-1.0, high=10.0))
    """Per joint name, the goal's position tolerance, rad or m (``control_msgs/JointTolerance``:
    -1 erases the controller's default). Joints not listed: ``behaviour.joint_tolerance``
    (fingers: ``behaviour.gripper_tolerance``)."""
    path_tolerance: dict[str, float] = mapping_of({}, max_items=64, item=Rule(low=-1.0, high=10.0))
    """Per joint name, the position tolerance during execution, rad or m. Joints not listed: 0,
    the controller's own default."""
    server_timeout: float = bounded(5.0, 0.0, 600.0, unit="s")
    """A motion fails with ``controller_unavailable`` when a controller's action server is not
    there for this long, s (robot clock)."""
    cmd_vel_timeout: float = bounded(0.5, 0.01, 60.0, unit="s")
    """The base controller stops the base when no ``cmd_vel`` arrived for this long, s (robot
    clock; ros2_control's ``cmd_vel_timeout``). The robot side applies it (the sim bridge does)."""


@dataclass
class Ros2Config:
    """All ROS 2 wiring of one robot."""

    topics: TopicNames = field(default_factory=TopicNames)
    frames: FrameNames = field(default_factory=FrameNames)
    qos: QosConfig = field(default_factory=QosConfig)
    joints: JointNames = field(default_factory=JointNames)
    head: HeadGeometry = field(default_factory=HeadGeometry)
    behaviour: BehaviourConfig = field(default_factory=BehaviourConfig)
    relay: RelayConfig = field(default_factory=RelayConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    controllers: ControllerConfig = field(default_factory=ControllerConfig)
    laser_origin: list[float] = vector([0.202, 0.0, 0.099], -5.0, 5.0, length=3, what=_XYZ, unit="m")
    """Laser scanner position in ``base_link`` (TIAGo base laser), m."""


def apply_ros2_overrides(ros: Ros2Config, overrides: Any, source: str = "overrides") -> Ros2Config:
    """A new config with ``overrides`` (a nested mapping like the YAML file) applied and validated.

    Raises:
        ConfigError: ``"<source>: <dotted.key>: <problem>"``.
    """
    return from_mapping(Ros2Config, overrides, source=source, error=ConfigError, base=ros)


def load_ros2_config(path: str | Path | None = None, base: Ros2Config | None = None) -> Ros2Config:
    """TIAGo++ defaults, overridden by the YAML file at ``path`` (if given).

    Raises:
        ConfigError: The file is unreadable, too large or too deeply nested, not YAML, or has an
            unknown key or a bad value.
    """
    ros = base or Ros2Config()
    if path is None:
        return ros
    return apply_ros2_overrides(ros, load_yaml_mapping(path, error=ConfigError), str(path))
