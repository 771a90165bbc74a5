"""Synthetic cameras and images for the perception tests (no simulator)."""

from __future__ import annotations

import cv2
import numpy as np

from anticipate.geometry import rectangle_corners
from anticipate.perception.pointcloud import pixel_rays, project_points
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame


def look_at_pose(eye, target) -> np.ndarray:
    """4x4 optical-frame pose (z forward, x right, y down) at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, float)
    f = np.asarray(target, float) - eye
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, down, f, eye
    return T


def default_intrinsics() -> CameraIntrinsics:
    return CameraIntrinsics.from_fov(640, 480, 60.0)


def plane_depth(intr: CameraIntrinsics, cam: np.ndarray, height: float) -> np.ndarray:
    """Depth image of the horizontal plane z = height (NaN where the ray misses it)."""
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    px = np.stack([u.ravel(), v.ravel()], axis=1).astype(float)
    origin, d = pixel_rays(px, intr, cam)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (height - origin[2]) / d[:, 2]
    s = np.where(s > 0, s, np.nan)
    pts = origin + s[:, None] * d
    z = (pts - cam[:3, 3]) @ cam[:3, 2]
    return z.reshape(intr.height, intr.width).astype(np.float32)


def table_mask(intr, cam, pose, length=1.6, width=0.8, height=0.75, thickness=0.04) -> np.ndarray:
    """Silhouette of the tabletop slab: the convex hull of its 8 projected vertices."""
    c = rectangle_corners(pose, length, width)
    pts = np.vstack([np.column_stack([c, np.full(4, height)]),
                     np.column_stack([c, np.full(4, height - thickness)])])
    uv, _ = project_points(pts, intr, cam)
    if np.all(np.isfinite(uv)) and np.abs(uv).max() < 1e5:
        uv = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(float)
    canvas = np.zeros((intr.height, intr.width), np.uint8)
    if not np.all(np.isfinite(uv)) or np.abs(uv).max() > 1e5:
        return canvas.astype(bool)
    shift = 8
    cv2.fillPoly(canvas, [np.round(uv * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)], 1,
                 lineType=cv2.LINE_8, shift=shift)
    return canvas.astype(bool)


def slab_depth(intr, cam, pose, length, width, z0, z1, mask) -> np.ndarray:
    """Depth of the box ``length x width x [z0, z1]`` at ``pose`` along the rays of ``mask``
    (slab-method ray/box intersection; NaN where a ray misses it)."""
    v, u = np.nonzero(mask)
    out = np.full(mask.shape, np.nan, np.float32)
    if len(u) == 0:
        return out
    origin, d = pixel_rays(np.stack([u, v], axis=1).astype(float), intr, cam)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    o = origin - np.array([pose[0], pose[1], 0.0])
    ol = np.array([c * o[0] + s * o[1], -s * o[0] + c * o[1], o[2]])
    dl = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
    lo = np.array([-length / 2, -width / 2, z0])
    hi = np.array([length / 2, width / 2, z1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - ol) / dl
        t2 = (hi - ol) / dl
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tmax >= tmin) & (tmin > 0)
    pts = origin + tmin[:, None] * d
    z = (pts - cam[:3, 3]) @ cam[:3, 2]
    out[v[hit], u[hit]] = z[hit]
    return out


def table_frame(intr, cam, tables, height=0.75, camera="cam0", stamp=0.0,
                thickness=0.04) -> RGBDFrame:
    """A frame with tables ``[(object_id, pose, length, width)]``: segmentation and depth."""
    depth = plane_depth(intr, cam, 0.0)
    seg = np.zeros((intr.height, intr.width), np.int32)
    labels = {}
    for i, (oid, pose, length, width) in enumerate(tables, start=1):
        m = table_mask(intr, cam, pose, length, width, height, thickness)
        dm = slab_depth(intr, cam, pose, length, width, height - thickness, height, m)
        # z-buffer: a nearer table hides a farther one
        ok = m & np.isfinite(dm) & ~((depth > 0) & (depth < dm) & (seg > 0))
        seg[ok] = i
        depth[ok] = dm[ok]
        labels[i] = ("table", oid)
    depth = np.nan_to_num(depth, nan=0.0)
    return RGBDFrame(rgb=np.zeros((intr.height, intr.width, 3), np.uint8), depth=depth,
                     intrinsics=intr, camera_pose=cam, frame_id="map", stamp=stamp, camera=camera,
                     segmentation=seg, instance_labels=labels)
