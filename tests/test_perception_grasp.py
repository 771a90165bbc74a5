"""Onboard grasp perception and chair pose on synthetic point clouds (perception/grasp.py,
perception/chairs.py, perception/detector.py)."""

import math

import numpy as np
import trimesh

from _perception_synth import default_intrinsics, look_at_pose, table_frame
from anticipate.config import PerceptionConfig
from anticipate.geometry import transform_points, yaw_error_symmetric
from anticipate.perception.chairs import chair_pose_from_points, estimate_chair_pose
from anticipate.perception.detector import SegmentationDetector
from anticipate.perception.grasp import (
    chair_grasps_from_points,
    perceive_grasp,
    table_grasps_from_points,
)
from anticipate.robot.interface import RGBDFrame

CFG = PerceptionConfig()


def _place(points_local, pose):
    return transform_points(pose, points_local)


def table_points(pose, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    top = np.column_stack([rng.uniform(-0.8, 0.8, n), rng.uniform(-0.4, 0.4, n),
                           0.75 + rng.normal(0, 0.002, n)])
    legs = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            z = rng.uniform(0.0, 0.71, 100)
            legs.append(np.column_stack([np.full(100, sx * 0.74), np.full(100, sy * 0.34), z]))
    return _place(np.vstack([top] + legs), pose)


def chair_points(pose, size=(0.45, 0.45, 0.9), n=3000, seed=0, seat=True):
    """Surface samples of a chair: seat at 0.45 m, backrest on the -x side (sim/assets.py)."""
    L, W, H = size
    parts = [trimesh.creation.box(extents=(0.04, W, H - 0.45))]
    parts[0].apply_translation((-0.5 * L + 0.02, 0.0, 0.45 + 0.5 * (H - 0.45)))
    if seat:
        s = trimesh.creation.box(extents=(L, W, 0.04))
        s.apply_translation((0.0, 0.0, 0.43))
        parts.append(s)
    mesh = trimesh.util.concatenate(parts)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return _place(np.asarray(pts), pose)


def test_table_grasps_front_edge_symmetric():
    pose = np.array([1.25, 0.03, 0.05])  # table x-axis pointing away: a short side faces us
    g = table_grasps_from_points(table_points(pose), CFG)
    assert g is not None and g.cls == "table"
    assert np.hypot(*(g.object_pose[:2] - pose[:2])) < 0.02
    assert yaw_error_symmetric(g.object_pose[2], pose[2], 2) < math.radians(1.5)
    L, R = g.grasps["left"], g.grasps["right"]
    assert L[1, 3] > R[1, 3]
    mid = 0.5 * (L[:3, 3] + R[:3, 3])
    # front edge: the short side nearest the robot, 0.8 m before the centre along the table x
    n_t = np.array([math.cos(pose[2]), math.sin(pose[2])])
    edge_mid = pose[:2] - 0.8 * n_t
    assert np.linalg.norm(mid[:2] - (edge_mid + CFG.grasp_inset * n_t)) < 0.02
    assert abs(np.linalg.norm(L[:3, 3] - R[:3, 3]) - 2 * CFG.grasp_half_spacing) < 0.01
    assert abs(mid[2] - (0.75 - CFG.grasp_below_top)) < 0.01
    for T in (L, R):
        assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        assert abs(np.linalg.det(T[:3, :3]) - 1) < 1e-9
        assert T[:3, 2] @ np.r_[n_t, 0] > 0.99      # approach into the table
        assert abs(T[2, 1]) > 0.99                  # fingers open vertically
        assert abs(T[2, 2]) < 1e-9                  # horizontal approach


def test_chair_pose_and_grasps():
    pose = np.array([0.95, -0.1, 0.2])  # facing away from the robot: backrest toward it
    pts = chair_points(pose)
    res = chair_pose_from_points(pts, CFG, (0.45, 0.45, 0.9))
    assert res is not None
    est = res[0]
    assert np.hypot(*(est[:2] - pose[:2])) < 0.03
    assert yaw_error_symmetric(est[2], pose[2], 1) < math.radians(3)
    g = chair_grasps_from_points(pts, CFG, (0.45, 0.45, 0.9))
    assert g is not None and g.cls == "chair"
    L, R = g.grasps["left"], g.grasps["right"]
    mid = 0.5 * (L[:3, 3] + R[:3, 3])
    back_centre = transform_points(pose, np.array([[-0.225 + 0.02, 0.0]]))[0]
    assert np.linalg.norm(mid[:2] - back_centre) < 0.03
    assert abs(mid[2] - 0.9) < 0.05  # the top bar
    d = L[:3, 3] - R[:3, 3]
    facing = np.array([math.cos(pose[2]), math.sin(pose[2]), 0])
    assert abs(d @ facing) < 0.02   # both on the backrest line
    for T in (L, R):  # from above: approach down, fingers opening through the backrest
        assert T[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.99
        assert T[:3, 1] @ facing > 0.99
        assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)


def test_chair_facing_toward_robot_too():
    pose = np.array([1.0, 0.2, math.pi - 0.3])
    res = chair_pose_from_points(chair_points(pose, seed=3), CFG, (0.45, 0.45, 0.9))
    assert res is not None
    assert yaw_error_symmetric(res[0][2], pose[2], 1) < math.radians(3)


def test_chair_without_seat_or_points_is_none():
    assert chair_pose_from_points(chair_points(np.zeros(3), seat=False), CFG) is None
    assert chair_pose_from_points(np.zeros((0, 3)), CFG) is None
    assert chair_grasps_from_points(np.full((50, 3), np.nan), CFG) is None
    assert table_grasps_from_points(np.zeros((5, 3)), CFG) is None


def test_perceive_grasp_on_rendered_synthetic_frame():
    # the head camera in base_link, looking at a table in front
    intr = default_intrinsics()
    cam = look_at_pose([0.0, 0.0, 1.4], [1.2, 0.0, 0.7])
    pose = np.array([1.3, 0.0, math.pi / 2])
    f = table_frame(intr, cam, [("table_1", pose, 1.6, 0.8)])
    f.frame_id = "base_link"
    g = perceive_grasp(f, CFG)
    assert g is not None and g.object_hint == "table_1"
    assert np.hypot(*(g.object_pose[:2] - pose[:2])) < 0.03
    # nothing in view / no frame / bad depth: None, no exception
    empty = table_frame(intr, cam, [])
    assert perceive_grasp(empty, CFG) is None
    assert perceive_grasp(None, CFG) is None
    f.depth[:] = np.nan
    assert perceive_grasp(f, CFG) is None


def test_segmentation_detector_bad_frames():
    intr = default_intrinsics()
    f = RGBDFrame(rgb=np.zeros((480, 640, 3), np.uint8), depth=np.zeros((480, 640), np.float32),
                  intrinsics=intr, camera_pose=np.eye(4), frame_id="map", stamp=0.0)
    assert SegmentationDetector().detect(f) == []
    f.segmentation = np.zeros((480, 640), np.int32)
    f.instance_labels = {3: ("table", "t")}
    assert SegmentationDetector().detect(f) == []


def test_estimate_chair_pose_mask_shape_mismatch():
    intr = default_intrinsics()
    f = table_frame(intr, look_at_pose([0, -3, 2.5], [0, 1, 0.5]), [])
    assert estimate_chair_pose(np.zeros((5, 5), bool), f, CFG) is None
