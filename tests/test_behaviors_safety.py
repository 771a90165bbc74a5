"""The safety guard: stale state stops the base and holds the mission."""

import numpy as np
import py_trees
from py_trees.common import Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.common import Keys
from anticipate.behaviors.navigation import NavigateTo
from anticipate.behaviors.safety import SafetyGuard
from anticipate.config import Config
from anticipate.testing.scripted import ScriptedRobot


class _Drive(py_trees.behaviour.Behaviour):
    """Commands a forward velocity every tick (counts its ticks)."""

    def __init__(self):
        super().__init__("drive")
        self.robot = None
        self.ticks = 0

    def setup(self, **kwargs):
        self.robot = kwargs["robot"]

    def update(self):
        self.ticks += 1
        self.robot.set_base_velocity(0.5, 0.0, 0.0)
        return Status.RUNNING


def test_stale_state_stops_the_base_and_holds_the_child():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    drive = _Drive()
    guard = SafetyGuard("guard", drive, cfg)
    runner = MissionRunner(guard, robot, cfg, {})
    runner.step(5)
    assert drive.ticks == 5 and robot.commanded_velocity[0] == 0.5
    robot.freeze_state()
    runner.step(int(cfg.safety.stale_state_timeout * cfg.tree.tick_rate) + 2)
    assert guard.status is Status.RUNNING
    assert np.allclose(robot.commanded_velocity, 0.0)
    assert "stale state" in guard.feedback_message
    held_ticks = drive.ticks
    x = robot.pose[0]
    runner.step(10)
    assert drive.ticks == held_ticks, "the child is not ticked while the state is stale"
    assert abs(robot.pose[0] - x) < 1e-9, "the robot does not move on stale state"
    robot.freeze_state(False)
    runner.step(2)
    assert drive.ticks > held_ticks and drive.status is Status.RUNNING


def test_stale_for_too_long_fails_with_stale_state_and_cancels():
    cfg = Config()
    robot = ScriptedRobot(cfg, nav_speed=0.2)
    nav = NavigateTo("nav", Keys.NAV_GOAL, cfg)
    guard = SafetyGuard("guard", nav, cfg)
    runner = MissionRunner(guard, robot, cfg, {Keys.NAV_GOAL: np.array([10.0, 0.0, 0.0])})
    runner.step(3)
    handle = robot.active_navigation
    robot.freeze_state()
    runner.step(int(cfg.tree.tick_rate))
    x = robot.pose[0]
    runner.step(int(cfg.tree.tick_rate))
    assert robot.pose[0] == x and guard.status is Status.RUNNING
    runner.tick_until(lambda: False, int((cfg.tree.stale_state_abort + 2) * cfg.tree.tick_rate))
    assert guard.status is Status.FAILURE
    assert runner.result().status == "stale_state"
    assert handle.status().state.value == "cancelled"
