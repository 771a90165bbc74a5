"""Pinhole camera geometry: back-projection of depth, projection of points, frame changes.

Conventions: the optical frame has z forward, x right, y down; ``camera_pose`` is the 4x4 pose of
the optical frame in the frame the points are wanted in (``map`` or ``base_link``). Depth is the
distance along the optical axis; 0 or NaN marks an invalid pixel and is skipped everywhere.
"""

from __future__ import annotations

import numpy as np

from anticipate.robot.interface import CameraIntrinsics, RGBDFrame

__all__ = [
    "backproject_depth",
    "frame_point_cloud",
    "project_points",
    "pixel_rays",
    "intersect_rays_with_plane",
    "world_to_camera",
    "projection_matrix",
]


def world_to_camera(camera_pose: np.ndarray) -> np.ndarray:
    """The 4x4 transform from the camera pose's parent frame into the optical frame."""
    T = np.asarray(camera_pose, dtype=float)
    R = T[:3, :3]
    t = T[:3, 3]
    inv = np.eye(4)
    inv[:3, :3] = R.T
    inv[:3, 3] = -R.T @ t
    return inv


def projection_matrix(intrinsics: CameraIntrinsics, camera_pose: np.ndarray) -> np.ndarray:
    """The 3x4 projection matrix ``K [R | t]`` from the parent frame to pixels."""
    return intrinsics.matrix @ world_to_camera(camera_pose)[:3, :]


def _mask_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])


def backproject_depth(depth: np.ndarray, intrinsics: CameraIntrinsics,
                      mask: np.ndarray | None = None, stride: int = 1) -> np.ndarray:
    """Points ``(N, 3)`` in the optical frame of the valid depth pixels (inside ``mask`` if given).

    With a mask, only the mask's bounding box is processed (a small object costs little).

    Args:
        depth: ``(H, W)`` depth along the optical axis, m; 0/NaN/inf pixels are skipped.
        intrinsics: Pinhole model of the image (of the same size as ``depth``).
        mask: Optional boolean ``(H, W)`` selection.
        stride: Keep every ``stride``-th row and column (subsampling for speed).

    Returns:
        ``(N, 3)`` float64, possibly empty.
    """
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0:
        return np.zeros((0, 3))
    u0 = v0 = 0
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != d.shape:
            return np.zeros((0, 3))
        box = _mask_box(m)
        if box is None:
            return np.zeros((0, 3))
        u0, v0, u1, v1 = box
        d = d[v0:v1 + 1, u0:u1 + 1]
        m = m[v0:v1 + 1, u0:u1 + 1]
    if stride > 1:
        # keep the global pixel grid: rows/cols that are multiples of the stride
        rs = (-v0) % stride
        cs = (-u0) % stride
        d = d[rs::stride, cs::stride]
        if mask is not None:
            m = m[rs::stride, cs::stride]
        v0, u0 = v0 + rs, u0 + cs
    d = d.astype(np.float64, copy=False)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0.0)
    if mask is not None:
        valid &= m
    v, u = np.nonzero(valid)
    z = d[v, u]
    u = u * stride + u0 if stride > 1 else u + u0
    v = v * stride + v0 if stride > 1 else v + v0
    x = (u - intrinsics.cx) * z / intrinsics.fx
    y = (v - intrinsics.cy) * z / intrinsics.fy
    return np.stack([x, y, z], axis=1)


def frame_point_cloud(frame: RGBDFrame, mask: np.ndarray | None = None,
                      stride: int = 1) -> np.ndarray:
    """Points ``(N, 3)`` of a frame's valid depth pixels (inside ``mask``) in ``frame.frame_id``."""
    pts = backproject_depth(frame.depth, frame.intrinsics, mask, stride)
    if len(pts) == 0:
        return pts
    T = np.asarray(frame.camera_pose, dtype=float)
    return pts @ T[:3, :3].T + T[:3, 3]


def project_points(points: np.ndarray, intrinsics: CameraIntrinsics,
                   camera_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(N, 2)`` (u, v) and optical depths ``(N,)`` of points ``(N, 3)``.

    Points behind the camera (depth <= 0) get NaN pixels.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    W = world_to_camera(camera_pose)
    pc = p @ W[:3, :3].T + W[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * pc[:, 0] / z + intrinsics.cx
        v = intrinsics.fy * pc[:, 1] / z + intrinsics.cy
    uv = np.stack([u, v], axis=1)
    uv[~(z > 1e-9)] = np.nan
    return uv, z


def pixel_rays(pixels: np.ndarray, intrinsics: CameraIntrinsics,
               camera_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origin ``(3,)`` and unit directions ``(N, 3)`` in the parent frame of pixel rays."""
    px = np.asarray(pixels, dtype=float).reshape(-1, 2)
    d_cam = np.stack([(px[:, 0] - intrinsics.cx) / intrinsics.fx,
                      (px[:, 1] - intrinsics.cy) / intrinsics.fy,
                      np.ones(len(px))], axis=1)
    T = np.asarray(camera_pose, dtype=float)
    d = d_cam @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return T[:3, 3].copy(), d


def intersect_rays_with_plane(pixels: np.ndarray, intrinsics: CameraIntrinsics,
                              camera_pose: np.ndarray, height: float) -> np.ndarray:
    """Points ``(N, 3)`` where pixel rays meet the horizontal plane ``z = height``.

    Rays parallel to the plane or meeting it behind the camera give NaN rows.
    """
    origin, d = pixel_rays(pixels, intrinsics, camera_pose)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (height - origin[2]) / d[:, 2]
    s = np.where(np.isfinite(s) & (s > 0.0), s, np.nan)
    return origin[None, :] + s[:, None] * d
