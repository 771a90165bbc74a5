"""Placement geometry: the robot pose that puts a carried object on a layout slot.

While the robot holds an object its pose relative to the robot is fixed (up to compliance): the
offset ``T_r^o`` (object pose in ``base_link``) measured at grasp time. The robot goal for a slot
``T_slot`` is then ``T_r = T_slot * inverse(T_r^o)``. Tables are symmetric under a half turn, so a
table slot ``theta`` is also reached with ``theta + pi``; the variant closer to the carried table's
current yaw is chosen, so the pair never turns the table around at the goal.

This is ``update_goal`` of Algorithm 3, line 2. Pure: numpy and :mod:`anticipate` core types.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from anticipate.geometry import angle_diff, se2_compose, se2_inverse, wrap_angle
from anticipate.scene import Layout, ObjectClass, Slot

__all__ = ["object_in_base", "slot_orientation_for_carry", "robot_goal_for_slot", "update_goal"]


def object_in_base(robot_pose, object_pose) -> np.ndarray:
    """The grasp offset: the object's pose in ``base_link`` (both poses in ``map``)."""
    return se2_compose(se2_inverse(np.asarray(robot_pose, float)), np.asarray(object_pose, float))


def slot_orientation_for_carry(slot: Slot, carried_yaw: float | None) -> float:
    """The slot yaw to aim for: for a table, ``theta`` or ``theta + pi``, whichever is closer to
    ``carried_yaw`` (the carried object's current yaw in ``map``); chairs have no symmetry."""
    theta = float(slot.theta)
    if ObjectClass(slot.cls) is not ObjectClass.TABLE or carried_yaw is None:
        return wrap_angle(theta)
    flipped = theta + np.pi
    if abs(angle_diff(flipped, carried_yaw)) < abs(angle_diff(theta, carried_yaw)):
        return wrap_angle(flipped)
    return wrap_angle(theta)


def robot_goal_for_slot(slot: Slot, robot_offset, robot_pose=None) -> np.ndarray:
    """The robot pose ``(x, y, theta)`` in ``map`` that puts the carried object on ``slot``.

    Args:
        slot: Target slot.
        robot_offset: Carried object's pose in ``base_link``, measured at grasp time.
        robot_pose: The robot's current pose; with it, a table slot's orientation is chosen among
            ``theta`` and ``theta + pi`` as the one closest to the carried table's current yaw.
            Without it, ``slot.theta`` is used as given.
    """
    offset = np.asarray(robot_offset, dtype=float)
    carried_yaw = None
    if robot_pose is not None:
        carried_yaw = float(wrap_angle(float(robot_pose[2]) + offset[2]))
    theta = slot_orientation_for_carry(slot, carried_yaw)
    target = np.array([slot.x, slot.y, theta], dtype=float)
    return se2_compose(target, se2_inverse(offset))


def update_goal(layout: Layout | Sequence[Slot], robot_pose, object_in_base_pose,
                cls: ObjectClass | str) -> tuple[Slot, np.ndarray] | None:
    """``update_goal`` of Algorithm 3, line 2: the slot of class ``cls`` whose robot goal is closest.

    Args:
        layout: The remaining layout (filled slots already removed), or a list of slots.
        robot_pose: Current robot pose in ``map``.
        object_in_base_pose: Carried object's pose in ``base_link`` (the grasp offset).
        cls: Class of the carried object.

    Returns:
        ``(slot, robot_goal_pose)``, or None when no slot of that class is left or inputs are NaN.
    """
    pose = np.asarray(robot_pose, dtype=float)
    offset = np.asarray(object_in_base_pose, dtype=float)
    if pose.shape != (3,) or offset.shape != (3,) or not (np.all(np.isfinite(pose))
                                                         and np.all(np.isfinite(offset))):
        return None
    cls = ObjectClass(cls)
    slots = layout.of_class(cls) if isinstance(layout, Layout) else [
        s for s in layout if ObjectClass(s.cls) is cls]
    best, best_goal, best_d = None, None, float("inf")
    for slot in slots:
        goal = robot_goal_for_slot(slot, offset, pose)
        d = float(np.hypot(*(goal[:2] - pose[:2])))
        if d < best_d:
            best, best_goal, best_d = slot, goal, d
    if best is None:
        return None
    return best, best_goal
