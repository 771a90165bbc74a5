"""Tests of anticipate.control.trajectory (ruckig timing, Cartesian paths by chained IK)."""

import numpy as np
import pytest

from anticipate.config import GraspConfig
from anticipate.control.kinematics import ArmKinematics
from anticipate.control.trajectory import CartesianPath, JointTrajectory, MotionLimits
from anticipate.robot.model import TIAGO

LIMITS = MotionLimits.from_config(GraspConfig())


@pytest.fixture(scope="module")
def kin():
    return {a: ArmKinematics(TIAGO.urdf, a, torso=0.15, seed=1) for a in ("left", "right")}


def _samples(traj, n=400):
    ts = np.linspace(0.0, traj.duration, n)
    qs, qds = zip(*(traj.sample(t) for t in ts), strict=True)
    return ts, np.array(qs), np.array(qds)


def test_joint_trajectory_limits_endpoints_and_synchronised_finish():
    cfg = GraspConfig()
    names = [f"j{i}" for i in range(14)]
    rng = np.random.default_rng(0)
    start = rng.uniform(-1, 1, 14)
    goal = rng.uniform(-1, 1, 14)
    goal[3] = start[3] + 2.5  # one long motion; the others must stretch to finish with it
    traj = JointTrajectory(names, start, goal, LIMITS)
    ts, qs, qds = _samples(traj)
    assert np.allclose(qs[0], start, atol=1e-9)
    assert np.allclose(qs[-1], goal, atol=1e-9)
    assert np.all(np.abs(qds) <= cfg.max_joint_vel + 1e-6)
    acc = np.diff(qds, axis=0) / np.diff(ts)[:, None]
    assert np.all(np.abs(acc) <= cfg.max_joint_acc * 1.05)
    # Synchronised: every joint is still moving at 90 % of the duration and none overshoots.
    late = np.searchsorted(ts, 0.9 * traj.duration)
    moving = np.abs(goal - start) > 1e-3
    assert np.all(np.abs(qds[late][moving]) > 1e-4)
    lo, hi = np.minimum(start, goal), np.maximum(start, goal)
    assert np.all(qs >= lo - 1e-6) and np.all(qs <= hi + 1e-6)
    assert traj.duration >= 2.5 / cfg.max_joint_vel


def test_joint_trajectory_minimum_duration_and_bad_input():
    traj = JointTrajectory(["a"], [0.0], [0.1], LIMITS, duration=5.0)
    assert traj.duration == pytest.approx(5.0, abs=1e-6)
    with pytest.raises(ValueError):
        JointTrajectory(["a", "b"], [0.0], [0.1], LIMITS)
    with pytest.raises(ValueError):
        JointTrajectory(["a"], [np.nan], [0.1], LIMITS)


def test_cartesian_path_reaches_poses_along_straight_lines(kin):
    q0 = {"left": np.array([0.2, 1.0, 0.0, -1.4, 0.0, 0.4, 0.0]),
          "right": np.array([-0.2, 1.0, 0.0, -1.4, 0.0, 0.4, 0.0])}
    paths = {}
    for arm in ("left", "right"):
        t0 = kin[arm].fk(q0[arm])
        t1 = t0.copy()
        t1[:3, 3] += [0.10, 0.0, 0.05]
        t2 = t1.copy()
        t2[:3, 3] += t1[:3, 1] * 0.04  # along the gripper's opening direction
        paths[arm] = [t1, t2] if arm == "left" else [t1]
    path = CartesianPath(kin, paths, q0, LIMITS, speed=0.1)
    assert path.ok, path.message
    ts, qs, qds = _samples(path, 300)
    cfg = GraspConfig()
    assert np.all(np.abs(qds) <= cfg.max_joint_vel + 1e-6)
    for arm in ("left", "right"):
        sl = path._offsets[arm]
        end = kin[arm].fk(qs[-1][sl])
        assert np.linalg.norm(end[:3, 3] - paths[arm][-1][:3, 3]) < 0.005
        assert np.allclose(qs[0][sl], q0[arm])
        # The grasp frame stays near the straight segment from start to the first waypoint.
        a = kin[arm].fk(q0[arm])[:3, 3]
        b = paths[arm][0][:3, 3]
        for q in qs[: len(qs) // 4]:
            p = kin[arm].fk(q[sl])[:3, 3]
            s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
            assert np.linalg.norm(p - (a + s * (b - a))) < 0.006
    # Cartesian speed respected (finite differences of the left grasp frame).
    sl = path._offsets["left"]
    ps = np.array([kin["left"].fk(q[sl])[:3, 3] for q in qs])
    speed = np.linalg.norm(np.diff(ps, axis=0), axis=1) / np.diff(ts)
    assert np.max(speed) < 0.1 * 1.15


def test_cartesian_path_unreachable_waypoint_fails_before_moving(kin):
    q0 = {"left": np.zeros(7)}
    far = np.eye(4)
    far[:3, 3] = [1.8, 0.2, 0.9]
    path = CartesianPath(kin, {"left": [kin["left"].fk(q0["left"]), far]}, q0, LIMITS)
    assert not path.ok
    assert path.failure == "ik_unreachable"
    assert "waypoint 2" in path.message
    q, qd = path.sample(1.0)
    assert np.allclose(q, 0.0) and np.allclose(qd, 0.0)


def test_cartesian_path_symmetric_gripper_avoids_a_half_turn(kin):
    q0 = {"left": np.array([0.2, 1.0, 0.0, -1.4, 0.0, 0.4, 0.0])}
    start = kin["left"].fk(q0["left"])
    target = start @ np.diag([-1.0, -1.0, 1.0, 1.0])  # the same grasp, rolled half a turn
    target[:3, 3] += [0.03, 0.0, 0.0]
    plain = CartesianPath(kin, {"left": [target]}, q0, LIMITS)
    symmetric = CartesianPath(kin, {"left": [target]}, q0, LIMITS, gripper_symmetric=True)
    assert symmetric.ok
    end = kin["left"].fk(symmetric.sample(symmetric.duration)[0])
    assert np.allclose(end[:3, :3], start[:3, :3], atol=0.02)  # no roll at all
    assert np.linalg.norm(end[:3, 3] - target[:3, 3]) < 0.005
    if plain.ok:  # the plain path must really roll half a turn, which takes longer
        assert plain.duration > symmetric.duration
