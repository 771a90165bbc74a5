"""Tree snapshots as py_trees_ros publishes them (robot/ros2/snapshot_stream.py, domain 79): the
mission, ticked against the scripted world, is rebuilt from the BehaviourTree messages that cross
DDS on loopback; the snapshot-stream services open, reconfigure and close streams; a process that
imports only rclpy and the generated types watches the default stream."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import py_trees
import pytest
import rclpy
from py_trees.common import Status
from py_trees_ros_interfaces.msg import BehaviourTree, SnapshotStreamParameters
from py_trees_ros_interfaces.srv import CloseSnapshotStream, OpenSnapshotStream, ReconfigureSnapshotStream
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from _ros_env import EVENT_TIMEOUT, loopback_domain
from _snapshot_tree import live_tree, rebuilt_tree, scripted_mission
from anticipate.app.runner import read_recording
from anticipate.robot.ros2.snapshot_messages import parse_behaviour_tree
from anticipate.robot.ros2.snapshot_stream import SnapshotStreams
from anticipate.trees.ids import path_id, tree_structure

pytestmark = pytest.mark.ros2

DOMAIN_ID = 79
NODE = "snapshot_tree"
DEFAULT_TOPIC = f"/{NODE}/snapshots"
KEEP_ALL_LATCHED = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


class Bench:
    """The mission's tree on node ``snapshot_tree`` with its snapshot streams, and a watcher node,
    both spun by one executor in the test's thread."""

    def __init__(self, context: Context, runner) -> None:
        self.runner = runner
        self.node = Node(NODE, context=context)
        self.streams = SnapshotStreams(self.node, runner.tree)
        self.watcher = Node("snapshot_watcher", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.watcher)
        self.received: dict[str, list[BehaviourTree]] = {}
        self.clients = {name: self.watcher.create_client(srv, f"/{NODE}/snapshot_streams/{name}")
                        for name, srv in (("open", OpenSnapshotStream), ("close", CloseSnapshotStream),
                                          ("reconfigure", ReconfigureSnapshotStream))}

    def spin_until(self, predicate: Callable[[], bool], what: str) -> None:
        end = time.monotonic() + EVENT_TIMEOUT
        while not predicate():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            self.executor.spin_once(timeout_sec=0.02)

    def subscribe(self, topic: str) -> list[BehaviourTree]:
        """The messages of ``topic`` as they arrive (reliable, transient local as py_trees_ros's
        watcher subscribes, but keeping many: a message between two spins is not replaced)."""
        messages = self.received.setdefault(topic, [])
        self.watcher.create_subscription(BehaviourTree, topic, messages.append, KEEP_ALL_LATCHED)
        self.spin_until(lambda: self.watcher.count_publishers(topic) > 0, f"a publisher on {topic}")
        return messages

    def call(self, name: str, request):
        client = self.clients[name]
        self.spin_until(client.service_is_ready, f"the {name} service")
        future = client.call_async(request)
        self.spin_until(future.done, f"the {name} service's answer")
        return future.result()

    def open(self, topic_name: str = "", **parameters) -> str:
        return self.call("open", OpenSnapshotStream.Request(
            topic_name=topic_name, parameters=SnapshotStreamParameters(**parameters))).topic_name

    def tick(self) -> int:
        """One tick of the mission (and one tick period of the scripted robot); returns its
        ``statistics.count``."""
        count = self.runner.tree.count
        self.runner.step()
        return count

    def wait_for(self, topic: str, count: int) -> BehaviourTree:
        """The message of ``topic`` for the tick ``count``."""
        messages = self.received[topic]

        def found() -> BehaviourTree | None:
            return next((m for m in reversed(messages) if m.statistics.count == count), None)

        self.spin_until(lambda: found() is not None, f"tick {count} on {topic}")
        msg = found()
        assert msg is not None
        return msg

    def close(self) -> None:
        self.streams.shutdown()
        self.executor.shutdown()
        self.watcher.destroy_node()
        self.node.destroy_node()


@contextmanager
def _bench(record_path: Path | None = None) -> Iterator[Bench]:
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        with scripted_mission(record_path) as runner:
            b = Bench(context, runner)
            try:
                yield b
            finally:
                b.close()
    finally:
        rclpy.shutdown(context=context)


@pytest.fixture
def bench() -> Iterator[Bench]:
    with _bench() as b:
        yield b


