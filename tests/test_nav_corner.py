"""The occluded-corner navigation experiment (paper Table I): the person plan and seeded runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anticipate.experiments import nav
from anticipate.scenario import load_scenario


@pytest.fixture(scope="module")
def corner():
    return load_scenario("corner")


def _nominal_timeline(scenario, speed=0.6, dt=0.05, t_end=30.0):
    """A straight drive from start to goal at ``speed`` (for the timing arithmetic only)."""
    a = np.asarray(scenario.robot.start[:2])
    b = np.asarray(scenario.robot.goal[:2])
    u = (b - a) / np.linalg.norm(b - a)
    t = np.arange(0.0, t_end, dt)
    s = np.minimum(speed * t, np.linalg.norm(b - a))
    xy = a + s[:, None] * u
    return np.column_stack([t, xy])


def test_crossing_plan_is_deterministic_and_in_range(corner):
    plans = [nav.crossing_plan(corner, seed) for seed in range(30)]
    assert plans[3] == nav.crossing_plan(corner, 3)
    speeds = np.array([p.speed for p in plans])
    leads = np.array([p.lead for p in plans])
    angles = np.array([p.angle_deg for p in plans])
    assert speeds.min() >= 0.8 and speeds.max() <= 1.6 and speeds.std() > 0.1
    assert leads.min() >= 1.0 and leads.max() <= 2.0
    assert angles.min() < -1.0 and angles.max() > 1.0   # the crossing angle varies both ways
    assert len({p.start_xy for p in plans}) == len(plans)


def test_person_steps_out_at_the_planned_lead(corner):
    """The start time puts the step-out (y = 3.1, the occluder's face) at the robot's lead."""
    plan = nav.crossing_plan(corner, 5)
    timeline = _nominal_timeline(corner)
    sc = nav.scenario_with_crossing(corner, plan, timeline, robot="hsr")
    assert sc.robot.model == "hsr"
    person = sc.people[0]
    start, end = np.asarray(person.start[:2]), np.asarray(person.waypoints[-1].xy)
    assert person.waypoints[-1].speed == pytest.approx(plan.speed)
    assert person.start[2] == pytest.approx(math.atan2(*(end - start)[::-1]))
    # Where the walk leaves the occluder's shadow, and when.
    frac = (start[1] - 3.1) / (start[1] - end[1])
    d_out = frac * np.linalg.norm(end - start)
    t_out = person.start_time + nav._walk_time(d_out, plan.speed)
    x_cross = start[0] + (start[1] - 1.6) / (start[1] - end[1]) * (end[0] - start[0])
    robot_x = np.interp(t_out, timeline[:, 0], timeline[:, 1])
    assert x_cross - robot_x == pytest.approx(plan.lead, abs=0.04)
    alone = nav.scenario_without_people(corner, robot="tiago")
    assert alone.people == () and alone.robot.model == "tiago"


def test_seeded_corner_run_with_anticipation_keeps_clearance(corner):
    """The scenario's own crosser (on a collision course) with Algorithm 1: the robot keeps its
    distance (ground truth) and still reaches the goal."""
    cfg = nav.bench_config(None)
    rec = nav.run_corner(corner, cfg, anticipation=True, seed=0)
    assert rec.status == "success" and rec.reached
    assert rec.collisions == 0
    assert rec.clearance_m >= 0.5
    assert np.isfinite(rec.time_to_goal_s) and rec.time_to_goal_s < corner.time_s
    assert rec.path_length_m == pytest.approx(11.0, abs=1.5)
    end = np.asarray(rec.timeline[-1][1:])
    assert np.hypot(*(end - np.asarray(corner.robot.goal[:2]))) < 0.1


def test_goal_inside_a_wall_fails_by_name_without_moving(corner):
    from anticipate.app.runner import MissionRunner
    from anticipate.behaviors.common import Keys
    from anticipate.sim.lab import build_lab
    from anticipate.trees import load_builtin

    cfg = nav.bench_config(None)
    scenario = nav.scenario_without_people(corner)
    lab = build_lab(scenario, cfg, seed=1, cocarrier=False)
    try:
        start = lab.robot.ground_truth_pose()
        tree = load_builtin("corner_run", cfg)
        goal = np.array([4.0, 0.0, 0.0])          # on the corridor's south wall
        runner = MissionRunner(tree, lab.robot, cfg, {Keys.NAV_GOAL: goal})
        result = runner.run(max_time=30.0)
        moved = lab.robot.ground_truth_pose() - start
    finally:
        lab.close()
    assert result.status == "goal_in_collision"
    assert "wall" in (result.failure or "")
    assert np.hypot(moved[0], moved[1]) < 0.01 and abs(moved[2]) < 0.01
