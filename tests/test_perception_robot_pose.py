"""Robot pose from external keypoints (perception/robot_pose.py, robot_pose_tracker.py), the
localization filter (perception/localization.py) and the corrector that fuses it with drifting
odometry (perception/localization_corrector.py ``LocalizationCorrector``), on synthetic views."""

import math

import numpy as np

from _perception_synth import default_intrinsics, look_at_pose
from anticipate.config import Config, PerceptionConfig
from anticipate.experiments.perception import long_drive
from anticipate.geometry import se2_compose, se2_inverse, transform_points, wrap_angle
from anticipate.perception.keypoint_views import KeypointView
from anticipate.perception.localization import LocalizationFilter
from anticipate.perception.localization_corrector import LocalizationCorrector
from anticipate.perception.pointcloud import project_points
from anticipate.perception.robot_pose import (
    RobotPoseFit,
    _project_reference,
    _project_stacked,
    _stack_observations,
    _view_observations,
    refine_pose_multiview,
    robot_pose_from_keypoints,
    robot_pose_from_views,
    view_residuals_px,
)
from anticipate.perception.robot_pose_tracker import RobotPoseTracker
from anticipate.perception.triangulation import triangulate_keypoints
from anticipate.scenario import load_scenario

CFG = PerceptionConfig()
INTR = default_intrinsics()
CAMS = [look_at_pose([-4.0, -4.0, 2.5], [0.0, 0.0, 0.5]), look_at_pose([4.0, -3.0, 2.5], [0.0, 0.0, 0.5])]
# base corners (fixed) + torso top and head (articulated: depend on the torso lift)
def reference(torso_lift):
    return np.array([[0.25, 0.0, 0.3], [-0.2, 0.2, 0.3], [-0.2, -0.2, 0.3], [0.0, 0.25, 0.3],
                     [-0.05, 0.0, 1.0 + torso_lift], [0.05, 0.0, 1.25 + torso_lift]])


def world_points(pose, ref):
    return transform_points(pose, ref)


def test_procrustes_exact_and_covariance():
    pose = np.array([1.0, -0.5, 2.5])
    ref = reference(0.2)
    fit = robot_pose_from_keypoints(world_points(pose, ref), ref)
    assert np.allclose(fit.pose[:2], pose[:2], atol=1e-9)
    assert abs(wrap_angle(fit.pose[2] - pose[2])) < 1e-9
    assert fit.covariance.shape == (3, 3) and np.all(np.linalg.eigvalsh(fit.covariance) > 0)


def test_from_views_with_noise_and_tracker():
    rng = np.random.default_rng(0)
    tr = RobotPoseTracker(CFG)
    ref = reference(0.1)
    for k in range(25):
        t = k / 5.0
        pose = np.array([0.2 * t, 0.1, 0.3 + 0.05 * t])
        views = []
        for i, cam in enumerate(CAMS):
            uv, z = project_points(world_points(pose, ref), INTR, cam)
            views.append(KeypointView(f"c{i}", INTR, cam, uv + rng.normal(0, 1.0, uv.shape), z, t))
        fit = robot_pose_from_views(views, ref)
        assert fit is not None
        tr.update(fit, t)
    st = tr.state(t)
    assert np.hypot(st.pose[0] - 0.2 * t, st.pose[1] - 0.1) < 0.03
    assert abs(wrap_angle(st.pose[2] - (0.3 + 0.05 * t))) < math.radians(2)
    # velocity in base_link: 0.2 m/s along map x, rotated into the robot frame
    th = st.pose[2]
    v_expected = np.array([0.2 * math.cos(th), -0.2 * math.sin(th)])
    assert np.linalg.norm(st.velocity[:2] - v_expected) < 0.1


def test_too_few_keypoints_and_stale():
    ref = reference(0.0)
    obs = np.full_like(ref, np.nan)
    obs[0] = ref[0]
    assert robot_pose_from_keypoints(obs, ref) is None
    assert robot_pose_from_keypoints(np.zeros((3, 3)), ref) is None
    assert robot_pose_from_views([], ref) is None
    tr = RobotPoseTracker(CFG)
    assert tr.state(0.0) is None
    tr.update(robot_pose_from_keypoints(ref, ref), 0.0)
    assert tr.state(0.5) is not None
    assert tr.state(CFG.track_lost_after + 0.1) is None


