"""Placement geometry: the robot pose that puts a carried object on a layout slot.

While the robot holds an object its pose relative to the robot is fixed (up to compliance): the
offset ``T_r^o`` (object pose in ``base_link``) measured at grasp time. The robot goal for a slot
``T_slot`` is then ``T_r = T_slot * inverse(T_r^o)``. Tables are symmetric under a half turn, so a
table slot ``theta`` is also reached with ``theta + pi``; the variant closer to the carried table's
current yaw is chosen, so the pair never turns the table around at the goal.

This is ``update_goal`` of Algorithm 3, line 2. Pure: numpy and :mod:`anticipate` core types.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.geometry import angle_diff, se2_compose, se2_inverse, wrap_angle
from anticipate.scene import Layout, ObjectClass, Slot

__all__ = ["object_in_base", "slot_orientation_for_carry", "robot_goal_for_slot", "fillable_slots",
           "update_goal"]


def object_in_base(robot_pose: ArrayLike, object_pose: ArrayLike) -> NDArray[np.float64]:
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


def robot_goal_for_slot(slot: Slot, robot_offset: ArrayLike,
                        robot_pose: Sequence[float] | NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """The robot pose ``(x, y, theta)`` in ``map`` that puts the carried object on ``slot``.

    Args:
        slot: Target slot.
        robot_offset: Carried object's pose in ``base_link``, measured at grasp time.
        robot_pose: The robot's current pose; with it, a table slot's orientation is chosen among
            ``theta`` and ``theta + pi`` as the one closest to the carried table's current yaw.
            Without it, ``slot.theta`` is used as given.
    """
    offset = np.asarray(robot_offset, dtype=float)
    return _goal_for_slot(slot, se2_inverse(offset), _carried_yaw(offset, robot_pose))


def _carried_yaw(offset: NDArray[np.float64],
                 robot_pose: Sequence[float] | NDArray[np.float64] | None) -> float | None:
    """The carried object's yaw in ``map`` (None without a robot pose)."""
    if robot_pose is None:
        return None
    return float(wrap_angle(float(robot_pose[2]) + offset[2]))


def _goal_for_slot(slot: Slot, inverse_offset: NDArray[np.float64],
                   carried_yaw: float | None) -> NDArray[np.float64]:
    """:func:`robot_goal_for_slot` with the offset's inverse and the carried yaw computed by the
    caller (once for all the slots :func:`update_goal` compares)."""
    theta = slot_orientation_for_carry(slot, carried_yaw)
    target = np.array([slot.x, slot.y, theta], dtype=float)
    return se2_compose(target, inverse_offset)


def fillable_slots(slots: Sequence[Slot], origin: ArrayLike | None, half_width: float) -> list[Slot]:
    """The slots that can be filled now without closing the way to another free slot.

    A carried table sweeps a band on its straight way from where it comes from (``origin``, e.g.
    the pickup area's centre) to its slot. A free slot standing in the band of another free slot
    (within ``half_width`` of the segment between ``origin`` and that slot) is filled after it:
    a room is filled from its far end, so no table is carried past one already placed. The slot
    farthest along any band is never held back, so the result is empty only for empty input.

    Args:
        slots: The free slots (one class).
        origin: ``(x, y)`` the objects come from; None returns ``slots`` unchanged.
        half_width: Half the width of the swept band, m (a table carried with its long axis across
            its way: half its length plus a person or the robot at its end).
    """
    slots = list(slots)
    if origin is None or len(slots) < 2:
        return slots
    o = np.asarray(origin, dtype=float)[:2]
    if o.shape != (2,) or not np.all(np.isfinite(o)):
        return slots
    blocked = set()
    rel = [np.array([slot.x, slot.y]) - o for slot in slots]  # each slot seen from the origin
    for target, d in zip(slots, rel, strict=True):
        length = float(np.hypot(*d))
        if length < 1e-9:
            continue
        u = d / length
        for other, r in zip(slots, rel, strict=True):
            if other is target:
                continue
            along = float(r @ u)
            if 0.0 < along < length and abs(float(r[0] * u[1] - r[1] * u[0])) < half_width:
                blocked.add(other.slot_id)
    return [s for s in slots if s.slot_id not in blocked] or slots


def update_goal(layout: Layout | Sequence[Slot], robot_pose: ArrayLike, object_in_base_pose: ArrayLike,
                cls: ObjectClass | str, origin: ArrayLike | None = None,
                half_width: float = 0.0) -> tuple[Slot, NDArray[np.float64]] | None:
    """``update_goal`` of Algorithm 3, line 2: the slot of class ``cls`` whose robot goal is closest.

    Beyond the paper, with ``origin`` the candidates are the :func:`fillable_slots` (a slot that
    stands in the way to another free slot is filled after it), so that the pair never carries a
    table past one already placed.

    Args:
        layout: The remaining layout (filled slots already removed), or a list of slots.
        robot_pose: Current robot pose in ``map``.
        object_in_base_pose: Carried object's pose in ``base_link`` (the grasp offset).
        cls: Class of the carried object.
        origin: Where the objects come from (the pickup area's centre), or None.
        half_width: Half-width of the band a carried object sweeps (:func:`fillable_slots`), m.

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
    if origin is not None:
        slots = fillable_slots(slots, origin, half_width)
    best, best_goal, best_d = None, None, float("inf")
    inverse_offset, carried_yaw = se2_inverse(offset), _carried_yaw(offset, pose)
    for slot in slots:
        goal = _goal_for_slot(slot, inverse_offset, carried_yaw)
        d = float(np.hypot(*(goal[:2] - pose[:2])))
        if d < best_d:
            best, best_goal, best_d = slot, goal, d
    if best is None or best_goal is None:
        return None
    return best, best_goal
