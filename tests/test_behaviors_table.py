"""Tick-level tests of the table task's leaves and subtrees on the scripted world."""

import numpy as np
import py_trees
from py_trees.common import Access, Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.anticipation import AnticipatePickupPose, ProjectPredictedPersons, TouchscreenInput
from anticipate.behaviors.carry import CarryCompliant
from anticipate.behaviors.common import Keys
from anticipate.behaviors.perception import AlignAndPerceive, PerceivedObject, scene_model_perception
from anticipate.behaviors.person import WaitForPerson
from anticipate.config import Config
from anticipate.furniture import TABLE_SIZE
from anticipate.testing.scripted import lab_world
from anticipate.trees import load_builtin, load_subtree


def _get(key):
    c = py_trees.blackboard.Client(name="reader")
    c.register_key(key, access=Access.READ)
    return c.get(key)


def _set(key, value):
    c = py_trees.blackboard.Client(name="writer")
    c.register_key(key, access=Access.WRITE)
    c.set(key, value)


def _nodes(root, name):
    return [n for n in root.iterate() if n.name == name]


def test_project_predicted_persons_publishes_every_period_and_keeps_running():
    cfg = Config()
    robot, bb = lab_world(cfg)
    leaf = ProjectPredictedPersons("alg1", cfg)
    runner = MissionRunner(leaf, robot, cfg, bb)
    for _ in range(4):
        assert runner.step() is Status.RUNNING
    assert robot.virtual_obstacles.shape[1] == 3 and len(robot.virtual_obstacles) > 0
    # 20 Hz ticks, 10 Hz publishing
    assert robot.virtual_obstacle_updates == 2
    robot.remove_person(1)
    runner.step(2)
    assert len(robot.virtual_obstacles) == 0
    leaf.stop(Status.INVALID)
    assert robot.virtual_obstacle_updates >= 3


def test_wait_for_person_succeeds_when_the_person_arrives():
    cfg = Config()
    robot, bb = lab_world(cfg, person=False)
    leaf = WaitForPerson("wait", Keys.TABLE_AREA, cfg, timeout=10.0)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step(5)
    assert leaf.status is Status.RUNNING and "waiting for the person at table pickup area" in leaf.feedback_message
    robot.move_person(7, (4.0, 1.0))
    runner.step()
    assert leaf.status is Status.SUCCESS
    assert _get(Keys.PERSON_ID) == 7


def test_person_never_comes_times_out_with_a_named_failure():
    cfg = Config()
    robot, bb = lab_world(cfg, person=False)
    leaf = WaitForPerson("wait", Keys.TABLE_AREA, cfg, timeout=2.0)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.tick_until(lambda: False, 200)
    assert leaf.status is Status.FAILURE
    assert runner.result().status == "person_never_came"
    assert robot.time < 2.5


def test_anticipated_goal_follows_the_person_switching_sides():
    cfg = Config()
    robot, bb = lab_world(cfg)  # person at x = 5.3: the table's +x end
    leaf = AnticipatePickupPose("alg2", cfg)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step()
    assert leaf.status is Status.RUNNING
    goal = _get(Keys.PICKUP_GOAL)
    assert _get(Keys.OBJECT_ID) == "table_1"
    assert _get(Keys.SIDE) == -1  # the robot takes the opposite end
    np.testing.assert_allclose(goal[:2], [4.0 - cfg.pickup.delta_grasp, 0.0], atol=1e-9)
    robot.move_person(1, (2.7, 0.0))  # the person walks to the other end
    runner.step()
    assert _get(Keys.SIDE) == 1
    np.testing.assert_allclose(_get(Keys.PICKUP_GOAL)[:2], [4.0 + cfg.pickup.delta_grasp, 0.0], atol=1e-9)


def test_anticipate_pickup_pose_succeeds_at_the_goal():
    cfg = Config()
    robot, bb = lab_world(cfg)
    robot.pose[:] = [4.0 - cfg.pickup.delta_grasp, 0.0, 0.0]
    leaf = AnticipatePickupPose("alg2", cfg)
    runner = MissionRunner(leaf, robot, cfg, bb)
    assert runner.step() is Status.SUCCESS
    assert "-x end of table_1" in leaf.feedback_message


def test_touchscreen_baseline_waits_for_the_entry():
    cfg = Config()
    robot, bb = lab_world(cfg)
    robot.script_touchscreen({"table": "table_1", "side": 1}, at=1.0)
    leaf = TouchscreenInput("touch", cfg)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step(10)
    assert leaf.status is Status.RUNNING
    runner.tick_until(lambda: leaf.status is Status.SUCCESS, 40)
    assert leaf.status is Status.SUCCESS
    np.testing.assert_allclose(_get(Keys.PICKUP_GOAL)[:2], [4.0 + cfg.pickup.delta_grasp, 0.0], atol=1e-9)


