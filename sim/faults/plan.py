"""One injected fault per run: :data:`INJECTORS` maps each fault kind to its injection.

:func:`plan_fault` draws the kind's parameters from the run's generator (which instant within
its phase, how long, how far: the seed picks them) and schedules the injection on the lab's
:class:`~anticipate.sim.faults.phases.PhaseWatch`. An :class:`Injection` records when it was
injected, its parameters and what it saw (``detail``), and at the end of the run
:meth:`Injection.observe` says whether the fault took effect. The bench's run loop calls
:meth:`Injection.after_tick` after each tick of the tree (the tick gap steps the world there).

Every fault goes in through the simulated world or the robot backend's own ports (its scene
source, the sensor network's cameras, the localization dropout, the grippers, the co-carrier, new
bodies in the world), never through the tree.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.sim.faults.phases import PhaseWatch
from anticipate.sim.faults.scene import SceneFaults
from anticipate.sim.faults.sensors import BaseCommandProbe, CameraFault, StaleProbe, busiest_camera
from anticipate.sim.faults.world import StraightWalker, free_spot, laser_sees, spot_ahead

__all__ = ["FaultContext", "Injection", "INJECTORS", "plan_fault",
           "BOX_SIZE", "TICK_GAP_S", "SECOND_PERSON_SPEED"]

BOX_SIZE = (0.5, 0.5, 0.8)
"""The box that appears in the robot's way, m."""
TICK_GAP_S = 0.5
"""Simulated time the world runs without a tick, s (on top of the tick period)."""
SECOND_PERSON_SPEED = 1.6
"""The second person's speed straight at the robot, m/s."""
_SPAWN_TRIES = 900
"""Samples of its phase (30 s) an injection waits for a free spot (a camera with views, a held
object) before it gives up."""


@dataclass
class FaultContext:
    """What an injection works with.

    Attributes:
        lab: The simulated lab.
        rng: The run's generator for the fault's parameters.
        watch: The phases of the run.
        commands: The base's command probe.
        task_object: The object the task is working on (None: unknown), for the object fault.
    """

    lab: Any
    rng: np.random.Generator
    watch: PhaseWatch
    commands: BaseCommandProbe
    task_object: Callable[[], str | None] = lambda: None
    _scene: SceneFaults | None = None

    @property
    def scene(self) -> SceneFaults:
        """The scene-model fault wrapper (installed on first use)."""
        if self._scene is None:
            self._scene = SceneFaults.install(self.lab.robot, self.lab.world)
        return self._scene

    @property
    def now(self) -> float:
        return float(self.lab.world.time)


@dataclass
class Injection:
    """A fault scheduled in a run (see the module docstring).

    Attributes:
        kind: The fault kind.
        phase: The phase it is injected in.
        delay: Seconds after the phase's first entry.
        params: Its drawn parameters.
        injected_at: When it was injected (None: not yet, or its phase never came).
        detail: What it saw (JSON-ready).
    """

    kind: str
    phase: str
    delay: float
    params: dict[str, Any] = field(default_factory=dict)
    injected_at: float | None = None
    detail: dict[str, Any] = field(default_factory=dict)
    inject_fn: Callable[[float], bool] | None = field(default=None, repr=False)
    observe_fn: Callable[[float, int], bool] | None = field(default=None, repr=False)
    after_tick_fn: Callable[[], None] | None = field(default=None, repr=False)

    def fire(self, now: float) -> bool:
        """Injects now (the phase trigger); False when it could not (it is tried again)."""
        if self.inject_fn is None or not self.inject_fn(now):
            return False
        if self.injected_at is None:
            self.injected_at = now
        return True

    def after_tick(self) -> None:
        """Called by the run loop after every tick of the tree."""
        if self.after_tick_fn is not None:
            self.after_tick_fn()

    def observe(self, end: float, stalls: int = 0) -> bool:
        """Whether the fault took effect, at the end of the run (``end``: its simulated time;
        ``stalls``: the runner's stall-guard stops)."""
        if self.injected_at is None or self.observe_fn is None:
            return False
        return bool(self.observe_fn(end, stalls))


def _schedule(ctx: FaultContext, inj: Injection, tries: int = 1) -> None:
    """Fires ``inj`` in its phase after its delay; an injection that could not (no free spot) is
    tried again at the next samples of its phase, ``tries`` times in all."""
    def fire(now: float, left: int = tries) -> None:
        if not inj.fire(now) and left > 1:
            ctx.watch.at(inj.phase, 0.0, lambda t: fire(t, left - 1))

    ctx.watch.at(inj.phase, inj.delay, fire)