def test_structure_and_statuses_rebuilt_from_the_messages_match_the_live_tree(bench):
    topic = bench.open(snapshot_period=0.0)  # every tick
    assert topic.startswith(f"/{NODE}/snapshot_streams/_snapshots_")
    bench.subscribe(topic)
    root = bench.runner.root
    ids = {node["id"] for node in tree_structure(root)["nodes"]}  # the tick recording's ids
    statuses: dict = {}
    for _ in range(80):
        count = bench.tick()
        live = live_tree(root)  # the tree right after the tick, as the snapshot must show it
        snapshot = parse_behaviour_tree(bench.wait_for(topic, count))
        assert rebuilt_tree(snapshot) == live
        assert snapshot.root == root.id and {str(i) for i in snapshot.nodes} == ids
        assert {i for i, n in snapshot.nodes.items() if n.active} == set(bench.runner.snapshot.visited)
        for node_id, node in snapshot.nodes.items():
            statuses.setdefault(node_id, set()).add(node.status)
    assert any(Status.FAILURE in s for s in statuses.values())  # the scripted wait failed once
    assert sum(len(s) >= 2 for s in statuses.values()) >= 8    # the mission moved on


def test_default_stream_publishes_on_changes_with_the_visited_blackboard(bench):
    assert bench.streams.default_topic == DEFAULT_TOPIC
    # only changes: py_trees_ros's period semantics without a wall-clock period in the test
    bench.node.set_parameters([Parameter("default_snapshot_period", Parameter.Type.DOUBLE, float("inf"))])
    assert bench.streams.topics[DEFAULT_TOPIC].snapshot_period == float("inf")
    messages = bench.subscribe(DEFAULT_TOPIC)
    changed_ticks = []
    for _ in range(40):
        count = bench.tick()
        visitor = bench.runner.snapshot
        if not visitor.changed:
            continue
        changed_ticks.append(count)
        msg = bench.wait_for(DEFAULT_TOPIC, count)
        assert msg.changed
        keys = py_trees.blackboard.Blackboard.keys_filtered_by_clients(visitor.visited_blackboard_client_ids)
        assert keys and {kv.key for kv in msg.blackboard_on_visited_path} == keys
        for kv in msg.blackboard_on_visited_path:
            if kv.key in py_trees.blackboard.Blackboard.storage:
                assert kv.value == str(py_trees.blackboard.Blackboard.storage[kv.key])
            else:
                assert kv.value == "-"
    assert 1 < len(changed_ticks) < 40
    # a fence: at period 0 the next tick is published, changed or not; a stream's messages
    # arrive in order, so every snapshot of the ticks before it has arrived by then
    bench.node.set_parameters([Parameter("default_snapshot_period", Parameter.Type.DOUBLE, 0.0)])
    fence = bench.wait_for(DEFAULT_TOPIC, bench.tick())
    earlier = messages[:messages.index(fence)]
    assert [m.statistics.count for m in earlier] == changed_ticks and all(m.changed for m in earlier)


def test_open_reconfigure_and_close_a_stream(bench):
    data_topic = bench.open("with_data", blackboard_data=True, snapshot_period=0.0)
    plain_topic = bench.open("/plain_snapshots", snapshot_period=0.0)
    assert (data_topic, plain_topic) == (f"/{NODE}/snapshot_streams/with_data", "/plain_snapshots")
    with_data, plain = bench.subscribe(data_topic), bench.subscribe(plain_topic)
    count = bench.tick()
    assert bench.wait_for(data_topic, count).blackboard_on_visited_path
    assert not bench.wait_for(plain_topic, count).blackboard_on_visited_path

    reconfigure = ReconfigureSnapshotStream.Request(topic_name=data_topic, parameters=SnapshotStreamParameters(
        blackboard_data=False, blackboard_activity=True, snapshot_period=0.0))
    assert bench.call("reconfigure", reconfigure).result
    count = bench.tick()
    msg = bench.wait_for(data_topic, count)
    assert not msg.blackboard_on_visited_path
    assert msg.blackboard_activity and {a.activity_type for a in msg.blackboard_activity} <= {
        "READ", "INITIALISED", "WRITE", "ACCESSED", "ACCESS_DENIED", "NO_KEY", "NO_OVERWRITE", "UNSET"}
    assert py_trees.blackboard.Blackboard.activity_stream is not None
    reconfigure.topic_name = "/no/such/stream"
    assert not bench.call("reconfigure", reconfigure).result

    assert bench.call("close", CloseSnapshotStream.Request(topic_name=data_topic)).result
    bench.spin_until(lambda: bench.watcher.count_publishers(data_topic) == 0, f"{data_topic} gone")
    before = len(with_data)
    for _ in range(5):
        bench.wait_for(plain_topic, bench.tick())
    assert len(with_data) == before  # closed: the ticks after it were published on the other stream only
    assert len(plain) >= 6
    assert py_trees.blackboard.Blackboard.activity_stream is None  # no stream wants it any more
    assert not bench.call("close", CloseSnapshotStream.Request(topic_name=data_topic)).result


