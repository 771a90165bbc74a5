"""Pure conversions between numpy and ROS 2 messages: time, headers, poses, twists, odometry,
joint states, joint trajectories, and the goals of Nav2's ``NavigateToPose`` and ros2_control's
``FollowJointTrajectory`` actions.

No node, no DDS: every function takes or returns message objects, so the backend, the
simulator's bridge and the tests share one implementation. Parsers validate what they read and
raise :class:`MalformedMessage` (NaN, wrong lengths, wrong frame) instead of returning
half-filled results; callers drop such messages with a warning. The sensors' messages (clouds,
images, camera info, laser, occupancy grid) are in :mod:`~anticipate.robot.ros2.sensor_messages`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from geometry_msgs.msg import Point, Pose, PoseStamped, PoseWithCovarianceStamped, Quaternion, Twist, TwistStamped
from nav2_msgs.action import NavigateToPose
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

__all__ = [
    "MalformedMessage",
    "stamp_to_sec",
    "sec_to_stamp",
    "sec_to_duration",
    "make_header",
    "check_frame",
    "require_finite",
    "yaw_to_quaternion",
    "quaternion_to_yaw",
    "pose2d_to_pose",
    "pose_to_pose2d",
    "make_pose_stamped",
    "parse_pose_stamped",
    "make_pose_with_covariance",
    "parse_pose_with_covariance",
    "make_twist",
    "parse_twist",
    "make_odometry",
    "parse_odometry",
    "make_joint_state",
    "parse_joint_state",
    "make_joint_trajectory",
    "parse_joint_trajectory",
    "duration_to_sec",
    "make_navigate_to_pose_goal",
    "make_follow_joint_trajectory_goal",
    "parse_tolerances",
]


class MalformedMessage(ValueError):
    """A message that cannot be used: the text says which field and why."""


# ---- time and headers ---------------------------------------------------------------------
def stamp_to_sec(stamp: Time) -> float:
    """``builtin_interfaces/Time`` to float seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def sec_to_stamp(t: float) -> Time:
    """Float seconds (>= 0) to ``builtin_interfaces/Time``."""
    t = max(0.0, float(t)) if math.isfinite(t) else 0.0
    sec = int(math.floor(t))
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return Time(sec=sec, nanosec=nanosec)


def sec_to_duration(t: float) -> Duration:
    """Float seconds (>= 0) to ``builtin_interfaces/Duration``."""
    stamp = sec_to_stamp(t)
    return Duration(sec=stamp.sec, nanosec=stamp.nanosec)


def duration_to_sec(duration: Duration) -> float:
    """``builtin_interfaces/Duration`` to float seconds."""
    return float(duration.sec) + 1e-9 * float(duration.nanosec)


def make_header(frame_id: str, stamp: float) -> Header:
    return Header(frame_id=frame_id, stamp=sec_to_stamp(stamp))


def check_frame(header: Header, expected: str | Iterable[str], what: str) -> None:
    """Raises :class:`MalformedMessage` unless ``header.frame_id`` is one of ``expected``.

    A leading slash (ROS 1 habit) is ignored.
    """
    allowed = {expected} if isinstance(expected, str) else set(expected)
    frame = header.frame_id.lstrip("/")
    if frame not in {a.lstrip("/") for a in allowed}:
        raise MalformedMessage(f"{what}: frame_id {header.frame_id!r}, expected "
                               f"{' or '.join(sorted(allowed))!s}")


