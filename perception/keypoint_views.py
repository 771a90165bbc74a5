r"""Keypoint detections of one body in the external cameras, and views stacked for batch work.

A :class:`KeypointView` is one camera's 2D keypoints of one body (a person, or the robot) with
the depth image's value at each keypoint pixel. :class:`ViewBatch` stacks several views with
each camera's geometry (cached per camera: the external cameras do not move) for the vectorised
triangulation (:mod:`anticipate.perception.triangulation`) and the robot's pose fit
(:mod:`anticipate.perception.robot_pose`). A keypoint with depth ``d`` at pixel ``(u, v)`` is
back-projected along the optical axis:

.. math:: p_{map} = R \Big(\frac{u - c_x}{f_x} d,\ \frac{v - c_y}{f_y} d,\ d\Big)^T + t

with ``(R, t)`` the optical frame's pose in ``map`` (:func:`backproject_keypoints`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from anticipate.perception.pointcloud import projection_matrix
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scene import ROOT_KEYPOINTS

__all__ = ["KeypointView", "ViewBatch", "backproject_keypoints"]


@dataclass
class KeypointView:
    """One camera's 2D keypoint detection of one body (a person, or the robot).

    Attributes:
        camera: Camera name.
        intrinsics: Pinhole model.
        camera_pose: ``(4, 4)`` optical frame pose in ``map``.
        keypoints_px: ``(K, 2)`` pixels, NaN rows where not detected.
        depth: ``(K,)`` depth image value at each keypoint pixel, m (NaN unknown).
        stamp: Capture time.
        scores: ``(K,)`` detector scores (1 where detected by default).
        hint: Identity the simulated detector knew (a hint only, never needed).
    """

    camera: str
    intrinsics: CameraIntrinsics
    camera_pose: np.ndarray
    keypoints_px: np.ndarray
    depth: np.ndarray
    stamp: float
    scores: np.ndarray | None = None
    hint: str | None = None

    @property
    def valid(self) -> np.ndarray:
        """``(K,)`` bool: the keypoints detected (both pixel coordinates finite)."""
        return np.all(np.isfinite(self.keypoints_px), axis=1)


_GEOMETRY_CACHE: dict[tuple[bytes, float, float, float, float], _ViewGeometry] = {}
_GEOMETRY_CACHE_SIZE = 256


@dataclass(frozen=True)
class _ViewGeometry:
    """What a camera's pose and intrinsics give, computed once per camera: the ``(3, 4)``
    projection, the optical frame's rotation and origin in ``map``, ``(fx, fy, cx, cy)``, and
    the ``map``-to-optical-frame rotation and translation."""

    P: np.ndarray
    R: np.ndarray
    t: np.ndarray
    intr: np.ndarray
    Rw: np.ndarray
    tw: np.ndarray


def _geometry(view: KeypointView) -> _ViewGeometry:
    """The view's :class:`_ViewGeometry`, cached per camera pose and intrinsics (the external
    cameras do not move: the same few serve every update)."""
    T = np.asarray(view.camera_pose, dtype=float)
    i = view.intrinsics
    key = (T.tobytes(), i.fx, i.fy, i.cx, i.cy)
    g = _GEOMETRY_CACHE.get(key)
    if g is None:
        if len(_GEOMETRY_CACHE) >= _GEOMETRY_CACHE_SIZE:
            _GEOMETRY_CACHE.clear()
        g = _ViewGeometry(projection_matrix(i, T), T[:3, :3].copy(), T[:3, 3].copy(),
                          np.array([i.fx, i.fy, i.cx, i.cy], dtype=float),
                          T[:3, :3].T.copy(), -T[:3, :3].T @ T[:3, 3])
        _GEOMETRY_CACHE[key] = g
    return g


class ViewBatch:
    """Views stacked for vectorised work: pixels ``px (V, K, 2)`` and ``depth (V, K)`` (NaN
    padded to the longest view), per-view geometry ``P (V, 3, 4)``, ``R (V, 3, 3)``,
    ``t (V, 3)``, ``intr (V, 4)``, each view's own keypoint count ``k (V,)`` and
    ``seen (V, K)`` (both pixel coordinates finite)."""

    def __init__(self, views: list[KeypointView]) -> None:
        self.views = views
        self.geometry = geos = [_geometry(v) for v in views]
        self.P = np.array([g.P for g in geos]).reshape(-1, 3, 4)
        self.R = np.array([g.R for g in geos]).reshape(-1, 3, 3)
        self.t = np.array([g.t for g in geos]).reshape(-1, 3)
        self.intr = np.array([g.intr for g in geos]).reshape(-1, 4)
        pxs = [np.asarray(v.keypoints_px, dtype=float) for v in views]
        ds = [np.asarray(v.depth, dtype=float) for v in views]
        self.k = np.array([len(a) if a.ndim == 2 else 0 for a in pxs], dtype=int)
        K = int(self.k.max()) if len(views) else 0
        if pxs and all(a.shape == (K, 2) for a in pxs) and all(d.shape == (K,) for d in ds):
            px = np.array(pxs, dtype=float)  # the usual case: one stack
            depth = np.array(ds, dtype=float)
        else:
            px = np.full((len(views), K, 2), np.nan)
            depth = np.full((len(views), K), np.nan)
            for i, (a, d) in enumerate(zip(pxs, ds, strict=True)):
                if a.ndim == 2 and a.shape[1] == 2:
                    px[i, :len(a)] = a
                if d.ndim == 1:
                    n = min(len(d), len(a) if a.ndim == 2 else 0)
                    depth[i, :n] = d[:n]
        self.px = px
        self.depth = depth
        self.seen = np.isfinite(px[..., 0]) & np.isfinite(px[..., 1])

    @cached_property
    def world_to_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """``(V, 3, 3)`` rotations and ``(V, 3)`` translations from ``map`` to each optical
        frame."""
        return (np.array([g.Rw for g in self.geometry]).reshape(-1, 3, 3),
                np.array([g.tw for g in self.geometry]).reshape(-1, 3))

    @cached_property
    def points(self) -> np.ndarray:
        """``(V, K, 3)`` every keypoint in ``map`` from its pixel and the depth there (NaN where
        unknown; see :func:`backproject_keypoints`)."""
        d = self.depth
        f = self.intr
        ok = self.seen & np.isfinite(d) & (d > 0)
        local = np.empty(d.shape + (3,))
        # depth is along the optical axis: the optical-frame point is (x/z, y/z, 1) * depth
        local[..., 0] = (self.px[..., 0] - f[:, 2:3]) / f[:, 0:1] * d
        local[..., 1] = (self.px[..., 1] - f[:, 3:4]) / f[:, 1:2] * d
        local[..., 2] = d
        out = np.matmul(local, self.R.transpose(0, 2, 1)) + self.t[:, None, :]
        out[~ok] = np.nan
        return out

    def roots(self) -> np.ndarray:
        """``(V, 3)`` each view's rough 3D root from its depth: the hip centre when both hips
        have depth, else the mean of every keypoint with depth (NaN without any)."""
        V, K = self.depth.shape
        if V == 0 or K == 0:
            return np.full((V, 3), np.nan)
        pts = self.points
        ok = np.isfinite(pts[..., 0])
        n = ok.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(ok[..., None], pts, 0.0).sum(axis=1) / n[:, None]
        hip_a, hip_b = ROOT_KEYPOINTS
        if K > max(hip_a, hip_b):
            hips_ok = ok[:, hip_a] & ok[:, hip_b]
            if hips_ok.any():
                out[hips_ok] = 0.5 * (pts[hips_ok, hip_a] + pts[hips_ok, hip_b])
        return out


def backproject_keypoints(view: KeypointView, rows: np.ndarray | None = None) -> np.ndarray:
    """``(K, 3)`` keypoints in ``map`` from the pixels and the depth at them (NaN where unknown).

    The depth image measures the body's surface, a few centimetres in front of the joint; callers
    treat these points as less certain than triangulated ones.

    Args:
        view: The detection.
        rows: Only these keypoint indices are back-projected (the others stay NaN); all by
            default.
    """
    px = np.asarray(view.keypoints_px, dtype=float)
    d = np.asarray(view.depth, dtype=float)
    out = np.full((len(px), 3), np.nan)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(px[:, 0]) & np.isfinite(px[:, 1]) & np.isfinite(d) & (d > 0)
    if rows is not None:
        sel = np.zeros(len(px), bool)
        sel[np.asarray(rows, int)] = True
        ok &= sel
    if not ok.any():
        return out
    i = view.intrinsics
    T = np.asarray(view.camera_pose, dtype=float)
    # depth is along the optical axis: the optical-frame point is (x/z, y/z, 1) * depth
    dz = d[ok]
    local = np.stack([(px[ok, 0] - i.cx) / i.fx * dz, (px[ok, 1] - i.cy) / i.fy * dz, dz], axis=1)
    out[ok] = local @ T[:3, :3].T + T[:3, 3]
    return out
