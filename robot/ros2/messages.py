"""Pure conversions between numpy / the project's dataclasses and ROS 2 messages.

No node, no DDS: every function takes or returns message objects, so a bridge, the backend and
the tests share one implementation. Parsers validate what they read and raise
:class:`MalformedMessage` (NaN, wrong lengths, wrong frame, unknown encoding) instead of returning
half-filled results; callers drop such messages with a warning.
"""

from __future__ import annotations

import array
import math
from typing import Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (Point, Pose, PoseStamped, PoseWithCovarianceStamped, Quaternion,
                               Twist, TwistStamped)
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from sensor_msgs.msg import LaserScan as LaserScanMsg
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from anticipate.robot.interface import CameraIntrinsics, LaserScan
from anticipate.scene import StaticMap

__all__ = [
    "MalformedMessage",
    "stamp_to_sec",
    "sec_to_stamp",
    "sec_to_duration",
    "make_header",
    "check_frame",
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
    "POINTFIELD_DTYPES",
    "pack_cloud",
    "unpack_cloud",
    "xyz_to_cloud",
    "cloud_to_xyz",
    "numpy_to_image",
    "image_to_numpy",
    "intrinsics_to_camera_info",
    "camera_info_to_intrinsics",
    "laser_scan_to_msg",
    "msg_to_laser_scan",
    "static_map_to_grid",
    "grid_to_static_map",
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


def _finite(values: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise MalformedMessage(f"{what}: not finite")
    return arr


# ---- poses ----------------------------------------------------------------------------------
def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_to_yaw(q: Quaternion, what: str = "orientation") -> float:
    """Yaw of a quaternion; raises on NaN or a quaternion far from unit length."""
    x, y, z, w = _finite([q.x, q.y, q.z, q.w], what)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not 0.9 < norm < 1.1:
        raise MalformedMessage(f"{what}: quaternion norm {norm:.3f} is not 1")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def pose2d_to_pose(pose2d: Sequence[float], z: float = 0.0) -> Pose:
    x, y, theta = (float(v) for v in pose2d[:3])
    return Pose(position=Point(x=x, y=y, z=float(z)), orientation=yaw_to_quaternion(theta))


def pose_to_pose2d(pose: Pose, what: str = "pose") -> np.ndarray:
    """``(x, y, theta)`` of a Pose; raises on NaN or a bad quaternion."""
    x, y = _finite([pose.position.x, pose.position.y], f"{what}.position")
    return np.array([x, y, quaternion_to_yaw(pose.orientation, f"{what}.orientation")])


def make_pose_stamped(pose2d: Sequence[float], frame_id: str, stamp: float) -> PoseStamped:
    return PoseStamped(header=make_header(frame_id, stamp), pose=pose2d_to_pose(pose2d))


def parse_pose_stamped(msg: PoseStamped, frame_id: str | None = None) -> tuple[np.ndarray, float]:
    """``(pose2d, stamp)``; checks the frame when ``frame_id`` is given."""
    if frame_id is not None:
        check_frame(msg.header, frame_id, "PoseStamped")
    return pose_to_pose2d(msg.pose), stamp_to_sec(msg.header.stamp)


_COV_INDEX = (0, 1, 5)  # x, y, yaw rows/cols of the 6x6 ROS covariance


def make_pose_with_covariance(pose2d: Sequence[float], cov3: np.ndarray | None, frame_id: str,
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
def make_twist(velocity: Sequence[float], stamped: bool, frame_id: str = "base_link",
               stamp: float = 0.0) -> Twist | TwistStamped:
    """``(v_x, v_y, omega)`` as a ``Twist`` or ``TwistStamped``."""
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.angular.z = (float(v) for v in velocity[:3])
    if not stamped:
        return twist
    return TwistStamped(header=make_header(frame_id, stamp), twist=twist)


def parse_twist(msg: Twist | TwistStamped) -> np.ndarray:
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return _finite([twist.linear.x, twist.linear.y, twist.angular.z], "twist")


def make_odometry(pose2d: Sequence[float], velocity: Sequence[float], stamp: float,
                  frame_id: str = "odom", child_frame_id: str = "base_link") -> Odometry:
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
    vel = _finite([t.linear.x, t.linear.y, t.angular.z], "odometry twist")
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
    pos = _finite(msg.position, "JointState.position")
    positions = dict(zip(msg.name, pos.tolist()))
    velocities: dict[str, float] = {}
    if len(msg.velocity):
        vel = np.asarray(msg.velocity, dtype=float)
        velocities = {name: float(v) for name, v in zip(msg.name, vel) if math.isfinite(v)}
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
    for i, (q, t) in enumerate(zip(waypoints, times)):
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
        rows.append(_finite(p.positions, f"JointTrajectory point {i}"))
        times.append(p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec)
    return names, np.array(rows), np.array(times)


# ---- point clouds ---------------------------------------------------------------------------
POINTFIELD_DTYPES: dict[int, np.dtype] = {
    PointField.INT8: np.dtype(np.int8), PointField.UINT8: np.dtype(np.uint8),
    PointField.INT16: np.dtype(np.int16), PointField.UINT16: np.dtype(np.uint16),
    PointField.INT32: np.dtype(np.int32), PointField.UINT32: np.dtype(np.uint32),
    PointField.FLOAT32: np.dtype(np.float32), PointField.FLOAT64: np.dtype(np.float64),
}
_DTYPE_TO_POINTFIELD = {v: k for k, v in POINTFIELD_DTYPES.items()}


def pack_cloud(points: np.ndarray, frame_id: str, stamp: float) -> PointCloud2:
    """An unorganised ``PointCloud2`` (height 1) from a structured array (one field per name).

    Field order and offsets follow the array's dtype; little-endian, dense.
    """
    dtype = points.dtype
    if dtype.names is None:
        raise ValueError("pack_cloud: expected a structured array")
    fields = []
    for name in dtype.names:
        base, offset = dtype.fields[name][0], dtype.fields[name][1]
        datatype = _DTYPE_TO_POINTFIELD.get(np.dtype(base.type))
        if datatype is None:
            raise ValueError(f"pack_cloud: field {name} has unsupported type {base}")
        fields.append(PointField(name=name, offset=offset, datatype=datatype, count=1))
    little = points.astype(dtype.newbyteorder("<"), copy=False)
    msg = PointCloud2(header=make_header(frame_id, stamp), height=1, width=len(points),
                      fields=fields, is_bigendian=False, point_step=dtype.itemsize,
                      row_step=dtype.itemsize * len(points), is_dense=True)
    msg.data = np.ascontiguousarray(little).tobytes()
    return msg


def unpack_cloud(msg: PointCloud2, required: Sequence[str] = ()) -> np.ndarray:
    """A structured array of the cloud's points (all fields; ``count`` > 1 fields as subarrays).

    Raises:
        MalformedMessage: Inconsistent sizes, a missing required field, an unknown datatype.
    """
    n = int(msg.width) * int(msg.height)
    names, formats, offsets = [], [], []
    for f in msg.fields:
        base = POINTFIELD_DTYPES.get(f.datatype)
        if base is None:
            raise MalformedMessage(f"PointCloud2: field {f.name} has unknown datatype {f.datatype}")
        base = base.newbyteorder(">" if msg.is_bigendian else "<")
        names.append(f.name)
        formats.append((base, (f.count,)) if f.count > 1 else base)
        offsets.append(f.offset)
    missing = [r for r in required if r not in names]
    if missing:
        raise MalformedMessage(f"PointCloud2: missing field(s) {', '.join(missing)}")
    if n == 0:
        return np.zeros(0, dtype=np.dtype({"names": names, "formats": formats, "offsets": offsets,
                                           "itemsize": max(int(msg.point_step), 1)}))
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                          "itemsize": int(msg.point_step)})
    except ValueError as exc:
        raise MalformedMessage(f"PointCloud2: fields do not fit point_step: {exc}") from None
    if msg.row_step < msg.width * msg.point_step or len(msg.data) < msg.row_step * msg.height:
        raise MalformedMessage(f"PointCloud2: {len(msg.data)} bytes for {msg.height} rows of "
                               f"{msg.row_step} bytes")
    buf = np.frombuffer(msg.data, dtype=np.uint8)[: msg.row_step * msg.height]
    rows = buf.reshape(msg.height, msg.row_step)[:, : msg.width * msg.point_step]
    return np.ascontiguousarray(rows).view(dtype).reshape(-1)


_XYZ_DTYPE = np.dtype([("x", np.float32), ("y", np.float32), ("z", np.float32)])


def xyz_to_cloud(points: np.ndarray, frame_id: str, stamp: float) -> PointCloud2:
    """``(N, 3)`` points as a ``PointCloud2`` with float32 x, y, z; non-finite rows are dropped."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    arr = np.zeros(len(pts), dtype=_XYZ_DTYPE)
    arr["x"], arr["y"], arr["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    return pack_cloud(arr, frame_id, stamp)


def cloud_to_xyz(msg: PointCloud2) -> np.ndarray:
    """``(N, 3)`` float64 of the finite points of a cloud with x, y, z fields."""
    arr = unpack_cloud(msg, ("x", "y", "z"))
    pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(float) if len(arr) \
        else np.zeros((0, 3))
    return pts[np.all(np.isfinite(pts), axis=1)]


# ---- images ---------------------------------------------------------------------------------
_ENCODINGS = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1), "8UC3": (np.uint8, 3),
    "32FC1": (np.float32, 1), "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1),
    "32SC1": (np.int32, 1),
}


def numpy_to_image(array: np.ndarray, encoding: str, frame_id: str, stamp: float) -> Image:
    """An ``Image`` from ``(H, W)`` or ``(H, W, C)`` data in ``encoding``."""
    if encoding not in _ENCODINGS:
        raise ValueError(f"numpy_to_image: unsupported encoding {encoding!r}")
    dtype, channels = _ENCODINGS[encoding]
    arr = np.ascontiguousarray(np.asarray(array, dtype=np.dtype(dtype).newbyteorder("<")))
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.shape[2] != channels:
        raise ValueError(f"numpy_to_image: {arr.shape[2]} channels for {encoding}")
    h, w = arr.shape[:2]
    msg = Image(header=make_header(frame_id, stamp), height=h, width=w, encoding=encoding,
                is_bigendian=False, step=w * channels * arr.itemsize)
    msg.data = arr.tobytes()
    return msg


def image_to_numpy(msg: Image) -> np.ndarray:
    """``(H, W, C)`` (or ``(H, W)`` for one channel) array of an ``Image``; RGB order kept as
    encoded (convert ``bgr8`` yourself or use :func:`image_to_rgb`)."""
    if msg.encoding not in _ENCODINGS:
        raise MalformedMessage(f"Image: unsupported encoding {msg.encoding!r}")
    dtype, channels = _ENCODINGS[msg.encoding]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row = msg.width * channels * dt.itemsize
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise MalformedMessage(f"Image: {len(msg.data)} bytes for {msg.height}x{msg.width} "
                               f"{msg.encoding} with step {msg.step}")
    buf = np.frombuffer(msg.data, dtype=np.uint8)[: msg.step * msg.height]
    rows = np.ascontiguousarray(buf.reshape(msg.height, msg.step)[:, :row])
    arr = rows.view(dt).reshape(msg.height, msg.width, channels).astype(dtype)
    return arr[:, :, 0] if channels == 1 else arr


def image_to_rgb(msg: Image) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB of a colour or mono image."""
    arr = image_to_numpy(msg)
    enc = msg.encoding
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2).astype(np.uint8)
    if enc.startswith("bgr"):
        arr = arr[:, :, 2::-1]
    return np.ascontiguousarray(arr[:, :, :3]).astype(np.uint8)