# ---- outlier views and keypoints -------------------------------------------------------------
FAR_CAMS = [look_at_pose([-7.0, -7.0, 2.5], [0.0, 0.0, 0.5]), look_at_pose([8.0, -5.0, 2.5], [0.0, 0.0, 0.5]),
            look_at_pose([7.0, 7.0, 2.5], [0.0, 0.0, 0.5]), look_at_pose([-8.0, 5.0, 2.5], [0.0, 0.0, 0.5])]


def make_views(pose, ref, cams, rng, sigma=2.0, t=0.0):
    views = []
    for i, cam in enumerate(cams):
        uv, z = project_points(world_points(pose, ref), INTR, cam)
        views.append(KeypointView(f"c{i}", INTR, cam, uv + rng.normal(0, sigma, uv.shape), z, t))
    return views


def test_outlier_view_rejected():
    rng = np.random.default_rng(1)
    pose = np.array([0.3, -0.2, 0.8])
    ref = reference(0.15)
    views = make_views(pose, ref, FAR_CAMS, rng, sigma=1.0)
    good = robot_pose_from_views(views, ref)
    # a wrong detection in one view: everything 25 px off (another body taken for the robot)
    bad = views[2]
    views[2] = KeypointView(bad.camera, bad.intrinsics, bad.camera_pose, bad.keypoints_px + 25.0, bad.depth, 0.0)
    res = view_residuals_px(pose, views, ref)
    assert res.shape == (4,) and res[2] > 20.0 and np.all(res[[0, 1, 3]] < 4.0)
    fit = robot_pose_from_views(views, ref)
    assert fit.rejected_views == ("c2",) and fit.n_views == 3
    assert np.hypot(*(fit.pose[:2] - pose[:2])) < 0.03
    assert abs(wrap_angle(fit.pose[2] - pose[2])) < math.radians(3)
    assert good.rejected_views == () and good.n_views == 4
    # without the rejection (threshold out of reach) the bad view drags the pose away
    kept = robot_pose_from_views(views, ref, outlier_px=1e6)
    assert kept.rejected_views == ()
    assert np.hypot(*(kept.pose[:2] - pose[:2])) > np.hypot(*(fit.pose[:2] - pose[:2]))


def test_huber_limits_one_wrong_keypoint():
    rng = np.random.default_rng(2)
    pose = np.array([-0.4, 0.5, -1.2])
    ref = reference(0.0)
    views = make_views(pose, ref, CAMS, rng, sigma=0.5)
    px = views[0].keypoints_px.copy()
    px[0] += [40.0, -30.0]
    views[0] = KeypointView("c0", INTR, CAMS[0], px, views[0].depth, 0.0)
    start = pose + np.array([0.05, -0.05, 0.05])
    robust = refine_pose_multiview(start, views, ref)
    plain = refine_pose_multiview(start, views, ref, huber_px=None)

    def err(r):
        return np.hypot(*(r[0][:2] - pose[:2])) + abs(wrap_angle(r[0][2] - pose[2]))

    assert err(robust) < 0.5 * err(plain)
    assert np.all(np.linalg.eigvalsh(robust[1]) > 0)


def test_bad_views_give_none_or_nan():
    ref = reference(0.0)
    empty = KeypointView("c0", INTR, CAMS[0], np.full((len(ref), 2), np.nan), np.full(len(ref), np.nan), 0.0)
    assert robot_pose_from_views([empty, None], ref) is None
    assert refine_pose_multiview(np.zeros(3), [empty], ref) is None
    assert np.isnan(view_residuals_px(np.zeros(3), [empty], ref)).all()
    wrong_shape = KeypointView("c1", INTR, CAMS[1], np.zeros((2, 2)), np.zeros(2), 0.0)
    assert np.isnan(view_residuals_px(np.zeros(3), [wrong_shape], ref)).all()


