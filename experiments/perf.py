"""Performance figures of `anticipate bench perf` (and their budgets).

Each ``bench_*`` function returns a flat ``{name: number}`` dict for the ``metrics`` object: Alg. 1
and the table pipeline here, the tree's tick in :mod:`anticipate.experiments.profiling`, the
mission against the idle lab with the per-part split in :mod:`anticipate.experiments.perf_lab`
(:mod:`anticipate.experiments.perf_split`), the sensor network's scaling in
:mod:`anticipate.experiments.perf_scale`.
"""

from __future__ import annotations

import time

import numpy as np

from anticipate.config import Alg1Config, Config
from anticipate.control.anticipation import (
    anticipatory_cost_points,
    naive_anticipatory_cost_points,
)
from anticipate.experiments.common import format_table, progress, write_bench_json
from anticipate.experiments.perf_lab import bench_lab
from anticipate.experiments.perf_scale import CAMERA_COUNTS, PEOPLE_COUNTS, bench_sensor_scaling
from anticipate.experiments.profiling import bench_tick
from anticipate.perception.detector import SegmentationDetector
from anticipate.perception.tables import detect_tables
from anticipate.scenario import load_scenario
from anticipate.scene import NUM_KEYPOINTS, Person
from anticipate.sim.world import SimWorld

__all__ = ["DEFAULT_SECONDS", "QUICK_SECONDS", "SCALE_FRACTION", "BUDGETS", "MINIMA", "bench_alg1",
           "bench_table_view", "measured_seconds", "run"]


def _alg1_scene(num_persons: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    persons = []
    for i in range(num_persons):
        centre = np.array([rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0), 0.0])
        kp = centre + rng.normal(0.0, 0.15, size=(NUM_KEYPOINTS, 3))
        kp[:, 2] = np.linspace(0.1, 1.7, NUM_KEYPOINTS)
        persons.append(Person(track_id=i, keypoints=kp, velocity=rng.uniform(-1.2, 1.2, 3),
                              stamp=10.0))
    return persons


