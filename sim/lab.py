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
* moved furniture is re-estimated by the sensor network's render rule (its views are rendered
  while someone in contact with it moves, and once more when it comes to rest: see
  :mod:`anticipate.sim.sensor_network`).

Ground truth (``lab.world.ground_truth()``, ``lab.robot.ground_truth_pose()``) remains for metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.config import Config
from anticipate.geometry import angle_diff, inverse_transform_points, rectangle_corners, se2_between, wrap_angle
from anticipate.scenario import Scenario, load_scenario

__all__ = ["SimLab", "build_lab", "LocalizationCorrector", "FurnitureAwareNavigator"]


class LocalizationCorrector:
    """Fuses the sensor network's external robot pose into the robot's localization.

    The external fix is noisy (2-3 deg of yaw per fix from cameras 8-14 m away) but drift-free,
    odometry is smooth but drifts. A :class:`~anticipate.perception.robot_pose.LocalizationFilter`
    (EKF) is predicted by the odometry increments (read from the robot's own belief between two
    corrections) and updated by each new external fix, weighted by its covariance, outliers
    gated out. The robot's believed pose then moves toward the filter's estimate by at most
    ``config.perception.localization_max_step_lin/yaw`` per fix, so navigation never sees a jump
    (a larger offset is taken up over the following fixes). On the real robot AMCL plays this
    part with ``initialpose``.

    Args:
        robot: The :class:`~anticipate.sim.backend.PyBulletRobot` (``state().pose``,
            ``correct_localization``) or a :class:`~anticipate.sim.robot.SimRobot`
            (``estimated_pose``, ``correct_localization``).
        sensors: The :class:`~anticipate.sim.sensor_network.SensorNetwork`: its robot tracker's
            latest single fix is used (else the scene model's robot estimate).
        config: The typed config (default: the sensor network's, else defaults).

    Attributes:
        corrections: Fixes that moved the belief.
        rejected: Fixes gated out.
        max_step: Largest applied change of the belief, ``(m, rad)``.
    """

    def __init__(self, robot, sensors, config: Config | None = None) -> None:
        self.robot = robot
        self.sensors = sensors
        self.config = config or getattr(sensors, "config", None) or Config()
        self.cfg = self.config.perception
        self.filter = None
        self._last_stamp = -math.inf
        self._seen_updates = -1
        self._belief_after: np.ndarray | None = None
        self._time_after = math.nan
        self.corrections = 0
        self.rejected = 0
        self.max_step = np.zeros(2)

    def _belief(self) -> np.ndarray:
        if hasattr(self.robot, "estimated_pose"):
            return np.asarray(self.robot.estimated_pose(), dtype=float)
        return np.asarray(self.robot.state().pose, dtype=float)

    def _latest_fix(self):
        """``(pose, covariance, stamp)`` of the newest external estimate, or None."""
        tracker = getattr(self.sensors, "robot_tracker", None)
        latest = getattr(tracker, "latest_measurement", None)
        if callable(latest):
            m = latest()
            return None if m is None else (m[0].pose, m[0].covariance, m[1])
        est = self.sensors.scene_model().robot
        return None if est is None else (est.pose, est.covariance, est.stamp)

    @property
    def estimate(self) -> np.ndarray | None:
        """The filter's pose estimate (the belief converges to it), None before the first fix."""
        return None if self.filter is None else self.filter.x.copy()

    @property
    def covariance(self) -> np.ndarray | None:
        """The filter's ``(3, 3)`` covariance, None before the first fix."""
        return None if self.filter is None else self.filter.P.copy()

    def update(self) -> None:
        """Call every physics step: acts only when the sensor network produced a new fix."""
        from anticipate.perception.robot_pose import LocalizationFilter

        # Building a scene model costs far more than a physics step: look only when the sensor
        # network produced a new robot estimate.
        stats = getattr(self.sensors, "stats", None)
        updates = getattr(stats, "robot_updates", None)
        if updates is not None:
            if updates == self._seen_updates:
                return
            self._seen_updates = updates
        fix = self._latest_fix()
        if fix is None or fix[2] <= self._last_stamp:
            return
        pose, cov, stamp = fix
        self._last_stamp = stamp
        belief = self._belief()
        if not np.all(np.isfinite(belief)):
            return
        if self.filter is None:
            self.filter = LocalizationFilter(self.cfg, belief)
        elif self._belief_after is not None:
            # between two corrections the belief moved by odometry alone
            dt = stamp - self._time_after if math.isfinite(self._time_after) else 0.0
            self.filter.predict(se2_between(self._belief_after, belief), dt)
        if not self.filter.update(pose, cov):
            self.rejected += 1
        target = self.filter.x
        dxy = target[:2] - belief[:2]
        dth = float(angle_diff(target[2], belief[2]))
        dist = float(np.hypot(*dxy))
        if dist > self.cfg.localization_max_step_lin:
            dxy = dxy * (self.cfg.localization_max_step_lin / dist)
        dth = float(np.clip(dth, -self.cfg.localization_max_step_yaw, self.cfg.localization_max_step_yaw))
        applied = np.array([belief[0] + dxy[0], belief[1] + dxy[1], wrap_angle(belief[2] + dth)])
        self.robot.correct_localization(applied)
        self._belief_after = applied
        self._time_after = stamp
        self.max_step = np.maximum(self.max_step, [float(np.hypot(*dxy)), abs(dth)])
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
              cocarrier: bool = True, furniture_obstacles: bool = True) -> SimLab:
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
        corrector = LocalizationCorrector(robot, sensors, config)
        world.add_step_hook(lambda dt: corrector.update())
    lab = SimLab(scenario, config, world, robot, sensors, navigator, corrector=corrector)
    if cocarrier:
        lab.cocarrier = _make_cocarrier(lab, cocarrier_mode, cocarrier_params)
    if lab.cocarrier is not None:
        _connect_touchscreen(lab)
    return lab


TOUCHSCREEN_RATE = 20.0
"""Updates per simulated second of the simulated touchscreen (a person's input needs no physics
rate)."""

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
            # The person points at the robot's end: "side" is in the person's frame of the table
            # (CoCarrier.table_pose, continuous yaw), which a perceived table (theta folded to
            # [0, pi)) may have turned half a turn: the end goes out as a point of the map.
            pose = np.asarray(carrier.table_pose(value["table"]), dtype=float)
            half = 0.5 * carrier.table_length * int(value["side"])
            value["end_xy"] = [float(pose[0] + half * math.cos(pose[2])),
                               float(pose[1] + half * math.sin(pose[2]))]
        entry["value"] = value

    lab.world.add_step_hook(step, rate=TOUCHSCREEN_RATE)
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
    # (the co-carrier registers its own tick, at its policy rate)
    return carrier
