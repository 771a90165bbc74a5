"""Per-view table pose (perception/tables.py) on synthetic masks with known corners."""

import math

import numpy as np
import pytest

from _perception_synth import default_intrinsics, look_at_pose, table_frame, table_mask
from anticipate.config import PerceptionConfig
from anticipate.geometry import fold_pi, rectangle_corners, yaw_error_symmetric
from anticipate.perception.detector import SegmentationDetector
from anticipate.perception.mask_quadrilateral import (
    best_iou_quadrilateral,
    douglas_peucker_vertices,
    mask_outer_contour,
)
from anticipate.perception.plane_pnp import ground_plane_pnp
from anticipate.perception.pointcloud import project_points
from anticipate.perception.tables import detect_tables, estimate_table_pose

CFG = PerceptionConfig()
INTR = default_intrinsics()
CAM = look_at_pose([0.0, -3.0, 2.5], [0.0, 1.0, 0.5])


def _est(pose, **kw):
    f = table_frame(INTR, CAM, [("table_1", np.array(pose), 1.6, 0.8)])
    det = SegmentationDetector().detect(f)
    assert len(det) == 1
    return estimate_table_pose(det[0].mask, f, CFG, **kw)


@pytest.mark.parametrize("pose", [(0.1, 0.5, 0.3), (0.4, 1.2, 2.0), (-0.5, 0.0, 1.57),
                                  (0.6, 0.2, 0.0), (-0.3, 1.0, 2.9)])
@pytest.mark.parametrize("icp", [False, True])
def test_exact_recovery(pose, icp):
    est = _est(pose, use_icp=icp)
    assert est is not None
    assert np.hypot(*(est.pose[:2] - np.array(pose[:2]))) < 0.01
    assert math.degrees(yaw_error_symmetric(est.pose[2], pose[2], 2)) < 0.5
    assert 0.0 <= est.pose[2] < math.pi
    assert est.confidence > 0.5 and not est.truncated


def test_yaw_fold_into_0_pi():
    for yaw in (3.0, -0.4, 4.0):
        est = _est((0.2, 0.6, yaw))
        assert est is not None
        assert 0.0 <= est.pose[2] < math.pi
        assert abs(est.pose[2] - fold_pi(yaw)) < math.radians(0.5) or \
            yaw_error_symmetric(est.pose[2], yaw, 2) < math.radians(0.5)


def test_ground_plane_pnp_exact_on_exact_corners():
    pose = np.array([0.3, 0.7, 0.4])
    c = rectangle_corners(pose, 1.6, 0.8)
    uv, _ = project_points(np.column_stack([c, np.full(4, 0.75)]), INTR, CAM)
    fit = ground_plane_pnp(uv, INTR, CAM, 1.6, 0.8, 0.75)
    assert fit is not None and fit.rms_px < 1e-3
    assert np.allclose(fit.pose, pose, atol=1e-4)
    # the reversed corner order (clockwise) gives the same pose
    fit2 = ground_plane_pnp(uv[::-1], INTR, CAM, 1.6, 0.8, 0.75)
    assert np.allclose(fit2.pose, pose, atol=1e-4)


def test_wrong_size_outlier_rejected():
    # a 1.6 x 1.6 blob (two 1.6 x 0.8 tables merged into one mask) is not a 1.6 x 0.8 table
    f = table_frame(INTR, CAM, [("blob", np.array([0.0, 0.8, 0.0]), 1.6, 1.6)])
    det = SegmentationDetector().detect(f)
    assert estimate_table_pose(det[0].mask, f, CFG) is None


def test_l_shaped_merged_blob_rejected():
    f = table_frame(INTR, CAM, [("a", np.array([0.0, 0.5, 0.0]), 1.6, 0.8)])
    m2 = table_mask(INTR, CAM, np.array([0.4, 1.3, math.pi / 2]))
    merged = (f.segmentation > 0) | m2
    assert estimate_table_pose(merged, f, CFG) is None


def test_two_touching_tables_each_found_once():
    tables = [("table_1", np.array([0.0, 0.4, 0.0]), 1.6, 0.8),
              ("table_2", np.array([0.0, 1.2, 0.0]), 1.6, 0.8)]
    f = table_frame(INTR, CAM, tables)
    dets = SegmentationDetector().detect(f)
    out = detect_tables(f, dets, CFG)
    assert sorted(d.object_hint for d in out) == ["table_1", "table_2"]
    for d in out:
        truth = dict((t[0], t[1]) for t in tables)[d.object_hint]
        assert np.hypot(*(d.pose[:2] - truth[:2])) < 0.015


