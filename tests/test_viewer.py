"""``anticipate view``'s timeline and page without a browser: the statuses at every slider time are
``anticipate replay --at``'s, the scene is what ``run.mcap`` holds, the page stands alone."""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pytest

from _viewer_run import MAP_TO_ODOM, scripted_run
from anticipate.app.cli import main
from anticipate.app.replay import Recording, load_recording, replay, state_at, tick_at
from anticipate.app.viewer.data import STATUSES, build_timeline
from anticipate.app.viewer.page import page_html
from anticipate.app.viewer.scene import SCENE_HZ
from anticipate.geometry import angle_diff


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer") / "run"
    samples = scripted_run(out, ticks=600)
    return out, samples


@pytest.fixture(scope="module")
def timeline(run_dir):
    return build_timeline(run_dir[0])


def _node_states(timeline: dict, i: int) -> dict[str, tuple[str, str]]:
    """Every node's (status, feedback) after tick index ``i``, decoded as the page decodes it."""
    tree = [t for t in timeline["trees"] if t["start"] <= i][-1]
    out = {}
    for node, changes in zip(tree["nodes"], tree["changes"], strict=True):
        state = ("INVALID", "")
        for k in range(0, len(changes), 3):
            if changes[k] <= i:
                state = (STATUSES[changes[k + 1]], timeline["strings"][changes[k + 2]])
        out[node[0]] = state
    return out


def test_every_slider_time_shows_the_tick_and_the_tree_replay_shows(run_dir, timeline):
    rec = load_recording(run_dir[0])
    states = list(replay(rec))
    grid = timeline["grid"]
    assert len(grid["tick"]) > 0.9 * (rec.ticks[-1]["time"] - rec.ticks[0]["time"]) / grid["step"]
    checked = 0
    for k in range(0, len(grid["tick"]), 7):
        t = round(grid["t0"] + k * grid["step"], 6)
        i = grid["tick"][k]
        if t < rec.ticks[0]["time"]:
            assert i == -1
            continue
        state = state_at(rec, at=t) if t <= rec.ticks[-1]["time"] else states[-1]
        assert timeline["ticks"]["tick"][i] == state.tick, t
        assert _node_states(timeline, i) == state.nodes, t
        nodes = [t_ for t_ in timeline["trees"] if t_["start"] <= i][-1]["nodes"]
        assert {nodes[j][0] for j in timeline["ran"][i]} == set(state.ran)
        board = {key: [v for at, v in changes if at <= i][-1] for key, changes in timeline["blackboard"].items()
                 if changes[0][0] <= i}
        assert board == state.blackboard
        checked += 1
    assert checked > 20
    statuses = {s for i in range(len(states)) for s, _ in _node_states(timeline, i).values()}
    assert statuses >= {"RUNNING", "SUCCESS", "FAILURE", "INVALID"}


def test_tick_at_is_the_last_tick_at_or_before_the_time_whatever_the_clock_did(tmp_path):
    times = [0.0, 0.05, 0.1, 0.1, 0.08, 0.2, 0.3]  # two ticks at one time, a clock that stepped back
    rec = Recording(tmp_path / "ticks.jsonl", [{"tick": n + 1, "time": t, "nodes": []} for n, t in enumerate(times)])
    for at in (-0.01, 0.0, 0.04, 0.05, 0.09, 0.1, 0.15, 0.2, 0.25, 0.3, 1.0):
        wanted = max((line["tick"] for line in rec.ticks if line["time"] <= at), default=None)
        assert tick_at(rec, at) == wanted, at


def test_the_scene_is_what_the_mcap_holds(run_dir, timeline):
    _, samples = run_dir
    scene = timeline["scene"]
    assert timeline["note"] == ""
    robot = scene["streams"]["robot"]
    assert len(robot["t"]) >= 0.5 * SCENE_HZ * (samples[-1].time - samples[0].time)
    times = np.array([s.time for s in samples])
    for t, (x, y, yaw) in zip(robot["t"], robot["v"], strict=True):
        s = samples[int(np.searchsorted(times, t + 1e-9)) - 1]  # the latest sample at or before t
        assert math.hypot(x - s.pose[0], y - s.pose[1]) < 1e-3 and abs(angle_diff(yaw, s.pose[2])) < 1e-3, t
    costmap = scene["streams"]["costmap"]["v"][-1]
    assert costmap["w"] == costmap["h"] == 80 and len(costmap["b64"]) > 0
    odom_yaw = MAP_TO_ODOM[2]
    assert abs(angle_diff(costmap["pose"][2], odom_yaw)) < 1e-6, "the cost map in odom is drawn in map"
    assert set(scene["markers"]) >= {"walls", "furniture", "slots", "predicted_persons", "cameras"}
    assert any(shape["k"] == "segs" for shape in scene["markers"]["cameras"]["v"][-1])
    persons = [v for v in scene["streams"]["persons"]["v"] if v]
    assert persons and persons[-1][0][0] == 1 and len(base64.b64decode(persons[-1][0][1])) >= 4 * 10
    assert scene["streams"]["virtual"]["v"], "the virtual cloud of the predicted person"


