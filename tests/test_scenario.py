"""Scenario files: the built-ins load, malformed files give one clear message (file, key, problem)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from anticipate.cocarrier_params import SUBJECTS, CoCarrierParams
from anticipate.errors import UserError
from anticipate.geometry import polygon_area
from anticipate.scenario import (
    BUILTIN_SCENARIOS,
    MAX_PEOPLE,
    ScenarioError,
    builtin_scenario_path,
    load_layout_file,
    load_scenario,
    scenario_from_dict,
)
from anticipate.scenario_specs import MAX_CAMERAS, Scenario
from anticipate.scene import Layout, ObjectClass


def _base() -> dict:
    """A small valid scenario as a dict: 10 x 8 room, one table, one chair, slots, two people."""
    return {
        "name": "mini",
        "seed": 3,
        "limits": {"time_s": 60},
        "room": {"thickness": 0.2, "height": 2.2,
                 "walls": [[[0, 0], [10, 0]], [[10, 0], [10, 8]], [[10, 8], [0, 8]], [[0, 8], [0, 0]]],
                 "occluders": [[[5, 8], [5, 5]]]},
        "cameras": [{"name": "cam_a", "position": [0.3, 0.3, 2.5], "look_at": [5, 4, 0]},
                    {"name": "cam_b", "position": [9.7, 7.7, 2.5], "look_at": [5, 4, 0], "fov": 50,
                     "width": 320, "height": 240}],
        "robot": {"model": "tiago", "start": [5.0, 2.0, 0.0]},
        "furniture": [{"id": "table_1", "class": "table", "pose": [2.0, 4.0, 1.5708]},
                      {"id": "chair_1", "class": "chair", "pose": [8.0, 2.0, 0.0]}],
        "areas": {"table_pickup": [[1, 2], [3, 2], [3, 6], [1, 6]],
                  "chair_pickup": [[7, 1], [9, 1], [9, 3], [7, 3]],
                  "layout": [[6, 4], [9, 4], [9, 7], [6, 7]]},
        "slots": [{"id": "s1", "class": "table", "pose": [7.0, 5.5, 1.5708]},
                  {"id": "s2", "class": "chair", "pose": [7.9, 5.5, 3.1416]}],
        "people": [{"id": "op", "role": "co-carrier", "start": [2.0, 2.5, 1.57], "params": {"walk_speed": 1.0}},
                   {"id": "w", "start": [8, 6.5, 0], "start_time": 1.0, "loop": True,
                    "waypoints": [{"xy": [8.5, 6.5], "speed": 1.0, "wait_s": 1.0}, {"xy": [6.5, 6.5]}]}],
    }


def _write(tmp_path: Path, data, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def _error(tmp_path: Path, data, name: str = "bad.yaml") -> str:
    path = _write(tmp_path, data, name)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg, "one line only"
    assert msg.startswith(f"{path}: "), msg
    return msg


# ---- built-ins -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtin_scenarios_load(name):
    s = load_scenario(name)
    assert isinstance(s, Scenario) and s.name == name
    assert s.source == f"{name}.yaml"
    assert builtin_scenario_path(name).exists()
    assert s.cameras and s.walls


def test_lab_matches_the_paper_setup():
    s = load_scenario("lab")
    x0, x1, y0, y1 = s.bounds()
    assert 200 <= (x1 - x0) * (y1 - y0) <= 280          # ~240 m^2
    tables = [f for f in s.furniture if f.cls == "table"]
    chairs = [f for f in s.furniture if f.cls == "chair"]
    assert len(tables) == 4 and len(chairs) == 2
    assert all(t.size == (1.6, 0.8, 0.75) and t.mass == 15.0 for t in tables)
    assert all(c.mass == 5.0 for c in chairs)
    assert s.occluders, "an occluding interior wall"
    assert 6 <= len(s.cameras) <= 8 and all(abs(c.position[2] - 2.5) < 0.3 for c in s.cameras)
    areas = s.areas()
    assert set(areas) == {"table_pickup", "chair_pickup", "layout"}
    assert all(areas["table_pickup"].contains(t.pose) for t in tables)
    assert all(areas["chair_pickup"].contains(c.pose) for c in chairs)
    layout = s.layout()
    assert isinstance(layout, Layout)
    assert len(layout.of_class("table")) == 4 and len(layout.of_class("chair")) == 2
    assert all(areas["layout"].contains(sl.pose) for sl in layout.slots)
    # Two tables stand side by side about 5 cm apart.
    gaps = [abs(a.pose[0] - b.pose[0]) - 0.8 for a in tables for b in tables
            if a is not b and abs(a.pose[1] - b.pose[1]) < 0.05]
    assert any(0.03 <= g <= 0.07 for g in gaps)
    roles = [p.role for p in s.people]
    assert roles.count("co-carrier") == 1 and roles.count("scripted") >= 1
    # A fresh layout each call: removing a slot does not change the scenario.
    layout.remove("slot_t1")
    assert len(s.layout()) == 6


def test_corner_and_carry_shapes():
    corner = load_scenario("corner")
    assert corner.robot.goal is not None
    drive = math.dist(corner.robot.start[:2], corner.robot.goal[:2])
    assert 8.0 <= drive <= 12.0
    crosser = corner.people[0]
    assert crosser.start_time > 0 and crosser.waypoints
    carry = load_scenario("carry")
    assert len(carry.furniture) == 1 and len(carry.slots) == 1
    d = math.dist(carry.furniture[0].pose[:2], carry.slots[0].pose[:2])
    assert 5.0 <= d <= 6.0
    assert [p.role for p in carry.people] == ["co-carrier"]


def test_valid_dict_round_trip(tmp_path):
    s = load_scenario(_write(tmp_path, _base(), "mini.yaml"))
    assert s.seed == 3 and s.time_s == 60.0
    assert s.cameras[1].width == 320 and s.cameras[0].width == 640
    assert s.robot.radius == pytest.approx(0.27)
    assert s.person("op").params == CoCarrierParams(walk_speed=1.0)
    w = s.person("w")
    assert w.loop and w.waypoints[0].wait_s == 1.0 and w.waypoints[1].speed == 1.2
    assert s.furniture_by_id("chair_1").size == (0.5, 0.5, 0.9)
    assert s.layout().get("s2").cls is ObjectClass.CHAIR
    assert polygon_area(s.areas()["layout"].vertices) == pytest.approx(9.0)
    assert [w.occluder for w in s.walls] == [False] * 4 + [True]


def test_scenario_error_is_a_user_error():
    assert issubclass(ScenarioError, UserError)
    with pytest.raises(ScenarioError, match=r"^<x>: robot: missing required key$"):
        scenario_from_dict({"room": _base()["room"]}, source="<x>")


# ---- malformed files: one message naming file, key and problem -------------------------------


def test_unknown_top_level_key(tmp_path):
    d = _base()
    d["robots"] = {}
    msg = _error(tmp_path, d)
    assert ": robots: unknown key" in msg


def test_unknown_nested_key(tmp_path):
    d = _base()
    d["furniture"][1]["colour"] = "red"
    assert ": furniture[1].colour: unknown key" in _error(tmp_path, d)


def test_missing_required_key(tmp_path):
    d = _base()
    del d["furniture"][0]["pose"]
    assert ": furniture[0].pose: missing required key" in _error(tmp_path, d)


def test_pose_with_two_numbers(tmp_path):
    d = _base()
    d["furniture"][1]["pose"] = [8.0, 2.0]
    msg = _error(tmp_path, d, "lab.yaml")
    assert msg.endswith("lab.yaml: furniture[1].pose: expected 3 numbers [x, y, theta], got 2")


def test_wrong_type(tmp_path):
    d = _base()
    d["robot"]["start"] = [5.0, "two", 0.0]
    msg = _error(tmp_path, d)
    assert ": robot.start[1]: expected a number, got the string 'two'" in msg


def test_nan_and_inf(tmp_path):
    text = yaml.safe_dump(_base()).replace("time_s: 60", "time_s: .nan")
    assert ": limits.time_s: must be a finite number" in _error(tmp_path, text)
    d = _base()
    d["slots"][0]["pose"] = [7.0, float("inf"), 0.0]
    assert ": slots[0].pose[1]: must be a finite number" in _error(tmp_path, d)


@pytest.mark.parametrize("section,field", [("furniture", "id"), ("slots", "id"), ("people", "id"),
                                           ("cameras", "name")])
def test_duplicate_ids(tmp_path, section, field):
    d = _base()
    d[section].append(copy.deepcopy(d[section][0]))
    if section == "furniture":
        d[section][-1]["pose"] = [2.0, 6.5, 0.0]      # no overlap: the duplicate id is the problem
    if section == "slots":
        d[section][-1]["pose"] = [7.0, 2.5, 0.0]
    n = len(d[section]) - 1
    msg = _error(tmp_path, d)
    assert f": {section}[{n}].{field}: duplicate id" in msg and f"{section}[0]" in msg


def test_furniture_overlapping_a_wall(tmp_path):
    d = _base()
    d["furniture"][0]["pose"] = [0.5, 4.0, 0.0]
    msg = _error(tmp_path, d)
    assert ": furniture[0].pose: table 'table_1' overlaps wall [[0, 8], [0, 0]]" in msg


def test_slot_overlapping_an_occluder(tmp_path):
    d = _base()
    d["slots"][0]["pose"] = [5.2, 6.0, 0.0]
    msg = _error(tmp_path, d)
    assert ": slots[0].pose: slot 's1' overlaps occluder [[5, 8], [5, 5]]" in msg


def test_furniture_overlapping_furniture(tmp_path):
    d = _base()
    d["furniture"][1]["pose"] = [2.3, 4.2, 0.0]
    assert ": furniture[1].pose: chair 'chair_1' overlaps table 'table_1'" in _error(tmp_path, d)


def test_robot_and_person_start_in_a_wall(tmp_path):
    d = _base()
    d["robot"]["start"] = [5.0, 0.2, 0.0]
    assert ": robot.start: the robot at (5, 0.2) is in or within 0.27 m of wall" in _error(tmp_path, d)
    d = _base()
    d["people"][1]["start"] = [5.0, 6.0, 0.0]
    assert ": people[1].start: person 'w' at (5, 6) is in" in _error(tmp_path, d)


def test_person_speed_out_of_range(tmp_path):
    d = _base()
    d["people"][1]["waypoints"][1]["speed"] = 3.0
    msg = _error(tmp_path, d)
    assert msg.endswith(": people[1].waypoints[1].speed: must be between 0.8 and 2.5 m/s, got 3")


def test_unknown_class_and_robot_model(tmp_path):
    d = _base()
    d["furniture"][1]["class"] = "sofa"
    assert _error(tmp_path, d).endswith(": furniture[1].class: expected one of table, chair, got 'sofa'")
    d = _base()
    d["robot"]["model"] = "pr2"
    assert _error(tmp_path, d).endswith(": robot.model: expected one of tiago, hsr, got 'pr2'")


def test_empty_polygon(tmp_path):
    d = _base()
    d["areas"]["layout"] = [[6, 4], [9, 4], [12, 4]]
    assert ": areas.layout: the polygon is empty (zero area)" in _error(tmp_path, d)
    d["areas"]["layout"] = []
    assert _error(tmp_path, d).endswith(": areas.layout: expected 3 or more vertices [x, y], got 0")


def test_slot_class_without_pickup_area(tmp_path):
    d = _base()
    del d["areas"]["chair_pickup"]
    msg = _error(tmp_path, d)
    assert ": slots[1].class: a chair slot needs a pickup area: add areas.chair_pickup" in msg


def test_yaml_syntax_error(tmp_path):
    msg = _error(tmp_path, "name: x\nroom: {walls: [[[0, 0], [1, 0]]\nrobot: [", "syntax.yaml")
    assert "syntax.yaml: line " in msg and "not valid YAML" in msg


def test_unreadable_file(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError, match=r"nope\.yaml: cannot read: no such file"):
        load_scenario(missing)
    folder = tmp_path / "dir.yaml"
    folder.mkdir()
    with pytest.raises(ScenarioError, match=r"dir\.yaml: cannot read"):
        load_scenario(folder)


def test_empty_file_and_wrong_top_level(tmp_path):
    assert "top level: the file is empty" in _error(tmp_path, "")
    assert "top level: expected a mapping, got a list of 2" in _error(tmp_path, "- 1\n- 2\n")


def test_role_rules(tmp_path):
    d = _base()
    d["people"][1]["waypoints"] = []
    assert ": people[1].waypoints: a scripted person needs at least one waypoint" in _error(tmp_path, d)
    d = _base()
    d["people"][0]["waypoints"] = [{"xy": [3, 3]}]
    assert ": people[0].waypoints: a co-carrier is driven by its policy" in _error(tmp_path, d)
    d = _base()
    d["people"][0]["role"] = "dancer"
    assert _error(tmp_path, d).endswith(": people[0].role: expected one of scripted, co-carrier, got 'dancer'")
    d = _base()
    d["people"][1]["params"] = {"walk_speed": 1.0}
    assert _error(tmp_path, d).endswith(": people[1].params: only a co-carrier takes params")


def test_wall_segment_forms(tmp_path):
    d = _base()
    d["room"]["occluders"] = [{"segment": [[5, 8], [5, 5]], "thickness": 0.3, "height": 1.5}]
    s = load_scenario(_write(tmp_path, d, "ok.yaml"))
    occ = s.occluders[0]
    assert occ.thickness == 0.3 and occ.height == 1.5 and occ.length == pytest.approx(3.0)
    d["room"]["walls"][0] = [[0, 0], [0, 0]]
    assert _error(tmp_path, d).endswith(": room.walls[0]: the segment has zero length")
    d["room"]["walls"][0] = {"segment": [[0, 0], [0, 0]], "height": 1.0}
    assert _error(tmp_path, d).endswith(": room.walls[0].segment: the segment has zero length")
    d["room"]["walls"][0] = {"segment": [[0, 0], [10, 0]], "height": 0.0}
    assert _error(tmp_path, d).endswith(": room.walls[0].height: must be between 0.1 and 20 m, got 0")
    d = _base()
    d["room"]["walls"][1] = [[10, 0, 1], [10, 8]]
    assert ": room.walls[1][0]: expected 2 numbers [x, y], got 3" in _error(tmp_path, d)


def test_camera_checks(tmp_path):
    d = _base()
    d["cameras"][0]["look_at"] = d["cameras"][0]["position"]
    assert ": cameras[0].look_at: must differ from the camera position" in _error(tmp_path, d)
    d = _base()
    d["cameras"][1]["fov"] = 200
    assert _error(tmp_path, d).endswith(": cameras[1].fov: must be between 5 and 170 deg, got 200")
    d = _base()
    d["cameras"][1]["width"] = 320.5
    assert _error(tmp_path, d).endswith(": cameras[1].width: expected an integer, got 320.5 (float)")


def test_cli_prints_one_line_without_traceback(tmp_path, capsys):
    from anticipate.app.cli import main

    d = _base()
    d["furniture"][1]["pose"] = [8.0, 2.0]
    path = _write(tmp_path, d, "lab.yaml")
    rc = main(["snapshot", "--scenario", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err[-1].endswith("lab.yaml: furniture[1].pose: expected 3 numbers [x, y, theta], got 2")
    assert not any("Traceback" in line for line in err)
    assert np.all([not (tmp_path / "out" / "topdown.png").exists()])


def test_bodies_overlapping_at_the_start(tmp_path):
    d = _base()
    d["people"][1]["start"] = [5.2, 2.1, 0.0]
    assert ": people[1].start: person 'w' overlaps the robot's start" in _error(tmp_path, d)
    d = _base()
    d["people"][0]["start"] = [2.0, 3.5, 0.0]
    assert ": people[0].start: person 'op' overlaps table 'table_1'" in _error(tmp_path, d)
    d = _base()
    d["robot"]["start"] = [8.0, 2.4, 0.0]
    assert ": robot.start: the robot overlaps chair 'chair_1'" in _error(tmp_path, d)
    d = _base()
    d["people"][1]["start"] = [2.2, 2.6, 0.0]
    assert ": people[1].start: person 'w' overlaps person 'op'" in _error(tmp_path, d)


# ---- co-carrier parameters: validated by the scenario loader, the file named ----------------


@pytest.mark.parametrize("params, problem", [
    ({"carry_speed": "fast"}, "carry_speed: expected a number, got the string 'fast'"),
    ({"carry_speed": 5.0}, "carry_speed: must be between 0.05 and 1 m/s, got 5"),
    ({"subject": "subject_3"}, "subject: expected one of subject_1, subject_2, got 'subject_3'"),
    ({"noise": 0.1}, None),
])
def test_cocarrier_params_are_validated_with_the_scenario(tmp_path, params, problem):
    d = _base()
    d["people"][0]["params"] = params
    msg = _error(tmp_path, d, "carry.yaml")
    if problem is None:
        assert ": people[0].params.noise: unknown key (known: " in msg
    else:
        assert msg == f"{tmp_path / 'carry.yaml'}: people[0].params.{problem}"


def test_cocarrier_presets_and_defaults_in_the_scenario(tmp_path):
    d = _base()
    d["people"][0]["params"] = {"subject": "subject_2", "carry_speed": 0.3}
    s = load_scenario(_write(tmp_path, d, "ok.yaml"))
    assert s.person("op").params == CoCarrierParams(**{**vars(SUBJECTS["subject_2"]), "carry_speed": 0.3})
    del d["people"][0]["params"]
    assert load_scenario(_write(tmp_path, d, "ok.yaml")).person("op").params == CoCarrierParams()
    assert load_scenario(_write(tmp_path, d, "ok.yaml")).person("w").params is None


@pytest.mark.parametrize("command", [["snapshot"], ["demo", "--max-time", "1"]])
def test_every_command_rejects_a_bad_cocarrier_param_the_same_way(tmp_path, capsys, command):
    from anticipate.app.cli import main

    d = _base()
    d["people"][0]["params"] = {"carry_speed": "fast"}
    path = _write(tmp_path, d, "lab.yaml")
    rc = main([*command, "--scenario", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0] == (f"anticipate {command[0]}: error: {path}: people[0].params.carry_speed: "
                      "expected a number, got the string 'fast'")
    assert not (tmp_path / "out").exists()


def test_hsr_radius_comes_from_the_robot_model(tmp_path):
    d = _base()
    d["robot"]["model"] = "hsr"
    assert load_scenario(_write(tmp_path, d, "ok.yaml")).robot.radius == 0.22


# ---- resource bounds -----------------------------------------------------------------------


def test_counts_are_bounded(tmp_path):
    d = _base()
    d["cameras"] = [{"name": f"c{i}", "position": [0.3, 0.3, 2.5], "look_at": [5, 4, 0]}
                    for i in range(MAX_CAMERAS + 1)]
    assert _error(tmp_path, d).endswith(f": cameras: expected at most {MAX_CAMERAS} cameras, got {MAX_CAMERAS + 1}")
    d = _base()
    d["people"] = [d["people"][1]] * (MAX_PEOPLE + 1)
    assert _error(tmp_path, d).endswith(f": people: expected at most {MAX_PEOPLE} people, got {MAX_PEOPLE + 1}")


def test_camera_image_size_is_bounded(tmp_path):
    d = _base()
    d["cameras"][0].update(width=100000, height=100000)
    assert _error(tmp_path, d).endswith(": cameras[0].width: must be between 16 and 4096 px, got 100000")
    d["cameras"][0].update(width=4096, height=4096)
    assert _error(tmp_path, d).endswith(": cameras[0].width: an image of 4096 x 4096 pixels has more than "
                                        "8294400 pixels")


def test_coordinates_and_time_limit_are_bounded(tmp_path):
    d = _base()
    d["furniture"][0]["pose"] = [2.0, 1e9, 0.0]
    assert _error(tmp_path, d).endswith(": furniture[0].pose[1]: must be between -50 and 50, got 1000000000")
    d = _base()
    d["limits"]["time_s"] = 1e7
    assert _error(tmp_path, d).endswith(": limits.time_s: must be between 0.1 and 86400 s, got 10000000")


def test_layout_file(tmp_path):
    path = _write(tmp_path, {"slots": _base()["slots"], "areas": _base()["areas"]}, "layout.yaml")
    layout, areas = load_layout_file(path)
    assert [s.slot_id for s in layout.slots] == ["s1", "s2"] and set(areas) == {"table_pickup", "chair_pickup",
                                                                               "layout"}
    bad = _write(tmp_path, {"areas": _base()["areas"]}, "bad.yaml")
    with pytest.raises(ScenarioError, match=r"^.*bad\.yaml: slots: missing required key$"):
        load_layout_file(bad)