def bench_alg1(repeats: int = 200) -> dict:
    """Algorithm 1 for 10 persons x 17 keypoints x 9 steps (the budget case).

    Returns:
        ``alg1_median_ms``: median wall time of the vectorised function, ms;
        ``alg1_naive_ratio``: median time of the per-point loop over the vectorised one, measured
        in the same run; ``alg1_points``: size of the point cloud.
    """

    cfg = Alg1Config()
    persons = _alg1_scene(10)
    pose = np.array([0.5, -0.2, 0.3])
    repeats = max(int(repeats), 1)
    points = anticipatory_cost_points(persons, pose, cfg, now=10.0)  # warm-up
    fast = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        anticipatory_cost_points(persons, pose, cfg, now=10.0)
        fast.append(time.perf_counter() - t0)
    slow = []
    for _ in range(max(repeats // 10, 3)):
        t0 = time.perf_counter()
        naive_anticipatory_cost_points(persons, pose, cfg, now=10.0)
        slow.append(time.perf_counter() - t0)
    fast_med = float(np.median(fast))
    return {
        "alg1_median_ms": 1e3 * fast_med,
        "alg1_naive_ratio": float(np.median(slow)) / fast_med,
        "alg1_points": float(len(points)),
    }


def bench_table_view(scenario: str = "lab", repeats: int = 5, seed: int = 0) -> dict:
    """Edge-sensor table pose per table per 640x480 view, rendering excluded.

    Renders every external camera of ``scenario`` once, then times the table pipeline
    (:func:`anticipate.perception.tables.detect_tables`, ICP included) on each view ``repeats``
    times and divides by the number of tables it returned.

    Returns:
        ``table_ms_per_view`` (median over views and repeats, ms per table) and
        ``table_views`` (views that saw at least one table).
    """

    config = Config()
    scen = load_scenario(scenario)
    sizes = {f.object_id: f.size for f in scen.furniture}
    detector = SegmentationDetector(classes=("table",))
    per_table: list[float] = []
    views = 0
    with SimWorld(scen, seed=seed, config=config) as world:
        world.step(10)
        for name in world.cameras:
            frame = world.render_camera(name)
            detections = detector.detect(frame)
            if not any(d.cls == "table" for d in detections):
                continue
            views += 1
            for _ in range(max(int(repeats), 1)):
                t0 = time.perf_counter()
                found = detect_tables(frame, detections, config.perception, sizes=sizes)
                elapsed = time.perf_counter() - t0
                if found:
                    per_table.append(1e3 * elapsed / len(found))
    return {
        "table_ms_per_view": float(np.median(per_table)) if per_table else float("nan"),
        "table_views": float(views),
    }


DEFAULT_SECONDS = 120.0
"""Simulated time of the mission and idle runs, s (``--seconds``)."""

QUICK_SECONDS = 20.0
"""The same with ``--quick``, s."""

SCALE_FRACTION = 1.0 / 6.0
"""Simulated time of each sensor-scaling variant, as a fraction of the mission's."""

BUDGETS = {"alg1_median_ms": 0.5, "tick_median_ms": 0.5, "table_ms_per_view": 15.0}
"""Each figure's upper bound (the bench prints ``ok`` or ``OVER``)."""

MINIMA = {"mission_over_idle": 0.8}
"""Each figure's lower bound."""


def measured_seconds(args) -> float:
    """The mission's simulated time: ``--seconds``, else :data:`QUICK_SECONDS` with ``--quick``,
    else :data:`DEFAULT_SECONDS`."""
    seconds = getattr(args, "seconds", None)
    if seconds is not None:
        return float(seconds)
    return QUICK_SECONDS if getattr(args, "quick", False) else DEFAULT_SECONDS


def _rows(metrics: dict) -> list[list]:
    order = ["alg1_median_ms", "alg1_naive_ratio", "tick_median_ms", "table_ms_per_view",
             "physics_step_ms", "camera_frame_ms", "pybullet_numpy", "mission_rtf", "sim_rtf_idle",
             "mission_over_idle", "mission_sim_s", "mission_wall_s", "idle_wall_s", "mission_ticks",
             "idle_ticks", "sim_step_ms", "sim_renders_per_s"]
    order += sorted(k for k in metrics if k.startswith("sensor_"))
    rows = []
    for name in order:
        if name not in metrics:
            continue
        if name in BUDGETS:
            bound, verdict = f"<= {BUDGETS[name]}", "ok" if metrics[name] <= BUDGETS[name] else "OVER"
        elif name in MINIMA:
            bound, verdict = f">= {MINIMA[name]}", "ok" if metrics[name] >= MINIMA[name] else "UNDER"
        elif name.startswith("sensor_at_most_linear_"):
            bound, verdict = "1", "at most linear" if metrics[name] else "FASTER THAN LINEAR"
        else:
            bound, verdict = "", ""
        rows.append([name, metrics[name], bound, verdict])
    return rows


def _split_rows(metrics: dict) -> list[list]:
    parts = [k[len("mission_split_"):-len("_ms_per_s")] for k in metrics if k.startswith("mission_split_")]
    return [[part, metrics[f"mission_split_{part}_ms_per_s"], metrics[f"idle_split_{part}_ms_per_s"]]
            for part in parts]


def run(args) -> dict:
    """``anticipate bench perf``: Alg. 1, the mission-tree tick, the table pipeline, the mission
    against the idle lab (:func:`anticipate.experiments.perf_lab.bench_lab`) and the sensor
    network's cost against its size (:func:`anticipate.experiments.perf_scale.bench_sensor_scaling`)."""

    seconds = measured_seconds(args)
    scenario = args.scenario or "lab"
    progress("perf: Algorithm 1 (10 persons x 17 keypoints x 9 steps)")
    metrics = dict(bench_alg1(repeats=200 if args.runs is None else max(args.runs, 10)))
    progress("perf: mission tree tick without leaf work")
    metrics["tick_median_ms"] = float(bench_tick(2000))
    progress("perf: edge-sensor table pose per table per view (rendering excluded)")
    metrics.update(bench_table_view(scenario, seed=args.seed))
    progress(f"perf: the {scenario} mission and the idle {scenario}, {seconds:g} simulated s each")
    metrics.update(bench_lab(scenario, seconds, seed=args.seed or 0))
    scale_s = max(seconds * SCALE_FRACTION, 2.0)
    progress(f"perf: the sensor network of lab25 against cameras {CAMERA_COUNTS} and people "
             f"{PEOPLE_COUNTS}, {scale_s:g} simulated s each")
    metrics.update(bench_sensor_scaling("lab25", scale_s, seed=args.seed or 0))
    print(format_table(["figure", "value", "bound", ""], _rows(metrics)))
    print(format_table(["part (ms per simulated s)", "mission", "idle"], _split_rows(metrics)))
    return write_bench_json(args.out, "perf", metrics, scenario=scenario, seed=args.seed)


if __name__ == "__main__":  # pragma: no cover - manual run
    print(bench_alg1())
