"""The mission runner: ticking, recording, events, stall guard, results."""

import dataclasses
import json

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from anticipate.app.runner import MissionRunner, read_recording, to_jsonable
from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.perception import scene_model_perception
from anticipate.config import Config, ConfigError, apply_overrides
from anticipate.errors import UserError
from anticipate.scene import Layout, ObjectClass, Slot
from anticipate.testing.scripted import ScriptedRobot, lab_world
from anticipate.trees import load_builtin


class _Count(RobotBehaviour):
    def __init__(self, n):
        super().__init__("count")
        self.n = n
        self.seen = 0
        self._bb = self.bb((Keys.NAV_GOAL, Access.WRITE))

    def update(self):
        self.seen += 1
        self._bb.set(Keys.NAV_GOAL, np.array([self.seen, 0.0, 0.0]))
        self.feedback_message = f"tick {self.seen}"
        return Status.SUCCESS if self.seen >= self.n else Status.RUNNING


def test_run_ticks_at_the_configured_rate_of_the_robot_clock():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    leaf = _Count(11)
    result = MissionRunner(leaf, robot, cfg, {}).run(max_time=60.0)
    assert result.status == "success" and result.ticks == 11
    assert result.sim_time == pytest.approx(10 / cfg.tree.tick_rate)


def test_recording_reads_back_nodes_statuses_and_blackboard_changes(tmp_path):
    cfg = Config()
    robot = ScriptedRobot(cfg)
    path = tmp_path / "rec.jsonl"
    with MissionRunner(_Count(3), robot, cfg, {}, record_path=path) as runner:
        runner.run(10.0)
    ticks = read_recording(path)
    assert [t["tick"] for t in ticks] == [1, 2, 3]
    assert ticks[0]["nodes"] == [["count", "RUNNING", "tick 1"]]
    assert ticks[-1]["status"] == "SUCCESS"
    assert ticks[1]["blackboard"][Keys.NAV_GOAL] == [2.0, 0.0, 0.0]
    assert all(json.loads(line) for line in path.read_text().splitlines())


def test_recording_of_the_mission_only_lists_changes(tmp_path):
    cfg = Config()
    robot, bb = lab_world(cfg, with_chair=False)
    path = tmp_path / "mission.jsonl"
    with MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg, bb,
                       record_path=path) as runner:
        runner.step(40)
    ticks = read_recording(path)
    assert len(ticks) == 40
    first = ticks[0]
    names = [n[0] for n in first["nodes"]]
    assert "Wait for the person" in names and "Mission" in names
    goal_changes = [t for t in ticks if Keys.PICKUP_GOAL in t["blackboard"]]
    assert len(goal_changes) == 1, "a goal re-written with the same value is not a change"


def test_read_recording_rejects_garbage(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{not json\n")
    with pytest.raises(UserError):
        read_recording(bad)
    with pytest.raises(UserError):
        read_recording(tmp_path / "missing.jsonl")


class _Stall(ScriptedRobot):
    """A robot whose clock jumps once (a tick that came far too late)."""

    def spin(self, duration):
        if 0.95 < self.time < 1.0:
            duration += 1.0
        super().spin(duration)


def test_stall_guard_stops_the_base():
    cfg = Config()
    robot = _Stall(cfg)
    events = []

    class _Drive(RobotBehaviour):
        def update(self):
            if robot.time < 0.9:
                self.robot.set_base_velocity(0.3, 0.0, 0.0)
            return Status.RUNNING

    runner = MissionRunner(_Drive("drive"), robot, cfg, {}, on_event=events.append)
    runner.step(19)
    assert robot.commanded_velocity[0] == 0.3
    runner.step(3)
    assert runner.stalls == 1
    assert np.allclose(robot.commanded_velocity, 0.0)
    assert any("tick stalled" in e for e in events)


def test_bad_tick_rate_is_a_user_error():
    with pytest.raises(ConfigError, match=r"^overrides: tree\.tick_rate: "):
        apply_overrides(Config(), {"tree": {"tick_rate": 0.0}})
    # a config built in code skips the file validator: the runner still refuses it
    cfg = dataclasses.replace(Config(), tree=dataclasses.replace(Config().tree, tick_rate=0.0))
    with pytest.raises(UserError):
        MissionRunner(_Count(1), ScriptedRobot(cfg), cfg, {}).run(1.0)


def test_a_new_runner_starts_from_a_clean_blackboard():
    cfg = Config()
    robot, bb = lab_world(cfg)
    bb[Keys.LAYOUT] = Layout([Slot("C9", ObjectClass.CHAIR, 1.0, 1.0, 0.0)])
    robot.objects.pop("chair_1")
    r1 = MissionRunner(load_builtin("mission", cfg, perceive=scene_model_perception), robot, cfg, bb).run(5.0)
    assert r1.status == "no_object_for_slot"
    r2 = MissionRunner(_Count(1), ScriptedRobot(cfg), cfg, {}).run(1.0)
    assert r2.status == "success"
    client = py_trees.blackboard.Client(name="check")
    client.register_key(Keys.FAILURE, access=Access.READ)
    assert client.get(Keys.FAILURE) is None


def test_to_jsonable_handles_scene_types():
    slot = Slot("T1", ObjectClass.TABLE, 1.0, 2.0, 0.5)
    assert to_jsonable(slot)["slot"] == "T1"
    assert to_jsonable(Layout([slot])) == {"slots": ["T1"]}
    assert to_jsonable(np.array([1.23456, np.nan])) [0] == 1.2346
    assert to_jsonable(float("nan")) == "nan"
    assert isinstance(to_jsonable(object()), str)
