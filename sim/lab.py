"""The simulated lab assembled: world, robot backend, navigation, sensor network, co-carrier.

:func:`build_lab` is what every simulated command uses (``demo``, ``bench``, ``sim-bridge``,
``snapshot``): it wires the parts so that the robot acts on perception only:

* the robot backend's scene model is the sensor network's output (rendered images and
  simulated detections), never the simulator's ground truth;
* the robot's localization is its drifting odometry, corrected by the sensor network's external
  pose estimate (paper Sec. III-B) when ``localization_correction`` is on
  (:class:`~anticipate.perception.localization_corrector.LocalizationCorrector`);
* navigation is the cost-map navigator (:class:`anticipate.control.navigator.BackendNavigator`)
  fed by the robot's own laser and, as one more source, Alg. 1's virtual cloud;
* a person with the role ``co-carrier`` is driven by :class:`anticipate.sim.cocarrier.CoCarrier`;
  the baseline's touchscreen (``robot.touchscreen_input()``) delivers its choice of table and end
  ``baseline.touchscreen_delay`` s after it stands at the table (:mod:`anticipate.sim.touchscreen`);
* the navigator plans around the perceived furniture
  (:class:`~anticipate.control.furniture_navigator.FurnitureAwareNavigator`): the laser sees
  little of a table;
* moved furniture is re-estimated by the sensor network's render rule (its views are rendered
  while someone in contact with it moves, and once more when it comes to rest: see
  :mod:`anticipate.sim.render_scheduling`).

Ground truth (``lab.world.ground_truth()``, ``lab.robot.ground_truth_pose()``) remains for metrics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.cocarrier_params import CoCarrierParams, cocarrier_params
from anticipate.config import Config
from anticipate.control.furniture_navigator import FurnitureAwareNavigator
from anticipate.control.navigator import BackendNavigator
from anticipate.furniture import TABLE_SIZE
from anticipate.perception.localization_corrector import LocalizationCorrector
from anticipate.scenario import load_scenario
from anticipate.scenario_specs import Scenario
from anticipate.scene import SceneModel
from anticipate.sim.backend import PyBulletRobot
from anticipate.sim.cocarrier import CoCarrier
from anticipate.sim.sensor_network import SensorNetwork
from anticipate.sim.touchscreen import connect_touchscreen
from anticipate.sim.world import SimWorld

__all__ = ["PERCEPTION_WARMUP_S", "SimLab", "build_lab"]

PERCEPTION_WARMUP_S = 3.0
"""Longest time the lab runs before a mission, waiting for the sensor network's first estimate
of every piece of furniture (the robot starts once its perception service is up), s."""


@dataclass
class SimLab:
    """The parts of a simulated run (see :func:`build_lab`).

    Attributes:
        scenario: The scenario.
        config: The typed config.
        world: The simulated world.
        robot: The robot backend.
        sensors: The sensor network (the robot's scene model).
        navigator: The backend's navigator.
        cocarrier: The co-carrier's policy, None without one.
        corrector: The localization correction, None when off.
        extras: Further parts by name (``touchscreen``: the baseline's touchscreen model).
    """

    scenario: Scenario
    config: Config
    world: SimWorld
    robot: PyBulletRobot
    sensors: SensorNetwork
    navigator: BackendNavigator | FurnitureAwareNavigator
    cocarrier: CoCarrier | None = None
    corrector: LocalizationCorrector | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    def wait_for_perception(self, max_time: float = PERCEPTION_WARMUP_S) -> None:
        """Steps the world (0.1 s at a time, at most ``max_time``) until the robot's scene model
        holds every piece of furniture of the scenario."""
        wanted = {f.object_id for f in self.scenario.furniture}
        steps = max(1, int(round(0.1 / self.world.dt)))
        t0 = self.world.time
        while self.world.time - t0 < max_time:
            if wanted <= {o.object_id for o in self.robot.scene_model().objects}:
                return
            self.world.step(steps)

    def close(self) -> None:
        """Closes the world."""
        self.world.close()

    def __enter__(self) -> SimLab:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def build_lab(scenario: Scenario | str, config: Config | None = None, *, seed: int | None = None,
              gui: bool = False, localization_correction: bool = True,
              cocarrier_mode: str = "anticipation",
              cocarrier_params: str | dict[str, Any] | CoCarrierParams | None = None,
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
            (:class:`~anticipate.control.furniture_navigator.FurnitureAwareNavigator`).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    config = config or Config()
    world = SimWorld(scenario, gui=gui, seed=seed, config=config)
    holder: dict[str, Any] = {}
    robot = PyBulletRobot(world, config, scene_source=lambda: _cached_scene_model(holder))
    sensors = SensorNetwork(world, config, robot=robot.robot)
    holder["sensors"] = sensors
    navigator: BackendNavigator | FurnitureAwareNavigator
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
        lab.extras["touchscreen"] = connect_touchscreen(lab.world, lab.cocarrier,
                                                        lab.config.baseline.touchscreen_delay,
                                                        lab.robot.set_touchscreen)
    return lab


def _cached_scene_model(holder: dict[str, Any]) -> SceneModel:
    """The sensor network's scene model, built once per simulated instant (leaves ask for it
    several times per tick; nothing changes between world steps)."""
    sensors = holder["sensors"]
    now = sensors.world.time
    cached = holder.get("scene")
    if cached is None or cached[0] != now:
        cached = (now, sensors.scene_model())
        holder["scene"] = cached
    return cached[1]


def _make_cocarrier(lab: SimLab, mode: str,
                    params: str | dict[str, Any] | CoCarrierParams | None) -> CoCarrier | None:
    spec = next((p for p in lab.scenario.people if p.role == "co-carrier"), None)
    if spec is None:
        return None
    person = lab.world.people[spec.person_id]
    areas = lab.scenario.areas()
    pickup = areas.get("table_pickup")
    if pickup is None:
        return None
    merged = cocarrier_params(params if params is not None else spec.params,
                              where=f"people.{spec.person_id}.params", mode=mode)
    tables = [f.object_id for f in lab.scenario.furniture if f.cls == "table"]
    table_spec = next((f for f in lab.scenario.furniture if f.cls == "table"), None)
    length, width = (table_spec.size[0], table_spec.size[1]) if table_spec is not None else TABLE_SIZE[:2]

    def robot_holding(table_id: str) -> bool:
        return lab.robot.holding(table_id)

    carrier = CoCarrier(person, lab.world, merged, np.random.default_rng(lab.world.seed + 7919),
                        tables=tables, pickup_area=pickup, slots=lab.scenario.layout().slots,
                        robot_holding=robot_holding, table_length=length, table_width=width)
    # (the co-carrier registers its own tick, at its policy rate)
    return carrier
