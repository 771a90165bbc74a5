"""Tick-level tests of the chair task on the scripted world."""

import numpy as np
import py_trees
from py_trees.common import Access, Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.chair import PushChairToSlot, SelectChair
from anticipate.behaviors.common import Keys
from anticipate.behaviors.perception import scene_model_perception
from anticipate.config import Config
from anticipate.scene import Layout
from anticipate.testing.scripted import lab_world
from anticipate.trees import load_builtin


def _get(key):
    c = py_trees.blackboard.Client(name="reader")
    c.register_key(key, access=Access.READ)
    return c.get(key)


def test_select_chair_picks_the_chair_and_its_slot():
    cfg = Config()
    robot, bb = lab_world(cfg)
    runner = MissionRunner(SelectChair("select", cfg), robot, cfg, bb)
    assert runner.step() is Status.SUCCESS
    assert _get(Keys.OBJECT_ID) == "chair_1"
    assert _get(Keys.SLOT).slot_id == "C1"
    # behind the backrest, facing the chair (chair at (0, -4), theta 0)
    np.testing.assert_allclose(_get(Keys.PICKUP_GOAL), [-cfg.chair.standoff, -4.0, 0.0], atol=1e-9)


def test_select_chair_without_a_chair_slot_is_a_named_failure():
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([s for s in bb[Keys.LAYOUT].slots if s.slot_id != "C1"])
    runner = MissionRunner(SelectChair("select", cfg), robot, cfg, bb)
    assert runner.step() is Status.FAILURE
    assert runner.result().status == "no_chair_slot"


def test_select_chair_outside_the_area_is_a_named_failure():
    cfg = Config()
    robot, bb = lab_world(cfg)
    robot.objects["chair_1"].pose[:] = [8.0, 8.0, 0.0]
    runner = MissionRunner(SelectChair("select", cfg), robot, cfg, bb)
    assert runner.step() is Status.FAILURE
    assert runner.result().status == "no_chair_in_pickup_area"


def _pushing_chair_c1(cfg: Config):
    """The chair task for slot C1 alone, ticked until the push is running.

    Returns:
        ``(robot, blackboard, root, runner, push)``.
    """
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([s for s in bb[Keys.LAYOUT].slots if s.slot_id == "C1"])
    root = load_builtin("chair_task", cfg, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb)
    push = [n for n in root.iterate() if n.name == "Push chair to slot"][0]
    runner.tick_until(lambda: push.status is Status.RUNNING, 3000)
    return robot, bb, root, runner, push


def test_chair_task_pushes_the_chair_onto_its_slot():
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    assert robot.held is not None and robot.held[0] == "chair_1"
    assert not robot.compliance_enabled(), "chairs are pushed without compliance"
    runner.tick_until(lambda: False, 6000)
    assert root.status is Status.SUCCESS
    chair = robot.objects["chair_1"]
    assert np.hypot(chair.pose[0] - 2.0, chair.pose[1] - 4.5) < 0.05
    assert len(_get(Keys.LAYOUT)) == 0
    assert robot.held is None


def test_chair_slipping_during_the_push_is_named_and_released():
    cfg = Config()
    robot, bb = lab_world(cfg)
    root = load_builtin("chair_task", cfg, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb)
    push = [n for n in root.iterate() if n.name == "Push chair to slot"][0]
    runner.tick_until(lambda: push.status is Status.RUNNING, 3000)
    runner.step(5)
    robot.held = None  # the backrest slips out
    runner.tick_until(lambda: False, 400)
    assert root.status is Status.FAILURE
    assert runner.result().status == "chair_slipped"
    assert not any(robot.grippers_closed.values())


def test_push_without_a_slot_fails_cleanly():
    cfg = Config()
    robot, bb = lab_world(cfg)
    runner = MissionRunner(PushChairToSlot("push", cfg), robot, cfg, bb)
    assert runner.step() is Status.FAILURE
    assert runner.result().status == "no_slot"