def image_to_depth(msg: Image) -> np.ndarray:
    """``(H, W)`` float32 metres of a ``32FC1`` (m) or ``16UC1`` (mm) depth image; 0 invalid."""
    arr = image_to_numpy(msg)
    if arr.ndim != 2:
        raise MalformedMessage(f"Image: depth with encoding {msg.encoding!r} has several channels")
    if msg.encoding in ("16UC1", "mono16"):
        return arr.astype(np.float32) / 1000.0
    depth = arr.astype(np.float32)
    depth[~np.isfinite(depth)] = 0.0
    return depth


__all__ += ["image_to_rgb", "image_to_depth"]


def intrinsics_to_camera_info(intr: CameraIntrinsics, frame_id: str, stamp: float) -> CameraInfo:
    msg = CameraInfo(header=make_header(frame_id, stamp), width=intr.width, height=intr.height,
                     distortion_model="plumb_bob")
    msg.k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    msg.p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.d = [0.0] * 5
    return msg


def camera_info_to_intrinsics(msg: CameraInfo) -> CameraIntrinsics:
    k = _finite(msg.k, "CameraInfo.k")
    if k[0] <= 0 or k[4] <= 0 or msg.width <= 0 or msg.height <= 0:
        raise MalformedMessage("CameraInfo: zero focal length or image size")
    return CameraIntrinsics(int(msg.width), int(msg.height), float(k[0]), float(k[4]),
                            float(k[2]), float(k[5]))


