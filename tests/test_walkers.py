"""People who walk like people: routes round furniture and walls, avoidance of the robot and of
each other, waits, turn-backs and runs, and the metric of furniture pushed by people."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from anticipate.app.metrics import PeopleFurnitureMonitor
from anticipate.scenario import scenario_from_dict
from anticipate.scenario_specs import WaypointSpec
from anticipate.sim.person_model import PersonBody
from anticipate.sim.social_force import AvoidanceParams, apply_guards, rect, steering
from anticipate.sim.walk_planning import plan_walk, segment_hits_polygon, segments_clear
from anticipate.sim.walking import WalkController
from anticipate.sim.world import SimWorld

P = AvoidanceParams()
TABLE = np.array([5.0, 3.0, math.pi / 2, 1.6, 0.8])   # across the line y = 3


def _inside(xy, box, margin):
    """Whether ``xy`` lies within ``margin`` of the rectangle ``box`` ``[x, y, theta, l, w]``."""
    c, s = math.cos(box[2]), math.sin(box[2])
    dx, dy = xy[0] - box[0], xy[1] - box[1]
    return abs(c * dx + s * dy) < 0.5 * box[3] + margin and abs(-s * dx + c * dy) < 0.5 * box[4] + margin


# ---- pure: the route ---------------------------------------------------------------------------
def test_segments_clear_agrees_with_the_polygon_test():
    rng = np.random.default_rng(4)
    box = np.array([1.0, 2.0, 0.4, 2.0, 1.0])
    c, s = math.cos(box[2]), math.sin(box[2])
    corners = np.array([[box[0] + c * u - s * v, box[1] + s * u + c * v]
                        for u, v in ((1.0, 0.5), (-1.0, 0.5), (-1.0, -0.5), (1.0, -0.5))])
    a, b = rng.uniform(-2.0, 4.0, (300, 2)), rng.uniform(-2.0, 4.0, (300, 2))
    clear = segments_clear(a, b, box[None])
    expected = [not segment_hits_polygon(p, q, corners) for p, q in zip(a, b, strict=True)]
    assert list(clear) == expected
    assert 0 < clear.sum() < len(clear)


def test_route_round_a_table_and_a_wall_keeps_its_clearance():
    wall = np.array([8.0, 3.0, math.pi / 2, 3.0, 0.2])   # a wall stub across the way too
    route = plan_walk([1.0, 3.0], [11.0, 3.0], [TABLE, wall], clearance=0.4)
    pts = np.vstack([[1.0, 3.0], *route])
    np.testing.assert_allclose(pts[-1], [11.0, 3.0])
    for p0, p1 in zip(pts[:-1], pts[1:], strict=True):
        for t in np.linspace(0.0, 1.0, 100):
            q = p0 + t * (p1 - p0)
            assert not _inside(q, TABLE, 0.39) and not _inside(q, wall, 0.39)
    assert len(plan_walk([1.0, 6.0], [11.0, 6.0], [TABLE, wall])) == 1, "a clear line is walked straight"


def test_route_to_a_goal_beside_a_table_reaches_it():
    goal = [5.0, 3.0 - 0.8 - 0.35]        # the co-carrier's place at the table's end
    route = plan_walk([5.0, 6.0], goal, [TABLE])
    np.testing.assert_allclose(route[-1], goal)
    assert len(route) >= 2, "round the table, not through it"


# ---- pure: the social force and the guard --------------------------------------------------------
def social_velocity(px, py, ex, ey, speed, radius, agents, rects, params):
    """The social force's correction alone (static obstacles)."""
    dvx, dvy, _ = steering(px, py, ex, ey, speed, radius, agents, [(r, 0.0, 0.0) for r in rects], params)
    return dvx, dvy


def test_head_on_agents_both_keep_right():
    # walking +x toward someone walking -x on the same line: step to the right (-y)
    dv = social_velocity(0.0, 0.0, 1.0, 0.0, 1.2, 0.25, [(2.0, 0.0, -1.2, 0.0, 0.25)], [], P)
    assert dv[1] < -0.05
    dv_other = social_velocity(2.0, 0.0, -1.0, 0.0, 1.2, 0.25, [(0.0, 0.0, 1.2, 0.0, 0.25)], [], P)
    assert dv_other[1] > 0.05, "the other also to its own right"


