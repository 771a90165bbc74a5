"""``anticipate bench perf``: the mission against the idle lab, the per-part split, ``lab25`` and
the sensor network's scaling variants (no figure is asserted: the bench prints them)."""

from __future__ import annotations

import argparse
import time

import pybullet as p
import pytest

from anticipate.app.cli import main
from anticipate.app.scenario_generator.coverage import scenario_coverage
from anticipate.experiments.perf import DEFAULT_SECONDS, QUICK_SECONDS, measured_seconds
from anticipate.experiments.perf_lab import run_lab
from anticipate.experiments.perf_scale import (
    CAMERA_COUNTS,
    PEOPLE_COUNTS,
    camera_variant,
    least_squares_slope,
    people_variant,
    unit_cost_growth,
)
from anticipate.experiments.perf_split import PARTS, SENSOR_PARTS, StepSplit
from anticipate.scenario import BUILTIN_SCENARIOS, load_scenario

STEP_SIMULATION = p.stepSimulation


@pytest.fixture(scope="module")
def runs():
    mission = run_lab("lab", 1.0, mission=True)
    idle = run_lab("lab", mission.sim_s, mission=False)
    return mission, idle


def test_the_split_parts_sum_to_no_more_than_the_wall_time(runs):
    for run in runs:
        total = sum(run.split.seconds.values())
        assert 0.0 < total <= run.wall_s
        figures = run.split.split(run.sim_s, run.wall_s)
        assert figures["split_loop_ms_per_s"] >= 0.0
        parts = sum(v for k, v in figures.items() if k != "split_sensors_ms_per_s")
        assert parts == pytest.approx(1e3 * run.wall_s / run.sim_s, rel=1e-9)
        assert figures["split_sensors_ms_per_s"] == pytest.approx(
            sum(figures[f"split_{k}_ms_per_s"] for k in SENSOR_PARTS), rel=1e-9)
        # the lab's own parts ran in both
        for part in ("physics", "robot_hook", "agents_walkers", "agents_cocarrier", "sensors_keypoints",
                     "sensors_person_tracking", "sensors_robot_pose", "monitor"):
            assert run.split.calls[part] > 0, part


def test_the_idle_lab_runs_no_tree_and_has_the_mission_labs_sensors_and_agents(runs):
    mission, idle = runs
    assert mission.mission and not idle.mission
    assert mission.ticks > 0 and mission.split.calls["ticks"] == mission.ticks
    assert idle.ticks == 0 and idle.split.calls["ticks"] == 0 and idle.split.seconds["ticks"] == 0.0
    assert idle.sim_s == pytest.approx(mission.sim_s, abs=0.05)
    assert idle.cameras == mission.cameras and len(idle.cameras) == 8
    assert idle.people == mission.people and len(idle.people) == 3
    assert idle.cocarrier and mission.cocarrier
    assert idle.hooks == mission.hooks


def test_the_split_is_undone_after_the_run(runs):
    assert p.stepSimulation is STEP_SIMULATION


def test_nested_parts_count_once():
    split = StepSplit()
    inner = split._timed("physics", lambda: sum(range(20000)))

    def outer():
        inner()
        return inner()

    timed = split._timed("robot_hook", outer)
    t0 = time.perf_counter()
    for _ in range(5):
        timed()
    wall = time.perf_counter() - t0
    assert split.calls["physics"] == 10 and split.calls["robot_hook"] == 5
    assert split.seconds["physics"] > 0 and split.seconds["robot_hook"] >= 0
    assert split.seconds["physics"] + split.seconds["robot_hook"] <= wall
    assert set(split.seconds) == set(PARTS)


def test_lab25_is_built_in_with_25_cameras_and_6_people():
    assert "lab25" in BUILTIN_SCENARIOS
    s = load_scenario("lab25")
    lab = load_scenario("lab")
    assert s.name == "lab25" and len(s.cameras) == 25
    assert len({c.name for c in s.cameras}) == 25
    assert len(s.people) == 6
    assert [q.role for q in s.people].count("co-carrier") == 1
    # the lab's room, furniture and slots, its 8 cameras first
    assert s.walls == lab.walls and s.furniture == lab.furniture and s.slots == lab.slots
    assert s.cameras[:8] == lab.cameras
    # every point of the areas and the floor between them seen by two cameras, no wall between
    assert scenario_coverage(s, 12.0).short == 0


@pytest.mark.parametrize("n", CAMERA_COUNTS)
def test_the_camera_variants_have_their_cameras(n):
    s = load_scenario("lab25")
    v = camera_variant(s, n)
    assert len(v.cameras) == n and v.cameras == s.cameras[:n] and v.people == s.people


@pytest.mark.parametrize("n", PEOPLE_COUNTS)
def test_the_people_variants_have_their_people(n):
    s = load_scenario("lab25")
    v = people_variant(s, n)
    ids = [q.person_id for q in v.people]
    assert len(ids) == n and len(set(ids)) == n
    assert v.people[0].role == "co-carrier" and v.cameras == s.cameras
    routes = {q.waypoints for q in s.people}
    for q in v.people[len(s.people):]:  # the added walkers walk an existing walker's loop
        assert q.role == "scripted" and q.loop
        assert any(sorted(w.xy for w in q.waypoints) == sorted(w.xy for w in r) for r in routes if r)


def test_variants_out_of_range_are_refused():
    s = load_scenario("lab25")
    with pytest.raises(ValueError):
        camera_variant(s, 26)
    with pytest.raises(ValueError):
        people_variant(s, 0)


def test_the_least_squares_slope_and_the_unit_cost_growth():
    assert least_squares_slope([8, 16, 25], [3 * 8 + 2, 3 * 16 + 2, 3 * 25 + 2]) == pytest.approx(3.0)
    assert least_squares_slope([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(0.8)
    with pytest.raises(ValueError):
        least_squares_slope([1.0], [2.0])
    with pytest.raises(ValueError):
        least_squares_slope([2, 2], [1, 3])
    assert unit_cost_growth([8, 16, 25], [16, 32, 50]) == pytest.approx(1.0)
    assert unit_cost_growth([2, 6, 10], [4, 36, 100]) > 1.5       # quadratic
    assert unit_cost_growth([2, 6, 10], [12, 16, 20]) < 1.0       # a fixed cost and a linear part


def test_the_measured_seconds_and_the_options():
    assert measured_seconds(argparse.Namespace(seconds=None, quick=False)) == DEFAULT_SECONDS
    assert measured_seconds(argparse.Namespace(seconds=None, quick=True)) == QUICK_SECONDS
    assert measured_seconds(argparse.Namespace(seconds=7.0, quick=True)) == 7.0
    assert main(["bench", "nav", "--seconds", "5"]) == 2
    assert main(["bench", "perf", "--seconds", "0"]) == 2
