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

:meth:`PersonTracker.update` stacks a step's views once (pixels, depths, the cached geometry of
each camera) and triangulates the keypoints of all persons in one batch of 3x3 normal equations;
the points agree with :func:`triangulate_keypoints` person by person to rounding (the batch's
sums have zero terms for the views a person lacks, ~1e-13 m).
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
from anticipate.perception.tracking import CV3_MEASUREMENT, CVPredictor, kf_update_many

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


_GEOMETRY_CACHE: dict[tuple, "_ViewGeometry"] = {}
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


class _ViewBatch:
    """Views stacked for vectorised work: pixels ``px (V, K, 2)`` and ``depth (V, K)`` (NaN
    padded to the longest view), per-view geometry ``P (V, 3, 4)``, ``R (V, 3, 3)``,
    ``t (V, 3)``, ``intr (V, 4)``, each view's own keypoint count ``k (V,)`` and
    ``seen (V, K)`` (both pixel coordinates finite)."""

    def __init__(self, views: list[KeypointView]):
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
            for i, (a, d) in enumerate(zip(pxs, ds)):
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
        if K > _HIPS.max():
            hips_ok = ok[:, _HIPS[0]] & ok[:, _HIPS[1]]
            if hips_ok.any():
                out[hips_ok] = 0.5 * (pts[hips_ok, _HIPS[0]] + pts[hips_ok, _HIPS[1]])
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


