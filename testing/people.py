"""Scripted people for tick-level tests: a person with plausible keypoints where a test puts them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from anticipate.scene import NUM_KEYPOINTS, Person

__all__ = ["standing_person"]

#: Heights (m) of the 17 COCO keypoints of a standing person, and their lateral offsets (m).
_KEYPOINT_HEIGHTS = np.array([1.65, 1.68, 1.68, 1.66, 1.66, 1.45, 1.45, 1.15, 1.15, 0.9, 0.9,
                              0.95, 0.95, 0.5, 0.5, 0.08, 0.08])
_KEYPOINT_LATERAL = np.array([0.0, 0.03, -0.03, 0.07, -0.07, 0.2, -0.2, 0.25, -0.25, 0.27, -0.27,
                              0.12, -0.12, 0.12, -0.12, 0.12, -0.12])


def standing_person(track_id: int, xy: Sequence[float], velocity: Sequence[float] = (0.0, 0.0),
                    stamp: float = 0.0, heading: float = 0.0) -> Person:
    """A person standing (or walking with ``velocity``) at ``xy`` with 17 plausible keypoints."""
    c, s = np.cos(heading + np.pi / 2), np.sin(heading + np.pi / 2)
    kp = np.zeros((NUM_KEYPOINTS, 3))
    kp[:, 0] = xy[0] + _KEYPOINT_LATERAL * c
    kp[:, 1] = xy[1] + _KEYPOINT_LATERAL * s
    kp[:, 2] = _KEYPOINT_HEIGHTS
    v = np.array([velocity[0], velocity[1], 0.0])
    return Person(track_id=track_id, keypoints=kp, velocity=v, stamp=stamp)