def test_blackboard_activity_beside_the_tick_recording(tmp_path):
    """The runner's tick recording and a stream both get the tick's blackboard activity."""
    with _bench(tmp_path / "ticks.jsonl") as bench:
        topic = bench.open("activity", blackboard_activity=True, snapshot_period=0.0)
        bench.subscribe(topic)
        writes = [{a.key for a in bench.wait_for(topic, bench.tick()).blackboard_activity
                   if a.activity_type in ("WRITE", "INITIALISED")} for _ in range(3)]
        assert bench.call("close", CloseSnapshotStream.Request(topic_name=topic)).result
        bench.tick()
        assert py_trees.blackboard.Blackboard.activity_stream is not None  # the recording's, left on
        bench.runner.close()
    ticks = read_recording(tmp_path / "ticks.jsonl")
    assert len(ticks) == 4 and writes[0] & set(ticks[0]["blackboard"])


def test_default_stream_follows_its_parameter_and_a_changed_tree(bench):
    bench.subscribe(DEFAULT_TOPIC)
    bench.wait_for(DEFAULT_TOPIC, bench.tick())
    bench.node.set_parameters([Parameter("default_snapshot_stream", Parameter.Type.BOOL, False)])
    bench.spin_until(lambda: bench.watcher.count_publishers(DEFAULT_TOPIC) == 0, "the default stream closed")
    bench.node.set_parameters([Parameter("default_snapshot_stream", Parameter.Type.BOOL, True)])
    count = bench.tick()
    bench.wait_for(DEFAULT_TOPIC, count)
    # a subtree inserted between ticks is published at once, without a tick
    root = bench.runner.root
    inserted = py_trees.behaviours.Success(name="Inserted")
    assert bench.runner.tree.insert_subtree(inserted, root.id, 0)
    messages = bench.received[DEFAULT_TOPIC]

    def has_inserted() -> bool:
        return any(b.name == "Inserted" for b in messages[-1].behaviours)

    bench.spin_until(has_inserted, "the snapshot of the changed tree")
    snapshot = parse_behaviour_tree(messages[-1])
    assert snapshot.changed and snapshot.count == count
    assert snapshot.children(root.id)[0].name == "Inserted"
    # the runner's tree replaced (anticipate run --reload): the new tree at once, with its path ids
    replaced = py_trees.composites.Sequence("Replaced", memory=False,
                                            children=[py_trees.behaviours.Success(name="Only")])
    bench.runner.replace_tree(replaced, source="test")
    bench.spin_until(lambda: parse_behaviour_tree(messages[-1]).root == replaced.id, "the replaced tree")
    assert replaced.id == path_id([[0, "Replaced"]])
    count = bench.tick()
    assert rebuilt_tree(parse_behaviour_tree(bench.wait_for(DEFAULT_TOPIC, count))) == live_tree(replaced)
    # shut down, the node can serve the streams of another tree
    bench.streams.shutdown()
    bench.spin_until(lambda: bench.watcher.count_publishers(DEFAULT_TOPIC) == 0, "the streams shut down")
    bench.streams = SnapshotStreams(bench.node, bench.runner.tree)
    bench.wait_for(DEFAULT_TOPIC, bench.tick())


OUTSIDE = r"""
import json, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from py_trees_ros_interfaces.msg import BehaviourTree

rclpy.init()
node = rclpy.create_node("outside_watcher")
got = []
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(BehaviourTree, sys.argv[1], got.append, qos)
end = time.monotonic() + float(sys.argv[2])
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
project = sorted(m for m in sys.modules if m.split(".")[0] == "anticipate")
if got:
    root = [b for b in got[0].behaviours if not any(b.parent_id.uuid)]
    print(json.dumps({"root": root[0].name, "root_id": bytes(root[0].own_id.uuid).hex(),
                      "class": root[0].class_name, "behaviours": len(got[0].behaviours),
                      "project_modules": project}))
node.destroy_node()
rclpy.shutdown()
sys.exit(0 if got else 3)
"""


def test_a_process_without_the_project_receives_the_default_snapshots(bench):
    root = bench.runner.root
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.Popen([sys.executable, "-c", OUTSIDE, DEFAULT_TOPIC, str(EVENT_TIMEOUT)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the tree ticks on while the outside process starts and discovers it
        bench.spin_until(lambda: (bench.tick(), proc.poll())[1] is not None, "the outside watcher")
        out, err = proc.communicate(timeout=EVENT_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    seen = json.loads(out.strip().splitlines()[-1])
    assert seen == {"root": root.name, "root_id": root.id.hex, "class": "py_trees.composites.Parallel",
                    "behaviours": len(list(root.iterate())), "project_modules": []}
