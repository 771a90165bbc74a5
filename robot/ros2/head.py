r"""The head's approximate kinematics: look-at angles and the camera pose from the head joints.

No tf on this side: the geometry is :class:`~anticipate.robot.ros2.config.HeadGeometry` (the
pan/tilt point ``pan_origin`` in ``base_link``, the optical centre ``camera_offset`` in the head
frame, the sign of the tilt joint). With pan :math:`\psi` and the upward tilt
:math:`\phi = s_{tilt}\,q_{tilt}`, the head frame is :math:`R = R_z(\psi)\,R_y(-\phi)` and the
optical frame (z forward, x right, y down) is :math:`R\,R_{opt}` at
``pan_origin`` :math:`+ R` ``camera_offset``.
"""

from __future__ import annotations

import math

import numpy as np

from anticipate.robot.ros2.config import HeadGeometry

__all__ = ["head_angles_for", "camera_pose"]

_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""The optical frame's axes in the head frame (REP-103 camera convention)."""


def head_angles_for(head: HeadGeometry, point_base: np.ndarray) -> tuple[float, float]:
    """Pan and tilt joint angles that point the head at ``point_base`` (clipped to the limits)."""
    d = np.asarray(point_base, dtype=float) - np.asarray(head.pan_origin)
    pan_lo, pan_hi = head.pan_limits
    tilt_lo, tilt_hi = head.tilt_limits
    pan = float(np.clip(math.atan2(d[1], d[0]), pan_lo, pan_hi))
    tilt = head.tilt_sign * math.atan2(d[2], math.hypot(d[0], d[1]))
    return pan, float(np.clip(tilt, tilt_lo, tilt_hi))


def camera_pose(head: HeadGeometry, pan: float, tilt: float) -> np.ndarray:
    """``(4, 4)`` optical-frame pose in ``base_link`` for the pan and tilt joint positions."""
    up = head.tilt_sign * tilt
    cp, sp, cu, su = math.cos(pan), math.sin(pan), math.cos(-up), math.sin(-up)
    rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cu, 0.0, su], [0.0, 1.0, 0.0], [-su, 0.0, cu]])
    head_r = rz @ ry
    pose = np.eye(4)
    pose[:3, :3] = head_r @ _OPTICAL
    pose[:3, 3] = np.asarray(head.pan_origin) + head_r @ np.asarray(head.camera_offset)
    return pose
