"""Pickup pose anticipation: where the robot goes to grasp the table a person is about to lift.

Paper Sec. III-C, Algorithm 2. The robot grasps the table at the end opposite to the person, on the
table's long axis ``n_t`` (its x-axis), ``delta_grasp`` from the table centre, facing the table::

            n_t ->
      person    [=========== table ===========]    robot
        x_p             x_t                       x_goal = x_t + s * delta_grasp * n_t
                                                  theta_goal = theta_t + pi (faces -n_t)

      n_p = x_t - x_p points from the person to the table; s = sign(n_p . n_t) = +1 here: the
      person stands on the -n_t end, so the robot takes the +n_t end and looks back along -n_t.

      robot    [=========== table ===========]    person
      x_goal = x_t - delta_grasp * n_t            s = -1: the robot faces +n_t, theta_goal = theta_t

Pure: numpy and :mod:`anticipate` core types only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.config import PickupConfig
from anticipate.geometry import angle_diff, wrap_angle
from anticipate.scene import Area, ObjectClass, Person, SceneObject

__all__ = [
    "PickupDecision",
    "select_tables",
    "select_person",
    "closest_table",
    "approach_side",
    "pickup_goal_pose",
    "pickup_goal_reached",
    "anticipate_pickup_pose",
    "baseline_pickup_pose",
]


@dataclass(frozen=True)
class PickupDecision:
    """One evaluation of Algorithm 2.

    Attributes:
        table_id: The table the person is about to lift.
        side: ``s`` in {+1, -1}: the robot takes the table's ``s * n_t`` end.
        goal: Robot goal pose ``(x, y, theta)`` in ``map``.
        person_id: Track id of the person the decision follows.
        done: The robot stands at the goal (position, yaw) and is (almost) still.
        pos_error: Distance of the robot to the goal position, m.
        yaw_error: Absolute yaw error to the goal, rad.
    """

    table_id: str
    side: int
    goal: NDArray[np.float64]
    person_id: int
    done: bool
    pos_error: float
    yaw_error: float


def select_tables(tables: Sequence[SceneObject], pickup_area: Area) -> list[SceneObject]:
    """Tables whose centre lies inside the pickup area (Algorithm 2, line 2); NaN poses are skipped."""
    out = []
    for t in tables:
        if t.cls is not ObjectClass.TABLE:
            continue
        pose = np.asarray(t.pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            continue
        if pickup_area.contains(pose[:2]):
            out.append(t)
    return out


def select_person(persons: Sequence[Person], pickup_area: Area, tau_p: float) -> Person | None:
    """The person whose root is closest to the area's centre, if within ``tau_p`` (line 3)."""
    centre = pickup_area.centre
    best, best_d = None, float("inf")
    for p in persons:
        root = np.asarray(p.root, dtype=float)
        if root.shape[0] < 2 or not np.all(np.isfinite(root[:2])):
            continue
        d = float(np.hypot(*(root[:2] - centre)))
        if d < best_d:
            best, best_d = p, d
    if best is None or best_d > tau_p:
        return None
    return best


def closest_table(tables: Sequence[SceneObject], person_xy: ArrayLike) -> SceneObject | None:
    """The table whose centre is closest to the person's root (line 5)."""
    if not tables:
        return None
    xy = np.asarray(person_xy, dtype=float)[:2]
    d = [float(np.hypot(*(np.asarray(t.pose[:2]) - xy))) for t in tables]
    return tables[int(np.argmin(d))]


def approach_side(table_pose: Sequence[float] | NDArray[np.float64], person_xy: ArrayLike) -> int:
    """``s = sign(n_p . n_t)`` with ``n_p = x_t - x_p`` (lines 7-8); +1 when exactly 0."""
    th = float(table_pose[2])
    n_t = np.array([np.cos(th), np.sin(th)])
    n_p = np.asarray(table_pose[:2], dtype=float) - np.asarray(person_xy, dtype=float)[:2]
    return -1 if float(n_p @ n_t) < 0.0 else 1


