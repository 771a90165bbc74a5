"""Replay of tick recordings against the live tree, stable node ids, and ``anticipate replay``."""

import json
import subprocess
import sys

import py_trees
import pytest
from py_trees.common import Status

from anticipate.app import runner as runner_module
from anticipate.app.cli import main
from anticipate.app.replay import failures_text, load_recording, node_timelines, replay, state_at
from anticipate.app.runner import MissionRunner, read_recording, read_recording_tree, to_jsonable
from anticipate.behaviors.perception import scene_model_perception
from anticipate.config import Config, apply_overrides
from anticipate.testing.scripted import ScriptedRobot, lab_world
from anticipate.trees import load_builtin
from anticipate.trees.ids import assign_ids, tree_structure

_IDS_SCRIPT = """
import json
from anticipate.trees import load_builtin
from anticipate.trees.ids import assign_ids
print(json.dumps([str(i) for i in assign_ids(load_builtin("mission"))]))
"""


def _live_state(root):
    nodes = {str(n.id): (n.status.value, n.feedback_message) for n in root.iterate()}
    board = {key: json.loads(json.dumps(to_jsonable(value)))
             for key, value in py_trees.blackboard.Blackboard.storage.items()}
    return nodes, board


def _record(path, ticks, act=None, cfg=None, robot_setup=None):
    """Runs the mission on the scripted world tick by tick; the live state after every tick."""
    cfg = cfg or Config()
    robot, bb = lab_world(cfg)
    if robot_setup is not None:
        robot_setup(robot)
    root = load_builtin("mission", cfg, perceive=scene_model_perception)
    live = []
    with MissionRunner(root, robot, cfg, bb, record_path=path) as runner:
        runner.tree.add_post_tick_handler(lambda tree: live.append(_live_state(root)))
        for tick in range(1, ticks + 1):
            if act is not None:
                act(tick, robot, root)
            runner.step()
    return root, live


def _let_go_while_carrying(tick, robot, root):
    carry = next(n for n in root.iterate() if n.name == "Carry compliantly")
    if carry.status is Status.RUNNING and robot.held is not None:
        robot.person_lets_go()


def _stale_from_tick_100(tick, robot, root):
    robot.freeze_state(tick >= 100)


SCENARIOS = {
    "plain": dict(ticks=600),
    "navigation fails": dict(ticks=400, robot_setup=lambda r: r.script_failure("navigate", "no_progress",
                                                                                 after=1.0)),
    "person lets go": dict(ticks=400, act=_let_go_while_carrying),
    "stale state": dict(ticks=300, act=_stale_from_tick_100,
                        cfg=apply_overrides(Config(), {"tree": {"stale_state_abort": 3.0}})),
}


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_replay_at_every_tick_is_the_live_tree(tmp_path, scenario):
    path = tmp_path / "ticks.jsonl"
    _, live = _record(path, **SCENARIOS[scenario])
    rec = load_recording(tmp_path)
    states = list(replay(rec))
    assert len(states) == len(live) == len(rec.ticks)
    for state, (nodes, board) in zip(states, live, strict=True):
        assert state.agreed, f"tick {state.tick}"
        assert state.nodes == nodes, f"tick {state.tick}"
        assert state.blackboard, "the recording has blackboard keys"
        assert {key: board[key] for key in state.blackboard} == state.blackboard, f"tick {state.tick}"
    statuses = {s for state in states for s, _ in state.nodes.values()}
    assert statuses == {"SUCCESS", "FAILURE", "RUNNING", "INVALID"}
    if scenario == "stale state":
        assert any("stale state" in f for state in states for _, f in state.nodes.values())
        assert states[-1].blackboard["/mission/failure"] == "stale_state"


def test_replay_at_a_tick_and_at_a_time(tmp_path):
    path = tmp_path / "ticks.jsonl"
    _, live = _record(path, 300)
    rec = load_recording(path)
    for n in (1, 57, 150, 300):
        state = state_at(rec, tick=n)
        assert state.tick == n and (state.nodes, state.blackboard) == (
            live[n - 1][0], {k: live[n - 1][1][k] for k in state.blackboard})
    t = rec.ticks[149]["time"]
    assert state_at(rec, at=t).tick == 150
    assert state_at(rec, at=t + 0.01).tick == 150, "the last tick at or before the time"
    assert state_at(rec).tick == 300


