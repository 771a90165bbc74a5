"""Provenance: the record every artifact carries, hashed inputs, pictures and the tick recording."""

import dataclasses
import json

import pytest
from matplotlib.figure import Figure
from py_trees.common import Status

from anticipate.app import provenance as prov
from anticipate.app.runner import MissionRunner, read_recording, read_recording_header
from anticipate.behaviors.common import RobotBehaviour
from anticipate.config import Config
from anticipate.scenario import load_scenario
from anticipate.testing.scripted import ScriptedRobot


def test_record_names_format_versions_inputs_and_packages():
    scenario = load_scenario("carry")
    record = prov.provenance("anticipate.report", scenario=scenario, scenario_name="carry",
                             config=Config(), seed=3)
    assert record["format"] == "anticipate.report"
    assert record["format_version"] == prov.FORMAT_VERSIONS["anticipate.report"]
    assert record["anticipate"]["version"]
    assert record["seed"] == 3 and record["scenario"]["name"] == "carry"
    assert set(prov.KEY_PACKAGES) <= set(record["packages"]) and record["packages"]["python"]
    json.dumps(record)  # JSON-ready as it is
    with pytest.raises(KeyError):
        prov.provenance("anticipate.unknown")


def test_hashes_follow_the_inputs():
    base = prov.canonical_sha256(Config())
    assert base == prov.canonical_sha256(Config())
    changed = dataclasses.replace(Config(), tree=dataclasses.replace(Config().tree, tick_rate=10.0))
    assert prov.canonical_sha256(changed) != base
    assert prov.canonical_sha256({"b": 1, "a": 2}) == prov.canonical_sha256({"a": 2, "b": 1})
    assert prov.canonical_sha256(load_scenario("lab")) != prov.canonical_sha256(load_scenario("carry"))


def test_pictures_hold_their_record(tmp_path):
    record = prov.provenance("anticipate.picture", seed=1, extra={"note": "a--b <c>"})
    Figure().savefig(tmp_path / "a.png")
    (tmp_path / "a.svg").write_text('<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg"/>\n')
    for name in ("a.png", "a.svg"):
        assert prov.read_picture_provenance(tmp_path / name) is None
        assert prov.stamp_picture(tmp_path / name, record)
        assert prov.read_picture_provenance(tmp_path / name) == record
    svg = (tmp_path / "a.svg").read_text()
    assert svg.startswith('<?xml version="1.0"?>') and svg.count("--") == 2  # the comment's own
    (tmp_path / "a.txt").write_text("x")
    assert not prov.stamp_picture(tmp_path / "a.txt", record)


def test_tick_recording_starts_with_its_provenance(tmp_path):


    class Done(RobotBehaviour):
        def update(self) -> Status:
            return Status.SUCCESS

    cfg = Config()
    header = prov.provenance("anticipate.ticks", config=cfg, seed=0)
    path = tmp_path / "ticks.jsonl"
    with MissionRunner(Done("done"), ScriptedRobot(cfg), cfg, {}, record_path=path,
                       record_header=header) as runner:
        runner.run(max_time=5.0)
    first = json.loads(path.read_text().splitlines()[0])
    assert first["provenance"] == header and "tree" in first
    assert read_recording_header(path) == header
    ticks = read_recording(path)
    assert ticks and all("tick" in t for t in ticks)
