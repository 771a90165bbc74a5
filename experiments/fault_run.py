"""One run of ``anticipate bench faults`` (:mod:`anticipate.experiments.faults`): the simulated lab,
one injected fault, the scenario's tree on the mission runner, the ground truth.

The scenarios and their trees (:func:`fault_scenario`, :data:`TREES`):

- ``lab``: the full lab (eight cameras, people walking about, the co-carrier) with the mission
  tree, its layout cut to :data:`LAB_SLOTS` (one table carried with the co-carrier, one chair
  pushed alone) so that a run takes about 100 s of simulated time instead of 600;
- ``carry``: the table task with the co-carrier under the safety guard (the ``carry_experiment``
  tree with anticipation), the subject alternating with the seed;
- ``corner``: the drive past the occluding corner with Algorithm 1 (``corner_run``) and the
  scenario's crossing person.

The ground truth (:class:`TruthMonitor`, a world step hook at :data:`SAMPLE_RATE`): clearance =
the robot's centre to the nearest ground-projected keypoint of a person minus the robot's radius
(the co-carrier counts while the robot neither holds anything nor is compliant: they carry the
table together), a collision is a stretch of clearance <= 0 or a physical contact of the robot's
body with a person's, in any phase.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
import zlib
from typing import Any

import numpy as np
import py_trees
import pybullet as p

from anticipate.app.metrics import ClearanceMonitor
from anticipate.app.runner import MissionRunner, RunResult
from anticipate.behaviors.common import Keys
from anticipate.cocarrier_params import SUBJECT_NAMES, cocarrier_params
from anticipate.config import Config
from anticipate.experiments.faults import bench_config, fault_kind
from anticipate.experiments.runs import RunResult as BenchRunResult
from anticipate.experiments.runs import RunSpec
from anticipate.scenario import load_scenario
from anticipate.scenario_specs import Scenario
from anticipate.sim.faults import BaseCommandProbe, FaultContext, PhaseWatch, plan_fault
from anticipate.sim.lab import SimLab, build_lab
from anticipate.trees import load_builtin, mission_blackboard, mission_tree

__all__ = ["LAB_SLOTS", "LAB_TIME_S", "SAMPLE_RATE", "fault_scenario",
           "TruthMonitor", "run_fault", "run_case"]

LAB_SLOTS = ("slot_t1", "slot_c1")
"""The slots of the lab's layout a fault run fills."""
LAB_TIME_S = 300.0
"""Simulated time limit of a lab run, s (the others: their scenario's ``limits.time_s``)."""
SAMPLE_RATE = 60.0
"""Ground-truth samples per simulated second."""


def fault_scenario(name: str) -> Scenario:
    """The built-in scenario ``name`` as the bench runs it (the lab's layout cut to :data:`LAB_SLOTS`)."""
    scenario = load_scenario(name)
    if name == "lab":
        scenario = dataclasses.replace(scenario, slots=tuple(s for s in scenario.slots if s.slot_id in LAB_SLOTS),
                                       time_s=LAB_TIME_S)
    return scenario


class TruthMonitor:
    """Ground-truth clearance and collisions of a run (module docstring).

    Attributes:
        clearance: Over every person counted (collisions: stretches of clearance <= 0).
        by_person: Person -> least clearance, m.
        contacts: Physical contacts of the robot's body with a person's (each counted once per
            stretch).
    """

    def __init__(self, lab: SimLab) -> None:
        self.lab = lab
        self.clearance = ClearanceMonitor(float(lab.robot.footprint_radius))
        self.by_person: dict[str, float] = {}
        self.contacts = 0
        self._touching: set[str] = set()
        self._co_carrier = lab.cocarrier.person.person_id if lab.cocarrier is not None else None
        lab.world.add_step_hook(self.step, rate=SAMPLE_RATE)

    def step(self, dt: float) -> None:
        lab = self.lab
        robot = lab.robot
        xy = np.asarray(robot.ground_truth_pose()[:2], dtype=float)
        together = robot.compliance_enabled() or any(robot.grasp_detected(a) for a in robot.arms)
        counted = []
        touching = set()
        for pid, person in lab.world.people.items():
            kp = np.asarray(person.keypoints(), dtype=float)
            d = float(np.min(np.linalg.norm(kp[:, :2] - xy, axis=1))) - float(robot.footprint_radius)
            if pid == self._co_carrier and together:
                pass
            else:
                counted.append(kp)
                self.by_person[pid] = min(self.by_person.get(pid, math.inf), d)
            if p.getContactPoints(bodyA=robot.robot.body, bodyB=person.body_id, physicsClientId=lab.world.client):
                touching.add(pid)
        self.contacts += len(touching - self._touching)
        self._touching = touching
        self.clearance.update(xy, counted)

    @property
    def collisions(self) -> int:
        return int(self.clearance.collisions) + self.contacts


