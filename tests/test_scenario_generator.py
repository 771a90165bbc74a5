"""``anticipate scenario generate`` (issue 17, item 1): rooms from a seed, checked from the outside.

The coverage and reachability checks here are the tests' own: the grid is rebuilt from the file,
the cameras are the simulator's (:class:`~anticipate.sim.cameras.ExternalCamera`), walls occlude
by a segment-rectangle crossing test, and reachability is the global planner's A* itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy.spatial import Delaunay

from anticipate.app.cli import main
from anticipate.app.scenario_generator import GeneratorError, GeneratorOptions, generate
from anticipate.app.scenario_generator.reach import robot_poses
from anticipate.config import Config
from anticipate.control.global_planner import GlobalPlanner, PlanningError
from anticipate.geometry import point_in_polygon
from anticipate.scenario import ScenarioError, load_scenario, scenario_from_dict
from anticipate.scenario_checks import convex_distance
from anticipate.scenario_specs import PERSON_SPEED_RANGE, Scenario

SEEDS = range(50)

USEFUL_RANGE = 12.0
"""The generator promises two views of every grid point within this distance (docs/scenarios.md)."""


@pytest.fixture(scope="module")
def generated():
    """The scenarios of seeds 0..49 with the default options (text and scenario)."""
    return {seed: generate(seed) for seed in SEEDS}


def _cli(*args: str) -> int:
    return main(["scenario", *args])


# ---- the file ---------------------------------------------------------------------------------


def test_same_seed_same_bytes(tmp_path):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    assert _cli("generate", "--seed", "11", "--out", str(a), "--tables", "3", "--walkers", "2") == 0
    assert _cli("generate", "--seed", "11", "--out", str(b), "--tables", "3", "--walkers", "2") == 0
    assert _cli("generate", "--seed", "12", "--out", str(c), "--tables", "3", "--walkers", "2") == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    assert generate(11, GeneratorOptions(tables=3, walkers=2)).text == a.read_text()


@pytest.mark.slow
def test_every_seed_loads_and_passes_the_scenario_checks(generated, tmp_path):
    for seed, g in generated.items():
        path = tmp_path / f"gen_{seed}.yaml"
        path.write_text(g.text)
        s = load_scenario(path)  # schema and geometry checks
        assert s.generator is not None and s.generator.seed == seed and s.generator.unreachable is None
        assert s.name == f"generated_{seed}"
        assert s.cameras and s.furniture and s.slots


@pytest.mark.slow
def test_counts_are_within_their_ranges(generated):
    choices = []
    for seed, g in generated.items():
        s = g.scenario
        tables = [f for f in s.furniture if f.cls == "table"]
        chairs = [f for f in s.furniture if f.cls == "chair"]
        table_slots = [x for x in s.slots if x.cls == "table"]
        chair_slots = [x for x in s.slots if x.cls == "chair"]
        walkers = [p for p in s.people if p.role == "scripted"]
        assert 1 <= len(tables) <= 6, seed
        assert 1 <= len(table_slots) <= len(tables) and len(tables) - len(table_slots) <= 2, seed
        assert 0 <= len(chairs) <= 4 and len(chair_slots) == len(chairs), seed
        assert 0 <= len(walkers) <= 4, seed
        outer = np.array([w.start for w in s.walls if not w.occluder])
        sides = outer.max(axis=0) - outer.min(axis=0)
        assert np.all(sides >= 10.0 - 1e-9) and np.all(sides <= 30.0 + 1e-9), (seed, sides)
        for p in walkers:
            assert all(PERSON_SPEED_RANGE[0] <= w.speed <= PERSON_SPEED_RANGE[1] for w in p.waypoints)
        operator = next(p for p in s.people if p.role == "co-carrier")
        choices.append(operator.params.slot_choice)
    assert set(s.generator.shape for s in (g.scenario for g in generated.values())) == {"rect", "L"}
    arrangements = {g.scenario.generator.arrangement for g in generated.values()}
    assert arrangements == {"rows", "U", "L", "facing", "arbitrary"}
    plain = sum(c in ("nearest", "random") for c in choices)
    assert 15 <= plain <= 35 and choices.count("fill_order") == len(choices) - plain


def test_options_are_respected():
    o = GeneratorOptions(tables=4, extra_tables=1, chairs=2, walkers=1, shape="L", size=(18.0, 22.0),
                         arrangement="facing", slot_choice="random", subject="subject_2", robot="hsr")
    s = generate(5, o).scenario
    assert sum(f.cls == "table" for f in s.furniture) == 4
    assert sum(x.cls == "table" for x in s.slots) == 3
    assert sum(f.cls == "chair" for f in s.furniture) == 2 == sum(x.cls == "chair" for x in s.slots)
    assert sum(p.role == "scripted" for p in s.people) == 1
    assert s.generator.shape == "L" and len([w for w in s.walls if not w.occluder]) == 6
    assert s.generator.arrangement == "facing"
    outer = np.array([w.start for w in s.walls if not w.occluder])
    sides = outer.max(axis=0) - outer.min(axis=0)
    assert np.all(sides >= 18.0 - 1e-9) and np.all(sides <= 22.0 + 1e-9)
    operator = s.person("operator")
    assert operator.params.slot_choice == "random" and operator.params.subject == "subject_2"
    assert s.robot.model == "hsr"
    assert "--arrangement facing" in s.generator.command


def test_unknown_unreachable_slot_is_a_scenario_error(generated_small):
    data = _as_data(generated_small.text)
    data["generator"]["unreachable"] = {"kind": "walled_slot", "slots": ["slot_t9"]}
    with pytest.raises(ScenarioError, match=r"generator\.unreachable\.slots\[0\]: no slot 'slot_t9'"):
        scenario_from_dict(data, source="x.yaml")


@pytest.fixture(scope="module")
def generated_small():
    return generate(2, GeneratorOptions(tables=2, chairs=1, walkers=1, size=(10.0, 13.0)))


def _as_data(text: str):
    return yaml.safe_load(text)


# ---- coverage, checked independently ----------------------------------------------------------


def _grid(s: Scenario) -> np.ndarray:
    """The coverage grid of docs/scenarios.md, rebuilt from the file."""
    polys = [np.asarray(p, float) for p in s.area_polygons.values()]
    verts = np.vstack(polys)
    hull = Delaunay(verts)
    outline = np.array([w.start for w in s.walls if not w.occluder])
    lo = np.floor(verts.min(axis=0) / 0.5) * 0.5
    hi = np.ceil(verts.max(axis=0) / 0.5) * 0.5
    boxes = [w.corners() for w in s.walls]
    out = []
    for x in np.arange(lo[0], hi[0] + 1e-9, 0.5):
        for y in np.arange(lo[1], hi[1] + 1e-9, 0.5):
            p = np.array([x, y])
            if any(point_in_polygon(p, poly) for poly in polys):
                out.append(p)
            elif (hull.find_simplex(p) >= 0 and point_in_polygon(p, outline)
                  and min(convex_distance(p, b) for b in boxes) >= 0.3):
                out.append(p)
    pts = np.array(out)
    return np.column_stack([pts, np.full(len(pts), 0.75)])


def _blocked(cam_pos: np.ndarray, pts: np.ndarray, s: Scenario) -> np.ndarray:
    """Whether a wall stands between the camera and each point: the segment's ground track enters
    the wall's footprint below the wall's top (entry and exit found by crossing its edges)."""
    blocked = np.zeros(len(pts), bool)
    a = cam_pos[:2]
    for w in s.walls:
        poly = w.corners()
        d = pts[:, :2] - a
        ts = [np.full(len(pts), np.nan) for _ in range(4)]
        for k in range(4):
            p0, p1 = poly[k], poly[(k + 1) % 4]
            e = p1 - p0
            den = d[:, 0] * e[1] - d[:, 1] * e[0]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((p0[0] - a[0]) * e[1] - (p0[1] - a[1]) * e[0]) / den
                u = ((p0[0] - a[0]) * d[:, 1] - (p0[1] - a[1]) * d[:, 0]) / den
            ok = (np.abs(den) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
            ts[k] = np.where(ok, t, np.nan)
        tt = np.vstack(ts)
        crossing = np.any(np.isfinite(tt), axis=0)
        t_min = np.where(crossing, np.nanmin(np.where(np.isfinite(tt), tt, np.inf), axis=0), np.nan)
        z = cam_pos[2] + t_min * (pts[:, 2] - cam_pos[2])  # lowest where the track enters (z falls)
        blocked |= crossing & (z <= w.height)
    return blocked


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_every_grid_point_is_seen_by_two_cameras(generated):
    from anticipate.sim.cameras import ExternalCamera  # the simulator's camera model

    for seed, g in generated.items():
        s = g.scenario
        pts = _grid(s)
        assert len(pts) > 50, seed
        views = np.zeros(len(pts), int)
        for c in s.cameras:
            cam = ExternalCamera(c.name, c.position, c.look_at, c.fov, c.width, c.height)
            uv, depth = cam.project(pts)
            with np.errstate(invalid="ignore"):
                inside = (np.isfinite(uv[:, 0]) & (depth > cam.near) & (depth < cam.far)
                          & (uv[:, 0] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] >= 0) & (uv[:, 1] < c.height))
            near = np.linalg.norm(pts - np.asarray(c.position), axis=1) <= USEFUL_RANGE  # the generator's claim
            views += inside & near & ~_blocked(np.asarray(c.position, float), pts, s)
        short = pts[views < 2]
        assert len(short) == 0, (seed, short[:5].tolist())


def test_the_occlusion_test_sees_walls():
    s = generate(4, GeneratorOptions(unreachable="narrow_gap")).scenario
    part = [w for w in s.walls if w.occluder and w.height > 2.0 and w.length > 3.0][0]
    mid = 0.5 * (np.asarray(part.start) + np.asarray(part.end))
    normal = np.array([-(part.end[1] - part.start[1]), part.end[0] - part.start[0]]) / part.length
    cam = np.array([*(mid + 2.0 * normal), 2.5])
    pts = np.array([[*(mid - 2.0 * normal), 0.75], [*(mid + 3.0 * normal), 0.75]])
    assert _blocked(cam, pts, s).tolist() == [True, False]


# ---- reachability, with the planner's own A* ------------------------------------------------


def _planner(s: Scenario) -> GlobalPlanner:
    return GlobalPlanner(s.static_map(), Config().nav, s.robot.radius)


def test_generated_slots_are_reachable(generated_small):
    s = generated_small.scenario
    planner = _planner(s)
    for slot in s.slots:
        goal = robot_poses(slot.cls, slot.pose, Config())[0]
        path = planner.plan(s.robot.start, goal)
        assert np.linalg.norm(path[-1] - goal[:2]) < 1e-6


@pytest.mark.parametrize("kind", ["walled_slot", "narrow_gap"])
def test_unreachable_rooms_are_unreachable(kind, tmp_path):
    path = tmp_path / "u.yaml"
    assert _cli("generate", "--seed", "1", "--out", str(path), "--unreachable", kind, "--tables", "2",
                "--chairs", "0", "--size", "12", "16") == 0
    s = load_scenario(path)
    info = s.generator.unreachable
    assert info is not None and info.kind == kind and info.slots
    assert "Unreachable on purpose: " in path.read_text()
    planner = _planner(s)
    for slot_id in info.slots:
        slot = next(x for x in s.slots if x.slot_id == slot_id)
        for goal in robot_poses(slot.cls, slot.pose, Config()):
            with pytest.raises(PlanningError) as err:
                planner.plan(s.robot.start, goal)
            assert err.value.failure in ("no_path", "goal_in_collision")
    table = next(f for f in s.furniture if f.cls == "table")  # the pickup side stays reachable
    planner.plan(s.robot.start, robot_poses("table", table.pose, Config())[0])
    if kind == "walled_slot":
        assert len(info.slots) == 1
        others = [x for x in s.slots if x.slot_id not in info.slots]
        for slot in others:
            planner.plan(s.robot.start, robot_poses(slot.cls, slot.pose, Config())[0])
    else:
        assert set(info.slots) == {x.slot_id for x in s.slots}


# ---- the command line -------------------------------------------------------------------------


@pytest.mark.parametrize("args, fragment", [
    (["--tables", "9"], "--tables: must be between 1 and 6, got 9"),
    (["--chairs", "two"], "--chairs: expected an integer or 'any', got 'two'"),
    (["--extra-tables", "2", "--tables", "2"], "--extra-tables: must be fewer than --tables"),
    (["--shape", "hexagon"], "--shape: expected one of rect, L, any, got 'hexagon'"),
    (["--size", "5", "50"], "--size: expected MIN MAX with 8 <= MIN <= MAX <= 40 m, got 5 50"),
    (["--size", "20", "abc"], "--size: expected two numbers MIN MAX"),
    (["--arrangement", "circle"], "--arrangement: expected one of rows, U, L, facing, arbitrary, any"),
    (["--unreachable", "moat"], "--unreachable: expected one of walled_slot, narrow_gap, any"),
    (["--slot-choice", "far"], "--slot-choice: expected one of nearest, random, fill_order, any"),
    (["--robot", "r2d2"], "--robot: expected one of tiago, hsr"),
    (["--picture", "x.jpg"], "--picture: expected a .png file"),
    (["--unreachable", "walled_slot", "--tables", "1", "--chairs", "2"], "walls off the only table slot"),
])
def test_bad_options_are_one_line_and_exit_2(args, fragment, tmp_path, capsys):
    out = tmp_path / "x.yaml"
    assert _cli("generate", "--seed", "1", "--out", str(out), *args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and fragment in err, err
    assert not out.exists()


def test_bad_seed_exits_2(tmp_path, capsys):
    for seed in ("-1", "x", str(2**32)):
        assert _cli("generate", "--seed", seed, "--out", str(tmp_path / "x.yaml")) == 2
        assert "--seed" in capsys.readouterr().err


def test_too_much_for_the_room_is_a_generator_error():
    with pytest.raises(GeneratorError, match="try a larger --size"):
        generate(0, GeneratorOptions(tables=6, chairs=4, arrangement="rows", size=(8.0, 8.0)))


def test_check_prints_coverage_and_reach(tmp_path, capsys):
    assert _cli("check", "lab") == 0
    out = capsys.readouterr().out
    assert "lab: 8 cameras;" in out and "grid points" in out
    assert "the robot reaches every piece of furniture and every slot" in out
    path = tmp_path / "g.yaml"
    picture = tmp_path / "g.png"
    assert _cli("generate", "--seed", "2", "--out", str(path), "--tables", "2", "--size", "10", "13",
                "--picture", str(picture)) == 0
    out = capsys.readouterr().out
    assert "every point seen by >= 2 cameras within 12 m" in out
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _cli("check", str(path), "--range", "12") == 0
    assert "every point seen by >= 2 cameras within 12 m" in capsys.readouterr().out


# ---- the simulator --------------------------------------------------------------------------


@pytest.mark.sim
@pytest.mark.timeout(300)
def test_a_generated_room_runs_in_the_sim(generated_small, tmp_path):
    from anticipate.sim.lab import build_lab

    path = tmp_path / "small.yaml"
    path.write_text(generated_small.text)
    with build_lab(load_scenario(path)) as lab:
        start = {pid: person.pose()[:2].copy() for pid, person in lab.world.people.items()}
        lab.world.step(int(round(3.0 / lab.world.dt)))
        assert lab.world.time == pytest.approx(3.0, abs=2 * lab.world.dt)
        walker = lab.world.people["walker_1"]
        moved = math.dist(walker.pose()[:2], start["walker_1"])
        assert moved > 0.0 or lab.scenario.person("walker_1").start_time > 2.0
        for f in lab.scenario.furniture:  # nobody walked into the furniture
            assert math.dist(lab.world.object_pose(f.object_id)[:2], f.pose[:2]) < 0.01, f.object_id
