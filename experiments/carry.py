"""``anticipate bench carry``: collaborative carrying of a table (paper Sec. IV-B, Table II).

For each co-carrier subject (:data:`anticipate.cocarrier_params.SUBJECTS`: ``subject_1``,
``subject_2``) and each seed, the ``carry`` scenario is run twice on the PyBullet backend of
:func:`anticipate.sim.lab.build_lab`, with the table task of the mission
(the built-in tree ``carry_experiment``, ``trees/xml/carry_experiment.xml``):

- ``anticipation``: wait for the person, Alg. 2 pickup anticipation while driving, align and
  perceive, grasp (real grippers), compliance, Alg. 3 with the goal term and the direct
  approach, place, update the layout; the co-carrier hands the final approach over to the robot;
- ``baseline``: the touchscreen entry (table and side after ``baseline.touchscreen_delay``),
  Alg. 3 without the goal term; the co-carrier sets the table down where it judges the slot.

The co-carrier's parameters are the fixed presets; nothing of the person is tuned here. The seed
varies the person's choices (side switches, hesitation, target imprecision) and the sensor noise.

Metrics (SPEC section 9) from GROUND TRUTH only:

- ``table_trans_m`` / ``table_yaw_deg``: the table's final pose against its slot (yaw with the
  table's 180 degree symmetry);
- ``robot_trans_m``: the robot's true pose, when the carry ended, against the goal pose it
  aimed for (``/task/place_goal``: the pose that puts the table on the slot; as the paper);
- ``duration_s``: from the task start to the table placed (the layout updated after the release).

Means are over the placed runs; ``ARM_placed_fraction`` counts every run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import py_trees

from anticipate.app.metrics import placement_error, summarise
from anticipate.app.provenance import canonical_sha256, provenance
from anticipate.app.runner import MissionRunner
from anticipate.behaviors.common import Keys
from anticipate.cocarrier_params import cocarrier_params
from anticipate.config import Config, apply_overrides, load_config
from anticipate.experiments.common import format_table, progress, write_bench_json
from anticipate.experiments.runner import execute_runs, executor_from_args
from anticipate.experiments.runs import RunOutcome, RunResult, RunSpec, parse_subset, runs_path, select_subset
from anticipate.scenario import load_scenario
from anticipate.scenario_specs import Scenario
from anticipate.scene import ObjectClass
from anticipate.sim.lab import build_lab
from anticipate.trees.builtin import load_builtin
from anticipate.trees.mission import mission_blackboard

__all__ = [
    "ARMS",
    "SUBJECT_NAMES",
    "DEFAULT_RUNS",
    "CARRY_BENCH_OVERRIDES",
    "CarryRecord",
    "run_carry_trial",
    "bench_config",
    "summarise_records",
    "format_carry_table",
    "carry_runs",
    "run_case",
    "record_of",
    "run",
]

ARMS = ("anticipation", "baseline")
SUBJECT_NAMES = ("subject_1", "subject_2")
DEFAULT_RUNS = 10
"""Runs per subject and arm."""

CARRY_BENCH_OVERRIDES: dict[str, Any] = {
    "carry": {"tau_goal": 0.008, "tau_goal_yaw": math.radians(0.3)},
}
"""Config overrides of the experiment (applied before a ``--config`` file): the robot's final
direct approach stops within 8 mm and 0.3 degrees of its goal (defaults: 2 cm, 1 degree), for the
placement precision the experiment measures. Nothing of the co-carrier is changed."""


@dataclass
class CarryRecord:
    """One run of the carrying experiment (ground-truth metrics)."""

    arm: str
    subject: str
    seed: int
    status: str
    failure: str | None
    placed: bool
    table_trans_m: float = math.nan
    table_yaw_deg: float = math.nan
    robot_trans_m: float = math.nan
    robot_yaw_deg: float = math.nan
    duration_s: float = math.nan
    carry_end_s: float = math.nan
    sim_time_s: float = math.nan
    wall_time_s: float = math.nan
    slot: str | None = None
    table: str | None = None
    cocarrier_events: list = field(default_factory=list)
    events: list = field(default_factory=list)

    def as_dict(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float):
                d[k] = round(v, 5) if math.isfinite(v) else None
        return d


def bench_config(path: str | None) -> Config:
    """Defaults, then :data:`CARRY_BENCH_OVERRIDES`, then the ``--config`` file."""
    base = apply_overrides(Config(), CARRY_BENCH_OVERRIDES, "anticipate.experiments.carry")
    return load_config(path, base=base) if path else base


class _CarryWatch:
    """World step hook: the robot's true pose and the time when the compliant carry ends."""

    def __init__(self, lab) -> None:
        self.lab = lab
        self.was_compliant = False
        self.end_time: float | None = None
        self.end_pose: np.ndarray | None = None
        self.goal: np.ndarray | None = None
        lab.world.add_step_hook(self.step)

    def step(self, dt: float) -> None:
        compliant = bool(self.lab.robot.compliance_enabled())
        if self.was_compliant and not compliant:
            self.end_time = float(self.lab.world.time)
            self.end_pose = np.asarray(self.lab.robot.ground_truth_pose(), dtype=float)[:3].copy()
            goal = py_trees.blackboard.Blackboard.storage.get(Keys.PLACE_GOAL)
            self.goal = None if goal is None else np.asarray(goal, dtype=float).copy()
        self.was_compliant = compliant


