"""``anticipate demo``: the whole furniture arrangement in the simulated lab (paper Sec. IV-C).

The mission tree (the built-in ``trees/xml/mission.xml``, or ``--tree FILE``: validated before the
lab is built, a problem is ``FILE:LINE: problem`` with exit status 2) runs on the PyBullet backend
of :func:`anticipate.sim.lab.build_lab`: four tables carried with the simulated co-carrier, two
chairs moved alone, people walking about. One progress line per mission step; in ``--out DIR``:

- ``report.json``: status, tables/chairs placed, per-slot placement errors of the object from
  ground truth, minimum clearance to people while navigating autonomously, collisions, simulated
  and wall time, real-time factor;
- ``topdown.png``: paths of robot, people and furniture, slots, each placement's error;
- ``tree.svg``: the mission tree; ``ticks.jsonl``: the tick recording;
- ``run.mcap``: the run as ROS 2 messages for Foxglove and ``ros2 bag play``
  (:mod:`anticipate.app.mcap_recording`; ``--no-mcap`` leaves it out).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from anticipate.app.progress import Progress, with_true_placement
from anticipate.app.provenance import provenance, stamp_picture

__all__ = ["add_parser", "run", "run_demo", "time_limit", "DemoMonitor", "DemoResult",
           "ground_truth_placements"]

SAMPLE_PERIOD = 0.1
"""Ground-truth sampling period of the monitor (clearance, paths), s."""


def add_parser(subparsers, name: str = "demo") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="the full furniture arrangement in simulation",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="lab",
                   help="built-in name (lab, lab25, corner, carry) or a scenario YAML file (default: lab)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI")
    p.add_argument("--out", default="demo_out", help="output directory (default: demo_out)")
    p.add_argument("--baseline", action="store_true",
                   help="the baseline without anticipation: the co-carrier waits for the touchscreen entry "
                        "and the mission's baseline tree runs (no Alg. 1, no goal term; a --tree file runs as it is)")
    p.add_argument("--tree", default=None, metavar="FILE",
                   help="a tree file (BT.CPP v4 XML) to run instead of the built-in mission")
    p.add_argument("--max-time", type=float, default=None,
                   help="simulated time limit, s (default: the scenario's limits.time_s)")
    p.add_argument("--config", default=None, help="YAML file overriding the config defaults")
    p.add_argument("--no-mcap", dest="mcap", action="store_false",
                   help="do not write run.mcap (the run as ROS 2 messages for Foxglove / ros2 bag play)")
    p.set_defaults(func=run)
    return p


@dataclass
class DemoMonitor:
    """Ground-truth metrics and paths of a run, sampled by a world step hook.

    Clearance is counted while the robot navigates autonomously: a navigation
    action runs and neither compliance nor a grasp is on (carrying is guided by the person).

    Args:
        lab: The :class:`~anticipate.sim.lab.SimLab`.
        period: Sampling period, s.
    """

    lab: Any
    period: float = SAMPLE_PERIOD
    robot_path: list = field(default_factory=list)
    people_paths: dict = field(default_factory=dict)
    object_paths: dict = field(default_factory=dict)
    nav_samples: int = 0
    contacts: int = 0
    contact_events: list = field(default_factory=list)
    _next: float = 0.0
    _in_contact: bool = False

    def __post_init__(self) -> None:
        from anticipate.app.metrics import ClearanceMonitor, PeopleFurnitureMonitor

        self.clearance = ClearanceMonitor(self.lab.robot.footprint_radius)
        self.people_furniture = PeopleFurnitureMonitor(self.lab.world, held=self.lab.robot.holding).attach()
        self.clearance_all = ClearanceMonitor(self.lab.robot.footprint_radius)
        self._next = self.lab.world.time
        self.lab.world.add_step_hook(self.step)

    def navigating(self) -> bool:
        robot = self.lab.robot
        holding = any(robot.grasp_detected(a) for a in robot.arms)
        return robot._nav_handle is not None and not robot.compliance_enabled() and not holding

    def step(self, dt: float) -> None:
        world = self.lab.world
        if world.time + 1e-9 < self._next:
            return
        self._next = world.time + self.period
        pose = self.lab.robot.ground_truth_pose()
        self.robot_path.append([world.time, *map(float, pose[:3])])
        keypoints = []
        for pid, person in world.people.items():
            kp = np.asarray(person.keypoints(), dtype=float)
            keypoints.append(kp)
            self.people_paths.setdefault(pid, []).append(list(map(float, person.root()[:2])))
        for oid in world.object_bodies:
            self.object_paths.setdefault(oid, []).append(list(map(float, world.object_pose(oid)[:3])))
        self.clearance_all.update(pose[:2], keypoints)
        if self.navigating():
            self.nav_samples += 1
            self.clearance.update(pose[:2], keypoints)
        self._count_contacts()

    def _count_contacts(self) -> None:
        """Physical contacts between the robot and a person's body (collisions, any phase)."""
        import pybullet as p

        world = self.lab.world
        body = self.lab.robot.robot.body
        touching = None
        for pid, person in world.people.items():
            pbody = getattr(person, "body_id", None)
            if pbody is None:
                continue
            if p.getContactPoints(bodyA=body, bodyB=pbody, physicsClientId=world.client):
                touching = pid
                break
        if touching is not None and not self._in_contact:
            self.contacts += 1
            self.contact_events.append({"time_s": round(world.time, 2), "person": touching,
                                        "navigating": self.navigating(),
                                        "compliant": bool(self.lab.robot.compliance_enabled())})
        self._in_contact = touching is not None