def require_finite(values: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
    """``values`` as a float array; raises :class:`MalformedMessage` naming ``what`` on a NaN or an
    infinity."""
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise MalformedMessage(f"{what}: not finite")
    return arr


# ---- poses ----------------------------------------------------------------------------------
def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_to_yaw(q: Quaternion, what: str = "orientation") -> float:
    """Yaw of a quaternion; raises on NaN or a quaternion far from unit length."""
    x, y, z, w = require_finite([q.x, q.y, q.z, q.w], what)
    norm = math.hypot(x, y, z, w)  # no overflow for components beyond 1e154
    if not 0.9 < norm < 1.1:
        raise MalformedMessage(f"{what}: quaternion norm {norm:.3f} is not 1")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def pose2d_to_pose(pose2d: Sequence[float] | np.ndarray, z: float = 0.0) -> Pose:
    x, y, theta = (float(v) for v in pose2d[:3])
    return Pose(position=Point(x=x, y=y, z=float(z)), orientation=yaw_to_quaternion(theta))


def pose_to_pose2d(pose: Pose, what: str = "pose") -> np.ndarray:
    """``(x, y, theta)`` of a Pose; raises on NaN or a bad quaternion."""
    x, y = require_finite([pose.position.x, pose.position.y], f"{what}.position")
    return np.array([x, y, quaternion_to_yaw(pose.orientation, f"{what}.orientation")])


def make_pose_stamped(pose2d: Sequence[float] | np.ndarray, frame_id: str, stamp: float) -> PoseStamped:
    return PoseStamped(header=make_header(frame_id, stamp), pose=pose2d_to_pose(pose2d))


def parse_pose_stamped(msg: PoseStamped, frame_id: str | None = None) -> tuple[np.ndarray, float]:
    """``(pose2d, stamp)``; checks the frame when ``frame_id`` is given."""
    if frame_id is not None:
        check_frame(msg.header, frame_id, "PoseStamped")
    return pose_to_pose2d(msg.pose), stamp_to_sec(msg.header.stamp)


_COV_INDEX = (0, 1, 5)  # x, y, yaw rows/cols of the 6x6 ROS covariance


def make_pose_with_covariance(pose2d: Sequence[float] | np.ndarray, cov3: np.ndarray | None, frame_id: str,
                              stamp: float) -> PoseWithCovarianceStamped:
    """A ``PoseWithCovarianceStamped`` whose x/y/yaw block is ``cov3`` ``(3, 3)``."""
    msg = PoseWithCovarianceStamped(header=make_header(frame_id, stamp))
    msg.pose.pose = pose2d_to_pose(pose2d)
    cov6 = np.zeros((6, 6))
    if cov3 is not None:
        cov3 = np.asarray(cov3, dtype=float)
        if cov3.shape == (3, 3) and np.all(np.isfinite(cov3)):
            cov6[np.ix_(_COV_INDEX, _COV_INDEX)] = cov3
    msg.pose.covariance = cov6.ravel().tolist()
    return msg


def parse_pose_with_covariance(msg: PoseWithCovarianceStamped, frame_id: str | None = None
                               ) -> tuple[np.ndarray, np.ndarray, float]:
    """``(pose2d, cov3, stamp)``."""
    if frame_id is not None:
        check_frame(msg.header, frame_id, "PoseWithCovarianceStamped")
    pose = pose_to_pose2d(msg.pose.pose)
    cov = np.asarray(msg.pose.covariance, dtype=float)
    if cov.size != 36:
        raise MalformedMessage(f"PoseWithCovarianceStamped: covariance has {cov.size} values, not 36")
    cov3 = cov.reshape(6, 6)[np.ix_(_COV_INDEX, _COV_INDEX)].copy()
    if not np.all(np.isfinite(cov3)):
        cov3 = np.zeros((3, 3))
    return pose, cov3, stamp_to_sec(msg.header.stamp)


# ---- velocities and odometry ------------------------------------------------------------
def make_twist(velocity: Sequence[float] | np.ndarray, stamped: bool, frame_id: str = "base_link",
               stamp: float = 0.0) -> Twist | TwistStamped:
    """``(v_x, v_y, omega)`` as a ``Twist`` or ``TwistStamped``."""
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.angular.z = (float(v) for v in velocity[:3])
    if not stamped:
        return twist
    return TwistStamped(header=make_header(frame_id, stamp), twist=twist)


def parse_twist(msg: Twist | TwistStamped) -> np.ndarray:
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return require_finite([twist.linear.x, twist.linear.y, twist.angular.z], "twist")


def make_odometry(pose2d: Sequence[float] | np.ndarray, velocity: Sequence[float] | np.ndarray,
                  stamp: float, frame_id: str = "odom", child_frame_id: str = "base_link") -> Odometry:
    msg = Odometry(header=make_header(frame_id, stamp), child_frame_id=child_frame_id)
    msg.pose.pose = pose2d_to_pose(pose2d)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z = (
        float(v) for v in velocity[:3])
    return msg


def parse_odometry(msg: Odometry, frame_id: str | None = None, child_frame_id: str | None = None
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """``(pose2d in odom, velocity in base_link, stamp)``."""
    if frame_id is not None:
        check_frame(msg.header, frame_id, "Odometry")
    if child_frame_id is not None and msg.child_frame_id.lstrip("/") != child_frame_id.lstrip("/"):
        raise MalformedMessage(f"Odometry: child_frame_id {msg.child_frame_id!r}, "
                               f"expected {child_frame_id}")
    pose = pose_to_pose2d(msg.pose.pose, "odometry pose")
    t = msg.twist.twist
    vel = require_finite([t.linear.x, t.linear.y, t.angular.z], "odometry twist")
    return pose, vel, stamp_to_sec(msg.header.stamp)


# ---- joints ---------------------------------------------------------------------------------
def make_joint_state(positions: Mapping[str, float], stamp: float,
                     velocities: Mapping[str, float] | None = None) -> JointState:
    names = list(positions)
    msg = JointState(header=make_header("", stamp), name=names,
                     position=[float(positions[n]) for n in names])
    if velocities is not None:
        msg.velocity = [float(velocities.get(n, 0.0)) for n in names]
    return msg


def parse_joint_state(msg: JointState) -> tuple[dict[str, float], dict[str, float], float]:
    """``(positions, velocities, stamp)`` by joint name.

    ``velocity`` may be empty (unknown); otherwise position and velocity must have one value per
    name. Non-finite positions are rejected.
    """
    n = len(msg.name)
    if len(msg.position) != n:
        raise MalformedMessage(f"JointState: {n} names but {len(msg.position)} positions")
    if len(msg.velocity) not in (0, n):
        raise MalformedMessage(f"JointState: {n} names but {len(msg.velocity)} velocities")
    pos = require_finite(msg.position, "JointState.position")
    positions = dict(zip(msg.name, pos.tolist(), strict=True))
    velocities: dict[str, float] = {}
    if len(msg.velocity):
        vel = np.asarray(msg.velocity, dtype=float)
        velocities = {name: float(v) for name, v in zip(msg.name, vel, strict=True) if math.isfinite(v)}
    return positions, velocities, stamp_to_sec(msg.header.stamp)


def make_joint_trajectory(joint_names: Sequence[str], waypoints: Sequence[Sequence[float]],
                          times: Sequence[float], stamp: float = 0.0,
                          velocities: Sequence[Sequence[float]] | None = None) -> JointTrajectory:
    """A ``JointTrajectory``; ``times[i]`` is the time from start of ``waypoints[i]``.

    A zero header stamp means "start now" to ``joint_trajectory_controller``. With
    ``velocities`` (one row per waypoint) the controller interpolates with cubic splines through
    them; without, it uses its default interpolation.
    """
    if len(waypoints) != len(times) or not waypoints:
        raise ValueError("make_joint_trajectory: one time per waypoint and at least one waypoint")
    if velocities is not None and len(velocities) != len(waypoints):
        raise ValueError("make_joint_trajectory: one velocity row per waypoint")
    msg = JointTrajectory(header=make_header("", stamp), joint_names=list(joint_names))
    for i, (q, t) in enumerate(zip(waypoints, times, strict=True)):
        q = [float(v) for v in q]
        if len(q) != len(joint_names):
            raise ValueError(f"make_joint_trajectory: {len(q)} values for {len(joint_names)} joints")
        point = JointTrajectoryPoint(positions=q, time_from_start=sec_to_duration(t))
        if velocities is not None:
            point.velocities = [float(v) for v in velocities[i]]
        msg.points.append(point)
    return msg


def parse_joint_trajectory(msg: JointTrajectory) -> tuple[list[str], np.ndarray, np.ndarray]:
    """``(joint_names, positions (P, J), times (P,))``."""
    names = list(msg.joint_names)
    if not msg.points:
        raise MalformedMessage("JointTrajectory: no points")
    rows, times = [], []
    for i, p in enumerate(msg.points):
        if len(p.positions) != len(names):
            raise MalformedMessage(f"JointTrajectory: point {i} has {len(p.positions)} positions "
                                   f"for {len(names)} joints")
        rows.append(require_finite(p.positions, f"JointTrajectory point {i}"))
        times.append(duration_to_sec(p.time_from_start))
    return names, np.array(rows), np.array(times)


# ---- action goals -----------------------------------------------------------------------
def make_navigate_to_pose_goal(pose2d: Sequence[float] | np.ndarray, frame_id: str, stamp: float,
                               behavior_tree: str | None = None) -> NavigateToPose.Goal:
    """A ``nav2_msgs/NavigateToPose`` goal to ``(x, y, theta)`` in ``frame_id`` (``behavior_tree``
    None: the navigator's default tree)."""
    return NavigateToPose.Goal(pose=make_pose_stamped(pose2d, frame_id, stamp),
                               behavior_tree=behavior_tree or "")


def make_follow_joint_trajectory_goal(trajectory: JointTrajectory, goal_tolerance: Mapping[str, float],
                                      path_tolerance: Mapping[str, float],
                                      goal_time_tolerance: float) -> FollowJointTrajectory.Goal:
    """A ``control_msgs/FollowJointTrajectory`` goal: ``trajectory`` with a position tolerance per
    joint at the goal and along the path (``JointTolerance`` semantics: 0 is the controller's
    default, -1 erases it) and the time the goal may be reached after the trajectory's end, s."""
    return FollowJointTrajectory.Goal(
        trajectory=trajectory,
        goal_tolerance=[JointTolerance(name=n, position=float(v)) for n, v in goal_tolerance.items()],
        path_tolerance=[JointTolerance(name=n, position=float(v)) for n, v in path_tolerance.items()],
        goal_time_tolerance=sec_to_duration(goal_time_tolerance))


def parse_tolerances(tolerances: Sequence[JointTolerance]) -> dict[str, float]:
    """The position tolerance of each named joint of a ``JointTolerance[]`` (NaN entries dropped)."""
    return {t.name: float(t.position) for t in tolerances if math.isfinite(t.position)}