def test_align_and_perceive_realigns_the_base_then_writes_the_perception():
    cfg = Config()
    robot, bb = lab_world(cfg)
    robot.pose[:] = [4.0 - 1.25 - 0.05, 0.12, 0.08]  # roughly at the pickup pose
    leaf = AlignAndPerceive("align", cfg, scene_model_perception)
    bb[Keys.OBJECT_ID] = "table_1"
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step()
    assert leaf.status is Status.RUNNING and "aligning" in leaf.feedback_message
    runner.tick_until(lambda: leaf.status is Status.SUCCESS, 400)
    assert leaf.status is Status.SUCCESS
    expected = 4.0 - 0.8 - cfg.grasp.align_distance
    assert abs(robot.pose[0] - expected) < cfg.grasp.align_tolerance
    assert abs(robot.pose[1]) < cfg.grasp.align_tolerance
    perceived = _get(Keys.PERCEIVED)
    assert isinstance(perceived, PerceivedObject)
    assert abs(perceived.pose_in_base[0] - (0.8 + cfg.grasp.align_distance)) < 0.03
    left, right = perceived.grasp_poses["left"], perceived.grasp_poses["right"]
    assert left[1, 3] > right[1, 3]
    np.testing.assert_allclose(left[:3, 2], [1.0, 0.0, 0.0], atol=0.05)  # approach along base x


def test_align_fails_when_the_object_is_unknown():
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.OBJECT_ID] = "table_9"
    leaf = AlignAndPerceive("align", cfg, scene_model_perception)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.tick_until(lambda: False, 200)
    assert runner.result().status == "object_not_perceived"


def _at_pickup(cfg):
    robot, bb = lab_world(cfg)
    robot.pose[:] = [4.0 - 1.35, 0.0, 0.0]
    bb[Keys.OBJECT_ID] = "table_1"
    return robot, bb


def _grasp_table(cfg):
    return load_subtree("table_task", "Grasp", name="Grasp table", cls="table", config=cfg,
                        perceive=scene_model_perception)


def test_grasp_slip_is_retried_with_re_perception():
    cfg = Config()
    robot, bb = _at_pickup(cfg)
    robot.script_grasp_slip(times=1)
    root = _grasp_table(cfg)
    align = _nodes(root, "Align and perceive")[0]
    starts = []
    original = align.initialise
    align.initialise = lambda: (starts.append(robot.time), original())[1]
    runner = MissionRunner(root, robot, cfg, bb)
    runner.tick_until(lambda: False, 1000)
    assert root.status is Status.SUCCESS
    assert len(starts) == 2  # perceived again after the slip
    assert _get(Keys.FAILURE) == "grasp_slipped"  # the slip was recorded, then recovered
    assert robot.held is not None and robot.held[0] == "table_1"
    assert all(robot.grasp_detected(a) for a in robot.arms)


def test_grasp_gives_up_after_the_retries():
    cfg = Config()
    robot, bb = _at_pickup(cfg)
    robot.script_grasp_slip(times=10)
    root = _grasp_table(cfg)
    runner = MissionRunner(root, robot, cfg, bb)
    runner.tick_until(lambda: False, 2000)
    assert root.status is Status.FAILURE
    assert runner.result().status == "grasp_slipped"
    closes = [a for a in robot.actions if a.kind == "gripper"]
    assert len(closes) == 2 * (cfg.grasp.grasp_retries + 1)  # open + close per attempt


def test_ik_failure_is_named():
    cfg = Config()
    robot, bb = _at_pickup(cfg)
    robot.script_failure("cartesian", "ik_unreachable", count=10, after=0.0)
    root = _grasp_table(cfg)
    runner = MissionRunner(root, robot, cfg, bb)
    runner.tick_until(lambda: False, 2000)
    assert runner.result().status == "ik_unreachable"


def _grasped(cfg):
    robot, bb = _at_pickup(cfg)
    grasp = _grasp_table(cfg)
    runner = MissionRunner(grasp, robot, cfg, bb)
    runner.tick_until(lambda: False, 1000)
    assert grasp.status is Status.SUCCESS
    bb[Keys.PERCEIVED] = _get(Keys.PERCEIVED)
    return robot, bb


