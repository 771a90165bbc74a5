"""``anticipate bench nav``: navigation past an occluding corner (paper Sec. IV-A, Table I).

For each robot model (``tiago``, ``hsr``) and seed, five runs of the ``corner`` scenario:

1. without a person (the reference time to goal, and the robot's nominal timeline);
2. with the person and anticipation (the built-in tree ``corner_run``, ``trees/xml/corner_run.xml``:
   the navigation with Algorithm 1's virtual cloud of predicted persons in the local cost map);
3. with the person, without anticipation (the same navigator; the cost map holds only the
   robot's own laser);
4. and 5. the same two with the speed-and-separation guard off (``separation.enabled: false``;
   arms ``anticipation_guard_off``, ``baseline_guard_off``): what the guard changes. Runs 1-3
   have it on, as every run of the project.

The seed varies the person (:func:`crossing_plan`): walking speed (0.8-1.6 m/s), crossing angle
(the line of the walk), and timing - the person steps out from behind the occluder when the
robot, on its nominal timeline, is ``lead`` (1-2 m) before the point where the walk crosses the
robot's path. Everything else is equal between the two arms of a seed.

Metrics come from GROUND TRUTH only (the robot's true pose, the person's
simulated keypoints): clearance = min over the run of the distance from the robot's centre to the
nearest ground-projected keypoint, minus the robot radius; a collision is clearance <= 0; time to
goal; path length; from the robot's own guard, the time it limited the base and its stops.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.app.metrics import ClearanceMonitor, PathMonitor
from anticipate.app.provenance import canonical_sha256, provenance
from anticipate.app.runner import MissionRunner
from anticipate.behaviors.common import Keys
from anticipate.config import Config, apply_overrides, load_config
from anticipate.errors import UserError
from anticipate.experiments.common import format_table, progress, write_bench_json
from anticipate.experiments.runner import execute_runs, executor_from_args
from anticipate.experiments.runs import RunResult, RunSpec, parse_subset, runs_path, select_subset
from anticipate.scenario import load_scenario
from anticipate.scenario_specs import PersonSpec, Scenario, WaypointSpec
from anticipate.sim.lab import build_lab
from anticipate.trees.builtin import load_builtin

__all__ = [
    "ROBOTS",
    "ARMS",
    "GUARD_OFF",
    "ALL_ARMS",
    "DEFAULT_RUNS",
    "NAV_BENCH_OVERRIDES",
    "CrossingPlan",
    "RunRecord",
    "crossing_plan",
    "scenario_with_crossing",
    "scenario_without_people",
    "run_corner",
    "bench_config",
    "run_case",
    "run_seed",
    "summarise_runs",
    "run",
]

ROBOTS = ("tiago", "hsr")
ARMS = ("anticipation", "baseline")
GUARD_OFF = "_guard_off"
"""Suffix of an arm run with the speed-and-separation guard off."""
ALL_ARMS = (*ARMS, *(arm + GUARD_OFF for arm in ARMS))
DEFAULT_RUNS = 20

NAV_BENCH_OVERRIDES: dict[str, Any] = {"alg1": {"safety_margin": 0.8}}
"""Config overrides of the experiment (applied before a ``--config`` file). The issue asks for
0.8 m of clearance with anticipation: Algorithm 1's safety margin is that distance (the paper's
0.3 m default kept the paper's TIAGo at 0.50 m worst case); the baseline never uses it."""

SPEED_RANGE = (0.8, 1.6)
"""Walking speed of the person, m/s: a walk (the paper's runs; a scenario's walker may also run)."""
LEAD_RANGE = (1.0, 2.0)
"""Distance of the robot (on its nominal timeline) before the crossing point when the person
steps out from behind the occluder, m."""
START_X_JITTER = (-0.05, 0.25)
"""Shift of the person's start across the passage from the scenario's, m (the scenario puts
them close to its occluded side)."""
END_X_JITTER = (-0.55, 0.55)
"""Shift of the end of the walk across the far passage from the scenario's: sets the crossing
angle, m."""
SAMPLE_RATE = 120.0
"""Metrics are sampled at this rate (every physics step at 120 Hz physics), Hz."""


