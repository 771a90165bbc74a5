"""Multi-view person keypoints (perception/keypoint_views.py, triangulation.py), tracks and
Algorithm 1's filter (perception/persons.py)."""

import numpy as np
from filterpy.kalman import KalmanFilter

from _perception_synth import default_intrinsics, look_at_pose
from anticipate.config import PerceptionConfig
from anticipate.perception.keypoint_views import KeypointView, ViewBatch, backproject_keypoints
from anticipate.perception.persons import PersonTracker
from anticipate.perception.pointcloud import project_points, projection_matrix
from anticipate.perception.tracking import (
    CV3_MEASUREMENT,
    cv_measurement,
    cv_process_noise,
    cv_transition,
    kf_predict,
    kf_update,
    kf_update_many,
)
from anticipate.perception.triangulation import cluster_views, triangulate_batch, triangulate_keypoints

CFG = PerceptionConfig()
INTR = default_intrinsics()
CAMS = {
    "c0": look_at_pose([-4.0, -4.0, 2.5], [0.0, 0.0, 1.0]),
    "c1": look_at_pose([4.0, -4.0, 2.5], [0.0, 0.0, 1.0]),
    "c2": look_at_pose([0.0, 5.0, 2.5], [0.0, 0.0, 1.0]),
}


def body(root_xy) -> np.ndarray:
    rng = np.random.default_rng(0)
    local = np.column_stack([rng.uniform(-0.15, 0.15, 17), rng.uniform(-0.2, 0.2, 17),
                             np.linspace(1.65, 0.05, 17)])
    local[11] = (0.0, 0.1, 0.95)
    local[12] = (0.0, -0.1, 0.95)
    return local + np.array([root_xy[0], root_xy[1], 0.0])


def views_of(kp, t, cams, rng, noise=2.0, drop=()):
    out = []
    for name in cams:
        uv, z = project_points(kp, INTR, CAMS[name])
        uv = uv + rng.normal(0.0, noise, uv.shape)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < 640) & (uv[:, 1] >= 0) & (uv[:, 1] < 480) & (z > 0)
        uv[~inside] = np.nan
        uv[list(drop)] = np.nan
        out.append(KeypointView(name, INTR, CAMS[name], uv, z.copy(), t))
    return out


def test_triangulation_multi_view_accurate():
    rng = np.random.default_rng(1)
    kp = body((0.3, -0.2))
    pts, n = triangulate_keypoints(views_of(kp, 0.0, CAMS, rng, noise=1.0))
    assert (n >= 2).all()
    assert np.nanmax(np.linalg.norm(pts - kp, axis=1)) < 0.05


def test_single_view_uses_depth():
    rng = np.random.default_rng(2)
    kp = body((0.5, 0.5))
    views = views_of(kp, 0.0, ["c1"], rng, noise=0.0)
    pts, n = triangulate_keypoints(views)
    assert (n == 1).all()
    assert np.max(np.linalg.norm(pts - kp, axis=1)) < 1e-6
    tr = PersonTracker(CFG)
    for k in range(5):
        tr.update(views_of(kp, k / 15, ["c1"], rng), now=k / 15)
    ps = tr.persons(now=4 / 15)
    assert len(ps) == 1 and ps[0].num_valid_keypoints == 17


def test_velocity_error_small_after_one_second():
    rng = np.random.default_rng(3)
    v = np.array([1.0, 0.5])
    tr = PersonTracker(CFG)
    for k in range(16):
        t = k / 15.0
        tr.update(views_of(body(np.array([-1.0, -0.5]) + v * t), t, CAMS, rng), now=t)
    ps = tr.persons(now=1.0)
    assert len(ps) == 1
    assert np.linalg.norm(ps[0].velocity[:2] - v) < 0.2  # 2 px noise, ~1.5 cm per root
    assert abs(ps[0].velocity[2]) < 0.15
    assert np.all(np.diag(ps[0].velocity_cov) > 0)


def test_two_people_two_tracks():
    rng = np.random.default_rng(4)
    tr = PersonTracker(CFG)
    for k in range(6):
        t = k / 15.0
        views = views_of(body((-1.0 + 0.5 * t, 0.0)), t, CAMS, rng) + \
            views_of(body((1.5, 1.0 - 0.5 * t)), t, CAMS, rng)
        tr.update(views, now=t)
    ps = tr.persons(now=5 / 15)
    assert len(ps) == 2
    assert len({p.track_id for p in ps}) == 2


