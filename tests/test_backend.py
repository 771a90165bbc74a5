"""Tests of the PyBullet backend of the robot interface (anticipate.sim.backend)."""


import numpy as np
import pytest

from anticipate.config import Config
from anticipate.control.direct_navigator import DirectGoalNavigator
from anticipate.control.navigator_protocol import NavigatorProtocol
from anticipate.robot.interface import ActionState, RobotInterface
from anticipate.scenario import load_scenario, scenario_from_dict
from anticipate.scene import SceneModel
from anticipate.sim.backend import PyBulletRobot
from anticipate.sim.world import SimWorld

ROOM = {"walls": [[[-3, -3], [8, -3]], [[8, -3], [8, 5]], [[8, 5], [-3, 5]], [[-3, 5], [-3, -3]]]}


def make(start=(0.0, 0.0, 0.0), config=None, furniture=(), scene_source=None, model="tiago"):
    scenario = scenario_from_dict({"name": "test", "room": ROOM, "robot": {"model": model, "start": list(start)},
                                   "furniture": list(furniture)})
    world = SimWorld(scenario, config=config)
    return world, PyBulletRobot(world, config or Config(), scene_source=scene_source)


@pytest.fixture
def backend():
    world, robot = make()
    yield robot
    robot.close()
    world.close()


def wait(robot, handle, timeout, step=0.05):
    t0 = robot.now()
    while not handle.done and robot.now() - t0 < timeout:
        robot.spin(step)
    return handle.status()


def test_implements_the_interface(backend):
    assert isinstance(backend, RobotInterface)
    assert backend.arms == ("left", "right")
    assert backend.footprint_radius == pytest.approx(0.27)
    assert len(backend.arm_joint_names("left")) == 7
    assert backend.arm_joint_names("middle") == []
    assert isinstance(backend.navigator, NavigatorProtocol)


def test_clock_and_spin(backend):
    t0 = backend.now()
    backend.spin(0.5)
    assert backend.now() - t0 == pytest.approx(0.5, abs=1e-6)
    backend.spin(float("nan"))
    backend.spin(-1.0)
    assert backend.now() - t0 == pytest.approx(0.5, abs=1e-6)


def test_base_velocity_command_clipped_and_followed(backend):
    cmd = backend.set_base_velocity(2.0, 0.0, 3.0)
    assert cmd[0] == pytest.approx(1.0) and cmd[2] == pytest.approx(1.0)
    for _ in range(20):  # a tick every 0.1 s keeps the stall watchdog quiet
        backend.set_base_velocity(0.5, -0.2, 0.3)
        backend.spin(0.1)
    v = backend.state().velocity
    assert np.allclose(v, [0.5, -0.2, 0.3], rtol=0.05, atol=0.01)


def test_stalled_ticks_stop_the_base(backend):
    backend.set_base_velocity(0.5, 0.0, 0.0)
    backend.spin(0.3)
    assert backend.state().velocity[0] > 0.2
    backend.spin(1.5)  # no command for longer than safety.tick_stall_timeout
    assert np.allclose(backend.state().velocity, 0.0, atol=0.01)


def test_stale_state_gives_zero_velocity(backend):
    backend.simulate_localization_dropout(2.0)
    backend.spin(0.6)
    assert backend.now() - backend.state().pose_stamp > Config().safety.stale_state_timeout
    assert np.allclose(backend.set_base_velocity(0.5, 0.0, 0.0), 0.0)
    backend.spin(0.5)
    assert np.allclose(backend.state().velocity, 0.0, atol=1e-3)
    nav = backend.navigate_to([1.0, 0.0, 0.0])
    backend.spin(0.5)
    assert np.allclose(backend.state().velocity, 0.0, atol=1e-3)
    backend.spin(1.5)  # the pose is fresh again: the navigation proceeds
    assert backend.state().velocity[0] > 0.1
    nav.cancel()


def test_state_pose_is_the_localization_estimate(backend):
    truth = backend.ground_truth_pose()
    backend.correct_localization(truth + np.array([0.1, -0.05, 0.02]))
    st = backend.state()
    assert np.allclose(st.pose, truth + [0.1, -0.05, 0.02], atol=1e-9)
    assert np.allclose(backend.ground_truth_pose(), truth)
    assert set(st.ee_poses) == {"left", "right"} and st.ee_poses["left"].shape == (4, 4)
    assert "arm_left_1_joint" in st.joint_positions and "base_x_joint" not in st.joint_positions