def run_carry_trial(scenario: Scenario | str, config: Config | None = None, *, arm: str = "anticipation",
                    subject: str | dict = "subject_1", seed: int = 0, max_time: float | None = None,
                    cocarrier_overrides: dict | None = None,
                    on_event: Callable[[str], None] | None = None,
                    record_path: str | None = None) -> CarryRecord:
    """One run of the table task with the simulated co-carrier; ground-truth metrics.

    Args:
        scenario: The scenario (or its name/path); its first table slot is the target.
        config: The config (default: :func:`bench_config` without a file).
        arm: ``anticipation`` or ``baseline`` (the tree and the co-carrier's mode).
        subject: A co-carrier preset name, or a parameter mapping (``{"subject": ..., ...}``).
        seed: World seed (the person's choices, sensor noise, odometry drift).
        max_time: Simulated time limit, s (default: the scenario's ``limits.time_s``).
        cocarrier_overrides: Extra co-carrier parameters (e.g. ``let_go_at`` for the fault test).
        on_event: Called with each progress line of the runner.
        record_path: Write the runner's tick recording (JSON lines) here.
    """

    if arm not in ARMS:
        raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    config = config or bench_config(None)
    limit = float(max_time) if max_time is not None else float(scenario.time_s)
    params = cocarrier_params(subject, where="bench carry", mode=arm, **(cocarrier_overrides or {}))
    label = subject if isinstance(subject, str) else str(params.subject or "custom")
    anticipation = arm == "anticipation"
    w0 = time.perf_counter()
    lab = build_lab(scenario, config, seed=seed, cocarrier_mode=arm, cocarrier_params=params)
    try:
        lab.wait_for_perception()
        watch = _CarryWatch(lab)
        areas = scenario.areas()
        root = load_builtin("carry_experiment", config, anticipation=anticipation)
        bb = mission_blackboard(scenario.layout(), areas.get("table_pickup"), areas.get("chair_pickup"))
        events: list[str] = []

        def event(line: str) -> None:
            events.append(line)
            if on_event is not None:
                on_event(line)

        t0 = lab.robot.now()
        with MissionRunner(root, lab.robot, config, bb, record_path=record_path,
                           on_event=event) as runner:
            result = runner.run(limit)
        table_records = [p for p in result.placements if p.get("class") in (None, "table")]
        rec = CarryRecord(arm, label, int(seed), result.status, result.failure,
                          placed=bool(table_records) and result.status == "success",
                          sim_time_s=float(result.sim_time),
                          wall_time_s=time.perf_counter() - w0, events=events)
        slots = {s.slot_id: s for s in scenario.layout().of_class(ObjectClass.TABLE)}
        table_ids = [f.object_id for f in scenario.furniture if f.cls == "table"]
        placement = table_records[0] if table_records else None
        rec.table = placement.get("object") if placement else (table_ids[0] if table_ids else None)
        slot = slots.get(str(placement.get("id"))) if placement else None
        if slot is None and slots and rec.table in lab.world.object_bodies:
            pose = lab.world.object_pose(rec.table)
            slot = min(slots.values(), key=lambda s: math.hypot(s.x - pose[0], s.y - pose[1]))
        rec.slot = slot.slot_id if slot is not None else None
        if slot is not None and rec.table in lab.world.object_bodies:
            rec.table_trans_m, rec.table_yaw_deg = placement_error(
                lab.world.object_pose(rec.table), (slot.x, slot.y, slot.theta), symmetry=2)
        if placement is not None and placement.get("time") is not None:
            rec.duration_s = float(placement["time"]) - t0
        if watch.end_time is not None:
            rec.carry_end_s = watch.end_time - t0
            if watch.goal is not None and watch.goal.shape == (3,):
                rec.robot_trans_m, rec.robot_yaw_deg = placement_error(watch.end_pose, watch.goal)
        if lab.cocarrier is not None:
            rec.cocarrier_events = [
                {"time": round(e.time, 3), "name": e.name} for e in lab.cocarrier.events]
        return rec
    finally:
        lab.close()


