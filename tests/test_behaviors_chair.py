"""Tick-level tests of the chair task on the scripted world."""

import numpy as np
import py_trees
from py_trees.common import Access, Status

from anticipate.behaviors.chair import PushChairToSlot, SelectChair
from anticipate.behaviors.common import Keys
from anticipate.behaviors.perception import scene_model_perception
from anticipate.config import Config
from anticipate.runner import MissionRunner
from anticipate.scene import Layout
from anticipate.testing.scripted import lab_world
from anticipate.trees.chair_task import create_chair_task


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


def test_chair_task_pushes_the_chair_onto_its_slot():
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([s for s in bb[Keys.LAYOUT].slots if s.slot_id == "C1"])
    root = create_chair_task(cfg, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb)
    push = [n for n in root.iterate() if n.name == "Push chair to slot"][0]
    runner.tick_until(lambda: push.status is Status.RUNNING, 3000)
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
    root = create_chair_task(cfg, perceive=scene_model_perception)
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