def test_an_agent_behind_weighs_less_and_a_far_one_nothing():
    ahead = social_velocity(0.0, 0.0, 1.0, 0.0, 1.0, 0.25, [(1.0, 0.3, 0.0, 0.0, 0.25)], [], P)
    behind = social_velocity(0.0, 0.0, 1.0, 0.0, 1.0, 0.25, [(-1.0, 0.3, 0.0, 0.0, 0.25)], [], P)
    assert math.hypot(*ahead) > 1.5 * math.hypot(*behind) > 0.0
    far = social_velocity(0.0, 0.0, 1.0, 0.0, 1.0, 0.25, [(9.0, 0.0, 0.0, 0.0, 0.25)], [], P)
    assert far == (0.0, 0.0)


def test_obstacles_deflect_only_a_person_heading_into_them():
    wall = rect(1.0, 0.0, math.pi / 2, 4.0, 0.2)          # face at x = 0.9
    into = social_velocity(0.5, 0.0, 1.0, 0.0, 1.0, 0.25, [], [wall], P)   # a gap of 0.15 m
    assert into[0] < -0.3 and abs(into[1]) < 1e-9, "slows in front of a standing obstacle"
    table = rect(1.0, 0.0, math.pi / 2, 1.6, 0.8)        # carried across the way
    moving = steering(0.2, 0.0, 1.0, 0.0, 1.0, 0.25, [], [(table, 0.0, 0.4)], P)
    assert moving[0] < -0.3 and abs(moving[1]) > 0.1, "and slides along a moving one"
    along = social_velocity(0.3, 0.0, 0.0, 1.0, 1.0, 0.25, [], [wall], P)
    assert along == (0.0, 0.0), "walking along a wall is not disturbed"
    assert social_velocity(0.3, 0.0, 1.0, 0.0, 0.0, 0.25, [], [wall], P) == (0.0, 0.0), "standing: none"


def test_guard_never_lets_a_braking_person_touch_a_wall():
    wall = rect(3.0, 0.0, math.pi / 2, 4.0, 0.2)          # face at x = 2.9
    x, v, dt, accel = 0.0, 0.0, 1.0 / 120.0, 1.5
    half_planes = []
    for k in range(600):
        if k % 6 == 0:   # the crowd's rate: a sixth of the steps
            half_planes = steering(x, 0.0, 1.0, 0.0, 2.5, 0.25, [], [(wall, 0.0, 0.0)], P)[2]
        want, _ = apply_guards(2.5, 0.0, x, 0.0, half_planes, P.guard_decel, P.guard_gap)
        v += max(-accel * dt, min(accel * dt, want - v))
        x += v * dt
        assert x + 0.25 < 2.9, f"touched the wall at step {k}"
    assert x + 0.25 > 2.9 - 0.1, "and comes close to it"


# ---- pure: the walking controller -----------------------------------------------------------------
def _walk(ctl, xy, seconds, dt=1.0 / 120.0, accel=1.5):
    """Kinematic person (bounded acceleration) under ``ctl``: ``(t, x, y, vx, vy, wp_index)`` rows."""
    x, y, yaw = float(xy[0]), float(xy[1]), 0.0
    vx = vy = 0.0
    rows = []
    for _ in range(int(seconds / dt)):
        ctl.advance(dt)
        wx, wy, om = ctl.desired_motion(x, y, yaw, math.hypot(vx, vy))
        dx, dy = wx - vx, wy - vy
        n = math.hypot(dx, dy)
        if n > accel * dt:
            dx, dy = dx * accel * dt / n, dy * accel * dt / n
        vx, vy = vx + dx, vy + dy
        x, y, yaw = x + vx * dt, y + vy * dt, yaw + max(-2.5, min(2.5, om)) * dt
        rows.append((ctl.time, x, y, vx, vy, ctl.waypoint_index))
    return np.array(rows)


