"""The interface packages generated at install (robot/ros2/interfaces, domain 77): they import,
their type hashes are the released Jazzy packages', and their goals, feedback, results and
messages cross DDS on loopback between two nodes of one process."""

from __future__ import annotations

import json
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointComponentTolerance, JointTolerance
from diagnostic_msgs.msg import KeyValue as DiagnosticKeyValue
from geometry_msgs.msg import TransformStamped
from nav2_msgs.action import NavigateToPose
from py_trees_ros_interfaces.msg import (
    ActivityItem,
    Behaviour,
    BehaviourTree,
    KeyValue,
    SnapshotStreamParameters,
    Statistics,
)
from py_trees_ros_interfaces.srv import CloseSnapshotStream, OpenSnapshotStream, ReconfigureSnapshotStream
from rclpy.action import ActionClient, ActionServer
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectoryPoint
from unique_identifier_msgs.msg import UUID

from _ros_env import EVENT_TIMEOUT, loopback_domain
from anticipate.robot.ros2.node_base import destroy_node

pytestmark = pytest.mark.ros2

DOMAIN_ID = 77

TF_MESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
NAVIGATE_TO_POSE_HASH_PREFIX = "RIHS01_a56dba8a"


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


class Side:
    """One node with an executor of its own spinning in a thread (a server's execute callback
    may block its executor without stopping the other side)."""

    def __init__(self, context: Context, name: str) -> None:
        self.node = Node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, name=f"spin-{name}", daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=EVENT_TIMEOUT)
        self.thread.join(EVENT_TIMEOUT)
        destroy_node(self.node)  # with its action servers and clients


