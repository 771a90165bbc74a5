"""Where a simulated lab's wall time goes, by part: :class:`StepSplit`.

A split wraps the lab's parts with timers (instance attributes shadowing the methods, the world's
step hooks, PyBullet's ``stepSimulation``) for the time it is attached. Each part's time is
*exclusive*: a timed call inside another (a render inside the object pipeline, a laser scan
inside the navigator, physics inside a hook) counts for the inner part only, so the parts never
add up to more than the wall time of the run; what remains (``loop``) is the stepping loops,
the runner's bookkeeping between ticks and the timers themselves.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pybullet as p

__all__ = ["PARTS", "SENSOR_PARTS", "StepSplit"]

SENSOR_PARTS = (
    "sensors_keypoints",        # the simulated keypoint detector (persons and robot), occlusion included
    "sensors_person_tracking",  # triangulation, tracks, Kalman filter
    "sensors_robot_pose",       # the robot's keypoints -> SE(2) fit -> its track
    "sensors_render_planning",  # which views to render (render scheduling)
    "sensors_render",           # rendering the views (colour, depth, segmentation)
    "sensors_object_detection",  # instance masks from the rendered views
    "sensors_table_chair_pose",  # per-view table and chair poses (the table pipeline, ICP)
    "sensors_object_fusion",    # cross-view fusion and object tracks
    "sensors_scene_model",      # the scene model M asked for (by the robot, the tree, the corrector)
    "sensors_scheduling",       # the network's own hook and pipeline bookkeeping
)
"""The sensor network's stages (:class:`~anticipate.sim.sensor_network.SensorNetwork`)."""

PARTS = (
    *SENSOR_PARTS,
    "robot_hook",         # the robot's step hook: joints, grippers, odometry, compliance
    "robot_control",      # its controllers at the control rate, the separation guard
    "robot_navigation",   # the cost-map navigator (planning, tracking)
    "robot_laser",        # the laser scans
    "robot_head_camera",  # head camera frames (grasp perception)
    "localization",       # the localization correction from the sensor network's estimate
    "ticks",              # the mission tree's ticks (leaf work not in another part)
    "agents_walkers",     # the people's own controllers and the crowd's steering
    "agents_cocarrier",   # the co-carrier's policy
    "monitor",            # the demo's ground-truth monitor
    "other_hooks",        # every other step hook (the touchscreen...)
    "physics",            # stepSimulation
)
"""Every timed part, in the order the bench prints them (``loop`` is the rest of the wall time)."""