def pickup_goal_pose(table_pose: Sequence[float] | NDArray[np.float64], side: int,
                     delta_grasp: float) -> NDArray[np.float64]:
    """``x_goal = x_t + s * delta_grasp * n_t`` and ``adjust_ori``: the robot faces the table (lines 9-10).

    Args:
        table_pose: ``(x, y, theta)`` of the table in ``map``.
        side: ``s``: +1 puts the robot on the table's +x end (facing -x), -1 on the -x end.
        delta_grasp: Table centre to robot base centre, m.
    """
    if side not in (1, -1):
        raise ValueError(f"side must be +1 or -1, got {side!r}")
    x, y, th = (float(v) for v in table_pose)
    n_t = np.array([np.cos(th), np.sin(th)])
    goal_xy = np.array([x, y]) + side * delta_grasp * n_t
    theta_goal = wrap_angle(th + np.pi) if side > 0 else wrap_angle(th)
    return np.array([goal_xy[0], goal_xy[1], theta_goal])


def pickup_goal_reached(goal: ArrayLike, robot_pose: ArrayLike, robot_velocity: ArrayLike,
                        cfg: PickupConfig) -> tuple[bool, float, float]:
    """Line 12: ``pos_diff < tau_goal`` and ``|v_r| < tau_vel`` (plus yaw within ``tau_yaw``).

    Returns:
        ``(done, pos_error, yaw_error)``. ``|v_r|`` is the linear speed of the base.
    """
    goal = np.asarray(goal, dtype=float)
    pose = np.asarray(robot_pose, dtype=float)
    vel = np.asarray(robot_velocity, dtype=float)
    pos_err = float(np.hypot(*(goal[:2] - pose[:2])))
    yaw_err = abs(float(angle_diff(goal[2], pose[2])))
    speed = float(np.hypot(vel[0], vel[1])) if vel.shape[0] >= 2 else float("inf")
    if not (np.isfinite(pos_err) and np.isfinite(yaw_err) and np.isfinite(speed)):
        return False, pos_err, yaw_err
    done = pos_err < cfg.tau_goal and speed < cfg.tau_vel and yaw_err < cfg.tau_yaw
    return done, pos_err, yaw_err


def anticipate_pickup_pose(persons: Sequence[Person], tables: Sequence[SceneObject],
                           pickup_area: Area, robot_pose: ArrayLike, robot_velocity: ArrayLike,
                           cfg: PickupConfig) -> PickupDecision | None:
    """Pickup pose anticipation, one pass of the loop of Algorithm 2, lines 2-13.

    Line 2 ``select_tables``: tables inside ``A_pick``. Line 3 ``select_person``: the person closest
    to the area's centre within ``tau_p``. Line 5 ``closest_table`` to that person. Lines 7-9:
    ``n_t``, ``n_p``, ``x_goal = x_t + sign(n_p . n_t) * delta_grasp * n_t``. Line 10
    ``adjust_ori``: the robot faces the table. Line 11 publishing is the caller's (the behavior
    sends ``decision.goal`` to navigation). Lines 12-13: ``done`` when the robot is within
    ``tau_goal`` of the goal, slower than ``tau_vel`` and (beyond the paper) within ``tau_yaw``.

    Called on every tick, so the goal follows the person when they switch side or table.

    Args:
        persons: Tracked persons (their roots are used).
        tables: Tracked objects; non-tables are ignored.
        pickup_area: ``A_pick^table``.
        robot_pose: ``(x, y, theta)`` in ``map``.
        robot_velocity: ``(v_x, v_y, omega)`` in ``base_link``.
        cfg: Thresholds and grasp distance.

    Returns:
        The decision, or None when no person is within ``tau_p`` of the area or no table is in it.
    """
    candidates = select_tables(tables, pickup_area)
    person = select_person(persons, pickup_area, cfg.tau_p)
    if person is None or not candidates:
        return None
    person_xy = np.asarray(person.root, dtype=float)[:2]
    table = closest_table(candidates, person_xy)
    assert table is not None  # candidates is not empty
    side = approach_side(table.pose, person_xy)
    goal = pickup_goal_pose(table.pose, side, cfg.delta_grasp)
    done, pos_err, yaw_err = pickup_goal_reached(goal, robot_pose, robot_velocity, cfg)
    return PickupDecision(table_id=table.object_id, side=side, goal=goal,
                          person_id=int(person.track_id), done=done,
                          pos_error=pos_err, yaw_error=yaw_err)


def baseline_pickup_pose(table: SceneObject, side: int, cfg: PickupConfig) -> NDArray[np.float64]:
    """The touchscreen baseline: the same goal geometry for a table and side the person entered.

    ``side`` is the end the *robot* takes (as :attr:`PickupDecision.side`).
    """
    return pickup_goal_pose(table.pose, side, cfg.delta_grasp)
