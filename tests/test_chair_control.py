"""Chair control: approach pose behind the backrest, proportional push controller converges."""

import math

import numpy as np
import pytest

from anticipate.config import ChairConfig
from anticipate.control.chair import chair_approach_pose, chair_push_velocity, chair_robot_goal
from anticipate.geometry import se2_between, se2_compose
from anticipate.scene import ObjectClass, Slot

CFG = ChairConfig()


def test_approach_pose_is_behind_backrest_facing_chair():
    pose = chair_approach_pose([2.0, 1.0, math.pi / 2], 0.55)
    np.testing.assert_allclose(pose, [2.0, 0.45, math.pi / 2], atol=1e-12)
    slot = Slot("c1", ObjectClass.CHAIR, 0.0, 0.0, math.pi)
    np.testing.assert_allclose(chair_robot_goal(slot, 0.5)[:2], [0.5, 0.0], atol=1e-12)


def run_loop(start, goal, steps=2000, dt=0.05, chair_offset=None):
    pose = np.asarray(start, float)
    for _ in range(steps):
        cmd = chair_push_velocity(pose, goal, CFG)
        assert np.hypot(*cmd.velocity[:2]) <= CFG.max_lin + 1e-12
        assert abs(cmd.velocity[2]) <= CFG.max_rot + 1e-12
        if cmd.reached:
            return pose, True
        v = cmd.velocity
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + dt * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
    return pose, False


@pytest.mark.parametrize("start", [[0.0, 0.0, 0.0], [3.0, -2.0, 2.5], [5.0, 4.0, -3.0]])
def test_kinematic_loop_converges_and_puts_chair_on_slot(start):
    slot = Slot("c1", ObjectClass.CHAIR, 4.0, 1.0, 1.2)
    goal = chair_robot_goal(slot, CFG.standoff)
    grasp = np.array([CFG.standoff, 0.0, 0.0])  # chair in base_link while held
    pose, ok = run_loop(start, goal)
    assert ok
    chair = se2_compose(pose, grasp)
    # the robot pose is within tolerance; the chair, standoff ahead, adds the yaw error's lever arm
    bound = CFG.tau_goal + CFG.standoff * CFG.tau_goal_yaw
    assert np.hypot(*(chair[:2] - slot.pose[:2])) < bound
    assert abs(se2_between(slot.pose, chair)[2]) < CFG.tau_goal_yaw


def test_final_approach_is_slow_and_never_stalls():
    goal = np.array([1.0, 0.0, 0.0])
    near = chair_push_velocity([0.9, 0.0, 0.0], goal, CFG)
    assert near.phase == "fine" and np.hypot(*near.velocity[:2]) <= CFG.fine_max_lin + 1e-12
    tiny = chair_push_velocity([1.0 - 1.5 * CFG.tau_goal, 0.0, 0.0], goal, CFG)
    assert np.hypot(*tiny.velocity[:2]) >= CFG.min_lin - 1e-12


def test_bad_input_is_invalid_zero():
    cmd = chair_push_velocity([np.nan, 0, 0], [1, 0, 0], CFG)
    assert cmd.phase == "invalid" and not cmd.reached
    np.testing.assert_array_equal(cmd.velocity, 0.0)
