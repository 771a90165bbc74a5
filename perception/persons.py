"""Persons from the sensor network: multi-view 3D keypoints, tracks, root velocity.

Each external camera's detector gives, per person it sees, a :class:`KeypointView`: K pixel
keypoints (NaN where not detected) and the depth at those pixels. The backend here:

1. :func:`cluster_views` - groups the views of one person across cameras (the detections carry
   no identity across cameras): each view's rough 3D root from its depth, clustered by distance.
2. :func:`triangulate_keypoints` - per keypoint, linear triangulation (DLT) over the views that
   see it; a keypoint seen by one view only is back-projected with the depth at its pixel and
   counts as less certain.
3. :class:`PersonTracker` - association of the triangulated persons to tracks (Hungarian on the
   root distance, gated), a constant-velocity Kalman filter per track on the root
   ``(x, y, z, vx, vy, vz)`` (F and H built here) giving the root velocity and its covariance,
   coasting while unseen and dropped after ``track_lost_after`` seconds.
4. :func:`filter_outlier` - Algorithm 1, line 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from anticipate.config import Alg1Config, Config, PerceptionConfig
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scene import NUM_KEYPOINTS, ROOT_KEYPOINTS, Person, person_root
from anticipate.perception.pointcloud import projection_matrix
from anticipate.perception.tracking import cv_measurement, cv_process_noise, cv_transition

__all__ = [
    "KeypointView",
    "backproject_keypoints",
    "triangulate_keypoints",
    "cluster_views",
    "TriangulatedPerson",
    "PersonTrack",
    "PersonTracker",
    "filter_outlier",
]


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
        return np.all(np.isfinite(self.keypoints_px), axis=1)


_PROJECTION_CACHE: dict[tuple, np.ndarray] = {}
_PROJECTION_CACHE_SIZE = 256


def _projection(view: KeypointView) -> np.ndarray:
    """The view's ``(3, 4)`` projection matrix, cached per camera pose and intrinsics (the
    external cameras do not move: the same few matrices serve every update)."""
    T = np.asarray(view.camera_pose, dtype=float)
    i = view.intrinsics
    key = (T.tobytes(), i.fx, i.fy, i.cx, i.cy)
    P = _PROJECTION_CACHE.get(key)
    if P is None:
        if len(_PROJECTION_CACHE) >= _PROJECTION_CACHE_SIZE:
            _PROJECTION_CACHE.clear()
        P = projection_matrix(i, T)
        _PROJECTION_CACHE[key] = P
    return P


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


def triangulate_keypoints(views: list[KeypointView]) -> tuple[np.ndarray, np.ndarray]:
    """Multi-view keypoints: DLT over the views seeing each keypoint, depth for single views.

    Per keypoint seen by two or more views, the linear triangulation ``u P3 - P1, v P3 - P2``
    rows of those views are solved in the least-squares sense for the inhomogeneous point,
    iteratively reweighted by each view's depth of the current estimate, which turns the
    algebraic error into the pixel reprojection error (Hartley & Sturm); all keypoints are
    solved at once through their 3x3 normal equations.

    Returns:
        ``(points (K, 3), n_views (K,))``; NaN rows where no view (with depth) saw a keypoint.
    """
    if not views:
        return np.full((NUM_KEYPOINTS, 3), np.nan), np.zeros(NUM_KEYPOINTS, int)
    K = len(views[0].keypoints_px)
    Ps = np.stack([_projection(v) for v in views])  # (V, 3, 4)
    px = np.stack([np.asarray(v.keypoints_px, float) for v in views])  # (V, K, 2)
    seen = np.isfinite(px[..., 0]) & np.isfinite(px[..., 1])  # (V, K)
    n_views = seen.sum(axis=0)
    out = np.full((K, 3), np.nan)
    multi = np.flatnonzero(n_views >= 2)
    if len(multi):
        uv = np.nan_to_num(px[:, multi])  # (V, M, 2)
        vis = seen[:, multi]  # (V, M)
        # rows u P3 - P1 and v P3 - P2 per view: (V, M, 2, 4); views that miss get zero rows
        A = uv[..., None] * Ps[:, None, None, 2, :] - Ps[:, None, :2, :]
        A = A.transpose(1, 0, 2, 3).reshape(len(multi), -1, 4)  # (M, 2V, 4)
        vis_m = vis.T  # (M, V)
        w = np.repeat(vis_m, 2, axis=1).astype(float)  # rows of views that miss weigh 0
        X = np.full((len(multi), 3), np.nan)
        for _ in range(3):
            Aw = A * w[:, :, None]
            M3 = Aw[:, :, :3]
            N = np.matmul(M3.transpose(0, 2, 1), M3)
            b = -np.matmul(M3.transpose(0, 2, 1), Aw[:, :, 3:])
            try:
                X = np.linalg.solve(N, b)[:, :, 0]
            except np.linalg.LinAlgError:  # a degenerate keypoint (parallel rays): least squares
                X = np.matmul(np.linalg.pinv(N), b)[:, :, 0]
            depth = X @ Ps[:, 2, :3].T + Ps[:, 2, 3][None, :]  # (M, V)
            dv = depth[vis_m]
            if not np.all(np.isfinite(dv)) or np.any(dv <= 1e-6):
                break
            w = np.repeat(np.where(vis_m, 1.0 / np.where(vis_m, depth, 1.0), 0.0), 2, axis=1)
        out[multi] = X
    single = np.flatnonzero(n_views == 1)
    if len(single):
        for vi, v in enumerate(views):
            ks = single[seen[vi, single]]
            if len(ks):
                out[ks] = backproject_keypoints(v, ks)[ks]
    n_views = np.where(np.all(np.isfinite(out), axis=1), n_views, 0)
    return out, n_views


_HIPS = np.array(ROOT_KEYPOINTS)


def _view_root(view: KeypointView) -> np.ndarray:
    """The view's rough 3D root from its depth: the hips when both have depth, else the mean
    of every keypoint with depth (as :func:`person_root` of the full back-projection)."""
    px = np.asarray(view.keypoints_px, dtype=float)
    d = np.asarray(view.depth, dtype=float)
    if px.ndim == 2 and len(px) > _HIPS.max() and d.shape == px.shape[:1]:
        (u1, v1), (u2, v2) = px[_HIPS[0]], px[_HIPS[1]]
        d1, d2 = float(d[_HIPS[0]]), float(d[_HIPS[1]])
        if d1 > 0 and d2 > 0 and math.isfinite(u1 + v1 + u2 + v2 + d1 + d2):
            i = view.intrinsics
            T = np.asarray(view.camera_pose, dtype=float)
            local = np.array([0.5 * ((u1 - i.cx) * d1 + (u2 - i.cx) * d2) / i.fx,
                              0.5 * ((v1 - i.cy) * d1 + (v2 - i.cy) * d2) / i.fy,
                              0.5 * (d1 + d2)])
            return T[:3, :3] @ local + T[:3, 3]
    return person_root(backproject_keypoints(view))


def cluster_views(views: list[KeypointView], gate: float = 0.6) -> list[list[KeypointView]]:
    """Groups one person's views across cameras by their depth-based 3D roots.

    Greedy: each view joins the nearest cluster within ``gate`` (distance on the ground plane to
    the mean root of its views) that has no view of the same camera yet, else starts a cluster.
    Views without any keypoint depth cannot be placed and are dropped.
    """
    items = []
    for v in views:
        if v is None:
            continue
        n_valid = int(np.count_nonzero(v.valid))
        if n_valid == 0:
            continue
        r = _view_root(v)
        if np.all(np.isfinite(r)):
            items.append((n_valid, v, float(r[0]), float(r[1])))
    items.sort(key=lambda t: -t[0])
    # per cluster: [views, sum x, sum y, cameras]
    clusters: list[list] = []
    for _, v, x, y in items:
        best, best_d = None, gate
        for cl in clusters:
            if v.camera in cl[3]:
                continue
            n = len(cl[0])
            d = math.hypot(cl[1] / n - x, cl[2] / n - y)
            if d <= best_d:
                best, best_d = cl, d
        if best is None:
            clusters.append([[v], x, y, {v.camera}])
        else:
            best[0].append(v)
            best[1] += x
            best[2] += y
            best[3].add(v.camera)
    return [c[0] for c in clusters]


@dataclass
class TriangulatedPerson:
    """A person's keypoints at one time, from one or more views.

    Attributes:
        keypoints: ``(K, 3)`` in ``map``, NaN rows unseen.
        n_views: ``(K,)`` views per keypoint.
        stamp: Time.
        hint: Identity the simulated detector knew.
        sigma: Expected std of :attr:`track_point` from the views' pixel noise, m (NaN unknown).
    """

    keypoints: np.ndarray
    n_views: np.ndarray
    stamp: float
    hint: str | None = None
    sigma: float = float("nan")

    @cached_property
    def root(self) -> np.ndarray:
        """The hip centre (computed once: the keypoints are not changed after triangulation)."""
        return person_root(self.keypoints)

    @cached_property
    def track_point(self) -> np.ndarray:
        """The point the Kalman filter measures: the root (hip centre) height, and on the ground
        plane the mean of the hip and shoulder centres - an upright torso's centre line, half
        the noise of the hips alone (NaN-tolerant: the root where shoulders are missing)."""
        root = self.root
        kp = self.keypoints
        if len(kp) > 12:
            sh = kp[[5, 6]]
            hips = kp[[11, 12]]
            if np.all(np.isfinite(sh)) and np.all(np.isfinite(hips)):
                xy = 0.5 * (sh.mean(axis=0)[:2] + hips.mean(axis=0)[:2])
                return np.array([xy[0], xy[1], root[2]])
        return root

    @property
    def multi_view(self) -> bool:
        hips = self.n_views[[11, 12]] if len(self.n_views) > 12 else self.n_views
        return bool(np.all(hips >= 2))


@dataclass
class PersonTrack:
    """A tracked person: the latest keypoints and a CV Kalman filter on the root."""

    track_id: int
    kf: KalmanFilter
    keypoints: np.ndarray
    keypoints_root: np.ndarray
    last_update: float
    last_predict: float
    hits: int = 1
    confirmed: bool = False
    hint: str | None = None

    def predicted_root(self) -> np.ndarray:
        return self.kf.x[:3, 0].copy()

    def to_person(self, stamp: float) -> Person:
        # coasting: the last keypoints move with the filtered track point
        shift = self.kf.x[:3, 0] - self.keypoints_root
        if not np.all(np.isfinite(shift)):
            shift = np.zeros(3)
        return Person(track_id=self.track_id, keypoints=self.keypoints + shift,
                      velocity=self.kf.x[3:, 0].copy(), stamp=stamp,
                      velocity_cov=np.array(self.kf.P[3:, 3:]),
                      position_cov=np.array(self.kf.P[:3, :3]))


class PersonTracker:
    """Tracks of persons from per-camera keypoint views (see the module docstring).

    Args:
        cfg: ``person_max_gate`` (association gate), ``track_lost_after``,
            ``track_confirm_hits``.
        accel_noise: White-acceleration process noise of the CV model, (m/s^2)^2 / Hz.
        sigma_multi: Root measurement std from >= 2 views when the views' noise is unknown, m.
        sigma_single: Root measurement std from one view with depth, m.
        pixel_noise: Detector pixel noise std (default ``cfg.keypoint_pixel_noise``): the
            measurement std of a multi-view root is derived from it and the views' distances.
    """

    def __init__(self, cfg: PerceptionConfig, accel_noise: float = 0.5,
                 sigma_multi: float = 0.03, sigma_single: float = 0.10,
                 pixel_noise: float | None = None):
        self.cfg = cfg
        self.pixel_noise = cfg.keypoint_pixel_noise if pixel_noise is None else pixel_noise
        self.accel_noise = accel_noise
        self.sigma_multi = sigma_multi
        self.sigma_single = sigma_single
        self.tracks: list[PersonTrack] = []
        self._next_id = 1
        self._models: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _predict(self, t: PersonTrack, now: float) -> None:
        dt = now - t.last_predict
        if dt <= 0:
            return
        key = round(dt, 9)
        model = self._models.get(key)
        if model is None:  # the person rate is fixed: a few step lengths cover every update
            if len(self._models) > 64:
                self._models.clear()
            model = self._models[key] = (cv_transition(3, dt), cv_process_noise(3, dt, self.accel_noise))
        t.kf.F, t.kf.Q = model
        t.kf.predict()
        t.last_predict = now

    def _sigma(self, p: TriangulatedPerson) -> float:
        if not p.multi_view:
            return self.sigma_single
        if np.isfinite(p.sigma):
            return float(np.clip(p.sigma, 0.015, self.sigma_single))
        return self.sigma_multi

    def _new(self, p: TriangulatedPerson, now: float) -> PersonTrack:
        kf = KalmanFilter(dim_x=6, dim_z=3)
        root = p.track_point
        kf.x = np.concatenate([root, np.zeros(3)]).reshape(6, 1)
        s = self._sigma(p)
        kf.P = np.diag([s ** 2] * 3 + [1.0] * 3)
        kf.H = cv_measurement(3)
        t = PersonTrack(track_id=self._next_id, kf=kf, keypoints=p.keypoints.copy(),
                        keypoints_root=root.copy(), last_update=now, last_predict=now,
                        hint=p.hint)
        t.confirmed = t.hits >= self.cfg.track_confirm_hits
        self._next_id += 1
        return t

    def _multiview_sigma(self, views: list[KeypointView], point: np.ndarray) -> float:
        """Std of a triangulated torso point: per view ``noise_px * distance / f``, combined over
        the views (the depth direction is worse conditioned than the lateral ones; averaging the
        four torso keypoints does not make up for it, so no further reduction)."""
        if not views:
            return float("nan")
        centres = np.array([np.asarray(v.camera_pose, float)[:3, 3] for v in views])
        focal = np.array([max(1e-6, 0.5 * (v.intrinsics.fx + v.intrinsics.fy)) for v in views])
        s = self.pixel_noise * np.linalg.norm(centres - point, axis=1) / focal
        inv = float(np.sum(1.0 / np.maximum(s, 1e-4) ** 2))
        return 1.0 / math.sqrt(inv) if inv > 0 else float("nan")

    def update(self, views: list[KeypointView], now: float) -> list[TriangulatedPerson]:
        """One step: cluster views, triangulate, associate, filter; drops tracks unseen too long.

        Returns:
            The triangulated persons of this step (for diagnostics and benchmarks).
        """
        people: list[TriangulatedPerson] = []
        for cl in cluster_views([v for v in views if v is not None]):
            kp, nv = triangulate_keypoints(cl)
            tp = TriangulatedPerson(kp, nv, now, hint=next((v.hint for v in cl if v.hint), None))
            if np.all(np.isfinite(tp.root)):
                tp.sigma = self._multiview_sigma(cl, tp.root)
                people.append(tp)
        for t in self.tracks:
            self._predict(t, now)
        matched_t, matched_p = set(), set()
        if self.tracks and people:
            cost = np.full((len(self.tracks), len(people)), 1e6)
            for i, t in enumerate(self.tracks):
                for j, p in enumerate(people):
                    d = float(np.linalg.norm(t.predicted_root()[:2] - p.root[:2]))
                    if d <= self.cfg.person_max_gate:
                        cost[i, j] = d
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols):
                if cost[i, j] >= 1e6:
                    continue
                t, p = self.tracks[i], people[j]
                s = self._sigma(p)
                t.kf.R = np.eye(3) * s ** 2
                root = p.track_point
                dt = now - t.last_update
                t.kf.update(root.reshape(3, 1))
                if t.hits == 1 and dt > 1e-3:
                    # two-point start: the first velocity is the finite difference
                    t.kf.x[3:, 0] = (root - t.keypoints_root) / dt
                    t.kf.x[:3, 0] = root
                    var = min(1.0, 2.0 * s ** 2 / dt ** 2)
                    t.kf.P = np.diag([s ** 2] * 3 + [var] * 3)
                t.keypoints = p.keypoints.copy()
                t.keypoints_root = root.copy()
                t.last_update = now
                t.hits += 1
                t.confirmed = t.confirmed or t.hits >= self.cfg.track_confirm_hits
                matched_t.add(i)
                matched_p.add(j)
        self.tracks = [t for t in self.tracks if now - t.last_update <= self.cfg.track_lost_after]
        for j, p in enumerate(people):
            if j not in matched_p:
                self.tracks.append(self._new(p, now))
        return people

    def persons(self, now: float, include_tentative: bool = False) -> list[Person]:
        """The confirmed tracks as :class:`Person` (coasting ones predicted to ``now``)."""
        out = []
        for t in self.tracks:
            if not (t.confirmed or include_tentative):
                continue
            self._predict(t, now)
            out.append(t.to_person(now))
        return out


def filter_outlier(persons: list[Person], robot_pose, cfg: Config | Alg1Config) -> list[Person]:
    """Algorithm 1, line 2: drops tracks out of range or with too few keypoints.

    A person is kept when its root (hip centre) lies within ``max_range`` of the robot (on the
    ground plane) and at least ``min_keypoint_fraction`` of its keypoints are valid.

    Args:
        persons: Tracked persons in ``map``.
        robot_pose: ``(x, y, theta)`` of the robot in ``map``.
        cfg: The full :class:`Config` or its :class:`Alg1Config`.
    """
    a = cfg.alg1 if isinstance(cfg, Config) else cfg
    rp = np.asarray(robot_pose, dtype=float)[:2]
    out = []
    for p in persons:
        kp = np.asarray(p.keypoints, dtype=float)
        if kp.ndim != 2 or len(kp) == 0:
            continue
        if p.num_valid_keypoints < a.min_keypoint_fraction * len(kp):
            continue
        root = p.root
        if not np.all(np.isfinite(root)):
            continue
        if float(np.hypot(root[0] - rp[0], root[1] - rp[1])) > a.max_range:
            continue
        out.append(p)
    return out