def _stats(records: list[CarryRecord], attr: str) -> dict[str, float]:
    return summarise([getattr(r, attr) for r in records if r.placed])


def summarise_records(records: list[CarryRecord]) -> dict[str, float]:
    """The flat ``metrics`` of SPEC section 10 (and sd, max and per-subject figures beside)."""
    metrics: dict[str, float] = {}
    for arm in ARMS:
        rs = [r for r in records if r.arm == arm]
        n = len(rs)
        metrics[f"{arm}_table_trans_mean_m"] = _stats(rs, "table_trans_m")["mean"]
        metrics[f"{arm}_table_yaw_mean_deg"] = _stats(rs, "table_yaw_deg")["mean"]
        metrics[f"{arm}_robot_trans_mean_m"] = _stats(rs, "robot_trans_m")["mean"]
        metrics[f"{arm}_duration_mean_s"] = _stats(rs, "duration_s")["mean"]
        metrics[f"{arm}_placed_fraction"] = (sum(r.placed for r in rs) / n) if n else math.nan
        metrics[f"{arm}_runs"] = float(n)
    a, b = metrics["anticipation_duration_mean_s"], metrics["baseline_duration_mean_s"]
    metrics["duration_ratio"] = a / b if (math.isfinite(a) and math.isfinite(b) and b > 0) else math.nan
    return metrics


def _subject_label(subject: str) -> str:
    return "S" + subject.rsplit("_", 1)[-1] if subject.startswith("subject_") else subject


def _pm(records: list[CarryRecord], attr: str, digits: int) -> str:
    s = _stats(records, attr)
    if s["n"] == 0:
        return "n/a"
    return f"{s['mean']:.{digits}f} +- {s['sd']:.{digits}f}"


def format_carry_table(records: list[CarryRecord]) -> str:
    """A table shaped like the paper's Table II: mean +- sd per method and subject."""
    header = ["method", "subject", "table trans (m)", "yaw (deg)", "robot trans (m)",
              "duration (s)", "placed"]
    rows = []
    subjects = list(dict.fromkeys(r.subject for r in records))
    for arm in ARMS:
        for subject in subjects:
            rs = [r for r in records if r.arm == arm and r.subject == subject]
            if not rs:
                continue
            rows.append([arm, _subject_label(subject), _pm(rs, "table_trans_m", 3),
                         _pm(rs, "table_yaw_deg", 2), _pm(rs, "robot_trans_m", 3),
                         _pm(rs, "duration_s", 1), f"{sum(r.placed for r in rs)}/{len(rs)}"])
    return format_table(header, rows)


