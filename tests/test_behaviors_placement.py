"""Tick-level tests of the placement check (behaviors/placement.py), the release that times out
with the table let go (behaviors/manipulation.py SetGrippers) and the table set down before its
slot, fetched again (behaviors/layout.py, person.py, anticipation.py, carry.py), on the scripted
world."""

import math

import numpy as np
import py_trees
from py_trees.common import Access, Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.anticipation import AnticipatePickupPose
from anticipate.behaviors.common import Keys
from anticipate.behaviors.layout import SlotAndObjectAvailable, UpdateLayout, task_pickup_area
from anticipate.behaviors.perception import PerceivedObject, scene_model_perception
from anticipate.behaviors.person import WaitForPerson
from anticipate.behaviors.placement import VerifyPlacement
from anticipate.config import Config
from anticipate.geometry import se2_compose, se2_inverse
from anticipate.robot.interface import ActionState
from anticipate.scene import ObjectClass, SceneObject, Slot
from anticipate.testing.scripted import lab_world
from anticipate.trees import load_subtree


def _get(key):
    c = py_trees.blackboard.Client(name="reader")
    c.register_key(key, access=Access.READ)
    return c.get(key) if c.exists(key) else None


def _released_at(cfg, slot_offset=(0.0, 0.0)):
    """The lab's table released where it stands, its slot ``slot_offset`` from it."""
    robot, bb = lab_world(cfg, with_chair=False)
    table = robot.objects["table_1"]
    slot = Slot("T1", ObjectClass.TABLE, table.pose[0] + slot_offset[0], table.pose[1] + slot_offset[1],
                table.pose[2])
    robot.pose[:] = [table.pose[0] - 1.25, table.pose[1], 0.0]
    bb.update({Keys.OBJECT_ID: "table_1", Keys.SLOT: slot})
    return robot, bb


class _Seen:
    """A perceiver (the head camera) that sees the table at a given map pose, or nothing."""

    def __init__(self, pose=None):
        self.pose = None if pose is None else np.asarray(pose, dtype=float)
        self.calls = []

    def __call__(self, robot, target, config, not_before=None):
        self.calls.append((robot.now(), not_before))
        if self.pose is None:
            return "no table in the head camera image"
        in_base = se2_compose(se2_inverse(robot.state().pose), self.pose)
        return PerceivedObject(target.object_id, target.cls, in_base, {}, robot.now())


def _check(robot, bb, cfg, perceive, stamps=None):
    leaf = VerifyPlacement("Table on its slot?", config=cfg, perceive=perceive)
    runner = MissionRunner(leaf, robot, cfg, bb)
    for _ in range(400):
        if stamps is not None:
            stamps(robot)
        if runner.step() is not Status.RUNNING:
            break
    return leaf, runner


def test_fresh_sensor_network_estimates_on_the_slot_place_it():
    cfg = Config()
    robot, bb = _released_at(cfg, slot_offset=(0.03, 0.0))
    head = _Seen()

    def observed(robot):  # the sensor network sees it again after the release, every 0.5 s
        if robot.time % 0.5 < robot.step:
            robot.objects["table_1"].stamp = robot.time

    leaf, _ = _check(robot, bb, cfg, head, observed)
    assert leaf.status is Status.SUCCESS and leaf.source == "sensor network"
    assert head.calls == [] and robot.looked_at == []
    assert leaf.errors is not None and abs(leaf.errors[0] - 0.03) < 1e-9
    np.testing.assert_allclose(_get(Keys.PLACED_POSE), robot.objects["table_1"].pose)
    assert _get(Keys.PLACED_BY) == "sensor network"


def test_a_stale_estimate_off_the_slot_is_no_evidence_the_head_camera_sees_it_on_its_slot():
    """The sensor network lost the carried table: its track kept a pose 4.5 m off, stamped long
    before the release. It is no evidence either way; the head camera sees the table on its slot."""
    cfg = Config()
    robot, bb = _released_at(cfg)
    table = robot.objects["table_1"]
    on_slot = table.pose.copy()
    table.pose = table.pose + np.array([-3.5, 2.9, 0.2])   # the lost track, stamped at 0
    robot.time = 40.0
    head = _Seen(on_slot)
    leaf, runner = _check(robot, bb, cfg, head)
    assert leaf.status is Status.SUCCESS and leaf.source == "head camera"
    assert robot.looked_at and np.allclose(robot.looked_at[0][:2], on_slot[:2])
    start = 40.0 + leaf.timeout
    assert head.calls and all(nb is not None and nb >= start for _, nb in head.calls)  # after the head turned
    np.testing.assert_allclose(_get(Keys.PLACED_POSE), on_slot, atol=1e-9)
    assert any("no estimate of the sensor network since the release" in e for e in runner.events)


