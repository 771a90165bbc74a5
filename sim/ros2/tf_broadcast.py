"""The simulated robot's frames on TF, as a TIAGo++'s base controller, AMCL and
``robot_state_publisher`` serve them.

Published by :class:`SimTransforms` on the bridge's robot node (all outbound; names from
:class:`~anticipate.robot.ros2.config.TopicNames` and :class:`~anticipate.robot.ros2.config.FrameNames`):

- ``tf`` (``tf2_msgs/TFMessage``, reliable, volatile), one message per state publication, at the
  state's stamp: ``odom -> base_link`` (the drifting odometry, as the base controller publishes
  it), ``map -> odom`` (the lab's localisation estimate composed with the inverse odometry, as
  AMCL publishes it) and every moving joint's link from the reported joint states and the model's
  URDF (:class:`~anticipate.robot.ros2.robot_state_publisher.RobotStatePublisher`);
- ``tf_static`` (``tf2_msgs/TFMessage``, transient local), once: the URDF's fixed joints (the
  laser, the head camera's optical frame :data:`~anticipate.sim.robot_head.CAMERA_FRAME`, the
  grasping frames);
- ``robot_description`` (``std_msgs/String``, latched), once: the model's URDF.

The URDF's planar base joints are never reported (see :mod:`~anticipate.sim.ros2.joint_report`), so
their frames stay out of TF and ``base_link``'s parent there is ``odom``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from rclpy.node import Node

from anticipate.geometry import se2_between, se2_compose, se2_from_matrix_3d, se2_inverse, se2_matrix_3d
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.robot_state_publisher import RobotStatePublisher
from anticipate.robot.ros2.tf_buffer import TfBuffer, TfError
from anticipate.robot.ros2.urdf_tree import UrdfError, UrdfTree
from anticipate.sim.robot_head import CAMERA_FRAME

__all__ = ["SimTransforms"]

class SimTransforms:
    """TF and the robot description of the simulated robot.

    Args:
        node: The bridge's robot node.
        ros: Topic and frame names.
        urdf: The simulated model's URDF file.
        stamp: Stamp of the static transforms, s.

    Attributes:
        urdf: The model's URDF.
        publisher: Its robot state publisher.
        camera_frame: The head camera's optical frame (the ``frame_id`` of its images).

    Raises:
        UrdfError: The URDF is unreadable or has no link :data:`~anticipate.sim.robot_head.CAMERA_FRAME`.
    """

    def __init__(self, node: Node, ros: Ros2Config, urdf: str | Path, stamp: float) -> None:
        self.ros = ros
        self.urdf = UrdfTree.from_file(urdf)
        self.camera_frame = CAMERA_FRAME
        if self.camera_frame not in self.urdf.links:
            raise UrdfError(f"{urdf}: no link {self.camera_frame!r} (the head camera's optical frame)")
        self.publisher = RobotStatePublisher(node, self.urdf, ros, stamp=stamp)
        self._odometry = TfBuffer(ros.behaviour.tf_cache_time)

    def publish(self, odom_pose: Sequence[float] | np.ndarray, map_pose: Sequence[float] | np.ndarray,
                joint_positions: Mapping[str, float], stamp: float) -> None:
        """Publishes ``odom -> base_link`` (``odom_pose``), ``map -> odom`` (so that ``base_link``
        is at ``map_pose`` in ``map``) and the joints' frames, at ``stamp``, in one message."""
        f = self.ros.frames
        odom = np.asarray(odom_pose, dtype=float)
        odom_base = se2_matrix_3d(odom)
        map_odom = se2_matrix_3d(se2_compose(np.asarray(map_pose, dtype=float), se2_inverse(odom)))
        self._odometry.set_transform(f.odom, f.base, stamp, odom_base)
        self.publisher.broadcaster.send([(f.map, f.odom, stamp, map_odom), (f.odom, f.base, stamp, odom_base),
                                         *self.publisher.transforms(joint_positions, stamp)])

    def odometry_since(self, stamp: float) -> np.ndarray | None:
        """The base's motion ``(x, y, theta)`` from ``stamp`` to the newest published odometry, in
        the base frame at ``stamp`` (None: ``stamp`` is outside the odometry kept)."""
        f = self.ros.frames
        try:
            then = self._odometry.lookup(f.odom, f.base, stamp)
            now = self._odometry.lookup(f.odom, f.base)
        except TfError:
            return None
        return np.asarray(se2_between(se2_from_matrix_3d(then), se2_from_matrix_3d(now)),
                          dtype=float)
