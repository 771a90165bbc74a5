"""Decoded ROS 2 messages as the viewer draws them: flat 2-D shapes in ``map``, compact grids and clouds.

Every function takes a message decoded by ``mcap_ros2`` (attribute access, as the rclpy classes)
and the pose of its frame in ``map`` (a ``(4, 4)`` matrix, :mod:`anticipate.se3`), and returns
plain JSON values the page's script draws without further maths:

- :func:`marker_shapes`: one ``visualization_msgs/Marker`` as shapes ``{"k": kind, "c": [r, g, b,
  a], "p": [x0, y0, x1, y1, ...], "w": width or size, "s": text}`` with ``k`` one of ``poly``
  (filled: a ``CUBE``'s footprint, ``TRIANGLE_LIST``'s triangles), ``line`` (``LINE_STRIP``),
  ``segs`` (``LINE_LIST``), ``dots`` (``POINTS``, ``SPHERE_LIST``, ``CUBE_LIST``; as ``"b"``,
  :func:`points_b64`, one per cell of the dots' size, instead of ``"p"``), ``circle``
  (``SPHERE``, ``CYLINDER``: centre and radius ``w``), ``arrow`` (tail, head) and ``text`` (also
  a ``CUBE``'s ``text``, its label);
- :func:`grid_image`: an ``nav_msgs/OccupancyGrid`` as ``{"w", "h", "res", "pose": [x, y, yaw]
  of cell (0, 0)'s corner in map, "b64": row-major uint8 (0-100, 255 unknown)}``, every
  ``stride``-th cell kept (the most costly of each block) so that a grid stays small;
- :func:`points_b64`: ``(N, 2)`` points as base64 of little-endian int16 centimetres, the cells
  of ``cell`` metres deduplicated.

Coordinates are rounded to the millimetre.
"""

from __future__ import annotations

import base64
import math
from typing import Any

import numpy as np

from anticipate.geometry import rectangle_corners, se2_from_matrix_3d
from anticipate.se3 import Matrix, compose, pose_matrix

__all__ = ["MARKER_KINDS", "grid_image", "marker_shapes", "points_b64", "pose_in_map", "transform_xy"]

#: ``visualization_msgs/Marker`` type -> the shape kind drawn for it.
MARKER_KINDS: dict[int, str] = {0: "arrow", 1: "poly", 2: "circle", 3: "circle", 4: "line", 5: "segs",
                                6: "dots", 7: "dots", 8: "dots", 9: "text", 11: "poly"}

_MAX_CELLS = 250_000


def _flat(xy: np.ndarray) -> list[float]:
    return [round(float(v), 3) for v in np.asarray(xy, dtype=float).reshape(-1)]


def _pose_matrix(pose: Any) -> Matrix:
    p, q = pose.position, pose.orientation
    quat = (q.x, q.y, q.z, q.w) if (q.x, q.y, q.z, q.w) != (0.0, 0.0, 0.0, 0.0) else (0.0, 0.0, 0.0, 1.0)
    return pose_matrix((p.x, p.y, p.z), quat)


def pose_in_map(frame: Matrix, pose: Any) -> Matrix:
    """The ``(4, 4)`` pose in map of a ``geometry_msgs/Pose`` given in a frame at ``frame``."""
    return compose(frame, _pose_matrix(pose))


def transform_xy(matrix: Matrix, points: list[Any]) -> np.ndarray:
    """``(N, 2)``: the x, y in map of ``geometry_msgs/Point`` s given in the frame ``matrix``."""
    if not points:
        return np.zeros((0, 2))
    local = np.array([[p.x, p.y, p.z, 1.0] for p in points])
    return (local @ matrix.T)[:, :2]


def _colour(marker: Any) -> list[float]:
    c = marker.color
    if c.a == 0.0 and marker.colors:  # the per-point colours only: the first stands for all
        c = marker.colors[0]
    return [int(round(255 * min(max(v, 0.0), 1.0))) for v in (c.r, c.g, c.b)] + [round(min(max(c.a, 0.0), 1.0), 3)]


