"""Tick-level tests of the navigation leaf and subtree on the scripted world."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.common import Keys
from anticipate.behaviors.navigation import NavigateTo
from anticipate.config import Config
from anticipate.robot.interface import ActionState
from anticipate.testing.scripted import ScriptedRobot
from anticipate.trees import load_builtin


def _runner(root, robot, cfg, goal=(2.0, 0.0, 0.0), **extra):
    bb = {Keys.NAV_GOAL: np.array(goal, float)}
    bb.update(extra)
    return MissionRunner(root, robot, cfg, bb)


def _set(key, value):
    c = py_trees.blackboard.Client(name="test")
    c.register_key(key, access=Access.WRITE)
    c.set(key, value)


def test_navigate_to_reaches_the_goal_and_reports_distance():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    leaf = NavigateTo("nav", Keys.NAV_GOAL, cfg)
    runner = _runner(leaf, robot, cfg)
    assert runner.step() is Status.RUNNING
    assert leaf.feedback_message.endswith("m to goal")
    assert robot.active_navigation is not None
    n = runner.tick_until(lambda: leaf.status is Status.SUCCESS, 200)
    assert leaf.status is Status.SUCCESS and n < 100
    assert np.hypot(*(robot.pose[:2] - [2.0, 0.0])) <= cfg.nav.goal_tolerance + 1e-9


def test_goal_moves_while_running_updates_the_same_navigation():
    cfg = Config()
    robot = ScriptedRobot(cfg, nav_speed=0.5)
    leaf = NavigateTo("nav", Keys.NAV_GOAL, cfg)
    runner = _runner(leaf, robot, cfg)
    runner.step(3)
    handle = robot.active_navigation
    _set(Keys.NAV_GOAL, np.array([2.0, 1.0, 0.5]))
    runner.step()
    assert robot.active_navigation is handle
    assert handle.goal_updates == 1
    np.testing.assert_allclose(handle.goal, [2.0, 1.0, 0.5])
    # a move below the threshold is not passed on
    _set(Keys.NAV_GOAL, np.array([2.0, 1.01, 0.5]))
    runner.step()
    assert handle.goal_updates == 1
    runner.tick_until(lambda: leaf.status is Status.SUCCESS, 400)
    assert leaf.status is Status.SUCCESS
    assert np.hypot(*(robot.pose[:2] - [2.0, 1.0])) < 0.06


def test_waits_for_a_goal_without_starting():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    leaf = NavigateTo("nav", Keys.PICKUP_GOAL, cfg)
    runner = MissionRunner(leaf, robot, cfg, {})
    assert runner.step(3) is Status.RUNNING
    assert robot.navigations == []
    assert "waiting for a goal" in leaf.feedback_message


def test_hold_follows_the_goal_after_arrival():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    leaf = NavigateTo("nav", Keys.NAV_GOAL, cfg, hold=True)
    runner = _runner(leaf, robot, cfg, goal=(0.5, 0.0, 0.0))
    runner.step(30)
    assert leaf.status is Status.RUNNING and "following" in leaf.feedback_message
    _set(Keys.NAV_GOAL, np.array([0.5, 1.0, 0.0]))
    runner.step(40)
    assert len(robot.navigations) == 2
    assert np.hypot(*(robot.pose[:2] - [0.5, 1.0])) < 0.06


class _Flag(py_trees.behaviour.Behaviour):
    """SUCCESS once ``fire`` is set (a higher-priority branch that preempts)."""

    def __init__(self):
        super().__init__("emergency?")
        self.fire = False

    def update(self):
        return Status.SUCCESS if self.fire else Status.FAILURE


def test_preemption_cancels_the_navigation_it_started():
    cfg = Config()
    robot = ScriptedRobot(cfg, nav_speed=0.3)
    flag = _Flag()
    nav = NavigateTo("nav", Keys.NAV_GOAL, cfg)
    root = py_trees.composites.Selector("root", memory=False, children=[flag, nav])
    runner = _runner(root, robot, cfg, goal=(5.0, 0.0, 0.0))
    runner.step(5)
    handle = robot.active_navigation
    assert handle is not None and nav.status is Status.RUNNING
    flag.fire = True
    runner.step()
    assert nav.status is Status.INVALID
    assert handle.status().state is ActionState.CANCELLED
    assert robot.active_navigation is None


def test_terminate_does_not_cancel_what_it_did_not_start():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    other = robot.navigate_to((3.0, 0.0, 0.0))
    leaf = NavigateTo("nav", Keys.PICKUP_GOAL, cfg)  # no goal: never starts
    runner = MissionRunner(leaf, robot, cfg, {})
    runner.step(2)
    leaf.stop(Status.INVALID)
    assert other.status().state is ActionState.RUNNING


def test_subtree_recovers_from_no_progress_and_retries():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    robot.script_failure("navigate", "no_progress", count=2, after=0.5)
    root = load_builtin("navigation", cfg)
    runner = _runner(root, robot, cfg)
    runner.tick_until(lambda: False, 600)
    assert root.status is Status.SUCCESS
    assert robot.time >= 2 * cfg.tree.nav_recovery_wait, "each recovery waited before retrying"
    assert len(robot.navigations) == 3
    assert np.hypot(*(robot.pose[:2] - [2.0, 0.0])) <= cfg.nav.goal_tolerance + 1e-9


def test_subtree_gives_up_with_the_named_failure():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    robot.script_failure("navigate", "no_progress", count=100, after=0.2)
    root = load_builtin("navigation", cfg)
    runner = _runner(root, robot, cfg)
    runner.tick_until(lambda: False, 2000)
    assert root.status is Status.FAILURE
    assert len(robot.navigations) == cfg.nav.max_recoveries + 1
    result = runner.result()
    assert result.status == "no_progress"
    # every recovery stood still for the recovery wait
    assert robot.time >= cfg.nav.max_recoveries * cfg.tree.nav_recovery_wait


@pytest.mark.parametrize("bad", [None, np.array([np.nan, 0.0, 0.0]), np.array([1.0, 2.0])])
def test_bad_goal_is_waited_on_not_a_crash(bad):
    cfg = Config()
    robot = ScriptedRobot(cfg)
    leaf = NavigateTo("nav", Keys.NAV_GOAL, cfg)
    runner = MissionRunner(leaf, robot, cfg, {Keys.NAV_GOAL: bad})
    assert runner.step(3) is Status.RUNNING
    assert robot.navigations == []
