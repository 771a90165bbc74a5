"""The ROS 2 backend's speed-and-separation guard over real DDS on loopback (domain 90): a peer
node plays the robot's drivers, the sensor network's persons and Nav2's ``NavigateToPose`` server.
A person in front limits and zeroes the published ``cmd_vel``; under Nav2 a guard stop cancels
the goal (the handle stays RUNNING, paused) and the same goal is sent again once they are clear."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
from nav2_msgs.action import NavigateToPose
from nav_msgs.msg import Odometry
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState, PointCloud2

from _ros_env import EVENT_TIMEOUT, loopback_domain
from anticipate.config import Config
from anticipate.robot.interface import ActionState
from anticipate.robot.ros2 import messages as m
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.backend import Ros2Robot
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.node_base import destroy_node
from anticipate.robot.ros2.scene_codec import encode_persons
from anticipate.sim.ros2.action_goals import end_goal, unexpected_execute
from anticipate.testing.people import standing_person

pytestmark = pytest.mark.ros2

DOMAIN_ID = 90
ROS = Ros2Config()
T = ROS.topics
POSE = (1.0, 2.0, 0.0)
JOINTS = {n: 0.0 for names in ROS.joints.arms.values() for n in names}


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


class Peer:
    """Odometry, joint states, AMCL, the sensor network's persons and a NavigateToPose server
    that keeps the goals it accepts (``goals``) and records cancel requests (``cancels``)."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = n = rclpy.create_node("separation_peer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self.odom_pub = n.create_publisher(Odometry, T.odom, 10)
        self.joint_pub = n.create_publisher(JointState, T.joint_states, 10)
        self.amcl_pub = n.create_publisher(PoseWithCovarianceStamped, T.map_pose, qos.latched())
        self.person_pub = n.create_publisher(PointCloud2, T.persons, 10)
        self.cmds: list[TwistStamped] = []
        n.create_subscription(TwistStamped, T.cmd_vel, self.cmds.append, 50)
        self.goals: list = []
        self.cancels: list = []

        def cancel(handle):
            self.cancels.append(handle)
            return CancelResponse.ACCEPT

        ActionServer(n, NavigateToPose, ROS.navigation.action, unexpected_execute,
                     goal_callback=lambda _goal: GoalResponse.ACCEPT,
                     handle_accepted_callback=self.goals.append, cancel_callback=cancel)
        self.velocity = (0.0, 0.0, 0.0)
        self.persons: list = []

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def publish(self) -> None:
        """One round of the drivers and the sensor network."""
        self.odom_pub.publish(m.make_odometry(POSE, self.velocity, self.now()))
        self.joint_pub.publish(m.make_joint_state(JOINTS, self.now()))
        self.amcl_pub.publish(m.make_pose_with_covariance(POSE, np.eye(3) * 1e-4, "map", self.now()))
        stamped = [standing_person(p.track_id, p.keypoints[11, :2], p.velocity[:2], self.now()) for p in self.persons]
        self.person_pub.publish(encode_persons(stamped, self.now()))

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        destroy_node(self.node)
        self.context.try_shutdown()


def pump(robot, peer, until, seconds=EVENT_TIMEOUT, every=None) -> bool:
    """Spins both sides (the peer publishing every 50 ms) until ``until()`` or ``seconds``."""
    end = time.monotonic() + seconds
    next_pub = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= next_pub:
            peer.publish()
            if every is not None:
                every()
            next_pub = time.monotonic() + 0.05
        robot.spin(0.005)
        peer.executor.spin_once(timeout_sec=0.005)
        if until():
            return True
    return until()


@pytest.fixture
def pair():
    peer = Peer()
    robot = Ros2Robot(Config(), ROS, "separation_robot", domain_id=DOMAIN_ID)
    assert pump(robot, peer, lambda: not robot.subscriptions.missing_topics())
    yield robot, peer
    robot.close()
    peer.close()


def _person_at(x: float, y: float, vx: float = 0.0):
    person = standing_person(7, (x, y), (vx, 0.0))
    person.keypoints[11, :2] = (x, y)  # the hip the peer re-stamps the person from
    return person


def test_a_person_in_front_limits_then_zeroes_the_published_command(pair):
    robot, peer = pair
    peer.persons = [_person_at(POSE[0] + 1.6, POSE[1], vx=-1.0)]  # walking at the robot
    assert pump(robot, peer, lambda: len(robot.subscriptions.scene_model().persons) == 1)
    sent = robot.set_base_velocity(0.8, 0.0, 0.0)
    assert 0.0 < sent[0] < 0.8 and robot.separation_status().state == "limiting"
    peer.persons = [_person_at(POSE[0] + 0.4, POSE[1])]  # right in front of the robot
    peer.cmds.clear()

    def command():
        robot.set_base_velocity(0.8, 0.0, 0.0)
    assert pump(robot, peer, lambda: robot.separation_status().state == "stopped", every=command)
    peer.cmds.clear()
    assert pump(robot, peer, lambda: len(peer.cmds) >= 4, every=command)
    assert all(c.twist.linear.x == 0.0 for c in peer.cmds[1:])  # re-sends pass the guard too
    assert robot.separation_status().stops == 1 and robot.separation_status().nearest_track == 7


def test_a_guard_stop_under_nav2_cancels_and_resends_the_same_goal(pair):
    robot, peer = pair
    handle = robot.navigate_to((5.0, 2.0, 0.0))
    assert pump(robot, peer, lambda: len(peer.goals) == 1)
    first = peer.goals[0].request.pose.pose.position
    # Nav2 drives at 0.5 m/s; a person steps in 0.35 m ahead: too close for that speed
    peer.velocity = (0.5, 0.0, 0.0)
    peer.persons = [_person_at(POSE[0] + 0.35 + robot.footprint_radius, POSE[1])]
    assert pump(robot, peer, lambda: len(peer.cancels) == 1, every=lambda: handle.status())
    status = handle.status()
    assert status.state is ActionState.RUNNING
    assert status.message.startswith("paused for the separation guard: track 7")
    assert robot.separation_status().state == "stopped"
    end_goal(peer.cancels[0], "canceled", NavigateToPose.Result())
    peer.velocity = (0.0, 0.0, 0.0)
    pump(robot, peer, lambda: False, seconds=0.5, every=lambda: handle.status())
    assert handle.status().state is ActionState.RUNNING and len(peer.goals) == 1  # the cancel's result ignored
    peer.persons = []
    assert pump(robot, peer, lambda: len(peer.goals) == 2, every=lambda: handle.status())
    again = peer.goals[1].request.pose.pose.position
    assert (again.x, again.y) == (first.x, first.y)
    assert handle.status().state is ActionState.RUNNING
    assert not handle.status().message.startswith("paused")
    assert robot.separation_status().state == "clear"
