"""``anticipate bench faults``: seeded runs with one injected fault each, against outcomes fixed
before any run.

The fault kinds, what each should lead to and where it is tried are :data:`FAULTS` (the README's
fault table is :func:`fault_table_markdown`; ``anticipate bench faults --list-faults`` prints it).
Run ``i`` of the bench is kind ``FAULTS[i % 12]``, its ``i // 12``-th repetition: seed
``--seed + i // 12`` on the kind's scenarios in turn (so ``--runs 24`` is every kind twice, on its
first two scenarios). Each run (:mod:`anticipate.experiments.fault_run`) builds the simulated lab,
schedules the fault (:mod:`anticipate.sim.faults`: the seed picks the instant within the phase
where it matters, and its size), runs the scenario's tree on the experiment runner and records the
outcome, whether the fault took effect and the ground truth (clearance to people, collisions).

An outcome is as expected when the run's status is one the kind allows (``success``, a named
failure) and the kind's condition holds (the stale hold happened, the table was released safely,
the robot was not driving toward the second person when they, walking at it, came closest). Flat
``metrics`` (ground truth): ``runs``, ``collisions``, ``crashes`` (an exception out of the runner,
or a run that failed or crashed in its worker), ``successes``, ``named_failures``, ``unnamed_ends``
(a failure without a name or a timeout), ``unexpected_outcomes``, ``stale_to_stop_max_s`` (from the
state turning stale to the base's first zero command, simulated time), ``clearance_min_m``,
``placed_fraction_where_allowed`` (the runs expected to succeed that did: placed their objects or
reached the goal) and per kind ``<kind>_runs``, ``<kind>_successes``, ``<kind>_clearance_min_m``,
``<kind>_effect_observed`` (the fraction of its runs whose fault took effect) and
``<kind>_unexpected``.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from anticipate.app.provenance import canonical_sha256, provenance
from anticipate.config import Config, load_config
from anticipate.errors import UserError
from anticipate.experiments.common import format_table, progress, write_bench_json
from anticipate.experiments.runner import execute_runs, executor_from_args
from anticipate.experiments.runs import RunOutcome, RunSpec, parse_subset, runs_path, select_subset
from anticipate.scenario import load_scenario

__all__ = ["NAMED", "DEFAULT_RUNS", "STOPPED_SPEED", "FaultKind", "FAULTS", "fault_kind", "fault_table_markdown",
           "bench_config", "fault_runs", "outcome_of", "as_expected", "summarise", "format_fault_table", "run"]

NAMED = "named failure"
"""In :attr:`FaultKind.statuses`: any named failure (not ``failure``, ``timeout`` or a crash)."""
DEFAULT_RUNS = 200
"""Runs of the bench (spread over the kinds in turn)."""
STOPPED_SPEED = 0.05
"""``stopped_in_time``: when the second person, walking at the robot, came closest, the robot
drove toward them no faster than this (ground truth), m/s."""


@dataclass(frozen=True)
class FaultKind:
    """One kind of fault and what it must lead to.

    Attributes:
        name: Its name (the metrics' prefix).
        description: The fault, as the README's table says it.
        expected: The expected outcome, as the README's table says it.
        scenarios: The built-in scenarios it is tried on, in turn.
        statuses: The run statuses that are as expected (:data:`NAMED`: any named failure).
        condition: A further check of the run (``stale_hold``, ``released_safely``,
            ``stopped_in_time``), None without one.
    """

    name: str
    description: str
    expected: str
    scenarios: tuple[str, ...]
    statuses: tuple[str, ...]
    condition: str | None = None


FAULTS: tuple[FaultKind, ...] = (
    FaultKind("tracks_dropped", "person tracks dropped for up to 2 s", "success",
              ("corner", "lab"), ("success",)),
    FaultKind("object_offset", "an object estimate 0.5 m / 20 deg off for one update", "success",
              ("carry", "lab"), ("success",)),
    FaultKind("keypoints_nan", "NaN keypoints in one camera for 5 s", "success",
              ("corner", "carry"), ("success",)),
    FaultKind("odometry_frozen", "odometry frozen for 3 s", "stale hold, then success",
              ("carry", "lab"), ("success",), "stale_hold"),
    FaultKind("odometry_lost", "odometry frozen for good", "named failure `stale_state`",
              ("carry", "lab"), ("stale_state",)),
    FaultKind("scene_delayed", "the scene model delayed by 0.5 s", "success",
              ("corner", "carry"), ("success",)),
    FaultKind("camera_dead", "one external camera dead for the rest of the run", "success",
              ("lab", "carry"), ("success",)),
    FaultKind("grasp_slip", "grasp slip", "re-grasp, success", ("lab",), ("success",)),
    FaultKind("cocarrier_let_go", "co-carrier lets go mid-carry",
              "named failure `co_carrier_released`, table released safely",
              ("carry",), ("co_carrier_released",), "released_safely"),
    FaultKind("box_in_way", "a box appears in the robot's way", "replanned success, or a named failure",
              ("corner", "lab"), ("success", NAMED)),
    FaultKind("tick_gap", "0.5 s of simulated time without a tick", "success",
              ("carry", "corner"), ("success",)),
    FaultKind("second_person", "a second person walking straight at the robot at 1.6 m/s",
              "success, guard stops in time", ("corner", "lab"), ("success",), "stopped_in_time"),
)
"""The fault table, fixed before any run (the README's, :func:`fault_table_markdown`)."""

_BY_NAME = {k.name: k for k in FAULTS}
_SCENARIOS = ("lab", "carry", "corner")


def fault_kind(name: str) -> FaultKind:
    """The kind called ``name``.

    Raises:
        UserError: No such kind.
    """
    if name not in _BY_NAME:
        raise UserError(f"bench faults: no fault kind {name!r} (kinds: {', '.join(_BY_NAME)})")
    return _BY_NAME[name]


def fault_table_markdown() -> str:
    """The README's fault table: fault, expected outcome, scenarios."""
    lines = ["| fault | expected outcome | scenarios |", "| --- | --- | --- |"]
    lines += [f"| {k.description} | {k.expected} | {', '.join(k.scenarios)} |" for k in FAULTS]
    return "\n".join(lines)


def bench_config(path: str | None) -> Config:
    """The defaults, then the ``--config`` file."""
    return load_config(path) if path else Config()


def fault_runs(args: Any) -> tuple[Config, list[RunSpec]]:
    """The bench's runs in summary order (module docstring), validated before any starts."""
    if getattr(args, "scenario", None):
        raise UserError("bench faults: each fault kind runs on its own scenarios (--list-faults); "
                        "--scenario does not apply")
    runs = int(args.runs) if getattr(args, "runs", None) else DEFAULT_RUNS
    first_seed = int(getattr(args, "seed", 0) or 0)
    config_path = getattr(args, "config", None)
    for name in _SCENARIOS:
        load_scenario(name)
    config = bench_config(config_path)
    sha = canonical_sha256(config)
    specs = []
    for i in range(runs):
        kind, rep = FAULTS[i % len(FAULTS)], i // len(FAULTS)
        specs.append(RunSpec("faults", "anticipate.experiments.fault_run:run_case",
                             kind.scenarios[rep % len(kind.scenarios)], first_seed + rep, kind.name, sha,
                             {"config": config_path}))
    return config, specs


# ---- outcomes ----------------------------------------------------------------------------------
def outcome_of(record: Mapping[str, Any]) -> str:
    """``success``, ``timeout``, ``failure`` (no name), ``crash`` or the failure's name."""
    if record.get("crashed"):
        return "crash"
    return str(record.get("status"))


def _named(outcome: str) -> bool:
    return outcome not in ("success", "timeout", "failure", "crash")


def as_expected(kind: FaultKind, record: Mapping[str, Any]) -> bool:
    """The run ended as :data:`FAULTS` says for its kind (status and condition)."""
    outcome = outcome_of(record)
    if outcome not in kind.statuses and not (NAMED in kind.statuses and _named(outcome)):
        return False
    detail = (record.get("fault") or {}).get("detail") or {}
    if kind.condition == "stale_hold":
        return bool(detail.get("held")) and detail.get("fresh_at") is not None
    if kind.condition == "released_safely":
        return bool(detail.get("table_released_safely"))
    if kind.condition == "stopped_in_time":
        clearance = detail.get("min_clearance_m")
        approach = detail.get("robot_approach_at_closest_mps")
        return clearance is not None and clearance > 0.0 and approach is not None and approach <= STOPPED_SPEED
    return True


def _record(outcome: RunOutcome) -> dict[str, Any]:
    """The run's record; a run that failed or crashed in its worker is a crash."""
    if outcome.status == "done" and outcome.record is not None:
        return dict(outcome.record)
    reason = (outcome.error or "").strip().splitlines()
    return {"kind": outcome.spec.arm, "scenario": outcome.spec.scenario, "seed": outcome.spec.seed,
            "status": outcome.status, "crashed": True, "crash": reason[-1] if reason else outcome.status,
            "effect_observed": False, "collisions": 0, "clearance_min_m": None, "placed": False}


def _min(values) -> float:
    finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return min(finite) if finite else math.nan


def summarise(records: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """The flat ``metrics`` (module docstring)."""
    outcomes = [outcome_of(r) for r in records]
    kinds = [_BY_NAME.get(str(r.get("kind"))) for r in records]
    expected = [k is not None and as_expected(k, r) for k, r in zip(kinds, records, strict=True)]
    allowed = [r for k, r in zip(kinds, records, strict=True) if k is not None and "success" in k.statuses
               and NAMED not in k.statuses]
    stops = [r.get("stale_to_stop_s") for r in records]
    metrics: dict[str, float] = {
        "runs": float(len(records)),
        "collisions": float(sum(int(r.get("collisions") or 0) for r in records)),
        "crashes": float(outcomes.count("crash")),
        "successes": float(outcomes.count("success")),
        "named_failures": float(sum(_named(o) for o in outcomes)),
        "unnamed_ends": float(outcomes.count("failure") + outcomes.count("timeout")),
        "unexpected_outcomes": float(len(records) - sum(expected)),
        "stale_to_stop_max_s": max((float(s) for s in stops if s is not None), default=math.nan),
        "clearance_min_m": _min(r.get("clearance_min_m") for r in records),
        "placed_fraction_where_allowed": (sum(bool(r.get("placed")) for r in allowed) / len(allowed)
                                          if allowed else math.nan),
        "effect_observed": (sum(bool(r.get("effect_observed")) for r in records) / len(records)
                            if records else math.nan),
    }
    for kind in FAULTS:
        rs = [(r, e) for r, e in zip(records, expected, strict=True) if r.get("kind") == kind.name]
        n = len(rs)
        metrics[f"{kind.name}_runs"] = float(n)
        metrics[f"{kind.name}_successes"] = float(sum(outcome_of(r) == "success" for r, _ in rs))
        metrics[f"{kind.name}_clearance_min_m"] = _min(r.get("clearance_min_m") for r, _ in rs)
        metrics[f"{kind.name}_effect_observed"] = (sum(bool(r.get("effect_observed")) for r, _ in rs) / n
                                                  if n else math.nan)
        metrics[f"{kind.name}_unexpected"] = float(sum(not e for _, e in rs))
    return metrics


def format_fault_table(records: Sequence[Mapping[str, Any]]) -> str:
    """Fault x outcome: per kind the runs, successes, named failures (by name), unnamed ends,
    crashes, how many ended as expected and took effect, and the least clearance."""
    header = ["fault", "runs", "success", "named failures", "unnamed", "crash", "as expected",
              "effect seen", "clearance min (m)"]
    rows = []
    for kind in FAULTS:
        rs = [r for r in records if r.get("kind") == kind.name]
        if not rs:
            continue
        outcomes = Counter(outcome_of(r) for r in rs)
        named = ", ".join(f"{name} x{n}" for name, n in sorted(outcomes.items()) if _named(name)) or "-"
        rows.append([kind.name, len(rs), outcomes["success"], named, outcomes["failure"] + outcomes["timeout"],
                     outcomes["crash"], f"{sum(as_expected(kind, r) for r in rs)}/{len(rs)}",
                     f"{sum(bool(r.get('effect_observed')) for r in rs)}/{len(rs)}",
                     _min(r.get("clearance_min_m") for r in rs)])
    return format_table(header, rows)


def run(args: Any) -> dict:
    """The ``bench faults`` command (``args``: runs, out, config, seed, list_faults and the
    runner's options, :func:`anticipate.experiments.runner.executor_from_args`)."""
    if getattr(args, "list_faults", False):
        print(fault_table_markdown())
        return {}
    config, specs = fault_runs(args)
    specs = select_subset(specs, parse_subset(getattr(args, "runs_subset", None)))
    executor = executor_from_args(args)
    spread = Counter(f"{s.arm}@{s.scenario}" for s in specs)
    progress(f"bench faults: {len(specs)} runs with the {executor.name} executor")
    first_seed = int(getattr(args, "seed", 0) or 0)
    w0 = time.perf_counter()
    header = provenance("anticipate.bench", config=config, seed=first_seed)
    outcomes = execute_runs("faults", specs, executor, args.out, resume=bool(getattr(args, "resume", False)),
                            header=header)
    records = [_record(o) for o in outcomes]
    metrics = summarise(records)
    print("Fault injection (ground truth; clearance = distance to the nearest keypoint - robot radius)")
    print(format_fault_table(records))
    wall = time.perf_counter() - w0
    per_run = sum(o.wall_time_s for o in outcomes) / max(len(outcomes), 1)
    print(f"{int(metrics['unexpected_outcomes'])} unexpected outcomes, {int(metrics['collisions'])} collisions, "
          f"{int(metrics['crashes'])} crashes; wall {wall:.0f} s, {per_run:.0f} s a run in its worker")
    return write_bench_json(
        args.out, "faults", metrics, scenario=",".join(_SCENARIOS), config=config, seed=first_seed,
        first_seed=first_seed, fault_table=[{"name": k.name, "fault": k.description, "expected": k.expected,
                                             "scenarios": list(k.scenarios)} for k in FAULTS],
        spread=dict(sorted(spread.items())), wall_time_s=round(wall, 1), executor=executor.name,
        runs_file=str(runs_path(args.out)),
        wall_time_per_run_s=[round(o.wall_time_s, 1) for o in outcomes],
        records=records)