# ---- scene-model faults ------------------------------------------------------------------------
def _tracks_dropped(ctx: FaultContext, inj: Injection) -> None:
    duration = float(ctx.rng.uniform(1.0, 2.0))
    inj.params["duration_s"] = duration

    def inject(now: float) -> bool:
        ctx.scene.drop_persons(now, duration)
        return True

    def observe(end: float, stalls: int) -> bool:
        inj.detail["dropped_reads"] = ctx.scene.dropped_reads
        return ctx.scene.dropped_reads > 0

    inj.inject_fn, inj.observe_fn = inject, observe


def _object_offset(ctx: FaultContext, inj: Injection) -> None:
    angle = float(ctx.rng.uniform(0.0, 2.0 * math.pi))
    yaw = math.radians(20.0) * (1.0 if ctx.rng.random() < 0.5 else -1.0)
    duration = 1.0 / float(ctx.lab.config.perception.object_rate)
    inj.params.update(offset_m=0.5, direction_rad=angle, yaw_deg=math.degrees(yaw), duration_s=duration)

    def inject(now: float) -> bool:
        model = ctx.lab.robot.scene_model()
        oid = ctx.task_object()
        if oid is None or model.object(oid) is None:
            xy = ctx.lab.robot.state().pose[:2]
            objects = sorted(model.objects, key=lambda o: math.dist(o.pose[:2], xy))
            if not objects:
                return False
            oid = objects[0].object_id
        inj.detail["object"] = oid
        ctx.scene.offset_object(oid, now, duration, 0.5 * np.array([math.cos(angle), math.sin(angle)]), yaw)
        return True

    def observe(end: float, stalls: int) -> bool:
        inj.detail["offset_reads"] = ctx.scene.offset_reads
        return ctx.scene.offset_reads > 0

    inj.inject_fn, inj.observe_fn = inject, observe


def _scene_delayed(ctx: FaultContext, inj: Injection) -> None:
    inj.params["delay_s"] = 0.5

    def inject(now: float) -> bool:
        # the samples start now: the delay takes effect 0.5 s later with a full buffer
        ctx.scene.delay(now + 0.5, 0.5)
        return True

    def observe(end: float, stalls: int) -> bool:
        inj.detail["delayed_reads"] = ctx.scene.delayed_reads
        return ctx.scene.delayed_reads > 0

    inj.inject_fn, inj.observe_fn = inject, observe


# ---- sensor faults -----------------------------------------------------------------------------
def _camera_fault(fault: str, duration: float) -> Callable[[FaultContext, Injection], None]:
    def make(ctx: FaultContext, inj: Injection) -> None:
        inj.params["duration_s"] = duration if math.isfinite(duration) else "rest of the run"
        holder: dict[str, Any] = {}
        sensors = ctx.lab.sensors

        def inject(now: float) -> bool:
            camera = busiest_camera(sensors)
            if camera is None:
                return False
            holder["fault"] = CameraFault(sensors, ctx.lab.world, camera, fault, duration)
            holder["updates"] = sensors.stats.person_updates
            inj.detail["camera"] = camera
            return True

        def observe(end: float, stalls: int) -> bool:
            cf: CameraFault = holder["fault"]
            inj.detail.update(views_before=cf.views_before, views_during=cf.views_during, nan_views=cf.nan_views)
            if fault == "nan_keypoints":
                return cf.nan_views > 0
            return cf.views_before > 0 and cf.views_during == 0 and sensors.stats.person_updates > holder["updates"]

        inj.inject_fn, inj.observe_fn = inject, observe

    return make


def _odometry(duration: float) -> Callable[[FaultContext, Injection], None]:
    def make(ctx: FaultContext, inj: Injection) -> None:
        inj.params["duration_s"] = duration if math.isfinite(duration) else "for good"
        holder: dict[str, StaleProbe] = {}

        def inject(now: float) -> bool:
            ctx.lab.robot.simulate_localization_dropout(duration)
            holder["probe"] = StaleProbe(ctx.lab, ctx.commands)
            return True

        def observe(end: float, stalls: int) -> bool:
            probe = holder["probe"]
            stop = probe.stale_to_stop()
            inj.detail.update(stale_at=probe.stale_at, fresh_at=probe.fresh_at, stale_to_stop_s=stop,
                              held=probe.held(end))
            recovered = probe.fresh_at is not None or not math.isfinite(duration)
            return probe.stale_at is not None and probe.held(end) and recovered

        inj.inject_fn, inj.observe_fn = inject, observe

    return make


