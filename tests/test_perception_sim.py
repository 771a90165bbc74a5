"""The sensor network on rendered frames of the ``lab`` scenario (sim/sensor_network.py)."""

import math

import numpy as np
import pytest

from anticipate.geometry import wrap_angle, yaw_error_symmetric
from anticipate.scenario import load_scenario

pytestmark = pytest.mark.sim


def _advance(world, sn, updates: int) -> None:
    """``updates`` times: 8 physics steps, then a sensor-network update."""
    for _ in range(updates):
        world.step(8)
        sn.update()


@pytest.fixture(scope="module")
def lab():
    from anticipate.sim.robot import SimRobot
    from anticipate.sim.sensor_network import SensorNetwork
    from anticipate.sim.world import SimWorld

    sc = load_scenario("lab")
    world = SimWorld(sc)
    robot = SimRobot(world.client, "tiago", start_pose=sc.robot.start, config=world.config,
                     label_fn=world.label_link, label_id=world.label_id)
    world.add_step_hook(robot.step)
    world.attach_robot(robot.body, pose_fn=robot.ground_truth_pose)
    sn = SensorNetwork(world, robot=robot)
    _advance(world, sn, 48)  # 1.6 s: three object updates at 2 Hz
    yield world, robot, sn
    world.close()


def test_objects_within_tolerance(lab):
    world, _, sn = lab
    gt = {o.object_id: o for o in world.ground_truth().objects}
    est = {o.object_id: o for o in sn.scene_model().objects}
    assert set(est) == set(gt)
    t_err = [np.hypot(*(est[k].pose[:2] - gt[k].pose[:2])) for k in gt if gt[k].cls.value == "table"]
    y_err = [math.degrees(yaw_error_symmetric(est[k].pose[2], gt[k].pose[2], 2))
             for k in gt if gt[k].cls.value == "table"]
    assert np.median(t_err) <= 0.03 and np.median(y_err) <= 2.0
    for k in gt:
        if gt[k].cls.value == "chair":
            assert np.hypot(*(est[k].pose[:2] - gt[k].pose[:2])) < 0.05
            assert math.degrees(yaw_error_symmetric(est[k].pose[2], gt[k].pose[2], 1)) < 5.0
        else:
            assert 0.0 <= est[k].pose[2] < math.pi
    assert sn.stats.table_ms, "table timings are recorded"


def test_persons_and_robot(lab):
    world, robot, sn = lab
    sm = sn.scene_model()
    gt = world.ground_truth()
    assert len(sm.persons) == len(gt.persons)
    for p in sm.persons:
        err = min(np.linalg.norm(p.root - g.root) for g in gt.persons)
        assert err < 0.15
    assert sm.robot is not None
    truth = robot.ground_truth_pose()
    assert np.hypot(*(sm.robot.pose[:2] - truth[:2])) < 0.08
    # The external yaw is the weak part of the estimate (a few degrees of std from 2 px keypoint
    # noise): the error must be consistent with the covariance the estimate reports, and bounded.
    yaw_err = abs(wrap_angle(sm.robot.pose[2] - truth[2]))
    yaw_std = math.sqrt(sm.robot.covariance[2, 2])
    assert yaw_err < 3.0 * yaw_std and math.degrees(yaw_err) < 10.0
    assert sm.robot.covariance.shape == (3, 3)


def test_static_scene_is_not_rerendered(lab):
    world, _, sn = lab
    before = sn.stats.renders
    _advance(world, sn, 30)  # 1 s more: nobody within 2 m of a piece of furniture
    assert sn.stats.renders == before
    assert len(sn.scene_model().objects) == 6
    # a camera that sees nothing (cam_6 in the lab looks at an empty corner) is harmless
    sn.update_objects(world.time, cameras=["cam_6"])
    assert len(sn.scene_model().objects) == 6


def _settled_network():
    from anticipate.sim.sensor_network import SensorNetwork
    from anticipate.sim.world import SimWorld

    world = SimWorld(load_scenario("lab"))
    sn = SensorNetwork(world)
    _advance(world, sn, 48)
    return world, sn


