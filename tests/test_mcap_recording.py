"""``run.mcap`` (``anticipate.app.mcap_recording``), read back with readers this project did not
write: ``mcap`` with ``mcap_ros2``'s decoder, and ``rosbags``.

- the schemas are the installed wheels' ``.msg`` files, concatenated as rosbag2 does, and both
  readers build their decoders from them;
- the channels offer the QoS of :mod:`anticipate.robot.ros2.qos`;
- the message dicts (``convert.py``, ``markers.py``) hold what they are given (pure);
- a short simulated demo (``tests/data/demo_small.yaml``, 20 simulated seconds): every topic is
  there with its schema, as many messages as its rate and the run's span give (within one
  message), and the decoded TF, cost map and tree snapshots equal what the run had at those
  instants (read from the live objects when the message was written) and what the tick
  recording says.
"""

from __future__ import annotations

import math
import re
import sys
import uuid
from collections import Counter
from pathlib import Path

import numpy as np
import py_trees
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
from py_trees_ros_interfaces.msg import Statistics

from anticipate.app.mcap_recording import convert as cv
from anticipate.app.mcap_recording.markers import CameraView, frustum_segments, predicted_keypoints, scene_markers
from anticipate.app.mcap_recording.mcap_file import read_provenance
from anticipate.app.mcap_recording.schemas import SEPARATOR, dependencies, schema_text, split_schema
from anticipate.app.mcap_recording.sources import ros2_sources
from anticipate.app.mcap_recording.topics import TOPICS, offered_qos_profiles, topic
from anticipate.app.mcap_recording.writer import McapRecorder
from anticipate.control.costmap import LETHAL_COST, MAX_INFLATED_COST
from anticipate.geometry import se2_from_matrix_3d
from anticipate.robot.interface import CameraIntrinsics, RobotState
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.sensor_messages import unpack_cloud
from anticipate.robot.ros2.snapshot_messages import STATUS_CONSTANTS, parse_behaviour_tree, tree_message
from anticipate.robot.ros2.tf_messages import transform_to_matrix
from anticipate.scene import Person, SceneModel, SceneObject, StaticMap
from anticipate.trees.ids import assign_ids

SHARE = Path(sys.prefix) / "share"
SMALL = Path(__file__).parent / "data" / "demo_small.yaml"
SIM_SECONDS = 20.0
COUNT_TOLERANCE = 1
"""Messages a topic's count may differ from ``floor(span * rate) + 1`` (a run's first and last
instants fall between two instants of the topic's grid)."""


def installed_msg(type_name: str) -> str:
    package, name = type_name.replace("/msg/", "/").split("/")
    return (SHARE / package / "msg" / f"{name}.msg").read_text()


# ---- schemas and QoS ----------------------------------------------------------------------------
@pytest.mark.parametrize("type_name", sorted({t.type for t in TOPICS}))
def test_each_schema_is_the_installed_msg_files_as_rosbag2_concatenates_them(type_name):
    text = schema_text(type_name)
    top, deps = split_schema(text)
    assert top == installed_msg(type_name)
    for dep, body in deps.items():
        assert body == installed_msg(dep), dep
    # complete: every type a definition names is among them, and nothing else
    package = type_name.split("/")[0]
    wanted = set(dependencies(top, package))
    for dep, body in deps.items():
        wanted |= set(dependencies(body, dep.split("/")[0]))
    assert wanted == set(deps)
    assert text.count(f"\n{SEPARATOR}\nMSG: ") == len(deps)
    # both readers build their decoders from it
    serialize_dynamic(type_name, text)
    from rosbags.typesys import get_types_from_msg

    assert type_name in get_types_from_msg(text, type_name)


def test_clock_is_rosgraph_msgs_clock_from_its_wheel():
    top, deps = split_schema(schema_text("rosgraph_msgs/msg/Clock"))
    assert "builtin_interfaces/Time clock" in top and list(deps) == ["builtin_interfaces/Time"]


def test_the_offered_qos_is_the_backend_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rosbags.rosbag2.metadata import parse_qos

    from anticipate.robot.ros2 import qos

    profiles = {"reliable": qos.reliable(10), "tf": qos.tf(), "latched": qos.latched()}
    for name, profile in profiles.items():
        (item,) = yaml.safe_load(offered_qos_profiles(name))
        assert item["depth"] == profile.depth
        assert item["reliability"] == "reliable" and profile.reliability is ReliabilityPolicy.RELIABLE
        durable = profile.durability is DurabilityPolicy.TRANSIENT_LOCAL
        assert item["durability"] == ("transient_local" if durable else "volatile")
        (parsed,) = parse_qos(offered_qos_profiles(name))
        assert parsed.depth == profile.depth and parsed.durability.name.lower() == item["durability"]
    assert topic("/tf_static").latched and topic("/map").latched and not topic("/tf").latched


