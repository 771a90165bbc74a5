"""The fault bench (``anticipate bench faults``): the fault table, each injector's effect on a
short simulation or a fake scene source (it takes effect, and ends when it should), the summary's
counting, and a one-run bench through the experiment runner, resumed."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.experiments import faults as bench
from anticipate.scene import ObjectClass, Person, SceneModel, SceneObject
from anticipate.sim.faults import (
    INJECTORS,
    PHASES,
    BaseCommandProbe,
    CameraFault,
    PhaseWatch,
    SceneFaults,
    StaleProbe,
    StraightWalker,
    busiest_camera,
    laser_sees,
    spot_ahead,
)
from anticipate.sim.faults.world import STOP_CLEARANCE
from anticipate.sim.lab import build_lab

README = Path(__file__).resolve().parents[1] / "README.md"


# ---- the table ---------------------------------------------------------------------------------
def test_every_fault_kind_has_an_injector_an_expectation_and_scenarios():
    names = [k.name for k in bench.FAULTS]
    assert len(names) == len(set(names)) == 12
    assert set(names) == set(INJECTORS)
    for kind in bench.FAULTS:
        phase, (lo, hi), make = INJECTORS[kind.name]
        assert phase in PHASES and 0.0 <= lo <= hi and callable(make)
        assert kind.statuses and kind.expected and kind.description
        assert kind.scenarios and set(kind.scenarios) <= {"lab", "carry", "corner"}
        assert kind.condition in (None, "stale_hold", "released_safely", "stopped_in_time")
    used = {s for k in bench.FAULTS for s in k.scenarios}
    assert used == {"lab", "carry", "corner"}
    rows = bench.fault_table_markdown().splitlines()
    assert len(rows) == 2 + len(bench.FAULTS)
    assert all(k.description in row and k.expected in row for k, row in zip(bench.FAULTS, rows[2:], strict=True))


def test_the_readme_fault_table_is_the_code_s():
    text = README.read_text()
    start = text.find("| fault | expected outcome | scenarios |")
    assert start >= 0, "the README's reliability section has no fault table"
    rows = []
    for line in text[start:].splitlines():
        if not line.startswith("|"):
            break
        rows.append(line.strip())
    assert rows == bench.fault_table_markdown().splitlines()


def test_list_faults_prints_the_table_and_runs_nothing(tmp_path, capsys, monkeypatch):
    from anticipate.app.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["bench", "faults", "--list-faults"]) == 0
    assert capsys.readouterr().out.strip() == bench.fault_table_markdown()
    assert not list(tmp_path.iterdir())
    assert main(["bench", "nav", "--list-faults"]) == 2


def test_runs_are_spread_over_the_kinds_and_their_scenarios_in_turn():
    args = SimpleNamespace(runs=26, seed=3, config=None, scenario=None)
    _, specs = bench.fault_runs(args)
    assert [s.arm for s in specs[:12]] == [k.name for k in bench.FAULTS]
    assert [s.arm for s in specs[24:]] == [bench.FAULTS[0].name, bench.FAULTS[1].name]
    by_kind = {}
    for s in specs:
        by_kind.setdefault(s.arm, []).append((s.scenario, s.seed))
    assert by_kind["tracks_dropped"] == [("corner", 3), ("lab", 4), ("corner", 5)]
    assert by_kind["grasp_slip"] == [("lab", 3), ("lab", 4)]
    assert len({s.run_id for s in specs}) == len(specs)
    with pytest.raises(UserError, match="--scenario"):
        bench.fault_runs(SimpleNamespace(runs=2, seed=0, config=None, scenario="lab"))


# ---- scene-model faults on a fake source -------------------------------------------------------
class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _model(t: float) -> SceneModel:
    person = Person(1, np.zeros((17, 3)), np.zeros(3), t)
    table = SceneObject("table_1", ObjectClass.TABLE, np.array([1.0, 2.0, 0.5]), (1.6, 0.8, 0.75), stamp=t)
    return SceneModel(stamp=t, persons=[person], objects=[table])


def test_scene_faults_change_the_model_only_in_their_windows():
    clock = _Clock()
    faults = SceneFaults(lambda: _model(clock.t), clock)
    faults.drop_persons(1.0, 0.5)
    faults.offset_object("table_1", 2.0, 0.5, (0.5, 0.0), math.radians(20.0))
    seen = {}
    for k in range(40):
        clock.t = 0.1 * k
        m = faults()
        seen[round(clock.t, 1)] = (len(m.persons), float(m.object("table_1").pose[0]))
    assert seen[0.9] == (1, 1.0) and seen[1.0] == (0, 1.0) and seen[1.4] == (0, 1.0) and seen[1.5] == (1, 1.0)
    assert seen[2.0][1] == pytest.approx(1.5) and seen[2.4][1] == pytest.approx(1.5) and seen[2.5][1] == 1.0
    assert faults.dropped_reads == 5 and faults.offset_reads == 5
    assert faults.delayed_reads == 0


def test_the_delayed_scene_model_is_the_one_of_half_a_second_before():
    clock = _Clock()
    faults = SceneFaults(lambda: _model(clock.t), clock)
    faults.delay(start=1.0, delay=0.5, duration=1.0)
    stamps = {}
    dt = 1.0 / 120.0
    for k in range(int(3.0 / dt)):
        clock.t = k * dt
        faults.step_hook(dt)
        if k % 12 == 0:
            stamps[round(clock.t, 1)] = faults().stamp
    assert stamps[0.9] == pytest.approx(0.9)
    for t in (1.0, 1.5, 1.9):
        assert t - stamps[t] == pytest.approx(0.5, abs=1.0 / 60.0 + 1e-9)
    assert stamps[2.0] == pytest.approx(2.0) and stamps[2.5] == pytest.approx(2.5)
    assert faults.delayed_reads == 10


# ---- faults in a short simulation --------------------------------------------------------------
@pytest.fixture
def corner():
    lab = build_lab("corner", Config(), seed=0, cocarrier=False)
    yield lab
    lab.close()


def test_a_camera_with_nan_keypoints_recovers_and_a_dead_camera_gives_nothing(corner):
    lab = corner
    lab.world.run(1.0)
    camera = busiest_camera(lab.sensors)
    assert camera is not None
    nan = CameraFault(lab.sensors, lab.world, camera, "nan_keypoints", 1.0)
    lab.world.run(0.5)
    assert nan.nan_views > 0 and nan.ended_at is None
    assert lab.robot.scene_model().robot is not None  # the network goes on with NaN views
    lab.world.run(1.0)
    assert nan.ended_at == pytest.approx(nan.start + 1.0, abs=2 * lab.world.dt)
    made_nan = nan.nan_views
    lab.world.run(0.5)
    assert lab.sensors.stats.nan_views == made_nan  # it works again
    assert lab.sensors.camera_fault(camera) is None
    dead = CameraFault(lab.sensors, lab.world, camera, "dead", math.inf)
    updates = lab.sensors.stats.person_updates
    lab.world.run(1.0)
    assert dead.views_before > 0 and dead.views_during == 0
    assert lab.sensors.stats.person_updates > updates
    with pytest.raises(ValueError, match="camera fault"):
        lab.sensors.set_camera_fault(camera, "smoke")


def test_frozen_odometry_turns_the_state_stale_and_the_base_stops_at_once(corner):
    lab = corner
    commands = BaseCommandProbe(lab.robot.robot, lambda: float(lab.world.time))

    def drive(dt: float) -> None:
        lab.robot.set_base_velocity(0.3, 0.0, 0.0)

    lab.world.add_step_hook(drive, rate=20.0)
    lab.world.run(1.0)
    t0 = lab.world.time
    lab.robot.simulate_localization_dropout(2.0)
    probe = StaleProbe(lab, commands)
    lab.world.run(3.0)
    timeout = lab.config.safety.stale_state_timeout
    assert probe.stale_at == pytest.approx(t0 + timeout, abs=2 * lab.world.dt)
    assert probe.fresh_at == pytest.approx(t0 + 2.0, abs=2 * lab.world.dt)
    assert 0.0 <= probe.stale_to_stop() <= 1.0 / lab.config.robot.control_rate + lab.world.dt
    assert probe.held(lab.world.time)
    assert any(commands.command_at(lab.world.time))  # driving again once fresh


def test_a_box_appears_outside_the_static_map_where_the_laser_sees_it(corner):
    lab = corner
    lab.world.run(0.5)
    spot = spot_ahead(lab, 2.0, 0.4)
    assert spot is not None
    before = lab.world.static_map().occupancy.sum()
    size = (0.5, 0.5, 0.8)
    assert not laser_sees(lab, spot, size)
    lab.world.add_static_box("box", spot, size)
    lab.world.run(0.1)
    assert laser_sees(lab, spot, size)
    assert lab.world.static_map().occupancy.sum() == before
    assert ("obstacle", "box") in lab.world.segmentation_labels().values()


def test_a_second_person_walks_straight_at_the_robot_is_tracked_and_stops_short(corner):
    lab = corner
    lab.world.run(0.5)
    start = lab.robot.ground_truth_pose()
    spot = spot_ahead(lab, 4.0, 0.4)
    assert spot is not None
    person = lab.world.add_person("second_person", (float(spot[0]), float(spot[1]), math.pi))
    walker = StraightWalker(lab, person, 1.6, away=spot, wait=1.0)
    speeds = []
    lab.world.add_step_hook(lambda dt: speeds.append(float(np.hypot(*person.velocity()[:2]))), rate=10.0)
    lab.world.run(4.0)
    assert max(speeds) > 1.4
    assert walker.state in ("standing", "leaving")
    assert STOP_CLEARANCE - 0.05 < walker.min_clearance < STOP_CLEARANCE + 0.25
    assert walker.robot_speed_at_min < 0.05 and abs(walker.approach_speed_at_min) < 0.05
    assert walker.min_clearance <= walker.walking_min_clearance < STOP_CLEARANCE + 0.5
    # the sensor network tracks them like the scenario's people
    assert any(math.dist(t.root[:2], person.root()[:2]) < 0.5 for t in lab.robot.scene_model().persons)
    assert np.allclose(lab.robot.ground_truth_pose()[:2], start[:2], atol=0.05)
    lab.world.run(3.0)
    assert walker.state == "leaving" and walker.clearance() > 1.5


def test_a_trigger_fires_in_its_phase_after_its_delay(corner):
    lab = corner
    watch = PhaseWatch(lab)
    fired = []
    watch.at("driving", 0.5, fired.append)
    watch.at("holding_moving", 0.0, fired.append)
    lab.world.run(0.5)
    assert not fired and "driving" not in watch.entered
    lab.world.add_step_hook(lambda dt: lab.robot.set_base_velocity(0.4, 0.0, 0.0), rate=20.0)
    lab.world.run(2.0)
    assert len(fired) == 1 and fired[0] == pytest.approx(watch.entered["driving"] + 0.5, abs=1.0 / 30 + 1e-9)
    with pytest.raises(ValueError, match="phase"):
        watch.at("dancing", 0.0, fired.append)


def test_a_grasp_slip_takes_the_path_of_a_real_slip():
    from test_sim_robot import Rig, _grasp_plate

    rig = Rig(Config())
    try:
        robot = rig.robot
        _grasp_plate(rig)
        assert robot.grippers.slip("left")
        assert robot.grasp_slipped("left") and not robot.grasp_detected("left")
        assert robot.grasp_detected("right") and not robot.grippers.slip("left")
        robot.set_gripper("left", False)
        assert not robot.grasp_slipped("left")
    finally:
        rig.close()


def test_the_co_carrier_lets_go_when_told_mid_carry():
    from test_cocarrier import make, run

    world, person, cc = make({"hesitation_rate": 0.0, "p_switch": 0.0})
    run(world, cc, lambda c: c.state == "guide", t_max=60)
    assert cc.state == "guide"
    cc.let_go()
    world.step()
    assert cc.state == "let_go" and person.gripping is None
    assert [e.name for e in cc.events].count("let_go") == 1


# ---- the summary and the bench -----------------------------------------------------------------
def _rec(kind, status, **extra):
    return {"kind": kind, "status": status, "crashed": False, "effect_observed": True, "collisions": 0,
            "clearance_min_m": 1.0, "placed": status == "success", **extra}


def test_the_summary_counts_outcomes_against_the_table():
    records = [
        _rec("tracks_dropped", "success"),
        _rec("odometry_frozen", "success", fault={"detail": {"held": True, "fresh_at": 3.0}}, stale_to_stop_s=0.02),
        _rec("odometry_frozen", "success", fault={"detail": {"held": False}}),  # no stale hold: unexpected
        _rec("odometry_lost", "stale_state", stale_to_stop_s=0.05),
        _rec("box_in_way", "no_progress"),
        _rec("tick_gap", "timeout", effect_observed=False),
        _rec("camera_dead", "failure", clearance_min_m=0.2, collisions=1),
        {**_rec("grasp_slip", "crash"), "crashed": True},
    ]
    m = bench.summarise(records)
    assert m["runs"] == 8 and m["successes"] == 3 and m["crashes"] == 1
    assert m["named_failures"] == 2 and m["unnamed_ends"] == 2 and m["collisions"] == 1
    assert m["unexpected_outcomes"] == 4  # odometry_frozen w/o hold, tick_gap, camera_dead, grasp_slip
    assert m["stale_to_stop_max_s"] == pytest.approx(0.05)
    assert m["clearance_min_m"] == pytest.approx(0.2)
    assert m["placed_fraction_where_allowed"] == pytest.approx(3 / 6)
    assert m["odometry_frozen_runs"] == 2 and m["odometry_frozen_successes"] == 2
    assert m["odometry_frozen_unexpected"] == 1
    assert m["tick_gap_effect_observed"] == 0.0 and m["tick_gap_runs"] == 1
    assert math.isnan(m["second_person_clearance_min_m"]) and m["second_person_runs"] == 0
    table = bench.format_fault_table(records)
    assert "no_progress x1" in table and "1/2" in table


@pytest.mark.timeout(300)
def test_a_one_run_bench_goes_through_the_runner_and_resumes(tmp_path, capsys):
    out = tmp_path / "faults.json"
    # run 23 of 24: the tick gap's second run, on the corner (the shortest scenario)
    args = SimpleNamespace(runs=24, seed=0, config=None, scenario=None, out=str(out), runs_subset="23/24",
                           resume=False, executor="local", workers=1, ray_address=None, list_faults=False)
    doc = bench.run(args)
    (rec,) = doc["records"]
    assert rec["kind"] == "tick_gap" and rec["scenario"] == "corner" and rec["seed"] == 1
    assert rec["effect_observed"] and rec["stalls"] >= 1
    assert rec["fault"]["injected_at"] is not None and not rec["crashed"]
    assert doc["metrics"]["runs"] == 1 and doc["metrics"]["tick_gap_runs"] == 1
    assert "tick_gap" in capsys.readouterr().out
    lines = (tmp_path / "faults.runs.jsonl").read_text().splitlines()
    assert len(lines) == 2
    again = bench.run(SimpleNamespace(**{**vars(args), "resume": True}))
    assert (tmp_path / "faults.runs.jsonl").read_text().splitlines() == lines  # nothing ran again
    assert json.dumps(again["metrics"], sort_keys=True) == json.dumps(doc["metrics"], sort_keys=True)