def _subject_metrics(records: list[CarryRecord]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for arm in ARMS:
        for subject in dict.fromkeys(r.subject for r in records):
            rs = [r for r in records if r.arm == arm and r.subject == subject]
            if rs:
                out[f"{arm}_{subject}"] = {
                    attr: _stats(rs, attr) for attr in
                    ("table_trans_m", "table_yaw_deg", "robot_trans_m", "duration_s")}
                out[f"{arm}_{subject}"]["placed"] = {"n": sum(r.placed for r in rs), "runs": len(rs)}
    return out


def carry_runs(args: Any) -> tuple[Scenario, Config, list[RunSpec]]:
    """The bench's runs in summary order (subject, seed, arm), validated before any starts."""
    runs = int(args.runs) if getattr(args, "runs", None) else DEFAULT_RUNS
    first_seed = int(getattr(args, "seed", 0) or 0)
    scenario_ref = getattr(args, "scenario", None) or "carry"
    config_path = getattr(args, "config", None)
    scenario = load_scenario(scenario_ref)
    config = bench_config(config_path)
    config_sha = canonical_sha256(config)
    specs = [RunSpec("carry", "anticipate.experiments.carry:run_case", scenario_ref, seed, arm, config_sha,
                     {"subject": subject, "config": config_path})
             for subject in SUBJECT_NAMES for seed in range(first_seed, first_seed + runs) for arm in ARMS]
    return scenario, config, specs


def run_case(spec: RunSpec) -> RunResult:
    """One run of the bench (in a worker): the scenario and config are read again from their
    files, as the driver read them."""
    rec = run_carry_trial(spec.scenario, bench_config(spec.params.get("config")), arm=spec.arm,
                          subject=str(spec.params["subject"]), seed=spec.seed)
    line = (f"{rec.arm} {_subject_label(rec.subject)} seed {rec.seed}: {rec.status}; table "
            f"{_cm(rec.table_trans_m)} cm, {_num(rec.table_yaw_deg, 2)} deg; robot {_cm(rec.robot_trans_m)} cm; "
            f"{_num(rec.duration_s, 1)} s")
    sim = rec.sim_time_s if math.isfinite(rec.sim_time_s) else 0.0
    return RunResult(asdict(rec), sim_time_s=sim, line=line)


def record_of(outcome: RunOutcome) -> CarryRecord:
    """The run's record; a run that failed or crashed is a run that placed nothing."""
    if outcome.status == "done" and outcome.record is not None:
        return CarryRecord(**outcome.record)
    spec = outcome.spec
    reason = (outcome.error or "").strip().splitlines()
    return CarryRecord(spec.arm, str(spec.params["subject"]), spec.seed, outcome.status,
                       reason[-1] if reason else outcome.status, placed=False)


def run(args: Any) -> dict:
    """The ``bench carry`` command (``args``: runs, out, scenario, config, seed and the runner's
    options, :func:`anticipate.experiments.runner.executor_from_args`)."""
    scenario, config, specs = carry_runs(args)
    specs = select_subset(specs, parse_subset(getattr(args, "runs_subset", None)))
    executor = executor_from_args(args)
    w0 = time.perf_counter()
    progress(f"bench carry: {len(specs)} runs with the {executor.name} executor")
    header = provenance("anticipate.bench", scenario=scenario, scenario_name=scenario.name, config=config,
                        seed=specs[0].seed if specs else None)
    outcomes = execute_runs("carry", specs, executor, args.out, resume=bool(getattr(args, "resume", False)),
                            header=header)
    records = [record_of(o) for o in outcomes]
    metrics = summarise_records(records)
    print(format_carry_table(records))
    print(f"duration ratio (anticipation / baseline): {_num(metrics['duration_ratio'], 3)}; "
          f"wall {time.perf_counter() - w0:.0f} s")
    runs = int(args.runs) if getattr(args, "runs", None) else DEFAULT_RUNS
    return write_bench_json(
        args.out, "carry", metrics, scenario=scenario.name, config=config,
        seed=specs[0].seed if specs else None, scenario_data=scenario, runs_per_condition=runs,
        first_seed=int(getattr(args, "seed", 0) or 0), subjects=list(SUBJECT_NAMES),
        per_subject=_subject_metrics(records),
        targets={"anticipation_table_trans_mean_m": 0.03, "anticipation_table_yaw_mean_deg": 0.5,
                 "duration_ratio": 0.8, "anticipation_placed_fraction": 1.0},
        wall_time_s=round(time.perf_counter() - w0, 1), executor=executor.name,
        runs_file=str(runs_path(args.out)), records=[r.as_dict() for r in records])


def _cm(v: float) -> str:
    return f"{100 * v:.1f}" if math.isfinite(v) else "n/a"


def _num(v: float, digits: int) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "n/a"
