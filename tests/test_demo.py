"""``anticipate demo`` end to end in PyBullet on a shortened lab (tests/data/demo_small.yaml):
one table carried with the simulated co-carrier, one chair moved alone."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from anticipate.app.cli import main
from anticipate.app.commands.demo import run_demo
from anticipate.scenario import load_scenario

DATA = Path(__file__).parent / "data"
SMALL = DATA / "demo_small.yaml"
REPORT_FIELDS = ("status", "tables_placed", "chairs_placed", "placements", "min_clearance_m",
                 "collisions", "sim_time_s", "wall_time_s", "rtf")


@pytest.mark.timeout(300)
def test_short_demo_places_a_table_and_a_chair(tmp_path):
    lines: list[str] = []
    result = run_demo(load_scenario(SMALL), seed=0, out=tmp_path, max_time=240.0, on_event=lines.append)
    report = json.loads((tmp_path / "report.json").read_text())
    assert report == json.loads(json.dumps(result.report))
    for key in REPORT_FIELDS:
        assert key in report, key
    assert report["status"] == "success", (report["status"], report.get("failure"), lines[-5:])
    assert report["tables_placed"] == 1 and report["chairs_placed"] == 1
    by_class = {p["class"]: p for p in report["placements"]}
    assert set(by_class) == {"table", "chair"}
    table, chair = by_class["table"], by_class["chair"]
    assert table["trans_error_m"] <= 0.05 and table["yaw_error_deg"] <= 3.0, table
    # the demo's target for chairs too: 5 cm / 3 deg
    assert chair["trans_error_m"] <= 0.05 and chair["yaw_error_deg"] <= 3.0, chair
    assert report["collisions"] == 0
    assert report["sim_time_s"] > 0 and report["wall_time_s"] > 0
    assert math.isclose(report["rtf"], report["sim_time_s"] / report["wall_time_s"], rel_tol=0.01)
    # progress lines per mission step, the figures and the tick recording
    assert any("placed table_1" in line for line in lines)
    assert any("placed chair_1" in line for line in lines)
    assert (tmp_path / "topdown.png").stat().st_size > 10_000
    tree = next(p for p in (tmp_path / "tree.svg", tmp_path / "tree.png") if p.exists())
    assert tree.stat().st_size > 1000
    ticks = (tmp_path / "ticks.jsonl").read_text().splitlines()
    assert len(ticks) > 100 and json.loads(ticks[-1])["status"] == "SUCCESS"
    # ground-truth paths were sampled during the whole run
    path = np.asarray(result.monitor.robot_path)
    assert path[-1, 0] - path[0, 0] >= 0.9 * report["sim_time_s"] - 1.0


@pytest.mark.timeout(300)
def test_a_hand_written_tree_file_places_the_chair(tmp_path):
    """``tests/data/chair_only_mission.xml``, written by hand, runs the demo of one chair."""
    lines: list[str] = []
    result = run_demo(load_scenario(DATA / "chair_small.yaml"), seed=0, out=tmp_path, max_time=150.0,
                      on_event=lines.append, write_files=False, tree=DATA / "chair_only_mission.xml")
    report = result.report
    assert report["status"] == "success", (report["status"], report.get("failure"), lines[-5:])
    assert [p["class"] for p in report["placements"]] == ["chair"]
    assert report["placements"][0]["trans_error_m"] <= 0.1, report["placements"]
    header = json.loads((tmp_path / "ticks.jsonl").read_text().splitlines()[0])
    assert header["tree"]["nodes"][0]["name"] == "Safety guard", "the file's tree ran"
    assert header["provenance"]["tree"].endswith("chair_only_mission.xml")


def test_demo_rejects_a_bad_tree_file_before_the_lab_is_built(tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text('<root BTCPP_format="4">\n<BehaviorTree>\n<Wiat/>\n</BehaviorTree>\n</root>\n')
    assert main(["demo", "--scenario", str(SMALL), "--tree", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:3: unknown node ID 'Wiat'" in err and err.count("\n") == 1
    assert not (tmp_path / "out" / "ticks.jsonl").exists()


def test_demo_command_rejects_a_bad_scenario(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nroom: {walls: []}\nrobot: {model: tiago, start: [0, 0, 0]}\nbogus: 1\n")
    assert main(["demo", "--scenario", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and err.count("\n") == 1


def test_lab_wiring_furniture_navigation_and_touchscreen():
    from anticipate.control.furniture_navigator import FurnitureAwareNavigator
    from anticipate.sim.lab import build_lab

    with build_lab(load_scenario(SMALL), seed=0) as lab:
        assert isinstance(lab.navigator, FurnitureAwareNavigator)
        assert not lab.robot.holding("table_1") and not lab.robot.holding("no_such_object")
        assert lab.robot.touchscreen_input() is None  # nobody stands at a table yet
        lab.world.step(int(round(1.5 / lab.world.dt)))
        objects = lab.robot.scene_model().objects
        assert {o.object_id for o in objects} == {"table_1", "chair_1"}
        table = next(o for o in objects if o.object_id == "table_1")
        # a goal at the table's end (the pickup pose) leaves that table out of the obstacles
        end_goal = np.array([table.pose[0], table.pose[1] + 0.8 + 0.55, -np.pi / 2])
        assert lab.navigator._nearest_to_goal(objects, end_goal) == "table_1"
        assert lab.navigator._nearest_to_goal(objects, np.array([5.0, 1.0, 0.0])) is None
        lab.navigator.start(np.array([5.0, 1.0, 0.0]))
        planner = lab.navigator.inner.navigator.global_planner
        # the table's centre is blocked in the planner's map, the free floor is not
        cell = planner._cell(table.pose[:2])
        assert planner.blocked[cell]
        assert not planner.blocked[planner._cell((5.0, 1.0))]
        lab.navigator.cancel()