def ground_truth_placements(lab, records: list[dict]) -> list[dict]:
    """The placements of a run re-measured from ground truth: the object's pose vs its slot.

    Args:
        lab: The simulated lab.
        records: ``/mission/placements`` records (``id`` slot, ``object``).
    """
    from anticipate.behaviors.layout import placement_errors
    from anticipate.scene import ObjectClass

    slots = {s.slot_id: s for s in lab.scenario.layout().slots}
    out = []
    for rec in records:
        slot = slots.get(rec.get("id"))
        oid = rec.get("object")
        entry = {"id": rec.get("id"), "object": oid, "class": rec.get("class"),
                 "trans_error_m": None, "yaw_error_deg": None, "time_s": rec.get("time"),
                 "perceived_trans_error_m": _finite(rec.get("trans_error_m")),
                 "perceived_yaw_error_deg": _finite(rec.get("yaw_error_deg"))}
        if slot is not None and oid in lab.world.object_bodies:
            trans, yaw = placement_errors(lab.world.object_pose(oid), slot, ObjectClass(slot.cls))
            entry["trans_error_m"], entry["yaw_error_deg"] = round(trans, 4), round(yaw, 3)
        out.append(entry)
    return out


def _finite(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return round(v, 4) if math.isfinite(v) else None


def time_limit(scenario, max_time: float | None) -> float:
    """The mission's simulated time limit: ``max_time``, else the scenario's ``limits.time_s``, s."""
    return float(max_time) if max_time is not None else float(scenario.time_s)


@dataclass
class DemoResult:
    """What :func:`run_demo` returns: the report and the monitor."""

    report: dict
    monitor: DemoMonitor
    events: list[str]


def run_demo(scenario, *, config=None, seed: int | None = None, gui: bool = False,
             out: str | Path | None = "demo_out", baseline: bool = False,
             max_time: float | None = None, on_event=print, write_files: bool = True,
             on_tick: Callable[[float], None] | None = None, tree: str | Path | None = None,
             mcap: bool = True) -> DemoResult:
    """Runs the mission in the simulated lab and writes the report and figures.

    Args:
        scenario: A :class:`~anticipate.scenario.Scenario` or a name/path.
        config: The typed config (default: defaults).
        seed: Seed (default: the scenario's).
        gui: PyBullet GUI.
        out: Output directory (None: write nothing).
        baseline: The baseline without anticipation.
        max_time: Simulated time limit (default: ``limits.time_s`` of the scenario).
        on_event: Called with each progress line.
        write_files: Write ``topdown.png`` and ``tree.svg`` besides the report.
        on_tick: Called after each tick with the mission's simulated time so far, s
            (:meth:`anticipate.app.runner.MissionRunner.run`).
        tree: A tree file to run instead of the built-in mission (its main tree, as it is).
        mcap: Write ``run.mcap`` into ``out`` (:mod:`anticipate.app.mcap_recording`).

    Raises:
        TreeFileError: ``tree`` is not a valid tree file (before the lab is built).
    """
    from anticipate.app.runner import MissionRunner
    from anticipate.config import Config
    from anticipate.scenario import load_scenario
    from anticipate.scenario_specs import Scenario
    from anticipate.sim.lab import build_lab
    from anticipate.trees import mission_blackboard, mission_tree

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    config = config or Config()
    root = mission_tree(config, tree=tree, anticipation=not baseline)
    out_dir = Path(out) if out is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    limit = time_limit(scenario, max_time)
    wall0 = time.perf_counter()
    with build_lab(scenario, config, seed=seed, gui=gui,
                   cocarrier_mode="baseline" if baseline else "anticipation") as lab:
        lab.wait_for_perception()
        seed_used = lab.world.seed if seed is None else seed

        def stamp(artifact: str) -> dict:
            return provenance(artifact, scenario=scenario, scenario_name=scenario.name, config=config,
                              seed=seed_used, extra={"mode": "baseline" if baseline else "anticipation",
                                                     "tree": "mission" if tree is None else str(tree)})

        monitor = DemoMonitor(lab)
        areas = scenario.areas()
        if out_dir is not None and write_files:
            _write_tree(root, out_dir / "tree.svg", on_event, stamp("anticipate.picture"))
        bb = mission_blackboard(scenario.layout(), areas.get("table_pickup"), areas.get("chair_pickup"))
        record = out_dir / "ticks.jsonl" if out_dir is not None else None
        events_to = (with_true_placement(on_event, lab.world.object_pose, scenario.layout())
                     if on_event is not None else None)
        recorder = None
        if out_dir is not None and mcap:
            from anticipate.app.mcap_recording.sources import lab_sources
            from anticipate.app.mcap_recording.writer import McapRecorder

            recorder = McapRecorder(out_dir / "run.mcap", lab_sources(lab), provenance=stamp("anticipate.mcap"),
                                    tick_rate=config.tree.tick_rate)
        with MissionRunner(root, lab.robot, config, bb, record_path=record, on_event=events_to,
                           record_header=stamp("anticipate.ticks")) as runner:
            if recorder is not None:
                recorder.attach(runner)
            try:
                result = runner.run(limit, on_tick=on_tick)
            finally:
                if recorder is not None:
                    recorder.close()
        wall = time.perf_counter() - wall0
        placements = ground_truth_placements(lab, result.placements)
        report = _report(lab, scenario, result, placements, monitor, wall, baseline, seed)
        report["provenance"] = stamp("anticipate.report")
        if recorder is not None:
            report["mcap"] = recorder.summary()
        if out_dir is not None:
            from anticipate.app.report import write_report

            write_report(out_dir / "report.json", report)
            if write_files:
                _write_topdown(out_dir / "topdown.png", lab, scenario, monitor, placements, report)
                stamp_picture(out_dir / "topdown.png", stamp("anticipate.picture"))
        return DemoResult(report, monitor, list(runner.events))


def _report(lab, scenario, result, placements, monitor: DemoMonitor, wall: float, baseline: bool,
            seed) -> dict:
    """The run's report (:func:`anticipate.app.report.build_report`, shared with ``run``) plus
    the demo's extras. ``collisions`` counts clearance <= 0 while navigating autonomously and any
    physical contact of the robot with a person's body in every phase."""
    from anticipate.app.report import build_report

    n_slots = len(scenario.layout().slots)
    clear_all = monitor.clearance_all.min_clearance
    extra = {
        "scenario": scenario.name,
        "seed": lab.world.seed if seed is None else seed,
        "mode": "baseline" if baseline else "anticipation",
        "slots": n_slots,
        "min_clearance_any_phase_m": round(clear_all, 4) if math.isfinite(clear_all) else None,
        "person_contacts": monitor.contacts,
        "person_contact_events": monitor.contact_events,
        "furniture_displaced_by_people_m": round(monitor.people_furniture.displaced_m, 4),
        "person_furniture_penetration_m": round(monitor.people_furniture.penetration_m, 4),
        "navigation_samples": monitor.nav_samples,
        "sensor_stats": _sensor_stats(getattr(lab.sensors, "stats", None)),
    }
    report = build_report(result, lab, clearance=monitor.clearance, wall_time=wall, extra=extra)
    report["collisions"] = int(report.get("collisions") or 0) + monitor.contacts
    if report["status"] == "success" and len(report["placements"]) < n_slots:
        report["status"] = "incomplete"
    return report


def _sensor_stats(stats) -> dict | None:
    if stats is None:
        return None
    table_ms = list(getattr(stats, "table_ms", []))
    return {"renders": stats.renders, "render_s": round(stats.render_s, 3),
            "window_renders": getattr(stats, "window_renders", 0),
            "render_mpx": round(getattr(stats, "pixels", 0) / 1e6, 1),
            "object_updates": stats.object_updates, "person_updates": stats.person_updates,
            "robot_updates": stats.robot_updates,
            "table_ms_median": round(float(np.median(table_ms)), 3) if table_ms else None}


def _write_tree(root, path: Path, on_event, record: dict) -> None:
    try:
        from anticipate.trees.render import write_tree

        write_tree(root, path)
        stamp_picture(path, record)
    except Exception as exc:  # a figure must not end the run
        on_event(f"tree figure not written: {exc}")


def _write_topdown(path: Path, lab, scenario, monitor: DemoMonitor, placements, report) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from anticipate.sim.topdown import plot_topdown

    robot_path = np.asarray(monitor.robot_path, dtype=float)
    objects = {oid: lab.world.object_pose(oid) for oid in lab.world.object_bodies}
    people = {pid: person.pose() for pid, person in lab.world.people.items()}
    x0, x1, y0, y1 = scenario.bounds(margin=0.5)
    fig, ax = plt.subplots(figsize=(14, max(4.0, 14 * (y1 - y0) / max(x1 - x0, 1e-6))))
    try:
        plot_topdown(ax, scenario, objects=objects,
                     robot_pose=lab.robot.ground_truth_pose(), robot_radius=lab.robot.footprint_radius,
                     robot_path=robot_path[:, 1:3] if robot_path.size else None,
                     people=people, people_paths={k: np.asarray(v) for k, v in monitor.people_paths.items()},
                     filled_slots=[p["id"] for p in placements],
                     title=(f"{scenario.name} seed {report['seed']} ({report['mode']}): {report['status']}, "
                            f"{report['sim_time_s']:.0f} s, min clearance {report['min_clearance_m']} m"))
        for trace in monitor.object_paths.values():
            arr = np.asarray(trace)
            if len(arr) > 1 and np.linalg.norm(arr[-1, :2] - arr[0, :2]) > 0.05:
                ax.plot(arr[:, 0], arr[:, 1], color="#8c564b", lw=1.0, ls=":", zorder=3)
        slots = {s.slot_id: s for s in scenario.layout().slots}
        for k, p in enumerate(placements):
            s = slots.get(p["id"])
            if s is None or p["trans_error_m"] is None:
                continue
            # staggered so that neighbouring slots' labels do not overlap
            ax.annotate(f"{p['object']}: {100 * p['trans_error_m']:.1f} cm, {p['yaw_error_deg']:.1f} deg",
                        (s.x, s.y), xytext=(s.x + 0.3, s.y - 0.5 - 0.35 * (k % 3)), fontsize=7,
                        color="#222222", zorder=9, arrowprops={"arrowstyle": "-", "lw": 0.5},
                        bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.8, "lw": 0})
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)


