"""PyBullet poses as homogeneous matrices.

PyBullet gives a pose as a position ``(x, y, z)`` and a quaternion ``(x, y, z, w)``; the robot's
frames (grasp frame, camera, links in ``base_link``) are ``(4, 4)`` homogeneous transforms.
Planar poses ``(x, y, theta)`` as matrices are :func:`anticipate.geometry.se2_matrix_3d`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pybullet as p

__all__ = ["quaternion_matrix", "pose_matrix"]


def quaternion_matrix(quat: Sequence[float]) -> np.ndarray:
    """``(3, 3)`` rotation of a PyBullet quaternion ``(x, y, z, w)``."""
    return np.asarray(p.getMatrixFromQuaternion(quat), dtype=float).reshape(3, 3)


def pose_matrix(pos: Sequence[float], quat: Sequence[float]) -> np.ndarray:
    """``(4, 4)`` homogeneous transform of a position and a PyBullet quaternion."""
    t = np.eye(4)
    t[:3, :3] = quaternion_matrix(quat)
    t[:3, 3] = pos
    return t
