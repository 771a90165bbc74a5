r"""Rigid transforms in 3-D: unit quaternions, rotation matrices and homogeneous matrices.

The one home of the project's SE(3) formulas. A quaternion is ``(x, y, z, w)`` (the order of ROS
messages and PyBullet), :math:`q = w + x i + y j + z k`; a rotation is a ``(3, 3)`` matrix
:math:`R \in SO(3)`; a transform is a ``(4, 4)`` homogeneous matrix

.. math::

    T = \begin{bmatrix} R & t \\ 0 & 1 \end{bmatrix},

the pose of a child frame in its parent: it maps the child's coordinates into the parent's,
:math:`p_{parent} = R\,p_{child} + t`. Transforms compose by matrix product,
:math:`T^{a}_{c} = T^{a}_{b}\,T^{b}_{c}`. Planar poses ``(x, y, theta)`` are
:mod:`anticipate.geometry`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Matrix",
    "quaternion_matrix",
    "matrix_quaternion",
    "axis_angle_matrix",
    "rpy_matrix",
    "pose_matrix",
    "matrix_pose",
    "compose",
    "inverse",
    "slerp",
    "interpolate",
]

Matrix = NDArray[np.float64]
"""A float array: a ``(3, 3)`` rotation, a ``(4, 4)`` transform, a position or a quaternion."""

# Below this angle between two quaternions slerp's ``sin(theta)`` loses its digits: blend linearly.
_SLERP_LINEAR_DOT = 1.0 - 1e-12


def quaternion_matrix(quat: Sequence[float] | Matrix) -> Matrix:
    r"""``(3, 3)`` rotation of a quaternion ``(x, y, z, w)``, which need not be of unit length.

    With :math:`s = 2 / \lVert q \rVert^2`,

    .. math::

        R = \begin{bmatrix}
            1 - s(y^2 + z^2) & s(xy - wz) & s(xz + wy) \\
            s(xy + wz) & 1 - s(x^2 + z^2) & s(yz - wx) \\
            s(xz - wy) & s(yz + wx) & 1 - s(x^2 + y^2)
        \end{bmatrix}.

    The operations are Bullet's ``btMatrix3x3::setRotation`` in its order (products with
    :math:`x s`, :math:`y s`, :math:`z s` first), so the result equals PyBullet's
    ``getMatrixFromQuaternion`` bit for bit: the simulator's link poses go through it.

    Raises:
        ZeroDivisionError: For the zero quaternion.
    """
    x, y, z, w = (float(v) for v in quat)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return np.array([[1.0 - (yy + zz), xy - wz, xz + wy],
                     [xy + wz, 1.0 - (xx + zz), yz - wx],
                     [xz - wy, yz + wx, 1.0 - (xx + yy)]])


def matrix_quaternion(rotation: Matrix) -> Matrix:
    r"""Unit quaternion ``(x, y, z, w)`` of a rotation matrix, with :math:`w \ge 0`.

    Shepperd's method: of :math:`4w^2 = 1 + \operatorname{tr} R` and
    :math:`4x^2 = 1 + R_{00} - R_{11} - R_{22}` (and the same for :math:`y`, :math:`z`) the
    largest is taken for the square root, the other components follow from the off-diagonal sums
    and differences, e.g. for :math:`w`: :math:`x = (R_{21} - R_{12}) / 4w`. Of :math:`q` and
    :math:`-q` (the same rotation) the one with :math:`w \ge 0` is returned.
    """
    r = np.asarray(rotation, dtype=float)[:3, :3]
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    diag = (r[0, 0], r[1, 1], r[2, 2])
    if trace >= max(diag):
        w4 = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], 0.25 * w4 * w4]) / w4
    elif diag[0] >= diag[1] and diag[0] >= diag[2]:
        x4 = 2.0 * math.sqrt(max(1.0 + diag[0] - diag[1] - diag[2], 0.0))
        q = np.array([0.25 * x4 * x4, r[0, 1] + r[1, 0], r[0, 2] + r[2, 0], r[2, 1] - r[1, 2]]) / x4
    elif diag[1] >= diag[2]:
        y4 = 2.0 * math.sqrt(max(1.0 - diag[0] + diag[1] - diag[2], 0.0))
        q = np.array([r[0, 1] + r[1, 0], 0.25 * y4 * y4, r[1, 2] + r[2, 1], r[0, 2] - r[2, 0]]) / y4
    else:
        z4 = 2.0 * math.sqrt(max(1.0 - diag[0] - diag[1] + diag[2], 0.0))
        q = np.array([r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 0.25 * z4 * z4, r[1, 0] - r[0, 1]]) / z4
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def axis_angle_matrix(axis: Sequence[float] | Matrix, angle: float) -> Matrix:
    r"""``(3, 3)`` rotation by ``angle`` (rad) about ``axis`` (any non-zero length): the
    quaternion :math:`(\hat a \sin(\theta / 2), \cos(\theta / 2))` through
    :func:`quaternion_matrix`.

    Raises:
        ValueError: ``axis`` is the zero vector.
    """
    a = np.asarray(axis, dtype=float)
    norm = float(np.linalg.norm(a))
    if not norm > 0.0:
        raise ValueError(f"rotation axis {a.tolist()} has no direction")
    half = 0.5 * float(angle)
    return quaternion_matrix([*(a / norm * math.sin(half)), math.cos(half)])


def rpy_matrix(rpy: Sequence[float] | Matrix) -> Matrix:
    r"""``(3, 3)`` rotation of roll, pitch, yaw ``(r, p, y)`` about the fixed axes x, y, z in that
    order (URDF's ``rpy``, ROS's convention): :math:`R = R_z(y)\,R_y(p)\,R_x(r)`."""
    r, p, y = (float(v) for v in rpy)
    return (axis_angle_matrix((0.0, 0.0, 1.0), y) @ axis_angle_matrix((0.0, 1.0, 0.0), p)
            @ axis_angle_matrix((1.0, 0.0, 0.0), r))


def pose_matrix(pos: Sequence[float] | Matrix, quat: Sequence[float] | Matrix) -> Matrix:
    r"""``(4, 4)`` transform :math:`\begin{bmatrix} R(q) & t \\ 0 & 1 \end{bmatrix}` of a position
    ``(x, y, z)`` and a quaternion ``(x, y, z, w)`` (:func:`quaternion_matrix`)."""
    t = np.eye(4)
    t[:3, :3] = quaternion_matrix(quat)
    t[:3, 3] = pos
    return t


def matrix_pose(transform: Matrix) -> tuple[Matrix, Matrix]:
    """``(position, quaternion)`` of a ``(4, 4)`` transform: the inverse of :func:`pose_matrix`
    (the quaternion of unit length with ``w >= 0``, :func:`matrix_quaternion`)."""
    t = np.asarray(transform, dtype=float)
    return t[:3, 3].copy(), matrix_quaternion(t[:3, :3])


def compose(*transforms: Matrix) -> Matrix:
    r"""The product :math:`T_1 T_2 \cdots T_n` of ``(4, 4)`` transforms, left to right: the pose of
    the last frame of a chain in the first (the identity for none)."""
    out = np.eye(4)
    for t in transforms:
        out = out @ np.asarray(t, dtype=float)
    return out


def inverse(transform: Matrix) -> Matrix:
    r"""Inverse of a rigid ``(4, 4)`` transform,
    :math:`T^{-1} = \begin{bmatrix} R^\top & -R^\top t \\ 0 & 1 \end{bmatrix}`."""
    t = np.asarray(transform, dtype=float)
    rt = t[:3, :3].T
    out = np.eye(4)
    out[:3, :3] = rt
    out[:3, 3] = -(rt @ t[:3, 3])
    return out


def slerp(q0: Sequence[float] | Matrix, q1: Sequence[float] | Matrix, s: float) -> Matrix:
    r"""Spherical linear interpolation of two quaternions ``(x, y, z, w)`` along the shorter arc.

    Both are normalised; if :math:`q_0 \cdot q_1 < 0`, :math:`q_1` is replaced by :math:`-q_1`
    (the same rotation) so that the path turns by the smaller angle. With
    :math:`\cos\theta = q_0 \cdot q_1`,

    .. math::

        q(s) = \frac{\sin((1 - s)\theta)}{\sin\theta} q_0 + \frac{\sin(s\theta)}{\sin\theta} q_1,

    which turns at a constant rate; for nearly equal quaternions the normalised linear blend.
    ``s = 0`` and ``s = 1`` return the (normalised, sign-aligned) ends exactly.
    """
    a = np.asarray(q0, dtype=float)
    b = np.asarray(q1, dtype=float)
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    dot = float(a @ b)
    if dot < 0.0:
        b, dot = -b, -dot
    if s == 0.0:
        return a
    if s == 1.0:
        return b
    if dot > _SLERP_LINEAR_DOT:
        q = (1.0 - s) * a + s * b
    else:
        theta = math.acos(min(dot, 1.0))
        sin_theta = math.sin(theta)
        q = (math.sin((1.0 - s) * theta) / sin_theta) * a + (math.sin(s * theta) / sin_theta) * b
    return q / np.linalg.norm(q)


def interpolate(t0: Matrix, t1: Matrix, s: float) -> Matrix:
    r"""The transform a fraction ``s`` of the way from ``t0`` to ``t1``: the translation linear,
    :math:`(1 - s)\,t_0 + s\,t_1`, the rotation by :func:`slerp` along the shorter arc.

    ``s = 0`` and ``s = 1`` return copies of ``t0`` and ``t1`` exactly; ``s`` outside ``[0, 1]``
    extrapolates.
    """
    a = np.asarray(t0, dtype=float)
    b = np.asarray(t1, dtype=float)
    if s == 0.0:
        return a.copy()
    if s == 1.0:
        return b.copy()
    out = np.eye(4)
    out[:3, :3] = quaternion_matrix(slerp(matrix_quaternion(a), matrix_quaternion(b), s))
    out[:3, 3] = (1.0 - s) * a[:3, 3] + s * b[:3, 3]
    return out
