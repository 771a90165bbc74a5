"""Pure conversions between numpy / the project's dataclasses and the sensors' ROS 2 messages:
point clouds, images, camera info, laser scans and occupancy grids.

No node, no DDS (as :mod:`~anticipate.robot.ros2.messages`, whose :class:`MalformedMessage` the
parsers raise on inconsistent sizes, unknown encodings or datatypes, NaN).
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence

import numpy as np
from nav_msgs.msg import MapMetaData, OccupancyGrid
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from sensor_msgs.msg import LaserScan as LaserScanMsg

from anticipate.robot.interface import CameraIntrinsics, LaserScan
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    make_header,
    pose2d_to_pose,
    pose_to_pose2d,
    require_finite,
    stamp_to_sec,
)
from anticipate.scene import StaticMap

__all__ = [
    "POINTFIELD_DTYPES",
    "pack_cloud",
    "unpack_cloud",
    "xyz_to_cloud",
    "cloud_to_xyz",
    "numpy_to_image",
    "image_to_numpy",
    "image_to_rgb",
    "image_to_depth",
    "depth_to_image",
    "intrinsics_to_camera_info",
    "camera_info_to_intrinsics",
    "laser_scan_to_msg",
    "msg_to_laser_scan",
    "static_map_to_grid",
    "grid_to_static_map",
]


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
    layout = dtype.fields
    if dtype.names is None or layout is None:
        raise ValueError("pack_cloud: expected a structured array")
    fields = []
    for name in dtype.names:
        base, offset = layout[name][0], layout[name][1]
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

    Args:
        msg: The cloud.
        required: Fields the caller reads, each one value per point (``count`` 0 or 1).

    Raises:
        MalformedMessage: Inconsistent sizes, a field twice or beyond ``point_step``, a missing
            or several-valued required field, an unknown datatype.
    """
    names, formats, offsets, counts = [], [], [], {}
    for f in msg.fields:
        base = POINTFIELD_DTYPES.get(f.datatype)
        if base is None:
            raise MalformedMessage(f"PointCloud2: field {f.name!r} has unknown datatype {f.datatype}")
        if f.name in counts:
            raise MalformedMessage(f"PointCloud2: field {f.name!r} twice")
        base = base.newbyteorder(">" if msg.is_bigendian else "<")
        names.append(f.name)
        formats.append((base, (f.count,)) if f.count > 1 else base)
        offsets.append(f.offset)
        counts[f.name] = f.count
    missing = [r for r in required if r not in counts]
    if missing:
        raise MalformedMessage(f"PointCloud2: missing field(s) {', '.join(missing)}")
    several = [r for r in required if counts[r] > 1]
    if several:
        raise MalformedMessage(f"PointCloud2: field(s) {', '.join(several)} with several values per point")
    width, height, point_step, row_step = int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step)
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    except (ValueError, TypeError) as exc:
        raise MalformedMessage(f"PointCloud2: fields do not fit point_step {point_step}: {exc}") from None
    if width * height == 0:
        return np.zeros(0, dtype=dtype)
    if point_step == 0:
        raise MalformedMessage(f"PointCloud2: {width}x{height} points of point_step 0")
    if row_step < width * point_step or len(msg.data) < row_step * height:
        raise MalformedMessage(f"PointCloud2: {len(msg.data)} bytes for {height} rows of "
                               f"{row_step} bytes")
    buf = np.frombuffer(msg.data, dtype=np.uint8)[: row_step * height]
    rows = buf.reshape(height, row_step)[:, : width * point_step]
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


def depth_to_image(depth: np.ndarray, frame_id: str, stamp: float) -> Image:
    """A ``32FC1`` depth ``Image`` (metres) of ``(H, W)`` depths, NaN where invalid (REP-118):
    non-finite, zero and negative depths all become NaN."""
    d = np.array(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        d[~(np.isfinite(d) & (d > 0.0))] = np.nan
    return numpy_to_image(d, "32FC1", frame_id, stamp)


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
    """``(H, W, 3)`` uint8 RGB of an 8-bit colour or mono image.

    Raises:
        MalformedMessage: As :func:`image_to_numpy`, or an encoding of more than 8 bits (a depth
            or 16-bit image is no colour image).
    """
    if msg.encoding in _ENCODINGS and _ENCODINGS[msg.encoding][0] is not np.uint8:
        raise MalformedMessage(f"Image: {msg.encoding!r} is not an 8-bit colour or mono encoding")
    arr = image_to_numpy(msg)
    enc = msg.encoding
    if arr.ndim == 2:
        return np.repeat(arr[:, :, None], 3, axis=2).astype(np.uint8)
    if enc.startswith("bgr"):
        arr = arr[:, :, 2::-1]
    return np.ascontiguousarray(arr[:, :, :3]).astype(np.uint8)


def image_to_depth(msg: Image) -> np.ndarray:
    """``(H, W)`` float32 metres of a ``32FC1`` (m) or ``16UC1`` (mm) depth image, NaN where
    invalid (REP-118): NaN and the infinities of ``32FC1`` (no return, too near, too far), and
    the 0 (or negative) that ``16UC1`` and some ``32FC1`` drivers write instead."""
    arr = image_to_numpy(msg)
    if arr.ndim != 2:
        raise MalformedMessage(f"Image: depth with encoding {msg.encoding!r} has several channels")
    depth = arr.astype(np.float32)
    if msg.encoding in ("16UC1", "mono16"):
        depth /= 1000.0
    with np.errstate(invalid="ignore"):
        depth[~(np.isfinite(depth) & (depth > 0.0))] = np.nan
    return depth



def intrinsics_to_camera_info(intr: CameraIntrinsics, frame_id: str, stamp: float) -> CameraInfo:
    msg = CameraInfo(header=make_header(frame_id, stamp), width=intr.width, height=intr.height,
                     distortion_model="plumb_bob")
    msg.k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    msg.p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.d = [0.0] * 5
    return msg


def camera_info_to_intrinsics(msg: CameraInfo) -> CameraIntrinsics:
    k = require_finite(msg.k, "CameraInfo.k")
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
    require_finite([msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max], "LaserScan")
    if msg.angle_increment == 0.0 or len(msg.ranges) == 0:
        raise MalformedMessage("LaserScan: zero angle increment or no ranges")
    ranges = np.asarray(msg.ranges, dtype=float)
    ranges[np.isnan(ranges)] = np.inf
    return LaserScan(ranges=ranges, angle_min=float(msg.angle_min),
                     angle_increment=float(msg.angle_increment), range_min=float(msg.range_min),
                     range_max=float(msg.range_max), stamp=stamp_to_sec(msg.header.stamp),
                     origin=(float(origin[0]), float(origin[1]), float(origin[2])))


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
