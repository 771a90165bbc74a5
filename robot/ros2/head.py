r"""The head's look-at angles, aimed from :class:`~anticipate.robot.ros2.config.HeadGeometry` (the
pan/tilt point ``pan_origin`` in ``base_link``, the sign of the tilt joint). The pose of the
camera in a frame comes from TF (:mod:`~anticipate.robot.ros2.robot_frames`), not from here.
"""

from __future__ import annotations

import math

import numpy as np

from anticipate.robot.ros2.config import HeadGeometry

__all__ = ["head_angles_for"]


def head_angles_for(head: HeadGeometry, point_base: np.ndarray) -> tuple[float, float]:
    """Pan and tilt joint angles that point the head at ``point_base`` (clipped to the limits)."""
    d = np.asarray(point_base, dtype=float) - np.asarray(head.pan_origin)
    pan_lo, pan_hi = head.pan_limits
    tilt_lo, tilt_hi = head.tilt_limits
    pan = float(np.clip(math.atan2(d[1], d[0]), pan_lo, pan_hi))
    tilt = head.tilt_sign * math.atan2(d[2], math.hypot(d[0], d[1]))
    return pan, float(np.clip(tilt, tilt_lo, tilt_hi))

