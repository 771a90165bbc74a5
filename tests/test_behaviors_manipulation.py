"""Arm configurations and manipulation leaves."""

import numpy as np
import pytest
from py_trees.common import Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.common import Keys
from anticipate.behaviors.manipulation import MoveArmsToPregrasp, ReachGrasp, offset_along_approach
from anticipate.behaviors.perception import PerceivedObject, box_grasp_poses, grasp_frame
from anticipate.config import Config
from anticipate.control.kinematics import ArmKinematics
from anticipate.furniture import TABLE_SIZE
from anticipate.robot.model import HOME_JOINTS, PREGRASP_JOINTS, TIAGO, arm_targets, mirror_for_left
from anticipate.testing.scripted import ScriptedRobot

URDF = TIAGO.urdf


@pytest.mark.skipif(not URDF.exists(), reason="robot model not built")
@pytest.mark.parametrize("cls", ["table", "chair"])
def test_pregrasp_configurations_are_within_limits_and_reach_ahead(cls):
    for arm in ("left", "right"):
        kin = ArmKinematics(URDF, arm)
        q = arm_targets([arm], PREGRASP_JOINTS[cls])[arm]
        assert kin.within_limits(q)
        assert kin.within_limits(arm_targets([arm], HOME_JOINTS)[arm])
        T = kin.fk(q)
        side = 1.0 if arm == "left" else -1.0
        assert 0.3 < T[0, 3] < 0.5 and side * T[1, 3] > 0.1 and 0.75 < T[2, 3] < 1.0
        np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=0.05)  # approach ahead
        # the grasp 0.2 m further ahead is reachable from there
        goal = grasp_frame((T[0, 3] + 0.2, T[1, 3], T[2, 3] - 0.1), 0.0)
        assert kin.ik(goal, q).ok


def test_mirror_flips_yaw_and_roll_joints():
    q = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
    assert mirror_for_left(q) == (-0.1, 0.2, -0.3, 0.4, -0.5, 0.6, -0.7)
    assert mirror_for_left(mirror_for_left(q)) == q


def test_offset_along_approach_moves_back_along_z():
    T = grasp_frame((0.6, 0.2, 0.7), 0.0)
    np.testing.assert_allclose(offset_along_approach(T, 0.1)[:3, 3], [0.5, 0.2, 0.7])


def test_reach_sends_the_two_step_path():
    cfg = Config()
    robot = ScriptedRobot(cfg)
    poses = box_grasp_poses((1.35, 0.0, 0.0), TABLE_SIZE, "table")
    perceived = PerceivedObject("table_1", "table", np.array([1.35, 0.0, 0.0]), poses)
    sent = {}
    original = robot.move_arm_cartesian
    robot.move_arm_cartesian = lambda paths, speed=None: (sent.update(paths), original(paths, speed))[1]
    runner = MissionRunner(ReachGrasp("reach", cfg), robot, cfg, {Keys.PERCEIVED: perceived})
    runner.tick_until(lambda: False, 50)
    assert runner.root.status is Status.SUCCESS
    for arm in ("left", "right"):
        first, last = sent[arm]
        np.testing.assert_allclose(last, poses[arm])
        step = last[:3, 3] - first[:3, 3]
        assert np.linalg.norm(step) == pytest.approx(cfg.grasp.pregrasp_offset)
        np.testing.assert_allclose(step / np.linalg.norm(step), last[:3, 2], atol=1e-9)  # along approach
    np.testing.assert_allclose(robot.ee_poses["left"], poses["left"])


def test_reach_without_perception_is_named():
    cfg = Config()
    runner = MissionRunner(ReachGrasp("reach", cfg), ScriptedRobot(cfg), cfg, {})
    runner.step()
    assert runner.result().status == "no_grasp_poses"


def test_arm_with_other_joint_count_gets_a_named_failure():
    cfg = Config()

    class _FiveJoint(ScriptedRobot):
        arms = ("right",)

        def arm_joint_names(self, arm):
            return [f"arm_{i}" for i in range(5)]

    runner = MissionRunner(MoveArmsToPregrasp("pre", "table", cfg), _FiveJoint(cfg), cfg, {})
    runner.step()
    assert runner.result().status == "no_pregrasp_configuration"


def test_box_grasp_poses_face_the_robot_for_either_table_end():
    for th in (0.0, np.pi):
        poses = box_grasp_poses((1.35, 0.0, th), TABLE_SIZE, "table")
        assert poses["left"][1, 3] == pytest.approx(0.25) and poses["right"][1, 3] == pytest.approx(-0.25)
        assert poses["left"][0, 3] == pytest.approx(0.55)
    chair = box_grasp_poses((0.55, 0.0, 0.0), (0.45, 0.45, 0.9), "chair")
    assert chair["left"][0, 3] == pytest.approx(0.55 - 0.225)
