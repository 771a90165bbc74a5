"""RGB-D cameras rendered by PyBullet: the external sensor network and a reusable renderer.

:func:`render_rgbd` renders one frame from a camera pose given as the 4x4 pose of the *optical*
frame (OpenCV convention: z forward, x right, y down) and pinhole intrinsics; the projection
matrix is built from the intrinsics so that a point ``X`` in the optical frame lands on pixel
``(u, v) = (fx X/Z + cx, fy Y/Z + cy)`` (u = column, v = row, pixel centres at integers). The
depth image is metric depth along the optical axis (the OpenGL z-buffer linearised with the
near and far planes). Segmentation comes from PyBullet's object-and-link mask, mapped to compact
instance ids (0 = background and floor) with a label function.

:class:`ExternalCamera` is one fixed camera of the scenario (``frame_id`` ``map``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, DTypeLike

from anticipate.perception.pointcloud import project_points
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.sim.view_geometry import CAMERA_FAR, CAMERA_NEAR, look_at_pose

__all__ = [
    "LabelFn",
    "LabelIdFn",
    "projection_matrix",
    "view_matrix",
    "linearise_depth",
    "crop_intrinsics",
    "render_rgbd",
    "ExternalCamera",
    "register_labeler",
]

LabelFn = Callable[[int, int], tuple[str, str] | None]
"""``(body_unique_id, link_index) -> (class, object_id)`` or None for background."""

LabelIdFn = Callable[[tuple[str, str]], int]
"""``(class, object_id) -> compact instance id`` (the world's stable registry)."""

#: PyBullet's object-and-link segmentation packs the link index (+1) above bit 24.
_OBJECT_BITS = (1 << 24) - 1

#: client id -> (label_fn, label_id) of the world living in that client (see register_labeler).
_LABELERS: dict[int, tuple[LabelFn, LabelIdFn | None]] = {}


def register_labeler(client: int, label_fn: LabelFn | None, label_id: LabelIdFn | None = None) -> None:
    """Makes ``label_fn``/``label_id`` the default labels of every render in ``client``.

    The world registers itself, so a camera rendered without an explicit label function (e.g.
    the robot's head camera) still gets the world's segmentation ids. ``label_fn=None`` removes
    the registration.
    """
    if label_fn is None:
        _LABELERS.pop(client, None)
    else:
        _LABELERS[client] = (label_fn, label_id)


def _takes_no_arguments(fn: Callable[..., object]) -> bool:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    required = [q for q in params if q.default is q.empty
                and q.kind in (q.POSITIONAL_ONLY, q.POSITIONAL_OR_KEYWORD, q.VAR_POSITIONAL)]
    return not required and not any(q.kind is q.VAR_POSITIONAL for q in params)


def projection_matrix(intrinsics: CameraIntrinsics, near: float, far: float) -> list[float]:
    """OpenGL projection matrix (column-major, 16 floats) equivalent to the pinhole intrinsics."""
    w, h = intrinsics.width, intrinsics.height
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    m = np.array([
        [2.0 * fx / w, 0.0, 1.0 - 2.0 * (cx + 0.5) / w, 0.0],
        [0.0, 2.0 * fy / h, 2.0 * (cy + 0.5) / h - 1.0, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return m.T.reshape(-1).tolist()


_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def view_matrix(camera_pose_optical: np.ndarray) -> list[float]:
    """OpenGL view matrix (column-major) of an optical-frame pose (OpenGL looks along -z, y up)."""
    T_gl = np.asarray(camera_pose_optical, dtype=float) @ _OPTICAL_TO_GL
    return np.linalg.inv(T_gl).T.reshape(-1).tolist()


def crop_intrinsics(intrinsics: CameraIntrinsics, window: Sequence[int]) -> CameraIntrinsics:
    """The intrinsics of the pixel window ``(u0, v0, u1, v1)`` (columns ``u0..u1-1``, rows
    ``v0..v1-1``) of an image: the same focal lengths, the principal point shifted.

    Rendered with them (:func:`projection_matrix` takes any principal point), the frame holds
    exactly those pixels of the whole image, at a cost that falls with the window's pixels.
    """
    u0, v0, u1, v1 = (int(x) for x in window)
    if not (0 <= u0 < u1 <= intrinsics.width and 0 <= v0 < v1 <= intrinsics.height):
        raise ValueError(f"window {tuple(window)} is not inside a {intrinsics.width}x{intrinsics.height} image")
    return CameraIntrinsics(u1 - u0, v1 - v0, intrinsics.fx, intrinsics.fy,
                            intrinsics.cx - u0, intrinsics.cy - v0)


def linearise_depth(zbuffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric depth along the optical axis from the OpenGL depth buffer in [0, 1]."""
    zb = np.asarray(zbuffer, dtype=np.float64)
    return (far * near / (far - (far - near) * zb)).astype(np.float32)


def _compact_segmentation(raw: np.ndarray, label_fn: LabelFn | None,
                          label_id: LabelIdFn | None) -> tuple[np.ndarray, dict[int, tuple[str, str]]]:
    """Maps PyBullet's packed (body, link) mask to compact ids and their labels.

    The distinct (body, link) pairs are few, so they are found through a small dense key
    ``body * stride + link + 1`` instead of sorting the whole image.
    """
    if label_fn is None:
        return np.zeros(raw.shape, dtype=np.int32), {}
    valid = raw >= 0
    body = np.where(valid, raw & _OBJECT_BITS, 0)
    link1 = np.where(valid, raw >> 24, 0)  # link index + 1 (0 = base)
    stride = int(link1.max()) + 1
    key = np.where(valid, body * stride + link1 + 1, 0)
    counts = np.bincount(key.ravel())
    present_keys = np.nonzero(counts)[0]
    lut = np.zeros(len(counts), dtype=np.int32)
    key_labels: dict[int, tuple[str, str]] = {}
    for present_key in present_keys:
        if present_key == 0:
            continue
        b, l1 = divmod(int(present_key) - 1, stride)
        label = label_fn(b, l1 - 1)
        if label is not None:
            key_labels[int(present_key)] = label
    present = sorted(set(key_labels.values()))
    if label_id is None:  # per-frame ids in sorted label order: deterministic
        ids = {lab: i + 1 for i, lab in enumerate(present)}
    else:
        ids = {lab: int(label_id(lab)) for lab in present}
    for k, label in key_labels.items():
        lut[k] = ids[label]
    return lut[key], {idx: lab for lab, idx in ids.items() if idx > 0}


def _as_array(values: np.ndarray | Sequence[Any], dtype: DTypeLike) -> np.ndarray:
    """PyBullet images are numpy arrays or (without numpy support) flat tuples: convert fast."""
    if isinstance(values, np.ndarray):
        return values.astype(dtype, copy=False).reshape(-1)
    if dtype is np.uint8:
        return np.frombuffer(bytes(values), dtype=np.uint8)
    return np.fromiter(values, dtype=dtype, count=len(values))


def render_rgbd(client: int, camera_pose_optical_4x4: np.ndarray, intrinsics: CameraIntrinsics,
                near: float, far: float, label_fn: LabelFn | None = None, *,
                label_id: LabelIdFn | None = None,
                frame_id: str = "map", stamp: float = 0.0, camera: str = "",
                camera_pose_out: np.ndarray | None = None) -> RGBDFrame:
    """Renders an RGB-D frame with PyBullet's TinyRenderer.

    Args:
        client: PyBullet physics client id.
        camera_pose_optical_4x4: Optical-frame pose in the *world* (PyBullet) frame.
        intrinsics: Pinhole intrinsics (image size included).
        near: Near clipping plane, m.
        far: Far clipping plane, m (beyond it depth reads ``far``; the frame marks it NaN =
            invalid, REP-118).
        label_fn: Maps ``(body, link)`` to ``(class, object_id)``. When None (or a callable
            without arguments), the labels registered for ``client`` by the world are used
            (:func:`register_labeler`); with none registered the mask is all zero.
        label_id: Maps a label to a stable compact id (the world's registry); without it, ids are
            assigned per frame in sorted label order.
        frame_id: Frame of the returned ``camera_pose`` (``map`` for external cameras).
        stamp: Capture time.
        camera: Camera name.
        camera_pose_out: The pose to store in the frame if it differs from the render pose
            (e.g. the head camera in ``base_link``); defaults to ``camera_pose_optical_4x4``.
    """
    if label_fn is None or _takes_no_arguments(label_fn):
        label_fn, registered_id = _LABELERS.get(client, (None, None))
        label_id = label_id or registered_id
    w, h = intrinsics.width, intrinsics.height
    _, _, rgba, zbuf, raw = p.getCameraImage(
        w, h, viewMatrix=view_matrix(camera_pose_optical_4x4),
        projectionMatrix=projection_matrix(intrinsics, near, far),
        renderer=p.ER_TINY_RENDERER, flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client)
    rgb = _as_array(rgba, np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    zb = _as_array(zbuf, np.float32).reshape(h, w)
    depth = linearise_depth(zb, near, far)
    depth[zb >= 1.0 - 1e-7] = np.nan
    raw_seg = _as_array(raw, np.int64).reshape(h, w)
    seg, labels = _compact_segmentation(raw_seg, label_fn, label_id)
    pose_out = camera_pose_optical_4x4 if camera_pose_out is None else camera_pose_out
    return RGBDFrame(rgb=rgb, depth=depth, intrinsics=intrinsics,
                     camera_pose=np.asarray(pose_out, dtype=float).copy(), frame_id=frame_id,
                     stamp=float(stamp), camera=camera, segmentation=seg, instance_labels=labels)


class ExternalCamera:
    """A fixed RGB-D camera of the sensor network.

    Args:
        name: Camera name.
        position: ``(x, y, z)`` optical centre in ``map``.
        look_at: ``(x, y, z)`` the optical axis passes through.
        fov: Vertical field of view, degrees.
        width: Image width, pixels.
        height: Image height, pixels.
        near: Near plane, m.
        far: Far plane, m (depth beyond reads NaN = invalid).
    """

    def __init__(self, name: str, position: ArrayLike, look_at: ArrayLike, fov: float,
                 width: int, height: int, near: float = CAMERA_NEAR, far: float = CAMERA_FAR) -> None:
        self.name = name
        self.position = np.asarray(position, dtype=float)
        self.look_at = np.asarray(look_at, dtype=float)
        self.fov = float(fov)
        self.near, self.far = float(near), float(far)
        self.intrinsics = CameraIntrinsics.from_fov(int(width), int(height), self.fov)
        self.pose = look_at_pose(self.position, self.look_at)
        """4x4 optical-frame pose in ``map``."""

    def render(self, client: int, label_fn: LabelFn | None = None, *,
               label_id: LabelIdFn | None = None,
               stamp: float = 0.0) -> RGBDFrame:
        """One frame (``frame_id`` ``map``)."""
        return render_rgbd(client, self.pose, self.intrinsics, self.near, self.far, label_fn,
                           label_id=label_id, frame_id="map", stamp=stamp, camera=self.name)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (NaN behind the camera) and optical depths of ``(N, 3)`` map points (see
        :func:`anticipate.perception.pointcloud.project_points`)."""
        return project_points(points, self.intrinsics, self.pose)

    def __repr__(self) -> str:
        return (f"ExternalCamera({self.name!r}, position={self.position.tolist()}, "
                f"look_at={self.look_at.tolist()}, fov={self.fov:g})")
