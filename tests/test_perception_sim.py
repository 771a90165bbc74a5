"""The sensor network on rendered frames of the ``lab`` scenario (sim/sensor_network.py)."""

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from anticipate.geometry import wrap_angle, yaw_error_symmetric  # noqa: E402
from anticipate.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.sim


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
    for _ in range(48):  # 1.6 s: three object updates at 2 Hz
        world.step(8)
        sn.update()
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
    for _ in range(30):  # 1 s more: nobody within 2 m of a piece of furniture
        world.step(8)
        sn.update()
    assert sn.stats.renders == before
    assert len(sn.scene_model().objects) == 6
    # a camera that sees nothing (cam_6 in the lab looks at an empty corner) is harmless
    sn.update_objects(world.time, cameras=["cam_6"])
    assert len(sn.scene_model().objects) == 6


def test_moved_table_is_followed_when_someone_is_near():
    import pybullet as pb

    from anticipate.sim.sensor_network import SensorNetwork
    from anticipate.sim.world import SimWorld

    world = SimWorld(load_scenario("lab"))
    try:
        sn = SensorNetwork(world)
        for _ in range(48):
            world.step(8)
            sn.update()
        op = world.people["operator"]
        op.walk_to((5.8, 7.6), 1.2)  # next to table_4's near end
        world.run(2.5)
        sn.update()
        body = world.object_bodies["table_4"]
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=world.client)
        renders = sn.stats.renders
        for k in range(60):  # slide the table 0.6 m along +x in 2 s
            pb.resetBasePositionAndOrientation(body, (pos[0] + 0.01 * (k + 1), pos[1], pos[2]), orn,
                                               physicsClientId=world.client)
            world.step(8)
            sn.update()
        for _ in range(30):
            world.step(8)
            sn.update()
        assert sn.stats.renders > renders  # someone near: re-rendered
        est = sn.scene_model().object("table_4")
        truth = world.object_pose("table_4")
        assert est is not None
        assert np.hypot(*(est.pose[:2] - truth[:2])) < 0.05
        assert len(sn.scene_model().objects) == 6
    finally:
        world.close()
