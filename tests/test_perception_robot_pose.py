"""Robot pose from external keypoints (perception/robot_pose.py)."""

import math

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.geometry import transform_points, wrap_angle
from anticipate.perception.persons import KeypointView
from anticipate.perception.pointcloud import project_points
from anticipate.perception.robot_pose import (
    RobotPoseTracker,
    robot_pose_from_keypoints,
    robot_pose_from_views,
)

from _perception_synth import default_intrinsics, look_at_pose

CFG = PerceptionConfig()
INTR = default_intrinsics()
CAMS = [look_at_pose([-4.0, -4.0, 2.5], [0.0, 0.0, 0.5]), look_at_pose([4.0, -3.0, 2.5], [0.0, 0.0, 0.5])]
# base corners (fixed) + torso top and head (articulated: depend on the torso lift)
def reference(torso_lift):
    return np.array([[0.25, 0.0, 0.3], [-0.2, 0.2, 0.3], [-0.2, -0.2, 0.3], [0.0, 0.25, 0.3],
                     [-0.05, 0.0, 1.0 + torso_lift], [0.05, 0.0, 1.25 + torso_lift]])


def world_points(pose, ref):
    return transform_points(pose, ref)


def test_procrustes_exact_and_covariance():
    pose = np.array([1.0, -0.5, 2.5])
    ref = reference(0.2)
    fit = robot_pose_from_keypoints(world_points(pose, ref), ref)
    assert np.allclose(fit.pose[:2], pose[:2], atol=1e-9)
    assert abs(wrap_angle(fit.pose[2] - pose[2])) < 1e-9
    assert fit.covariance.shape == (3, 3) and np.all(np.linalg.eigvalsh(fit.covariance) > 0)


def test_from_views_with_noise_and_tracker():
    rng = np.random.default_rng(0)
    tr = RobotPoseTracker(CFG)
    ref = reference(0.1)
    for k in range(25):
        t = k / 5.0
        pose = np.array([0.2 * t, 0.1, 0.3 + 0.05 * t])
        views = []
        for i, cam in enumerate(CAMS):
            uv, z = project_points(world_points(pose, ref), INTR, cam)
            views.append(KeypointView(f"c{i}", INTR, cam, uv + rng.normal(0, 1.0, uv.shape), z, t))
        fit = robot_pose_from_views(views, ref)
        assert fit is not None
        tr.update(fit, t)
    st = tr.state(t)
    assert np.hypot(st.pose[0] - 0.2 * t, st.pose[1] - 0.1) < 0.03
    assert abs(wrap_angle(st.pose[2] - (0.3 + 0.05 * t))) < math.radians(2)
    # velocity in base_link: 0.2 m/s along map x, rotated into the robot frame
    th = st.pose[2]
    v_expected = np.array([0.2 * math.cos(th), -0.2 * math.sin(th)])
    assert np.linalg.norm(st.velocity[:2] - v_expected) < 0.1


def test_too_few_keypoints_and_stale():
    ref = reference(0.0)
    obs = np.full_like(ref, np.nan)
    obs[0] = ref[0]
    assert robot_pose_from_keypoints(obs, ref) is None
    assert robot_pose_from_keypoints(np.zeros((3, 3)), ref) is None
    assert robot_pose_from_views([], ref) is None
    tr = RobotPoseTracker(CFG)
    assert tr.state(0.0) is None
    tr.update(robot_pose_from_keypoints(ref, ref), 0.0)
    assert tr.state(0.5) is not None
    assert tr.state(CFG.track_lost_after + 0.1) is None