def run(args) -> int:
    from anticipate.config import load_config
    from anticipate.scenario import MAX_SEED, TIME_LIMIT_RANGE, load_scenario
    from anticipate.trees.xml_reader import load_tree
    from anticipate.validation import check_number

    # every input is read and validated before the lab is built
    config = load_config(args.config) if args.config else None
    scenario = load_scenario(args.scenario)
    if args.max_time is not None:
        check_number(args.max_time, *TIME_LIMIT_RANGE, where="--max-time", unit="s")
    if args.seed is not None:
        check_number(args.seed, 0, MAX_SEED, where="--seed")
    if args.tree is not None:  # checked here too, so that a bad file is the only line printed
        load_tree(args.tree, config=config)
    # the mission's lines on stdout, the status line on stderr (live on a terminal)
    with Progress(f"demo {scenario.name}", sim_limit=time_limit(scenario, args.max_time)) as progress:
        result = run_demo(scenario, config=config, seed=args.seed, gui=args.gui, out=args.out,
                          baseline=args.baseline, max_time=args.max_time, on_event=progress.print,
                          on_tick=lambda t: progress.update(sim_time=t), tree=args.tree, mcap=args.mcap)
    r = result.report
    print(f"{r['status']}: {r['tables_placed']} tables, {r['chairs_placed']} chairs placed; "
          f"min clearance {r['min_clearance_m']} m, {r['collisions']} collisions; "
          f"separation guard {r['separation_limited_s']} s limited, {r['separation_stops']} stops; "
          f"{r['sim_time_s']:.0f} s simulated in {r['wall_time_s']:.0f} s (rtf {r['rtf']}); "
          f"report in {Path(args.out) / 'report.json'}", flush=True)
    return 0 if r["status"] == "success" else 1