def _rate_text(t) -> str:
    return "once" if t.rate is None else "every tick" if t.rate == "tick" else f"{t.rate:g} Hz"


def test_the_tables_of_topics_in_the_module_and_the_docs_are_the_topic_table():
    from anticipate.app.mcap_recording import topics as module

    rows = {(t.name, t.type, _rate_text(t), t.qos) for t in TOPICS}
    doc = module.__doc__ or ""
    pattern = r"^``(\S+)``\s+``(\S+)``\s+(once|every tick|[\d.]+ Hz)\s+(\w+)$"
    in_module = set(re.findall(pattern, doc, flags=re.MULTILINE))
    assert in_module == rows
    page = (Path(__file__).parent.parent / "docs" / "recording.md").read_text()
    in_docs = {tuple(c.strip().strip("`") for c in line.strip("|").split("|")[:4])
               for line in page.splitlines() if line.startswith("| `/")}
    assert in_docs == rows


# ---- the message dicts (pure) ---------------------------------------------------------------------
def encode(type_name: str, message: dict) -> bytes:
    return serialize_dynamic(type_name, schema_text(type_name))[type_name](message)


def decode(type_name: str, data: bytes):
    return DecoderFactory().decoder_for("cdr", _schema(type_name))(data)


def _schema(type_name: str):
    from mcap.records import Schema

    return Schema(id=1, name=type_name, encoding="ros2msg", data=schema_text(type_name).encode())


def test_base_transforms_put_base_link_at_the_map_pose_and_odom_at_the_odometry():
    pose, odom = np.array([2.0, -1.0, 0.7]), np.array([0.3, 0.4, -0.2])
    msg = decode("tf2_msgs/msg/TFMessage", encode("tf2_msgs/msg/TFMessage",
                                                  cv.tf_message(cv.base_transforms(pose, odom, 12.5))))
    (map_odom, odom_base) = msg.transforms
    assert (map_odom.header.frame_id, map_odom.child_frame_id) == ("map", "odom")
    assert (odom_base.header.frame_id, odom_base.child_frame_id) == ("odom", "base_link")
    assert (odom_base.header.stamp.sec, odom_base.header.stamp.nanosec) == (12, 500_000_000)
    base_in_map = transform_to_matrix(map_odom.transform) @ transform_to_matrix(odom_base.transform)
    np.testing.assert_allclose(se2_from_matrix_3d(base_in_map), pose, atol=1e-12)
    np.testing.assert_allclose(se2_from_matrix_3d(transform_to_matrix(odom_base.transform)), odom, atol=1e-12)
    no_odom = cv.base_transforms(pose, None, 0.0)
    np.testing.assert_allclose(no_odom[0][3], np.eye(4), atol=1e-12)


def test_costmap_cells_are_a_hundred_times_the_cost():
    cost = np.array([[0.0, 0.004, 0.5], [MAX_INFLATED_COST, LETHAL_COST, np.nan]])
    assert cv.costmap_values(cost).tolist() == [[0, 0, 50], [90, 100, 100]]
    msg = decode("nav_msgs/msg/OccupancyGrid", encode("nav_msgs/msg/OccupancyGrid",
                                                      cv.costmap_message(cost, (1.0, -2.0), 0.05, 3.0)))
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (3, 2, pytest.approx(0.05))
    assert (msg.info.origin.position.x, msg.info.origin.position.y) == (1.0, -2.0)
    assert list(msg.data) == [0, 0, 50, 90, 100, 100] and msg.header.frame_id == "map"


def test_persons_cloud_has_every_finite_keypoint_with_its_track():
    kp = np.arange(51, dtype=float).reshape(17, 3)
    kp[3] = np.nan
    persons = [Person(4, kp, np.zeros(3), 1.0), Person(9, kp + 100.0, np.zeros(3), 1.0)]
    msg = decode("sensor_msgs/msg/PointCloud2", encode("sensor_msgs/msg/PointCloud2", cv.persons_message(persons, 1.0)))
    cloud = unpack_cloud(msg, ("x", "y", "z", "track_id"))
    assert Counter(cloud["track_id"].tolist()) == {4: 16, 9: 16}
    np.testing.assert_allclose(cloud["x"][:16], np.delete(kp[:, 0], 3))


