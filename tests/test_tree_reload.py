"""Reloading a changed tree file between ticks (``anticipate run --tree FILE --reload``), on the
scripted world: the new tree ticks, an invalid file is kept out, nothing is swapped while an
action runs, the recording logs the reload and unchanged nodes keep their ids."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from anticipate.app.runner import MissionRunner, read_recording
from anticipate.app.tree_reload import TreeReloader, action_in_progress, tree_files
from anticipate.behaviors.common import Keys
from anticipate.config import Config
from anticipate.testing.scripted import ScriptedRobot
from anticipate.trees.xml_reader import load_tree


@pytest.fixture(autouse=True)
def _fresh_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def _tree(body: str) -> str:
    return f'<root BTCPP_format="4">\n<BehaviorTree ID="T">\n{body}\n</BehaviorTree>\n</root>\n'


PAUSE = _tree('<Sequence name="Work">\n<Wait name="Pause" duration="100"/>\n</Sequence>')
OTHER = _tree('<Sequence name="Work">\n<Wait name="Other wait" duration="100"/>\n</Sequence>')
INVALID = _tree('<Sequence name="Work">\n<Wiat name="Typo"/>\n</Sequence>')
DRIVE = _tree('<Sequence name="Work">\n<NavigateTo name="Drive" goal_key="{/task/nav_goal}"/>\n'
              '<Wait name="Pause" duration="100"/>\n</Sequence>')


def _write(path: Path, text: str) -> None:
    """Writes ``text`` and moves the file's modification time on (a new stamp on any file system)."""
    before = path.stat().st_mtime_ns if path.exists() else 0
    path.write_text(text)
    os.utime(path, ns=(before + 10**9, before + 10**9))


def _setup(tmp_path: Path, text: str, blackboard: dict | None = None):
    cfg = Config()
    path = tmp_path / "tree.xml"
    _write(path, text)
    robot = ScriptedRobot(cfg)
    runner = MissionRunner(load_tree(path, config=cfg), robot, cfg, blackboard or {},
                           record_path=tmp_path / "ticks.jsonl")
    lines: list[str] = []
    reloader = TreeReloader(runner, path, on_event=lines.append)
    runner.tree.add_pre_tick_handler(reloader.pre_tick)
    return path, robot, runner, reloader, lines


def _ran(runner: MissionRunner) -> list[str]:
    return [n.name for n in runner.root.iterate() if n.id in runner.snapshot.visited]


def test_a_changed_file_ticks_its_tree_and_an_invalid_one_is_kept_out(tmp_path):
    path, robot, runner, reloader, lines = _setup(tmp_path, PAUSE)
    runner.step(3)
    first_root, first_pause = runner.root, runner.root.children[0]
    assert "Pause" in _ran(runner)
    _write(path, INVALID)
    runner.step(2)
    warnings = [line for line in lines if line.startswith("warning:")]
    assert warnings == [f"warning: {path}:4: unknown node ID 'Wiat' (did you mean 'Wait'?) "
                        "(the running tree is kept)"], lines
    assert runner.root is first_root and first_pause.status is Status.RUNNING and "Pause" in _ran(runner)
    _write(path, OTHER)
    runner.step(1)
    assert reloader.reloads == 1 and runner.root is not first_root
    assert _ran(runner) == ["Other wait", "Work"], "the new tree ticked"
    assert first_pause.status is Status.INVALID, "the old tree was stopped"
    assert runner.root.id == first_root.id, "a node at the same path keeps its id"
    assert runner.root.children[0].id != first_pause.id
    runner.close()
    ticks = read_recording(tmp_path / "ticks.jsonl")
    reloaded = [t for t in ticks if "reload" in t]
    assert len(reloaded) == 1 and reloaded[0]["tick"] == 6 and reloaded[0]["reload"]["source"] == str(path)
    assert [n["name"] for n in reloaded[0]["reload"]["tree"]["nodes"]] == ["Work", "Other wait"]
    assert [entry[0] for entry in reloaded[0]["nodes"]] == ["Other wait", "Work"]
    assert any("tree replaced by 'Work'" in event for event in runner.events)


