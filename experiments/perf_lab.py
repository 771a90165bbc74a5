"""The mission's speed against the simulator's own: the ``lab`` demo and the idle lab, one process.

:func:`run_lab` builds the lab the way ``anticipate demo`` does (the same functions of
:mod:`anticipate.app.commands.demo`: :func:`~anticipate.sim.lab.build_lab`, the wait for the sensor
network's first estimates, the ground-truth :class:`~anticipate.app.commands.demo.DemoMonitor`,
the mission tree and blackboard of :mod:`anticipate.trees`, the
:class:`~anticipate.app.runner.MissionRunner`), then either runs the mission or leaves the robot
standing: the same sensors, walkers, co-carrier policy and robot hooks, the world stepped by the
same ``robot.spin`` of one tick period at a time, no tree. Start-up (building, the wait for
perception, the tree's setup) is not timed. Neither run writes a tick recording or an MCAP file
(the same recording settings for both).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pybullet as p

from anticipate.app.commands.demo import DemoMonitor
from anticipate.app.runner import MissionRunner
from anticipate.config import Config
from anticipate.experiments.perf_split import StepSplit
from anticipate.scenario import load_scenario
from anticipate.scenario_specs import Scenario
from anticipate.sim.lab import build_lab
from anticipate.trees import mission_blackboard, mission_tree

__all__ = ["LabRun", "run_lab", "bench_lab"]


@dataclass
class LabRun:
    """One timed stretch of a simulated lab (:func:`run_lab`).

    Attributes:
        mission: Whether the mission tree ran.
        sim_s: Simulated time timed, s.
        wall_s: Its wall time, s.
        ticks: Ticks of the mission tree (0 for the idle lab).
        split: The per-part split.
        cameras: The external cameras' names.
        people: The people's ids.
        cocarrier: Whether the co-carrier's policy ran.
        renders: Object-view renders of the sensor network in the timed stretch.
        status: The mission's status at the end (``idle`` for the idle lab).
        hooks: The world's step hooks (their names), the robot's, the sensors', the agents'.
    """

    mission: bool
    sim_s: float
    wall_s: float
    ticks: int
    split: StepSplit
    cameras: tuple[str, ...]
    people: tuple[str, ...]
    cocarrier: bool
    renders: int
    status: str = "idle"
    hooks: tuple[str, ...] = ()

    @property
    def rtf(self) -> float:
        """Simulated over wall time."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")


def run_lab(scenario: Scenario | str = "lab", seconds: float = 120.0, *, mission: bool = True,
            seed: int | None = 0, config: Config | None = None) -> LabRun:
    """Times ``seconds`` of simulated time of the lab with the mission running or the robot standing.

    Args:
        scenario: The scenario (or its name).
        seconds: Simulated time to time, s (the mission may end sooner).
        mission: Run the built-in mission tree (False: the idle lab, no tree).
        seed: The run's seed (None: the scenario's).
        config: The config (default: defaults).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    config = config or Config()
    root = mission_tree(config, anticipation=True) if mission else None
    period = 1.0 / config.tree.tick_rate
    split = StepSplit()
    with build_lab(scenario, config, seed=seed) as lab:
        lab.wait_for_perception()
        monitor = DemoMonitor(lab)
        hooks = tuple(getattr(e[0], "__qualname__", type(e[0]).__name__) for e in lab.world._hook_rates)
        renders0 = lab.sensors.stats.renders
        status = "idle"
        if root is not None:
            areas = scenario.areas()
            bb = mission_blackboard(scenario.layout(), areas.get("table_pickup"), areas.get("chair_pickup"))
            with MissionRunner(root, lab.robot, config, bb) as runner, split.attached(lab, runner, monitor):
                w0 = time.perf_counter()
                result = runner.run(seconds)
                wall = time.perf_counter() - w0
            sim, ticks, status = result.sim_time, result.ticks, result.status
        else:
            with split.attached(lab, None, monitor):
                t0, w0 = lab.world.time, time.perf_counter()
                while lab.world.time - t0 < seconds - 1e-9:
                    lab.robot.spin(period)
                wall = time.perf_counter() - w0
            sim, ticks = lab.world.time - t0, split.calls["ticks"]
        return LabRun(mission=root is not None, sim_s=float(sim), wall_s=wall, ticks=int(ticks),
                      split=split, cameras=tuple(lab.world.cameras), people=tuple(lab.world.people),
                      cocarrier=lab.cocarrier is not None, renders=lab.sensors.stats.renders - renders0,
                      status=status, hooks=hooks)


def bench_lab(scenario: Scenario | str = "lab", seconds: float = 120.0, seed: int = 0) -> dict:
    """The mission against the idle lab (:func:`run_lab`, the mission first), then PyBullet's
    physics step and one external camera frame alone.

    Returns:
        ``mission_rtf``, ``sim_rtf_idle`` (simulated / wall time) and ``mission_over_idle``
        (their ratio); ``mission_sim_s``, ``mission_wall_s``, ``idle_sim_s``, ``idle_wall_s``,
        ``mission_ticks``, ``idle_ticks``; the split of each (``mission_split_<part>_ms_per_s``,
        ``idle_split_<part>_ms_per_s``, wall ms per simulated second, :class:`StepSplit`);
        ``sim_step_ms`` (the idle lab's wall time per physics step), ``sim_renders_per_s``
        (the idle lab's object-view renders per simulated second), ``physics_step_ms``
        (``stepSimulation`` alone, median of 240 steps), ``camera_frame_ms`` (one full
        external camera frame: colour, depth, segmentation, median of 3) and ``pybullet_numpy``
        (1 when PyBullet returns images as numpy arrays, see ``.ci/install-pybullet``).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    busy = run_lab(scenario, seconds, mission=True, seed=seed)
    idle = run_lab(scenario, busy.sim_s, mission=False, seed=seed)
    out = {"mission_rtf": busy.rtf, "sim_rtf_idle": idle.rtf, "mission_over_idle": busy.rtf / idle.rtf,
           "mission_sim_s": busy.sim_s, "mission_wall_s": busy.wall_s, "mission_ticks": float(busy.ticks),
           "idle_sim_s": idle.sim_s, "idle_wall_s": idle.wall_s, "idle_ticks": float(idle.ticks),
           **busy.split.split(busy.sim_s, busy.wall_s, prefix="mission_split_"),
           **idle.split.split(idle.sim_s, idle.wall_s, prefix="idle_split_")}
    with build_lab(scenario, seed=seed) as lab:
        world = lab.world
        steps = max(int(round(idle.sim_s / world.dt)), 1)
        out["sim_step_ms"] = 1e3 * idle.wall_s / steps
        out["sim_renders_per_s"] = idle.renders / max(idle.sim_s, 1e-9)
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
    out.update(physics_step_ms=1e3 * float(np.median(physics)), camera_frame_ms=1e3 * float(np.median(frames)),
               pybullet_numpy=float(p.isNumpyEnabled()))
    return out
