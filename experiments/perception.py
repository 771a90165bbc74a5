"""``anticipate bench perception``: accuracy and speed of the perception pipelines in the lab.

Per run (one seed): the ``lab`` scenario with every piece of furniture jittered by the seed
(+-2 cm, +-3 deg: the tables stand 5 cm apart), the sensor network
(:class:`anticipate.sim.sensor_network.SensorNetwork`) on rendered frames, and

* tables/chairs: errors of the confirmed object tracks against ground truth after the start-up
  renders (``table_*``, ``chair_*``); ``table_ms_per_view`` is the median time of the per-view
  table pipeline per table (mask -> pose incl. ICP; rendering excluded);
* persons: root (hip centre) position and velocity errors of the tracks over a few seconds of the
  scripted walkers (each track matched to the nearest true person);
* the robot, short: driven on an arc for 6 s; the odometry error, the sensor network's external
  pose error and the error of the localization corrected by
  :class:`anticipate.perception.localization_corrector.LocalizationCorrector` (``robot_odom_median_m``,
  ``robot_external_median_m``, ``robot_corrected_median_m``);
* the robot, long (``long_drive_s``, 80 s by default): a loop through the empty layout area
  (rounded rectangle x 8-14.5 m, y 2-7.5 m, ~24 m a lap, 0.45 m/s), driven by a pure-pursuit
  controller on the robot's *believed* (corrected) pose, with the odometry errors fixed at
  :data:`LONG_DRIVE_DRIFT` (signs by seed). Every 0.2 s the odometry-only pose (raw
  odometry: what the robot would believe without the correction) and the corrected belief are
  compared with ground truth: mean, 95th percentile and final translation and yaw errors
  (``robot_long_odom_*``, ``robot_long_corrected_*``), the largest change of the belief per
  correction (``robot_long_max_step_*``) and a 1 Hz error series per seed in the JSON. The person
  and object pipelines are off in this part (the walkers still walk and occlude);
* grasps: the robot placed in front of a table's short side and behind a chair's backrest, its
  head camera rendered, :func:`anticipate.perception.grasp.perceive_grasp`; the error is the
  distance of the two grasps' midpoint to where it belongs (front-edge centre + inset below the
  top; backrest top-bar centre) (``grasp_median_m``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from anticipate.app.provenance import canonical_sha256, provenance
from anticipate.config import Config, load_config
from anticipate.experiments.common import format_table, write_bench_json
from anticipate.experiments.runner import execute_runs, executor_from_args
from anticipate.experiments.runs import RunResult, RunSpec, parse_subset, runs_path, select_subset
from anticipate.geometry import inverse_transform_points, yaw_error_symmetric
from anticipate.perception.grasp import perceive_grasp
from anticipate.perception.localization_corrector import LocalizationCorrector
from anticipate.scenario import load_scenario
from anticipate.sim.robot import SimRobot
from anticipate.sim.sensor_network import SensorNetwork
from anticipate.sim.world import SimWorld

__all__ = ["run_perception_bench", "perception_seed", "summarise_seeds", "run_case", "run", "LONG_DRIVE_DRIFT",
           "LONG_DRIVE_LOOP", "long_drive"]

LONG_DRIVE_DRIFT = (0.02, 0.01, 0.005)
"""Odometry errors of the long drive: translation scale 2 %, rotation scale 1 %, heading bias
0.005 rad (0.29 deg) per metre driven forward (a 0.2 % wheel-radius mismatch on a 0.4 m track);
the signs cycle with the seed through :data:`_DRIFT_SIGNS`."""

_DRIFT_SIGNS = ((1, 1, 1), (-1, 1, -1), (1, -1, -1), (-1, -1, 1),
                (-1, -1, -1), (1, -1, 1), (-1, 1, 1), (1, 1, -1))
"""Signs of the long drive's odometry errors by ``seed % 8``: three seeds already see each error
with both signs."""

LONG_DRIVE_LOOP = ((8.0, 4.0), (8.0, 2.0), (14.5, 2.0), (14.5, 7.5), (8.0, 7.5))
"""Corners of the long drive's loop in the ``lab`` (the robot starts at ``(8, 4)``), driven in
this order and closed back to the first."""


def _jittered(scenario, seed: int):
    rng = np.random.default_rng(1000 + seed)
    furniture = []
    for f in scenario.furniture:
        dx, dy = rng.uniform(-0.02, 0.02, 2)
        dth = rng.uniform(-math.radians(3), math.radians(3))
        furniture.append(dataclasses.replace(f, pose=(f.pose[0] + dx, f.pose[1] + dy, f.pose[2] + dth)))
    return dataclasses.replace(scenario, furniture=tuple(furniture), seed=seed)


def _make_world(scenario, config, seed):
    world = SimWorld(scenario, seed=seed, config=config)
    robot = SimRobot(world.client, scenario.robot.model, start_pose=scenario.robot.start,
                     config=config, rng=np.random.default_rng(seed), label_fn=world.label_link,
                     label_id=world.label_id)
    world.add_step_hook(robot.step)
    world.attach_robot(robot.body, pose_fn=robot.ground_truth_pose)
    return world, robot


def _grasp_errors(scenario, config, seed) -> list[float]:
    """Head-camera grasp perception in front of table_4 and behind chair_1 (see module doc)."""

    errors = []
    cfg = config.perception
    specs = {f.object_id: f for f in scenario.furniture}
    cases = []
    if "table_4" in specs:
        t = specs["table_4"]
        n = np.array([math.cos(t.pose[2]), math.sin(t.pose[2])])
        edge = np.array(t.pose[:2]) - 0.5 * t.size[0] * n
        base = edge - 0.6 * n
        yaw = math.atan2(n[1], n[0])
        target = np.array([edge[0] + cfg.grasp_inset * n[0], edge[1] + cfg.grasp_inset * n[1],
                           t.size[2] - cfg.grasp_below_top])
        cases.append(("table", (base[0], base[1], yaw), target))
    if "chair_1" in specs:
        c = specs["chair_1"]
        n = np.array([math.cos(c.pose[2]), math.sin(c.pose[2])])
        back = np.array(c.pose[:2]) - (0.5 * c.size[0] - 0.02) * n
        base = back - 0.55 * n
        cases.append(("chair", (base[0], base[1], math.atan2(n[1], n[0])),
                      np.array([back[0], back[1], c.size[2] - 0.02])))
    for cls, base_pose, target in cases:
        sc = dataclasses.replace(scenario, robot=dataclasses.replace(scenario.robot, start=tuple(base_pose)),
                                 people=())
        world, robot = _make_world(sc, config, seed)
        try:
            robot.look_at_base(inverse_transform_points(base_pose, target[None])[0])
            world.run(1.0)
            frame = robot.render_head_camera(stamp=world.time)
            g = perceive_grasp(frame, cfg, cls=cls, sizes={"chair": tuple(specs["chair_1"].size)}
                               if "chair_1" in specs else None)
            if g is None:
                errors.append(float("nan"))
                continue
            mid = 0.5 * (g.grasps["left"][:3, 3] + g.grasps["right"][:3, 3])
            truth = robot.ground_truth_pose()
            want = inverse_transform_points(truth, target[None])[0]
            errors.append(float(np.linalg.norm(mid - want)))
        finally:
            world.close()
    return errors


def _loop_path(corners, spacing: float = 0.05, corner_radius: float = 0.8) -> np.ndarray:
    """Closed polyline through ``corners`` with rounded corners, sampled every ``spacing`` m."""
    c = np.asarray(corners, float)
    pts = []
    n = len(c)
    for i in range(n):
        a, b, nxt = c[i], c[(i + 1) % n], c[(i + 2) % n]
        d_in = (b - a) / np.linalg.norm(b - a)
        d_out = (nxt - b) / np.linalg.norm(nxt - b)
        start = a + corner_radius * d_in if i > 0 else a
        end = b - corner_radius * d_in
        k = max(int(np.linalg.norm(end - start) / spacing), 1)
        pts.append(start + np.linspace(0.0, 1.0, k, endpoint=False)[:, None] * (end - start))
        # quadratic Bezier through the corner
        p0, p2 = end, b + corner_radius * d_out
        t = np.linspace(0.0, 1.0, max(int(2 * corner_radius / spacing), 2), endpoint=False)[:, None]
        pts.append((1 - t) ** 2 * p0 + 2 * (1 - t) * t * b + t ** 2 * p2)
    return np.vstack(pts)


def _pure_pursuit(belief, path, index: int, speed: float, lookahead: float = 0.6):
    """``(vx, omega, new index)`` toward the path point ``lookahead`` ahead (differential drive)."""
    n = len(path)
    window = [(index + k) % n for k in range(0, 40)]
    d = np.linalg.norm(path[window] - belief[:2], axis=1)
    index = window[int(np.argmin(d))]
    j = index
    while np.linalg.norm(path[j] - belief[:2]) < lookahead:
        j = (j + 1) % n
        if j == index:
            break
    goal = path[j]
    alpha = math.atan2(goal[1] - belief[1], goal[0] - belief[0]) - belief[2]
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    omega = float(np.clip(2.0 * alpha, -0.5, 0.5))
    vx = speed * max(0.0, math.cos(alpha)) ** 2 if abs(alpha) < 0.8 else 0.0
    return vx, omega, index


def _pose_error(pose: np.ndarray, truth: np.ndarray) -> list[float]:
    """``[translation error (m), absolute yaw error (rad)]`` of ``pose`` against ``truth``."""
    return [float(np.hypot(*(pose[:2] - truth[:2]))),
            abs(float(math.remainder(pose[2] - truth[2], 2 * math.pi)))]


def long_drive(scenario, config: Config, seed: int, duration: float = 80.0, speed: float = 0.45,
               drift=LONG_DRIVE_DRIFT, correction: bool = True) -> dict:
    """The long drifting drive of the module docstring for one seed.

    Returns:
        ``{"odom": (N, 2), "corrected": (N, 2), "external": (N, 2)}`` errors (translation m, yaw
        rad) every 0.2 s (external rows NaN while the sensor network has no estimate), plus
        ``"t"``, ``"drift"`` (the odometry errors used), ``"max_step"`` ``(m, rad)``,
        ``"rejected"`` and ``"corrections"``.
    """

    cfg = dataclasses.replace(config, perception=dataclasses.replace(
        config.perception, person_rate=0.0, object_rate=0.0))
    world, robot = _make_world(scenario, cfg, seed)
    try:
        signs = np.array(_DRIFT_SIGNS[seed % len(_DRIFT_SIGNS)], float)
        lin, rot, yaw_per_m = (float(v) for v in np.asarray(drift, float) * signs)
        robot.set_odometry_errors(lin, rot, yaw_per_m)
        sn = SensorNetwork(world, cfg, robot=robot)
        corrector = LocalizationCorrector(robot, sn, cfg) if correction else None
        path = _loop_path(LONG_DRIVE_LOOP)
        index = 0
        t_, odo, cor, ext = [], [], [], []
        steps = max(1, int(round(0.2 / world.dt)))
        for _ in range(int(round(duration / 0.2))):
            vx, omega, index = _pure_pursuit(robot.estimated_pose(), path, index, speed)
            robot.set_base_velocity(vx, 0.0, omega)
            for _ in range(steps // 8):
                world.step(8)
                sn.update()
                if corrector is not None:
                    corrector.update()
            world.step(steps % 8)
            truth = robot.ground_truth_pose()

            t_.append(world.time)
            odo.append(_pose_error(robot.odometry_pose(), truth))
            cor.append(_pose_error(robot.estimated_pose(), truth))
            st = sn.robot_tracker.state(world.time)
            ext.append(_pose_error(st.pose, truth) if st is not None else [math.nan, math.nan])
        return {"t": np.array(t_), "odom": np.array(odo), "corrected": np.array(cor),
                "external": np.array(ext), "drift": (lin, rot, yaw_per_m),
                "max_step": tuple(corrector.max_step) if corrector is not None else (0.0, 0.0),
                "rejected": corrector.rejected if corrector is not None else 0,
                "corrections": corrector.corrections if corrector is not None else 0}
    finally:
        world.close()


def perception_seed(scenario: str, config: Config, seed: int, long_drive_s: float = 80.0) -> dict[str, Any]:
    """One seed of the bench: its errors per figure (lists), its long drive (when
    ``long_drive_s`` > 0) and the simulated seconds of both (``sim_time_s``), JSON-ready."""
    base = load_scenario(scenario)
    t_tr: list[float] = []
    t_yaw: list[float] = []
    c_tr: list[float] = []
    c_yaw: list[float] = []
    p_root: list[float] = []
    p_vel: list[float] = []
    odo: list[float] = []
    ext: list[float] = []
    corr: list[float] = []
    sc = _jittered(base, seed)
    world, robot = _make_world(sc, config, seed)
    try:
        sn = SensorNetwork(world, config, robot=robot)
        corrector = LocalizationCorrector(robot, sn, config)
        for _ in range(48):  # start-up: 3 object updates at 2 Hz
            world.step(8)
            sn.update()
        gt = {o.object_id: o for o in world.ground_truth().objects}
        for o in sn.scene_model().objects:
            g = gt.get(o.object_id)
            if g is None:
                continue
            e = float(np.hypot(*(o.pose[:2] - g.pose[:2])))
            y = math.degrees(yaw_error_symmetric(o.pose[2], g.pose[2], g.cls.yaw_symmetry))
            (t_tr if g.cls.value == "table" else c_tr).append(e)
            (t_yaw if g.cls.value == "table" else c_yaw).append(y)
        # persons and the robot: 6 s with the walkers walking and the robot on an arc
        robot.set_base_velocity(0.3, 0.0, 0.15)
        for k in range(180):
            world.step(8)
            sn.update()
            corrector.update()
            if k % 6 == 5:
                sm = sn.scene_model()
                truth = world.ground_truth()
                for p_ in sm.persons:
                    g = min(truth.persons, key=lambda q: np.linalg.norm(q.root - p_.root))
                    p_root.append(float(np.linalg.norm(p_.root - g.root)))
                    p_vel.append(float(np.linalg.norm(p_.velocity[:2] - g.velocity[:2])))
                true_pose = robot.ground_truth_pose()
                odo.append(float(np.hypot(*(robot.odometry_pose()[:2] - true_pose[:2]))))
                if sm.robot is not None:
                    ext.append(float(np.hypot(*(sm.robot.pose[:2] - true_pose[:2]))))
                corr.append(float(np.hypot(*(robot.estimated_pose()[:2] - true_pose[:2]))))
        table_ms = list(sn.stats.table_ms)
        sim_time = float(world.time)
    finally:
        world.close()
    grasp = _grasp_errors(sc, config, seed)
    drive = None
    if long_drive_s > 0:
        r = long_drive(sc, config, seed, long_drive_s)
        drive = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}
        sim_time += float(drive["t"][-1]) if drive["t"] else 0.0
    return {"sim_time_s": sim_time, "table_trans": t_tr, "table_yaw": t_yaw, "chair_trans": c_tr, "chair_yaw": c_yaw,
            "person_root": p_root, "person_vel": p_vel, "odom": odo, "external": ext, "corrected": corr,
            "grasp": grasp, "table_ms": table_ms, "long_drive": drive}


def summarise_seeds(seeds: Sequence[int], results: Sequence[Mapping[str, Any]],
                    long_drive_s: float) -> tuple[dict[str, float], list[dict]]:
    """The flat ``metrics`` and the long drives' series from the seeds' results (in seed order)."""
    def joined(key: str) -> list[float]:
        return [float(x) if x is not None else math.nan for r in results for x in r[key]]

    def med(v: list[float]) -> float:
        v = [x for x in v if np.isfinite(x)]
        return float(np.median(v)) if v else float("nan")

    def p95(v: list[float]) -> float:
        v = [x for x in v if np.isfinite(x)]
        return float(np.percentile(v, 95)) if v else float("nan")

    grasp = joined("grasp")
    metrics = {
        "table_trans_median_m": med(joined("table_trans")), "table_trans_p95_m": p95(joined("table_trans")),
        "table_yaw_median_deg": med(joined("table_yaw")), "table_yaw_p95_deg": p95(joined("table_yaw")),
        "chair_trans_median_m": med(joined("chair_trans")), "chair_yaw_median_deg": med(joined("chair_yaw")),
        "person_root_median_m": med(joined("person_root")), "person_vel_median_mps": med(joined("person_vel")),
        "grasp_median_m": med(grasp),
        "robot_odom_median_m": med(joined("odom")), "robot_external_median_m": med(joined("external")),
        "robot_corrected_median_m": med(joined("corrected")),
        "table_ms_per_view": med(joined("table_ms")),
        "runs": float(len(seeds)),
        "grasp_failures": float(sum(1 for g in grasp if not np.isfinite(g))),
    }
    long_runs = [
        {k: (np.array(v, dtype=float) if k in ("t", "odom", "corrected", "external") else v)
         for k, v in r["long_drive"].items()}
        for r in results if r.get("long_drive")]
    series = []
    if long_runs:
        for key in ("odom", "corrected", "external"):
            allv = np.vstack([r[key] for r in long_runs])
            fin = np.array([r[key][-1] for r in long_runs])
            for j, (name, scale) in enumerate((("m", 1.0), ("deg", 180.0 / math.pi))):
                col = allv[:, j][np.isfinite(allv[:, j])] * scale
                metrics[f"robot_long_{key}_mean_{name}"] = float(col.mean()) if len(col) else math.nan
                metrics[f"robot_long_{key}_p95_{name}"] = float(np.percentile(col, 95)) if len(col) else math.nan
                metrics[f"robot_long_{key}_final_{name}"] = float(np.nanmean(fin[:, j]) * scale)
        metrics["robot_long_max_step_m"] = max(r["max_step"][0] for r in long_runs)
        metrics["robot_long_max_step_deg"] = math.degrees(max(r["max_step"][1] for r in long_runs))
        metrics["robot_long_rejected_fixes"] = float(sum(r["rejected"] for r in long_runs))
        metrics["robot_long_duration_s"] = float(long_drive_s)
        with_drive = [seed for seed, r in zip(seeds, results, strict=True) if r.get("long_drive")]
        for seed, r in zip(with_drive, long_runs, strict=True):
            every = max(1, int(round(1.0 / 0.2)))
            series.append({
                "seed": seed, "drift": {"lin_scale": r["drift"][0], "rot_scale": r["drift"][1],
                                        "yaw_rad_per_m": r["drift"][2]},
                "t": r["t"][every - 1::every].round(2).tolist(),
                "odom_m": r["odom"][every - 1::every, 0].round(4).tolist(),
                "corrected_m": r["corrected"][every - 1::every, 0].round(4).tolist(),
                "odom_deg": np.degrees(r["odom"][every - 1::every, 1]).round(3).tolist(),
                "corrected_deg": np.degrees(r["corrected"][every - 1::every, 1]).round(3).tolist(),
            })
    return metrics, series


def run_case(spec: RunSpec) -> RunResult:
    """One seed of the bench (in a worker)."""
    config = load_config(spec.params.get("config"))
    long_drive_s = float(spec.params.get("long_drive_s", 80.0))
    result = perception_seed(spec.scenario, config, spec.seed, long_drive_s)
    return RunResult(result, sim_time_s=result["sim_time_s"], line=f"seed {spec.seed} done")


def run_perception_bench(args: Any, seeds: Sequence[int], long_drive_s: float = 80.0) -> dict:
    """Runs the perception benchmark (module docstring) for ``seeds`` with the runner's options
    in ``args`` and writes the bench JSON (``args.out``).

    Returns:
        The JSON document (``metrics`` holds the flat numbers).
    """
    scenario = getattr(args, "scenario", None) or "lab"
    config_path = getattr(args, "config", None)
    config = load_config(config_path)
    load_scenario(scenario)  # bad input fails here, before any worker starts
    specs = [RunSpec("perception", "anticipate.experiments.perception:run_case", scenario, seed, "lab",
                     canonical_sha256(config), {"config": config_path, "long_drive_s": long_drive_s})
             for seed in seeds]
    specs = select_subset(specs, parse_subset(getattr(args, "runs_subset", None)))
    executor = executor_from_args(args)
    wall0 = time.time()
    outcomes = execute_runs("perception", specs, executor, args.out,
                            resume=bool(getattr(args, "resume", False)),
                            header=provenance("anticipate.bench", scenario_name=scenario, config=config,
                                              seed=specs[0].seed if specs else None))
    done = [o for o in outcomes if o.status == "done" and o.record is not None]
    metrics, series = summarise_seeds([o.spec.seed for o in done], [o.record or {} for o in done], long_drive_s)
    metrics["runs_failed"] = float(len(outcomes) - len(done))
    rows = [(k, v) for k, v in metrics.items()]
    print(format_table(["metric", "value"], rows))
    return write_bench_json(args.out, "perception", metrics, seeds=[o.spec.seed for o in done],
                            scenario=scenario, config=config, seed=specs[0].seed if specs else None,
                            wall_time_s=time.time() - wall0, executor=executor.name,
                            runs_file=str(runs_path(args.out)), long_drive=series,
                            failed_runs=[{"seed": o.spec.seed, "status": o.status, "error": o.error}
                                         for o in outcomes if o not in done])


def run(args: Any) -> dict:
    """Entry point of ``anticipate bench perception`` (see :mod:`anticipate.app.commands.bench`)."""
    runs = args.runs or 3
    first = getattr(args, "seed", 0) or 0
    return run_perception_bench(args, list(range(first, first + runs)))
