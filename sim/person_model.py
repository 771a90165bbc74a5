"""The simulated person's body model: physical and gait parameters, and its 17 COCO keypoints.

Pure (numpy only). :class:`PersonBody` holds what the simulated person is made of (a capsule of a
given radius, height and mass, moved with a bounded force) and how it walks. The keypoints
(:func:`gait_keypoints`) come from a walking gait whose phase advances with the distance walked:
legs and arms swing in opposition, with an amplitude that grows with the walking speed up to
1 m/s; :func:`place_gripping_hands` puts the wrists on the points the hands grip and the elbows
between them and the shoulders. Keypoints are in the person's frame (x forward, y left, z up from
the floor) until :func:`keypoints_in_map` places them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from anticipate.scenario_specs import PERSON_RADIUS

__all__ = ["PersonBody", "gait_keypoints", "place_gripping_hands", "keypoints_in_map"]


@dataclass(frozen=True)
class PersonBody:
    """Physical and gait parameters of a simulated person.

    Attributes:
        radius: Collision capsule radius, m.
        height: Body height, m.
        mass: Mass, kg.
        max_force: Force limit of the constraint that moves the body, N (a firm human push).
        max_yaw_rate: Turning rate limit, rad/s.
        accel: Walking acceleration limit, m/s^2.
        arrive_tolerance: Distance at which a goal counts as reached, m.
        yaw_tolerance: Yaw error at which a turn counts as done, rad.
        hip_height: Height of the root joint (hip centre), m.
        stride: Distance per full gait cycle (two steps), m.
        leash: Largest distance between the reference and the body, m.
        clearance: Gap between the capsule's bottom and the floor, m.
        pass_radius: A point of the route (or a waypoint walked through) counts as passed this
            near, m.
        corner_deviation: How far a person may swing out where its route turns; sets the speed it
            turns at (:mod:`anticipate.sim.walking`), m.
    """

    radius: float = PERSON_RADIUS
    height: float = 1.75
    mass: float = 70.0
    max_force: float = 400.0
    max_yaw_rate: float = 2.5
    accel: float = 1.5
    arrive_tolerance: float = 0.05
    yaw_tolerance: float = 0.05
    hip_height: float = 0.95
    stride: float = 1.4
    leash: float = 0.15
    clearance: float = 0.02
    pass_radius: float = 0.3
    corner_deviation: float = 0.1


_REFERENCE_HEIGHT = 1.75
"""Body height the keypoint layout below is drawn for, m (others are scaled)."""


def gait_keypoints(body: PersonBody, phase: float, speed: float) -> np.ndarray:
    """``(17, 3)`` COCO keypoints in the person's frame at gait ``phase`` (rad) and ``speed`` (m/s)."""
    scale = body.height / _REFERENCE_HEIGHT
    amp = min(1.0, speed / 1.0)
    phi = phase
    kp = np.zeros((17, 3))
    kp[0] = (0.10, 0.0, 1.62)
    kp[1] = (0.08, 0.035, 1.66)
    kp[2] = (0.08, -0.035, 1.66)
    kp[3] = (0.0, 0.075, 1.63)
    kp[4] = (0.0, -0.075, 1.63)
    kp[5] = (0.0, 0.19, 1.45)
    kp[6] = (0.0, -0.19, 1.45)
    kp[11] = (0.0, 0.10, body.hip_height / scale)
    kp[12] = (0.0, -0.10, body.hip_height / scale)
    thigh, shin, upper, fore = 0.45, 0.42, 0.30, 0.27
    for side, sign in ((0, 1.0), (1, -1.0)):
        swing = sign * 0.35 * amp * math.sin(phi)
        flex = 0.5 * amp * max(0.0, math.sin(phi + sign * 0.5 * math.pi))
        hip = kp[11 + side]
        knee = hip + thigh * np.array([math.sin(swing), 0.0, -math.cos(swing)])
        ankle = knee + shin * np.array([math.sin(swing - flex), 0.0, -math.cos(swing - flex)])
        kp[13 + side], kp[15 + side] = knee, ankle
        arm = -sign * 0.4 * amp * math.sin(phi)
        sh = kp[5 + side]
        elbow = sh + upper * np.array([math.sin(arm), 0.0, -math.cos(arm)])
        wrist = elbow + fore * np.array([math.sin(arm + 0.25), 0.0, -math.cos(arm + 0.25)])
        kp[7 + side], kp[9 + side] = elbow, wrist
    kp *= scale
    return kp


def place_gripping_hands(kp: np.ndarray, hands: Sequence[int], grip_points: np.ndarray,
                         position: np.ndarray, yaw: float) -> None:
    """Moves the wrists of ``kp`` (person frame, in place) onto the gripped points.

    Args:
        kp: ``(17, 3)`` keypoints in the person's frame.
        hands: The hand of each gripped point: 0 left, 1 right.
        grip_points: ``(n, 3)`` gripped points in ``map``.
        position: The person's position in ``map`` (its ``x``, ``y`` are the frame's origin).
        yaw: The person's yaw, rad.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    for (hand, w) in zip(hands, grip_points, strict=False):
        d = w - position
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], w[2]])
        sh = kp[5 + hand]
        kp[9 + hand] = local
        mid = 0.5 * (sh + local)
        outward = 0.06 if hand == 0 else -0.06
        kp[7 + hand] = mid + np.array([0.0, outward, -0.08])


def keypoints_in_map(kp: np.ndarray, position: np.ndarray, yaw: float) -> np.ndarray:
    """``(17, 3)`` keypoints of the person's frame placed at ``position`` (``x``, ``y``) and ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = kp.copy()
    out[:, 0] = position[0] + c * kp[:, 0] - s * kp[:, 1]
    out[:, 1] = position[1] + s * kp[:, 0] + c * kp[:, 1]
    return out
