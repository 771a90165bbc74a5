"""A URDF and joint positions as TF: what ROS's ``robot_state_publisher`` serves on a robot.

:class:`RobotStatePublisher` publishes, all outbound (names from
:class:`~anticipate.robot.ros2.config.TopicNames`):

- ``robot_description`` (``std_msgs/String``, latched: reliable, transient local): the URDF text,
  once;
- ``tf_static`` (``tf2_msgs/TFMessage``, transient local): every fixed joint's transform, once
  (e.g. the laser's and the camera's optical frames);
- ``tf`` (``tf2_msgs/TFMessage``): every moving joint's transform at each :meth:`publish`, from
  the joint positions given, stamped with their stamp. Joints without a position are left out
  (a real robot's base is not a joint: ``odom -> base_link`` is the base controller's).

In :meth:`~RobotStatePublisher.subscribe` mode it also reads ``joint_states``
(``sensor_msgs/JointState``, inbound, ``qos.sensor_reliability``) and publishes on every message, as the ROS node
does; a simulator calls :meth:`~RobotStatePublisher.publish` itself. Frame names are the URDF's
link names. The transforms are :class:`~anticipate.robot.ros2.urdf_tree.UrdfTree`'s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import MalformedMessage, parse_joint_state
from anticipate.robot.ros2.tf_broadcast import TfBroadcaster, Transform
from anticipate.robot.ros2.urdf_tree import UrdfTree

__all__ = ["RobotStatePublisher"]


class RobotStatePublisher:
    """Serves a URDF's frames on TF.

    Args:
        node: The node to publish from.
        urdf: The robot's URDF.
        ros: Topic names.
        broadcaster: The node's TF publishers (None: made here).
        stamp: Stamp of the static transforms, s (None: the node clock now).

    Attributes:
        broadcaster: The TF publishers (others may send their transforms through it too).
        urdf: The URDF served.
    """

    def __init__(self, node: Node, urdf: UrdfTree, ros: Ros2Config | None = None, *,
                 broadcaster: TfBroadcaster | None = None, stamp: float | None = None) -> None:
        self.node = node
        self.urdf = urdf
        self.ros = ros or Ros2Config()
        self.broadcaster = broadcaster or TfBroadcaster(node, self.ros)
        self._description = node.create_publisher(String, self.ros.topics.robot_description,
                                                  qos.latched())
        self._description.publish(String(data=urdf.xml))
        t = node.get_clock().now().nanoseconds * 1e-9 if stamp is None else float(stamp)
        self.broadcaster.send_static((parent, child, t, m) for parent, child, m in urdf.static_transforms())

    def transforms(self, positions: Mapping[str, float], stamp: float) -> list[Transform]:
        """The moving joints' transforms at ``positions`` (rad or m), stamped ``stamp``."""
        return [(parent, child, stamp, m) for parent, child, m in self.urdf.joint_transforms(positions)]

    def publish(self, positions: Mapping[str, float], stamp: float) -> None:
        """Publishes :meth:`transforms` on ``tf`` in one message."""
        self.broadcaster.send(self.transforms(positions, stamp))

    def subscribe(self) -> None:
        """Publishes on every ``joint_states`` message from now on (malformed ones are skipped
        with a throttled warning)."""
        def on_joint_states(msg: JointState) -> None:
            try:
                positions, _, stamp = parse_joint_state(msg)
            except MalformedMessage as exc:
                self.node.get_logger().warning(f"joint states skipped: {exc}", throttle_duration_sec=2.0)
                return
            if not (math.isfinite(stamp) and stamp > 0.0):
                stamp = self.node.get_clock().now().nanoseconds * 1e-9
            self.publish(positions, stamp)
        self.node.create_subscription(JointState, self.ros.topics.joint_states, on_joint_states,
                                      qos.sensor(self.ros.qos.depth, self.ros.qos.sensor_reliability))
