"""The simulated keypoint detector of the external cameras: ground-truth 3D keypoints -> 2D views.

Each body's keypoints (a person's 17 COCO joints, markers on the robot) are projected into every
external camera with Gaussian pixel noise (``keypoint_pixel_noise``); a keypoint outside the image
or between the clipping planes' far side is not detected, and a camera that sees fewer than
:data:`MIN_VISIBLE_KEYPOINTS` of a body gives no view of it.

Occlusion test of a keypoint: the depth the camera would read at its pixel, obtained by a ray
cast from the optical centre toward the joint (what a full-resolution depth image reads there,
without rendering one); a hit on something other than the body itself nearer than the joint by
more than ``occlusion_tolerance`` hides the keypoint. That depth is also what the single-view
fallback of the triangulation uses. All bodies of an update are projected at once and cast in one
``rayTestBatch``, with the noise drawn in the order of separate detections (body, camera, then
keypoint): the same views as one body at a time.

Ground truth is read only here, to simulate the detector.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np
import pybullet as p

from anticipate.config import PerceptionConfig
from anticipate.perception.keypoint_views import KeypointView
from anticipate.sim.cameras import ExternalCamera

__all__ = [
    "MIN_VISIBLE_KEYPOINTS",
    "ROBOT_BASE_KEYPOINTS",
    "ROBOT_LINK_KEYPOINTS",
    "CameraRig",
    "camera_rig",
    "project_all",
    "KeypointDetector",
]

MIN_VISIBLE_KEYPOINTS = 3
"""A camera gives a view of a body when it sees at least this many of its keypoints."""

ROBOT_BASE_KEYPOINTS = np.array([
    [0.25, 0.0, 0.30], [0.10, 0.24, 0.30], [0.10, -0.24, 0.30],
    [-0.20, 0.17, 0.30], [-0.20, -0.17, 0.30],
])
"""Fixed keypoints on the base, in ``base_link`` (markers on the base's rim)."""

ROBOT_LINK_KEYPOINTS = ("torso_lift_link", "head_2_link", "head_camera_link",
                        "arm_left_1_link", "arm_right_1_link", "arm_left_4_link", "arm_right_4_link",
                        "gripper_left_link", "gripper_right_link")
"""Articulated keypoints: origins of these links (those the robot model has), placed by forward
kinematics of the joint configuration the robot reports (shoulders, elbows and grippers spread
the keypoints wider than the base: a better conditioned yaw)."""

_RAY_BATCH = 16000
"""Rays per ``rayTestBatch`` call."""


@dataclass(frozen=True)
class CameraRig:
    """Fixed cameras stacked for vectorised projection.

    Attributes:
        key: Identity of the cameras it was built from.
        R: ``(C, 3, 3)`` optical-frame rotations in ``map``.
        t: ``(C, 3)`` optical centres.
        t_list: ``t`` as nested lists (for PyBullet's ray casts).
        f: ``(C, 2)`` focal lengths ``(fx, fy)``.
        c: ``(C, 2)`` principal points ``(cx, cy)``.
        size: ``(C, 2)`` largest pixel coordinates ``(width - 1, height - 1)``.
        near: ``(C,)`` near planes.
        far: ``(C,)`` far planes.
    """

    key: tuple[int, ...]
    R: np.ndarray
    t: np.ndarray
    t_list: list[list[float]]
    f: np.ndarray
    c: np.ndarray
    size: np.ndarray
    near: np.ndarray
    far: np.ndarray


def camera_rig(cams: Sequence[ExternalCamera]) -> CameraRig:
    """The cameras ``cams`` stacked (see :class:`CameraRig`)."""
    R = np.array([np.asarray(c.pose, float)[:3, :3] for c in cams]).reshape(-1, 3, 3)
    t = np.array([np.asarray(c.pose, float)[:3, 3] for c in cams]).reshape(-1, 3)
    intr = [c.intrinsics for c in cams]
    return CameraRig(
        key=tuple(id(c) for c in cams), R=R, t=t, t_list=t.tolist(),
        f=np.array([[i.fx, i.fy] for i in intr], float).reshape(-1, 2),
        c=np.array([[i.cx, i.cy] for i in intr], float).reshape(-1, 2),
        size=np.array([[i.width - 1, i.height - 1] for i in intr], float).reshape(-1, 2),
        near=np.array([c.near for c in cams], float),
        far=np.array([c.far for c in cams], float),
    )


def project_all(rig: CameraRig, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(C, K, 2)`` pixels (NaN behind a camera), ``(C, K)`` depths and ``(C, K)`` "inside the
    image between the clipping planes" of ``(K, 3)`` points in every camera of ``rig`` (the same
    as :func:`anticipate.perception.pointcloud.project_points` per camera)."""
    local = np.einsum("ckj,cji->cki", pts[None, :, :] - rig.t[:, None, :], rig.R)
    z = local[:, :, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = rig.f[:, None, :] * local[:, :, :2] / z[:, :, None] + rig.c[:, None, :]
        uv[~(z > 1e-9)] = np.nan
        # (a NaN pixel fails the comparisons: inside implies finite)
        u, v = uv[:, :, 0], uv[:, :, 1]
        inside = ((z > rig.near[:, None]) & (z < rig.far[:, None]) & (u >= 0.0)
                  & (v >= 0.0) & (u <= rig.size[:, 0:1]) & (v <= rig.size[:, 1:2]))
    return uv, z, inside


class KeypointDetector:
    """Simulated 2D keypoint detections of bodies in the external cameras (see the module docstring).

    Args:
        client: PyBullet client id of the world (its ray casts).
        cfg: Perception parameters (``keypoint_pixel_noise``, ``occlusion_tolerance``).
        rng: Generator of the pixel noise.
    """

    def __init__(self, client: int, cfg: PerceptionConfig, rng: np.random.Generator) -> None:
        self.client = client
        self.cfg = cfg
        self.rng = rng
        self._rig: CameraRig | None = None

    def _camera_rig(self, cams: Sequence[ExternalCamera]) -> CameraRig:
        """The rig of ``cams``, built once per camera set (the cameras do not move)."""
        key = tuple(id(c) for c in cams)
        if self._rig is None or self._rig.key != key:
            self._rig = camera_rig(cams)
        return self._rig

    def detect(self, cams: Sequence[ExternalCamera], points_by_body: list[tuple[int, np.ndarray, str]],
               now: float) -> dict[str, list[KeypointView]]:
        """Projects each body's 3D keypoints into every camera with noise and occlusion.

        Args:
            cams: The external cameras.
            points_by_body: ``(body unique id, (K, 3) keypoints in map, hint)`` per body.
            now: Stamp of the views.

        Returns:
            ``{hint: [KeypointView per camera that sees at least 3 keypoints]}``.
        """
        out: dict[str, list[KeypointView]] = {hint: [] for _, _, hint in points_by_body}
        if not points_by_body:
            return out
        rig = self._camera_rig(cams)
        # every body's keypoints projected into every camera at once
        pts_all = [np.asarray(pts, dtype=float).reshape(-1, 3) for _, pts, _ in points_by_body]
        sizes = [len(pts) for pts in pts_all]
        offsets = np.cumsum([0] + sizes)
        all_pts = np.concatenate(pts_all) if len(pts_all) > 1 else pts_all[0]
        uv_all, _, inside_all = project_all(rig, all_pts)
        # (body, camera) pairs that see enough keypoints: one ray per keypoint inside the image,
        # ordered by body, camera, keypoint
        B, K = len(sizes), max(sizes)
        if min(sizes) == K:  # every body has K keypoints: (camera, body, keypoint) at once
            inside = inside_all.reshape(len(cams), B, K)
            counts = inside.sum(axis=2)  # (C, B)
            enough = (counts >= MIN_VISIBLE_KEYPOINTS).T  # (B, C)
            ray_b, ray_cam, ray_k = np.nonzero(inside.transpose(1, 0, 2) & enough[:, :, None])
            pair_b, pair_c = np.nonzero(enough)
            n_rays = counts.T[pair_b, pair_c]
        else:
            rays_b: list[np.ndarray] = []
            rays_cam: list[np.ndarray] = []
            rays_k: list[np.ndarray] = []
            pairs_b: list[np.ndarray] = []
            pairs_c: list[np.ndarray] = []
            rays_per_pair: list[np.ndarray] = []
            for bi in range(B):
                inside = inside_all[:, offsets[bi]:offsets[bi + 1]]
                n_in = inside.sum(axis=1)
                cs = np.flatnonzero(n_in >= MIN_VISIBLE_KEYPOINTS)
                ci, ki = np.nonzero(inside[cs])
                rays_b.append(np.full(len(ki), bi))
                rays_cam.append(cs[ci])
                rays_k.append(ki)
                pairs_b.append(np.full(len(cs), bi))
                pairs_c.append(cs)
                rays_per_pair.append(n_in[cs])
            ray_b, ray_cam, ray_k, pair_b, pair_c, n_rays = map(
                np.concatenate, (rays_b, rays_cam, rays_k, pairs_b, pairs_c, rays_per_pair))
        if not len(pair_b):
            return out
        ray_pt = offsets[ray_b] + ray_k
        owner = np.array([body for body, _, _ in points_by_body])[ray_b]
        frm = rig.t[ray_cam]  # the optical centres
        to = all_pts[ray_pt]
        centres, points = rig.t_list, all_pts.tolist()
        frm_l = [centres[c] for c in ray_cam.tolist()]
        to_l = [points[i] for i in ray_pt.tolist()]
        hits = []
        for s0 in range(0, len(frm_l), _RAY_BATCH):
            hits += p.rayTestBatch(frm_l[s0:s0 + _RAY_BATCH], to_l[s0:s0 + _RAY_BATCH],
                                   physicsClientId=self.client)
        hit_ids, _, fracs, hit_pos, _ = zip(*hits, strict=True)
        hit_id = np.array(hit_ids)
        no_hit = hit_id < 0
        # what the depth image reads: the hit, or the joint itself
        seen_at = np.fromiter(chain.from_iterable(hit_pos), float, 3 * len(hits)).reshape(-1, 3)
        seen_at[no_hit] = to[no_hit]
        d = to - frm
        length = np.sqrt((d * d).sum(axis=1))  # (np.linalg.norm's sum)
        tol = self.cfg.occlusion_tolerance
        visible = no_hit | (hit_id == owner) | ((1.0 - np.array(fracs)) * length <= tol)
        # depth along each camera's optical axis of what the ray reads
        depth_all = np.einsum("ij,ij->i", seen_at - frm, rig.R[ray_cam][:, :, 2])
        # the pairs that still see enough keypoints; their noise in one draw, in pair order
        pair_of_ray = np.repeat(np.arange(len(n_rays)), n_rays)
        n_vis = np.bincount(pair_of_ray[visible], minlength=len(n_rays))
        good = n_vis >= MIN_VISIBLE_KEYPOINTS
        if not good.any():
            return out
        kept = visible & good[pair_of_ray]
        noise = self.rng.normal(0.0, self.cfg.keypoint_pixel_noise, (int(kept.sum()), 2))
        slot = (np.cumsum(good) - 1)[pair_of_ray[kept]]
        noisy = np.full((int(good.sum()), K, 2), np.nan)
        depth = np.full((int(good.sum()), K), np.nan)
        noisy[slot, ray_k[kept]] = uv_all[ray_cam[kept], ray_pt[kept]] + noise
        depth[slot, ray_k[kept]] = depth_all[kept]
        for j, (bi, ci) in enumerate(zip(pair_b[good].tolist(), pair_c[good].tolist(), strict=True)):
            cam = cams[ci]
            hint = points_by_body[bi][2]
            out[hint].append(KeypointView(cam.name, cam.intrinsics, cam.pose, noisy[j, :sizes[bi]],
                                          depth[j, :sizes[bi]], now, hint=hint))
        return out