def marker_shapes(marker: Any, frame: Matrix) -> list[dict]:
    """The shapes in map of one ``ADD`` marker whose header frame is at ``frame`` in map (none for
    a type the top-down view does not draw, such as a mesh)."""
    kind = MARKER_KINDS.get(int(marker.type))
    if kind is None:
        return []
    pose = pose_in_map(frame, marker.pose)
    colour = _colour(marker)
    scale = marker.scale
    if kind == "poly" and marker.type == 1:  # CUBE: its footprint, and its label (RViz does not draw it)
        corners = rectangle_corners(se2_from_matrix_3d(pose), scale.x, scale.y)
        label = [{"k": "text", "c": [0, 0, 0, 0.8], "p": _flat(pose[:2, 3]), "s": str(marker.text), "w": 0.15}]
        return [{"k": "poly", "c": colour, "p": _flat(corners)}] + (label if marker.text else [])
    if kind == "poly":  # TRIANGLE_LIST
        pts = transform_xy(pose, list(marker.points))
        return [{"k": "poly", "c": colour, "p": _flat(pts[i:i + 3])} for i in range(0, len(pts) - 2, 3)]
    if kind == "circle":
        return [{"k": "circle", "c": colour, "p": _flat(pose[:2, 3]), "w": round(0.5 * max(scale.x, scale.y), 3)}]
    if kind == "arrow":
        if len(marker.points) >= 2:
            ends = transform_xy(pose, list(marker.points)[:2])
        else:
            x, y, yaw = se2_from_matrix_3d(pose)
            ends = np.array([[x, y], [x + scale.x * math.cos(yaw), y + scale.x * math.sin(yaw)]])
        return [{"k": "arrow", "c": colour, "p": _flat(ends), "w": round(max(scale.y, 0.02), 3)}]
    if kind == "text":
        return [{"k": "text", "c": colour, "p": _flat(pose[:2, 3]), "s": str(marker.text), "w": round(scale.z, 3)}]
    pts = transform_xy(pose, list(marker.points))
    if len(pts) == 0:
        return []
    if kind == "dots":  # one dot per cell of its size at most
        size = max(scale.x, 0.01)
        return [{"k": kind, "c": colour, "b": points_b64(pts, size), "w": round(size, 3)}]
    return [{"k": kind, "c": colour, "p": _flat(pts), "w": round(max(scale.x, 0.01), 3)}]


def grid_image(grid: Any, frame: Matrix) -> dict:
    """An ``OccupancyGrid`` whose header frame is at ``frame`` in map, as the page draws it (see
    the module's docstring)."""
    info = grid.info
    w, h = int(info.width), int(info.height)
    data = grid.data
    cells = (np.frombuffer(data, dtype=np.int8) if isinstance(data, (bytes, bytearray, memoryview))
             else np.asarray(data, dtype=np.int8).reshape(-1))
    if w * h == 0 or len(cells) != w * h:
        return {"w": 0, "h": 0, "res": float(info.resolution), "pose": [0.0, 0.0, 0.0], "b64": ""}
    img = cells.reshape(h, w).astype(np.int16)
    img[img < 0] = 255  # unknown, drawn apart from every cost
    stride = max(1, math.ceil(math.sqrt(w * h / _MAX_CELLS)))
    if stride > 1:  # keep the most costly cell of each block (unknown counts least)
        hh, ww = -(-h // stride) * stride, -(-w // stride) * stride
        padded = np.full((hh, ww), -1, dtype=np.int16)
        padded[:h, :w] = np.where(img == 255, -1, img)
        img = padded.reshape(hh // stride, stride, ww // stride, stride).max(axis=(1, 3))
        img[img < 0] = 255
    pose = se2_from_matrix_3d(pose_in_map(frame, info.origin))
    return {"w": int(img.shape[1]), "h": int(img.shape[0]), "res": float(info.resolution) * stride,
            "pose": [round(float(v), 4) for v in pose],
            "b64": base64.b64encode(img.astype(np.uint8).tobytes()).decode()}


def points_b64(xy: np.ndarray, cell: float = 0.0) -> str:
    """``(N, 2)`` points in metres as base64 int16 centimetres (little-endian, x0 y0 x1 y1 ...),
    one point per ``cell``-metre cell when ``cell`` > 0."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if cell > 0 and len(pts):
        pts = np.unique(np.round(pts / cell), axis=0) * cell
    cm = np.clip(np.round(pts * 100.0), -32768, 32767).astype("<i2")
    return base64.b64encode(cm.tobytes()).decode()