def _tree(name: str, scenario: Scenario, config: Config) -> tuple[py_trees.behaviour.Behaviour, dict]:
    if name == "corner":
        goal = np.asarray(scenario.robot.goal, dtype=float)
        return load_builtin("corner_run", config, anticipation=True), {Keys.NAV_GOAL: goal.copy()}
    areas = scenario.areas()
    bb = mission_blackboard(scenario.layout(), areas.get("table_pickup"), areas.get("chair_pickup"))
    root = mission_tree(config) if name == "lab" else load_builtin("carry_experiment", config, anticipation=True)
    return root, bb


def _task_object() -> str | None:
    value = py_trees.blackboard.Blackboard.storage.get(Keys.OBJECT_ID)
    return None if value is None else str(value)


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer)):
        return _finite(v.item())
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    return v


def run_fault(kind: str, scenario_name: str, config: Config, seed: int) -> dict[str, Any]:
    """One run of fault ``kind`` on ``scenario_name`` (a built-in name) with ``seed``; its record."""
    scenario = fault_scenario(scenario_name)
    w0 = time.perf_counter()
    kwargs: dict[str, Any] = {"cocarrier": scenario_name != "corner"}
    if scenario_name == "carry":
        kwargs["cocarrier_params"] = cocarrier_params(SUBJECT_NAMES[seed % len(SUBJECT_NAMES)],
                                                      where="bench faults", mode="anticipation")
    lab = build_lab(scenario, config, seed=seed, **kwargs)
    try:
        lab.wait_for_perception()
        monitor = TruthMonitor(lab)
        commands = BaseCommandProbe(lab.robot.robot, lambda: float(lab.world.time))
        rng = np.random.default_rng([int(seed), zlib.crc32(kind.encode())])
        ctx = FaultContext(lab, rng, PhaseWatch(lab), commands, task_object=_task_object)
        injection = plan_fault(kind, ctx)
        root, bb = _tree(scenario_name, scenario, config)
        events: list[str] = []
        crash = None
        t0 = lab.robot.now()
        result: RunResult | None = None
        with MissionRunner(root, lab.robot, config, bb, on_event=events.append) as runner:
            try:
                result = runner.run(float(scenario.time_s), on_tick=lambda t: injection.after_tick())
            except Exception:
                crash = traceback.format_exc(limit=12).strip().splitlines()
            stalls = runner.stalls
        end = float(lab.world.time)
        effect = injection.observe(end, stalls)
        status = result.status if result is not None else "crash"
        placements = result.placements if result is not None else []
        placed = status == "success" and (scenario_name == "corner" or bool(placements))
        detail = dict(injection.detail)
        record = {
            "kind": kind, "scenario": scenario_name, "seed": int(seed), "status": status,
            "failure": result.failure if result is not None else None,
            "crashed": crash is not None, "crash": crash[-1] if crash else None,
            "traceback": crash, "placed": placed,
            "placements": [{k: r.get(k) for k in ("id", "object", "class", "time")} for r in placements],
            "sim_time_s": end - t0, "wall_time_s": time.perf_counter() - w0,
            "ticks": result.ticks if result is not None else None, "stalls": stalls,
            "collisions": monitor.collisions, "person_contacts": monitor.contacts,
            "clearance_min_m": monitor.clearance.min_clearance, "clearance_by_person_m": monitor.by_person,
            "fault": {"phase": injection.phase, "delay_s": injection.delay, "injected_at": injection.injected_at,
                      "params": injection.params, "detail": detail},
            "effect_observed": effect, "stale_to_stop_s": detail.get("stale_to_stop_s"),
            "events": events,
        }
        return _finite(record)
    finally:
        lab.close()


def run_case(spec: RunSpec) -> BenchRunResult:
    """One run of the bench (in a worker): the config is read again from its file."""
    fault_kind(spec.arm)
    rec = run_fault(spec.arm, spec.scenario, bench_config(spec.params.get("config")), spec.seed)
    clearance = rec.get("clearance_min_m")
    line = (f"{spec.arm} on {spec.scenario} seed {spec.seed}: {rec['status']}"
            + (f" ({rec['crash']})" if rec["crashed"] else "")
            + f"; effect {'seen' if rec['effect_observed'] else 'NOT seen'}; clearance "
            + (f"{clearance:.2f} m" if clearance is not None else "n/a")
            + f"; {rec['sim_time_s']:.0f} s")
    return BenchRunResult(rec, sim_time_s=float(rec["sim_time_s"]), line=line)
