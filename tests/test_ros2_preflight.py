"""The preflight check (robot/ros2/preflight.py) over real DDS on loopback (domain 86): a mission
node's subscriptions, command publishers, service and action clients, frames and clock against a
peer that serves some of them, with a wrong type and an incompatible QoS among them."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
from nav2_msgs.action import NavigateToPose
from rclpy.action import ActionClient, ActionServer
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool

from _ros_env import EVENT_TIMEOUT, loopback_domain
from anticipate.errors import UserError
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.preflight import (
    PreflightError,
    check_graph,
    format_findings,
    raise_if_missing,
    type_name,
)

pytestmark = pytest.mark.ros2

DOMAIN_ID = 86


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    with loopback_domain(DOMAIN_ID):
        yield


class Mission:
    """What a mission node wires: two subscriptions, a command, a service client, an action."""

    def __init__(self, context: Context) -> None:
        self.node = Node("preflight_mission", context=context)
        self.node.create_subscription(JointState, "/joint_states", lambda m: None, qos.sensor(10))
        self.node.create_subscription(PoseWithCovarianceStamped, "/amcl_pose", lambda m: None,
                                      qos.latched())
        self.node.create_subscription(String, "/sim/ground_truth", lambda m: None, 10)
        self.node.create_publisher(TwistStamped, "/cmd_vel", qos.reliable(10))
        self.node.create_publisher(String, "/markers_nobody_reads", 10)
        self.compliance = self.node.create_client(SetBool, "/compliance")
        self.navigate = ActionClient(self.node, NavigateToPose, "/navigate_to_pose")
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.frames: set[str] = {"map", "odom"}

    def spin(self, duration: float) -> None:
        self.executor.spin_once(timeout_sec=duration)

    def check(self, timeout: float, optional=(), sim_time: bool = False):
        return check_graph(self.node, actions={"/navigate_to_pose": (NavigateToPose, self.navigate)},
                           optional=optional, commands=["/cmd_vel"],
                           frames=["map", "odom", "base_link"], known_frames=lambda: self.frames,
                           sim_time=sim_time, spin=self.spin, timeout=timeout)


@pytest.fixture
def graph() -> Iterator[tuple[Mission, Node, Context]]:
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    mission = Mission(context)
    peer = Node("preflight_peer", context=context)
    try:
        yield mission, peer, context
    finally:
        mission.navigate.destroy()
        mission.node.destroy_node()
        peer.destroy_node()
        context.try_shutdown()


def _by_name(findings):
    return {(f.kind, f.name): f for f in findings}


def test_type_names_of_generated_types():
    assert type_name(JointState) == "sensor_msgs/msg/JointState"
    assert type_name(SetBool) == "std_srvs/srv/SetBool"
    assert type_name(NavigateToPose) == "nav2_msgs/action/NavigateToPose"


def test_nothing_served_every_requirement_missing_and_run_refused(graph):
    mission, _, _ = graph
    findings = _by_name(mission.check(timeout=0.0, optional=["/sim/ground_truth"], sim_time=True))
    for key in [("topic", "/joint_states"), ("topic", "/amcl_pose"), ("command", "/cmd_vel"),
                ("service", "/compliance"), ("action", "/navigate_to_pose"),
                ("frame", "base_link"), ("clock", "/clock")]:
        assert findings[key].status == "missing", key
        assert findings[key].required
    assert findings[("frame", "map")].status == "ok"
    assert not findings[("topic", "/sim/ground_truth")].required
    assert ("command", "/markers_nobody_reads") not in findings  # an output nobody must read
    with pytest.raises(PreflightError, match="action /navigate_to_pose missing") as err:
        raise_if_missing(findings.values())
    assert isinstance(err.value, UserError) and "\n" not in str(err.value)
    table = format_findings(findings.values())
    assert table.splitlines()[0].split()[:5] == ["kind", "name", "type", "need", "status"]
    assert len(table.splitlines()) == len(findings) + 1


def test_served_graph_passes_and_names_wrong_type_and_incompatible_qos(graph):
    mission, peer, context = graph
    peer.create_publisher(JointState, "/joint_states", qos.reliable(10))
    peer.create_publisher(PoseWithCovarianceStamped, "/amcl_pose", qos.reliable(10))  # volatile
    peer.create_subscription(TwistStamped, "/cmd_vel", lambda m: None, qos.reliable(10))
    peer.create_service(SetBool, "/compliance", lambda req, res: res)
    server = ActionServer(peer, NavigateToPose, "/navigate_to_pose", lambda goal: NavigateToPose.Result())
    mission.frames.add("base_link")
    try:
        # everything but /amcl_pose's QoS is served: wait (on discovery) until only that fails
        findings = _by_name(mission.check(timeout=EVENT_TIMEOUT,
                                                 optional=["/amcl_pose", "/sim/ground_truth"]))
        assert all(f.status == "ok" for k, f in findings.items()
                   if f.required), format_findings(findings.values())
        amcl = findings[("topic", "/amcl_pose")]
        assert amcl.status == "incompatible_qos" and "preflight_peer" in amcl.detail
        with pytest.raises(PreflightError, match="/amcl_pose incompatible_qos"):
            raise_if_missing(mission.check(timeout=0.0, optional=["/sim/ground_truth"]))

        latched = peer.create_publisher(PoseWithCovarianceStamped, "/amcl_pose", qos.latched())
        findings = _by_name(mission.check(timeout=EVENT_TIMEOUT, optional=["/sim/ground_truth"]))
        assert findings[("topic", "/amcl_pose")].status == "ok"
        raise_if_missing(findings.values())
        peer.destroy_publisher(latched)

        other = Context()  # one participant cannot hold one topic with two types
        rclpy.init(context=other, domain_id=DOMAIN_ID)
        wrong = Node("preflight_wrong", context=other)
        wrong.create_subscription(String, "/cmd_vel_wrong", lambda m: None, 10)
        probe = Node("preflight_probe", context=context)
        probe.create_publisher(TwistStamped, "/cmd_vel_wrong", 10)
        try:
            deadline = time.monotonic() + EVENT_TIMEOUT
            while True:  # until the other node is discovered
                finding = _by_name(check_graph(probe, commands=["/cmd_vel_wrong"], timeout=0.0))[
                    ("command", "/cmd_vel_wrong")]
                if finding.status != "missing" or time.monotonic() > deadline:
                    break
                time.sleep(0.05)
            assert finding.status == "wrong_type" and finding.detail == "std_msgs/msg/String"
        finally:
            wrong.destroy_node()
            probe.destroy_node()
            other.try_shutdown()
    finally:
        server.destroy()


def test_clock_found_when_published(graph):
    mission, peer, _ = graph
    peer.create_publisher(Clock, "/clock", 10)
    findings = _by_name(check_graph(mission.node, sim_time=True, spin=mission.spin,
                                    optional=["/joint_states", "/amcl_pose", "/sim/ground_truth",
                                              "/compliance"],
                                    timeout=EVENT_TIMEOUT))
    assert findings[("clock", "/clock")].status == "ok"