def test_scene_model_comes_from_the_source_only():
    world, robot = make()
    try:
        empty = robot.scene_model()
        assert isinstance(empty, SceneModel) and empty.stamp == robot.now()
        assert not empty.persons and not empty.objects and empty.robot is None
        model = SceneModel(stamp=1.5)
        robot.scene_source = lambda: model
        assert robot.scene_model() is model
    finally:
        robot.close()
        world.close()


def test_navigate_to_reaches_goal_and_follows_goal_updates(backend):
    handle = backend.navigate_to([1.5, 0.5, 0.8])
    backend.spin(0.5)
    assert handle.status().state is ActionState.RUNNING
    handle.update_goal([1.0, -0.5, -0.5])
    status = wait(backend, handle, 15.0)
    assert status.state is ActionState.SUCCEEDED, status
    pose = backend.state().pose
    assert np.linalg.norm(pose[:2] - [1.0, -0.5]) < Config().nav.goal_tolerance
    assert abs(pose[2] + 0.5) < Config().nav.goal_yaw_tolerance
    bad = backend.navigate_to([np.nan, 0.0, 0.0])
    assert bad.status().state is ActionState.FAILED


def test_navigation_cancel_and_manual_override(backend):
    handle = backend.navigate_to([3.0, 0.0, 0.0])
    backend.spin(1.0)
    handle.cancel()
    assert handle.status().state is ActionState.CANCELLED
    backend.spin(1.5)
    assert np.allclose(backend.state().velocity, 0.0, atol=0.01)
    handle = backend.navigate_to([3.0, 0.0, 0.0])
    backend.spin(0.2)
    backend.set_base_velocity(0.0, 0.0, 0.0)
    assert handle.status().state is ActionState.CANCELLED


def test_navigator_can_be_replaced_and_gets_virtual_obstacles(backend):
    nav = DirectGoalNavigator(Config(), k_lin=0.5)
    backend.set_navigator(nav)
    pts = np.array([[1.0, 0.0, 0.1], [np.nan, 0.0, 0.1]])
    backend.publish_virtual_obstacles(pts, 2.0)
    cloud, stamp = backend.virtual_obstacles()
    assert cloud.shape == (1, 3) and stamp == 2.0
    assert nav.virtual_obstacles.shape == (1, 3)
    backend.publish_virtual_obstacles(np.zeros((0, 3)), 3.0)
    assert backend.virtual_obstacles()[0].shape == (0, 3)


def test_move_arm_joints_both_arms_finish_together(backend):
    targets = {"left": [0.3, 0.9, 0.1, -1.4, 0.2, 0.5, 0.3], "right": [-0.5, 1.1, -0.3, -1.0, -0.2, 0.2, -0.3]}
    handle = backend.move_arm_joints(targets)
    backend.spin(0.1)
    assert handle.status().state is ActionState.RUNNING
    status = wait(backend, handle, 10.0)
    assert status.state is ActionState.SUCCEEDED
    q = backend.state().joint_positions
    for arm, goal in targets.items():
        assert np.allclose([q[n] for n in backend.arm_joint_names(arm)], goal, atol=0.01)
    assert backend.move_arm_joints({"left": [0.0] * 3}).status().failure == "bad_target"
    assert backend.move_arm_joints({"tail": [0.0] * 7}).status().failure == "unknown_arm"


def test_move_arm_joints_with_duration(backend):
    handle = backend.move_arm_joints({"left": [0.2, 1.2, 0.0, -2.0, 0.0, 0.8, 0.0]}, duration=3.0)
    assert handle.duration == pytest.approx(3.0, abs=1e-3)
    backend.spin(2.5)
    assert handle.status().state is ActionState.RUNNING
    assert wait(backend, handle, 3.0).state is ActionState.SUCCEEDED


def test_move_arm_cartesian_reaches_the_pose(backend):
    st = backend.state()
    paths = {}
    for arm in ("left", "right"):
        t1 = st.ee_poses[arm].copy()
        t1[:3, 3] += [0.08, 0.0, -0.10]
        t2 = t1.copy()
        t2[:3, 3] += 0.03 * t1[:3, 1]  # the last step along the opening direction
        paths[arm] = [t1, t2]
    handle = backend.move_arm_cartesian(paths, speed=0.1)
    status = wait(backend, handle, 15.0)
    assert status.state is ActionState.SUCCEEDED, status
    backend.spin(0.3)
    st = backend.state()
    for arm in ("left", "right"):
        err = np.linalg.norm(st.ee_poses[arm][:3, 3] - paths[arm][-1][:3, 3])
        assert err < 0.005, (arm, err)


