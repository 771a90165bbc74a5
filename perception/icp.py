"""3-DoF ICP on the ground plane: an object mesh against an instance point cloud.

The mesh is a :mod:`trimesh` box of the object's size; its top surface is sampled on a grid once
per size (cached) and matched, point to point, against the instance point cloud projected on the
ground plane. Only ``(x, y, theta)`` change; the height is known.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from anticipate.geometry import transform_points, wrap_angle

__all__ = [
    "IcpResult",
    "ClosestPoints",
    "rectangle_closest_points",
    "box_top_surface_points",
    "box_top_surface_model",
    "icp_se2",
    "rigid_fit_2d",
]

ClosestPoints = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""An exact closest-point function of a model surface: ``local (N, 2) -> (points (N, 2),
distances (N,))``, both in the model frame."""


@dataclass
class IcpResult:
    """Outcome of :func:`icp_se2`.

    Attributes:
        pose: Refined ``(x, y, theta)`` of the model in the data frame.
        rms: RMS nearest-neighbour distance of the inlier data points, m.
        inlier_fraction: Fraction of data points within the correspondence gate at the end.
        iterations: Iterations run.
        converged: Whether the last update was below the convergence threshold.
    """

    pose: np.ndarray
    rms: float
    inlier_fraction: float
    iterations: int
    converged: bool


@lru_cache(maxsize=16)
def _top_surface_cached(length: float, width: float, height: float,
                        spacing: float) -> tuple[np.ndarray, cKDTree]:
    mesh = trimesh.creation.box(extents=(length, width, height))
    lo, hi = mesh.bounds
    xs = np.arange(lo[0], hi[0] + 1e-9, spacing)
    ys = np.arange(lo[1], hi[1] + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, ys)
    # The top face of the box is the plane z = hi[2] over its x-y bounds.
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    pts.setflags(write=False)
    return pts, cKDTree(pts)


def box_top_surface_points(length: float, width: float, height: float = 0.05,
                           spacing: float = 0.01) -> np.ndarray:
    """``(M, 2)`` grid points of the top face of a ``length x width`` box, in the box frame."""
    return _top_surface_cached(float(length), float(width), float(height), float(spacing))[0]


def box_top_surface_model(length: float, width: float, height: float = 0.05,
                          spacing: float = 0.01) -> tuple[np.ndarray, cKDTree]:
    """The top-face points of :func:`box_top_surface_points` with their (cached) KD-tree."""
    return _top_surface_cached(float(length), float(width), float(height), float(spacing))


def rigid_fit_2d(src: np.ndarray, dst: np.ndarray,
                 weights: np.ndarray | None = None) -> np.ndarray:
    r"""Least-squares SE(2) ``(x, y, theta)`` mapping ``src`` ``(N, 2)`` onto ``dst`` (2D Procrustes).

    With the normalised weights :math:`w_i`, the weighted means :math:`\bar s, \bar d` and the
    centred points :math:`a_i = s_i - \bar s`, :math:`b_i = d_i - \bar d`:

    .. math:: \theta = \operatorname{atan2}\Big(\sum_i w_i\, a_i \times b_i,\ \sum_i w_i\, a_i \cdot b_i\Big),
              \qquad t = \bar d - R(\theta)\, \bar s

    Returns NaNs when fewer than two points are given.
    """
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    if len(src) < 2 or len(src) != len(dst):
        return np.full(3, np.nan)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=float)
    w = w / w.sum()
    ms = (w[:, None] * src).sum(axis=0)
    md = (w[:, None] * dst).sum(axis=0)
    a = src - ms
    b = dst - md
    sxx = (w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])).sum()
    sxy = (w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])).sum()
    th = np.arctan2(sxy, sxx)
    c, s = np.cos(th), np.sin(th)
    t = md - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return np.array([t[0], t[1], th])


def rectangle_closest_points(length: float, width: float) -> ClosestPoints:
    """Closest-point function of a filled ``length x width`` rectangle (a box's top face): the
    exact nearest surface point, for :func:`icp_se2` without a KD-tree."""
    hl, hw = 0.5 * float(length), 0.5 * float(width)

    def closest(local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.empty_like(local)
        c[:, 0] = np.clip(local[:, 0], -hl, hl)
        c[:, 1] = np.clip(local[:, 1], -hw, hw)
        return c, np.hypot(local[:, 0] - c[:, 0], local[:, 1] - c[:, 1])

    return closest


def icp_se2(model_tree: cKDTree | None, model_points: np.ndarray | None, data_xy: np.ndarray,
            init_pose: np.ndarray, iterations: int = 15, max_corr: float = 0.1,
            tol: float = 1e-4, closest: ClosestPoints | None = None) -> IcpResult:
    r"""Point-to-point ICP restricted to SE(2): refines the model's pose against data points.

    Data points are mapped into the model frame with the current pose, matched to their nearest
    model point (a KD-tree over the model), those farther than ``max_corr`` are dropped (clutter,
    hands, mixed depth at the edges), and the SE(2) increment :math:`\delta` is the Procrustes
    fit (:func:`rigid_fit_2d`) of the matched data onto their model points; the pose becomes
    :math:`x \leftarrow x \oplus \delta^{-1}`.

    Args:
        model_tree: KD-tree over ``model_points`` (unused with ``closest``).
        model_points: ``(M, 2)`` model points in the model frame (unused with ``closest``).
        data_xy: ``(N, 2)`` data points in the world frame.
        init_pose: Initial ``(x, y, theta)`` of the model in the world.
        iterations: Maximum iterations.
        max_corr: Correspondence gate, m.
        tol: Stop when the increment is below this (m and rad).
        closest: Optional exact closest-point function of the model surface (e.g.
            :func:`rectangle_closest_points`), used instead of the KD-tree.

    Returns:
        :class:`IcpResult`; the initial pose with ``inlier_fraction = 0`` when nothing matched.
    """
    pose = np.asarray(init_pose, dtype=float).copy()
    data = np.asarray(data_xy, dtype=float)
    data = data[np.all(np.isfinite(data), axis=1)]
    if len(data) < 3:
        return IcpResult(pose, float("inf"), 0.0, 0, False)
    converged = False
    it = 0
    rms = float("inf")
    frac = 0.0
    for it in range(1, iterations + 1):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        d = data - pose[:2]
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        if closest is not None:
            matched, dist = closest(local)
            ok = dist <= max_corr
        else:
            assert model_tree is not None and model_points is not None, "no model to match"
            dist, idx = model_tree.query(local, distance_upper_bound=max_corr)
            ok = np.isfinite(dist)
            matched = np.zeros_like(local)
            matched[ok] = model_points[idx[ok]]
        frac = float(ok.mean())
        if ok.sum() < 3:
            return IcpResult(pose, float("inf"), frac, it, False)
        rms = float(np.sqrt(np.mean(dist[ok] ** 2)))
        # Increment mapping the matched data (model frame) onto the model points.
        delta = rigid_fit_2d(local[ok], matched[ok])
        # local' = R_d local + t_d  =>  world pose' = pose * inverse(delta)
        cd, sd = np.cos(delta[2]), np.sin(delta[2])
        inv = np.array([-(cd * delta[0] + sd * delta[1]), -(-sd * delta[0] + cd * delta[1]), -delta[2]])
        new_xy = transform_points(pose, inv[None, :2])[0]
        pose = np.array([new_xy[0], new_xy[1], wrap_angle(pose[2] + inv[2])])
        if np.hypot(delta[0], delta[1]) < tol and abs(delta[2]) < tol:
            converged = True
            break
    return IcpResult(pose, rms, frac, it, converged)