def test_carry_with_anticipation_draws_toward_the_slot_and_reaches_it():
    cfg = Config()
    robot, bb = _grasped(cfg)
    robot.set_compliance(True, 7.5)
    leaf = CarryCompliant("carry", cfg, anticipation=True)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step()
    assert _get(Keys.SLOT).slot_id == "T1"
    assert robot.looked_at, "the head looks at the goal"
    start = np.hypot(*(_get(Keys.PLACE_GOAL)[:2] - robot.pose[:2]))
    runner.tick_until(lambda: leaf.status is Status.SUCCESS, 4000)
    assert leaf.status is Status.SUCCESS
    goal = _get(Keys.PLACE_GOAL)
    assert np.hypot(*(goal[:2] - robot.pose[:2])) < cfg.carry.tau_goal + 1e-6 < start
    table = robot.objects["table_1"]
    assert np.hypot(table.pose[0] - 4.0, table.pose[1] - 4.0) < 0.05


def test_co_carrier_released_is_a_named_failure_and_the_table_is_let_go():
    cfg = Config()
    robot, bb = _grasped(cfg)
    bb[Keys.PERCEIVED] = _get(Keys.PERCEIVED)
    root = load_builtin("table_task", cfg, perceive=scene_model_perception)
    # run only the carry part of the task: compliance on, carry or release, place, update
    names = [c.name for c in root.children]
    steps = list(root.children)[names.index("Compliance on"):]
    for child in steps:
        child.parent = None
    carry_part = py_trees.composites.Sequence("carry part", memory=True, children=steps)
    runner = MissionRunner(carry_part, robot, cfg, bb)
    runner.step(10)
    assert robot.compliance_enabled()
    robot.person_lets_go()
    runner.tick_until(lambda: False, 400)
    assert carry_part.status is Status.FAILURE
    assert runner.result().status == "co_carrier_released"
    assert not robot.compliance_enabled()
    assert not any(robot.grippers_closed.values())
    assert np.allclose(robot.commanded_velocity, 0.0)
    # it waited release_timeout before declaring the release
    assert robot.time >= cfg.carry.release_timeout


def test_baseline_carry_follows_the_hands_and_ends_at_rest_near_a_slot():
    cfg = Config()
    robot, bb = _grasped(cfg)
    leaf = CarryCompliant("carry", cfg, anticipation=False)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step(5)
    assert np.allclose(robot.commanded_velocity, 0.0), "hands at rest: the baseline does not move"
    for _ in range(3000):
        goal = _get(Keys.PLACE_GOAL)
        d = goal[:2] - robot.pose[:2]
        c, s = np.cos(robot.pose[2]), np.sin(robot.pose[2])
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        dist = np.hypot(*local)
        pull = local / dist * 0.06 if dist > 0.3 else np.zeros(2)
        robot.displace_hands(*pull)
        runner.step()
        if leaf.status is not Status.RUNNING:
            break
    assert leaf.status is Status.SUCCESS
    assert np.hypot(*(_get(Keys.PLACE_GOAL)[:2] - robot.pose[:2])) < 0.35
    table = robot.objects["table_1"].pose
    assert np.hypot(table[0] - 4.0, table[1] - 4.0) < cfg.tree.baseline_slot_radius


def test_table_task_with_anticipation_end_to_end():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    root = load_builtin("table_task", cfg, perceive=scene_model_perception)
    events = []
    runner = MissionRunner(root, robot, cfg, bb, on_event=events.append)
    approach = _nodes(root, "Approach while anticipating")[0]
    runner.tick_until(lambda: approach.status is Status.SUCCESS, 2000)
    assert approach.status is Status.SUCCESS
    assert robot.active_navigation is None  # the follower navigation ended with the parallel
    runner.tick_until(lambda: False, 6000)
    assert root.status is Status.SUCCESS
    assert len(_get(Keys.LAYOUT)) == 0
    placements = _get(Keys.PLACEMENTS)
    assert placements[0]["id"] == "T1" and placements[0]["trans_error_m"] < 0.05
    assert any("placed table_1 in slot T1" in e for e in events)
    assert not robot.compliance_enabled()