def test_moved_table_is_followed_while_someone_in_contact_moves():
    import pybullet as pb

    world, sn = _settled_network()
    try:
        op = world.people["operator"]
        op.walk_to((5.8, 7.6), 1.2)  # at table_4's near end: in contact with it
        _advance(world, sn, 150)  # walking up to it may move it: rendered, then settled at rest
        body = world.object_bodies["table_4"]
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=world.client)
        renders = sn.stats.renders
        _advance(world, sn, 30)  # standing at the table moves nothing: no renders
        assert sn.stats.renders == renders
        op.walk_to((6.4, 7.6), 0.3)  # the person drags the table 0.6 m along +x in 2 s
        for k in range(60):
            pb.resetBasePositionAndOrientation(body, (pos[0] + 0.01 * (k + 1), pos[1], pos[2]), orn,
                                               physicsClientId=world.client)
            world.step(8)
            sn.update()
        moving_renders = sn.stats.renders - renders
        assert moving_renders >= 2  # re-rendered while it moved (not every update: 1 view each)
        est = sn.scene_model().object("table_4")
        assert est is not None and abs(est.pose[0] - world.object_pose("table_4")[0]) < 0.25
        _advance(world, sn, 45)  # at rest: the settle view at full resolution
        est = sn.scene_model().object("table_4")
        truth = world.object_pose("table_4")
        assert est is not None
        assert np.hypot(*(est.pose[:2] - truth[:2])) < 0.03
        assert len(sn.scene_model().objects) == 6
        # the person still at it may nudge it: verified once more after the settle period
        for _ in range(int(30 * 2.5 * sn.cfg.render_settle_period)):
            if not sn.render_scheduler.moved_tracks:
                break
            world.step(8)
            sn.update()
        assert not sn.render_scheduler.moved_tracks  # settled: no more renders
        renders = sn.stats.renders
        _advance(world, sn, 30)
        assert sn.stats.renders == renders
    finally:
        world.close()


def test_a_table_moved_out_of_its_gate_gets_a_fresh_track_and_the_old_one_goes():
    import pybullet as pb

    world, sn = _settled_network()
    try:
        op = world.people["operator"]
        op.walk_to((5.8, 7.6), 1.2)
        world.run(2.5)
        sn.update()
        body = world.object_bodies["table_4"]
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=world.client)
        # carried 1.5 m east in one go (faster than any render could follow); the person walks
        # along at its end
        op.walk_to((7.3, 7.6), 1.0)
        pb.resetBasePositionAndOrientation(body, (pos[0] + 1.5, pos[1], pos[2]), orn,
                                           physicsClientId=world.client)
        _advance(world, sn, 150)  # 5 s
        objs = sn.scene_model().objects
        tables = [o for o in objs if o.cls.value == "table"]
        truth = world.object_pose("table_4")
        assert len(tables) == 4
        assert min(np.hypot(*(o.pose[:2] - truth[:2])) for o in tables) < 0.05
        assert not any(np.hypot(*(o.pose[:2] - np.array([pos[0], pos[1]]))) < 0.3 for o in tables)
        moved = sn.scene_model().object("table_4")  # the new track took the old identity back
        assert moved is not None and np.hypot(*(moved.pose[:2] - truth[:2])) < 0.05
    finally:
        world.close()


def test_people_walking_past_furniture_do_not_trigger_renders():
    world, sn = _settled_network()
    try:
        renders = sn.stats.renders
        op = world.people["operator"]
        op.walk_to((7.5, 6.5), 1.0)  # past the pickup area, > 0.8 m from every table
        _advance(world, sn, 90)
        assert sn.stats.renders == renders
    finally:
        world.close()


