"""The sensor network's robot estimate to AMCL over DDS (loopback, domain 78): the relay re-seeds
``/initialpose`` only when the estimate and AMCL's pose of the same instant disagree, at most once
per ``relay.min_interval``."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from _ros_env import loopback_domain, spin_until
from anticipate.robot.ros2 import messages as m
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.initial_pose_relay import InitialPoseRelay
from anticipate.robot.ros2.node_base import HostedNode

pytestmark = pytest.mark.ros2

DOMAIN_ID = 78
ROS = Ros2Config()
T, F = ROS.topics, ROS.frames


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


def test_the_relay_reseeds_amcl_only_on_disagreement_of_one_instant_and_rate_limited():
    robot = HostedNode("relay_robot", domain_id=DOMAIN_ID)  # the base controller and AMCL
    relay_host = HostedNode("relay_host", domain_id=DOMAIN_ID)  # the sensor network's process
    try:
        node = robot.node
        odom = node.create_publisher(Odometry, T.odom, qos.reliable(10))
        amcl = node.create_publisher(PoseWithCovarianceStamped, T.map_pose, qos.latched())
        estimates = node.create_publisher(PoseWithCovarianceStamped, T.robot_estimate, qos.reliable(10))
        reseeds: list[PoseWithCovarianceStamped] = []
        node.create_subscription(PoseWithCovarianceStamped, T.initial_pose, reseeds.append, qos.reliable(10))
        odometry = {1.0: (0.0, 0.0, 0.0), 2.0: (1.0, 0.0, 0.0)}  # the base drove 1 m along x

        def send_odometry():
            for t, p in sorted(odometry.items()):
                odom.publish(m.make_odometry(p, (0.0, 0.0, 0.0), t))
        # AMCL's pose once, at t = 1 s (latched: the relay joins afterwards)
        amcl.publish(m.make_pose_with_covariance((5.0, 5.0, 0.0), np.eye(3) * 0.01, F.map, 1.0))
        robot.spin(0.05)
        relay = InitialPoseRelay(relay_host.node, ROS)
        nodes = [robot, relay_host]
        assert spin_until(nodes, lambda: relay.odometry.can_transform(F.odom, F.base, 2.0)
                          and relay.fix is not None, every=send_odometry)

        def estimate(pose, stamp):
            before = len(relay.judged)
            estimates.publish(m.make_pose_with_covariance(pose, np.eye(3) * 0.02, F.map, stamp))
            assert spin_until(nodes, lambda: len(relay.judged) > before)
            return relay.judged[-1]
        # AMCL at 2 s is its fix carried by the odometry, (6, 5, 0): the estimate agrees (AMCL's
        # pose as published, 1.05 m away, would have been re-seeded)
        agreed = estimate((6.05, 5.0, 0.02), 2.0)
        assert not agreed.sent and agreed.distance == pytest.approx(0.05, abs=1e-6)
        assert agreed.yaw == pytest.approx(0.02, abs=1e-6)
        # at the fix's own instant, the fix itself
        assert estimate((5.0, 5.0, 0.0), 1.0).distance == pytest.approx(0.0, abs=1e-9)
        # 0.8 m apart once: an outlier, not a lost AMCL; three in a row: one re-seed, the newest
        # estimate as it came (AMCL integrates the odometry since its stamp)
        outlier = estimate((6.8, 5.0, 0.0), 2.0)
        assert outlier.streak == 1 and not outlier.sent and outlier.distance == pytest.approx(0.8, abs=1e-6)
        assert estimate((6.0, 5.0, 0.0), 2.0).streak == 0
        runs = [estimate((6.8, 5.0, 0.0), 1.9 + 0.05 * k) for k in range(3)]
        assert [j.streak for j in runs] == [1, 2, 3] and [j.sent for j in runs] == [False, False, True]
        assert spin_until(nodes, lambda: len(reseeds) == 1)
        pose, _, stamp = m.parse_pose_with_covariance(reseeds[0], F.map)
        assert np.allclose(pose, (6.8, 5.0, 0.0)) and stamp == pytest.approx(2.0)
        # a heading off by 0.7 rad disagrees too, but less than min_interval after the re-seed: held
        held = [estimate((5.5, 5.0, 0.7), 1.5) for _ in range(3)]
        assert held[-1].held and not any(j.sent for j in held)
        assert held[-1].yaw == pytest.approx(0.7, abs=1e-6)
        # an estimate newer than the odometry waits for it, then is judged: the run of disagreeing
        # estimates goes on, and 6 s after the re-seed it is sent
        before = len(relay.judged)
        estimates.publish(m.make_pose_with_covariance((5.0, 5.0, 0.0), np.eye(3) * 0.02, F.map, 8.0))
        assert spin_until(nodes, lambda: relay.waiting == 8.0)
        assert len(relay.judged) == before
        odometry[8.0] = (2.0, 0.0, 0.0)
        assert spin_until(nodes, lambda: len(relay.judged) > before, every=send_odometry)
        assert relay.judged[-1].sent and relay.judged[-1].distance == pytest.approx(2.0, abs=1e-6)
        assert spin_until(nodes, lambda: len(reseeds) == 2)
        assert relay.sent == 2 and relay.unjudged == 0 and not relay.dropped
        # older than the odometry kept: not judged
        odometry.clear()
        odometry[30.0] = (2.0, 0.0, 0.0)  # the buffer keeps 10 s: 1 s and 2 s fall out
        assert spin_until(nodes, lambda: not relay.odometry.can_transform(F.odom, F.base, 2.0),
                          every=send_odometry)
        estimates.publish(m.make_pose_with_covariance((9.0, 9.0, 0.0), np.eye(3) * 0.02, F.map, 2.0))
        assert spin_until(nodes, lambda: relay.unjudged == 1)
        assert relay.sent == 2
    finally:
        relay_host.close()
        robot.close()