def test_track_coasts_then_dropped_after_lost_time():
    rng = np.random.default_rng(5)
    v = np.array([1.0, 0.0])
    tr = PersonTracker(CFG)
    t = 0.0
    for k in range(16):
        t = k / 15.0
        tr.update(views_of(body(v * t), t, CAMS, rng), now=t)
    last = t
    # unseen: coasting (keypoints move with the velocity)
    tr.update([], now=last + 1.0)
    ps = tr.persons(now=last + 1.0)
    assert len(ps) == 1
    assert abs(ps[0].root[0] - (last + 1.0)) < 0.25
    tr.update([], now=last + CFG.track_lost_after + 0.1)
    assert tr.persons(now=last + CFG.track_lost_after + 0.1) == []


def test_missing_keypoints_are_nan_and_bad_views():
    rng = np.random.default_rng(6)
    tr = PersonTracker(CFG)
    for k in range(4):
        tr.update(views_of(body((0, 0)), k / 15, CAMS, rng, drop=(0, 1, 2)), now=k / 15)
    p = tr.persons(now=3 / 15)[0]
    assert np.isnan(p.keypoints[:3]).all() and p.num_valid_keypoints == 14
    # empty / all-NaN / no-depth views: defined, no track
    tr2 = PersonTracker(CFG)
    nan_view = KeypointView("c0", INTR, CAMS["c0"], np.full((17, 2), np.nan), np.full(17, np.nan), 0.0)
    assert tr2.update([], now=0.0) == []
    assert tr2.update([nan_view, None], now=0.1) == []
    assert cluster_views([nan_view]) == []
    assert tr2.persons(now=0.2) == []


def test_triangulation_exact_without_noise_and_degenerate_views_defined():
    kp = body((0.4, 0.1))
    rng = np.random.default_rng(3)
    pts, n = triangulate_keypoints(views_of(kp, 0.0, ["c0", "c1", "c2"], rng, noise=0.0))
    assert np.all(n == 3)
    assert np.max(np.linalg.norm(pts - kp, axis=1)) < 1e-6
    # two views from the same camera: parallel rays, no triangulation possible; never raises
    twin = views_of(kp, 0.0, ["c0", "c0"], rng, noise=0.0)
    pts, n = triangulate_keypoints(twin)
    assert pts.shape == (17, 3) and n.shape == (17,)


def test_clustering_without_hip_depth_uses_the_other_keypoints():
    rng = np.random.default_rng(4)
    a, b = body((0.0, 0.0)), body((2.5, 0.0))
    views = views_of(a, 0.0, ["c0", "c1"], rng) + views_of(b, 0.0, ["c0", "c1"], rng)
    views[0].depth[[11, 12]] = np.nan  # the hips' depth unknown in one view
    clusters = cluster_views(views)
    assert sorted(len(c) for c in clusters) == [2, 2]
    for c in clusters:
        assert len({v.camera for v in c}) == 2


# ---- the batched pipeline against straightforward per-keypoint / per-person references --------
def _reference_triangulation(views):
    """Per keypoint, one view at a time: DLT rows of the views that see it, three solves
    reweighted by each view's depth of the estimate; one view: its depth back-projected."""
    K = len(views[0].keypoints_px)
    out, n_views = np.full((K, 3), np.nan), np.zeros(K, int)
    for k in range(K):
        seen = [v for v in views if np.all(np.isfinite(v.keypoints_px[k]))]
        if len(seen) == 1:
            out[k] = backproject_keypoints(seen[0], [k])[k]
        elif len(seen) >= 2:
            Ps = [projection_matrix(v.intrinsics, v.camera_pose) for v in seen]
            w = [1.0] * len(seen)
            for _ in range(3):
                rows = []
                for P, v, wi in zip(Ps, seen, w, strict=True):
                    u, vv = v.keypoints_px[k]
                    rows += [wi * (u * P[2] - P[0]), wi * (vv * P[2] - P[1])]
                A = np.array(rows)
                X = np.linalg.solve(A[:, :3].T @ A[:, :3], -A[:, :3].T @ A[:, 3])
                w = [1.0 / (P[2, :3] @ X + P[2, 3]) for P in Ps]
            out[k] = X
        if np.all(np.isfinite(out[k])):
            n_views[k] = len(seen)
    return out, n_views