def test_path_poses_face_the_next_waypoint():
    path = cv.path_message(np.array([[0, 0], [1, 0], [1, 2]]), 0.0)
    msg = decode("nav_msgs/msg/Path", encode("nav_msgs/msg/Path", path))
    yaws = [2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses]
    np.testing.assert_allclose(yaws, [0.0, math.pi / 2, math.pi / 2], atol=1e-12)


def test_snapshot_dict_is_the_backend_snapshot_message():
    root = py_trees.composites.Sequence("root", memory=False, children=[
        py_trees.behaviours.Success("a"), py_trees.composites.Selector("sel", memory=True, children=[
            py_trees.behaviours.Failure("b"), py_trees.behaviours.Running("c")])])
    assign_ids(root)
    tree = py_trees.trees.BehaviourTree(root)
    visitor = py_trees.visitors.SnapshotVisitor()
    tree.add_visitor(visitor)
    tree.tick()
    stats = Statistics(count=3, tick_duration=0.01)
    ours = cv.behaviour_tree_message(root, visitor.visited, True, stats)
    assert ours == cv.to_plain(tree_message(root, visitor.visited, True, statistics=stats))
    parsed = parse_behaviour_tree(decode("py_trees_ros_interfaces/msg/BehaviourTree",
                                         encode("py_trees_ros_interfaces/msg/BehaviourTree", ours)))
    assert parsed.root == root.id and parsed.count == 3
    assert {n.name: n.status for n in parsed.nodes.values()} == {n.name: n.status for n in root.iterate()}
    assert [c.name for c in parsed.children(root.id)] == ["a", "sel"]


def test_markers_hold_the_scene_by_namespace():
    person = Person(2, np.tile([1.0, 2.0, 1.0], (17, 1)), np.array([0.5, 0.0, 0.0]), 0.0)
    steps = np.array([0.0, 1.0, 2.0])
    np.testing.assert_allclose(predicted_keypoints(person, steps)[:, 0], [[1.0, 2.0, 1.0], [1.5, 2.0, 1.0],
                                                                        [2.0, 2.0, 1.0]])
    intr = CameraIntrinsics.from_fov(64, 48, 60.0)
    camera = CameraView("c1", np.eye(4), intr)
    seg = frustum_segments(camera, depth=2.0)
    assert seg.shape == (16, 3) and np.allclose(seg[0], 0.0) and np.allclose(seg[1:8:2, 2], 2.0)
    obj = SceneObject("table_1", "table", np.array([1.0, 1.0, 0.3]), (1.2, 0.6, 0.7))
    arr = scene_markers(1.0, objects=[obj], truth=[obj], persons=[person], steps=steps, cameras=[camera])
    msg = decode("visualization_msgs/msg/MarkerArray", encode("visualization_msgs/msg/MarkerArray", arr))
    assert msg.markers[0].action == 3  # DELETEALL first
    by_ns = Counter(m.ns for m in msg.markers[1:])
    assert by_ns == {"furniture": 1, "furniture_truth": 1, "predicted_persons": 3, "cameras": 1}
    table = next(m for m in msg.markers if m.ns == "furniture")
    assert (table.text, table.scale.x, table.pose.position.z) == ("table_1", pytest.approx(1.2), pytest.approx(0.35))


# ---- a recording without a simulator (the ROS 2 backend's sources) --------------------------------
class _Subscriptions:
    odom = (np.array([0.5, 0.0, 0.1]), np.zeros(3), 0.0)


class _FakeRos2Robot:
    """What the recorder reads of a :class:`~anticipate.robot.ros2.backend.Ros2Robot`."""

    def __init__(self) -> None:
        self.t = 0.0
        self.subscriptions = _Subscriptions()

    def now(self) -> float:
        return self.t

    def state(self) -> RobotState:
        return RobotState(pose=np.array([1.0, 0.0, 0.1]), velocity=np.zeros(3), joint_positions={"j": 0.2},
                          ee_poses={}, stamp=self.t, pose_stamp=self.t)

    def scene_model(self) -> SceneModel:
        return SceneModel(stamp=self.t)

    def static_map(self) -> StaticMap:
        from anticipate.errors import UserError

        if self.t < 0.5:
            raise UserError("no message on /map yet")
        return StaticMap(np.zeros((4, 5), dtype=bool), 0.1, (0.0, 0.0))


