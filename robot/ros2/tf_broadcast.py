"""Publishing transforms as tf2_ros' ``TransformBroadcaster`` and ``StaticTransformBroadcaster`` do
(tf2_ros is not on PyPI).

Published, all outbound (names from :class:`~anticipate.robot.ros2.config.TopicNames`):

- ``tf`` (``tf2_msgs/TFMessage``, :func:`~anticipate.robot.ros2.qos.tf`: reliable, volatile, keep
  last 100): :meth:`TfBroadcaster.send`, one message per call;
- ``tf_static`` (``tf2_msgs/TFMessage``, :func:`~anticipate.robot.ros2.qos.tf_static`: reliable,
  transient local, keep last 1): :meth:`TfBroadcaster.send_static`; every call publishes all the
  static transforms sent so far in one message (the newest per child frame), so that the one
  message a late joiner gets holds them all.

A transform is ``(parent, child, stamp, matrix)``: the ``(4, 4)`` pose of ``child`` in ``parent``
at ``stamp`` (s), as :func:`~anticipate.robot.ros2.tf_messages.make_tf_message` takes it.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.tf_messages import make_tf_message
from anticipate.se3 import Matrix

__all__ = ["Transform", "TfBroadcaster"]

Transform = tuple[str, str, float, Matrix]
"""``(parent, child, stamp, (4, 4) pose of child in parent)``."""


class TfBroadcaster:
    """The ``tf`` and ``tf_static`` publishers of one node.

    Args:
        node: The node to publish from.
        ros: Topic names (``topics.tf``, ``topics.tf_static``).

    Attributes:
        sent: Messages published on ``tf``.
    """

    def __init__(self, node: Node, ros: Ros2Config | None = None) -> None:
        ros = ros or Ros2Config()
        self._tf = node.create_publisher(TFMessage, ros.topics.tf, qos.tf())
        self._static_pub = node.create_publisher(TFMessage, ros.topics.tf_static, qos.tf_static())
        self._static: dict[str, Transform] = {}
        self.sent = 0

    def send(self, transforms: Iterable[Transform]) -> None:
        """Publishes the transforms on ``tf`` in one message (nothing for none)."""
        msg = make_tf_message(transforms)
        if msg.transforms:
            self._tf.publish(msg)
            self.sent += 1

    def send_static(self, transforms: Iterable[Transform]) -> None:
        """Adds the transforms to the static set (replacing those of the same child frame) and
        publishes the whole set on ``tf_static``."""
        for transform in transforms:
            self._static[transform[1]] = transform
        self._static_pub.publish(make_tf_message(self._static.values()))

    def static_transforms(self) -> list[Transform]:
        """The static set, in the order the child frames were first sent."""
        return list(self._static.values())
