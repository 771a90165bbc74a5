"""Multi-view triangulation of a person's keypoints (paper Sec. III-B, "Smart Edge Sensor Network").

The detections carry no identity across cameras: :func:`cluster_views` first groups the views of
one person by their rough depth-based 3D roots. :func:`triangulate_keypoints` then solves each
keypoint seen by two or more views by linear triangulation (DLT); a keypoint seen by one view is
back-projected with the depth at its pixel (:func:`~anticipate.perception.keypoint_views.backproject_keypoints`)
and counts as less certain. :func:`triangulate_batch` does the same for several persons at once
(:class:`~anticipate.perception.persons.PersonTracker` stacks a step's views once); per person
its points agree with :func:`triangulate_keypoints` to rounding. The result of one person at one
time is a :class:`TriangulatedPerson`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from anticipate.perception.keypoint_views import KeypointView, ViewBatch
from anticipate.scene import NUM_KEYPOINTS, ROOT_KEYPOINTS, person_root

__all__ = [
    "triangulate_batch",
    "triangulate_keypoints",
    "cluster_indices",
    "cluster_views",
    "TriangulatedPerson",
]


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


def triangulate_batch(batch: ViewBatch, clusters: list[np.ndarray]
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
    r"""Multi-view keypoints: DLT over the views seeing each keypoint, depth for single views.

    Per keypoint seen by two or more views :math:`v` (projection matrix :math:`P_v` with rows
    :math:`P_v^1, P_v^2, P_v^3`, pixel :math:`(u_v, w_v)`), the linear triangulation rows are
    solved in the least-squares sense for the inhomogeneous point :math:`X`:

    .. math:: \min_X \sum_v \frac{1}{d_v^2} \Big(\big\lVert (u_v P_v^3 - P_v^1) \tilde X \big\rVert^2
              + \big\lVert (w_v P_v^3 - P_v^2) \tilde X \big\rVert^2\Big),
              \qquad \tilde X = (X, 1)

    three times, the weights :math:`1 / d_v` from each view's depth :math:`d_v = P_v^3 \tilde X`
    of the previous estimate (1 at first), which turns the algebraic error into the pixel
    reprojection error (Hartley & Sturm); all keypoints are solved at once through their 3x3
    normal equations (and several persons at once by :func:`triangulate_batch`). Reweighting
    stops for a person once one of its keypoints lies behind a view.

    Returns:
        ``(points (K, 3), n_views (K,))``; NaN rows where no view (with depth) saw a keypoint.
    """
    if not views:
        return np.full((NUM_KEYPOINTS, 3), np.nan), np.zeros(NUM_KEYPOINTS, int)
    batch = ViewBatch(list(views))
    return triangulate_batch(batch, [np.arange(len(views))])[0]


def cluster_indices(batch: ViewBatch, gate: float) -> list[np.ndarray]:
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
    batch = ViewBatch(views)
    return [[views[i] for i in c] for c in cluster_indices(batch, gate)]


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
        hip_a, hip_b = ROOT_KEYPOINTS
        if kp.ndim == 2 and len(kp) > max(hip_a, hip_b):
            hips = kp[hip_a:hip_b + 1]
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
        """Both hips (every keypoint, for fewer than 13) seen by two or more views."""
        nv = self.n_views
        if len(nv) > 12:
            return bool(nv[11] >= 2 and nv[12] >= 2)
        return bool(np.all(nv >= 2))
