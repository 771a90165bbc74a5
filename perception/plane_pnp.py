"""Ground-plane PnP: a rectangle's ``(x, y, theta)`` from its corner keypoints in one view.

The rectangle (a tabletop of known size) lies in the horizontal plane ``z = h`` of known height,
so only 3 degrees of freedom remain: corner rays meet the plane, a 2D Procrustes fit of the
rectangle gives the start and the corner correspondence, then Levenberg-damped Gauss-Newton on
the corner reprojection error and on the distances of the projected edges to the fitted edge
lines (:func:`ground_plane_pnp`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from anticipate.geometry import fold_pi, rectangle_corners
from anticipate.perception.edge_lines import EdgeLine
from anticipate.perception.icp import rigid_fit_2d
from anticipate.perception.pointcloud import intersect_rays_with_plane
from anticipate.robot.interface import CameraIntrinsics

__all__ = ["PlanePnPResult", "visible_side_faces", "ground_plane_pnp"]


class _Projector:
    """Projection of ground-plane model points, with the camera transform computed once."""

    def __init__(self, intrinsics: CameraIntrinsics, camera_pose: np.ndarray) -> None:
        T = np.asarray(camera_pose, dtype=float)
        self.R = T[:3, :3].T
        self.t = -self.R @ T[:3, 3]
        self.f = np.array([intrinsics.fx, intrinsics.fy])
        self.c = np.array([intrinsics.cx, intrinsics.cy])

    def __call__(self, pose: np.ndarray, local: np.ndarray, z: float | np.ndarray) -> np.ndarray:
        """Pixels ``(N, 2)`` of the model points ``local`` ``(N, 2)`` at height ``z`` (one, or one
        per point) with the model at ``pose``; NaN for points behind the camera."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pts = np.empty((len(local), 3))
        pts[:, 0] = pose[0] + c * local[:, 0] - s * local[:, 1]
        pts[:, 1] = pose[1] + s * local[:, 0] + c * local[:, 1]
        pts[:, 2] = z
        pc = pts @ self.R.T + self.t
        zc = pc[:, 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.f * pc[:, :2] / zc + self.c
        uv[pc[:, 2] <= 1e-9] = np.nan
        return uv


@dataclass
class PlanePnPResult:
    """Outcome of :func:`ground_plane_pnp`.

    Attributes:
        pose: ``(x, y, theta)``, theta in [0, pi).
        rms_px: RMS reprojection error of the reliable corners, px.
        shift: Correspondence: model corner ``(i + shift) % 4`` is corner ``i`` below.
        ground: ``(4, 3)`` corner rays on the plane ``z = h``, counter-clockwise.
        corners_px: ``(4, 2)`` the corner pixels in that counter-clockwise order.
        reliable: ``(4,)`` the reliability flags in that order.
    """

    pose: np.ndarray
    rms_px: float
    shift: int
    ground: np.ndarray
    corners_px: np.ndarray
    reliable: np.ndarray


Residual = Callable[[np.ndarray], np.ndarray]
"""Residual vector of a pose ``(x, y, theta)``."""


def _gauss_newton(residual: Residual, pose: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Levenberg-damped Gauss-Newton over ``(x, y, theta)`` with a forward-difference Jacobian.

    .. math:: \delta = -\big(J^T J + \lambda \operatorname{diag}(J^T J)\big)^{-1} J^T r

    A step that lowers :math:`r^T r` is taken and :math:`\lambda` shrinks by 0.3; otherwise
    :math:`\lambda` grows tenfold.

    Returns:
        ``(pose, residual at pose)``.
    """
    lam = 1e-3
    r = residual(pose)
    cost = float(r @ r)
    steps = np.array([1e-4, 1e-4, 1e-5])
    for _ in range(iterations):
        J = np.empty((len(r), 3))
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = steps[k]
            J[:, k] = (residual(pose + dp) - r) / steps[k]
        H = J.T @ J
        g = J.T @ r
        try:
            delta = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), g)
        except np.linalg.LinAlgError:
            break
        cand = pose + delta
        r_new = residual(cand)
        c_new = float(r_new @ r_new)
        if c_new < cost:
            pose, r, cost = cand, r_new, c_new
            lam *= 0.3
            if np.abs(delta).max() < 1e-7:
                break
        else:
            lam *= 10.0
    return pose, r


def visible_side_faces(pose: np.ndarray, length: float, width: float, shift: int,
                       camera_position: np.ndarray) -> np.ndarray:
    """``(4,)`` bool per image edge: the camera sees the slab's side face below that edge.

    There the silhouette's edge is the slab's bottom edge (``thickness`` lower than the top).
    """
    model = np.roll(rectangle_corners(np.zeros(3), length, width), -shift, axis=0)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = model @ np.array([[c, s], [-s, c]]) + pose[:2]
    centre = pose[:2]
    out = np.zeros(4, bool)
    for k in range(4):
        a, b = world[k], world[(k + 1) % 4]
        mid = 0.5 * (a + b)
        n_out = mid - centre
        out[k] = float(n_out @ (np.asarray(camera_position)[:2] - mid)) > 0.0
    return out


def ground_plane_pnp(corners_px: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: np.ndarray,
                     length: float, width: float, height: float,
                     reliable: np.ndarray | None = None,
                     edge_lines: list[EdgeLine] | None = None, thickness: float = 0.0,
                     iterations: int = 10) -> PlanePnPResult | None:
    r"""PnP restricted to 3 DoF on the ground plane: the table pose from its corner keypoints.

    1. Each corner pixel's ray meets the plane ``z = height`` (the known tabletop height).
    2. The ground points are put counter-clockwise; the known rectangle's corners are fitted by 2D
       Procrustes (:func:`rigid_fit_2d`) for each of the 4 cyclic correspondences, over the
       reliable corners; the best fit gives the start and the correspondence.
    3. Gauss-Newton (Levenberg-damped, numeric Jacobian) on the pixel reprojection error of the
       reliable corners over ``x = (x, y, theta)``, with :math:`\pi` the camera projection and
       :math:`m_i` the model corners:

       .. math:: \min_x \sum_{i\ \mathrm{reliable}} \big\lVert \pi(T(x)\, m_i, h) - u_i \big\rVert^2

    4. With ``edge_lines``: Gauss-Newton on the distances of the model's projected edges (end
       points :math:`e_j`) to the fitted edge lines (point :math:`p_j`, normal :math:`n_j`; edges
       cut by the image border or occluded left out):

       .. math:: \min_x \sum_j \big(n_j \cdot (\pi(T(x)\, e_j, z_j) - p_j)\big)^2

       A tabletop slab of ``thickness`` shows its side faces on the edges facing the camera;
       there the silhouette is the slab's bottom edge, ``z_j = h - thickness``, which the model
       then uses (:func:`visible_side_faces`).

    Args:
        corners_px: ``(4, 2)`` corner pixels in polygon order.
        intrinsics, camera_pose: The camera (``camera_pose`` in the ground plane's frame).
        length, width, height: Known tabletop size and top-surface height.
        reliable: ``(4,)`` bool, which corners to trust (default all); at least 3, or 2 adjacent.
        edge_lines: The 4 fitted edge lines (edge i from corner i to i+1), optional.
        thickness: Tabletop slab thickness, m.
        iterations: Gauss-Newton iterations per stage.

    Returns:
        A :class:`PlanePnPResult` (theta folded into [0, pi)); None when the rays miss the plane
        or too few corners are reliable.
    """
    px = np.asarray(corners_px, dtype=float).reshape(4, 2)
    rel = np.ones(4, bool) if reliable is None else np.asarray(reliable, bool).copy()
    lines = list(edge_lines) if edge_lines is not None else None
    ground = intersect_rays_with_plane(px, intrinsics, camera_pose, height)
    if not np.all(np.isfinite(ground)):
        return None
    xy = ground[:, :2]
    signed = 0.5 * float(np.dot(xy[:, 0], np.roll(xy[:, 1], -1)) - np.dot(xy[:, 1], np.roll(xy[:, 0], -1)))
    if signed < 0:
        order = np.array([0, 3, 2, 1])
        px, xy, ground, rel = px[order], xy[order], ground[order], rel[order]
        if lines is not None:
            lines = [lines[k] for k in (3, 2, 1, 0)]
    n_rel = int(rel.sum())
    if n_rel < 2:
        return None
    if n_rel == 2:
        i = np.flatnonzero(rel)
        if (i[1] - i[0]) % 4 not in (1, 3):
            return None  # diagonal corners leave a mirror ambiguity
    model = rectangle_corners(np.zeros(3), length, width)
    best = None
    for shift in range(4):
        m = np.roll(model, -shift, axis=0)
        pose = rigid_fit_2d(m[rel], xy[rel])
        if not np.all(np.isfinite(pose)):
            continue
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pred = m @ np.array([[c, s], [-s, c]]) + pose[:2]
        err = float(np.sum((pred[rel] - xy[rel]) ** 2))
        if best is None or err < best[0]:
            best = (err, shift, pose)
    if best is None:
        return None
    _, shift, pose = best
    model_ccw = np.roll(model, -shift, axis=0)
    target = px[rel]
    proj = _Projector(intrinsics, camera_pose)

    def corner_residual(p: np.ndarray) -> np.ndarray:
        r = (proj(p, model_ccw[rel], height) - target).ravel()
        return np.where(np.isfinite(r), r, 1e3)

    pose, r = _gauss_newton(corner_residual, pose, iterations)
    rms = math.sqrt(float(r @ r) / max(1, len(target)))
    cam_pos = np.asarray(camera_pose, float)[:3, 3]
    side = np.zeros(4, bool)
    if lines is not None:
        use = [k for k in range(4) if lines[k].usable and (rel[k] or rel[(k + 1) % 4])]
        if len(use) >= 2:
            idx = np.array(use)
            ends_local = np.concatenate([model_ccw[idx], model_ccw[(idx + 1) % 4]])
            normals = np.array([lines[k].normal for k in use])
            normals = np.concatenate([normals, normals])
            points = np.array([lines[k].point for k in use])
            points = np.concatenate([points, points])
            for _ in range(2):  # the visible faces depend on the pose: settle them
                side = visible_side_faces(pose, length, width, shift, cam_pos) if thickness > 0 \
                    else np.zeros(4, bool)
                z_edge = np.where(side[idx], height - thickness, height)
                z_ends = np.concatenate([z_edge, z_edge])

                def line_residual(p: np.ndarray, z_ends: np.ndarray = z_ends) -> np.ndarray:
                    res = np.sum((proj(p, ends_local, z_ends) - points) * normals, axis=1)
                    return np.where(np.isfinite(res), res, 1e3)

                pose, r = _gauss_newton(line_residual, pose, iterations)
            rms = math.sqrt(float(r @ r) / max(1, len(r)))
    # corner heights for the side check: the silhouette corner lies on the lower edge where a
    # side face shows
    zc = np.array([height - 0.5 * thickness * (side[(k - 1) % 4] + side[k]) for k in range(4)])
    ground = np.array([intersect_rays_with_plane(px[k:k + 1], intrinsics, camera_pose, zc[k])[0]
                       for k in range(4)])
    out = np.array([pose[0], pose[1], fold_pi(pose[2])])
    return PlanePnPResult(out, rms, shift, ground, px, rel)