def test_vectorised_projection_matches_project_points(lab):
    from anticipate.perception.pointcloud import project_points
    from anticipate.sim.keypoint_detector import camera_rig, project_all

    world, _, _ = lab
    cams = list(world.cameras.values())
    pts = np.random.default_rng(0).uniform([0, 0, 0], [20, 12, 2], (60, 3))
    uv, z, inside = project_all(camera_rig(cams), pts)
    for ci, cam in enumerate(cams):
        uv1, z1 = project_points(pts, cam.intrinsics, cam.pose)
        i = cam.intrinsics
        with np.errstate(invalid="ignore"):
            in1 = (np.all(np.isfinite(uv1), axis=1) & (z1 > cam.near) & (z1 < cam.far)
                   & (uv1[:, 0] >= 0) & (uv1[:, 0] <= i.width - 1)
                   & (uv1[:, 1] >= 0) & (uv1[:, 1] <= i.height - 1))
        assert np.array_equal(in1, inside[ci])
        assert np.allclose(z1, z[ci])
        assert np.allclose(np.nan_to_num(uv1, nan=-1.0), np.nan_to_num(uv[ci], nan=-1.0))
    assert inside.any() and not inside.all()


def test_a_chair_pulled_and_turned_by_the_robot_alone_is_followed():
    """The robot alone grasps a chair's backrest, pulls it back and turns it round (as the chair
    task does); its track follows (chairs are small: their motion views render at full
    resolution) and is accurate once the robot stands still."""
    import pybullet as pb

    from anticipate.geometry import se2_between, se2_compose
    from anticipate.sim.robot import SimRobot
    from anticipate.sim.sensor_network import SensorNetwork
    from anticipate.sim.world import SimWorld

    world = SimWorld(load_scenario("lab"))
    try:
        robot = SimRobot(world.client, "tiago", start_pose=(16.75, 2.8, 0.0), config=world.config,
                         label_fn=world.label_link, label_id=world.label_id)
        world.add_step_hook(robot.step)
        world.attach_robot(robot.body, pose_fn=robot.ground_truth_pose)
        sn = SensorNetwork(world, robot=robot)
        _advance(world, sn, 48)
        body = world.object_bodies["chair_2"]
        z = pb.getBasePositionAndOrientation(body, physicsClientId=world.client)[0][2]
        grip = se2_between(robot.ground_truth_pose(), np.asarray(world.object_pose("chair_2")))
        worst = 0.0
        for vx, w, duration in ((-0.35, 0.0, 2.5), (0.0, 0.7, 2.5), (0.0, 0.0, 3.0)):
            robot.set_base_velocity(vx, 0.0, w)
            for _ in range(int(duration * 30)):
                world.step(8)
                c = se2_compose(robot.ground_truth_pose(), grip)  # the chair goes with the grasp
                pb.resetBasePositionAndOrientation(body, (c[0], c[1], z),
                                                   pb.getQuaternionFromEuler([0, 0, c[2]]),
                                                   physicsClientId=world.client)
                sn.update()
                est = sn.scene_model().object("chair_2")
                assert est is not None
                worst = max(worst, float(np.hypot(*(est.pose[:2] - world.object_pose("chair_2")[:2]))))
        truth = world.object_pose("chair_2")
        est = sn.scene_model().object("chair_2")
        assert np.hypot(*(est.pose[:2] - truth[:2])) < 0.05
        assert abs(wrap_angle(est.pose[2] - truth[2])) < math.radians(5)
        assert worst < 0.5  # followed while moving (it moved 1.5 m)
        assert np.hypot(*(truth[:2] - np.array([17.5, 2.8]))) > 1.0
    finally:
        world.close()


def test_motion_views_render_a_far_table_just_large_enough_and_a_chair_at_full_size(lab):
    from anticipate.sim.view_geometry import (
        MIN_MOTION_AREA_PX,
        MIN_OBJECT_AREA_PX,
        MOTION_SCALE_STEP,
        expected_area,
        view_scale,
    )

    world, _, sn = lab
    scale = sn.cfg.object_motion_render_scale
    top = sn.cfg.table_top_thickness
    seen = {"small": 0, "chair": 0}
    for t in sn.object_tracker.tracks:
        for cam in world.cameras.values():
            full = expected_area(cam, t, top)
            sc, area = view_scale(cam, t, scale, top)
            if full < MIN_OBJECT_AREA_PX:
                assert (sc, area) == (0.0, 0.0)
            elif full * scale ** 2 >= MIN_MOTION_AREA_PX:
                assert sc == scale
            elif t.cls == "table":  # too small at the motion scale: the smallest grid scale
                seen["small"] += 1
                assert scale < sc <= 1.0 and area >= MIN_MOTION_AREA_PX - 1e-6
                assert area == pytest.approx(full * sc * sc)
                assert full * (sc - MOTION_SCALE_STEP) ** 2 < MIN_MOTION_AREA_PX
            else:
                seen["chair"] += 1
                assert sc == 1.0 and area == pytest.approx(full)
    assert seen["small"] and seen["chair"], seen