# ---- the external tracker ----------------------------------------------------------------------
def test_tracker_smooths_yaw_and_gates_outliers():
    rng = np.random.default_rng(3)
    ref = reference(0.1)
    tr = RobotPoseTracker(CFG)
    raw, filt = [], []
    for k in range(60):
        t = k / 5.0
        pose = np.array([0.1 * t, -0.05 * t, 0.2 + 0.03 * t])
        fit = robot_pose_from_views(make_views(pose, ref, FAR_CAMS, rng, sigma=2.0, t=t), ref)
        tr.update(fit, t)
        if t > 2.0:
            raw.append(wrap_angle(fit.pose[2] - pose[2]))
            filt.append(wrap_angle(tr.state(t).pose[2] - pose[2]))
    assert np.std(filt) < 0.7 * np.std(raw)
    assert tr.latest_measurement()[1] == t
    # an outlier fit (0.5 m off, confident) is gated out: the state does not jump
    before = tr.state(t).pose.copy()
    t += 0.2
    wild = RobotPoseFit(before + np.array([0.5, 0.0, 0.0]), np.diag([1e-4, 1e-4, 1e-4]), 10, 0.01)
    tr.update(wild, t)
    assert tr.rejected == 1
    assert np.hypot(*(tr.state(t).pose[:2] - before[:2])) < 0.05
    # ... but the same fix again and again means the robot is there: the track follows within
    # three fixes (the gate widens while no fix is accepted; at the latest the track restarts)
    for _ in range(2):
        t += 0.2
        tr.update(wild, t)
    assert np.hypot(*(tr.state(t).pose[:2] - wild.pose[:2])) < 0.01
    n_rejected = tr.rejected
    tr.update(RobotPoseFit(np.array([np.nan, 0.0, 0.0]), np.eye(3), 3, 0.0), t + 0.2)  # ignored
    assert tr.rejected == n_rejected and tr.latest_measurement()[0] is wild