# ---- laser ----------------------------------------------------------------------------------
def laser_scan_to_msg(scan: LaserScan, frame_id: str = "base_laser_link") -> LaserScanMsg:
    n = len(scan.ranges)
    msg = LaserScanMsg(header=make_header(frame_id, scan.stamp), angle_min=float(scan.angle_min),
                       angle_increment=float(scan.angle_increment),
                       angle_max=float(scan.angle_min + scan.angle_increment * max(n - 1, 0)),
                       range_min=float(scan.range_min), range_max=float(scan.range_max))
    msg.ranges = np.asarray(scan.ranges, dtype=np.float32).tolist()
    return msg


def msg_to_laser_scan(msg: LaserScanMsg, origin: tuple[float, float, float]) -> LaserScan:
    """A :class:`LaserScan` whose scanner sits at ``origin`` in ``base_link`` (no tf here)."""
    _finite([msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max], "LaserScan")
    if msg.angle_increment == 0.0 or len(msg.ranges) == 0:
        raise MalformedMessage("LaserScan: zero angle increment or no ranges")
    ranges = np.asarray(msg.ranges, dtype=float)
    ranges[np.isnan(ranges)] = np.inf
    return LaserScan(ranges=ranges, angle_min=float(msg.angle_min),
                     angle_increment=float(msg.angle_increment), range_min=float(msg.range_min),
                     range_max=float(msg.range_max), stamp=stamp_to_sec(msg.header.stamp),
                     origin=tuple(float(v) for v in origin))