def test_no_reload_while_an_action_runs(tmp_path):
    path, robot, runner, reloader, lines = _setup(tmp_path, DRIVE, {Keys.NAV_GOAL: np.array([1.5, 0.0, 0.0])})
    runner.step(2)
    drive = runner.root.children[0]
    assert drive.status is Status.RUNNING and drive.handle is not None
    _write(path, OTHER)
    waited = 0
    while reloader.reloads == 0:
        navigating = drive.handle is not None and not drive.handle.done
        runner.step(1)
        if reloader.reloads == 0:
            assert reloader.pending is not None
            waited += navigating
        assert waited < 2000
    assert waited > 10, "the new tree waited while the drive ran"
    assert not navigating, "the reload came once the navigation was done"
    assert robot.navigations[-1].done and np.hypot(*(robot.pose[:2] - [1.5, 0.0])) < 0.1
    assert any("waits until no action is in progress ('Drive' runs an action)" in line for line in lines), lines
    assert _ran(runner) == ["Other wait", "Work"]


def test_what_counts_as_an_action_in_progress():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    root = load_tree(Path(__file__).parent / "data" / "drive_and_look.xml", config=cfg)
    assert action_in_progress(root, robot) is None
    robot.set_compliance(True, 10.0)
    assert action_in_progress(root, robot) == "the arms are compliant (a carry)"
    robot.set_compliance(False)
    robot.set_base_velocity(0.3, 0.0, 0.0)
    robot.spin(0.2)
    assert action_in_progress(root, robot) == "the base moves"
    robot.stop_base()
    robot.spin(0.2)
    assert action_in_progress(root, robot) is None


def test_a_touched_file_is_no_change_and_included_files_are_watched(tmp_path):
    (tmp_path / "lib.xml").write_text(_tree('<Wait name="Pause" duration="100"/>').replace('ID="T"', 'ID="Lib"'))
    main = '<include path="lib.xml"/>\n<BehaviorTree ID="T"><SubTree ID="Lib"/></BehaviorTree>'
    text = f'<root BTCPP_format="4" main_tree_to_execute="T">\n{main}\n</root>\n'
    path, robot, runner, reloader, lines = _setup(tmp_path, text)
    assert tree_files(path) == [path.resolve(), (tmp_path / "lib.xml").resolve()]
    _write(path, text)
    runner.step(2)
    assert reloader.reloads == 0 and reloader.pending is None and lines == []
    _write(tmp_path / "lib.xml", (tmp_path / "lib.xml").read_text().replace("Pause", "Other wait"))
    runner.step(1)
    assert reloader.reloads == 1 and _ran(runner) == ["Other wait"]
    runner.close()
    assert json.loads((tmp_path / "ticks.jsonl").read_text().splitlines()[3])["reload"]["source"] == str(path)


def test_run_checks_tree_and_reload_before_dds_starts(tmp_path, capsys):
    from anticipate.app.cli import main

    assert main(["run", "--reload"]) == 2
    assert "--reload reloads the file of --tree FILE" in capsys.readouterr().err
    bad = tmp_path / "bad.xml"
    bad.write_text(INVALID)
    assert main(["run", "--tree", str(bad), "--reload"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:4: unknown node ID 'Wiat'" in err and err.count("\n") == 1


def test_replay_follows_the_reloaded_tree(tmp_path):
    from anticipate.app.replay import load_recording, node_timelines, render_state, replay, state_at

    path, robot, runner, reloader, lines = _setup(tmp_path, PAUSE)
    runner.step(3)
    _write(path, OTHER)
    runner.step(3)
    live = {n.id: (n.status.value, n.feedback_message) for n in runner.root.iterate()}
    runner.close()
    rec = load_recording(tmp_path)
    assert list(rec.reloads) == [4]
    states = list(replay(rec))
    assert all(s.agreed for s in states)
    assert [sorted(rec.path_of(i, s.tree[0])[-1] for i in s.ran) for s in states] == \
        [["Pause", "Work"]] * 3 + [["Other wait", "Work"]] * 3
    last = states[-1]
    assert {i: v for i, v in last.nodes.items()} == {str(i): v for i, v in live.items()}
    drawn = render_state(rec, state_at(rec, tick=5))
    assert "Other wait" in drawn and "Pause" not in drawn
    assert "Pause" in render_state(rec, state_at(rec, tick=3))
    timeline = node_timelines(rec, "Other wait")
    assert timeline.splitlines()[0] == "Work / Other wait (ran in 3 ticks)"
    assert "Pause (ran in 3 ticks)" in node_timelines(rec, "Pause")
