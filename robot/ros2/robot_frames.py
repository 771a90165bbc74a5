"""The robot's coordinate frames as a node learns them: TF, and the URDF where TF lacks them.

:class:`RobotFrames` keeps a :class:`~anticipate.robot.ros2.tf_buffer.TfBuffer` fed by ``/tf``
and ``/tf_static`` and the :class:`~anticipate.robot.ros2.urdf_tree.UrdfTree` of the robot
description. Subscribed, all inbound (names from
:class:`~anticipate.robot.ros2.config.TopicNames`, profiles of :mod:`~anticipate.robot.ros2.qos`):

- ``tf`` (``tf2_msgs/TFMessage``, :func:`~anticipate.robot.ros2.qos.tf`): dynamic transforms;
- ``tf_static`` (``tf2_msgs/TFMessage``, :func:`~anticipate.robot.ros2.qos.tf_static`, transient
  local): static transforms (a late joiner gets them);
- ``robot_description`` (``std_msgs/String``, latched), when ``description=True``: the URDF.

:meth:`RobotFrames.pose` gives a frame's pose in another at a stamp: from TF at that stamp;
where TF cannot (a frame it does not know, two trees not joined, or a stamp outside what it
holds) from the URDF's forward kinematics at the joint positions given (the newest joint states).
A TF message with a malformed or conflicting transform still applies its other transforms; the
callback then raises :class:`~anticipate.robot.ros2.messages.MalformedMessage` naming the refused
ones, which the host's ``wrap`` counts and warns about. A robot description that is not a
readable URDF is refused the same way (the previous one is kept).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rclpy.node import Node
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import MalformedMessage
from anticipate.robot.ros2.tf_buffer import TfBuffer, TfError
from anticipate.robot.ros2.tf_messages import apply_tf_message
from anticipate.robot.ros2.urdf_tree import UrdfError, UrdfTree
from anticipate.se3 import Matrix

__all__ = ["FrameUnavailable", "RobotFrames"]

Wrap = Callable[[str, Callable[[Any], None]], Callable[[Any], None]]
"""``(topic, handler) -> callback``: the host's guard around a subscription's handler."""


class FrameUnavailable(LookupError):
    """Neither TF nor the URDF gives the pose; the text says what each lacked."""


def _unguarded(topic: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
    def callback(msg: Any) -> None:
        try:
            handler(msg)
        except MalformedMessage:
            pass  # a bad transform must never stop the executor; the rest of it applied
    return callback


class RobotFrames:
    """TF and the URDF of one robot, as seen by one node.

    Args:
        node: The node the subscriptions are made on (by :meth:`subscribe`).
        ros: Topic names, ``behaviour.tf_cache_time``.
        urdf: A URDF to start with (None: the one ``robot_description`` brings, if any).

    Attributes:
        tf: The transforms received.
        urdf: The robot description (None before one arrived).
        sources: How many poses :meth:`pose` took from ``"tf"`` and from ``"urdf"``.
    """

    def __init__(self, node: Node, ros: Ros2Config, urdf: UrdfTree | None = None) -> None:
        self.node = node
        self.ros = ros
        self.tf = TfBuffer(ros.behaviour.tf_cache_time)
        self.urdf = urdf
        self.sources = {"tf": 0, "urdf": 0}

    def subscribe(self, wrap: Wrap | None = None, description: bool = True) -> None:
        """Subscribes ``tf``, ``tf_static`` and (with ``description``) ``robot_description``,
        each handler wrapped by ``wrap`` (default: malformed messages are skipped silently)."""
        wrap = wrap or _unguarded
        t = self.ros.topics
        self.node.create_subscription(TFMessage, t.tf, wrap(t.tf, self.on_tf), qos.tf())
        self.node.create_subscription(TFMessage, t.tf_static, wrap(t.tf_static, self.on_tf_static),
                                      qos.tf_static(subscribe=True))
        if description:
            self.node.create_subscription(String, t.robot_description,
                                          wrap(t.robot_description, self.on_description),
                                          qos.latched())

    # ---- callbacks ----------------------------------------------------------------------
    def on_tf(self, msg: TFMessage) -> None:
        """Adds a ``/tf`` message's transforms (raises ``MalformedMessage`` naming refused ones)."""
        self._apply(msg, static=False)

    def on_tf_static(self, msg: TFMessage) -> None:
        """Adds a ``/tf_static`` message's transforms (as :meth:`on_tf`)."""
        self._apply(msg, static=True)

    def _apply(self, msg: TFMessage, static: bool) -> None:
        problems = apply_tf_message(self.tf, msg, static=static)
        if problems:
            more = f" (and {len(problems) - 2} more)" if len(problems) > 2 else ""
            raise MalformedMessage(f"{len(problems)} of {len(msg.transforms)} transforms refused: "
                                   + "; ".join(problems[:2]) + more)

    def on_description(self, msg: String) -> None:
        """Takes the URDF of a ``robot_description`` message."""
        try:
            self.urdf = UrdfTree.from_xml(msg.data)
        except UrdfError as exc:
            raise MalformedMessage(f"robot description: {exc}") from None

    # ---- lookups ------------------------------------------------------------------------
    def pose(self, target: str, source: str, stamp: float | None,
             joint_positions: Mapping[str, float]) -> tuple[Matrix, str]:
        """``(4, 4)`` pose of ``source`` in ``target`` at ``stamp`` (s; None: the latest TF has),
        and where it came from (``"tf"`` or ``"urdf"``).

        Args:
            target: The frame to express it in (e.g. ``base_link``).
            source: The frame whose pose is wanted (e.g. an image's ``frame_id``).
            stamp: When.
            joint_positions: The joint positions for the URDF's forward kinematics.

        Raises:
            FrameUnavailable: TF cannot give it and the URDF (or its absence) cannot either.
        """
        try:
            pose = self.tf.lookup(target, source, stamp)
        except TfError as exc:
            from_tf = str(exc)
        else:
            self.sources["tf"] += 1
            return pose, "tf"
        urdf = self.urdf
        if urdf is None:
            raise FrameUnavailable(f"TF: {from_tf}; no URDF (nothing on {self.ros.topics.robot_description})")
        try:
            pose = urdf.pose(target, source, joint_positions)
        except UrdfError as exc:
            raise FrameUnavailable(f"TF: {from_tf}; URDF: {exc}") from None
        self.sources["urdf"] += 1
        return pose, "urdf"

    def frames(self) -> list[str]:
        """Every frame TF has named (e.g. for a preflight check)."""
        return self.tf.frames()
