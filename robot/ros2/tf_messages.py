r"""``tf2_msgs/TFMessage`` to and from the frames of a :class:`~anticipate.robot.ros2.tf_buffer.TfBuffer`.

Each ``geometry_msgs/TransformStamped`` of a message is the pose of ``child_frame_id`` in
``header.frame_id`` at ``header.stamp``. Reading follows tf2's rules: a leading slash of a frame
name is dropped, a transform with a NaN or a quaternion far from unit length
(:math:`|\lVert q \rVert^2 - 1| > 0.01`) is refused, the others of the message still apply; a
translation beyond :data:`MAX_TRANSLATION` is refused too (composed, it would overflow).
No node, no DDS.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from geometry_msgs.msg import Transform, TransformStamped
from tf2_msgs.msg import TFMessage

from anticipate.robot.ros2.messages import MalformedMessage, require_finite, sec_to_stamp, stamp_to_sec
from anticipate.robot.ros2.tf_buffer import TfBuffer, TfError
from anticipate.se3 import Matrix, matrix_pose, pose_matrix

__all__ = [
    "MAX_TRANSLATION",
    "transform_to_matrix",
    "apply_tf_message",
    "make_transform_stamped",
    "make_tf_message",
]

_QUATERNION_NORM2_TOLERANCE = 0.01
"""How far the squared norm of a message's quaternion may be from 1 (tf2's bound)."""

MAX_TRANSLATION = 1e9
"""Largest translation component a transform may have, m: beyond any robot's frames (an
earth-centred frame is 6.4e6 m away), and a chain of such transforms composes without overflow."""


def transform_to_matrix(transform: Transform, what: str = "transform") -> Matrix:
    """``(4, 4)`` matrix of a ``geometry_msgs/Transform``.

    Raises:
        MalformedMessage: A NaN or infinity, a translation beyond :data:`MAX_TRANSLATION`, or a
            quaternion far from unit length.
    """
    t, r = transform.translation, transform.rotation
    pos = require_finite([t.x, t.y, t.z], f"{what}.translation")
    if max(abs(v) for v in pos) > MAX_TRANSLATION:
        raise MalformedMessage(f"{what}.translation: beyond {MAX_TRANSLATION:g} m")
    quat = require_finite([r.x, r.y, r.z, r.w], f"{what}.rotation")
    norm = math.hypot(*quat)  # no overflow for components beyond 1e154
    if abs(norm * norm - 1.0) > _QUATERNION_NORM2_TOLERANCE:
        raise MalformedMessage(f"{what}.rotation: quaternion norm {norm:.3f} is not 1")
    return pose_matrix(pos, quat)


def apply_tf_message(buffer: TfBuffer, msg: TFMessage, static: bool = False) -> list[str]:
    """Sets every transform of ``msg`` in ``buffer`` (``static`` for ``/tf_static``).

    A transform that is malformed or that the buffer refuses (a cycle, a second parent) is
    skipped; the others still apply.

    Returns:
        One line per skipped transform, saying which and why (empty when all applied).
    """
    problems: list[str] = []
    for i, ts in enumerate(msg.transforms):
        parent = ts.header.frame_id.lstrip("/")
        child = ts.child_frame_id.lstrip("/")
        what = f"transforms[{i}] ({parent!r} -> {child!r})"
        try:
            if not parent or not child:
                raise MalformedMessage(f"{what}: empty frame id")
            matrix = transform_to_matrix(ts.transform, what)
            buffer.set_transform(parent, child, stamp_to_sec(ts.header.stamp), matrix, static=static)
        except (MalformedMessage, TfError) as err:
            problems.append(str(err))
    return problems


def make_transform_stamped(parent: str, child: str, stamp: float, matrix: Matrix) -> TransformStamped:
    """The ``TransformStamped`` of the pose ``matrix`` (``(4, 4)``) of ``child`` in ``parent`` at
    ``stamp`` (s)."""
    pos, quat = matrix_pose(matrix)
    # filled in place: the message's own sub-messages, not a second set built and swapped in
    # (a robot state publisher sends a few dozen of these per joint state)
    ts = TransformStamped(child_frame_id=child)
    ts.header.frame_id = parent
    ts.header.stamp = sec_to_stamp(stamp)
    t, r = ts.transform.translation, ts.transform.rotation
    t.x, t.y, t.z = (float(v) for v in pos)
    r.x, r.y, r.z, r.w = (float(v) for v in quat)
    return ts


def make_tf_message(transforms: Iterable[tuple[str, str, float, Matrix]]) -> TFMessage:
    """A ``TFMessage`` of ``(parent, child, stamp, matrix)`` tuples (:func:`make_transform_stamped`)."""
    return TFMessage(transforms=[make_transform_stamped(*t) for t in transforms])
