"""The carried object as the robot knows it during a carry: where it sits in the hands, and
whether the partner still holds its far end.

Estimates beside Algorithm 3 (:mod:`anticipate.control.carry`), beyond the paper: the held
object's pose follows the rigid motion of the compliant hands; a table's centre is placed from
the near edge it is grasped by; the scene model's wrist keypoints tell a partner who let go.
Pure: numpy and :mod:`anticipate` core types.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.control.carry import ArmPositions
from anticipate.geometry import angle_diff, wrap_angle
from anticipate.scene import Person

__all__ = ["WRIST_KEYPOINTS", "held_object_offset", "table_offset_from_grasps", "partner_holds_table"]

WRIST_KEYPOINTS = (9, 10)
"""COCO indices of the left and right wrists."""


def held_object_offset(offset: ArrayLike, ee_init: ArmPositions,
                       ee_now: ArmPositions) -> NDArray[np.float64] | None:
    """The held object's pose in ``base_link`` now, from where the compliant hands moved it.

    The object is rigid in the grippers: the planar rigid motion that takes the hands from their
    positions at the start of the carry (``x_ee,init``) to where they are now moves the object's
    pose ``offset`` (measured at the grasp) the same way. Two hands give the rotation (the line
    between them); one hand gives a translation only.

    Args:
        offset: ``(x, y, theta)`` of the object in ``base_link`` at the start of the carry.
        ee_init: Hand positions then (mapping ``arm -> (3,)``).
        ee_now: Hand positions now.

    Returns:
        ``(x, y, theta)``, or None for malformed or NaN input.
    """
    off = np.asarray(offset, dtype=float)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        return None
    try:
        if isinstance(ee_init, Mapping) and isinstance(ee_now, Mapping):
            keys = sorted(set(ee_init) & set(ee_now))
            a = np.array([np.asarray(ee_init[k], dtype=float)[:2] for k in keys])
            b = np.array([np.asarray(ee_now[k], dtype=float)[:2] for k in keys])
        else:
            a = np.asarray(ee_init, dtype=float)[:, :2]
            b = np.asarray(ee_now, dtype=float)[:, :2]
    except (TypeError, ValueError, KeyError, IndexError):
        return None
    if a.shape != b.shape or a.shape[0] == 0 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return None
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    rot = 0.0
    if a.shape[0] >= 2:
        da, db = a[-1] - a[0], b[-1] - b[0]
        if np.hypot(*da) > 1e-3 and np.hypot(*db) > 1e-3:
            rot = float(angle_diff(np.arctan2(db[1], db[0]), np.arctan2(da[1], da[0])))
    c, s = np.cos(rot), np.sin(rot)
    r = off[:2] - ca
    xy = cb + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1]])
    return np.array([xy[0], xy[1], float(wrap_angle(off[2] + rot))])


def table_offset_from_grasps(grasp_poses: Mapping[str, NDArray[np.float64]], table_length: float,
                             inset: float) -> NDArray[np.float64] | None:
    """The table's pose in ``base_link`` from its perceived grasp poses on the near end edge.

    Onboard perception fits the near edge well, but the table's centre from the visible top
    is biased when the far end is out of view or hidden (by the person holding it): the centre
    is ``table_length / 2`` beyond the near edge along the grasps' approach, the grasp points
    sitting ``inset`` inside the edge.

    Args:
        grasp_poses: By arm, ``(4, 4)`` grasp frames (z = approach direction).
        table_length: Known length of the table, m.
        inset: Grasp points' distance inside the near edge, m.

    Returns:
        ``(x, y, theta)`` (theta: the approach direction), or None without two finite grasps.
    """
    try:
        frames = [np.asarray(T, dtype=float) for T in grasp_poses.values()]
    except (AttributeError, TypeError, ValueError):
        return None
    frames = [T for T in frames if T.shape == (4, 4) and np.all(np.isfinite(T))]
    if len(frames) < 2 or not (np.isfinite(table_length) and table_length > 0):
        return None
    mid = np.mean([T[:2, 3] for T in frames], axis=0)
    approach = np.mean([T[:2, 2] for T in frames], axis=0)
    norm = float(np.hypot(*approach))
    if norm < 1e-6:
        return None
    approach /= norm
    centre = mid + (0.5 * table_length - inset) * approach
    return np.array([centre[0], centre[1], float(np.arctan2(approach[1], approach[0]))])


def partner_holds_table(persons: Sequence[Person], table_pose: ArrayLike, table_length: float,
                        robot_xy: ArrayLike,
                        max_dist: float = 0.35, occluded_within: float | None = None) -> bool:
    """Whether some person holds the table's far end (the end away from the robot).

    From the scene model alone: a person's wrist keypoint within ``max_dist`` (in the ground
    plane) of the midpoint of the far end edge. This is how the robot notices, beyond its own
    hands, that the co-carrier let go and walked off.

    Args:
        persons: Tracked persons (map frame keypoints).
        table_pose: ``(x, y, theta)`` of the carried table.
        table_length: Its length along x, m.
        robot_xy: The robot's position.
        max_dist: Wrist to edge tolerance, m.
        occluded_within: With a distance, a person whose root stands within it of the far end
            but whose wrists the cameras do not see (occluded by the table or the robot: NaN
            keypoints) counts as holding: a hidden hand is not a hand that let go.
    """
    pose = np.asarray(table_pose, dtype=float)
    rxy = np.asarray(robot_xy, dtype=float)[:2]
    if pose.shape != (3,) or not (np.all(np.isfinite(pose)) and np.all(np.isfinite(rxy))):
        return False
    axis = np.array([np.cos(pose[2]), np.sin(pose[2])])
    ends = [pose[:2] + 0.5 * table_length * axis, pose[:2] - 0.5 * table_length * axis]
    far = max(ends, key=lambda e: float(np.hypot(*(e - rxy))))
    for person in persons:
        kp = np.asarray(person.keypoints, dtype=float)
        if kp.ndim != 2 or kp.shape[0] <= max(WRIST_KEYPOINTS):
            continue
        wrists = kp[list(WRIST_KEYPOINTS), :2]
        wrists = wrists[np.all(np.isfinite(wrists), axis=1)]
        if len(wrists) and float(np.min(np.hypot(*(wrists - far).T))) <= max_dist:
            return True
        if occluded_within is not None and not len(wrists):
            root = np.asarray(person.root, dtype=float)[:2]
            if np.all(np.isfinite(root)) and float(np.hypot(*(root - far))) <= occluded_within:
                return True
    return False
