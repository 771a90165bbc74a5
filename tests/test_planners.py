"""Global planner (A* on the inflated static map) and local planner (sampling + ruckig smoother)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _nav_sim import empty_room, integrate, standing_person
from anticipate.config import Alg1Config, NavConfig, RobotLimits
from anticipate.control.anticipation import anticipatory_cost_points
from anticipate.control.costmap import LocalCostmap
from anticipate.control.global_planner import GlobalPlanner, PlanningError, path_length
from anticipate.control.local_planner import LocalPlanner, rollout
from anticipate.control.velocity_smoother import VelocitySmoother
from anticipate.geometry import transform_points
from anticipate.robot.model import TIAGO
from anticipate.scene import StaticMap

R = TIAGO.footprint_radius


def _room_with_box() -> StaticMap:
    room = empty_room(12.0, 8.0)
    occ = room.occupancy.copy()
    # A 1 x 2 m box in the middle of the room, from (5.5, 3) to (6.5, 5).
    occ[60:100, 110:130] = True
    return StaticMap(occ, room.resolution, room.origin)


def test_path_clears_static_obstacle_by_the_footprint():
    room = _room_with_box()
    gp = GlobalPlanner(room, NavConfig(), R)
    path = gp.plan((2.0, 4.0, 0.0), (10.0, 4.0, 0.0))
    assert np.allclose(path[0], [2.0, 4.0]) and np.allclose(path[-1], [10.0, 4.0])
    # Exact clearance of every path point to the box and walls, from the occupied cells.
    occ_xy = room.cell_to_world(np.argwhere(room.occupancy))
    d = np.min(np.hypot(path[:, None, 0] - occ_xy[None, :, 0],
                        path[:, None, 1] - occ_xy[None, :, 1]), axis=1) - 0.5 * room.resolution
    assert d.min() >= R
    assert path_length(path) < 8.0 + 2.5                         # goes around, not far around
    assert np.max(np.hypot(*np.diff(path, axis=0).T)) <= gp.resolution * 0.5 + 1e-9


def test_goal_in_collision_and_no_path():
    room = _room_with_box()
    gp = GlobalPlanner(room, NavConfig(), R)
    for goal in [(6.0, 4.0, 0.0), (6.5 + R - 0.05, 4.0, 0.0), (30.0, 4.0, 0.0),
                 (math.nan, 1.0, 0.0)]:
        with pytest.raises(PlanningError) as err:
            gp.plan((2.0, 4.0), goal)
        assert err.value.failure == "goal_in_collision"
        assert "goal" in str(err.value)
    occ = room.occupancy.copy()
    occ[:, 160:162] = True                                      # wall across the room
    walled = GlobalPlanner(StaticMap(occ, room.resolution, room.origin), NavConfig(), R)
    with pytest.raises(PlanningError) as err:
        walled.plan((2.0, 4.0), (10.0, 4.0))
    assert err.value.failure == "no_path" and "no collision-free path" in str(err.value)


def test_start_inside_inflation_escapes():
    room = _room_with_box()
    gp = GlobalPlanner(room, NavConfig(), R)
    start = (6.5 + 0.2, 4.0)                                   # 0.2 m from the box: too close
    path = gp.plan(start, (10.0, 4.0))
    assert np.allclose(path[0], start)
    assert gp.clearance_at(path[-1]) >= R
    assert np.all(gp.clearance_at(path[len(path) // 3:]) >= R)


def test_smoother_respects_velocity_acceleration_jerk():
    lim = RobotLimits()
    sm = VelocitySmoother(lim)
    rng = np.random.default_rng(3)
    dt = 0.01
    vel, acc = [], []
    target = np.zeros(3)
    for k in range(1500):
        if k % 40 == 0:   # abrupt, often infeasible targets
            target = rng.uniform(-2.0, 2.0, size=3)
        vel.append(sm.step(target, dt))
        acc.append(sm.acceleration.copy())
    vel, acc = np.array(vel), np.array(acc)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    assert speed.max() <= lim.max_lin + 1e-6
    assert np.abs(vel[:, 2]).max() <= lim.max_rot + 1e-6
    fd_acc = np.diff(vel, axis=0) / dt
    assert np.abs(fd_acc[:, :2]).max() <= lim.max_lin_acc * 1.01
    assert np.abs(fd_acc[:, 2]).max() <= lim.max_rot_acc * 1.01
    jerk = np.diff(acc, axis=0) / dt
    assert np.abs(jerk[:, :2]).max() <= lim.max_lin_jerk * 1.01
    assert np.abs(jerk[:, 2]).max() <= lim.max_rot_jerk * 1.01
    assert speed.max() > 0.8 * lim.max_lin                      # it does move
    # A non-finite target is treated as stop; a zero dt changes nothing.
    before = sm.velocity.copy()
    assert np.allclose(sm.step([np.nan, 0.0, 0.0], 0.0), before)
    for _ in range(300):
        sm.step([np.nan, np.inf, 0.0], dt)
    assert np.allclose(sm.velocity, 0.0, atol=1e-6)


def test_rollout_constant_twist():
    poses = rollout((1.0, 2.0, 0.0), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0],
                                               [1.0, 0.0, 1.0]]), np.array([1.0, math.pi]))
    assert np.allclose(poses[0, 0], [2.0, 2.0, 0.0])
    assert np.allclose(poses[1, 1], [1.0, 2.0, math.pi])
    assert np.allclose(poses[2, 1, :2], [1.0, 4.0])              # half circle of radius 1


def _straight_planner(nav: NavConfig, start, goal):
    lp = LocalPlanner(nav, RobotLimits())
    xs = np.linspace(start[0], goal[0], 200)
    lp.set_path(np.stack([xs, np.full_like(xs, start[1])], axis=1), goal)
    return lp


def test_local_planner_swerves_around_virtual_person_and_keeps_margin():
    nav, alg1 = NavConfig(), Alg1Config()
    person = standing_person(5.0, 0.0)
    pose = np.array([0.0, 0.0, 0.0])
    goal = np.array([9.0, 0.0, 0.0])
    lp = _straight_planner(nav, pose, goal)
    cm = LocalCostmap(nav, R)
    dt, t = 0.02, 0.0
    min_clear, lateral = np.inf, 0.0
    for k in range(2000):
        if k % 5 == 0:   # the cloud at 10 Hz, as the sensor network publishes it
            person.stamp = t
            cloud = anticipatory_cost_points([person], pose, alg1, now=t)
            cm.recentre(pose[:2])
            cm.clear_source("virtual")
            cm.mark("virtual", transform_points(pose, cloud[:, :2]), t)
            cm.update(t)
        cmd = lp.update(t, pose, cm)
        pose = integrate(pose, cmd, dt)
        t += dt
        clear = np.min(np.hypot(*(person.keypoints[:, :2] - pose[:2]).T)) - R
        min_clear = min(min_clear, clear)
        lateral = max(lateral, abs(pose[1]))
        if lp.reached:
            break
    assert lp.reached, f"stuck at {pose}"
    assert np.hypot(*(pose[:2] - goal[:2])) < nav.goal_tolerance
    assert lateral > 0.5                                          # it went around
    assert min_clear >= alg1.safety_margin                        # and kept the margin


def test_local_planner_waits_when_blocked_and_replans_at_rate():
    nav = NavConfig(replan_rate=10.0)
    pose = np.array([0.0, 0.0, 0.0])
    lp = _straight_planner(nav, pose, (4.0, 0.0, 0.0))
    cm = LocalCostmap(nav, R)
    cm.recentre(pose[:2])
    # A wall of virtual points across the whole window in front of the robot, ending on the goal.
    ys = np.linspace(-3.0, 3.0, 121)
    cm.mark("virtual", np.stack([np.full_like(ys, 1.2), ys], axis=1), 0.0)
    cm.mark("virtual", np.array([[4.0, 0.0]]), 0.0)
    dt, t = 0.01, 0.0
    xs = []
    for _ in range(300):                                          # 3 s at 100 Hz
        cm.update(0.0)
        cmd = lp.update(t, pose, cm)
        pose = integrate(pose, cmd, dt)
        xs.append(pose[0])
        t += dt
    assert lp.plan_count == 30                                    # 10 Hz of the given clock
    assert max(xs) < 1.2 - R                                      # never into the wall band
    assert lp.blocked


def test_blocked_path_takes_a_detour_and_plan_cost_is_reported():
    nav = NavConfig()
    pose = np.array([0.0, 0.0, 0.0])
    lp = _straight_planner(nav, pose, (8.0, 0.0, 0.0))
    lp.smoother.reset([0.3, 0.0, 0.0])
    cm = LocalCostmap(nav, R)
    cm.recentre(pose[:2])
    cm.mark("virtual", np.array([[1.5, 0.0]]), 0.0)
    cm.update(0.0)
    times = []
    for _ in range(20):
        twist = lp.plan(pose, cm)
        times.append(lp.last_plan_ms)
    assert lp.detouring and not lp.blocked
    assert abs(twist[1]) > 0.05 or abs(twist[2]) > 0.05        # it starts to go around
    # Reported, not asserted (shared CPU): the figure goes into the helper's report.
    print(f"local plan (detour) median {np.median(times):.2f} ms")
