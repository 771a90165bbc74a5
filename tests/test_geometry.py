"""SE(2) helpers: composition, inverse, point transforms, angle wrap and the table's [0, pi) fold."""

import math

import numpy as np
import pytest

from anticipate import geometry as g


def test_wrap_angle_range_and_values():
    angles = np.linspace(-20, 20, 401)
    w = g.wrap_angle(angles)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    assert np.allclose(np.cos(w), np.cos(angles)) and np.allclose(np.sin(w), np.sin(angles))
    assert g.wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert g.angle_diff(0.1, 2 * math.pi - 0.1) == pytest.approx(0.2)


def test_fold_pi_table_symmetry():
    assert g.fold_pi(math.pi + 0.3) == pytest.approx(0.3)
    assert g.fold_pi(-0.3) == pytest.approx(math.pi - 0.3)
    assert g.fold_pi(math.pi) == pytest.approx(0.0)
    folded = g.fold_pi(np.linspace(-10, 10, 1001))
    assert np.all(folded >= 0) and np.all(folded < math.pi)
    assert g.yaw_error_symmetric(0.05, math.pi - 0.05, symmetry=2) == pytest.approx(0.1)
    assert g.yaw_error_symmetric(0.05, math.pi - 0.05, symmetry=1) == pytest.approx(math.pi - 0.1)


def test_compose_inverse_identity_and_matrix_agreement():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform([-5, -5, -4], [5, 5, 4])
        b = rng.uniform([-5, -5, -4], [5, 5, 4])
        ident = g.se2_compose(a, g.se2_inverse(a))
        assert np.allclose(ident, 0.0, atol=1e-12)
        ab = g.se2_compose(a, b)
        m = g.se2_matrix(a) @ g.se2_matrix(b)
        assert np.allclose(ab[:2], m[:2, 2])
        assert g.angle_diff(ab[2], math.atan2(m[1, 0], m[0, 0])) == pytest.approx(0.0, abs=1e-12)
        assert np.allclose(g.se2_between(a, ab)[:2], b[:2])


def test_batched_compose_matches_single():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(10, 3))
    b = rng.normal(size=(10, 3))
    batched = g.se2_compose(a, b)
    for i in range(10):
        assert np.allclose(batched[i], g.se2_compose(a[i], b[i]))


def test_transform_points_roundtrip_keeps_height():
    pose = np.array([1.0, 2.0, math.pi / 2])
    pts = np.array([[1.0, 0.0, 0.7], [0.0, 1.0, 1.2]])
    world = g.transform_points(pose, pts)
    assert np.allclose(world, [[1.0, 3.0, 0.7], [0.0, 2.0, 1.2]])
    assert np.allclose(g.inverse_transform_points(pose, world), pts)
    assert np.allclose(g.rotate_vectors(math.pi / 2, [[1.0, 0.0, 0.5]]), [[0.0, 1.0, 0.5]])


def test_polygons_and_rectangles():
    square = [(0, 0), (2, 0), (2, 2), (0, 2)]
    assert g.point_in_polygon((1, 1), square)
    assert not g.point_in_polygon((3, 1), square)
    assert g.polygon_area(square) == pytest.approx(4.0)
    assert np.allclose(g.polygon_centroid(square), [1, 1])
    corners = g.rectangle_corners([0, 0, 0], 1.6, 0.8)
    assert np.allclose(corners[0], [0.8, 0.4])
    assert g.polygon_area(corners) == pytest.approx(1.28)


def test_as_pose_rejects_wrong_shape():
    with pytest.raises(ValueError):
        g.as_pose([1, 2])


def test_clip_planar_velocity_keeps_direction_and_limits():
    v = g.clip_planar_velocity((3.0, 4.0, 2.0), 0.5, 1.0)
    assert np.hypot(v[0], v[1]) == pytest.approx(0.5)
    assert v[0] / v[1] == pytest.approx(0.75)
    assert v[2] == 1.0
    assert np.array_equal(g.clip_planar_velocity((0.1, 0.0, -0.2), 0.5, 1.0), [0.1, 0.0, -0.2])
    # a limit of zero (or less) allows no motion on that part
    assert np.array_equal(g.clip_planar_velocity((0.3, 0.1, 0.2), 0.0, 1.0), [0.0, 0.0, 0.2])
    assert np.array_equal(g.clip_planar_velocity((0.3, 0.1, 0.2), -1.0, -1.0), [0.0, 0.0, 0.0])
    # NaN or infinity anywhere: the zero twist
    assert np.array_equal(g.clip_planar_velocity((np.nan, 0.1, 0.2), 0.5, 1.0), np.zeros(3))
    assert np.array_equal(g.clip_planar_velocity((0.1, 0.1, np.inf), 0.5, 1.0), np.zeros(3))


def test_circular_mean_with_weights_and_table_symmetry():
    assert g.circular_mean(np.array([math.pi - 0.1, -math.pi + 0.1])) == pytest.approx(-math.pi)
    assert g.circular_mean(np.array([0.0, 1.0]), np.array([3.0, 1.0])) == pytest.approx(
        math.atan2(math.sin(1.0), 3.0 + math.cos(1.0)))
    # a table at 0.05 rad and one at pi - 0.05 rad are 0.1 rad apart: their mean is 0
    assert g.circular_mean(np.array([0.05, math.pi - 0.05]), symmetry=2) == pytest.approx(0.0, abs=1e-12)
