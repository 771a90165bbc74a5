"""The speed-and-separation guard on the PyBullet backend: a person in the robot's belief stops a
driving base; the co-carrier's exemption; a compliant robot stopped by the guard stands."""

from __future__ import annotations

import numpy as np
import pytest

from anticipate.config import Config
from anticipate.scenario import scenario_from_dict
from anticipate.scene import SceneModel
from anticipate.sim.backend import PyBulletRobot
from anticipate.sim.world import SimWorld
from anticipate.testing.people import standing_person

ROOM = {"walls": [[[-3, -3], [8, -3]], [[8, -3], [8, 5]], [[8, 5], [-3, 5]], [[-3, 5], [-3, -3]]]}
PERSON_XY = (2.0, 0.0)


@pytest.fixture
def lab():
    """A robot at the origin facing +x whose scene model holds one person 2 m ahead (what its
    perception tells it; the simulated world has nobody there)."""
    scenario = scenario_from_dict({"name": "guard", "room": ROOM, "robot": {"model": "tiago", "start": [0, 0, 0]}})
    world = SimWorld(scenario, config=Config())
    persons = {}
    robot = PyBulletRobot(world, Config(), scene_source=lambda: SceneModel(world.time, list(persons.values())))
    persons[1] = standing_person(1, PERSON_XY, stamp=world.time)
    yield robot, persons
    robot.close()
    world.close()


def drive(robot, seconds, speed=0.6):
    for _ in range(int(round(seconds / 0.05))):  # a tick every 0.05 s
        robot.set_base_velocity(speed, 0.0, 0.0)
        robot.spin(0.05)


def separation(robot):
    """The true distance from the robot's footprint to the person's nearest keypoint, m."""
    kp = standing_person(1, PERSON_XY).keypoints[:, :2]
    return float(np.min(np.hypot(*(kp - robot.ground_truth_pose()[:2]).T))) - robot.footprint_radius


def test_a_person_ahead_stops_a_driving_robot_short_of_them(lab):
    robot, _ = lab
    drive(robot, 6.0)
    assert np.allclose(robot.state().velocity[:2], 0.0, atol=0.02)
    assert 0.1 < separation(robot) < 0.5  # it came close, and stands outside the rest separation
    st = robot.separation_status()
    assert st.state in ("limiting", "stopped") and st.nearest_track == 1 and st.limited_time > 1.0
    # the navigator's output passes the guard too
    handle = robot.navigate_to((4.0, 0.0, 0.0))
    robot.spin(2.0)
    assert not handle.done and separation(robot) > 0.1


def test_the_co_carrier_is_exempt_and_nobody_else(lab):
    robot, persons = lab
    robot.set_separation_exempt([1])
    drive(robot, 3.6, speed=0.5)
    assert separation(robot) < 0.1  # drove past where the guard would have stopped it
    assert robot.separation_status().exempt == (1,)
    persons[2] = standing_person(2, (robot.ground_truth_pose()[0] + 0.42, 0.3), stamp=robot.now())
    drive(robot, 1.0, speed=0.5)
    st = robot.separation_status()
    assert st.state == "stopped" and st.nearest_track == 2 and st.stops == 1
    assert np.allclose(robot.state().velocity[:2], 0.0, atol=0.02)


def test_a_guard_stop_leaves_a_compliant_robot_standing_and_compliant(lab):
    robot, persons = lab
    robot.set_compliance(True, 7.5)
    robot.spin(0.5)
    persons[1] = standing_person(1, (0.42, 0.0), stamp=robot.now())  # inside S_p(0)
    start = robot.ground_truth_pose()
    drive(robot, 2.0)
    assert np.hypot(*(robot.ground_truth_pose()[:2] - start[:2])) < 0.01
    assert robot.compliance_enabled()
    assert robot.separation_status().state == "stopped"
