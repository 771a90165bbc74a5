"""SE(2) and small geometric helpers shared by every layer.

Poses on the ground plane are ``(x, y, theta)`` in metres and radians (REP-103: x forward, y left,
theta counter-clockwise about z). Functions accept a single pose of shape ``(3,)`` or a batch of
shape ``(N, 3)`` where that makes sense and return ``numpy`` arrays of float64.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = [
    "wrap_angle",
    "angle_diff",
    "fold_pi",
    "circular_mean",
    "clip_planar_velocity",
    "yaw_error_symmetric",
    "se2_compose",
    "se2_inverse",
    "se2_between",
    "se2_matrix",
    "se2_matrix_3d",
    "se2_inverse_matrix_3d",
    "se2_from_matrix",
    "se2_from_matrix_3d",
    "transform_points",
    "inverse_transform_points",
    "rotate_vectors",
    "point_in_polygon",
    "polygon_centroid",
    "polygon_area",
    "rectangle_corners",
]


def wrap_angle(angle):
    """Wraps an angle (or array of angles) to [-pi, pi)."""
    a = np.asarray(angle, dtype=float)
    wrapped = (a + np.pi) % (2.0 * np.pi) - np.pi
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def angle_diff(a, b):
    """Signed smallest difference ``a - b`` wrapped to [-pi, pi)."""
    return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def fold_pi(angle):
    """Folds a yaw into [0, pi): the 180 degree symmetry of a rectangular table."""
    a = np.asarray(angle, dtype=float) % np.pi
    # `%` can return pi for inputs a hair below a multiple of pi.
    a = np.where(a >= np.pi, a - np.pi, a)
    return float(a) if a.ndim == 0 else a


def circular_mean(angles, weights=None, symmetry: int = 1) -> float:
    r"""Weighted mean of angles with ``symmetry``-fold symmetry (2: theta and theta + pi are one).

    .. math:: \bar\theta = \frac{1}{s}\,\operatorname{atan2}\Big(\sum_i w_i \sin(s\theta_i),
              \sum_i w_i \cos(s\theta_i)\Big)

    folded into [0, pi) for ``s = 2`` and wrapped into [-pi, pi) otherwise.
    """
    a = np.asarray(angles, dtype=float) * symmetry
    w = np.ones(len(a)) if weights is None else np.asarray(weights, dtype=float)
    m = math.atan2(float((w * np.sin(a)).sum()), float((w * np.cos(a)).sum())) / symmetry
    return fold_pi(m) if symmetry == 2 else wrap_angle(m)


def clip_planar_velocity(v, max_lin: float, max_rot: float) -> np.ndarray:
    r"""A base twist ``(v_x, v_y, omega)`` within the limits.

    The linear part is scaled as a vector, so the direction of travel is kept:

    .. math:: v_{xy} \leftarrow v_{xy} \min\!\Big(1, \frac{v_{max}}{\lVert v_{xy} \rVert}\Big),
              \qquad \omega \leftarrow \operatorname{clip}(\omega, -\omega_{max}, \omega_{max})

    A limit of zero or less allows no motion on that part; a twist with a NaN or an infinity is
    the zero twist.
    """
    cmd = np.array(v, dtype=float).reshape(3)
    if not np.all(np.isfinite(cmd)):
        return np.zeros(3)
    if max_lin <= 0.0:
        cmd[:2] = 0.0
    else:
        speed = math.hypot(cmd[0], cmd[1])
        if speed > max_lin:
            cmd[:2] *= max_lin / speed
    cmd[2] = float(np.clip(cmd[2], -max_rot, max_rot)) if max_rot > 0.0 else 0.0
    return cmd


def yaw_error_symmetric(a, b, symmetry: int = 1):
    """Absolute yaw error between ``a`` and ``b`` for an object with ``symmetry``-fold yaw symmetry.

    ``symmetry=2`` is a table (theta and theta + pi are the same pose); ``symmetry=1`` a chair.
    """
    period = 2.0 * np.pi / symmetry
    d = (np.asarray(a, dtype=float) - np.asarray(b, dtype=float)) % period
    d = np.minimum(d, period - d)
    return float(d) if np.ndim(d) == 0 else d


def se2_matrix(pose) -> np.ndarray:
    """Homogeneous 3x3 matrix of a pose ``(x, y, theta)``."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_matrix_3d(pose) -> np.ndarray:
    """Homogeneous 4x4 matrix of a pose ``(x, y, theta)`` on the ground plane (z = 0, a rotation
    about z): :func:`se2_matrix` lifted to 3-D."""
    m = se2_matrix(pose)
    t = np.eye(4)
    t[:2, :2] = m[:2, :2]
    t[:2, 3] = m[:2, 2]
    return t