def test_move_arm_cartesian_unreachable_fails_before_moving(backend):
    before = backend.state().joint_positions
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 1.0]
    handle = backend.move_arm_cartesian({"left": [far]})
    status = handle.status()
    assert status.state is ActionState.FAILED and status.failure == "ik_unreachable"
    backend.spin(0.3)
    after = backend.state().joint_positions
    assert max(abs(after[n] - before[n]) for n in backend.arm_joint_names("left")) < 1e-3


def test_grippers_and_compliance_switches(backend):
    handle = backend.set_grippers(["left", "right"], closed=True)
    status = wait(backend, handle, 3.0)
    assert status.state is ActionState.SUCCEEDED
    assert not backend.grasp_detected("left")  # nothing between the fingers
    assert backend.set_grippers(["tail"], True).status().failure == "unknown_arm"
    backend.set_compliance(True, payload_kg=7.5)
    assert backend.compliance_enabled()
    ee = backend.state().ee_poses["left"][:3, 3]
    backend.spin(1.0)
    # Nothing held: gravity compensation without payload keeps the arm where it was.
    assert np.linalg.norm(backend.state().ee_poses["left"][:3, 3] - ee) < 0.03
    backend.set_compliance(False)
    assert not backend.compliance_enabled()


def test_laser_sees_the_wall_behind(backend):
    scan = backend.laser_scan()
    assert backend.laser_scan() is scan  # cached within one instant
    angles = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
    ahead = np.argmin(np.abs(angles))
    # Wall inner face at x = 7.9, laser at x = 0.2.
    assert scan.ranges[ahead] == pytest.approx(7.9 - scan.origin[0], abs=0.02)
    assert scan.stamp == backend.now()


def test_head_image_of_the_lab_contains_a_table():
    scenario = load_scenario("lab")
    world = SimWorld(scenario)
    robot = PyBulletRobot(world, Config())
    try:
        table = next(f for f in scenario.furniture if f.object_id == "table_4")
        handle = robot.look_at([table.pose[0], table.pose[1], 0.75])
        assert wait(robot, handle, 3.0).state is ActionState.SUCCEEDED
        frame = robot.rgbd()
        assert frame.frame_id == "base_link"
        ids = [k for k, v in frame.instance_labels.items() if v == ("table", "table_4")]
        assert ids and np.sum(frame.segmentation == ids[0]) > 200
        assert robot.look_at([1.0, 0.0, 0.0], frame="odom").status().failure == "unknown_frame"
    finally:
        robot.close()
        world.close()


def test_hsr_backend_single_arm():
    world, robot = make(model="hsr")
    try:
        assert robot.arms == ("right",)
        assert robot.footprint_radius == pytest.approx(0.22)
        assert robot.move_arm_joints({"left": [0.0] * 5}).status().failure == "unknown_arm"
        handle = robot.navigate_to([1.0, 0.0, 0.0])
        assert wait(robot, handle, 10.0).state is ActionState.SUCCEEDED
    finally:
        robot.close()
        world.close()


