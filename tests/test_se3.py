"""SE(3) maths: quaternions, homogeneous transforms, their composition, inverse and interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anticipate import se3

# PyBullet's getMatrixFromQuaternion for these quaternions, row by row, as the simulator's link poses
# were computed before the formula moved here: the results must stay bit-identical.
_BULLET_MATRICES = [
    ((0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
    ((0.1, -0.2, 0.3, 0.9273618495495703),
     (0.74, -0.5964171097297423, -0.3109447398198282, 0.5164171097297422, 0.8, -0.3054723699099141,
      0.43094473981982817, 0.06547236990991409, 0.9)),
    ((0.5, 0.5, -0.5, 0.5000000000000001),
     (0.0, 1.0, 1.1102230246251565e-16, -1.1102230246251565e-16, 0.0, -1.0, -1.0, 1.1102230246251565e-16, 0.0)),
    ((0.0, 0.0, 0.7071067811865475, 0.7071067811865476),
     (2.220446049250313e-16, -1.0, 0.0, 1.0, 2.220446049250313e-16, 0.0, 0.0, 0.0, 1.0)),
    ((1e-17, 0.0023, -0.99, 0.14),
     (-0.96078844396232, 0.2772817176950219, 0.0006441898491904352, -0.2772817176950219, -0.960777860843369,
      -0.004555342504989648, -0.0006441898491904749, -0.0045553425049896425, 0.999989416881049)),
    ((0.3, 0.4, 0.5, 0.6),
     (0.046511627906976605, -0.4186046511627907, 0.9069767441860466, 0.9767441860465116, 0.20930232558139528,
      0.04651162790697677, -0.20930232558139533, 0.8837209302325582, 0.41860465116279066)),
]

_component = st.floats(-1.0, 1.0, allow_nan=False)
quaternions = st.tuples(_component, _component, _component, _component).filter(
    lambda q: sum(v * v for v in q) > 1e-6)
translations = st.tuples(*(st.floats(-10.0, 10.0, allow_nan=False),) * 3)
fractions = st.floats(0.0, 1.0)


def _axis_angle(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.array([*(math.sin(0.5 * angle) * a), math.cos(0.5 * angle)])


def _angle_between(r0: np.ndarray, r1: np.ndarray) -> float:
    c = (np.trace(r0.T @ r1) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def _transform(q: tuple[float, ...], t: tuple[float, ...]) -> np.ndarray:
    return se3.pose_matrix(t, q)


# ---- the moved functions ----------------------------------------------------------------------
@pytest.mark.parametrize(("quat", "rows"), _BULLET_MATRICES)
def test_quaternion_matrix_is_bit_identical_to_the_recorded_bullet_results(quat, rows):
    r = se3.quaternion_matrix(quat)
    assert r.dtype == np.float64 and r.shape == (3, 3)
    assert r.reshape(-1).tolist() == list(rows)


def test_pose_matrix_puts_the_rotation_and_the_position_in_place():
    quat, rows = _BULLET_MATRICES[1]
    t = se3.pose_matrix((1.0, -2.0, 0.5), quat)
    assert t[:3, :3].reshape(-1).tolist() == list(rows)
    assert t[:3, 3].tolist() == [1.0, -2.0, 0.5]
    assert t[3].tolist() == [0.0, 0.0, 0.0, 1.0]


@settings(max_examples=300, deadline=None)
@given(quaternions)
def test_quaternion_matrix_equals_pybullet_bit_for_bit(q):
    pb = pytest.importorskip("pybullet")
    expected = np.asarray(pb.getMatrixFromQuaternion(q), dtype=float).reshape(3, 3)
    assert np.array_equal(se3.quaternion_matrix(q), expected)


# ---- quaternions and rotations -----------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(quaternions)
def test_quaternion_to_matrix_is_a_rotation_and_round_trips(q):
    r = se3.quaternion_matrix(q)
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)
    back = se3.matrix_quaternion(r)
    unit = np.asarray(q) / np.linalg.norm(q)
    assert np.linalg.norm(back) == pytest.approx(1.0)
    assert back[3] >= 0.0
    assert min(np.abs(back - unit).max(), np.abs(back + unit).max()) < 1e-9
    assert np.allclose(se3.quaternion_matrix(back), r, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 0.5 * math.pi, math.pi, -0.3, math.pi - 1e-9])
@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, -2, 0.5)])
def test_matrix_quaternion_of_every_branch(axis, angle):
    q = _axis_angle(axis, angle)
    back = se3.matrix_quaternion(se3.quaternion_matrix(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


def test_a_quarter_turn_about_z_maps_x_to_y():
    r = se3.quaternion_matrix(_axis_angle((0, 0, 1), 0.5 * math.pi))
    assert np.allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(quaternions, translations)
def test_pose_round_trips_through_the_matrix(q, t):
    pos, quat = se3.matrix_pose(se3.pose_matrix(t, q))
    assert np.allclose(pos, t)
    assert np.allclose(se3.quaternion_matrix(quat), se3.quaternion_matrix(q), atol=1e-12)


# ---- compose and inverse ----------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(quaternions, translations, quaternions, translations)
def test_compose_and_inverse_identities(qa, ta, qb, tb):
    a, b = _transform(qa, ta), _transform(qb, tb)
    assert np.allclose(se3.compose(a, se3.inverse(a)), np.eye(4), atol=1e-9)
    assert np.allclose(se3.compose(se3.inverse(a), a), np.eye(4), atol=1e-9)
    assert np.allclose(se3.inverse(se3.compose(a, b)), se3.compose(se3.inverse(b), se3.inverse(a)), atol=1e-9)
    assert np.allclose(se3.inverse(a), np.linalg.inv(a), atol=1e-9)
    assert np.allclose(se3.compose(a, b), a @ b)
    assert np.array_equal(se3.compose(), np.eye(4))


def test_compose_maps_a_point_through_a_chain():
    turn = se3.pose_matrix((1.0, 0.0, 0.0), _axis_angle((0, 0, 1), 0.5 * math.pi))  # b in a
    lift = se3.pose_matrix((0.0, 0.0, 2.0), (0.0, 0.0, 0.0, 1.0))  # c in b
    point_in_c = np.array([1.0, 0.0, 0.0, 1.0])
    assert np.allclose(se3.compose(turn, lift) @ point_in_c, [1.0, 1.0, 2.0, 1.0])


# ---- slerp and interpolation ------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(quaternions, quaternions)
def test_slerp_ends_are_exact_and_the_path_is_the_shorter_arc(q0, q1):
    a = np.asarray(q0) / np.linalg.norm(q0)
    b = np.asarray(q1) / np.linalg.norm(q1)
    assert np.array_equal(se3.slerp(q0, q1, 0.0), a)
    end = se3.slerp(q0, q1, 1.0)
    assert np.array_equal(end, b) or np.array_equal(end, -b)
    assert float(end @ a) >= 0.0
    r0, r1 = se3.quaternion_matrix(a), se3.quaternion_matrix(b)
    total = _angle_between(r0, r1)
    assert total <= math.pi + 1e-9
    mid = se3.quaternion_matrix(se3.slerp(q0, q1, 0.5))
    assert _angle_between(r0, mid) == pytest.approx(0.5 * total, abs=1e-6)
    assert _angle_between(mid, r1) == pytest.approx(0.5 * total, abs=1e-6)


def test_slerp_takes_the_shorter_arc_through_zero():
    q10 = _axis_angle((0, 0, 1), math.radians(10))
    q350 = _axis_angle((0, 0, 1), math.radians(350))  # the same as -10 degrees, on the far hemisphere
    assert float(q10 @ q350) < 0.0
    mid = se3.slerp(q10, q350, 0.5)
    assert np.allclose(se3.quaternion_matrix(mid), np.eye(3), atol=1e-12)
    quarter = se3.quaternion_matrix(se3.slerp(q10, q350, 0.25))
    assert math.atan2(quarter[1, 0], quarter[0, 0]) == pytest.approx(math.radians(5))


def test_slerp_of_equal_quaternions_is_that_quaternion():
    q = _axis_angle((1, 1, 0), 0.7)
    assert np.allclose(se3.slerp(q, q, 0.3), q)
    assert np.allclose(se3.slerp(q, -q, 0.3), q)


def test_interpolate_halfway_and_at_the_ends():
    t0 = se3.pose_matrix((0.0, 0.0, 0.0), _axis_angle((0, 0, 1), 0.0))
    t1 = se3.pose_matrix((2.0, -4.0, 1.0), _axis_angle((0, 0, 1), 0.5 * math.pi))
    mid = se3.interpolate(t0, t1, 0.5)
    assert np.allclose(mid[:3, 3], [1.0, -2.0, 0.5])
    assert math.atan2(mid[1, 0], mid[0, 0]) == pytest.approx(0.25 * math.pi)
    assert np.array_equal(mid[3], [0.0, 0.0, 0.0, 1.0])
    assert np.array_equal(se3.interpolate(t0, t1, 0.0), t0)
    assert np.array_equal(se3.interpolate(t0, t1, 1.0), t1)
    assert se3.interpolate(t0, t1, 0.0) is not t0


@settings(max_examples=100, deadline=None)
@given(quaternions, translations, quaternions, translations, fractions)
def test_interpolate_is_a_rigid_transform_on_the_path(qa, ta, qb, tb, s):
    a, b = _transform(qa, ta), _transform(qb, tb)
    t = se3.interpolate(a, b, s)
    r = t[:3, :3]
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-9)
    assert np.allclose(t[:3, 3], (1.0 - s) * np.asarray(ta) + s * np.asarray(tb))
    total = _angle_between(a[:3, :3], b[:3, :3])
    assert _angle_between(a[:3, :3], r) == pytest.approx(s * total, abs=1e-6)