@pytest.mark.parametrize("process", [True, False], ids=["writing process", "in the run's process"])
def test_a_ros2_run_records_what_it_has_at_the_configured_rates(tmp_path, process):
    robot = _FakeRos2Robot()
    from anticipate.config import Config

    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path, ros2_sources(robot, Ros2Config(), Config()), provenance={"format": "x", "seed": 3},
                            process=process)
    for k in range(41):  # 2 s at 20 Hz
        robot.t = k / 20.0
        recorder.record(robot.t)
    counts = recorder.close()
    expected = {"/clock": 21, "/tf": 41, "/odom": 41, "/joint_states": 21, "/persons/keypoints": 21,
                "/scene/markers": 5, "/map": 1, "/tf_static": 1}
    assert {k: v for k, v in counts.items() if v} == expected
    assert recorder.errors == {"/map": 10}  # tried every tick until it came
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(expected)
        assert {channels[n].topic: summary.statistics.channel_message_counts[cid]
                for cid, n in ((c.id, c.topic) for c in channels.values())} == expected
        first_map = next(m for _, _, m in reader.iter_messages(topics=["/map"]))
        assert first_map.log_time == 500_000_000
    assert read_provenance(path) == {"format": "x", "seed": 3}


# ---- a short simulated demo, read back ----------------------------------------------------------------
@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """Runs the small demo for :data:`SIM_SECONDS` and captures, whenever the recorder writes TF,
    the cost map or a snapshot, what the run had then (from the live objects)."""
    from anticipate.app.commands.demo import run_demo
    from anticipate.scenario import load_scenario

    out = tmp_path_factory.mktemp("mcap_demo")
    captured: dict[str, list] = {"/tf": [], "/local_costmap/costmap": [], "/tree/snapshots": []}
    original = McapRecorder.write

    def write(self, topic, t, message):
        s = self.sources
        if topic.name == "/tf":
            captured["/tf"].append((t, s.robot.state().pose.copy(), np.asarray(s.odom_pose(), dtype=float).copy()))
        elif topic.name == "/local_costmap/costmap":
            cm = s.costmap()
            captured[topic.name].append((t, cm.cost.copy(), cm.origin.copy(), cm.resolution))
        elif topic.name == "/tree/snapshots":
            runner = self._runner
            captured[topic.name].append((t, {n.id: (n.status, n.feedback_message, n.id in runner.snapshot.visited)
                                             for n in runner.root.iterate()}))
        original(self, topic, t, message)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(McapRecorder, "write", write)
        result = run_demo(load_scenario(SMALL), seed=0, out=out, max_time=SIM_SECONDS, on_event=None,
                          write_files=False)
    messages: dict[str, list] = {}
    with (out / "run.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, decoded, schema.name))
    return out, result, captured, messages, summary


@pytest.mark.timeout(600)
def test_every_topic_is_there_with_its_schema_and_its_count(demo_run):
    out, result, captured, messages, summary = demo_run
    assert result.report["mcap"]["errors"] == {}
    assert set(messages) == {t.name for t in TOPICS}
    for name, items in messages.items():
        assert {schema for _, _, schema in items} == {topic(name).type}, name
    times = [t for t, _, _ in messages["/tree/snapshots"]]
    span = (times[-1] - times[0]) * 1e-9
    assert span > SIM_SECONDS - 1.0
    tick_rate = 20.0
    for t in TOPICS:
        n = len(messages[t.name])
        assert summary.statistics.channel_message_counts[
            next(c.id for c in summary.channels.values() if c.topic == t.name)] == n
        if t.rate is None:
            assert n == 1, t.name
        elif t.name == "/plan":  # only while navigating
            assert 1 <= n <= math.floor(span / t.period(tick_rate) + 1e-6) + 1 + COUNT_TOLERANCE
        else:
            expected = math.floor(span / t.period(tick_rate) + 1e-6) + 1
            assert abs(n - expected) <= COUNT_TOLERANCE, (t.name, n, expected)
    ticks = [line for line in _tick_lines(out)]
    assert len(messages["/tree/snapshots"]) == len(ticks)
    meta = read_provenance(out / "run.mcap")
    assert meta["format"] == "anticipate.mcap" and meta["seed"] == 0 and meta["scenario"]["name"]


def _tick_lines(out: Path) -> list[dict]:
    from anticipate.app.runner import read_recording

    return read_recording(out / "ticks.jsonl")


@pytest.mark.timeout(600)
def test_decoded_tf_is_the_robots_pose_and_odometry_at_each_instant(demo_run):
    _, _, captured, messages, _ = demo_run
    decoded = messages["/tf"]
    assert len(decoded) == len(captured["/tf"])
    for (log_time, msg, _), (t, pose, odom) in zip(decoded, captured["/tf"], strict=True):
        assert log_time == round(t * 1e9)
        edges = {(ts.header.frame_id, ts.child_frame_id): transform_to_matrix(ts.transform) for ts in msg.transforms}
        base = edges[("map", "odom")] @ edges[("odom", "base_link")]
        np.testing.assert_allclose(se2_from_matrix_3d(base), pose, atol=1e-9)
        np.testing.assert_allclose(se2_from_matrix_3d(edges[("odom", "base_link")]), odom, atol=1e-9)
        assert ("base_link", "head_camera_optical_frame") in edges
    static = messages["/tf_static"][0][1]
    children = {ts.child_frame_id for ts in static.transforms}
    assert "base_laser_link" in children and any(c.startswith("camera_") for c in children)


@pytest.mark.timeout(600)
def test_decoded_costmap_is_the_navigators_at_each_instant(demo_run):
    _, _, captured, messages, _ = demo_run
    decoded = messages["/local_costmap/costmap"]
    assert len(decoded) == len(captured["/local_costmap/costmap"])
    lethal = 0
    for (log_time, msg, _), (t, cost, origin, resolution) in zip(decoded, captured["/local_costmap/costmap"],
                                                                  strict=True):
        assert log_time == round(t * 1e9)
        cells = np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)
        np.testing.assert_array_equal(cells, cv.costmap_values(cost))
        assert (msg.info.origin.position.x, msg.info.origin.position.y) == (origin[0], origin[1])
        assert msg.info.resolution == pytest.approx(resolution)
        lethal += int((cells == 100).sum())
    assert lethal > 0  # walls and furniture at least