def test_a_table_seen_off_its_slot_is_not_placed_and_is_fetched_again():
    cfg = Config()
    robot, bb = _released_at(cfg, slot_offset=(0.0, 0.3))
    table = robot.objects["table_1"]
    robot.time = 10.0
    table.stamp = 10.5   # a fresh estimate, 0.3 m off the slot
    head = _Seen(table.pose)   # the head camera agrees
    leaf, runner = _check(robot, bb, cfg, head)
    assert leaf.status is Status.FAILURE
    assert runner.result().status == "placement_off_slot"
    assert _get(Keys.PLACED_POSE) is None
    dropped = _get(Keys.DROPPED)
    assert set(dropped) == {"table_1"} and np.allclose(dropped["table_1"], table.pose)


def test_a_table_nothing_sees_after_the_release_is_unverified():
    cfg = Config()
    robot, bb = _released_at(cfg)
    robot.time = 10.0   # its estimate is older than the check
    leaf, runner = _check(robot, bb, cfg, _Seen())
    assert leaf.status is Status.FAILURE and runner.result().status == "placement_unverified"
    slot = bb[Keys.SLOT]
    np.testing.assert_allclose(_get(Keys.DROPPED)["table_1"], [slot.x, slot.y, slot.theta])


def _jittering_fingers(robot):
    """The simulated robot's release: the object is let go at the open command, but fingers
    jittering on its edge make the open time out (``gripper_timeout``)."""
    real = robot.set_grippers

    def set_grippers(arms, closed):
        action = real(arms, closed)
        if not closed:
            robot.held = None
            for arm in arms:
                robot.grippers_closed[arm] = False
            action.failure = "gripper_timeout"
        return action

    robot.set_grippers = set_grippers


def test_a_release_that_times_out_with_the_table_let_go_is_a_placement_with_a_warning():
    cfg = Config()
    robot, bb = _released_at(cfg)
    robot.grippers_closed.update({arm: True for arm in robot.arms})
    robot.held = ("table_1", se2_compose(se2_inverse(robot.pose), robot.objects["table_1"].pose))
    _jittering_fingers(robot)
    root = py_trees.composites.Sequence("Place and record", memory=True, children=[
        load_subtree("table_task", "PlaceTable", config=cfg, perceive=scene_model_perception),
        UpdateLayout("Update layout", cfg)])
    events = []
    runner = MissionRunner(root, robot, cfg, bb, on_event=events.append)
    runner.tick_until(lambda: root.status is not Status.RUNNING, 3000)
    assert root.status is Status.SUCCESS, runner.result()
    opens = [a for a in robot.actions if a.kind == "gripper"]
    assert len(opens) == 1 and opens[0].status().state is ActionState.FAILED  # timed out once
    record = _get(Keys.PLACEMENTS)[0]
    assert record["object"] == "table_1" and record["checked_by"] == "head camera"
    assert len(record["warnings"]) == 1 and "gripper_timeout with nothing held" in record["warnings"][0]
    assert any("warning: Open grippers" in e for e in events)
    assert any("placed table_1 in slot T1" in e and "warnings: " in e for e in events)
    assert runner.result().status == "success"


def test_a_table_set_down_before_its_slot_is_the_next_task_s_table_and_pickup_area():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    robot.add_object(SceneObject("table_2", ObjectClass.TABLE, np.array([3.0, 1.0, 0.0]), (1.6, 0.8, 0.75)))
    robot.objects["table_1"].pose = np.array([7.5, 2.0, 0.3])  # set down outside the pickup area
    area = bb[Keys.TABLE_AREA]
    assert not area.contains([7.5, 2.0])
    dropped = {"table_1": np.array([7.4, 2.0, 0.3])}
    around, table = task_pickup_area(area, dropped, [], robot.scene_model())
    assert table == "table_1" and around is not None and around.contains([7.5, 2.0])
    np.testing.assert_allclose(around.centre, [7.5, 2.0])   # where the scene model has it now
    assert task_pickup_area(area, dropped, [{"object": "table_1"}], robot.scene_model()) == (area, None)
    bb[Keys.DROPPED] = dropped
    # the person comes to it: waited for there, not in the pickup area
    robot.move_person(1, (8.8, 2.0))
    wait = WaitForPerson("Wait for the person", Keys.TABLE_AREA, cfg, timeout=5.0)
    assert MissionRunner(wait, robot, cfg, dict(bb)).step() is Status.SUCCESS
    assert "spot where table_1 was set down" in wait.feedback_message
    # Alg. 2 on that table alone (table_2 in the pickup area is nearer to the robot)
    alg2 = AnticipatePickupPose("Anticipate pickup pose", cfg)
    MissionRunner(alg2, robot, cfg, dict(bb)).step()
    assert _get(Keys.OBJECT_ID) == "table_1"
    goal = _get(Keys.PICKUP_GOAL)
    assert math.hypot(goal[0] - 7.5, goal[1] - 2.0) > 1.0  # at an end of table_1
    # the mission's table condition counts it though no table were left in the pickup area
    del robot.objects["table_2"]
    robot.objects["table_1"].pose = np.array([7.5, 2.0, 0.3])
    cond = SlotAndObjectAvailable("Table slot and table?", ObjectClass.TABLE, Keys.TABLE_AREA, cfg)
    assert MissionRunner(cond, robot, cfg, dict(bb)).step() is Status.SUCCESS
