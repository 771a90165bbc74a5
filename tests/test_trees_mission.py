"""The mission tree on the scripted world, the tree registry and ``anticipate tree show``."""

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from anticipate.app.cli import main
from anticipate.app.runner import MissionRunner
from anticipate.behaviors.common import Keys
from anticipate.behaviors.perception import scene_model_perception
from anticipate.config import Config
from anticipate.experiments.profiling import bench_tick
from anticipate.scene import Layout, ObjectClass, Slot
from anticipate.testing.scripted import lab_world
from anticipate.trees import TREES, load_builtin, mission_blackboard
from anticipate.trees.render import tree_dot, write_tree


def _get(key):
    c = py_trees.blackboard.Client(name="reader")
    c.register_key(key, access=Access.READ)
    return c.get(key)


def test_mission_places_the_table_then_the_chair_and_empties_the_layout():
    cfg = Config()
    robot, bb = lab_world(cfg)
    events = []
    root = load_builtin("mission", cfg, anticipation=True, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb, on_event=events.append)
    result = runner.run(max_time=300.0)
    assert result.status == "success", result
    assert len(_get(Keys.LAYOUT)) == 0
    assert [p["id"] for p in result.placements] == ["T1", "C1"], "tables first, then chairs"
    assert all(p["trans_error_m"] < 0.05 for p in result.placements)
    assert robot.virtual_obstacle_updates > 0, "Alg. 1 ran beside the mission"
    placed = [e for e in events if "placed" in e]
    assert len(placed) == 2 and "table_1 in slot T1" in placed[0]
    assert result.ticks > 100 and result.sim_time > 10.0


def test_baseline_mission_uses_the_touchscreen_and_no_alg1():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    robot.script_touchscreen({"table": "table_1", "side": -1}, at=cfg.baseline.touchscreen_delay)
    root = load_builtin("mission", cfg, anticipation=False, perceive=scene_model_perception)
    names = {n.name for n in root.iterate()}
    assert "Touchscreen input" in names and "Project predicted persons" not in names
    runner = MissionRunner(root, robot, cfg, bb)
    carry = [n for n in root.iterate() if n.name == "Carry compliantly"][0]
    runner.tick_until(lambda: carry.status is Status.RUNNING, 4000)
    assert carry.status is Status.RUNNING
    assert robot.time >= cfg.baseline.touchscreen_delay
    assert robot.virtual_obstacle_updates == 0


def test_mission_with_an_empty_layout_succeeds_at_once():
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([])
    runner = MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg, bb)
    assert runner.tick_once() is Status.SUCCESS


def test_slot_without_an_object_is_a_named_failure():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    bb[Keys.LAYOUT] = Layout([Slot("C9", ObjectClass.CHAIR, 1.0, 1.0, 0.0)])
    runner = MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg, bb)
    result = runner.run(10.0)
    assert result.status == "no_object_for_slot"


def test_mission_times_out_with_status_timeout_and_stops():
    cfg = Config()
    robot, bb = lab_world(cfg, person=False)
    runner = MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg, bb)
    result = runner.run(max_time=3.0)
    assert result.status == "timeout"
    assert np.allclose(robot.commanded_velocity, 0.0)


def test_mission_blackboard_copies_the_layout():
    layout = Layout([Slot("T1", ObjectClass.TABLE, 0, 0, 0)])
    bb = mission_blackboard(layout)
    bb[Keys.LAYOUT].remove("T1")
    assert len(layout) == 1


@pytest.mark.parametrize("name", sorted(TREES))
@pytest.mark.parametrize("anticipation", [True, False])
def test_every_registered_tree_builds_and_renders(name, anticipation):
    root = load_builtin(name, Config(), anticipation=anticipation)
    text = py_trees.display.ascii_tree(root)
    assert root.name in text
    dot = tree_dot(root)
    assert dot.lstrip().startswith("digraph") and "->" in dot


def test_subtrees_are_reused_not_shared_nodes():
    root = load_builtin("mission", Config())
    ids = [n.id for n in root.iterate()]
    assert len(ids) == len(set(ids))
    navs = [n for n in root.iterate() if n.name.startswith("Drive to pickup_goal")]
    # the same builder in the table task, the chair task and the chair's re-grasp
    assert len(navs) == 3


