"""The speed-and-separation guard in the tree, tick by tick on the scripted world: the
SeparationMonitor's feedback, the built-in trees that carry it, and the carry's exemption."""

from __future__ import annotations

import re

import numpy as np
import py_trees
from py_trees.common import Access, Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.carry import CarryCompliant, far_end_person
from anticipate.behaviors.common import Keys
from anticipate.behaviors.perception import scene_model_perception
from anticipate.behaviors.separation import SeparationMonitor, separation_message
from anticipate.config import Config
from anticipate.robot.separation import SeparationStatus
from anticipate.testing.scripted import ScriptedRobot, lab_world
from anticipate.trees import load_builtin, load_subtree
from anticipate.trees.xml_reader import read_tree


class Drive(py_trees.behaviour.Behaviour):
    """Commands the base forward every tick (a leaf that drives)."""

    def __init__(self, speed: float = 0.6) -> None:
        super().__init__("Drive")
        self.speed = speed
        self.robot: ScriptedRobot | None = None

    def setup(self, **kwargs):
        self.robot = kwargs.get("robot")

    def update(self) -> Status:
        assert self.robot is not None
        self.robot.set_base_velocity(self.speed, 0.0, 0.0)
        return Status.RUNNING


def test_the_messages_say_what_the_guard_does():
    assert separation_message(SeparationStatus()) == "clear"
    assert separation_message(SeparationStatus("limiting", 0.434, 3, 1.2, 1.5)) == \
        "limiting to 43% for track 3 at 1.20 m"
    assert separation_message(SeparationStatus("stopped", 0.0, 3, 0.61, 0.95)) == \
        "stopped for track 3 at 0.61 m (needs 0.95 m)"


def test_the_monitor_reports_clear_limiting_and_stopped():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    monitor = SeparationMonitor("Separation guard", Drive())
    runner = MissionRunner(monitor, robot, cfg, {})
    runner.step()
    assert monitor.feedback_message == "clear" and monitor.status is Status.RUNNING
    robot.move_person(3, (robot.pose[0] + 1.5, 0.0), velocity=(-1.2, 0.0))  # walking at the robot
    runner.step()
    assert re.fullmatch(r"limiting to \d+% for track 3 at \d\.\d\d m", monitor.feedback_message)
    scale = robot.separation_status().scale
    assert 0.0 < scale < 1.0
    assert np.isclose(robot.commanded_velocity[0], 0.6 * scale)
    for _ in range(40):
        runner.step()
        if robot.separation_status().state == "stopped":
            break
    assert re.fullmatch(r"stopped for track 3 at -?\d\.\d\d m \(needs \d\.\d\d m\)", monitor.feedback_message)
    assert np.allclose(robot.commanded_velocity, 0.0)
    assert robot.separation_status().stops == 1
    robot.remove_person(3)
    runner.step()
    assert monitor.feedback_message == "clear"
    assert robot.separation_status().limited_time > 0.0


def test_the_monitor_is_a_tree_file_node_in_the_built_in_trees():
    root = read_tree('<root BTCPP_format="4"><BehaviorTree ID="T"><SeparationMonitor name="g">'
                     '<AlwaysSuccess/></SeparationMonitor></BehaviorTree></root>')
    assert isinstance(root, SeparationMonitor)
    for tree in ("mission", "corner_run", "carry_experiment", "navigation"):
        for anticipation in (True, False):
            if tree == "navigation" and not anticipation:
                continue
            root = load_builtin(tree, Config(), anticipation=anticipation)
            monitors = [n for n in root.iterate() if isinstance(n, SeparationMonitor)]
            assert len(monitors) == 1, tree


def test_the_corner_run_ends_with_the_navigation_under_the_monitor():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    root = load_builtin("corner_run", cfg)
    runner = MissionRunner(root, robot, cfg, {Keys.NAV_GOAL: np.array([1.0, 0.0, 0.0])})
    runner.tick_until(lambda: False, 400)
    assert root.status is Status.SUCCESS


def _grasped(cfg):
    robot, bb = lab_world(cfg)
    robot.pose[:] = [4.0 - 1.35, 0.0, 0.0]
    bb[Keys.OBJECT_ID] = "table_1"
    grasp = load_subtree("table_task", "Grasp", name="Grasp table", cls="table", config=cfg,
                         perceive=scene_model_perception)
    MissionRunner(grasp, robot, cfg, bb).tick_until(lambda: False, 1000)
    assert grasp.status is Status.SUCCESS
    reader = py_trees.blackboard.Client(name="reader")
    reader.register_key(Keys.PERCEIVED, access=Access.READ)
    bb[Keys.PERCEIVED] = reader.get(Keys.PERCEIVED)
    return robot, bb


def test_the_co_carrier_is_exempt_while_carrying_and_a_bystander_stops_the_base():
    cfg = Config()
    robot, bb = _grasped(cfg)
    robot.set_compliance(True, 7.5)
    robot.script_guidance((4.0, 4.0))
    leaf = CarryCompliant("carry", cfg, anticipation=True)
    runner = MissionRunner(leaf, robot, cfg, bb)
    runner.step(20)
    assert leaf.partner == 1 and robot.separation_status().exempt == (1,)
    assert np.hypot(*robot.commanded_velocity[:2]) > 0.01
    # a bystander steps right up to the robot: the base stands, the carry goes on, compliant
    robot.move_person(9, robot.pose[:2] + [0.0, -0.55])
    runner.step(20)
    assert leaf.status is Status.RUNNING
    assert robot.separation_status().state == "stopped" and robot.separation_status().nearest_track == 9
    assert np.allclose(robot.commanded_velocity, 0.0)
    assert robot.compliance_enabled()
    held = robot.pose.copy()
    runner.step(10)
    assert np.allclose(robot.pose, held)
    robot.remove_person(9)
    runner.tick_until(lambda: leaf.status is Status.SUCCESS, 4000)
    assert leaf.status is Status.SUCCESS
    assert robot.separation_status().exempt == ()  # cleared when the carry ended


def test_the_partner_is_the_person_at_the_far_end():
    cfg = Config()
    robot, _ = lab_world(cfg)
    robot.move_person(4, (5.4, 0.1))
    robot.move_person(5, (2.0, 2.0))
    persons = robot.scene_model().persons
    assert far_end_person(persons, (4.0, 0.0, 0.0), 1.6, (2.65, 0.0), 0.8) in (1, 4)
    assert far_end_person([p for p in persons if p.track_id == 5], (4.0, 0.0, 0.0), 1.6, (2.65, 0.0), 0.8) is None
    assert far_end_person(persons, (4.0, 0.0, 0.0), None, (2.65, 0.0), 0.8) is None