# ---- world faults ------------------------------------------------------------------------------
def _grasp_slip(ctx: FaultContext, inj: Injection) -> None:
    lab = ctx.lab
    pick = float(ctx.rng.random())
    state: dict[str, Any] = {"regrasp_at": None}

    def watch_regrasp(dt: float) -> None:
        if state["regrasp_at"] is None and all(lab.robot.grasp_detected(a) for a in lab.robot.arms):
            state["regrasp_at"] = float(lab.world.time)
            lab.world.remove_step_hook(watch_regrasp)

    def inject(now: float) -> bool:
        held = [a for a in lab.robot.arms if lab.robot.grasp_detected(a)]
        if not held:
            return False
        arm = held[min(int(pick * len(held)), len(held) - 1)]
        if not lab.robot.robot.grippers.slip(arm):
            return False
        inj.detail["arm"] = arm
        lab.world.add_step_hook(watch_regrasp, rate=10.0)
        return True

    def observe(end: float, stalls: int) -> bool:
        inj.detail["regrasp_at"] = state["regrasp_at"]
        return state["regrasp_at"] is not None

    inj.inject_fn, inj.observe_fn = inject, observe


def _cocarrier_let_go(ctx: FaultContext, inj: Injection) -> None:
    lab = ctx.lab

    def inject(now: float) -> bool:
        if lab.cocarrier is None:
            return False
        inj.detail["table"] = lab.cocarrier.table_id
        lab.cocarrier.let_go()
        return True

    def observe(end: float, stalls: int) -> bool:
        carrier = lab.cocarrier
        let_go = [e.time for e in carrier.events if e.name == "let_go"]
        table = inj.detail.get("table")
        released = (table is not None and not lab.robot.holding(table)
                    and lab.world.object_height(table) < 0.02)
        inj.detail.update(let_go_at=let_go[0] if let_go else None, table_released_safely=bool(released))
        return bool(let_go)

    inj.inject_fn, inj.observe_fn = inject, observe


def _box_in_way(ctx: FaultContext, inj: Injection) -> None:
    lab = ctx.lab
    distance = float(ctx.rng.uniform(1.8, 2.8))
    inj.params.update(distance_m=distance, size_m=list(BOX_SIZE))
    grid = lab.world.static_map()
    state: dict[str, Any] = {"seen_at": None, "until": math.inf}

    def look(dt: float) -> None:
        now = float(lab.world.time)
        if state["seen_at"] is None and laser_sees(lab, state["xy"], BOX_SIZE):
            state["seen_at"] = now
        if state["seen_at"] is not None or now > state["until"]:
            lab.world.remove_step_hook(look)

    def inject(now: float) -> bool:
        radius = 0.5 * math.hypot(BOX_SIZE[0], BOX_SIZE[1])
        spot = spot_ahead(lab, distance, radius + 0.05, grid, nearest=1.5)
        if spot is None:
            return False
        yaw = float(lab.robot.ground_truth_pose()[2])
        lab.world.add_static_box("fault_box", spot, BOX_SIZE, yaw)
        state.update(xy=spot, until=now + 5.0)
        inj.detail["box_xy"] = [round(float(v), 3) for v in spot]
        lab.world.add_step_hook(look, rate=10.0)
        return True

    def observe(end: float, stalls: int) -> bool:
        inj.detail["laser_saw_it_at"] = state["seen_at"]
        return state["seen_at"] is not None

    inj.inject_fn, inj.observe_fn = inject, observe


def _tick_gap(ctx: FaultContext, inj: Injection) -> None:
    inj.params["gap_s"] = TICK_GAP_S
    state = {"pending": False, "done": False}

    def inject(now: float) -> bool:
        state["pending"] = True
        return True

    def after_tick() -> None:
        if state["pending"] and not state["done"]:
            state["done"] = True
            inj.detail["gap_at"] = ctx.now
            ctx.lab.world.run(TICK_GAP_S)  # the world goes on, the tree is not ticked

    def observe(end: float, stalls: int) -> bool:
        inj.detail["stall_stops"] = stalls
        return bool(state["done"]) and stalls > 0

    inj.inject_fn, inj.observe_fn, inj.after_tick_fn = inject, observe, after_tick