# ---- occupancy grid -------------------------------------------------------------------------
def static_map_to_grid(static_map: StaticMap, frame_id: str, stamp: float) -> OccupancyGrid:
    h, w = static_map.occupancy.shape
    info = MapMetaData(resolution=float(static_map.resolution), width=w, height=h)
    info.origin = pose2d_to_pose((static_map.origin[0], static_map.origin[1], 0.0))
    msg = OccupancyGrid(header=make_header(frame_id, stamp), info=info)
    msg.data = array.array("b", np.where(static_map.occupancy, 100, 0).astype(np.int8).tobytes())
    return msg


def grid_to_static_map(msg: OccupancyGrid, occupied_threshold: int = 65,
                       unknown_is_occupied: bool = False) -> StaticMap:
    """A :class:`StaticMap` (rotated grid origins are not supported and raise)."""
    info = msg.info
    h, w = int(info.height), int(info.width)
    if len(msg.data) != h * w or h == 0 or w == 0:
        raise MalformedMessage(f"OccupancyGrid: {len(msg.data)} cells for {h}x{w}")
    if not (math.isfinite(info.resolution) and info.resolution > 0):
        raise MalformedMessage("OccupancyGrid: resolution must be positive")
    origin = pose_to_pose2d(info.origin, "OccupancyGrid.origin")
    if abs(origin[2]) > 1e-6:
        raise MalformedMessage("OccupancyGrid: rotated map origins are not supported")
    cells = np.asarray(msg.data, dtype=np.int16).reshape(h, w)
    occ = cells >= occupied_threshold
    if unknown_is_occupied:
        occ |= cells < 0
    return StaticMap(occupancy=occ, resolution=float(info.resolution),
                     origin=(float(origin[0]), float(origin[1])))