def _walking_views(rng, t):
    """Three people (two walking) seen by the three cameras, with pixel noise and dropouts."""
    people = [body((0.6 * np.cos(t), 0.6 * np.sin(t))), body((2.2, -1.0 + 0.4 * t)), body((-1.8, 1.2))]
    views = []
    for i, kp in enumerate(people):
        for v in views_of(kp, t, CAMS, rng, noise=1.5, drop=rng.choice(17, 3, replace=False)):
            v.hint = f"p{i}"
            views.append(v)
    return views


def test_batched_triangulation_matches_per_keypoint_reference():
    rng = np.random.default_rng(11)
    for t in np.linspace(0.0, 3.0, 8):
        views = _walking_views(rng, t)
        views[0].keypoints_px[[0, 1]] = np.nan  # keypoints seen by two views, one view
        persons = [[v for v in views if v.hint == f"p{i}"] for i in range(3)]
        persons[2] = persons[2][:1]  # a person seen by one camera only: depth alone
        for views_i in persons:
            ref, ref_n = _reference_triangulation(views_i)
            pts, n = triangulate_keypoints(views_i)
            assert np.array_equal(n, ref_n)
            assert np.array_equal(np.isfinite(pts), np.isfinite(ref))
            assert np.nanmax(np.abs(pts - ref)) < 1e-9
        # all persons in one batch (padded to the largest view count): the same points
        flat = [v for vs in persons for v in vs]
        idx = np.cumsum([0] + [len(vs) for vs in persons])
        batched = triangulate_batch(ViewBatch(flat), [np.arange(idx[i], idx[i + 1]) for i in range(3)])
        for views_i, (pts, n) in zip(persons, batched, strict=True):
            alone, alone_n = triangulate_keypoints(views_i)
            assert np.array_equal(n, alone_n)
            assert np.nanmax(np.abs(pts - alone)) < 1e-9


def test_tracker_step_matches_per_person_pipeline():
    """PersonTracker.update (views stacked once, all persons triangulated together) gives the
    persons of cluster_views + triangulate_keypoints + _multiview_sigma person by person."""
    rng = np.random.default_rng(12)
    tr = PersonTracker(CFG)
    for k in range(10):
        t = k / 15.0
        views = _walking_views(rng, t)
        people = tr.update(views, now=t)
        clusters = cluster_views(views)
        assert len(people) == len(clusters) == 3
        for p, cl in zip(people, clusters, strict=True):
            kp, n = triangulate_keypoints(cl)
            assert np.array_equal(p.n_views, n)
            assert np.nanmax(np.abs(p.keypoints - kp)) < 1e-9
            assert p.hint == cl[0].hint
            assert p.sigma == tr._multiview_sigma(cl, p.root)
    assert len(tr.persons(now=10 / 15.0)) == 3


def test_kalman_steps_match_filterpy():
    rng = np.random.default_rng(13)
    for H in (CV3_MEASUREMENT, cv_measurement(3)):
        a, b = KalmanFilter(dim_x=6, dim_z=3), KalmanFilter(dim_x=6, dim_z=3)
        L = rng.normal(size=(6, 6))
        for kf in (a, b):
            kf.x = rng.normal(size=(6, 1)) if kf is a else a.x.copy()
            kf.P = L @ L.T + np.eye(6)
            kf.H = H
        for _ in range(5):
            dt = rng.uniform(0.01, 0.2)
            for kf in (a, b):
                kf.F, kf.Q = cv_transition(3, dt), cv_process_noise(3, dt, 0.5)
                kf.R = np.eye(3) * rng.uniform(0.01, 0.1) if kf is a else a.R.copy()
            a.predict()
            kf_predict(b)
            z = rng.normal(size=(3, 1))
            a.update(z)
            kf_update(b, z)
            assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)


def test_stacked_kalman_updates_match_filterpy():
    rng = np.random.default_rng(15)
    for n in (1, 2, 4):
        ours, theirs, zs = [], [], []
        for _ in range(n):
            L = rng.normal(size=(6, 6))
            x, P, R = rng.normal(size=(6, 1)), L @ L.T + np.eye(6), np.eye(3) * rng.uniform(0.01, 0.1)
            for lst in (ours, theirs):
                kf = KalmanFilter(dim_x=6, dim_z=3)
                kf.x, kf.P, kf.R, kf.H = x.copy(), P.copy(), R.copy(), CV3_MEASUREMENT
                lst.append(kf)
            zs.append(rng.normal(size=(3, 1)))
        kf_update_many(ours, zs)
        for a, b, z in zip(ours, theirs, zs, strict=True):
            b.update(z)
            assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)
