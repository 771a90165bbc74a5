"""The sensor network's robot estimate fed to AMCL, only when AMCL has lost the robot.

AMCL localises with the laser and the map; the sensor network sees the robot from outside, with
more noise (its heading above all) but no drift. Re-seeding AMCL with every estimate (as
publishing the estimate on ``/initialpose`` would, five times a second) throws AMCL's own
estimate away each time; :class:`InitialPoseRelay` re-seeds it only when the two disagree beyond
``relay.distance`` or ``relay.yaw`` for ``relay.consecutive`` estimates in a row (AMCL has lost
the robot: a single outlier of the estimate, e.g. a heading flipped by a symmetric view, is not
enough), at most once per ``relay.min_interval`` of the estimates' stamps (the robot clock); the
newest estimate of the run is sent.

The two are compared at the same instant: AMCL's newest pose, stamped :math:`t_a`, is carried to
the estimate's stamp :math:`t_s` by the odometry travelled between them,
:math:`p_a \\oplus (o(t_a)^{-1} \\oplus o(t_s))`, with :math:`o(t)` the odometry's
``odom -> base_link`` pose at :math:`t` (interpolated between the odometry messages, kept
``behaviour.tf_cache_time``). An estimate newer than the odometry waits for the next odometry
message; one older than the odometry kept (or before any AMCL pose) is not judged. The re-seed is
the estimate as received, stamp included: AMCL integrates the odometry since that stamp itself.

On a real robot the sensor network's process runs the relay
(:class:`~anticipate.robot.ros2.sensor_network_node.SensorNetworkNode` makes one with
``relay.enabled``): it runs whenever the estimate is published, mission or not, and one relay per
robot re-seeds AMCL at most once per interval however many backends run.

Subscribed (inbound): ``topics.robot_estimate`` (``geometry_msgs/PoseWithCovarianceStamped`` in
``map``, reliable), ``topics.map_pose`` (same type, latched when ``qos.map_pose_transient_local``),
``topics.odom`` (``nav_msgs/Odometry``, ``odom`` -> ``base_link``, ``qos.sensor_reliability``: the
odometry the base controller also publishes on TF, without the rest of ``/tf``). Published
(outbound): ``topics.initial_pose`` (``geometry_msgs/PoseWithCovarianceStamped`` in ``map``,
reliable, volatile: AMCL's subscription).
Malformed messages are skipped and counted in :attr:`InitialPoseRelay.dropped`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from anticipate.geometry import angle_diff, se2_between, se2_compose, se2_from_matrix_3d, se2_matrix_3d
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    parse_odometry,
    parse_pose_with_covariance,
    stamp_to_sec,
)
from anticipate.robot.ros2.tf_buffer import TfBuffer, TfError

__all__ = ["Judgement", "InitialPoseRelay"]

@dataclass(frozen=True)
class Judgement:
    """One estimate compared with AMCL at its stamp.

    Attributes:
        stamp: The estimate's stamp, s.
        distance: How far apart the two positions are, m.
        yaw: How far apart the two headings are, rad (absolute).
        streak: How many estimates in a row (this one included) disagreed (0: it agreed).
        sent: Whether the estimate was sent to AMCL.
        held: Enough disagreed in a row, but the last re-seed is less than
            ``relay.min_interval`` old.
    """

    stamp: float
    distance: float
    yaw: float
    streak: int
    sent: bool
    held: bool = False


class InitialPoseRelay:
    """Re-seeds AMCL with the sensor network's estimate when the two disagree (module docstring).

    Args:
        node: The node it lives on (subscriptions and the publisher are made here).
        ros: Topics, frames, ``relay`` thresholds.

    Attributes:
        odometry: The odometry received, as the ``odom -> base_link`` edge of a TF buffer.
        fix: AMCL's newest pose and its stamp, ``((x, y, theta), s)`` (None: none yet).
        judged: Every judgement made, oldest first (the last 100).
        sent: Re-seeds published.
        unjudged: Estimates dropped unjudged (before any AMCL pose, or older than TF holds).
        dropped: Malformed messages skipped, by topic.
    """

    def __init__(self, node: Node, ros: Ros2Config) -> None:
        self.node = node
        self.ros = ros
        self.cfg = ros.relay
        self.judged: list[Judgement] = []
        self.sent = 0
        self.unjudged = 0
        self.dropped: dict[str, int] = {}
        self.fix: tuple[np.ndarray, float] | None = None
        self._unresolved: tuple[np.ndarray, float] | None = None  # a fix newer than the odometry
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None  # (fix, odometry at its stamp)
        self._pending: PoseWithCovarianceStamped | None = None
        self._last_sent = -math.inf
        self._streak = 0
        t = ros.topics
        self.odometry = TfBuffer(ros.behaviour.tf_cache_time)
        node.create_subscription(Odometry, t.odom, self._guard(t.odom, self._on_odom),
                                 qos.sensor(ros.qos.depth, ros.qos.sensor_reliability))
        self._pub = node.create_publisher(PoseWithCovarianceStamped, t.initial_pose,
                                          qos.reliable(ros.qos.depth))
        node.create_subscription(PoseWithCovarianceStamped, t.map_pose, self._guard(t.map_pose, self._on_fix),
                                 qos.latched(ros.qos.map_pose_transient_local))
        node.create_subscription(PoseWithCovarianceStamped, t.robot_estimate,
                                 self._guard(t.robot_estimate, self._on_estimate),
                                 qos.reliable(ros.qos.depth))

    def _guard(self, topic: str, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                handler(msg)
            except MalformedMessage as exc:
                self.dropped[topic] = self.dropped.get(topic, 0) + 1
                self.node.get_logger().warning(f"relay: dropped a message on {topic}: {exc}",
                                               throttle_duration_sec=2.0)
        return callback

    @property
    def waiting(self) -> float | None:
        """The stamp of the estimate waiting for the odometry to reach it (None: none waits)."""
        msg = self._pending
        return None if msg is None else stamp_to_sec(msg.header.stamp)

    # ---- callbacks ----------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        f = self.ros.frames
        pose, _, stamp = parse_odometry(msg, f.odom, f.base)
        self.odometry.set_transform(f.odom, f.base, stamp, se2_matrix_3d(pose))
        self._resolve_fix()
        self._judge()  # an estimate newer than the odometry was

    def _on_fix(self, msg: PoseWithCovarianceStamped) -> None:
        pose, _, stamp = parse_pose_with_covariance(msg, self.ros.frames.map)
        self.fix = self._unresolved = (pose, stamp)
        self._resolve_fix()
        self._judge()

    def _resolve_fix(self) -> None:
        """The newest fix becomes the anchor once the odometry at its stamp is known (until then
        the previous anchor serves: a fix may arrive before the odometry of its instant)."""
        if self._unresolved is None:
            return
        pose, stamp = self._unresolved
        odom = self._odom(stamp)
        if odom is None:
            return
        self._unresolved = None
        if odom is not False:
            self._anchor = (pose, np.asarray(odom))

    def _on_estimate(self, msg: PoseWithCovarianceStamped) -> None:
        parse_pose_with_covariance(msg, self.ros.frames.map)  # validates
        self._pending = msg
        self._judge()

    # ---- judging ------------------------------------------------------------------------
    def _odom(self, stamp: float) -> np.ndarray | None | bool:
        """``odom -> base_link`` at ``stamp`` as ``(x, y, theta)``; None while the odometry has not
        reached ``stamp`` yet, False when it never will (older than the odometry kept)."""
        tf, f = self.odometry, self.ros.frames
        try:
            return np.asarray(se2_from_matrix_3d(tf.lookup(f.odom, f.base, stamp)), dtype=float)
        except TfError:
            try:
                latest = tf.latest_common_time(f.odom, f.base)
            except TfError:
                return None  # no odometry yet
            return None if latest is not None and stamp > latest else False

    def _judge(self) -> None:
        msg = self._pending
        if msg is None:
            return
        if self._anchor is None:
            if self._unresolved is None:  # no AMCL pose, or none the odometry can carry
                self._pending = None
                self.unjudged += 1
            return
        pose_a, odom_a = self._anchor
        estimate, _, t_s = parse_pose_with_covariance(msg, self.ros.frames.map)
        odom_s = self._odom(t_s)
        if odom_s is None:
            return
        self._pending = None
        if odom_s is False:
            self.unjudged += 1
            return
        amcl = se2_compose(pose_a, se2_between(odom_a, np.asarray(odom_s)))
        distance = float(np.hypot(*(estimate[:2] - amcl[:2])))
        yaw = abs(float(angle_diff(estimate[2], amcl[2])))
        self._streak = self._streak + 1 if distance > self.cfg.distance or yaw > self.cfg.yaw else 0
        streak, lost = self._streak, self._streak >= self.cfg.consecutive
        send = lost and t_s - self._last_sent >= self.cfg.min_interval
        if send:
            self._pub.publish(msg)
            self._last_sent = t_s
            self._streak = 0
            self.sent += 1
        self.judged.append(Judgement(t_s, distance, yaw, streak, send, held=lost and not send))
        del self.judged[:-100]