def test_chair_that_slid_in_the_grasp_is_corrected_after_re_perceiving():
    """The chair slides in the grasp during the push: at the goal the robot stops, re-perceives it
    (scene model), and drives the goal corrected by where the chair really is."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    runner.step(5)
    oid, rel = robot.held
    robot.held = (oid, rel + np.array([0.06, -0.05, np.radians(4.0)]))  # it slid
    runner.tick_until(lambda: push.status is not Status.RUNNING, 6000)
    assert push.status is Status.SUCCESS
    assert push.corrections >= 1
    chair = robot.objects["chair_1"]
    slot = next(s for s in lab_world(cfg)[1][Keys.LAYOUT].slots if s.slot_id == "C1")
    assert np.hypot(chair.pose[0] - slot.x, chair.pose[1] - slot.y) <= cfg.chair.place_tolerance + 1e-3
    assert abs(np.degrees(np.arctan2(np.sin(chair.pose[2] - slot.theta),
                                     np.cos(chair.pose[2] - slot.theta)))) <= 1.6


def test_chair_correction_gives_up_after_max_corrections():
    """A chair that keeps sliding is placed after chair.max_corrections re-perceptions."""
    cfg = Config()
    cfg.chair.max_corrections = 1
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    seen = []

    def slide_each_time() -> bool:
        if push.feedback_message.startswith("at the goal") and len(seen) <= push.corrections:
            seen.append(push.corrections)
            oid, rel = robot.held
            robot.held = (oid, rel + np.array([0.05, 0.0, 0.0]))
        return push.status is not Status.RUNNING

    runner.tick_until(slide_each_time, 8000)
    assert push.status is Status.SUCCESS and push.corrections == 1


def test_chair_re_perceived_implausibly_far_is_placed_without_a_correction():
    """A scene model estimate far beyond what a slide in the grasp can be is not acted on."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    real_scene = robot.scene_model

    def wrong_scene():
        scene = real_scene()
        for o in scene.objects:
            if o.object_id == "chair_1" and push.feedback_message.startswith("at the goal"):
                o.pose[:2] += [1.5, 0.0]
        return scene

    robot.scene_model = wrong_scene
    runner.tick_until(lambda: push.status is not Status.RUNNING, 6000)
    assert push.status is Status.SUCCESS and push.corrections == 0
    chair = robot.objects["chair_1"]
    assert np.hypot(chair.pose[0] - 2.0, chair.pose[1] - 4.5) < 0.05


def test_select_chair_skips_a_chair_the_mission_placed():
    """A lagging scene model may still show a moved chair in the pickup area: the mission knows
    it placed it and does not go for it again."""
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.PLACEMENTS] = [{"id": "C0", "object": "chair_1", "class": "chair"}]
    runner = MissionRunner(SelectChair("select", cfg), robot, cfg, bb)
    assert runner.step() is Status.FAILURE
    assert runner.result().status == "no_chair_in_pickup_area"


def test_chair_with_a_stale_track_is_placed_without_a_correction():
    """The scene model's chair estimate does not update (its stamp stays before the stop): no
    settled re-perception, so the robot does not act on it."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    oid, rel = robot.held
    robot.held = (oid, rel + np.array([0.06, 0.0, 0.0]))  # it slid: a correction would be due
    real_scene = robot.scene_model
    frozen = {}

    def stale_scene():
        scene = real_scene()
        for o in scene.objects:
            if o.object_id == "chair_1":
                frozen.setdefault("pose", o.pose.copy())
                frozen.setdefault("stamp", o.stamp)
                o.pose[:] = frozen["pose"]
                o.stamp = frozen["stamp"]
        return scene

    robot.scene_model = stale_scene
    runner.tick_until(lambda: push.status is not Status.RUNNING, 6000)
    assert push.status is Status.SUCCESS and push.corrections == 0
    assert "no settled re-perception" in push.feedback_message


def _jittering_chair_estimates(robot, push, amplitude: float):
    """Wraps the scene model: after the stop, each new chair estimate jumps ``amplitude`` to
    either side of the truth in turn (views beside the robot disagree by centimetres)."""
    real_scene = robot.scene_model
    state = {"stamp": None, "sign": 1.0}

    def jittering_scene():
        scene = real_scene()
        for o in scene.objects:
            if o.object_id == "chair_1" and push.feedback_message.startswith("at the goal"):
                if o.stamp != state["stamp"]:
                    state["stamp"], state["sign"] = o.stamp, -state["sign"]
                o.pose[0] += state["sign"] * amplitude
        return scene

    robot.scene_model = jittering_scene


def test_chair_far_off_with_unsettled_estimates_is_corrected_on_their_mean():
    """The chair ends 9 cm off its slot; its estimates after the stop never agree within
    chair.perception_agreement but lie within chair.perception_fallback_spread: their mean is
    acted on and the chair ends on its slot."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    oid, rel = robot.held
    robot.held = (oid, rel + np.array([0.0, 0.09, 0.0]))  # it slid sideways
    _jittering_chair_estimates(robot, push, 0.015)
    runner.tick_until(lambda: push.status is not Status.RUNNING, 8000)
    assert push.status is Status.SUCCESS and push.corrections >= 1
    chair = robot.objects["chair_1"]
    assert np.hypot(chair.pose[0] - 2.0, chair.pose[1] - 4.5) <= cfg.chair.place_tolerance + 0.02


