"""The backend's side of the simulated head camera: segmentation from the renderer, and no frame
taken before the robot's last motion.

Subscribed on the backend's node (``anticipate run`` attaches a :class:`SimCameraFeed` when
something publishes :data:`SEGMENTATION_TOPIC`, i.e. when the robot is the simulator's bridge):

- :data:`SEGMENTATION_TOPIC` (``sensor_msgs/Image``, ``32SC1``, reliable): the renderer's instance
  ids, same stamp as the colour image;
- :data:`SEGMENTATION_LABELS_TOPIC` (``std_msgs/String``, JSON ``{"stamp": s, "labels": {id:
  [class, object id]}}``, reliable);
- ``topics.odom`` (``nav_msgs/Odometry``) and ``topics.joint_states`` (``sensor_msgs/JointState``),
  best effort: when the base or the head last moved.

Malformed messages are skipped here: the backend's own subscriptions count and report them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String

from anticipate.robot.interface import RGBDFrame
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.backend import Ros2Robot
from anticipate.robot.ros2.messages import MalformedMessage, parse_joint_state, parse_odometry, stamp_to_sec
from anticipate.robot.ros2.sensor_messages import image_to_numpy

__all__ = ["SEGMENTATION_TOPIC", "SEGMENTATION_LABELS_TOPIC", "SimCameraFeed"]

SEGMENTATION_TOPIC = "/head_front_camera/segmentation/image_raw"
"""The head camera's instance ids (``32SC1``, same stamp as the colour image): the simulator's
stand-in for an onboard instance detector."""
SEGMENTATION_LABELS_TOPIC = "/head_front_camera/segmentation/labels"
"""JSON ``{"stamp": s, "labels": {id: [class, object id]}}`` of the segmentation ids."""


class SimCameraFeed:
    """The backend's side of the simulated head camera (used by ``anticipate run`` when the bridge
    is the robot).

    Becomes the :attr:`~anticipate.robot.ros2.backend.Ros2Robot.frame_filter` of the backend, so
    that

    - a frame gets the bridge's segmentation and labels of the same stamp
      (:data:`SEGMENTATION_TOPIC`): in simulation the renderer's segmentation plays the onboard
      instance detector, as in process;
    - a frame taken before the robot's last motion (base or head moving, from odometry and joint
      states) is withheld (``None``): the camera's pose in ``base_link`` is TF's at the image's
      stamp, but the tree places what it sees with the *current* base pose, so a frame from
      before a base motion would put the object in the wrong place, and one from before the head
      stopped is not the view the tree turned the head for.

    Args:
        robot: The backend.
        motion_threshold: Speeds below this (m/s, rad/s) count as standing still.
    """

    def __init__(self, robot: Ros2Robot, motion_threshold: float = 0.01) -> None:
        self.robot = robot
        self.motion_threshold = motion_threshold
        self.last_motion = -math.inf
        """Stamp of the newest odometry or joint states that showed the base or the head moving."""
        self.withheld = 0
        """Frames withheld as older than :attr:`last_motion`."""
        self._segmentation: dict[float, np.ndarray] = {}
        self._labels: dict[float, dict[int, tuple[str, str]]] = {}
        ros = robot.ros
        node = robot.node
        reliable = qos.reliable(ros.qos.depth)
        sensor = qos.sensor(ros.qos.depth)
        node.create_subscription(Image, SEGMENTATION_TOPIC, self._safe(self._on_segmentation), reliable)
        node.create_subscription(String, SEGMENTATION_LABELS_TOPIC, self._safe(self._on_labels),
                                 reliable)
        node.create_subscription(Odometry, ros.topics.odom, self._safe(self._on_odom), sensor)
        node.create_subscription(JointState, ros.topics.joint_states, self._safe(self._on_joints),
                                 sensor)
        robot.frame_filter = self.filter

    @staticmethod
    def _safe(fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                fn(msg)
            except (MalformedMessage, ValueError, KeyError, TypeError):
                pass  # the backend's own subscriptions count and report malformed messages
        return callback

    @staticmethod
    def _keep(store: dict[float, Any], stamp: float, value: Any) -> None:
        store[round(stamp, 6)] = value
        while len(store) > 4:
            store.pop(next(iter(store)))

    def _on_segmentation(self, msg: Image) -> None:
        self._keep(self._segmentation, stamp_to_sec(msg.header.stamp),
                   np.asarray(image_to_numpy(msg), dtype=np.int32))

    def _on_labels(self, msg: String) -> None:
        data = json.loads(msg.data)
        labels = {int(k): (str(v[0]), str(v[1])) for k, v in data["labels"].items()}
        self._keep(self._labels, float(data["stamp"]), labels)

    def _on_odom(self, msg: Odometry) -> None:
        _, vel, stamp = parse_odometry(msg)
        if np.any(np.abs(vel) > self.motion_threshold):
            self.last_motion = max(self.last_motion, stamp)

    def _on_joints(self, msg: JointState) -> None:
        _, velocities, stamp = parse_joint_state(msg)
        if any(abs(velocities.get(n, 0.0)) > self.motion_threshold for n in self.robot.ros.joints.head):
            self.last_motion = max(self.last_motion, stamp)

    def filter(self, frame: RGBDFrame) -> RGBDFrame | None:
        """``frame`` with the segmentation of its stamp, or None when taken before the last
        motion."""
        if frame.stamp <= self.last_motion:
            self.withheld += 1
            return None
        key = round(frame.stamp, 6)
        seg = self._segmentation.get(key)
        if seg is not None and seg.shape == frame.depth.shape:
            frame = dataclasses.replace(frame, segmentation=seg,
                                        instance_labels=dict(self._labels.get(key, {})))
        return frame
