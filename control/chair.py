"""Chair handling: the robot alone holds the backrest with both grippers and drives the chair.

Convention: a chair's +x axis points from its backrest toward the front of its seat (the way a
seated person looks). The robot stands behind the backrest, ``standoff`` from the chair centre,
facing the chair, so the chair moves rigidly with the base while grasped::

        robot ->|backrest| seat  ->  +x of the chair
        x_r = x_c - standoff * (cos th_c, sin th_c),  theta_r = th_c

No compliance: a proportional omnidirectional controller with limits drives the robot pose that
puts the chair on its slot, with a slower final approach. Pure: numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.config import ChairConfig
from anticipate.geometry import angle_diff, rotate_vectors, wrap_angle
from anticipate.scene import Slot

__all__ = ["ChairCommand", "chair_approach_pose", "chair_robot_goal", "chair_push_velocity"]


@dataclass(frozen=True)
class ChairCommand:
    """One step of the chair controller.

    Attributes:
        velocity: ``(v_x, v_y, omega)`` in ``base_link``.
        reached: Within ``tau_goal`` and ``tau_goal_yaw`` of the goal (velocity is zero).
        pos_error: Distance to the goal position, m.
        yaw_error: Signed yaw error ``theta_goal - theta_r``, rad.
        phase: ``"reached"``, ``"fine"`` (final approach), ``"coarse"``, or ``"invalid"``.
    """

    velocity: NDArray[np.float64]
    reached: bool
    pos_error: float
    yaw_error: float
    phase: str


def chair_approach_pose(chair_pose: Sequence[float] | NDArray[np.float64],
                        standoff: float) -> NDArray[np.float64]:
    """The robot pose behind the chair's backrest, facing the chair, ``standoff`` from its centre."""
    x, y, th = (float(v) for v in chair_pose)
    return np.array([x - standoff * np.cos(th), y - standoff * np.sin(th), wrap_angle(th)])


def chair_robot_goal(slot: Slot, standoff: float) -> NDArray[np.float64]:
    """The robot pose that puts a chair held by its backrest on ``slot`` (chairs: no symmetry)."""
    return chair_approach_pose(slot.pose, standoff)


def chair_push_velocity(robot_pose: ArrayLike, goal_pose: ArrayLike, cfg: ChairConfig) -> ChairCommand:
    r"""Proportional omnidirectional controller toward ``goal_pose``, with limits.

    With the goal offset :math:`d = R(-\theta_r)(x_{goal} - x_r)` in ``base_link`` and the yaw
    error :math:`\Delta\theta = \operatorname{wrap}(\theta_{goal} - \theta_r)`:

    .. math::

        v_{xy} = \frac{d}{\lVert d \rVert}\,
                 \operatorname{clip}\big(k_{lin} \lVert d \rVert,\; \min(v_{min}, v_{lim}),\; v_{lim}\big),
        \qquad \omega = \operatorname{clip}(k_{rot}\,\Delta\theta,\; -\omega_{max},\; \omega_{max})

    where :math:`v_{lim}` is ``fine_max_lin`` inside ``fine_radius`` (a precise final approach
    that does not overshoot with a chair in the grippers) and ``max_lin`` outside; the floor
    ``min_lin`` keeps friction from stalling the last millimetres. Each part is zero once within
    its tolerance (``tau_goal``, ``tau_goal_yaw``); within both the goal is reached.

    Args:
        robot_pose: ``(x, y, theta)`` in ``map``.
        goal_pose: Robot goal in ``map`` (:func:`chair_robot_goal`).
        cfg: Gains, limits and tolerances.
    """
    pose = np.asarray(robot_pose, dtype=float)
    goal = np.asarray(goal_pose, dtype=float)
    if pose.shape != (3,) or goal.shape != (3,) or not (np.all(np.isfinite(pose))
                                                       and np.all(np.isfinite(goal))):
        return ChairCommand(np.zeros(3), False, float("nan"), float("nan"), "invalid")
    d = rotate_vectors(-pose[2], goal[:2] - pose[:2])
    dist = float(np.hypot(*d))
    dth = float(angle_diff(goal[2], pose[2]))
    pos_ok = dist < cfg.tau_goal
    yaw_ok = abs(dth) < cfg.tau_goal_yaw
    if pos_ok and yaw_ok:
        return ChairCommand(np.zeros(3), True, dist, dth, "reached")
    fine = dist < cfg.fine_radius
    v = np.zeros(3)
    if not pos_ok:
        speed = cfg.k_lin * dist
        limit = cfg.fine_max_lin if fine else cfg.max_lin
        speed = float(np.clip(speed, min(cfg.min_lin, limit), limit))
        v[:2] = d / dist * speed
    if not yaw_ok:
        v[2] = float(np.clip(cfg.k_rot * dth, -cfg.max_rot, cfg.max_rot))
    return ChairCommand(v, False, dist, dth, "fine" if fine else "coarse")