def test_chair_with_scattered_unsettled_estimates_is_not_corrected():
    """Estimates scattered beyond chair.perception_fallback_spread are not acted on."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    oid, rel = robot.held
    robot.held = (oid, rel + np.array([0.0, 0.09, 0.0]))
    _jittering_chair_estimates(robot, push, 2.0 * cfg.chair.perception_fallback_spread)
    runner.tick_until(lambda: push.status is not Status.RUNNING, 8000)
    assert push.status is Status.SUCCESS and push.corrections == 0
    assert "no settled re-perception" in push.feedback_message


def _one_estimate_per_stop(robot, push, cfg):
    """Wraps the scene model: after each stop one chair estimate arrives, then it stays (the
    settle view is rendered every few seconds only)."""
    real_scene = robot.scene_model
    kept = {}

    def sparse_scene():
        scene = real_scene()
        stop = push._stopped_at
        for o in scene.objects:
            if o.object_id != "chair_1":
                continue
            if stop is None:
                continue
            if stop not in kept and o.stamp >= stop + cfg.chair.perception_settle:
                kept[stop] = (o.pose.copy(), o.stamp)
            if stop in kept:
                o.pose[:], o.stamp = kept[stop][0], kept[stop][1]
            else:
                o.stamp = min(o.stamp, stop)
        return scene

    robot.scene_model = sparse_scene


def test_chair_with_a_single_unsettled_estimate_is_not_corrected():
    """One estimate after the stop (single views beside the robot were seen far off in the
    lab): not acted on, the chair is placed as it stands."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    oid, rel = robot.held
    robot.held = (oid, rel + np.array([0.0, 0.06, 0.0]))
    _one_estimate_per_stop(robot, push, cfg)
    runner.tick_until(lambda: push.status is not Status.RUNNING, 8000)
    assert push.status is Status.SUCCESS and push.corrections == 0


