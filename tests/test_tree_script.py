"""Tree tests without a simulator (anticipate.testing.tree_script): scripted leaves, expectations,
and the mission's recovery branches as scripts (tests/data/tree_tests/)."""

from __future__ import annotations

from pathlib import Path

import pytest

from anticipate.testing.tree_script import (
    TreeScriptError,
    TreeTestFailure,
    load_tree_script,
    run_tree_script,
    tree_script_from_mapping,
)

SCRIPTS = sorted((Path(__file__).parent / "data" / "tree_tests").glob("*.yaml"))


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.stem)
def test_mission_recovery_branch(path):
    result = run_tree_script(load_tree_script(path), source=str(path))
    result.check()


def test_scripted_statuses_repeat_their_last_and_writes_land_on_their_tick():
    script = tree_script_from_mapping({
        "tree": "navigation", "ticks": 4, "unscripted": "RUNNING",
        "leaves": {"Drive to nav_goal": {"statuses": ["RUNNING", "SUCCESS"],
                                         "writes": [{"tick": 2, "key": "/task/side", "value": -1}]}},
        "expect": [{"tick": 1, "status": {"Drive to nav_goal": "RUNNING"}},
                   {"tick": 2, "status": {"Drive to nav_goal": "SUCCESS"}, "blackboard": {"/task/side": -1}}],
    })
    result = run_tree_script(script)
    result.check()
    assert result.ticks == 2 and result.root_status == "SUCCESS"


def test_unmet_expectations_are_reported_one_line_each():
    script = tree_script_from_mapping({
        "tree": "navigation", "ticks": 3, "unscripted": "RUNNING",
        "expect": [{"tick": 1, "status": {"Drive to nav_goal": "SUCCESS"}, "ran": ["Retry navigation"],
                    "blackboard": {"/task/side": 1}},
                   {"tick": 9, "status": {"Drive to nav_goal": "RUNNING"}}],
    })
    result = run_tree_script(script)
    assert len(result.failures) == 4, result.failures
    assert "status.Drive to nav_goal: expected SUCCESS, got RUNNING" in result.failures[0]
    assert "tick 9: never reached" in result.failures[-1]
    with pytest.raises(TreeTestFailure):
        result.check()


@pytest.mark.parametrize(("data", "message"), [
    ({"tree": "nope"}, "tree: expected one of"),
    ({"tree": "mission", "leaves": {"Wait for the person": ["MAYBE"]}}, "leaves.Wait for the person.statuses[0]"),
    ({"tree": "mission", "ticks": 0}, "ticks: must be between 1 and"),
    ({"tree": "mission", "stale_state": [5, 2]}, "stale_state: expected [first, last]"),
    ({"tree": "mission", "expect": [{"tick": 1, "colour": "red"}]}, "expect[0].colour: unknown key"),
])
def test_bad_scripts_are_one_line_errors(data, message):
    with pytest.raises(TreeScriptError, match=None) as err:
        tree_script_from_mapping(data, source="s.yaml")
    assert str(err.value).startswith("s.yaml: ") and message in str(err.value)
    assert "\n" not in str(err.value)


def test_a_leaf_the_tree_does_not_have_is_named():
    script = tree_script_from_mapping({"tree": "navigation", "leaves": {"Fly": ["SUCCESS"]}}, "s.yaml")
    with pytest.raises(TreeScriptError, match="s.yaml: leaves.Fly: no leaf of that name or class"):
        run_tree_script(script, source="s.yaml")


def test_cli_runs_a_script_on_a_tree_file_and_reports_unmet_expectations(tmp_path, capsys):
    from anticipate.app.cli import main

    tree = tmp_path / "mission.xml"
    assert main(["tree", "show", "mission", "--format", "xml", "--out", str(tree)]) == 0
    assert main(["tree", "test", str(tree), "--script", str(SCRIPTS[0])]) == 0
    bad = tmp_path / "s.yaml"
    bad.write_text("tree: mission\nticks: 2\nunscripted: SUCCESS\nexpect: [{tick: 1, status: {Mission: FAILURE}}]\n")
    capsys.readouterr()
    assert main(["tree", "test", "--script", str(bad)]) == 1
    assert "status.Mission: expected FAILURE, got SUCCESS" in capsys.readouterr().err
    bad.write_text("tree: mission\nleaves: {Fly: [SUCCESS]}\n")
    assert main(["tree", "test", "--script", str(bad)]) == 2