def _reference_detection(sn, world, bodies, rng):
    """The simulated keypoint detector written plainly: per body, per camera, per keypoint (one
    ray each); noise drawn per (body, camera) pair in that order."""
    import pybullet as pb

    from anticipate.perception.pointcloud import project_points

    out = {hint: [] for _, _, hint in bodies}
    for body, pts, hint in bodies:
        for cam in world.cameras.values():
            uv, z = project_points(pts, cam.intrinsics, cam.pose)
            i = cam.intrinsics
            inside = [k for k in range(len(pts)) if np.all(np.isfinite(uv[k])) and cam.near < z[k] < cam.far
                      and 0 <= uv[k, 0] <= i.width - 1 and 0 <= uv[k, 1] <= i.height - 1]
            if len(inside) < 3:
                continue
            origin = cam.pose[:3, 3]
            visible, depth = [], {}
            for k in inside:
                hit_id, _, frac, pos, _ = pb.rayTest(origin.tolist(), pts[k].tolist(),
                                                     physicsClientId=world.client)[0]
                length = np.linalg.norm(pts[k] - origin)
                if hit_id < 0 or hit_id == body or (1.0 - frac) * length <= sn.cfg.occlusion_tolerance:
                    visible.append(k)
                    depth[k] = float(((np.array(pos) if hit_id >= 0 else pts[k]) - origin) @ cam.pose[:3, 2])
            if len(visible) < 3:
                continue
            px = np.full((len(pts), 2), np.nan)
            d = np.full(len(pts), np.nan)
            px[visible] = uv[visible] + rng.normal(0.0, sn.cfg.keypoint_pixel_noise, (len(visible), 2))
            d[visible] = [depth[k] for k in visible]
            out[hint].append((cam.name, px, d))
    return out


def test_batched_detector_matches_plain_detector(lab):
    """All bodies (the people and the robot) in one projection and one ray batch give the views
    of a plain per-body, per-camera, per-keypoint detector with the same noise draws."""
    world, robot, sn = lab
    now = world.time
    bodies = [(pp.body_id, np.asarray(pp.keypoints(), float), pid) for pid, pp in world.people.items()]
    bodies.append((robot.body, sn.robot_keypoints()[1], "robot"))
    detector = sn.keypoint_detector
    cams = list(world.cameras.values())
    state = detector.rng.bit_generator.state
    got = detector.detect(cams, bodies, now)
    after = detector.rng.bit_generator.state
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    want = _reference_detection(sn, world, bodies, rng)
    assert rng.bit_generator.state == after
    # one body at a time: the same views, the same draws
    detector.rng.bit_generator.state = state
    apart = {}
    for b in bodies:
        apart.update(detector.detect(cams, [b], now))
    assert detector.rng.bit_generator.state == after
    detector.rng.bit_generator.state = state  # (the other tests draw as if this one had not run)
    assert sum(len(v) for v in got.values()) >= 6
    for hint, views in got.items():
        assert [v.camera for v in views] == [c for c, _, _ in want[hint]] == [v.camera for v in apart[hint]]
        for v, (_, px, d), a in zip(views, want[hint], apart[hint], strict=True):
            assert np.array_equal(v.keypoints_px, a.keypoints_px, equal_nan=True)
            assert np.array_equal(v.depth, a.depth, equal_nan=True)
            assert np.array_equal(np.isfinite(v.keypoints_px), np.isfinite(px))
            assert np.nanmax(np.abs(v.keypoints_px - px)) < 1e-9
            assert np.nanmax(np.abs(v.depth - d)) < 1e-9