def test_robot_pose_settling_off_the_goal_after_the_stop_is_driven_out_again():
    """The pose estimate lags behind a base that turned the chair: when it settles 6 cm off the
    goal after the stop, the base approaches again and the chair ends on its slot."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    shifted = []

    def shift_once() -> bool:
        if push.feedback_message.startswith("at the goal") and not shifted:
            shifted.append(True)
            robot.pose[1] += 0.06  # the estimate settles: the base (and chair) stand 6 cm off
        return push.status is not Status.RUNNING

    runner.tick_until(shift_once, 6000)
    assert shifted and push.status is Status.SUCCESS and push.reapproaches >= 1
    chair = robot.objects["chair_1"]
    assert np.hypot(chair.pose[0] - 2.0, chair.pose[1] - 4.5) <= 0.03


def test_arms_home_failing_after_the_release_keeps_the_placement():
    """The chair is on its slot once released: an arm that does not converge on the way home
    is retried, and even when it fails again the placed slot is off the layout."""
    for failures, expected in ((1, Status.SUCCESS), (2, Status.FAILURE)):
        cfg = Config()
        robot, bb, root, runner, push = _pushing_chair_c1(cfg)
        robot.script_failure("arm", "did_not_converge", count=failures)
        runner.tick_until(lambda root=root: root.status in (Status.SUCCESS, Status.FAILURE), 8000)
        assert root.status is expected, failures
        assert len(_get(Keys.LAYOUT)) == 0
        assert [p["object"] for p in _get(Keys.PLACEMENTS)] == ["chair_1"]


def _seen_fresh(robot):
    """Wraps the scene model so the chair's estimate is stamped now (the sensor network keeps
    seeing it where it rests; the scripted world stamps only a held chair)."""
    real_scene = robot.scene_model

    def fresh_scene():
        scene = real_scene()
        for o in scene.objects:
            if o.object_id == "chair_1":
                o.stamp = robot.time
        return scene

    robot.scene_model = fresh_scene


def _node(root, name):
    return next(n for n in root.iterate() if n.name == name)


def _c1(cfg):
    return next(s for s in lab_world(cfg)[1][Keys.LAYOUT].slots if s.slot_id == "C1")


def test_released_chair_on_its_slot_is_checked_and_not_grasped_again():
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    _seen_fresh(robot)
    check = _node(root, "Chair on its slot?")
    runner.tick_until(lambda: root.status is not Status.RUNNING, 6000)
    assert root.status is Status.SUCCESS
    assert check.status is Status.SUCCESS and check.errors is not None
    assert check.errors[0] <= cfg.chair.verify_tolerance
    assert _node(root, "Grasp again and correct").status is Status.INVALID, "no re-grasp"
    assert [p["id"] for p in _get(Keys.PLACEMENTS)] == ["C1"]


def test_released_chair_shifted_off_its_slot_is_grasped_again_and_corrected():
    """Letting go shifts the chair 6 cm: the check sees it off its slot, writes the approach
    behind it, and the robot grasps it again and pushes it back."""
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    _seen_fresh(robot)
    check = _node(root, "Chair on its slot?")
    runner.tick_until(lambda: check.status is Status.RUNNING, 6000)
    chair = robot.objects["chair_1"]
    chair.pose[:2] += [0.06, -0.02]
    runner.tick_until(lambda: check.status is not Status.RUNNING, 2000)
    assert check.status is Status.FAILURE and check.errors[0] > cfg.chair.verify_tolerance
    assert _get(Keys.FAILURE) == "chair_off_slot"
    goal = _get(Keys.PICKUP_GOAL)
    np.testing.assert_allclose(goal[:2], chair.pose[:2] - cfg.chair.standoff * np.array(
        [np.cos(chair.pose[2]), np.sin(chair.pose[2])]), atol=0.02)
    runner.tick_until(lambda: root.status is not Status.RUNNING, 8000)
    assert root.status is Status.SUCCESS
    assert _node(root, "Chair on its slot now?").status is Status.SUCCESS
    slot = _c1(cfg)
    assert np.hypot(chair.pose[0] - slot.x, chair.pose[1] - slot.y) <= cfg.chair.verify_tolerance
    assert robot.held is None and runner.result().status == "success"


def test_chair_that_keeps_shifting_is_left_after_max_regrasps():
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    _seen_fresh(robot)
    chair = robot.objects["chair_1"]
    releases = 0
    was_held = False
    for _ in range(20000):
        runner.step()
        if robot.held is not None:
            was_held = True
        elif was_held:  # let go: the release shifts it
            was_held = False
            releases += 1
            chair.pose[:2] += [0.05, 0.0]
        if root.status is not Status.RUNNING:
            break
    assert root.status is Status.SUCCESS
    assert releases == 1 + cfg.chair.max_regrasps
    assert _node(root, "Leave it as it stands").status is Status.SUCCESS
    placement = _get(Keys.PLACEMENTS)[-1]
    assert placement["id"] == "C1" and placement["trans_error_m"] > cfg.chair.verify_tolerance


def test_released_chair_without_a_fresh_estimate_is_left_unverified():
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    check = _node(root, "Chair on its slot?")
    runner.tick_until(lambda: root.status is not Status.RUNNING, 6000)
    assert root.status is Status.SUCCESS and check.errors is None
    assert "left as it stands" in check.feedback_message


def test_chair_task_stows_arms_left_out_by_a_failed_task_before_driving():
    """A task that failed half way left the arms at the pre-grasp pose with a gripper closed on
    something: the next task lets go and brings the arms home before the base moves."""
    from anticipate.robot.model import HOME_JOINTS, PREGRASP_JOINTS, arm_targets

    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([s for s in bb[Keys.LAYOUT].slots if s.slot_id == "C1"])
    for arm, q in arm_targets(robot.arms, PREGRASP_JOINTS["table"]).items():
        for name, value in zip(robot.arm_joint_names(arm), q, strict=True):
            robot.joint_positions[name] = float(value)
    robot.grippers_closed = {a: True for a in robot.arms}
    robot.held = ("chair_1", np.array([0.7, 0.0, 0.0]))
    root = load_builtin("chair_task", cfg, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb)
    drive = _node(root, "Drive behind the chair")
    stow = _node(root, "Stow the arms")
    runner.tick_until(lambda: drive.status is Status.RUNNING, 2000)
    assert stow.status is Status.SUCCESS
    assert robot.held is None and not any(robot.grippers_closed.values())
    joints = robot.state().joint_positions
    home = arm_targets(robot.arms, HOME_JOINTS)
    for arm, q in home.items():
        for name, value in zip(robot.arm_joint_names(arm), q, strict=True):
            assert abs(joints[name] - value) < 1e-6
    assert all(np.allclose(v, 0.0) for v in robot.velocity_commands), "no motion before stowing"


def test_chair_task_with_arms_stowed_does_not_move_them_first():
    cfg = Config()
    robot, bb, root, runner, push = _pushing_chair_c1(cfg)
    assert _node(root, "Arms stowed?").feedback_message == "arms stowed"
    assert _node(root, "Stow the arms").status is Status.INVALID, "never ran"