@dataclass(frozen=True)
class CrossingPlan:
    """How the person crosses in one seed (see :func:`crossing_plan`).

    Attributes:
        seed: The seed.
        speed: Walking speed, m/s.
        lead: Robot distance before the crossing point at the person's step-out, m.
        start_xy: Where the person stands before walking.
        end_xy: End of the straight walk.
        angle_deg: Crossing angle off perpendicular to the robot's path, degrees (positive: the
            walk slants along the robot's direction of travel).
    """

    seed: int
    speed: float
    lead: float
    start_xy: tuple[float, float]
    end_xy: tuple[float, float]
    angle_deg: float


@dataclass
class RunRecord:
    """One run's ground-truth figures."""

    robot: str
    arm: str
    seed: int
    status: str
    reached: bool
    time_to_goal_s: float
    path_length_m: float
    clearance_m: float
    collisions: int
    wall_time_s: float
    time_ratio: float = math.nan
    person_speed_mps: float = math.nan
    person_lead_m: float = math.nan
    crossing_angle_deg: float = math.nan
    person_start_time_s: float = math.nan
    separation_limited_s: float = 0.0
    separation_stops: int = 0
    timeline: list = field(default_factory=list, repr=False)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("timeline")
        return {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else
                    (None if isinstance(v, float) else v)) for k, v in d.items()}


# ---- the person's walk ---------------------------------------------------------------------
def _crosser(scenario: Scenario) -> PersonSpec:
    scripted = [p for p in scenario.people if p.role == "scripted" and p.waypoints]
    if not scripted:
        raise UserError(f"{scenario.source or scenario.name}: people: the nav bench needs a "
                        "scripted person with waypoints (the one who crosses the robot's path)")
    return scripted[0]