def test_tree_show_prints_the_mission(capsys):
    assert main(["tree", "show", "mission"]) == 0
    out = capsys.readouterr().out
    for name in ("Mission", "Project predicted persons", "Safety guard", "Table task", "Chair task",
                 "Carry compliantly", "Update layout"):
        assert name in out


def test_tree_show_writes_dot_and_png(tmp_path, capsys):
    assert main(["tree", "show", "table_task", "--format", "dot", "--out", str(tmp_path / "t.dot")]) == 0
    assert (tmp_path / "t.dot").read_text().startswith("digraph")
    assert main(["tree", "show", "navigation", "--out", str(tmp_path / "n.png")]) == 0
    assert (tmp_path / "n.png").read_bytes()[:4] == b"\x89PNG"


def test_tree_show_unknown_name_is_a_user_error(capsys):
    assert main(["tree", "show", "nope"]) == 2
    assert "unknown tree 'nope'" in capsys.readouterr().err


def test_write_tree_rejects_an_unknown_format(tmp_path):
    from anticipate.errors import UserError
    with pytest.raises(UserError):
        write_tree(load_builtin("mission"), tmp_path / "x.gif")


def test_bench_tick_measures_a_positive_time():
    ms = bench_tick(ticks=50)
    assert 0.0 < ms < 1000.0


def test_baseline_mission_with_a_guiding_person_completes():
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    robot.script_touchscreen({"table": "table_1", "side": -1}, at=cfg.baseline.touchscreen_delay)
    robot.script_guidance((4.0, 4.0), pull=0.06, stop_radius=0.2)
    root = load_builtin("mission", cfg, anticipation=False, perceive=scene_model_perception)
    result = MissionRunner(root, robot, cfg, bb).run(max_time=300.0)
    assert result.status == "success", result
    assert result.placements[0]["id"] == "T1"
    # without the goal term the table ends where the person left it: near, not exact
    assert result.placements[0]["trans_error_m"] < 0.5


def test_anticipation_mission_with_a_guiding_person_is_faster_than_alone():
    durations = {}
    for guide in (False, True):
        cfg = Config()
        robot, bb = lab_world(cfg, with_chair=False)
        if guide:
            robot.script_guidance((4.0, 4.0), pull=0.06, stop_radius=0.8)
        result = MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg,
                               bb).run(max_time=300.0)
        assert result.status == "success"
        assert result.placements[0]["trans_error_m"] < 0.05, "the robot places precisely on its own"
        durations[guide] = result.sim_time
    assert durations[True] < durations[False]


def test_a_failed_task_ends_the_mission_with_its_own_reason():
    """With nothing else to do after a failed table task, the mission reports the task's named
    failure, not the fallback's ``no_object_for_slot``."""
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    robot.script_failure("navigate", "goal_in_collision", count=100)
    runner = MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg, bb)
    result = runner.run(120.0)
    assert result.status == "goal_in_collision", result


def test_a_failed_task_is_started_again_and_the_mission_goes_on():
    """The chair's grasp fails on every try of its first attempt (IK): the chair task fails,
    is started again from the arms stowed, and places the chair."""
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([s for s in bb[Keys.LAYOUT].slots if s.cls is ObjectClass.CHAIR])
    robot.script_failure("cartesian", "ik_unreachable", count=cfg.grasp.grasp_retries + 1, after=0.0)
    events = []
    root = load_builtin("mission", cfg, anticipation=True, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb, on_event=events.append)
    result = runner.run(max_time=300.0)
    assert result.status == "success", result
    assert [p["id"] for p in result.placements] == ["C1"]
    assert any("ik_unreachable" in e for e in events)
    starts = [e for e in events if "chair task:" in e]
    assert len(starts) == 2, starts


def test_a_task_failing_on_every_attempt_ends_the_mission_with_its_reason():
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([s for s in bb[Keys.LAYOUT].slots if s.cls is ObjectClass.CHAIR])
    robot.script_failure("cartesian", "ik_unreachable", count=100, after=0.0)
    events = []
    root = load_builtin("mission", cfg, anticipation=True, perceive=scene_model_perception)
    runner = MissionRunner(root, robot, cfg, bb, on_event=events.append)
    result = runner.run(max_time=300.0)
    assert result.status == "ik_unreachable", result
    assert len([e for e in events if "chair task:" in e]) == cfg.tree.task_attempts