def test_onboard_perception_adapts_the_head_camera_grasp_perception():
    import math

    import pytest

    synth = pytest.importorskip("_perception_synth")  # the perception tests' frame synthesiser
    default_intrinsics, look_at_pose, table_frame = synth.default_intrinsics, synth.look_at_pose, synth.table_frame

    from anticipate.behaviors.perception import onboard_perception
    from anticipate.scene import SceneObject
    from anticipate.testing.scripted import ScriptedRobot

    intr = default_intrinsics()
    cam = look_at_pose([0.0, 0.0, 1.4], [1.2, 0.0, 0.7])
    pose = np.array([1.3, 0.0, math.pi / 2])
    frame = table_frame(intr, cam, [("table_1", pose, *TABLE_SIZE[:2])])
    frame.frame_id = "base_link"

    class _Camera(ScriptedRobot):
        def rgbd(self):
            return frame

    cfg = Config()
    robot = _Camera(cfg)
    target = SceneObject("table_1", "table", pose, TABLE_SIZE)
    seen = onboard_perception(robot, target, cfg)
    assert isinstance(seen, PerceivedObject)
    assert np.hypot(*(seen.pose_in_base[:2] - pose[:2])) < 0.03
    assert seen.grasp_poses["left"][1, 3] > seen.grasp_poses["right"][1, 3]
    other = SceneObject("table_2", "table", pose, TABLE_SIZE)
    assert "not table_2" in onboard_perception(robot, other, cfg)
    assert onboard_perception(ScriptedRobot(cfg), target, cfg) == "no head camera frame"


def test_the_approach_follows_the_person_who_switches_to_the_other_end():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    robot.nav_speed = 0.5
    root = load_builtin("table_task", cfg, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb)
    approach = _nodes(root, "Approach while anticipating")[0]
    runner.tick_until(lambda: robot.active_navigation is not None, 100)
    nav = robot.active_navigation
    np.testing.assert_allclose(nav.goal[:2], [4.0 - cfg.pickup.delta_grasp, 0.0], atol=1e-9)
    runner.step(20)
    robot.move_person(1, (2.7, 0.3))  # the person walks round to the robot's end
    runner.step()
    assert robot.active_navigation is nav and nav.goal_updates >= 1
    np.testing.assert_allclose(nav.goal[:2], [4.0 + cfg.pickup.delta_grasp, 0.0], atol=1e-9)
    runner.tick_until(lambda: approach.status is Status.SUCCESS, 4000)
    assert approach.status is Status.SUCCESS
    assert np.hypot(*(robot.pose[:2] - [4.0 + cfg.pickup.delta_grasp, 0.0])) < cfg.pickup.tau_goal
    assert _get(Keys.SIDE) == 1


def test_a_new_task_does_not_start_from_the_previous_tasks_goal():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False, person=False)
    bb[Keys.PICKUP_GOAL] = np.array([-5.0, -5.0, 0.0])
    bb[Keys.OBJECT_ID] = "table_0"
    root = load_builtin("table_task", cfg, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb)
    runner.step(3)
    assert _get(Keys.PICKUP_GOAL) is None and _get(Keys.OBJECT_ID) is None
    assert robot.navigations == []


def test_slot_and_table_available_ignores_a_table_the_mission_placed():
    """The scene model still shows a placed table in the pickup area (it lags): not a candidate."""
    from anticipate.app.runner import MissionRunner
    from anticipate.behaviors.layout import SlotAndObjectAvailable
    from anticipate.scene import ObjectClass
    from anticipate.testing.scripted import lab_world

    cfg = Config()
    robot, bb = lab_world(cfg)
    leaf = SlotAndObjectAvailable("table?", ObjectClass.TABLE, Keys.TABLE_AREA, cfg)
    assert MissionRunner(leaf, robot, cfg, dict(bb)).step() is Status.SUCCESS
    bb[Keys.PLACEMENTS] = [{"id": "T0", "object": "table_1", "class": "table"}]
    leaf = SlotAndObjectAvailable("table?", ObjectClass.TABLE, Keys.TABLE_AREA, cfg)
    assert MissionRunner(leaf, robot, cfg, bb).step() is Status.FAILURE
    assert "no table in the pickup area" in leaf.feedback_message


def test_release_retries_an_open_that_timed_out_and_retracts():
    """The first open times out (fingers jittering on the table's edge): the release tries again
    and goes on to retract, instead of failing with the table let go and the arms still on it."""
    cfg = Config()
    robot, bb = _grasped(cfg)
    robot.script_failure("gripper", "gripper_timeout", count=1, after=0.0)
    root = load_subtree("table_task", "PlaceTable", config=cfg)
    retract = _nodes(root, "Retract")[0]
    runner = MissionRunner(root, robot, cfg, bb)
    runner.tick_until(lambda: False, 1000)
    assert root.status is Status.SUCCESS
    assert retract.status is Status.SUCCESS
    assert robot.held is None and not any(robot.grippers_closed.values())
    opens = [a for a in robot.actions if a.kind == "gripper"]
    assert len(opens) >= 3  # close (grasp), the open that timed out, the open that succeeded