class StepSplit:
    """Wall time of a simulated lab's parts (:data:`PARTS`), exclusive of the parts timed inside
    them; :meth:`attached` times a lab (and the mission runner, when one runs).

    Attributes:
        seconds: Exclusive wall time per part, s.
        calls: Calls per part.
    """

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)
        self.calls = dict.fromkeys(PARTS, 0)
        self._stack: list[float] = []
        self._restore: list[Callable[[], None]] = []

    def _timed(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        seconds, calls, stack = self.seconds, self.calls, self._stack

        def timed(*args: Any, **kwargs: Any) -> Any:
            stack.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                seconds[part] += elapsed - stack.pop()
                calls[part] += 1
                if stack:
                    stack[-1] += elapsed
        return timed

    def _wrap(self, obj: Any, name: str, part: str) -> None:
        """Shadows ``obj.name`` by its timed version (undone by :meth:`detach`)."""
        if obj is None or not hasattr(obj, name):
            return
        own = vars(obj) if hasattr(obj, "__dict__") else None
        if own is None:
            return
        had, old = name in own, own.get(name)
        setattr(obj, name, self._timed(part, getattr(obj, name)))

        def restore() -> None:
            if had:
                setattr(obj, name, old)
            else:
                vars(obj).pop(name, None)
        self._restore.append(restore)

    def attach(self, lab: Any, runner: Any = None, monitor: Any = None) -> None:
        """Wraps the parts of ``lab`` (a :class:`~anticipate.sim.lab.SimLab`), the ``runner``'s
        ticks (a :class:`~anticipate.app.runner.MissionRunner`) and the ``monitor``'s sampling
        (a :class:`~anticipate.app.commands.demo.DemoMonitor`) with timers."""
        world, sensors, robot = lab.world, lab.sensors, lab.robot
        for person in world.people.values():
            self._wrap(person, "update", "agents_walkers")
        self._wrap(sensors, "update_persons", "sensors_keypoints")
        self._wrap(sensors.keypoint_detector, "detect", "sensors_keypoints")
        self._wrap(sensors.person_tracker, "update", "sensors_person_tracking")
        self._wrap(sensors, "update_robot", "sensors_robot_pose")
        self._wrap(sensors, "update_objects", "sensors_scheduling")
        self._wrap(sensors.object_pipeline, "plan", "sensors_render_planning")
        self._wrap(sensors, "_render", "sensors_render")
        self._wrap(sensors.object_pipeline.detector, "detect", "sensors_object_detection")
        self._wrap(sensors.object_pipeline, "observe", "sensors_table_chair_pose")
        self._wrap(sensors.object_pipeline, "finish", "sensors_object_fusion")
        self._wrap(sensors, "scene_model", "sensors_scene_model")
        self._wrap(robot, "_control", "robot_control")
        self._wrap(robot.navigator, "update", "robot_navigation")
        self._wrap(robot.robot, "laser_scan", "robot_laser")
        self._wrap(robot.robot, "render_head_camera", "robot_head_camera")
        self._wrap(lab.corrector, "update", "localization")
        if runner is not None:
            self._wrap(runner, "tick_once", "ticks")
        owners = {getattr(robot, "_on_step", None): "robot_hook",
                  getattr(sensors, "step_hook", None): "sensors_scheduling",
                  getattr(lab.cocarrier, "tick", None): "agents_cocarrier",
                  getattr(getattr(world, "crowd", None), "update", None): "agents_walkers",
                  getattr(monitor, "step", None): "monitor"}
        owners.pop(None, None)
        for k, entry in enumerate(world._hook_rates):
            original = entry[0]
            wrapped = self._timed(owners.get(original, "other_hooks"), original)
            entry[0] = wrapped
            world._hooks[k] = wrapped

            def restore(entry: list = entry, original: Callable = original, wrapped: Callable = wrapped) -> None:
                if entry[0] is wrapped:
                    entry[0] = original
                if wrapped in world._hooks:
                    world._hooks[world._hooks.index(wrapped)] = original
            self._restore.append(restore)
        step_simulation = p.stepSimulation
        p.stepSimulation = self._timed("physics", step_simulation)

        def restore_physics() -> None:
            p.stepSimulation = step_simulation
        self._restore.append(restore_physics)

    def detach(self) -> None:
        """Undoes :meth:`attach` (the lab's parts run untimed again)."""
        while self._restore:
            self._restore.pop()()

    @contextmanager
    def attached(self, lab: Any, runner: Any = None, monitor: Any = None) -> Iterator[StepSplit]:
        """:meth:`attach` for the ``with`` block, :meth:`detach` after it."""
        self.attach(lab, runner, monitor)
        try:
            yield self
        finally:
            self.detach()

    def split(self, simulated: float, wall: float, prefix: str = "split_") -> dict[str, float]:
        """``<prefix><part>_ms_per_s``: wall ms per simulated second of each part, ``..._loop_...``
        the rest of ``wall`` and ``<prefix>sensors_ms_per_s`` the sensor network's stages together."""
        scale = 1e3 / simulated
        out = {f"{prefix}{k}_ms_per_s": scale * v for k, v in self.seconds.items()}
        out[f"{prefix}loop_ms_per_s"] = scale * (wall - sum(self.seconds.values()))
        out[f"{prefix}sensors_ms_per_s"] = scale * self.sensor_seconds()
        return out

    def sensor_seconds(self) -> float:
        """The sensor network's stages together, s."""
        return sum(self.seconds[k] for k in SENSOR_PARTS)
