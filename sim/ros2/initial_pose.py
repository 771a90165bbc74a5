"""AMCL's re-seed input in the simulated lab: ``/initialpose`` sets the lab's localisation.

Subscribed by :class:`InitialPoseInput` on the bridge's robot node (inbound):
``topics.initial_pose`` (``geometry_msgs/PoseWithCovarianceStamped`` in ``map``, reliable). As
AMCL does, the pose is taken as the robot's at the message's stamp and carried to now by the
odometry travelled since (when the stamp is older than the odometry kept, as it is); the lab's
localisation is then set to it (``correct``: the lab's map -> odom correction). Its own
correction by the sensor network (:class:`~anticipate.perception.localization_corrector.LocalizationCorrector`)
goes on from there. A message in another frame or with a NaN is ignored and counted in
:attr:`InitialPoseInput.rejected`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.node import Node

from anticipate.geometry import se2_compose
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import MalformedMessage, parse_pose_with_covariance

__all__ = ["InitialPoseInput"]


class InitialPoseInput:
    """Re-seeds the simulated localisation from ``topics.initial_pose``.

    Args:
        node: The bridge's robot node.
        ros: Topic and frame names.
        odometry_since: ``stamp -> (x, y, theta)`` motion since ``stamp`` in the base frame then,
            or None (:meth:`~anticipate.sim.ros2.tf_broadcast.SimTransforms.odometry_since`).
        correct: Sets the localisation's ``map`` pose ``(x, y, theta)`` of the robot now.

    Attributes:
        reseeds: The ``(stamp, pose now)`` of every re-seed applied.
        rejected: Messages ignored.
    """

    def __init__(self, node: Node, ros: Ros2Config, odometry_since: Callable[[float], np.ndarray | None],
                 correct: Callable[[np.ndarray], None]) -> None:
        self.ros = ros
        self._since = odometry_since
        self._correct = correct
        self._log = node.get_logger()
        self.reseeds: list[tuple[float, np.ndarray]] = []
        self.rejected = 0
        node.create_subscription(PoseWithCovarianceStamped, ros.topics.initial_pose, self._on_pose,
                                 qos.reliable(ros.qos.depth))

    def _on_pose(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            pose, _, stamp = parse_pose_with_covariance(msg, self.ros.frames.map)
        except MalformedMessage as exc:
            self.rejected += 1
            self._log.warning(f"ignored an initial pose: {exc}", throttle_duration_sec=2.0)
            return
        moved = self._since(stamp)
        now = pose if moved is None else np.asarray(se2_compose(pose, moved), dtype=float)
        self._correct(now)
        self.reseeds.append((stamp, now))
        self._log.info(f"localisation re-seeded at ({now[0]:.2f}, {now[1]:.2f}, {now[2]:.2f})")
