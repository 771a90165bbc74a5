"""The simulated lab assembled: world, robot backend, navigation, sensor network, co-carrier.

:func:`build_lab` is what every simulated command uses (``demo``, ``bench``, ``sim-bridge``,
``snapshot``): it wires the parts so that the robot acts on perception only:

* the robot backend's scene model is the sensor network's output (rendered images and
  simulated detections), never the simulator's ground truth;
* the robot's localization is its drifting odometry, corrected by the sensor network's external
  pose estimate (paper Sec. III-B) when ``localization_correction`` is on;
* navigation is the cost-map navigator (:class:`anticipate.control.navigator.BackendNavigator`)
  fed by the robot's own laser and, as one more source, Alg. 1's virtual cloud;
* a person with the role ``co-carrier`` is driven by :class:`anticipate.sim.cocarrier.CoCarrier`.

Ground truth (``lab.world.ground_truth()``, ``lab.robot.ground_truth_pose()``) remains for metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from anticipate.config import Config
from anticipate.geometry import angle_diff, wrap_angle
from anticipate.scenario import Scenario, load_scenario

__all__ = ["SimLab", "build_lab", "LocalizationCorrector"]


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
        self.corrections = 0

    def update(self) -> None:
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
              cocarrier: bool = True) -> SimLab:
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
    robot = PyBulletRobot(world, config, scene_source=lambda: holder["sensors"].scene_model())
    sensors = SensorNetwork(world, config, robot=robot.robot)
    holder["sensors"] = sensors
    navigator = BackendNavigator(world.static_map(), config, robot.footprint_radius,
                                 scan_source=robot.laser_scan)
    robot.set_navigator(navigator)
    world.add_step_hook(sensors.step_hook)
    corrector = None
    if localization_correction:
        corrector = LocalizationCorrector(robot, sensors)
        world.add_step_hook(lambda dt: corrector.update())
    lab = SimLab(scenario, config, world, robot, sensors, navigator, corrector=corrector)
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
        entry["value"] = model.update(lab.world.time, standing, intent["table"], intent["side"])

    lab.world.add_step_hook(step)
    lab.robot.set_touchscreen(lambda: None if entry["value"] is None else dict(entry["value"]))
    lab.extras["touchscreen"] = model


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
