"""``anticipate bench perception``: accuracy and speed of the perception pipelines in the lab.

Per run (one seed): the ``lab`` scenario with every piece of furniture jittered by the seed
(+-2 cm, +-3 deg: the tables stand 5 cm apart), the sensor network
(:class:`anticipate.sim.sensor_network.SensorNetwork`) on rendered frames, and

* tables/chairs: errors of the confirmed object tracks against ground truth after the start-up
  renders (``table_*``, ``chair_*``); ``table_ms_per_view`` is the median time of the per-view
  table pipeline per table (mask -> pose incl. ICP; rendering excluded);
* persons: root (hip centre) position and velocity errors of the tracks over a few seconds of the
  scripted walkers (each track matched to the nearest true person);
* the robot: driven on an arc, its odometry error and the sensor network's external pose error
  (``robot_odom_median_m``, ``robot_corrected_median_m``);
* grasps: the robot placed in front of a table's short side and behind a chair's backrest, its
  head camera rendered, :func:`anticipate.perception.grasp.perceive_grasp`; the error is the
  distance of the two grasps' midpoint to where it belongs (front-edge centre + inset below the
  top; backrest top-bar centre) (``grasp_median_m``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Sequence

import numpy as np

from anticipate.bench.common import format_table, progress, write_bench_json
from anticipate.config import Config, load_config
from anticipate.geometry import inverse_transform_points, yaw_error_symmetric

__all__ = ["run_perception_bench", "run"]


def _jittered(scenario, seed: int):
    rng = np.random.default_rng(1000 + seed)
    furniture = []
    for f in scenario.furniture:
        dx, dy = rng.uniform(-0.02, 0.02, 2)
        dth = rng.uniform(-math.radians(3), math.radians(3))
        furniture.append(dataclasses.replace(f, pose=(f.pose[0] + dx, f.pose[1] + dy, f.pose[2] + dth)))
    return dataclasses.replace(scenario, furniture=tuple(furniture), seed=seed)


def _make_world(scenario, config, seed):
    from anticipate.sim.robot import SimRobot
    from anticipate.sim.world import SimWorld

    world = SimWorld(scenario, seed=seed, config=config)
    robot = SimRobot(world.client, scenario.robot.model, start_pose=scenario.robot.start,
                     config=config, rng=np.random.default_rng(seed), label_fn=world.label_link,
                     label_id=world.label_id)
    world.add_step_hook(robot.step)
    world.attach_robot(robot.body, pose_fn=robot.ground_truth_pose)
    return world, robot


def _grasp_errors(scenario, config, seed) -> list[float]:
    """Head-camera grasp perception in front of table_4 and behind chair_1 (see module doc)."""
    from anticipate.perception.grasp import perceive_grasp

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


def run_perception_bench(runs: int = 3, seeds: Sequence[int] | None = None, out: str | None = None,
                         config: Config | None = None, scenario: str = "lab") -> dict:
    """Runs the perception benchmark (module docstring) and writes the JSON of SPEC section 10.

    Args:
        runs: Number of runs (seeds ``0..runs-1`` unless ``seeds`` is given).
        seeds: Explicit seeds.
        out: JSON output path (None: not written).
        config: System config.
        scenario: Scenario name or file.

    Returns:
        The JSON document (``metrics`` holds the flat numbers).
    """
    from anticipate.scenario import load_scenario
    from anticipate.sim.sensor_network import SensorNetwork

    config = config or Config()
    seeds = list(seeds) if seeds is not None else list(range(runs))
    base = load_scenario(scenario)
    t_tr, t_yaw, c_tr, c_yaw, p_root, p_vel, odo, corr, grasp, table_ms = ([] for _ in range(10))
    wall0 = time.time()
    for seed in seeds:
        sc = _jittered(base, seed)
        world, robot = _make_world(sc, config, seed)
        try:
            sn = SensorNetwork(world, config, robot=robot)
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
                        corr.append(float(np.hypot(*(sm.robot.pose[:2] - true_pose[:2]))))
            table_ms += sn.stats.table_ms
        finally:
            world.close()
        grasp += _grasp_errors(sc, config, seed)
        progress(f"bench perception: seed {seed} done ({time.time() - wall0:.0f} s)")

    def med(v):
        v = [x for x in v if np.isfinite(x)]
        return float(np.median(v)) if v else float("nan")

    def p95(v):
        v = [x for x in v if np.isfinite(x)]
        return float(np.percentile(v, 95)) if v else float("nan")

    metrics = {
        "table_trans_median_m": med(t_tr), "table_trans_p95_m": p95(t_tr),
        "table_yaw_median_deg": med(t_yaw), "table_yaw_p95_deg": p95(t_yaw),
        "chair_trans_median_m": med(c_tr), "chair_yaw_median_deg": med(c_yaw),
        "person_root_median_m": med(p_root), "person_vel_median_mps": med(p_vel),
        "grasp_median_m": med(grasp),
        "robot_odom_median_m": med(odo), "robot_corrected_median_m": med(corr),
        "table_ms_per_view": med(table_ms),
        "runs": float(len(seeds)),
        "grasp_failures": float(sum(1 for g in grasp if not np.isfinite(g))),
    }
    rows = [(k, v) for k, v in metrics.items()]
    print(format_table(["metric", "value"], rows))
    return write_bench_json(out, "perception", metrics, seeds=seeds, scenario=scenario,
                            wall_time_s=time.time() - wall0)


def run(args) -> dict:
    """Entry point of ``anticipate bench perception`` (see :mod:`anticipate.commands.bench`)."""
    config = load_config(getattr(args, "config", None))
    runs = args.runs or 3
    first = getattr(args, "seed", 0) or 0
    return run_perception_bench(runs, list(range(first, first + runs)), args.out, config,
                                getattr(args, "scenario", None) or "lab")