def _path_line(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    goal = scenario.robot.goal
    if goal is None:
        raise UserError(f"{scenario.source or scenario.name}: robot.goal: the nav bench needs "
                        "the goal the robot drives to")
    a = np.asarray(scenario.robot.start[:2], dtype=float)
    b = np.asarray(goal[:2], dtype=float)
    if np.hypot(*(b - a)) < 1e-6:
        raise UserError(f"{scenario.source or scenario.name}: robot.goal: equals the start")
    return a, b


def _intersection(p0, p1, a, b) -> tuple[np.ndarray, float, float] | None:
    """Point where segment p0-p1 crosses line a-b: (point, fraction along p0-p1, along a-b in m)."""
    d1, d2 = p1 - p0, b - a
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < 1e-9:
        return None
    r = a - p0
    t = (r[0] * d2[1] - r[1] * d2[0]) / den
    if not 0.0 <= t <= 1.0:
        return None
    point = p0 + t * d1
    s = float(np.dot(point - a, d2 / np.linalg.norm(d2)))
    return point, float(t), s


def crossing_plan(scenario: Scenario, seed: int) -> CrossingPlan:
    """The person's walk of ``seed``: speed, lead, start and end (deterministic in the seed).

    The scenario's crossing person walks from its ``start`` to its last waypoint; the start moves
    by :data:`START_X_JITTER` and the end by :data:`END_X_JITTER` across the walk (this sets the
    crossing angle), the speed is uniform in :data:`SPEED_RANGE`, the lead in :data:`LEAD_RANGE`.
    """
    person = _crosser(scenario)
    rng = np.random.default_rng([int(seed), 0x4E4156])
    start = np.asarray(person.start[:2], dtype=float)
    end = np.asarray(person.waypoints[-1].xy, dtype=float)
    along = (end - start) / max(np.linalg.norm(end - start), 1e-9)
    across = np.array([-along[1], along[0]])
    a, b = _path_line(scenario)
    travel = (b - a) / np.linalg.norm(b - a)
    # Jitter "across" in the robot's direction of travel, so positive means downstream.
    sign = 1.0 if float(np.dot(across, travel)) >= 0.0 else -1.0
    speed = float(rng.uniform(*SPEED_RANGE))
    lead = float(rng.uniform(*LEAD_RANGE))
    start_j = start + sign * float(rng.uniform(*START_X_JITTER)) * across
    end_j = end + sign * float(rng.uniform(*END_X_JITTER)) * across
    d = end_j - start_j
    # Angle off the perpendicular to the robot's path, positive downstream.
    angle = math.degrees(math.atan2(float(np.dot(d, travel)), abs(float(travel[0] * d[1] - travel[1] * d[0]))))
    return CrossingPlan(int(seed), speed, lead, (float(start_j[0]), float(start_j[1])),
                        (float(end_j[0]), float(end_j[1])), angle)


def _step_out_distance(scenario: Scenario, start: np.ndarray, end: np.ndarray) -> float:
    """Distance along the walk from its start to where the person leaves the occluder's shadow:
    the first crossing of an occluder's line (extended by nothing: the occluder's own segment or
    the wall it continues), else the point 1.5 m before the robot's path."""
    a, b = _path_line(scenario)
    cross = _intersection(start, end, a, b)
    length = float(np.linalg.norm(end - start))
    best = None
    for wall in scenario.walls:
        (x0, y0), (x1, y1) = wall.start, wall.end
        w0, w1 = np.array([x0, y0], float), np.array([x1, y1], float)
        d = w1 - w0
        n = np.linalg.norm(d)
        if n < 1e-9:
            continue
        # The wall's line, extended: the walk leaves the passage where it crosses the line of the
        # occluding wall that faces the robot's path (offset by half the wall thickness).
        if not wall.occluder:
            continue
        normal = np.array([-d[1], d[0]]) / n
        side = float(np.dot(a - w0, normal))
        offset = math.copysign(0.5 * wall.thickness, side)
        hit = _intersection(start, end, w0 + offset * normal - 50 * d / n,
                            w1 + offset * normal + 50 * d / n)
        if hit is None:
            continue
        dist = hit[1] * length
        if cross is not None and dist > cross[1] * length:
            continue
        best = dist if best is None else min(best, dist)
    if best is None:
        best = max((cross[1] * length if cross else 0.5 * length) - 1.5, 0.0)
    return best


def _walk_time(distance: float, speed: float, accel: float = 1.5) -> float:
    """Time to walk ``distance`` from standstill at ``accel`` up to ``speed``."""
    ramp = speed * speed / (2.0 * accel)
    if distance <= ramp:
        return math.sqrt(2.0 * distance / accel)
    return speed / accel + (distance - ramp) / speed


def scenario_with_crossing(scenario: Scenario, plan: CrossingPlan,
                           timeline: np.ndarray, robot: str | None = None) -> Scenario:
    """The scenario with the crossing person walking ``plan``, timed against ``timeline``.

    Args:
        scenario: The base scenario.
        plan: The seed's walk.
        timeline: ``(N, 3)`` rows ``(t, x, y)`` of the robot's ground-truth trajectory in the
            same seed without a person.
        robot: Robot model to put into the scenario (default: the scenario's).

    The start time is chosen so that the person steps out when the robot of ``timeline`` is
    ``plan.lead`` metres before the crossing point (along its path).
    """
    person = _crosser(scenario)
    start = np.asarray(plan.start_xy)
    end = np.asarray(plan.end_xy)
    a, b = _path_line(scenario)
    cross = _intersection(start, end, a, b)
    if cross is None:
        raise UserError(f"{scenario.source or scenario.name}: people.{person.person_id}: the "
                        "walk does not cross the robot's path from start to goal")
    s_cross = cross[2]
    travel = (b - a) / np.linalg.norm(b - a)
    s_robot = (timeline[:, 1:3] - a) @ travel
    target = s_cross - plan.lead
    idx = np.nonzero(s_robot >= target)[0]
    t_step_out = float(timeline[idx[0], 0]) if len(idx) else float(timeline[-1, 0])
    d_out = _step_out_distance(scenario, start, end)
    start_time = max(t_step_out - _walk_time(d_out, plan.speed), 0.0)
    heading = math.atan2(end[1] - start[1], end[0] - start[0])
    crosser = dataclasses.replace(
        person, start=(float(start[0]), float(start[1]), heading),
        waypoints=(WaypointSpec((float(end[0]), float(end[1])), plan.speed, 0.0),),
        start_time=start_time, loop=False)
    people = tuple(crosser if p.person_id == person.person_id else p for p in scenario.people)
    out = dataclasses.replace(scenario, people=people)
    if robot is not None:
        out = dataclasses.replace(out, robot=dataclasses.replace(out.robot, model=robot))
    return out


def scenario_without_people(scenario: Scenario, robot: str | None = None) -> Scenario:
    """The scenario with nobody in it (the reference run)."""
    out = dataclasses.replace(scenario, people=())
    if robot is not None:
        out = dataclasses.replace(out, robot=dataclasses.replace(out.robot, model=robot))
    return out


# ---- one run -------------------------------------------------------------------------------
def run_corner(scenario: Scenario, config: Config, *, anticipation: bool, seed: int,
               arm: str | None = None, max_time: float | None = None, guard: bool = True) -> RunRecord:
    """Runs the robot from its start to ``scenario.robot.goal``; ground-truth metrics.

    Args:
        scenario: The scenario (its robot model, people and goal are used as they are).
        config: The config.
        anticipation: Run Algorithm 1 (:class:`ProjectPredictedPersons`) beside the navigation.
        seed: World seed (sensor noise, odometry drift).
        arm: Label of the record (default from ``anticipation``, ``guard`` and whether people exist).
        max_time: Simulated time limit, s (default: the scenario's).
        guard: The speed-and-separation guard on (``separation.enabled``).
    """

    if arm is None:
        arm = "no_person" if not scenario.people else ("anticipation" if anticipation else "baseline")
        arm += "" if guard or not scenario.people else GUARD_OFF
    config = dataclasses.replace(config, separation=dataclasses.replace(config.separation, enabled=guard))
    goal = np.asarray(scenario.robot.goal, dtype=float)
    w0 = time.perf_counter()
    lab = build_lab(scenario, config, seed=seed, cocarrier=False)
    try:
        radius = float(lab.robot.footprint_radius)
        clearance = ClearanceMonitor(radius)
        path = PathMonitor()
        timeline: list[tuple[float, float, float]] = []
        people = list(lab.world.people.values())

        def sample(dt: float) -> None:
            pose = lab.robot.ground_truth_pose()
            path.update(pose)
            timeline.append((lab.world.time, float(pose[0]), float(pose[1])))
            if people:
                clearance.update(pose[:2], [p.keypoints() for p in people])

        lab.world.add_step_hook(sample, rate=SAMPLE_RATE)
        tree = load_builtin("corner_run", config, anticipation=anticipation)
        runner = MissionRunner(tree, lab.robot, config, {Keys.NAV_GOAL: goal.copy()})
        t0 = lab.robot.now()
        result = runner.run(max_time if max_time is not None else scenario.time_s)
        sim_time = lab.robot.now() - t0
        reached = result.status == "success"
        return RunRecord(
            robot=scenario.robot.model, arm=arm, seed=int(seed), status=result.status,
            reached=reached, time_to_goal_s=float(sim_time) if reached else math.nan,
            path_length_m=float(path.length), clearance_m=float(clearance.min_clearance),
            collisions=int(clearance.collisions), wall_time_s=time.perf_counter() - w0,
            separation_limited_s=float(result.separation_limited_s),
            separation_stops=int(result.separation_stops), timeline=timeline)
    finally:
        lab.close()


# ---- the experiment ------------------------------------------------------------------------
def bench_config(path: str | None) -> Config:
    """Defaults, then :data:`NAV_BENCH_OVERRIDES`, then the ``--config`` file."""
    base = apply_overrides(Config(), NAV_BENCH_OVERRIDES, "anticipate.experiments.nav")
    return load_config(path, base=base) if path else base


def summarise_runs(records: list[RunRecord]) -> dict[str, float]:
    """The flat ``metrics`` (and a few more) from the person runs."""
    metrics: dict[str, float] = {}
    for robot in ROBOTS:
        for arm in ALL_ARMS:
            rs = [r for r in records if r.robot == robot and r.arm == arm]
            key = f"{robot}_{arm}"
            clear = np.array([r.clearance_m for r in rs], dtype=float)
            clear = clear[np.isfinite(clear)]
            ratios = np.array([r.time_ratio for r in rs], dtype=float)
            finite_ratios = ratios[np.isfinite(ratios)]
            times = np.array([r.time_to_goal_s for r in rs], dtype=float)
            times = times[np.isfinite(times)]
            lengths = np.array([r.path_length_m for r in rs], dtype=float)
            nan = math.nan
            metrics[f"{key}_clearance_mean_m"] = float(clear.mean()) if clear.size else nan
            metrics[f"{key}_clearance_worst_m"] = float(clear.min()) if clear.size else nan
            metrics[f"{key}_collisions"] = float(sum(r.collisions for r in rs))
            metrics[f"{key}_runs_with_collision"] = float(sum(r.collisions > 0 for r in rs))
            # A run that did not reach the goal has no finite ratio: the max is then infinite
            # (written as null), never hidden.
            if rs and len(finite_ratios) < len(rs):
                metrics[f"{key}_time_ratio_max"] = math.inf
            else:
                metrics[f"{key}_time_ratio_max"] = float(finite_ratios.max()) if finite_ratios.size else nan
            metrics[f"{key}_runs"] = float(len(rs))
            metrics[f"{key}_time_ratio_mean"] = float(finite_ratios.mean()) if finite_ratios.size else nan
            metrics[f"{key}_time_to_goal_mean_s"] = float(times.mean()) if times.size else nan
            metrics[f"{key}_path_length_mean_m"] = float(lengths.mean()) if lengths.size else nan
            metrics[f"{key}_reached"] = float(sum(r.reached for r in rs))
            limited = np.array([r.separation_limited_s for r in rs], dtype=float)
            metrics[f"{key}_separation_limited_mean_s"] = float(limited.mean()) if limited.size else nan
            metrics[f"{key}_separation_stops"] = float(sum(r.separation_stops for r in rs))
    return metrics


def _table(metrics: dict[str, float], suffix: str = "") -> str:
    """The table of the arms with the guard (``suffix`` "") or without it (:data:`GUARD_OFF`)."""
    cols = [(robot, arm + suffix) for robot in ROBOTS for arm in ARMS]
    header = ["", *[f"{robot} {'antic.' if arm.startswith('anticipation') else 'baseline'}"
                    for robot, arm in cols]]
    rows: list[list[object]] = [
        ["clearance avg. [m]", *[metrics[f"{r}_{a}_clearance_mean_m"] for r, a in cols]],
        ["clearance worst [m]", *[metrics[f"{r}_{a}_clearance_worst_m"] for r, a in cols]],
        ["collisions", *[int(metrics[f"{r}_{a}_collisions"]) for r, a in cols]],
        ["runs with a collision", *[int(metrics[f"{r}_{a}_runs_with_collision"]) for r, a in cols]],
        ["time ratio avg.", *[metrics[f"{r}_{a}_time_ratio_mean"] for r, a in cols]],
        ["time ratio max", *[metrics[f"{r}_{a}_time_ratio_max"] for r, a in cols]],
        ["path length avg. [m]", *[metrics[f"{r}_{a}_path_length_mean_m"] for r, a in cols]],
        ["reached / runs", *[f"{int(metrics[f'{r}_{a}_reached'])}/{int(metrics[f'{r}_{a}_runs'])}"
                             for r, a in cols]],
        ["guard limited avg. [s]", *[metrics[f"{r}_{a}_separation_limited_mean_s"] for r, a in cols]],
        ["guard stops", *[int(metrics[f"{r}_{a}_separation_stops"]) for r, a in cols]],
    ]
    return format_table(header, rows)


def run_seed(scenario_ref: str, config_path: str | None, robot: str,
             seed: int) -> tuple[dict, list[RunRecord], str]:
    """The five runs of one robot and seed: alone, then with anticipation and the baseline, each
    with the separation guard and without it.

    Takes the scenario's name or path and the config's path (not the objects), so that it runs
    in a worker process.

    Returns:
        ``(reference run as a dict, the records in :data:`ALL_ARMS` order, progress line)``; no
        records when the run without a person did not reach the goal.
    """
    scenario = load_scenario(scenario_ref)
    config = bench_config(config_path)
    plan = crossing_plan(scenario, seed)
    ref = run_corner(scenario_without_people(scenario, robot), config,
                     anticipation=True, seed=seed, arm="no_person")
    head = (f"{robot} seed {seed}: v={plan.speed:.2f} m/s lead={plan.lead:.2f} m "
            f"angle={plan.angle_deg:+.1f} deg")
    if not ref.reached:
        return ref.as_dict(), [], f"{head}: the run without a person did not reach the goal " \
                                   f"({ref.status}); skipped"
    crossing = scenario_with_crossing(scenario, plan, np.asarray(ref.timeline, dtype=float), robot)
    start_time = _crosser(crossing).start_time
    records, parts = [], [f"{head}; alone {ref.time_to_goal_s:.1f} s"]
    for arm in ALL_ARMS:
        rec = run_corner(crossing, config, anticipation=arm.startswith("anticipation"), seed=seed, arm=arm,
                         guard=not arm.endswith(GUARD_OFF))
        rec.time_ratio = rec.time_to_goal_s / ref.time_to_goal_s if rec.reached else math.inf
        rec.person_speed_mps = plan.speed
        rec.person_lead_m = plan.lead
        rec.crossing_angle_deg = plan.angle_deg
        rec.person_start_time_s = start_time
        rec.timeline = []
        records.append(rec)
        parts.append(f"{arm} clearance {rec.clearance_m:.2f} m, {rec.collisions} coll., "
                     f"{rec.time_to_goal_s:.1f} s ({rec.status}), guard {rec.separation_limited_s:.1f} s")
    ref_dict = ref.as_dict()
    return ref_dict, records, "; ".join(parts)


def run_case(spec: RunSpec) -> RunResult:
    """One case of the bench (in a worker): :func:`run_seed` for the spec's robot and seed."""
    ref, records, line = run_seed(spec.scenario, spec.params.get("config"), spec.arm, spec.seed)
    sim = sum(float(r.time_to_goal_s) for r in records if math.isfinite(r.time_to_goal_s))
    if math.isfinite(float(ref.get("time_to_goal_s") or math.nan)):
        sim += float(ref["time_to_goal_s"])
    full = [{k: v for k, v in dataclasses.asdict(r).items() if k != "timeline"} for r in records]
    return RunResult({"reference": ref, "runs": full}, sim_time_s=sim, line=line)


def run(args: Any) -> dict:
    """The ``bench nav`` command (``args``: runs, out, scenario, config, seed and the runner's
    options, :func:`anticipate.experiments.runner.executor_from_args`)."""
    runs = int(args.runs) if getattr(args, "runs", None) else DEFAULT_RUNS
    first_seed = int(getattr(args, "seed", 0) or 0)
    scenario_ref = getattr(args, "scenario", None) or "corner"
    config_path = getattr(args, "config", None)
    scenario = load_scenario(scenario_ref)     # bad input fails here, before any worker starts
    _crosser(scenario)
    _path_line(scenario)
    config = bench_config(config_path)
    config_sha = canonical_sha256(config)
    specs = [RunSpec("nav", "anticipate.experiments.nav:run_case", scenario_ref, seed, robot, config_sha,
                     {"config": config_path})
             for robot in ROBOTS for seed in range(first_seed, first_seed + runs)]
    specs = select_subset(specs, parse_subset(getattr(args, "runs_subset", None)))
    executor = executor_from_args(args)
    progress(f"bench nav: {len(specs)} robot x seed cases, {1 + len(ALL_ARMS)} runs each, "
             f"{executor.name} executor")
    w0 = time.perf_counter()
    header = provenance("anticipate.bench", scenario=scenario, scenario_name=scenario.name, config=config,
                        seed=first_seed)
    outcomes = execute_runs("nav", specs, executor, args.out, resume=bool(getattr(args, "resume", False)),
                            header=header)
    records: list[RunRecord] = []
    references: list[dict] = []
    failed = []
    for outcome in outcomes:
        if outcome.status != "done" or outcome.record is None:
            failed.append({"robot": outcome.spec.arm, "seed": outcome.spec.seed, "status": outcome.status,
                           "error": outcome.error})
            continue
        references.append(outcome.record["reference"])
        records += [RunRecord(**r) for r in outcome.record["runs"]]
    metrics = summarise_runs(records)
    metrics["cases_failed"] = float(len(failed))
    print("Navigation past an occluding corner (ground truth; clearance = distance to the nearest "
          "keypoint - robot radius), with the speed-and-separation guard")
    print(_table(metrics))
    print("The same without the guard (separation.enabled: false)")
    print(_table(metrics, GUARD_OFF))
    return write_bench_json(getattr(args, "out", None), "nav", metrics,
                            scenario=scenario.name, config=config, seed=first_seed, scenario_data=scenario,
                            runs_per_condition=runs, first_seed=first_seed,
                            wall_time_s=round(time.perf_counter() - w0, 1), executor=executor.name,
                            runs_file=str(runs_path(args.out)), config_overrides=NAV_BENCH_OVERRIDES,
                            runs=[r.as_dict() for r in records], references=references, failed_cases=failed)