def _grasp_frame(x, y, z):
    """Approach along base_link x, fingers opening vertically (the table-edge grasp)."""
    t = np.eye(4)
    t[:3, :3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    t[:3, 3] = [x, y, z]
    return t


def test_grasps_a_table_edge_and_a_pull_moves_the_compliant_arms():
    import pybullet as p

    world, robot = make(furniture=[{"id": "table_1", "class": "table", "pose": [1.25, 0.0, 0.0]}])
    try:
        # Table 1.6 m long: its near edge is 0.45 m ahead; tabletop 0.71-0.75 m high.
        paths = {arm: [_grasp_frame(0.33, s * 0.25, 0.73), _grasp_frame(0.45, s * 0.25, 0.73)]
                 for arm, s in (("left", 1.0), ("right", -1.0))}
        assert wait(robot, robot.move_arm_cartesian(paths), 20.0).state is ActionState.SUCCEEDED
        assert wait(robot, robot.set_grippers(["left", "right"], True), 3.0).state is ActionState.SUCCEEDED
        assert robot.grasp_detected("left") and robot.grasp_detected("right")
        robot.set_compliance(True, payload_kg=7.5)
        robot.spin(0.5)
        before = {a: robot.state().ee_poses[a][:3, 3] for a in robot.arms}
        body = world.object_bodies["table_1"]

        def pull(dt):
            pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
            p.applyExternalForce(body, -1, [100.0, 0.0, 0.0], pos, p.WORLD_FRAME, physicsClientId=world.client)

        world.add_step_hook(pull)
        robot.spin(1.0)
        world.remove_step_hook(pull)
        moved = [robot.state().ee_poses[a][0, 3] - before[a][0] for a in robot.arms]
        assert min(moved) > 0.03  # both end-effectors follow the pull forward
        assert robot.grasp_detected("left") and robot.grasp_detected("right")
        assert not robot.grasp_slipped("left")
        assert wait(robot, robot.set_grippers(["left", "right"], False), 3.0).state is ActionState.SUCCEEDED
        assert not robot.grasp_detected("left") and not robot.grasp_detected("right")
    finally:
        robot.close()
        world.close()


def test_grasps_a_chair_backrest_from_above():
    import pybullet as p

    world, robot = make(furniture=[{"id": "chair_1", "class": "chair", "pose": [0.75, 0.0, 0.0]}])
    try:
        body = world.object_bodies["chair_1"]
        links = {p.getJointInfo(body, j, physicsClientId=world.client)[12].decode(): j
                 for j in range(p.getNumJoints(body, physicsClientId=world.client))}
        def from_above(x, y, z):  # approach straight down, fingers opening across the backrest
            t = np.eye(4)
            t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = [0, 1, 0], [1, 0, 0], [0, 0, -1], [x, y, z]
            return t

        def backrest():
            lo, hi = p.getAABB(body, links["backrest"], physicsClientId=world.client)
            return 0.5 * (lo[0] + hi[0]), hi[2]

        # Above the backrest first, then down onto it where it stands then (the way there may
        # nudge the chair on its glides, as the mission re-perceives after the pre-grasp).
        x, top = backrest()
        above = {arm: [from_above(x - 0.05, s * 0.11, top + 0.15)] for arm, s in (("left", 1.0), ("right", -1.0))}
        assert wait(robot, robot.move_arm_cartesian(above), 20.0).state is ActionState.SUCCEEDED
        x, top = backrest()
        paths = {arm: [from_above(x, s * 0.11, top + 0.06), from_above(x, s * 0.11, top - 0.02)]
                 for arm, s in (("left", 1.0), ("right", -1.0))}
        assert wait(robot, robot.move_arm_cartesian(paths), 20.0).state is ActionState.SUCCEEDED
        assert wait(robot, robot.set_grippers(["left", "right"], True), 3.0).state is ActionState.SUCCEEDED
        assert robot.grasp_detected("left") and robot.grasp_detected("right")
        # Held by the backrest link itself: pulling the arms back drags the chair.
        grasp = robot.robot.grippers.grasp("left")
        assert grasp is not None and grasp.link == links["backrest"]
        start = world.object_pose("chair_1")
        for _ in range(15):
            robot.set_base_velocity(-0.2, 0.0, 0.0)
            robot.spin(0.1)
        robot.stop_base()
        robot.spin(0.5)
        assert world.object_pose("chair_1")[0] < start[0] - 0.15
        assert robot.grasp_detected("left") and robot.grasp_detected("right")
    finally:
        robot.close()
        world.close()


def test_state_is_cached_per_instant_but_follows_every_change(backend):
    first = backend.state()
    first.pose[0] += 5.0  # a caller's copy: the next state is unaffected
    first.joint_positions["arm_left_1_joint"] = 99.0
    again = backend.state()
    assert abs(again.pose[0] - (first.pose[0] - 5.0)) < 1e-12
    assert again.joint_positions["arm_left_1_joint"] != 99.0
    backend.correct_localization(again.pose + np.array([0.2, 0.0, 0.0]))  # same instant
    assert np.isclose(backend.state().pose[0], again.pose[0] + 0.2)
    backend.robot.reset_joints({"arm_left_1_joint": 0.5})  # a teleport, same instant
    assert np.isclose(backend.state().joint_positions["arm_left_1_joint"], 0.5)
    ee = backend.state().ee_poses["left"]
    assert np.allclose(ee, backend.robot.ee_pose("left"))
    backend.spin(0.1)
    assert backend.state().stamp > again.stamp


def test_link_poses_in_base_match_one_by_one(backend):
    robot = backend.robot
    backend.set_base_velocity(0.2, 0.1, 0.3)
    backend.spin(1.0)
    links = [robot.link_index[n] for n in ("torso_lift_link", "head_2_link", "arm_left_4_link")]
    batch = robot.link_poses_in_base(links)
    import pybullet as pb

    from anticipate.se3 import pose_matrix

    for link, T in zip(links, batch, strict=True):
        st = pb.getLinkState(robot.body, link, computeForwardKinematics=True, physicsClientId=robot.client)
        expected = np.linalg.inv(robot.base_pose_matrix()) @ pose_matrix(st[4], st[5])
        assert np.allclose(T, expected, atol=1e-9)
    assert robot.link_poses_in_base([]) == []