@pytest.mark.timeout(600)
def test_decoded_snapshots_are_the_tree_at_each_tick_and_the_tick_recording(demo_run):
    out, _, captured, messages, _ = demo_run
    ticks = _tick_lines(out)
    names = {v: k.value for k, v in STATUS_CONSTANTS.items()}
    for (log_time, msg, _), (t, nodes), tick in zip(messages["/tree/snapshots"], captured["/tree/snapshots"],
                                                    ticks, strict=True):
        assert log_time == round(t * 1e9) and abs(tick["time"] - t) < 1e-3
        got = {uuid.UUID(bytes=bytes(b.own_id.uuid)): (b.status, b.message, b.is_active) for b in msg.behaviours}
        assert got == {i: (STATUS_CONSTANTS[s], m, a) for i, (s, m, a) in nodes.items()}
        active = Counter((b.name, names[b.status], b.message) for b in msg.behaviours if b.is_active)
        assert active == Counter(tuple(n) for n in tick["nodes"]), tick["tick"]
        parse_behaviour_tree(msg)  # one tree, consistent ids
    assert any(m.changed for _, m, _ in messages["/tree/snapshots"])
    assert messages["/tree/snapshots"][-1][1].statistics.count == len(ticks) - 1


@pytest.mark.timeout(600)
def test_rosbags_reads_the_file_and_the_latched_topics(demo_run):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability

    out, _, _, messages, _ = demo_run
    with AnyReader([out / "run.mcap"]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) == set(messages)
        for name in ("/tf_static", "/map", "/tree/snapshots"):
            assert by_topic[name].ext.offered_qos_profiles[0].durability is QosDurability.TRANSIENT_LOCAL
        grids = [reader.deserialize(raw, c.msgtype)
                 for c, _, raw in reader.messages(connections=[by_topic["/local_costmap/costmap"]])]
        odoms = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=[by_topic["/odom"]])]
    assert len(grids) == len(messages["/local_costmap/costmap"])
    for grid, (_, ours, _) in zip(grids, messages["/local_costmap/costmap"], strict=True):
        assert grid.data.tolist() == list(ours.data) and grid.info.width == ours.info.width
    for odom, (_, ours, _) in zip(odoms, messages["/odom"], strict=True):
        assert odom.pose.pose.position.x == ours.pose.pose.position.x
        assert odom.header.stamp.sec == ours.header.stamp.sec