def se2_inverse_matrix_3d(pose) -> np.ndarray:
    r"""Inverse of :func:`se2_matrix_3d` in closed form (no matrix inversion):

    .. math:: T^{-1} = \begin{pmatrix} R^\top & -R^\top t \\ 0 & 1 \end{pmatrix}
    """
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    t = np.eye(4)
    t[:2, :2] = [[c, s], [-s, c]]
    t[0, 3] = -(c * x + s * y)
    t[1, 3] = s * x - c * y
    return t


def se2_from_matrix(m: np.ndarray) -> np.ndarray:
    """Pose ``(x, y, theta)`` of a homogeneous 3x3 matrix."""
    return np.array([m[0, 2], m[1, 2], math.atan2(m[1, 0], m[0, 0])])


def se2_from_matrix_3d(m: np.ndarray) -> np.ndarray:
    """Pose ``(x, y, theta)`` of a homogeneous 4x4 matrix on the ground plane (the inverse of
    :func:`se2_matrix_3d`; of any transform, its translation's x, y and its x axis' heading)."""
    return np.array([m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])])


def se2_compose(a, b) -> np.ndarray:
    """``a * b``: the pose ``b`` (expressed in frame ``a``) expressed in ``a``'s parent frame.

    Works on single poses ``(3,)`` or on batches ``(N, 3)`` (broadcast against each other).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, np.asarray(th)], axis=-1)


def se2_inverse(a) -> np.ndarray:
    """Inverse pose: ``se2_compose(a, se2_inverse(a))`` is the identity."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    th = wrap_angle(-a[..., 2])
    return np.stack([x, y, np.asarray(th)], axis=-1)


def se2_between(a, b) -> np.ndarray:
    """Pose of ``b`` in the frame of ``a``: ``inverse(a) * b``."""
    return se2_compose(se2_inverse(a), b)


def transform_points(pose, points) -> np.ndarray:
    """Maps points ``(..., 2)`` or ``(..., 3)`` from the frame ``pose`` into its parent frame.

    A third coordinate (height) is passed through unchanged.
    """
    p = np.asarray(points, dtype=float)
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    out = p.copy()
    out[..., 0] = x + c * p[..., 0] - s * p[..., 1]
    out[..., 1] = y + s * p[..., 0] + c * p[..., 1]
    return out


def inverse_transform_points(pose, points) -> np.ndarray:
    """Maps points from the parent frame into the frame ``pose`` (e.g. ``map`` -> ``base_link``)."""
    p = np.asarray(points, dtype=float)
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    dx = p[..., 0] - x
    dy = p[..., 1] - y
    out = p.copy()
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    return out


def rotate_vectors(theta: float, vectors) -> np.ndarray:
    """Rotates vectors ``(..., 2)`` or ``(..., 3)`` by ``theta`` about z (no translation)."""
    v = np.asarray(vectors, dtype=float)
    c, s = math.cos(theta), math.sin(theta)
    out = v.copy()
    out[..., 0] = c * v[..., 0] - s * v[..., 1]
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    return out


def point_in_polygon(point, polygon) -> bool:
    """Even-odd rule test of a 2D point against a polygon given as ``(N, 2)`` vertices."""
    px, py = float(point[0]), float(point[1])
    poly = np.asarray(polygon, dtype=float)
    inside = False
    n = len(poly)
    j = n - 1
    for i in range(n):
        xi, yi = poly[i]
        xj, yj = poly[j]
        if (yi > py) != (yj > py):
            x_cross = xi + (py - yi) * (xj - xi) / (yj - yi)
            if px < x_cross:
                inside = not inside
        j = i
    return inside


def polygon_area(polygon) -> float:
    """Unsigned area of a simple polygon (shoelace formula)."""
    p = np.asarray(polygon, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def polygon_centroid(polygon) -> np.ndarray:
    """Area centroid of a simple polygon; the vertex mean for degenerate ones."""
    p = np.asarray(polygon, dtype=float)
    x, y = p[:, 0], p[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    a = 0.5 * cross.sum()
    if abs(a) < 1e-12:
        return p.mean(axis=0)
    cx = ((x + np.roll(x, -1)) * cross).sum() / (6.0 * a)
    cy = ((y + np.roll(y, -1)) * cross).sum() / (6.0 * a)
    return np.array([cx, cy])


def rectangle_corners(pose, length: float, width: float) -> np.ndarray:
    """The 4 corners ``(4, 2)`` of a rectangle centred at ``pose``, ``length`` along its x-axis.

    Order: (+x,+y), (-x,+y), (-x,-y), (+x,-y), counter-clockwise.
    """
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return transform_points(pose, local)


def as_pose(values: Iterable[float]) -> np.ndarray:
    """Validated float array of shape (3,)."""
    arr = np.asarray(list(values), dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"a pose needs 3 values (x, y, theta), got {arr.shape}")
    return arr