def test_ids_are_derived_from_paths_and_the_same_in_every_process():
    first, second = load_builtin("mission"), load_builtin("mission")
    ids = list(assign_ids(first))
    assert ids == list(assign_ids(second))
    assert len(set(ids)) == len(list(first.iterate()))
    out = subprocess.run([sys.executable, "-c", _IDS_SCRIPT], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == [str(i) for i in ids]


def test_siblings_of_the_same_name_get_different_ids():
    a, b = py_trees.behaviours.Success("Stop"), py_trees.behaviours.Success("Stop")
    root = py_trees.composites.Sequence("S", memory=True, children=[a, b])
    assign_ids(root)
    assert a.id != b.id
    moved = py_trees.composites.Sequence("S", memory=True, children=[py_trees.behaviours.Success("Stop")])
    assign_ids(moved)
    assert moved.children[0].id == a.id, "the same path is the same id"


def test_the_runner_assigns_ids_and_the_header_holds_the_tree(tmp_path):
    cfg = Config()
    robot, bb = lab_world(cfg)
    root = load_builtin("mission", cfg, perceive=scene_model_perception)
    expected = [str(i) for i in assign_ids(load_builtin("mission", cfg, perceive=scene_model_perception))]
    with MissionRunner(root, robot, cfg, bb, record_path=tmp_path / "t.jsonl") as runner:
        runner.step(5)
    assert {str(n.id) for n in root.iterate()} == set(expected)
    tree = read_recording_tree(tmp_path / "t.jsonl")
    assert tree == tree_structure(root)
    assert [n["id"] for n in tree["nodes"]] == expected
    nodes = {n["id"]: n for n in tree["nodes"]}
    mission = nodes[tree["root"]]
    assert (mission["name"], mission["type"], mission["parent"]) == ("Mission", "Parallel", None)
    assert mission["params"]["policy"] == "SuccessOnSelected"
    assert mission["params"]["selected"] == [mission["children"][1]]
    retry = next(n for n in tree["nodes"] if n["name"] == "Table task attempts")
    assert retry["type"] == "Retry" and retry["params"] == {"num_failures": cfg.tree.task_attempts}
    arrange = next(n for n in tree["nodes"] if n["name"] == "Arrange layout")
    assert arrange["type"] == "Selector" and arrange["params"] == {"memory": False}
    for node in tree["nodes"]:
        assert all(nodes[c]["parent"] == node["id"] for c in node["children"])


def test_ids_do_not_change_the_recorded_ticks(tmp_path, monkeypatch):
    _record(tmp_path / "with.jsonl", 300)
    monkeypatch.setattr(runner_module, "assign_ids", lambda root: None)
    _record(tmp_path / "without.jsonl", 300)
    with_ids = (tmp_path / "with.jsonl").read_text().splitlines()
    without = (tmp_path / "without.jsonl").read_text().splitlines()
    assert with_ids[1:] == without[1:] and with_ids[0] != without[0]


def test_repeated_sibling_names_are_told_apart_by_the_rebuilt_tree(tmp_path):
    class Steps(py_trees.behaviour.Behaviour):
        def __init__(self, name, script):
            super().__init__(name)
            self.script = list(script)

        def update(self):
            return self.script.pop(0) if self.script else Status.SUCCESS

    run, ok = Status.RUNNING, Status.SUCCESS
    first, second = Steps("Stop", [run, ok]), Steps("Stop", [run, run, ok])
    root = py_trees.composites.Sequence("S", memory=True, children=[first, second])
    live = []
    with MissionRunner(root, ScriptedRobot(Config()), Config(), {}, record_path=tmp_path / "t.jsonl") as runner:
        runner.tree.add_post_tick_handler(lambda tree: live.append(_live_state(root)[0]))
        runner.step(5)
    rec = load_recording(tmp_path / "t.jsonl")
    assert [n[0] for n in rec.ticks[2]["nodes"]] == ["Stop", "S"], "tick 3 ran the second Stop alone"
    assert [state.nodes for state in replay(rec)] == live


def test_failures_name_the_failing_leafs_path(tmp_path):
    _record(tmp_path / "ticks.jsonl", 300,
            robot_setup=lambda r: r.script_failure("navigate", "no_progress", after=1.0))
    text = failures_text(load_recording(tmp_path))
    leaf = ("Mission / Safety guard / Separation guard / Arrange layout / Until the layout is empty / "
            "Next slot / Tables first / Table task attempts / Table task / Approach while anticipating / "
            "Drive to the pickup pose / "
            "Drive to the pickup pose: attempt / Drive to pickup_goal -- failed (no_progress)")
    assert leaf in text
    assert '/mission/failure = "no_progress"' in text
    failing = [line for line in text.splitlines() if "Drive to pickup_goal -- failed" in line]
    assert len(failing) == 1, "one failure of the drive"


def test_node_timeline_lists_its_status_changes(tmp_path, capsys):
    root, live = _record(tmp_path / "ticks.jsonl", 300,
                         robot_setup=lambda r: r.script_failure("navigate", "no_progress", after=1.0))
    drives = [n for n in root.iterate() if n.name == "Drive to pickup_goal"]
    assert len(drives) > 1
    assert main(["replay", str(tmp_path), "--node", "drive to PICKUP_goal"]) == 0
    blocks: dict[str, list] = {}
    for line in capsys.readouterr().out.splitlines():
        if line.startswith("Mission / "):
            current = blocks.setdefault(line.split(" (ran in")[0], [])
        elif line.startswith("  tick"):
            current.append((int(line.split()[1]), line.split()[4]))
    assert len(blocks) == len(drives)
    for node in drives:
        changes, previous = [], "INVALID"
        for tick, (nodes, _) in enumerate(live, 1):
            if nodes[str(node.id)][0] != previous:
                previous = nodes[str(node.id)][0]
                changes.append((tick, previous))
        path = " / ".join(n.name for n in reversed([node, *_ancestors(node)]))
        assert blocks[path] == changes
    table_drive = blocks[" / ".join(n.name for n in reversed([drives[0], *_ancestors(drives[0])]))]
    assert [status for _, status in table_drive][:3] == ["RUNNING", "FAILURE", "INVALID"]
    stops = sum(n.name == "Stop" for n in root.iterate())
    assert stops > 1 and node_timelines(load_recording(tmp_path), "stop").count("Mission / ") == stops


def _ancestors(node):
    while node.parent is not None:
        node = node.parent
        yield node


def test_replay_cli_prints_the_tree_and_the_blackboard(tmp_path, capsys):
    _record(tmp_path / "ticks.jsonl", 100)
    assert main(["replay", str(tmp_path), "--tick", "40", "--ascii"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("tick 40 of 100 at 1.95 s, RUNNING (* ran in this tick)")
    assert out[1] == "* /_/ Mission [*]"
    assert any(line.startswith("*     --> Project predicted persons [*] -- ") for line in out)
    assert "blackboard (the keys written up to this tick):" in out
    assert "  /mission/failure: null" in out


def _error(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_replay_cli_errors_are_one_line(tmp_path, capsys):
    assert "no such file" in _error(capsys, ["replay", str(tmp_path / "nothing")])
    _record(tmp_path / "ticks.jsonl", 20)
    assert "no tick 21" in _error(capsys, ["replay", str(tmp_path), "--tick", "21"])
    assert "beyond the end" in _error(capsys, ["replay", str(tmp_path), "--at", "100"])
    (tmp_path / "bad.jsonl").write_text("{not json\n")
    assert "bad.jsonl:1" in _error(capsys, ["replay", str(tmp_path / "bad.jsonl")])


def test_a_recording_without_the_tree(tmp_path, capsys):
    _record(tmp_path / "ticks.jsonl", 50)
    old = tmp_path / "old.jsonl"
    old.write_text("".join(json.dumps(t) + "\n" for t in read_recording(tmp_path / "ticks.jsonl")))
    for argv in (["--tick", "3"], ["--failures"], []):
        err = _error(capsys, ["replay", str(old), *argv])
        assert "has no tree in its first line" in err
    assert main(["replay", str(old), "--node", "Layout empty?"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "no tree" in out[0] and out[1] == "Layout empty?" and "FAILURE" in out[2]