def test_waits_and_turn_back_happen_at_their_waypoints():
    ctl = WalkController(PersonBody())
    wps = [WaypointSpec((3.0, 0.0), 1.2), WaypointSpec((6.0, 0.0), 1.2, wait_s=2.0),
           WaypointSpec((9.0, 0.0), 1.5)]
    ctl.follow_waypoints(wps, start_time=0.0, turn_back=True)
    rows = _walk(ctl, (0.0, 0.0), 40.0)
    order = [int(k) for k, _ in zip(rows[:, 5], rows[1:, 5], strict=False)]
    visits = [k for i, k in enumerate(order) if i == 0 or k != order[i - 1]]
    assert visits == [0, 1, 2, 1, 0, -1], "out and back to where it began"
    speed = np.hypot(rows[:, 3], rows[:, 4])
    stands = np.nonzero((np.abs(rows[:, 1] - 6.0) < 0.06) & (speed < 0.02))[0]
    stays = np.split(stands, np.nonzero(np.diff(stands) > 1)[0] + 1)
    durations = [rows[k[-1], 0] - rows[k[0], 0] for k in stays]
    assert len(durations) == 2 and all(1.8 < d < 2.2 for d in durations), "waits 2 s there each way"
    assert speed[np.abs(rows[:, 1] - 3.0) < 0.06].min() < 0.1, "stops on a waypoint without a wait"
    assert rows[:, 1].max() == pytest.approx(9.0, abs=0.06), "turns back at the last waypoint"
    assert ctl.arrived and abs(rows[-1, 1]) < 0.06, "ends where it began"


def test_loop_with_turn_back_goes_back_and_forth():
    ctl = WalkController(PersonBody())
    ctl.follow_waypoints([WaypointSpec((0.0, 0.0)), WaypointSpec((2.0, 0.0))], 0.0, loop=True,
                         turn_back=True)
    rows = _walk(ctl, (0.0, 0.0), 20.0)
    turns = np.sum(np.diff(np.sign(np.round(rows[:, 3], 3))) != 0)
    assert turns >= 6 and not ctl.arrived


def test_a_waypoint_walked_through_is_not_stopped_on():
    ctl = WalkController(PersonBody())
    ctl.follow_waypoints([WaypointSpec((4.0, 0.0), 1.6, stop=False), WaypointSpec((8.0, 0.0), 1.6)], 0.0)
    rows = _walk(ctl, (0.0, 0.0), 10.0)
    at = np.argmin(np.abs(rows[:, 1] - 4.0))
    assert math.hypot(rows[at, 3], rows[at, 4]) > 1.4
    assert ctl.arrived and rows[-1, 1] == pytest.approx(8.0, abs=0.06)


# ---- the scenario's walkers ---------------------------------------------------------------------
def _walker(**extra):
    person = {"id": "a", "start": [1.0, 3.0, 0.0], "waypoints": [{"xy": [10.0, 3.0], "speed": 1.2}]}
    person.update(extra)
    return person


def test_scenario_walkers_run_turn_back_and_walk_through():
    s = _room([_walker(turn_back=True, loop=True, avoid_robot=False,
                       waypoints=[{"xy": [5.0, 3.0], "speed": 2.5, "stop": False}, {"xy": [10.0, 3.0]}])])
    a = s.person("a")
    assert a.turn_back and a.loop and not a.avoid_robot
    assert a.waypoints[0].speed == 2.5 and not a.waypoints[0].stop and a.waypoints[1].stop


@pytest.mark.parametrize(("person", "message"), [
    (_walker(waypoints=[{"xy": [5.0, 3.0], "speed": 2.6}]), "speed: must be between 0.8 and 2.5"),
    (_walker(waypoints=[{"xy": [5.0, 3.0], "stop": False, "wait_s": 1.0}]), "stop: a waypoint walked through"),
    ({"id": "a", "role": "co-carrier", "start": [1.0, 3.0, 0.0], "turn_back": True}, "turn_back: only a scripted"),
])
def test_scenario_rejects_what_no_walker_does(person, message):
    from anticipate.errors import UserError

    with pytest.raises(UserError, match=message):
        _room([person])