def _second_person(ctx: FaultContext, inj: Injection) -> None:
    lab = ctx.lab
    distance = float(ctx.rng.uniform(3.5, 5.0))
    inj.params.update(distance_m=distance, speed_mps=SECOND_PERSON_SPEED)
    grid = lab.world.static_map()
    state: dict[str, Any] = {"walker": None, "stops0": None, "stopped_seen": False, "guard": False}

    def guard_status():
        fn = getattr(lab.robot, "separation_status", None)
        return fn() if callable(fn) else None

    def sample(walker: StraightWalker) -> None:
        status = guard_status()
        if status is not None:
            state["guard"] = True
            if getattr(status, "state", None) == "stopped" and walker.state in ("approach", "stopping"):
                state["stopped_seen"] = True

    def inject(now: float) -> bool:
        spot = spot_ahead(lab, distance, 0.4, grid, nearest=3.0)
        if spot is None:
            return False
        robot_xy = np.asarray(lab.robot.ground_truth_pose()[:2], dtype=float)
        facing = math.atan2(robot_xy[1] - spot[1], robot_xy[0] - spot[0])
        person = lab.world.add_person("second_person", (float(spot[0]), float(spot[1]), facing))
        away = _walk_off_point(lab, spot, facing, grid)
        status = guard_status()
        state["stops0"] = getattr(status, "stops", None)
        state["walker"] = StraightWalker(lab, person, SECOND_PERSON_SPEED, away, on_sample=sample)
        inj.detail["spawn_xy"] = [round(float(v), 3) for v in spot]
        return True

    def observe(end: float, stalls: int) -> bool:
        walker: StraightWalker = state["walker"]
        status = guard_status()
        stops = getattr(status, "stops", None)
        more_stops = stops is not None and state["stops0"] is not None and stops > state["stops0"]
        inj.detail.update(guard_available=state["guard"], min_clearance_m=walker.min_clearance,
                          walking_min_clearance_m=walker.walking_min_clearance,
                          robot_speed_at_closest_mps=walker.robot_speed_at_min,
                          robot_approach_at_closest_mps=walker.approach_speed_at_min,
                          guard_stopped=bool(state["stopped_seen"] or more_stops))
        return bool(state["stopped_seen"] or more_stops)

    inj.inject_fn, inj.observe_fn = inject, observe


def _walk_off_point(lab, spot: np.ndarray, facing: float, grid) -> np.ndarray:
    """Where the second person walks off to: 2.5 m to the side of its approach with the more free
    floor, else back where it came from."""
    for sign in (1.0, -1.0):
        side = facing + sign * 0.5 * math.pi
        for dist in (2.5, 1.8, 1.2):
            q = spot + dist * np.array([math.cos(side), math.sin(side)])
            if free_spot(lab, q, 0.4, grid, person_margin=0.0):
                return q
    return spot


_Maker = Callable[[FaultContext, Injection], None]

INJECTORS: dict[str, tuple[str, tuple[float, float], _Maker]] = {
    "tracks_dropped": ("near_person", (0.0, 1.5), _tracks_dropped),
    "object_offset": ("driving", (0.5, 3.0), _object_offset),
    "keypoints_nan": ("moving", (0.5, 4.0), _camera_fault("nan_keypoints", 5.0)),
    "odometry_frozen": ("driving", (0.5, 3.0), _odometry(3.0)),
    "odometry_lost": ("driving", (0.5, 3.0), _odometry(math.inf)),
    "scene_delayed": ("driving", (0.0, 2.0), _scene_delayed),
    "camera_dead": ("driving", (0.5, 4.0), _camera_fault("dead", math.inf)),
    "grasp_slip": ("pushing", (0.5, 3.0), _grasp_slip),
    "cocarrier_let_go": ("guide", (0.5, 4.0), _cocarrier_let_go),
    "box_in_way": ("driving", (0.5, 3.0), _box_in_way),
    "tick_gap": ("moving", (0.5, 4.0), _tick_gap),
    "second_person": ("driving", (0.5, 3.0), _second_person),
}
"""Fault kind -> (phase, range of the delay after the phase's first entry in s, its maker)."""

_RETRIED = {"box_in_way", "second_person", "object_offset", "keypoints_nan", "camera_dead", "grasp_slip"}
"""Kinds whose injection may have to wait for a free spot, a camera with views or a held object."""


def plan_fault(kind: str, ctx: FaultContext) -> Injection:
    """Draws ``kind``'s parameters from ``ctx.rng`` and schedules it (see the module docstring).

    Raises:
        ValueError: An unknown kind.
    """
    if kind not in INJECTORS:
        raise ValueError(f"fault kind must be one of {tuple(INJECTORS)}, got {kind!r}")
    phase, (lo, hi), make = INJECTORS[kind]
    inj = Injection(kind, phase, float(ctx.rng.uniform(lo, hi)))
    make(ctx, inj)
    _schedule(ctx, inj, _SPAWN_TRIES if kind in _RETRIED else 1)
    return inj