def _solve_normal(N: np.ndarray, b: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """``(M, 3)`` solutions of the ``(M, 3, 3)`` systems ``N X = b``; should one be singular
    (parallel rays), each group (person) with a singular system is solved in the least-squares
    sense instead, as a whole."""
    try:
        return np.linalg.solve(N, b)[:, :, 0]
    except np.linalg.LinAlgError:
        X = np.empty((len(N), 3))
        for gi in np.unique(groups):
            r = np.flatnonzero(groups == gi)
            try:
                X[r] = np.linalg.solve(N[r], b[r])[:, :, 0]
            except np.linalg.LinAlgError:
                X[r] = np.matmul(np.linalg.pinv(N[r]), b[r])[:, :, 0]
        return X


def _triangulate_batch(batch: _ViewBatch, clusters: list[np.ndarray]
                       ) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`triangulate_keypoints` of several persons at once: ``clusters`` are index arrays
    into ``batch``'s views (one person each). All keypoints of all persons are solved together:
    the views of each person are padded to the largest cluster with views that see nothing
    (zero-weight rows), and the reweighting stops per person exactly where it would for that
    person alone."""
    C = len(clusters)
    K = batch.px.shape[1]
    Vmax = max((len(c) for c in clusters), default=0)
    if C == 0 or Vmax == 0 or K == 0:
        return [(np.full((NUM_KEYPOINTS, 3), np.nan), np.zeros(NUM_KEYPOINTS, int)) for _ in clusters]
    slot = np.full((C, Vmax), -1, dtype=int)  # view index per (person, slot); -1: padding
    for ci, c in enumerate(clusters):
        slot[ci, :len(c)] = c
    pad = slot < 0
    slot_v = np.where(pad, 0, slot)
    seen = batch.seen[slot_v] & ~pad[:, :, None]  # (C, Vmax, K)
    n_views = seen.sum(axis=1)  # (C, K)
    out = np.full((C, K, 3), np.nan)
    mc, mk = np.nonzero(n_views >= 2)
    if len(mc):
        M = len(mc)
        vis = seen[mc, :, mk]  # (M, Vmax)
        views_m = slot_v[mc]  # (M, Vmax)
        uv = np.where(vis[:, :, None], batch.px[views_m, mk[:, None]], 0.0)  # (M, Vmax, 2)
        Ps = batch.P[views_m]  # (M, Vmax, 3, 4)
        active = np.ones(C, bool)
        one_person = C == 1
        P3one = batch.P[slot_v[0], 2, :]  # (Vmax, 4) the third rows of the first person's views
        # rows u P3 - P1 and v P3 - P2 per view: (M, Vmax, 2, 4); views that miss weigh 0
        A = uv[..., None] * Ps[:, :, 2:3, :] - Ps[:, :, :2, :]
        P3 = Ps[:, :, 2, :]  # (M, Vmax, 4)
        w = vis.astype(float)  # per view
        X = np.full((M, 3), np.nan)
        rows = None  # all rows (every person still reweighted), else their indices
        for _ in range(3):
            if rows is None:
                Aw = (A * w[:, :, None, None]).reshape(M, 2 * Vmax, 4)
                groups, P3r, vr = mc, P3, vis
            else:
                Aw = (A[rows] * w[rows][:, :, None, None]).reshape(len(rows), 2 * Vmax, 4)
                groups, P3r, vr = mc[rows], P3[rows], vis[rows]
            M3t = Aw[:, :, :3].transpose(0, 2, 1)
            if one_person:  # (the products of one person's own triangulation)
                N, b = np.matmul(M3t, Aw[:, :, :3]), -np.matmul(M3t, Aw[:, :, 3:])
            else:
                NB = np.matmul(M3t, Aw)  # [N | -b] in one product
                N, b = NB[:, :, :3], -NB[:, :, 3:]
            Xr = _solve_normal(N, b, groups)
            if one_person:  # every row has the same views: one product (as for one person)
                depth = Xr @ P3one[:, :3].T + P3one[:, 3][None, :]
            else:
                depth = np.matmul(P3r[:, :, :3], Xr[:, :, None])[:, :, 0] + P3r[:, :, 3]
            if rows is None:
                X = Xr
            else:
                X[rows] = Xr
            bad = (vr & ~(np.isfinite(depth) & (depth > 1e-6))).any(axis=1)
            if bad.any():  # a person with a keypoint behind a view stops reweighting
                active[groups[bad]] = False
                keep = active[groups]
                rows = np.flatnonzero(keep) if rows is None else rows[keep]
                depth, vr = depth[keep], vr[keep]
                if not len(rows):
                    break
            wr = np.where(vr, 1.0 / np.where(vr, depth, 1.0), 0.0)
            if rows is None:
                w = wr
            else:
                w[rows] = wr
        out[mc, mk] = X
    sc, sk = np.nonzero(n_views == 1)
    if len(sc):  # a keypoint seen by one view: back-projected with the depth at its pixel
        sv = slot_v[sc, np.argmax(seen[sc, :, sk], axis=1)]
        out[sc, sk] = batch.points[sv, sk]
    n_views = np.where(np.isfinite(out).all(axis=2), n_views, 0)
    result = []
    for ci, c in enumerate(clusters):
        k = int(batch.k[c[0]]) if len(c) else NUM_KEYPOINTS
        if not len(c):
            result.append((np.full((k, 3), np.nan), np.zeros(k, int)))
        else:
            result.append((out[ci, :k], n_views[ci, :k]))
    return result


def triangulate_keypoints(views: list[KeypointView]) -> tuple[np.ndarray, np.ndarray]:
    """Multi-view keypoints: DLT over the views seeing each keypoint, depth for single views.

    Per keypoint seen by two or more views, the linear triangulation ``u P3 - P1, v P3 - P2``
    rows of those views are solved in the least-squares sense for the inhomogeneous point,
    iteratively reweighted by each view's depth of the current estimate, which turns the
    algebraic error into the pixel reprojection error (Hartley & Sturm); all keypoints are
    solved at once through their 3x3 normal equations (and several persons at once by
    :meth:`PersonTracker.update`).

    Returns:
        ``(points (K, 3), n_views (K,))``; NaN rows where no view (with depth) saw a keypoint.
    """
    if not views:
        return np.full((NUM_KEYPOINTS, 3), np.nan), np.zeros(NUM_KEYPOINTS, int)
    batch = _ViewBatch(list(views))
    return _triangulate_batch(batch, [np.arange(len(views))])[0]


_HIPS = np.array(ROOT_KEYPOINTS)


def _cluster_indices(batch: _ViewBatch, gate: float) -> list[np.ndarray]:
    """:func:`cluster_views` on a batch: index arrays of the views of each person."""
    if not len(batch.views):
        return []
    n_valid = batch.seen.sum(axis=1)
    roots = batch.roots()
    placed = (n_valid > 0) & np.isfinite(roots).all(axis=1)
    counts = n_valid.tolist()
    order = sorted(np.flatnonzero(placed).tolist(), key=lambda i: -counts[i])
    xs, ys = roots[:, 0].tolist(), roots[:, 1].tolist()
    cams = [v.camera for v in batch.views]
    # per cluster: [view indices, sum x, sum y, cameras]
    clusters: list[list] = []
    for i in order:
        x, y, cam = xs[i], ys[i], cams[i]
        best, best_d = None, gate
        for cl in clusters:
            if cam in cl[3]:
                continue
            n = len(cl[0])
            d = math.hypot(cl[1] / n - x, cl[2] / n - y)
            if d <= best_d:
                best, best_d = cl, d
        if best is None:
            clusters.append([[i], x, y, {cam}])
        else:
            best[0].append(i)
            best[1] += x
            best[2] += y
            best[3].add(cam)
    return [np.array(c[0], dtype=int) for c in clusters]


def cluster_views(views: list[KeypointView], gate: float = 0.6) -> list[list[KeypointView]]:
    """Groups one person's views across cameras by their depth-based 3D roots.

    Greedy: each view joins the nearest cluster within ``gate`` (distance on the ground plane to
    the mean root of its views) that has no view of the same camera yet, else starts a cluster.
    Views without any keypoint depth cannot be placed and are dropped.
    """
    views = [v for v in views if v is not None]
    batch = _ViewBatch(views)
    return [[views[i] for i in c] for c in _cluster_indices(batch, gate)]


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
        """The hip centre (computed once: the keypoints are not changed after triangulation;
        :func:`person_root`)."""
        kp = self.keypoints
        if kp.ndim == 2 and len(kp) > _HIPS.max():
            hips = kp[_HIPS[0]:_HIPS[1] + 1]
            if np.isfinite(hips).all():
                return (hips[0] + hips[1]) / 2.0  # the hips' mean
        return person_root(kp)

    @cached_property
    def track_point(self) -> np.ndarray:
        """The point the Kalman filter measures: the root (hip centre) height, and on the ground
        plane the mean of the hip and shoulder centres - an upright torso's centre line, half
        the noise of the hips alone (NaN-tolerant: the root where shoulders are missing)."""
        root = self.root
        kp = self.keypoints
        if len(kp) > 12:
            torso = kp[[5, 6, 11, 12]]  # the shoulders and hips
            if np.isfinite(torso).all():
                (sx0, sy0, _), (sx1, sy1, _), (hx0, hy0, _), (hx1, hy1, _) = torso.tolist()
                # the mean of the shoulder centre and the hip centre, in that order
                return np.array([0.5 * ((sx0 + sx1) / 2.0 + (hx0 + hx1) / 2.0),
                                 0.5 * ((sy0 + sy1) / 2.0 + (hy0 + hy1) / 2.0), root[2]])
        return root

    @property
    def multi_view(self) -> bool:
        nv = self.n_views
        if len(nv) > 12:
            return bool(nv[11] >= 2 and nv[12] >= 2)
        return bool(np.all(nv >= 2))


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
        self._predictor = CVPredictor(3, accel_noise)

    def _predict(self, t: PersonTrack, now: float) -> None:
        dt = now - t.last_predict
        if dt <= 0:
            return
        self._predictor.predict(t.kf, dt)
        t.last_predict = now

    def _sigma(self, p: TriangulatedPerson) -> float:
        if not p.multi_view:
            return self.sigma_single
        if math.isfinite(p.sigma):
            return float(min(max(p.sigma, 0.015), self.sigma_single))
        return self.sigma_multi

    def _new(self, p: TriangulatedPerson, now: float) -> PersonTrack:
        kf = KalmanFilter(dim_x=6, dim_z=3)
        root = p.track_point
        kf.x = np.concatenate([root, np.zeros(3)]).reshape(6, 1)
        s = self._sigma(p)
        kf.P = np.diag([s ** 2] * 3 + [1.0] * 3)
        kf.H = CV3_MEASUREMENT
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
        centres = np.array([np.asarray(v.camera_pose, float)[:3, 3] for v in views]).reshape(-1, 3)
        focal = np.array([0.5 * (v.intrinsics.fx + v.intrinsics.fy) for v in views], dtype=float)
        return self._combined_sigma(centres, focal, point)

    def _batch_sigma(self, batch: _ViewBatch, views: np.ndarray, point: np.ndarray) -> float:
        """:meth:`_multiview_sigma` of the views ``views`` (indices) of ``batch``."""
        return self._combined_sigma(batch.t[views], 0.5 * (batch.intr[views, 0] + batch.intr[views, 1]),
                                    point)

    def _combined_sigma(self, centres: np.ndarray, focal: np.ndarray, point: np.ndarray) -> float:
        """The torso point's std from the views' optical centres ``(V, 3)`` and focal lengths."""
        if len(centres) == 0:
            return float("nan")
        s = self.pixel_noise * np.linalg.norm(centres - point, axis=1) / np.maximum(focal, 1e-6)
        inv = float(np.sum(1.0 / np.maximum(s, 1e-4) ** 2))
        return 1.0 / math.sqrt(inv) if inv > 0 else float("nan")

    def update(self, views: list[KeypointView], now: float) -> list[TriangulatedPerson]:
        """One step: cluster views, triangulate, associate, filter; drops tracks unseen too long.

        Returns:
            The triangulated persons of this step (for diagnostics and benchmarks).
        """
        people: list[TriangulatedPerson] = []
        views = [v for v in views if v is not None]
        batch = _ViewBatch(views)
        clusters = _cluster_indices(batch, 0.6)
        for cl, (kp, nv) in zip(clusters, _triangulate_batch(batch, clusters)):
            tp = TriangulatedPerson(kp, nv, now,
                                    hint=next((views[i].hint for i in cl if views[i].hint), None))
            if np.isfinite(tp.root).all():
                tp.sigma = self._batch_sigma(batch, cl, tp.root)
                people.append(tp)
        for t in self.tracks:
            self._predict(t, now)
        matched_t, matched_p = set(), set()
        if self.tracks and people:
            cost = np.full((len(self.tracks), len(people)), 1e6)
            gate = self.cfg.person_max_gate
            roots = [p.root[:2] for p in people]
            for i, t in enumerate(self.tracks):
                predicted = t.kf.x[:2, 0]
                for j, r in enumerate(roots):
                    diff = predicted - r
                    d = math.sqrt(diff.dot(diff))  # (as np.linalg.norm)
                    if d <= gate:
                        cost[i, j] = d
            rows, cols = linear_sum_assignment(cost)
            pairs = [(i, j) for i, j in zip(rows.tolist(), cols.tolist()) if cost[i, j] < 1e6]
            sigmas = [self._sigma(people[j]) for _, j in pairs]
            for (i, j), s in zip(pairs, sigmas):
                self.tracks[i].kf.R = np.eye(3) * s ** 2
            kf_update_many([self.tracks[i].kf for i, _ in pairs],
                            [people[j].track_point.reshape(3, 1) for _, j in pairs])
            for (i, j), s in zip(pairs, sigmas):
                t, p = self.tracks[i], people[j]
                root = p.track_point
                dt = now - t.last_update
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