# ---- in the simulator ---------------------------------------------------------------------------
def _room(people, furniture=(), walls=(), size=(12.0, 8.0)):
    w, h = size
    box = [[[0, 0], [w, 0]], [[w, 0], [w, h]], [[w, h], [0, h]], [[0, h], [0, 0]]]
    return scenario_from_dict({
        "name": "walkers_test", "room": {"walls": box, "occluders": list(walls)},
        "robot": {"start": [w - 1.0, h - 1.0, 0.0]}, "furniture": list(furniture),
        "people": list(people)})


def _run(world, seconds, watch=()):
    """Steps ``seconds``; returns the ``(x, y)`` track of each watched person (every step)."""
    tracks = {pid: [] for pid in watch}
    for _ in range(int(round(seconds / world.dt))):
        world.step()
        for pid in watch:
            tracks[pid].append(world.people[pid].pose()[:2].copy())
    return {pid: np.array(t) for pid, t in tracks.items()}


def _contacts(world, a, b):
    return p.getContactPoints(bodyA=a, bodyB=b, physicsClientId=world.client)


def _deviation(track, polyline):
    """Largest distance of the track's points from the polyline ``(n, 2)``."""
    worst = 0.0
    for q in track:
        best = math.inf
        for a, b in zip(polyline[:-1], polyline[1:], strict=True):
            d = b - a
            t = float(np.clip((q - a) @ d / max(d @ d, 1e-12), 0.0, 1.0))
            best = min(best, float(np.hypot(*(q - a - t * d))))
        worst = max(worst, best)
    return worst


TABLE_SPEC = {"id": "t", "class": "table", "pose": [5.0, 3.0, math.pi / 2]}


@pytest.mark.sim
@pytest.mark.parametrize("speed", [1.2, 2.5])
def test_a_walker_walks_round_a_table_in_its_way_without_touching_it(speed):
    s = _room([_walker(waypoints=[{"xy": [10.0, 3.0], "speed": speed}])], [TABLE_SPEC])
    with SimWorld(s) as w:
        monitor = PeopleFurnitureMonitor(w).attach()
        start = w.object_pose("t").copy()
        track = _run(w, 9.0 / speed + 4.0, watch=["a"])["a"]
        a = w.people["a"]
        assert a.arrived and np.hypot(*(a.pose()[:2] - [10.0, 3.0])) < 0.08
        assert not any(_inside(q, TABLE, 0.25) for q in track), "its body never reaches the table"
        assert monitor.touches == 0 and monitor.penetration_m == 0.0
        assert monitor.displaced_m == 0.0 and np.abs(w.object_pose("t") - start).max() < 1e-3
        route = np.vstack([[1.0, 3.0], *plan_walk([1.0, 3.0], [10.0, 3.0], [TABLE])])
        assert _deviation(track, route) < 0.35, "keeps to its route"
        if speed > 2.0:
            steps = np.hypot(*np.diff(track, axis=0).T) / w.dt
            assert steps.max() > 2.3, "it runs"


@pytest.mark.sim
def test_a_walker_walks_round_a_wall_in_its_way():
    s = _room([_walker()], walls=[[[6.0, 1.2], [6.0, 8.0]]])   # passable only south of y = 1.1
    with SimWorld(s) as w:
        track = _run(w, 14.0, watch=["a"])["a"]
        a = w.people["a"]
        assert a.arrived and np.hypot(*(a.pose()[:2] - [10.0, 3.0])) < 0.08
        wall = np.array([6.0, 4.6, math.pi / 2, 6.8 + 0.2, 0.2])
        assert not any(_inside(q, wall, 0.25) for q in track)
        assert track[:, 1].min() < 1.0, "through the gap by the south wall"