def test_the_page_stands_alone(timeline):
    html = page_html(timeline)
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", html), "nothing loaded from elsewhere"
    assert "http://" not in html.replace("http://www.w3.org", "") and "https://" not in html
    data = re.search(r'<script type="application/json" id="timeline">(.*?)</script>', html, re.S)
    assert data is not None and json.loads(data.group(1)) == json.loads(json.dumps(timeline))
    assert "/*VIEWER_" not in html


def test_view_command_writes_the_page_and_says_when_there_is_no_mcap(run_dir, tmp_path, capsys):
    src, _ = run_dir
    out = tmp_path / "page.html"
    assert main(["view", str(src), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000 and str(out) in capsys.readouterr().out
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "ticks.jsonl").write_text((src / "ticks.jsonl").read_text())
    assert main(["view", str(bare)]) == 0
    assert "no run.mcap" in capsys.readouterr().out
    page = (bare / "view.html").read_text()
    assert "no run.mcap" in page
    timeline = build_timeline(bare)
    assert timeline["scene"] is None and timeline["trees"] and timeline["events"]


@pytest.mark.parametrize("make", ["missing", "empty dir", "not a recording", "bad mcap"])
def test_a_bad_run_dir_is_one_line_and_exit_2(run_dir, tmp_path, capsys, make):
    target = tmp_path / "run"
    if make != "missing":
        target.mkdir()
    if make == "not a recording":
        (target / "ticks.jsonl").write_text('{"hello": 1}\n')
    if make == "bad mcap":
        (target / "ticks.jsonl").write_text((run_dir[0] / "ticks.jsonl").read_text())
        (target / "run.mcap").write_bytes(b"not an mcap file")
    assert main(["view", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("anticipate view: error: ") and err.count("\n") == 1 and str(target) in err


def test_events_are_the_tick_lines_progress_lines_placements_and_failures(run_dir, tmp_path):
    lines = (run_dir[0] / "ticks.jsonl").read_text().splitlines()
    tick = json.loads(lines[10])
    tick["events"] = ["a progress line"]
    tick["blackboard"]["/mission/failure"] = "no_progress"
    tick["blackboard"]["/mission/failure_message"] = "the base did not move"
    lines[10] = json.dumps(tick)
    (tmp_path / "ticks.jsonl").write_text("\n".join(lines) + "\n")
    events = build_timeline(tmp_path)["events"]
    assert [(e["i"], e["kind"], e["text"]) for e in events if e["i"] == 9] == [
        (9, "event", "a progress line"), (9, "failure", "/mission/failure = no_progress: the base did not move")]
    placement = next(e for e in events if e["kind"] == "placement")
    assert placement["text"].startswith("placed table_1 in slot T1 ")
    assert placement["t"] == json.loads(lines[placement["i"] + 1])["time"]


@pytest.mark.parametrize("same_hash", [True, False])
def test_without_mcap_the_scene_is_the_scenarios_when_it_still_loads(run_dir, tmp_path, same_hash):
    from anticipate.app.provenance import canonical_sha256
    from anticipate.scenario import load_scenario

    lab = load_scenario("lab")
    lines = (run_dir[0] / "ticks.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    header["provenance"] = {"scenario": {"name": "lab", "sha256": canonical_sha256(lab) if same_hash else "0" * 64}}
    (tmp_path / "ticks.jsonl").write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    timeline = build_timeline(tmp_path)
    if not same_hash:
        assert timeline["scene"] is None and timeline["note"] == "no run.mcap: no scene"
        return
    assert timeline["note"] == "no run.mcap: the scene is the scenario's at the start"
    layers = {name: stream["v"][0] for name, stream in timeline["scene"]["markers"].items()}
    assert len(layers["walls"]) == len(lab.walls) and len(layers["furniture"]) == len(lab.furniture)
    assert len(layers["slots"]) == len(lab.slots) and len(layers["cameras"]) == len(lab.cameras)
    assert timeline["robot_radius"] == lab.robot.radius