# ---- the localization filter on drifting odometry -------------------------------------------
def drive_loop(steps, dt=0.2, v=0.4, lin=0.02, rot=0.01, yaw_per_m=0.005):
    """True poses on a rounded loop and the drifting odometry increments measured along it."""
    truth = [np.array([0.0, 0.0, 0.0])]
    incs = []
    for k in range(steps):
        w = 0.25 if (k // 40) % 2 else 0.0
        true_inc = np.array([v * dt, 0.0, w * dt])
        truth.append(se2_compose(truth[-1], true_inc))
        incs.append(np.array([true_inc[0] * (1 + lin), 0.0,
                              true_inc[2] * (1 + rot) + yaw_per_m * true_inc[0] * (1 + lin)]))
    return truth, incs


def test_filter_beats_drifting_odometry():
    rng = np.random.default_rng(4)
    truth, incs = drive_loop(400)  # 80 s, 32 m
    flt = LocalizationFilter(CFG, truth[0])
    odom = truth[0].copy()
    R = np.diag([0.015 ** 2, 0.015 ** 2, math.radians(2.5) ** 2])
    errs, yaw_errs = [], []
    for k, inc in enumerate(incs):
        odom = se2_compose(odom, inc)
        flt.predict(inc, 0.2)
        true = truth[k + 1]
        z = true + rng.multivariate_normal(np.zeros(3), R)
        flt.update(z, R)
        errs.append(np.hypot(*(flt.x[:2] - true[:2])))
        yaw_errs.append(abs(wrap_angle(flt.x[2] - true[2])))
    odom_err = np.hypot(*(odom[:2] - truth[-1][:2]))
    assert odom_err > 0.3
    assert errs[-1] < 0.03 and np.mean(errs[50:]) < 0.015
    assert np.mean(yaw_errs[50:]) < math.radians(0.8)  # far below one fix's 2.5 deg
    assert flt.rejected <= 2 and np.all(np.linalg.eigvalsh(flt.P) > 0)  # the gate's 0.1 %


def test_filter_gate_reset_and_bad_input():
    cfg = PerceptionConfig(localization_reset_after=4)
    flt = LocalizationFilter(cfg, np.zeros(3))
    R = np.diag([1e-4, 1e-4, 1e-4])
    far = np.array([1.0, 0.0, 0.0])
    for _ in range(3):
        assert not flt.update(far, R)
    assert np.allclose(flt.x, 0.0) and flt.rejected == 3
    assert flt.update(far, R)  # the fourth in a row: the belief was wrong, restart on the fix
    assert np.allclose(flt.x, far)
    assert not flt.update(np.array([np.nan, 0.0, 0.0]), R)
    assert not flt.update(np.zeros(2), R)
    assert not flt.update(far, np.full((3, 3), np.inf))
    P = flt.P.copy()
    flt.predict(np.array([np.nan, 0.0, 0.0]), 0.2)
    assert np.allclose(flt.P, P) and np.allclose(flt.x, far)
    # the heading uncertainty turns into a cross-track one while driving
    flt.predict(np.array([1.0, 0.0, 0.0]), 2.0)
    assert flt.P[1, 1] > P[1, 1] + 1e-4 * 1.0 ** 2


# ---- the corrector (perception/localization_corrector.py) with a fake robot and sensor network
class FakeRobot:
    """Odometry with drift composed with a map->odom correction, like the simulated robot."""

    def __init__(self):
        self.odom = np.zeros(3)
        self.map_from_odom = np.zeros(3)

    def estimated_pose(self):
        return se2_compose(self.map_from_odom, self.odom)

    def correct_localization(self, pose):
        self.map_from_odom = se2_compose(pose, se2_inverse(self.odom))


class FakeSensors:
    def __init__(self):
        self.robot_tracker = RobotPoseTracker(CFG)
        self.stats = type("S", (), {"robot_updates": 0})()
        self.config = None

    def publish(self, fit, t):
        self.robot_tracker.update(fit, t)
        self.stats.robot_updates += 1


def test_corrector_bounded_steps_and_drift_removed():
    rng = np.random.default_rng(5)
    truth, incs = drive_loop(400)
    robot, sensors = FakeRobot(), FakeSensors()
    corr = LocalizationCorrector(robot, sensors)
    R = np.diag([0.015 ** 2, 0.015 ** 2, math.radians(2.5) ** 2])
    cap_lin, cap_yaw = CFG.localization_max_step_lin, CFG.localization_max_step_yaw
    odom_only = np.zeros(3)
    for k, inc in enumerate(incs):
        robot.odom = se2_compose(robot.odom, inc)
        odom_only = se2_compose(odom_only, inc)
        t = 0.2 * (k + 1)
        z = truth[k + 1] + rng.multivariate_normal(np.zeros(3), R)
        if k == 200:  # one wild fix: gated out
            z = z + np.array([0.8, -0.5, 0.3])
        sensors.publish(RobotPoseFit(z, R, 10, 0.01), t)
        before = robot.estimated_pose()
        corr.update()
        corr.update()  # no new fix: nothing happens
        after = robot.estimated_pose()
        assert np.hypot(*(after[:2] - before[:2])) <= cap_lin + 1e-9
        assert abs(wrap_angle(after[2] - before[2])) <= cap_yaw + 1e-9
    final = robot.estimated_pose()
    assert np.hypot(*(odom_only[:2] - truth[-1][:2])) > 0.3
    assert np.hypot(*(final[:2] - truth[-1][:2])) < 0.03
    assert corr.rejected >= 1 and corr.corrections == 400
    assert corr.max_step[0] <= cap_lin + 1e-9 and corr.covariance.shape == (3, 3)


def test_corrector_takes_up_a_large_offset_gradually():
    robot, sensors = FakeRobot(), FakeSensors()
    corr = LocalizationCorrector(robot, sensors)
    offset = np.array([0.12, 0.0, 0.0])  # within the initial belief's gate
    R = np.diag([0.01 ** 2, 0.01 ** 2, 0.01 ** 2])
    steps = []
    for k in range(30):
        sensors.publish(RobotPoseFit(offset.copy(), R, 10, 0.01), 0.2 * (k + 1))
        before = robot.estimated_pose()
        corr.update()
        steps.append(np.hypot(*(robot.estimated_pose()[:2] - before[:2])))
    assert max(steps) <= CFG.localization_max_step_lin + 1e-9
    assert sum(s > 0.0199 for s in steps) >= 4  # spread over several updates
    assert np.hypot(*(robot.estimated_pose()[:2] - offset[:2])) < 0.01


# ---- in the simulated lab: the bench's drifting drive, shortened -------------------------------
def test_lab_drive_correction_beats_drifting_odometry():
    r = long_drive(load_scenario("lab"), Config(), seed=0, duration=20.0, drift=(0.03, 0.01, 0.01))
    odom, corrected = r["odom"], r["corrected"]
    assert odom[-1, 0] > 0.05  # ~8 m driven with 3 % scale error and 0.57 deg/m heading bias
    assert corrected[-1, 0] < 0.03 and np.mean(corrected[25:, 0]) < 0.02
    assert np.mean(corrected[25:, 1]) < np.mean(odom[25:, 1])
    assert r["max_step"][0] <= Config().perception.localization_max_step_lin + 1e-9
    assert r["corrections"] >= 80  # about one per external fix (5 Hz, when the robot is seen)


def test_stacked_projection_matches_the_per_view_projection():
    rng = np.random.default_rng(3)
    ref = np.column_stack([rng.uniform(-0.3, 0.3, (9, 2)), rng.uniform(0.2, 1.4, 9)])
    pose = np.array([1.0, -0.5, 0.4])
    views = []
    for k, pos in enumerate([(-3.0, -3.0, 2.5), (4.0, -2.0, 2.5), (0.5, 4.0, 2.5)]):
        T = look_at_pose(np.array(pos), np.array([1.0, -0.5, 0.5]))
        K = default_intrinsics()
        world = np.column_stack([transform_points(pose, ref[:, :2]), ref[:, 2]])
        uv, d = project_points(world, K, T)
        uv = uv + rng.normal(0.0, 1.0, uv.shape)
        uv[rng.random(len(uv)) < 0.3] = np.nan
        views.append(KeypointView(f"c{k}", K, T, uv, d, 0.0))
    obs = _view_observations(views, ref)
    x = pose + np.array([0.03, -0.02, 0.05])
    r, J = _project_stacked(x, _stack_observations(obs, ref))
    r_loop = np.concatenate([(_project_reference(x, ref[idx], R, t, K)[0] - uv).ravel()
                             for R, t, K, idx, uv in obs])
    J_loop = np.vstack([_project_reference(x, ref[idx], R, t, K)[1].reshape(-1, 3)
                        for R, t, K, idx, uv in obs])
    assert np.allclose(r, r_loop) and np.allclose(J, J_loop)


def _reference_fit(views, ref, outlier_px=8.0):
    """robot_pose_from_views composed of the public steps, one view at a time for the residuals:
    triangulation + Procrustes, refinement, per-view residuals, refinement without outliers."""
    views = [v for v in views if v is not None and np.any(v.valid)]
    pts, n = triangulate_keypoints(views)
    init = robot_pose_from_keypoints(pts, ref, np.where(n >= 2, 1.0, np.where(n == 1, 0.25, 0.0)))
    out = refine_pose_multiview(init.pose, views, ref)
    rejected = ()
    res = view_residuals_px(out[0], views, ref)
    bad = np.isfinite(res) & (res > outlier_px) & (res > 3.0 * np.nanmedian(res))
    if len(views) >= 3 and bad.any() and (~bad).sum() >= 2:
        kept = [v for v, b in zip(views, bad, strict=True) if not b]
        out = refine_pose_multiview(out[0], kept, ref)
        rejected = tuple(v.camera for v, b in zip(views, bad, strict=True) if b)
    return out[0], out[1], rejected


def test_fit_with_a_wrong_view_matches_the_per_view_reference():
    rng = np.random.default_rng(21)
    ref = reference(0.15)
    pose = np.array([0.4, -0.3, 0.8])
    cams = CAMS + [look_at_pose([0.5, 4.5, 2.5], [0.0, 0.0, 0.5]), look_at_pose([-4.5, 1.0, 2.2], [0.0, 0.0, 0.5])]
    for trial in range(4):
        views = []
        for i, cam in enumerate(cams):
            uv, z = project_points(world_points(pose, ref), INTR, cam)
            uv = uv + rng.normal(0, 1.0, uv.shape)
            if i == 2 and trial % 2 == 0:  # another body taken for the robot in one view
                uv = uv + np.array([35.0, -20.0])
            if i == 3:
                uv[rng.choice(len(uv), 2, replace=False)] = np.nan
            views.append(KeypointView(f"c{i}", INTR, cam, uv, z, 0.0))
        views.append(KeypointView("blind", INTR, cams[0], np.full((len(ref), 2), np.nan),
                                  np.full(len(ref), np.nan), 0.0))
        fit = robot_pose_from_views(views, ref)
        want_pose, want_cov, want_rejected = _reference_fit(views, ref)
        assert fit.rejected_views == want_rejected == (("c2",) if trial % 2 == 0 else ())
        assert np.abs(fit.pose - want_pose).max() < 1e-12
        assert np.abs(fit.covariance - want_cov).max() < 1e-12 * np.abs(want_cov).max()
        assert fit.n_views == 4 - len(want_rejected)