@pytest.mark.sim
def test_a_walker_walks_round_a_standing_robot():
    from anticipate.sim.robot import SimRobot

    s = _room([_walker()])
    with SimWorld(s) as w:
        robot = SimRobot(w.client, "tiago", start_pose=(5.0, 3.0, math.pi / 2), config=w.config, dt=w.dt)
        w.attach_robot(robot.body, pose_fn=robot.ground_truth_pose)
        w.add_step_hook(robot.step)
        person = w.people["a"].body_id
        touched = False
        track = []
        for _ in range(int(12.0 / w.dt)):
            w.step()
            track.append(w.people["a"].pose()[:2].copy())
            touched = touched or bool(_contacts(w, robot.body, person))
        a = w.people["a"]
        assert not touched, "never touches the robot"
        gap = np.hypot(*(np.array(track) - [5.0, 3.0]).T).min() - robot.footprint_radius - 0.25
        assert gap > 0.05
        assert a.arrived and np.hypot(*(a.pose()[:2] - [10.0, 3.0])) < 0.08
        assert np.hypot(*(robot.ground_truth_pose()[:2] - [5.0, 3.0])) < 0.01, "the robot was not pushed"


@pytest.mark.sim
def test_two_walkers_meeting_head_on_pass_each_other():
    s = _room([_walker(), {"id": "b", "start": [10.0, 3.05, math.pi],
                           "waypoints": [{"xy": [1.0, 3.05], "speed": 1.4}]}])
    with SimWorld(s) as w:
        tracks = _run(w, 12.0, watch=["a", "b"])
        gap = np.hypot(*(tracks["a"] - tracks["b"]).T).min() - 0.5
        assert gap > 0.05, "never touch"
        assert w.people["a"].arrived and w.people["b"].arrived
        assert np.hypot(*(w.people["b"].pose()[:2] - [1.0, 3.05])) < 0.08


@pytest.mark.sim
def test_a_walker_blocked_in_a_door_takes_the_other_one():
    doors = [[[6.0, 0.0], [6.0, 2.4]], [[6.0, 3.6], [6.0, 5.5]], [[6.0, 7.0], [6.0, 8.0]]]
    s = _room([_walker(), {"id": "blocker", "role": "co-carrier", "start": [6.0, 3.0, 0.0]}], walls=doors)
    with SimWorld(s) as w:
        tracks = _run(w, 25.0, watch=["a", "blocker"])
        a = w.people["a"]
        assert a.arrived and np.hypot(*(a.pose()[:2] - [10.0, 3.0])) < 0.08
        crossing = tracks["a"][np.argmin(np.abs(tracks["a"][:, 0] - 6.0))]
        assert 5.6 < crossing[1] < 6.9, "through the northern door"
        assert np.hypot(*(tracks["a"] - tracks["blocker"]).T).min() > 0.5, "never touches the blocker"
        assert w.crowd.stats()["a"]["blocks"] >= 1
        assert np.hypot(*(tracks["blocker"][-1] - [6.0, 3.0])) < 0.02, "nor pushes it"


@pytest.mark.sim
def test_a_turn_back_in_the_simulator_returns_round_the_table():
    s = _room([_walker(turn_back=True, waypoints=[{"xy": [10.0, 3.0], "speed": 1.6, "wait_s": 0.5}])],
              [TABLE_SPEC])
    with SimWorld(s) as w:
        monitor = PeopleFurnitureMonitor(w).attach()
        track = _run(w, 20.0, watch=["a"])["a"]
        assert track[:, 0].max() > 9.9 and w.people["a"].arrived
        assert np.hypot(*(w.people["a"].pose()[:2] - [1.0, 3.0])) < 0.08, "back at its start"
        assert monitor.displaced_m == 0.0 and monitor.touches == 0


@pytest.mark.sim
def test_the_metric_sees_a_person_driven_into_a_table():
    s = _room([{"id": "b", "role": "co-carrier", "start": [3.4, 3.0, 0.0]}], [TABLE_SPEC])
    with SimWorld(s) as w:
        monitor = PeopleFurnitureMonitor(w).attach()
        w.people["b"].set_velocity_command(1.0, 0.0, 0.0)   # no route, no avoidance: a push
        _run(w, 2.5)
        assert monitor.touches >= 1 and monitor.displaced_object == "t"
        assert monitor.displaced_m > 0.05 and monitor.penetration_m > 0.0
        assert w.object_pose("t")[0] - 5.0 > 0.05
