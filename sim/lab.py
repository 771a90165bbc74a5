"""The simulated lab assembled: world, robot backend, navigation, sensor network, co-carrier.

:func:`build_lab` is what every simulated command uses (``demo``, ``bench``, ``sim-bridge``,
``snapshot``): it wires the parts so that the robot acts on perception only:

* the robot backend's scene model is the sensor network's output (rendered images and
  simulated detections), never the simulator's ground truth;
* the robot's localization is its drifting odometry, corrected by the sensor network's external
  pose estimate (paper Sec. III-B) when ``localization_correction`` is on;
* navigation is the cost-map navigator (:class:`anticipate.control.navigator.BackendNavigator`)
  fed by the robot's own laser and, as one more source, Alg. 1's virtual cloud;
* a person with the role ``co-carrier`` is driven by :class:`anticipate.sim.cocarrier.CoCarrier`;
  the baseline's touchscreen (``robot.touchscreen_input()``) delivers its choice of table and end
  ``baseline.touchscreen_delay`` s after it stands at the table;
* the navigator plans around the perceived furniture (:class:`FurnitureAwareNavigator`): the
  laser sees little of a table;
* the cameras around the robot are re-rendered every few seconds (:class:`WorkspaceRefresh`) so
  furniture moved away from its tracked pose is re-estimated.

Ground truth (``lab.world.ground_truth()``, ``lab.robot.ground_truth_pose()``) remains for metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.config import Config
from anticipate.geometry import angle_diff, inverse_transform_points, rectangle_corners, wrap_angle
from anticipate.scenario import Scenario, load_scenario

__all__ = ["SimLab", "build_lab", "LocalizationCorrector", "FurnitureAwareNavigator", "WorkspaceRefresh"]


class LocalizationCorrector:
    """Blends the sensor network's external robot pose into the robot's localization.

    The external estimate is noisy but drift-free, odometry is smooth but drifts: at each new
    external estimate the localization moves a fraction ``gain`` of the way toward it (a
    complementary filter; on the real robot AMCL plays this part with ``initialpose``). Estimates
    whose position std exceeds ``max_std`` are ignored.

    Args:
        robot: The :class:`~anticipate.sim.backend.PyBulletRobot`.
        sensors: The :class:`~anticipate.sim.sensor_network.SensorNetwork`.
        gain: Blend fraction per external estimate, 0..1.
        max_std: Largest accepted position std of an estimate, m.
    """

    def __init__(self, robot, sensors, gain: float = 0.3, max_std: float = 0.05) -> None:
        self.robot = robot
        self.sensors = sensors
        self.gain = gain
        self.max_std = max_std
        self._last_stamp = -math.inf
        self._seen_updates = -1
        self.corrections = 0

    def update(self) -> None:
        # Building the scene model costs far more than a physics step: look only when the sensor
        # network produced a new robot estimate.
        stats = getattr(self.sensors, "stats", None)
        updates = getattr(stats, "robot_updates", None)
        if updates is not None:
            if updates == self._seen_updates:
                return
            self._seen_updates = updates
        model = self.sensors.scene_model()
        est = model.robot
        if est is None or est.stamp <= self._last_stamp:
            return
        self._last_stamp = est.stamp
        cov = np.asarray(est.covariance, dtype=float)
        if not np.all(np.isfinite(est.pose)) or math.sqrt(max(cov[0, 0], cov[1, 1])) > self.max_std:
            return
        current = self.robot.state().pose
        dxy = np.asarray(est.pose[:2]) - current[:2]
        dth = angle_diff(est.pose[2], current[2])
        blended = np.array([current[0] + self.gain * dxy[0], current[1] + self.gain * dxy[1],
                            wrap_angle(current[2] + self.gain * dth)])
        self.robot.correct_localization(blended)
        self.corrections += 1


class FurnitureAwareNavigator:
    """The cost-map navigator with the perceived furniture as obstacles.

    The laser sees little of a table (thin legs below a tabletop that the base does not fit
    under), so tables and chairs of the scene model (the sensor network's estimates, never
    ground truth) are added to the navigation maps: into the global planner's map when a
    navigation starts (re-planned when the goal moves to another object) and as one more
    cost-map source (``furniture``) re-marked at the replan rate. The object the goal is next to
    (within ``goal_clearance`` of its footprint: the one to grasp or to leave) is left out, or
    the goal would lie in its inflation.

    Same protocol as :class:`~anticipate.control.navigator.BackendNavigator` (which it wraps).

    Args:
        inner: The :class:`~anticipate.control.navigator.BackendNavigator`.
        static_map: Walls and fixed obstacles.
        config: The typed config.
        footprint_radius: Robot base radius, m.
        scene_source: Returns the current scene model.
        goal_clearance: Objects whose footprint is this close to the goal are left out, m.
    """

    def __init__(self, inner, static_map, config: Config, footprint_radius: float,
                 scene_source, goal_clearance: float = 0.6) -> None:
        self.inner = inner
        self.static_map = static_map
        self.config = config
        self.footprint_radius = float(footprint_radius)
        self.scene_source = scene_source
        self.goal_clearance = float(goal_clearance)
        self._points = np.zeros((0, 2))
        self._excluded: str | None = None
        self._goal: np.ndarray | None = None
        self._next_mark = -math.inf
        self.replans = 0

    # ---- furniture -----------------------------------------------------------------------
    def _objects(self):
        try:
            return list(self.scene_source().objects)
        except Exception:  # a scene model that cannot be read adds nothing
            return []

    @staticmethod
    def _footprint_distance(obj, xy) -> float:
        local = inverse_transform_points(obj.pose, np.asarray(xy, float)[None, :2])[0]
        dx = max(abs(local[0]) - 0.5 * obj.size[0], 0.0)
        dy = max(abs(local[1]) - 0.5 * obj.size[1], 0.0)
        return float(math.hypot(dx, dy))

    def _nearest_to_goal(self, objects, goal) -> str | None:
        best = None
        for obj in objects:
            d = self._footprint_distance(obj, goal[:2])
            if d < self.goal_clearance and (best is None or d < best[0]):
                best = (d, obj.object_id)
        return None if best is None else best[1]

    def _rebuild(self, goal) -> None:
        from anticipate.control.global_planner import GlobalPlanner
        from anticipate.scene import StaticMap

        objects = self._objects()
        self._excluded = self._nearest_to_goal(objects, goal)
        kept = [o for o in objects if o.object_id != self._excluded and np.all(np.isfinite(o.pose))]
        sm = self.static_map
        occ = np.array(sm.occupancy, dtype=bool, copy=True)
        res = float(sm.resolution)
        outline = []
        for obj in kept:
            length, width = float(obj.size[0]), float(obj.size[1])
            corners = rectangle_corners(obj.pose, length, width)
            lo = np.floor((corners.min(axis=0) - np.asarray(sm.origin)) / res).astype(int)
            hi = np.ceil((corners.max(axis=0) - np.asarray(sm.origin)) / res).astype(int)
            c0, r0 = max(lo[0], 0), max(lo[1], 0)
            c1, r1 = min(hi[0], occ.shape[1]), min(hi[1], occ.shape[0])
            if c1 <= c0 or r1 <= r0:
                continue
            cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
            centres = np.column_stack([sm.origin[0] + (cols.ravel() + 0.5) * res,
                                       sm.origin[1] + (rows.ravel() + 0.5) * res])
            local = inverse_transform_points(obj.pose, centres)
            inside = (np.abs(local[:, 0]) <= 0.5 * length) & (np.abs(local[:, 1]) <= 0.5 * width)
            occ[rows.ravel()[inside], cols.ravel()[inside]] = True
            # outline samples every half cell for the local cost map
            for a, b in zip(corners, np.roll(corners, -1, axis=0)):
                n = max(int(np.ceil(np.hypot(*(b - a)) / (0.5 * res))), 1)
                t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
                outline.append(a + t * (b - a))
        self._points = np.vstack(outline) if outline else np.zeros((0, 2))
        nav = self.inner.navigator
        nav.global_planner = GlobalPlanner(StaticMap(occ, res, tuple(sm.origin)), self.config.nav,
                                           self.footprint_radius)
        nav.costmap.clear_source("furniture")
        self._next_mark = -math.inf
        self.replans += 1

    def _mark(self, now: float) -> None:
        if now < self._next_mark:
            return
        self._next_mark = now + 1.0 / max(self.config.nav.replan_rate, 1e-6)
        if len(self._points):
            self.inner.navigator.costmap.mark("furniture", self._points, now)

    # ---- the navigator protocol ----------------------------------------------------------
    @property
    def costmap(self):
        return self.inner.costmap

    @property
    def path(self):
        return self.inner.path

    def start(self, goal, tolerance: float | None = None, yaw_tolerance: float | None = None) -> None:
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if goal.shape == (3,) and np.all(np.isfinite(goal)):
            self._goal = goal.copy()
            self._rebuild(goal)
        self.inner.start(goal, tolerance, yaw_tolerance)

    def update_goal(self, goal) -> None:
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if goal.shape == (3,) and np.all(np.isfinite(goal)):
            if self._nearest_to_goal(self._objects(), goal) != self._excluded:
                self._rebuild(goal)
                self.inner.navigator._needs_plan = True
            self._goal = goal.copy()
        self.inner.update_goal(goal)

    def cancel(self) -> None:
        self.inner.cancel()

    def status(self):
        return self.inner.status()

    def set_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        self.inner.set_virtual_obstacles(points, stamp)

    def update(self, dt: float, state):
        self._mark(float(state.stamp))
        return self.inner.update(dt, state)


class WorkspaceRefresh:
    """Re-renders, every ``period`` s, the external cameras that see the robot's surroundings.

    The sensor network re-renders an object's views while a person or the robot is near the
    object's *tracked* pose; furniture carried away from it (or pushed) leaves that neighbourhood,
    and its track would stay where it was. Where the robot works is where furniture moves, so the
    cameras seeing the ground ``radius`` around the robot are rendered (at most ``max_views``, the
    least recently rendered first) and the tracker sees the furniture's new poses; with them the
    camera rendered longest ago (round robin over the room).

    Args:
        lab: The :class:`SimLab`.
        period: Seconds between refreshes.
        radius: Ground points this far around the robot must be in view, m.
        max_views: Cameras rendered per refresh.
    """

    def __init__(self, lab: "SimLab", period: float = 3.0, radius: float = 1.0, max_views: int = 1) -> None:
        self.lab = lab
        self.period = float(period)
        self.radius = float(radius)
        self.max_views = int(max_views)
        self._next = lab.world.time + self.period
        self._last: dict[str, float] = {}
        self.refreshes = 0

    def _sees(self, cam, points: np.ndarray) -> bool:
        from anticipate.perception.pointcloud import project_points

        uv, d = project_points(points, cam.intrinsics, cam.pose)
        ok = (np.all(np.isfinite(uv), axis=1) & (d > cam.near) & (d < cam.far)
              & (uv[:, 0] >= 0) & (uv[:, 0] < cam.intrinsics.width)
              & (uv[:, 1] >= 0) & (uv[:, 1] < cam.intrinsics.height))
        return bool(ok.sum() >= 3)

    def step(self, dt: float) -> None:
        world = self.lab.world
        if world.time + 1e-9 < self._next:
            return
        self._next = world.time + self.period
        x, y, _ = self.lab.robot.state().pose
        ring = np.array([[x + self.radius * math.cos(a), y + self.radius * math.sin(a), 0.4]
                         for a in np.linspace(0.0, 2.0 * math.pi, 6, endpoint=False)])
        names = [n for n, cam in world.cameras.items() if self._sees(cam, ring)]
        names.sort(key=lambda n: self._last.get(n, -math.inf))
        names = names[: self.max_views]
        # and, round robin, the camera rendered longest ago: furniture carried away from where
        # nobody works any more (a pickup area) loses its old track too
        oldest = min(world.cameras, key=lambda n: self._last.get(n, -math.inf), default=None)
        if oldest is not None and oldest not in names:
            names.append(oldest)
        if not names:
            return
        for n in names:
            self._last[n] = world.time
        self.lab.sensors.update_objects(world.time, cameras=names)
        self.refreshes += 1


@dataclass
class SimLab:
    """The parts of a simulated run (see :func:`build_lab`)."""

    scenario: Scenario
    config: Config
    world: Any
    robot: Any
    sensors: Any
    navigator: Any
    cocarrier: Any = None
    corrector: LocalizationCorrector | None = None
    extras: dict = field(default_factory=dict)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> "SimLab":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def build_lab(scenario: Scenario | str, config: Config | None = None, *, seed: int | None = None,
              gui: bool = False, localization_correction: bool = True,
              cocarrier_mode: str = "anticipation", cocarrier_params: Any = None,
              cocarrier: bool = True, furniture_obstacles: bool = True,
              workspace_refresh: bool = True) -> SimLab:
    """Builds the simulated lab of ``scenario``.

    Args:
        scenario: A :class:`Scenario` or a name/path for :func:`load_scenario`.
        config: The typed config (default: defaults).
        seed: Overrides the scenario's seed.
        gui: Opens a PyBullet window.
        localization_correction: Correct odometry drift with the sensor network's estimate.
        cocarrier_mode: ``anticipation`` (the person lets the robot finish) or ``baseline``
            (the person sets the table down where they judge it arrived).
        cocarrier_params: A subject name (``subject_1``...) or a parameter mapping overriding the
            scenario person's ``params``.
        cocarrier: Drive the scenario's co-carrier person (False leaves them idle).
        furniture_obstacles: Navigate around the perceived furniture
            (:class:`FurnitureAwareNavigator`).
        workspace_refresh: Re-render the cameras around the robot periodically
            (:class:`WorkspaceRefresh`), so moved furniture is re-estimated.
    """
    from anticipate.control.navigator import BackendNavigator
    from anticipate.sim.backend import PyBulletRobot
    from anticipate.sim.sensor_network import SensorNetwork
    from anticipate.sim.world import SimWorld

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    config = config or Config()
    world = SimWorld(scenario, gui=gui, seed=seed, config=config)
    holder: dict[str, Any] = {}
    robot = PyBulletRobot(world, config, scene_source=lambda: _cached_scene_model(holder))
    sensors = SensorNetwork(world, config, robot=robot.robot)
    holder["sensors"] = sensors
    navigator = BackendNavigator(world.static_map(), config, robot.footprint_radius,
                                 scan_source=robot.laser_scan)
    if furniture_obstacles:
        navigator = FurnitureAwareNavigator(navigator, world.static_map(), config,
                                            robot.footprint_radius, robot.scene_model)
    robot.set_navigator(navigator)
    world.add_step_hook(sensors.step_hook)
    corrector = None
    if localization_correction:
        corrector = LocalizationCorrector(robot, sensors)
        world.add_step_hook(lambda dt: corrector.update())
    lab = SimLab(scenario, config, world, robot, sensors, navigator, corrector=corrector)
    if workspace_refresh:
        refresh = WorkspaceRefresh(lab)
        world.add_step_hook(refresh.step)
        lab.extras["workspace_refresh"] = refresh
    if cocarrier:
        lab.cocarrier = _make_cocarrier(lab, cocarrier_mode, cocarrier_params)
    if lab.cocarrier is not None:
        _connect_touchscreen(lab)
    return lab


_TOUCHSCREEN_RESET_STATES = ("approach", "idle", "done")
"""Co-carrier states in which it is on its way to the next table: the old entry is cleared."""


def _connect_touchscreen(lab: SimLab) -> None:
    """The baseline's touchscreen: the co-carrier's choice (table, the robot's end) is entered
    ``baseline.touchscreen_delay`` s after it stands at its end of the table (state ``wait``)."""
    from anticipate.control.baseline import TouchscreenModel

    carrier = lab.cocarrier
    model = TouchscreenModel(lab.config.baseline.touchscreen_delay)
    entry: dict[str, Any] = {"value": None}

    def step(dt: float) -> None:
        intent = carrier.intent()
        if intent["state"] in _TOUCHSCREEN_RESET_STATES:
            model.reset()
            entry["value"] = None
            return
        standing = intent["state"] == "wait"
        value = model.update(lab.world.time, standing, intent["table"], intent["side"])
        if value is not None and value.get("table") in lab.world.object_bodies:
            # The person points at the robot's end: "side" is in the table body's frame, which a
            # perceived table (theta folded to [0, pi)) may have turned half a turn.
            pose = np.asarray(lab.world.object_pose(value["table"]), dtype=float)
            half = 0.5 * carrier.table_length * int(value["side"])
            value["end_xy"] = [float(pose[0] + half * math.cos(pose[2])),
                               float(pose[1] + half * math.sin(pose[2]))]
        entry["value"] = value

    lab.world.add_step_hook(step)
    lab.robot.set_touchscreen(lambda: None if entry["value"] is None else dict(entry["value"]))
    lab.extras["touchscreen"] = model


def _cached_scene_model(holder: dict):
    """The sensor network's scene model, built once per simulated instant (leaves ask for it
    several times per tick; nothing changes between world steps)."""
    sensors = holder["sensors"]
    now = sensors.world.time
    cached = holder.get("scene")
    if cached is None or cached[0] != now:
        cached = (now, sensors.scene_model())
        holder["scene"] = cached
    return cached[1]


def _make_cocarrier(lab: SimLab, mode: str, params: Any):
    from anticipate.sim.cocarrier import CoCarrier, cocarrier_params

    spec = next((p for p in lab.scenario.people if p.role == "co-carrier"), None)
    if spec is None:
        return None
    person = lab.world.people[spec.person_id]
    areas = lab.scenario.areas()
    pickup = areas.get("table_pickup")
    if pickup is None:
        return None
    merged = cocarrier_params(params if params is not None else spec.params, where=f"people.{spec.person_id}.params", mode=mode)
    tables = [f.object_id for f in lab.scenario.furniture if f.cls == "table"]
    table_spec = next((f for f in lab.scenario.furniture if f.cls == "table"), None)
    length, width = (table_spec.size[0], table_spec.size[1]) if table_spec is not None else (1.6, 0.8)

    def robot_holding(table_id: str) -> bool:
        return lab.robot.holding(table_id)

    carrier = CoCarrier(person, lab.world, merged, np.random.default_rng(lab.world.seed + 7919),
                        tables=tables, pickup_area=pickup, slots=lab.scenario.layout().slots,
                        robot_holding=robot_holding, table_length=length, table_width=width)
    lab.world.add_step_hook(carrier.tick)
    return carrier