@pytest.mark.parametrize("target_x", [2.8, 3.4])  # one / two corners cut by the left border
def test_border_touching_mask_lower_confidence_or_none(target_x):
    full = _est((0.3, 0.5, 0.2))
    cam = look_at_pose([0.0, -3.0, 2.5], [target_x, 1.0, 0.5])
    f = table_frame(INTR, cam, [("t", np.array([0.3, 0.5, 0.2]), 1.6, 0.8)])
    mask = f.segmentation > 0
    assert mask[:, 0].any(), "the test geometry must cut the table at the border"
    est = estimate_table_pose(mask, f, CFG)
    if est is not None:
        assert est.truncated and est.confidence < full.confidence
        assert not est.reliable.all()
        assert np.hypot(*(est.pose[:2] - np.array([0.3, 0.5]))) < 0.05


def test_empty_tiny_and_bad_masks_give_none():
    f = table_frame(INTR, CAM, [])
    assert estimate_table_pose(np.zeros((480, 640), bool), f, CFG) is None
    tiny = np.zeros((480, 640), bool)
    tiny[100:103, 100:103] = True
    assert estimate_table_pose(tiny, f, CFG) is None
    assert estimate_table_pose(np.zeros((10, 10), bool), f, CFG) is None
    assert mask_outer_contour(np.zeros((0, 0), bool)) is None
    quad, iou = best_iou_quadrilateral(np.zeros((2, 2)), tiny)
    assert quad is None and iou == 0.0


def test_nan_and_zero_depth_still_defined():
    f = table_frame(INTR, CAM, [("t", np.array([0.2, 0.6, 0.5]), 1.6, 0.8)])
    for bad in (np.nan, 0.0):
        f.depth = np.full_like(f.depth, bad)
        est = estimate_table_pose(f.segmentation > 0, f, CFG)
        assert est is not None and not est.icp_applied  # PnP needs no depth; ICP is skipped
        assert np.hypot(*(est.pose[:2] - np.array([0.2, 0.6]))) < 0.01


def test_camera_that_sees_nothing():
    cam = look_at_pose([0.0, -3.0, 2.5], [0.0, -10.0, 2.6])
    f = table_frame(INTR, cam, [("t", np.array([0.2, 0.6, 0.5]), 1.6, 0.8)])
    assert detect_tables(f, SegmentationDetector().detect(f), CFG) == []


def test_douglas_peucker_limits_vertices():
    f = table_frame(INTR, CAM, [("t", np.array([0.2, 0.6, 0.5]), 1.6, 0.8)])
    c = mask_outer_contour(f.segmentation > 0)
    v = douglas_peucker_vertices(c, 0.0005, max_vertices=6)
    assert 4 <= len(v) <= 6


@pytest.mark.parametrize("lift", [0.05, 0.2])
@pytest.mark.parametrize("pose", [(0.1, 0.5, 0.3), (-0.4, 1.1, 2.0)])
def test_lifted_table_height_measured_from_depth(pose, lift):
    """A carried (lifted) table: its top height comes from the depth, not the resting prior."""
    f = table_frame(INTR, CAM, [("table_1", np.array(pose), 1.6, 0.8)], height=0.75 + lift)
    det = SegmentationDetector().detect(f)
    est = estimate_table_pose(det[0].mask, f, CFG)
    assert est is not None
    assert abs(est.top_height - (0.75 + lift)) < 0.01
    assert np.hypot(*(est.pose[:2] - np.array(pose[:2]))) < 0.015
    assert math.degrees(yaw_error_symmetric(est.pose[2], pose[2], 2)) < 0.5
    # with the height prior forced, the same view is biased away from the camera (the fault fixed)
    forced = estimate_table_pose(det[0].mask, f, PerceptionConfig(table_height_tolerance=0.0))
    if forced is not None:
        assert np.hypot(*(forced.pose[:2] - np.array(pose[:2]))) > 0.03


def test_resting_table_keeps_known_height():
    est = _est((0.1, 0.5, 0.3))
    assert est.top_height == CFG.table_height
