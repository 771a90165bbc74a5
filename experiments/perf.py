"""Performance figures of `anticipate bench perf` (and their budgets).

Each ``bench_*`` function returns a flat ``{name: number}`` dict for the ``metrics`` object.
"""

from __future__ import annotations

import time

import numpy as np
import pybullet as p

from anticipate.config import Alg1Config, Config
from anticipate.control.anticipation import (
    anticipatory_cost_points,
    naive_anticipatory_cost_points,
)
from anticipate.experiments.common import format_table, progress, write_bench_json
from anticipate.experiments.profiling import bench_tick
from anticipate.perception.detector import SegmentationDetector
from anticipate.perception.tables import detect_tables
from anticipate.scenario import load_scenario
from anticipate.scene import NUM_KEYPOINTS, Person
from anticipate.sim.lab import build_lab
from anticipate.sim.world import SimWorld

__all__ = ["bench_alg1", "bench_table_view", "bench_sim_step", "StepSplit", "run"]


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


class StepSplit:
    """Wall time of a simulated lab's per-step parts, by part (see :meth:`attach`).

    Parts: ``people`` (the persons' own controllers), ``robot`` (the robot's per-step hook:
    control, odometry, compliance, grippers), ``persons`` / ``robot_pose`` / ``objects`` (the
    sensor network's person, external robot pose and object pipelines, rendering included),
    ``sensors_other`` (the sensor network's scheduling), ``cocarrier`` (the co-carrier's
    policy), ``other_hooks`` (every other step hook); what remains of the wall time is physics
    (``stepSimulation``) and the stepping loop.
    """

    PARTS = ("people", "robot", "persons", "robot_pose", "objects", "sensors_other", "cocarrier",
             "other_hooks")

    def __init__(self) -> None:
        self.seconds = {k: 0.0 for k in self.PARTS}

    def _timed(self, part: str, fn):
        seconds = self.seconds

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                seconds[part] += time.perf_counter() - t0
        return timed

    def attach(self, lab) -> None:
        """Wraps the parts of ``lab`` (a :class:`~anticipate.sim.lab.SimLab`) with timers."""
        world, sensors = lab.world, lab.sensors
        for person in world.people.values():
            person.update = self._timed("people", person.update)
        inner = {}
        for name, part in (("update_persons", "persons"), ("update_robot", "robot_pose"),
                           ("update_objects", "objects")):
            fn = self._timed(part, getattr(sensors, name))
            setattr(sensors, name, fn)
            inner[part] = fn
        owners = {getattr(lab.robot, "_on_step", None): "robot",
                  getattr(sensors, "step_hook", None): "sensors",
                  getattr(lab.cocarrier, "tick", None): "cocarrier"}
        for k, entry in enumerate(world._hook_rates):
            part = owners.get(entry[0], "other_hooks")
            if part == "sensors":
                part = "sensors_other"  # (minus its pipelines: see split())
            wrapped = self._timed(part, entry[0])
            entry[0] = wrapped
            world._hooks[k] = wrapped

    def split(self, simulated: float, wall: float) -> dict:
        """``split_<part>_ms_per_s``: wall ms per simulated second of each part, and
        ``split_physics_ms_per_s`` for the rest of ``wall``."""
        s = dict(self.seconds)
        s["sensors_other"] -= s["persons"] + s["robot_pose"] + s["objects"]
        out = {f"split_{k}_ms_per_s": 1e3 * v / simulated for k, v in s.items()}
        out["split_physics_ms_per_s"] = 1e3 * (wall - sum(s.values())) / simulated
        return out


def bench_sim_step(scenario: str = "lab", seconds: float = 10.0, seed: int = 0) -> dict:
    """The simulated lab without a mission: what a simulated second costs in wall time.

    Builds the lab (:func:`anticipate.sim.lab.build_lab`: robot, sensor network, co-carrier),
    lets the start-up renders happen (1 s), then steps ``seconds`` of simulated time with the
    people walking their scripts and the sensor network running (no mission ticks).

    Returns:
        ``physics_step_ms`` (``stepSimulation`` alone, median of 240 steps), ``sim_step_ms``
        (one world step with every hook, mean), ``sim_rtf_idle`` (simulated / wall time) and
        ``sim_renders_per_s`` (object-view renders per simulated second after start-up),
        ``camera_frame_ms`` (one full external camera frame: colour, depth, segmentation,
        median of 3), ``pybullet_numpy`` (1 when PyBullet returns images as numpy arrays, see
        ``.ci/install-pybullet``) and the per-step cost split of those ``seconds`` (:class:`StepSplit`:
        ``split_<part>_ms_per_s``, wall ms per simulated second).
    """

    with build_lab(scenario, seed=seed) as lab:
        world = lab.world
        world.run(1.0)
        renders0 = lab.sensors.stats.renders
        n = max(int(round(seconds / world.dt)), 1)
        split = StepSplit()
        split.attach(lab)
        t0 = time.perf_counter()
        world.step(n)
        wall = time.perf_counter() - t0
        renders = lab.sensors.stats.renders - renders0
        physics = []
        for _ in range(240):
            t1 = time.perf_counter()
            p.stepSimulation(physicsClientId=world.client)
            physics.append(time.perf_counter() - t1)
        frames = []
        for name in list(world.cameras)[:3]:
            t1 = time.perf_counter()
            world.render_camera(name)
            frames.append(time.perf_counter() - t1)
    return {
        "camera_frame_ms": 1e3 * float(np.median(frames)),
        "pybullet_numpy": int(p.isNumpyEnabled()),
        "physics_step_ms": 1e3 * float(np.median(physics)),
        "sim_step_ms": 1e3 * wall / n,
        "sim_rtf_idle": n * world.dt / wall,
        "sim_renders_per_s": renders / (n * world.dt),
        **split.split(n * world.dt, wall),
    }


def run(args) -> dict:
    """``anticipate bench perf``: Alg. 1, the mission-tree tick, the table pipeline and the
    simulated lab's cost per simulated second."""

    progress("perf: Algorithm 1 (10 persons x 17 keypoints x 9 steps)")
    metrics = dict(bench_alg1(repeats=200 if args.runs is None else max(args.runs, 10)))
    progress("perf: mission tree tick without leaf work")
    metrics["tick_median_ms"] = float(bench_tick(2000))
    progress("perf: edge-sensor table pose per table per view (rendering excluded)")
    metrics.update(bench_table_view(args.scenario or "lab", seed=args.seed))
    progress("perf: the simulated lab without a mission (10 s)")
    metrics.update(bench_sim_step(args.scenario or "lab", seed=args.seed or 0))
    budgets = {"alg1_median_ms": 0.5, "tick_median_ms": 0.5, "table_ms_per_view": 15.0}
    rows = []
    for name in ("alg1_median_ms", "alg1_naive_ratio", "tick_median_ms", "table_ms_per_view",
                 "physics_step_ms", "camera_frame_ms", "pybullet_numpy", "sim_step_ms",
                 "sim_rtf_idle", "sim_renders_per_s",
                 *sorted(k for k in metrics if k.startswith("split_"))):
        budget = budgets.get(name)
        verdict = "" if budget is None else ("ok" if metrics[name] <= budget else "OVER")
        rows.append([name, metrics[name], "" if budget is None else f"<= {budget}", verdict])
    print(format_table(["figure", "value", "budget", ""], rows))
    return write_bench_json(args.out, "perf", metrics, scenario=args.scenario or "lab", seed=args.seed)


if __name__ == "__main__":  # pragma: no cover - manual run
    print(bench_alg1())