@pytest.fixture
def sides() -> Iterator[tuple[Side, Side]]:
    """A server side and a client side in one Context of the test's domain."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    server, client = Side(context, "interfaces_server"), Side(context, "interfaces_client")
    try:
        yield server, client
    finally:
        client.close()
        server.close()
        context.try_shutdown()


def _wait(future) -> object:
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    assert done.wait(EVENT_TIMEOUT), "no answer over DDS"
    return future.result()


def _json_hashes(path: str) -> dict[str, str]:
    description = json.loads(Path(sys.prefix, "share", path).read_text())
    return {entry["type_name"]: entry["hash_string"] for entry in description["type_hashes"]}


def _publisher_hash(node: Node, topic: str) -> str:
    infos = node.get_publishers_info_by_topic(topic)
    assert infos, f"no publisher on {topic}"
    return str(infos[0].topic_type_hash)


def _feedback_until_seen(goal_handle, feedback, seen: threading.Event) -> None:
    """Publishes feedback until the client has one: the first may precede the match of its topic."""
    for _ in range(int(EVENT_TIMEOUT / 0.05)):
        goal_handle.publish_feedback(feedback)
        if seen.wait(0.05):
            return
    raise AssertionError("the client never received feedback")


def _exchange(sides: tuple[Side, Side], action_type, name: str, goal, feedback, finish):
    """Sends ``goal`` from the client side to an action server on the server side, which publishes
    ``feedback`` and then ends the goal with ``finish(goal_handle)`` (returning the result).

    Returns:
        The goal the server received, the first feedback the client received, and the outcome
        (status and result) the client received.
    """
    server, client = sides
    received, got = [], []
    seen = threading.Event()

    def execute(goal_handle):
        received.append(goal_handle.request)
        _feedback_until_seen(goal_handle, feedback, seen)
        return finish(goal_handle)

    def on_feedback(msg) -> None:
        got.append(msg.feedback)
        seen.set()

    ActionServer(server.node, action_type, name, execute)
    action = ActionClient(client.node, action_type, name)
    try:
        assert action.wait_for_server(timeout_sec=EVENT_TIMEOUT)
        handle = _wait(action.send_goal_async(goal, feedback_callback=on_feedback))
        assert handle.accepted
        outcome = _wait(handle.get_result_async())
    finally:
        action.destroy()
    return received[0], got[0], outcome


def test_generated_types_import_with_their_constants():
    assert Behaviour.SEQUENCE == 2 and Behaviour.FAILURE == 4 and Behaviour.BLACKBOARD_ACCESS_WRITE == "w"
    assert ActivityItem.ACCESS_DENIED == "ACCESS_DENIED"
    assert FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED == -5
    assert JointComponentTolerance.ROTATION == 5
    assert NavigateToPose.Result.NONE == 0
    for srv in (OpenSnapshotStream, CloseSnapshotStream, ReconfigureSnapshotStream):
        assert srv.Request() is not None and srv.Response() is not None
    assert SnapshotStreamParameters().snapshot_period == 0.0
    # the generated type descriptions, which the compiled type support embeds
    assert _json_hashes("tf2_msgs/msg/TFMessage.json")["tf2_msgs/msg/TFMessage"] == TF_MESSAGE_HASH
    nav = _json_hashes("nav2_msgs/action/NavigateToPose.json")["nav2_msgs/action/NavigateToPose"]
    assert nav.startswith(NAVIGATE_TO_POSE_HASH_PREFIX), nav


def test_tf_message_published_and_received_with_the_released_type_hash(sides):
    server, client = sides
    got: list[TFMessage] = []
    received = threading.Event()

    def on_tf(msg: TFMessage) -> None:
        got.append(msg)
        received.set()

    client.node.create_subscription(TFMessage, "/tf", on_tf, 10)
    pub = server.node.create_publisher(TFMessage, "/tf", 10)
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = "odom", "base_link"
    t.header.stamp = Time(sec=12, nanosec=500)
    t.transform.translation.x, t.transform.rotation.z, t.transform.rotation.w = 1.5, 0.6, 0.8
    for _ in range(int(EVENT_TIMEOUT / 0.05)):  # until the subscription has matched
        pub.publish(TFMessage(transforms=[t]))
        if received.wait(0.05):
            break
    assert got, "no TFMessage received"
    (tf,) = got[0].transforms
    assert (tf.header.frame_id, tf.child_frame_id, tf.header.stamp.sec) == ("odom", "base_link", 12)
    assert tf.transform.translation.x == 1.5 and tf.transform.rotation.z == 0.6
    assert _publisher_hash(client.node, "/tf") == TF_MESSAGE_HASH


def test_navigate_to_pose_goal_feedback_and_result(sides):
    def succeed(goal_handle):
        goal_handle.succeed()
        return NavigateToPose.Result(error_code=NavigateToPose.Result.NONE, error_msg="")

    goal = NavigateToPose.Goal(behavior_tree="")
    goal.pose.header.frame_id = "map"
    goal.pose.pose.position.x, goal.pose.pose.position.y = 3.0, -1.0
    feedback = NavigateToPose.Feedback(distance_remaining=2.25, number_of_recoveries=1,
                                       navigation_time=Duration(sec=3))
    received, got, outcome = _exchange(sides, NavigateToPose, "navigate_to_pose", goal, feedback, succeed)
    assert outcome.status == GoalStatus.STATUS_SUCCEEDED
    assert outcome.result.error_code == NavigateToPose.Result.NONE
    assert received.pose.header.frame_id == "map" and received.pose.pose.position.y == -1.0
    assert got.distance_remaining == 2.25 and got.navigation_time.sec == 3 and got.number_of_recoveries == 1
    # the action's feedback topic carries the hash the generated description computed
    hashes = _json_hashes("nav2_msgs/action/NavigateToPose.json")
    assert (_publisher_hash(sides[1].node, "/navigate_to_pose/_action/feedback")
            == hashes["nav2_msgs/action/NavigateToPose_FeedbackMessage"])


def test_follow_joint_trajectory_goal_aborted_with_its_error_code(sides):
    def abort(goal_handle):
        goal_handle.abort()
        return FollowJointTrajectory.Result(error_code=FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED,
                                            error_string="arm_2_joint off by 0.3 rad")

    joints = ["arm_1_joint", "arm_2_joint"]
    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = joints
    goal.trajectory.points = [JointTrajectoryPoint(positions=[0.1, 0.2], time_from_start=Duration(sec=2))]
    goal.goal_tolerance = [JointTolerance(name="arm_2_joint", position=0.05)]
    goal.goal_time_tolerance = Duration(nanosec=500_000_000)
    feedback = FollowJointTrajectory.Feedback(joint_names=joints)
    feedback.desired.positions, feedback.actual.positions = [0.1, 0.2], [0.1, 0.5]
    received, got, outcome = _exchange(sides, FollowJointTrajectory, "arm_controller/follow_joint_trajectory",
                                       goal, feedback, abort)
    assert outcome.status == GoalStatus.STATUS_ABORTED
    assert outcome.result.error_code == FollowJointTrajectory.Result.GOAL_TOLERANCE_VIOLATED
    assert outcome.result.error_string == "arm_2_joint off by 0.3 rad"
    assert received.goal_tolerance[0].name == "arm_2_joint" and received.goal_tolerance[0].position == 0.05
    assert received.goal_time_tolerance.nanosec == 500_000_000
    assert list(received.trajectory.points[0].positions) == [0.1, 0.2]
    assert got.joint_names == joints and list(got.actual.positions) == [0.1, 0.5]


def _uuid(n: int) -> UUID:
    return UUID(uuid=[n] * 16)


def test_behaviour_tree_snapshot_round_trips_through_serialization():
    root = Behaviour(name="Mission", class_name="py_trees.composites.Sequence", own_id=_uuid(1),
                     parent_id=_uuid(0), tip_id=_uuid(2), child_ids=[_uuid(2), _uuid(3)],
                     current_child_id=_uuid(2), type=Behaviour.SEQUENCE, status=Behaviour.RUNNING,
                     blackbox_level=Behaviour.BLACKBOX_LEVEL_NOT_A_BLACKBOX, is_active=True,
                     additional_detail="memory", message="")
    leaf = Behaviour(name="Navigate", class_name="anticipate.behaviors.navigation.Navigate", own_id=_uuid(2),
                     parent_id=_uuid(1), type=Behaviour.BEHAVIOUR, status=Behaviour.FAILURE,
                     message="goal aborted", is_active=True,
                     blackboard_access=[KeyValue(key="/goal", value=Behaviour.BLACKBOARD_ACCESS_READ)])
    tree = BehaviourTree(behaviours=[root, leaf], changed=True,
                         blackboard_on_visited_path=[DiagnosticKeyValue(key="/goal", value="(3.0, -1.0)")],
                         blackboard_activity=[ActivityItem(key="/goal", client_name="Navigate",
                                                           activity_type=ActivityItem.READ,
                                                           current_value="(3.0, -1.0)")],
                         # float32 fields: values exact in float32, so the round trip compares equal
                         statistics=Statistics(count=7, stamp=Time(sec=4, nanosec=25), tick_duration=0.25))
    data = serialize_message(tree)
    assert isinstance(data, bytes) and len(data) > 0
    restored = deserialize_message(data, BehaviourTree)
    assert restored == tree
    assert [b.name for b in restored.behaviours] == ["Mission", "Navigate"]
    assert list(restored.behaviours[0].child_ids[1].uuid) == [3] * 16
    assert restored.behaviours[1].status == Behaviour.FAILURE
    assert restored.behaviours[1].blackboard_access[0].value == "r"
    assert restored.statistics.count == 7 and restored.statistics.stamp.nanosec == 25
    request = OpenSnapshotStream.Request(topic_name="~/snapshots", parameters=SnapshotStreamParameters(
        snapshot_period=float("inf"), blackboard_data=True))
    assert deserialize_message(serialize_message(request), OpenSnapshotStream.Request) == request
