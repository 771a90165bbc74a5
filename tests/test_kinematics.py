"""Tests of anticipate.control.kinematics on the project's URDFs."""

import numpy as np
import pinocchio as pin
import pytest

from anticipate.control.kinematics import ArmKinematics, RobotDynamics
from anticipate.robot.model import MODELS_DIR

TIAGO = MODELS_DIR / "tiago.urdf"
HSR = MODELS_DIR / "hsr.urdf"


@pytest.fixture(scope="module", params=["left", "right"])
def arm(request):
    return ArmKinematics(TIAGO, request.param, torso=0.15, seed=3)


def test_fk_zero_configuration_points_forward(arm):
    t = arm.fk(np.zeros(arm.dof))
    # Straight arm: approach (z of the grasp frame) is base_link +x, reach about 0.78 m.
    assert np.allclose(t[:3, 2], [1.0, 0.0, 0.0], atol=1e-4)
    assert 0.7 < t[0, 3] < 0.9
    assert np.sign(t[1, 3]) == (1.0 if arm.arm == "left" else -1.0)


def test_ik_reaches_random_reachable_poses_within_limits(arm):
    rng = np.random.default_rng(7)
    lower, upper = arm.joint_limits()
    for _ in range(25):
        q_true = arm.random_configuration(rng)
        target = arm.fk(q_true)
        seed = arm.clamp(q_true + rng.normal(0.0, 0.6, arm.dof))
        q, ok, err = arm.ik(target, seed)
        assert ok
        assert err < 0.005
        assert np.all(q >= lower - 1e-9) and np.all(q <= upper + 1e-9)
        reached = arm.fk(q)
        assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) < 0.005
        assert np.linalg.norm(pin.log3(reached[:3, :3].T @ target[:3, :3])) < np.radians(1.0)


def test_ik_position_only(arm):
    rng = np.random.default_rng(11)
    q_true = arm.random_configuration(rng)
    target = arm.fk(q_true)
    target[:3, :3] = np.eye(3)  # orientation ignored
    q, ok, err = arm.ik(target, np.zeros(arm.dof), position_only=True)
    assert ok and err < 0.005


def test_ik_unreachable_returns_not_ok(arm):
    far = np.eye(4)
    far[:3, 3] = [2.5, 0.0, 1.0]
    result = arm.ik(far, np.zeros(arm.dof))
    assert not result.ok
    assert result.error > 1.0
    assert arm.within_limits(result.q)
    bad = np.full((4, 4), np.nan)
    q, ok, err = arm.ik(bad, np.zeros(arm.dof))
    assert not ok and np.isinf(err)


def test_jacobian_matches_finite_difference(arm):
    q = np.array([0.3, 0.4, -0.2, 1.0, 0.1, 0.3, -0.4])
    j = arm.jacobian(q)
    eps = 1e-6
    for i in range(arm.dof):
        dq = np.zeros(arm.dof)
        dq[i] = eps
        dp = (arm.fk(q + dq)[:3, 3] - arm.fk(q - dq)[:3, 3]) / (2 * eps)
        assert np.allclose(j[:3, i], dp, atol=1e-5)


def test_hsr_has_a_single_five_dof_arm():
    right = ArmKinematics(HSR, "right")
    assert right.dof == 5
    with pytest.raises(ValueError):
        ArmKinematics(HSR, "left")


def test_gravity_torques_payload_shared_between_arms():
    dyn = RobotDynamics(TIAGO)
    q = {"torso_lift_joint": 0.1}
    empty = dyn.gravity_torques(q)
    both = dyn.gravity_torques(q, payload_kg=10.0)
    one = dyn.gravity_torques(q, payload_kg=10.0, payload_arms=("left",))
    # Straight arms: the shoulder pitch must hold the payload's share times the reach.
    arm = ArmKinematics(TIAGO, "left")
    reach = arm.fk(np.zeros(7), torso=0.1)[0, 3]  # the shoulder axis is at base_link x = 0
    share = 5.0 * 9.81 * reach
    assert abs(abs(both["arm_left_2_joint"] - empty["arm_left_2_joint"]) - share) < 0.02 * share
    assert abs(abs(one["arm_left_2_joint"] - empty["arm_left_2_joint"]) - 2 * share) < 0.02 * share
    assert one["arm_right_2_joint"] == pytest.approx(empty["arm_right_2_joint"])
    # Positive shoulder pitch lowers the arm, so holding it up takes a negative torque.
    assert empty["arm_left_2_joint"] < 0


def test_arm_gravity_torques_match_the_whole_robot():
    dyn = RobotDynamics(TIAGO)
    arm = ArmKinematics(TIAGO, "left", torso=0.1)
    q = np.array([0.2, 0.9, -0.3, -1.2, 0.4, 0.5, 0.1])
    full = dict(zip(arm.joint_names, q, strict=True), torso_lift_joint=0.1)
    whole = dyn.gravity_torques(full, payload_kg=4.0, payload_arms=("left",), payload_point=(0.0, 0.0, 0.05))
    alone = arm.gravity_torques(q, payload_kg=4.0, payload_point=(0.0, 0.0, 0.05))
    assert np.allclose(alone, [whole[n] for n in arm.joint_names], atol=1e-9)
