"""Property: a malformed message from the outside world never raises anything but MalformedMessage.

The ROS 2 backend decodes what other processes publish: the scene model (persons cloud, objects
with their JSON sidecar, the robot estimate), odometry, joint states, AMCL's pose, images, camera
info, laser scans, the map, TF, the robot description, the touchscreen, snapshots of a tree. The
messages here are the real rclpy classes filled with what their types allow but a decoder must
not trust: NaN and infinities, empty arrays, lengths that disagree with the declared sizes
(PointCloud2 data vs ``width * height * point_step``, fields missing, twice or beyond the point,
Image ``step`` and encodings, JointState names vs positions), zero and huge quaternions, unknown
frame ids, negative and huge stamps, JSON of any shape and depth.

The contract, per decoder (their docstrings say the same):

- a parser (:mod:`~anticipate.robot.ros2.messages`, :mod:`~anticipate.robot.ros2.sensor_messages`,
  :mod:`~anticipate.robot.ros2.scene_codec`, ``parse_behaviour_tree``, ``parse_touchscreen``)
  returns a value whose numbers are finite (NaN only where the format means "none": a missing
  keypoint, an invalid depth) or raises :class:`~anticipate.robot.ros2.messages.MalformedMessage`;
- ``apply_tf_message`` never raises: it skips the refused transforms and says which; a TF lookup
  gives a finite pose or raises :class:`~anticipate.robot.ros2.tf_buffer.TfError`;
- a subscription's handler (:class:`~anticipate.robot.ros2.state.StateSubscriptions`,
  :class:`~anticipate.robot.ros2.robot_frames.RobotFrames`, the AMCL re-seed relay the sensor
  network node runs) raises only ``MalformedMessage``, which its guard counts and warns about
  (the message is dropped, the previous value kept), and what the backend reads afterwards
  (pose, staleness, scene model, RGB-D frame, state) never raises.

No DDS: the handlers are reached through a stand-in for the node that records what is
subscribed (:class:`_Graphless`).

Budget: ``max_examples`` below keep this module near 15 s on a loaded 2-core machine; derandomized,
so every run tries the same messages.
"""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import py_trees
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseArray,
    PoseStamped,
    PoseWithCovarianceStamped,
    Quaternion,
    TransformStamped,
)
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import OccupancyGrid, Odometry
from py_trees_ros_interfaces.msg import BehaviourTree
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from sensor_msgs.msg import LaserScan as LaserScanMsg
from std_msgs.msg import Header, String
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from unique_identifier_msgs.msg import UUID

from anticipate.config import Config
from anticipate.robot import models
from anticipate.robot.interface import CameraIntrinsics
from anticipate.robot.ros2 import messages as m
from anticipate.robot.ros2 import scene_codec as sc
from anticipate.robot.ros2 import sensor_messages as sm
from anticipate.robot.ros2 import snapshot_messages as snap
from anticipate.robot.ros2 import tf_messages as tm
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.initial_pose_relay import InitialPoseRelay
from anticipate.robot.ros2.messages import MalformedMessage
from anticipate.robot.ros2.state import StateSubscriptions, parse_touchscreen
from anticipate.robot.ros2.tf_buffer import TfBuffer, TfError
from anticipate.scene import ObjectClass, Person, RobotModelState, SceneObject, StaticMap


def _examples(n: int) -> settings:
    """The settings of every test here, with ``n`` examples (derandomized, no deadline)."""
    return settings(derandomize=True, deadline=None, database=None, max_examples=n,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _decoded(fn, *args, **kwargs) -> Any:
    """``fn``'s value, or None when it raised MalformedMessage (any other exception fails the test)."""
    try:
        return fn(*args, **kwargs)
    except MalformedMessage:
        return None


def _finite(*values: Any) -> None:
    for value in values:
        assert np.all(np.isfinite(np.asarray(value, dtype=float))), value


# ---- fields ---------------------------------------------------------------------------------------

ROS = Ros2Config()
_FLOATS = st.one_of(st.floats(), st.sampled_from([0.0, 1.0, -1.0, 0.5, 1e308, -1e308, 5e-324, math.nan, math.inf]))
_FRAMES = st.sampled_from(["map", "/map", "odom", "base_link", ROS.frames.camera, "", "unknown", "a\nb",
                           "\U0001f642", "//map"])
_STAMPS = st.builds(Time, sec=st.sampled_from([0, 1, 12, -1, -(2**31), 2**31 - 1]) | st.integers(-(2**31), 2**31 - 1),
                    nanosec=st.sampled_from([0, 999_999_999, 10**9, 2**32 - 1]) | st.integers(0, 2**32 - 1))
_HEADERS = st.builds(Header, frame_id=_FRAMES, stamp=_STAMPS)
_QUATERNIONS = st.one_of(st.builds(Quaternion, x=_FLOATS, y=_FLOATS, z=_FLOATS, w=_FLOATS),
                         st.sampled_from([Quaternion(x=0.0, y=0.0, z=0.0, w=0.0), Quaternion(),
                                          Quaternion(x=0.0, y=0.0, z=0.7071, w=0.7071)]))
_POSES = st.builds(lambda x, y, z, q: Pose(position=Point(x=x, y=y, z=z), orientation=q),
                   _FLOATS, _FLOATS, _FLOATS, _QUATERNIONS)
_JOINTS = [*ROS.joints.arms["left"], "gripper_left_left_finger_joint", "head_1_joint", "", "nope"]


# ---- poses, odometry, joints ------------------------------------------------------------------


@_examples(100)
@given(_HEADERS, _POSES, st.lists(_FLOATS, min_size=36, max_size=36), _FRAMES, st.tuples(_FLOATS, _FLOATS, _FLOATS))
def test_pose_and_odometry_messages_decode_or_raise_malformed(header, pose, covariance, child, twist):
    msg = PoseWithCovarianceStamped(header=header)
    msg.pose.pose, msg.pose.covariance = pose, covariance
    for frame in ("map", None):
        got = _decoded(m.parse_pose_with_covariance, msg, frame)
        if got is not None:
            _finite(got[0], got[1], got[2])
        got = _decoded(m.parse_pose_stamped, PoseStamped(header=header, pose=pose), frame)
        if got is not None:
            _finite(*got)
    estimate = _decoded(sc.decode_robot_estimate, msg)
    if estimate is not None:
        _finite(estimate.pose, estimate.covariance)
    odom = Odometry(header=header, child_frame_id=child)
    odom.pose.pose = pose
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.angular.z = twist
    for frames in (("odom", "base_link"), (None, None)):
        got = _decoded(m.parse_odometry, odom, *frames)
        if got is not None:
            _finite(*got)
    got = _decoded(m.parse_twist, odom.twist.twist)
    if got is not None:
        _finite(got)


@_examples(150)
@given(_HEADERS, st.lists(st.sampled_from(_JOINTS), max_size=5), st.lists(_FLOATS, max_size=6),
       st.lists(_FLOATS, max_size=6), st.lists(st.tuples(st.lists(_FLOATS, max_size=4), _STAMPS), max_size=3))
def test_joint_messages_decode_or_raise_malformed(header, names, positions, velocities, points):
    got = _decoded(m.parse_joint_state, JointState(header=header, name=names, position=positions,
                                                   velocity=velocities, effort=positions))
    if got is not None:
        _finite(list(got[0].values()), list(got[1].values()), got[2])
    trajectory = JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=p, time_from_start=Duration(sec=t.sec, nanosec=t.nanosec)) for p, t in points])
    got = _decoded(m.parse_joint_trajectory, trajectory)
    if got is not None:
        _finite(got[1], got[2])


# ---- the scene model ------------------------------------------------------------------------------


def _person(track_id: int) -> Person:
    keypoints = np.random.default_rng(track_id).normal(size=(17, 3)) + [2.0, 1.0, 1.0]
    keypoints[3] = np.nan
    return Person(track_id=track_id, keypoints=keypoints, velocity=np.ones(3), stamp=1.0,
                  velocity_cov=np.eye(3) * 0.1, position_cov=np.eye(3) * 0.01)


PERSONS = sc.encode_persons([_person(1), _person(7)], 3.0)
_CLOUD_EDITS = st.lists(st.tuples(
    st.sampled_from(["drop", "datatype", "count", "offset", "name", "twice", "width", "height", "point_step",
                     "row_step", "cut", "random", "bigendian", "frame"]),
    st.integers(0, 15), st.sampled_from([0, 1, 2, 3, 9, 11, 38, 40, 41, 80, 1000, 2**31, 2**32 - 1]),
    st.binary(max_size=120), _FRAMES), max_size=4)


def _edited_cloud(edits: list[tuple]) -> PointCloud2:
    """The persons cloud with its layout, sizes or data edited."""
    fields = [PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count) for f in PERSONS.fields]
    msg = PointCloud2(header=Header(frame_id="map", stamp=PERSONS.header.stamp), height=PERSONS.height,
                      width=PERSONS.width, is_bigendian=False, point_step=PERSONS.point_step,
                      row_step=PERSONS.row_step, data=bytes(PERSONS.data), is_dense=True)
    for kind, i, number, data, frame in edits:
        field = fields[i % len(fields)] if fields else None
        if kind == "drop" and fields:
            fields.pop(i % len(fields))
        elif kind == "twice" and field is not None:
            fields.append(field)
        elif kind in ("datatype", "count", "offset") and field is not None:
            setattr(field, kind, number % 256 if kind == "datatype" else number)
        elif kind == "name" and field is not None:
            field.name = ["", "x", "track_id", "keypoint", "\u00e9", "a b"][i % 6]
        elif kind in ("width", "height", "point_step", "row_step"):
            setattr(msg, kind, number)
        elif kind == "cut":
            msg.data = bytes(msg.data)[: len(msg.data) * i // 16]
        elif kind == "random":
            msg.data = data
        elif kind == "bigendian":
            msg.is_bigendian = True
        elif kind == "frame":
            msg.header.frame_id = frame
    msg.fields = fields
    return msg


@_examples(300)
@given(_CLOUD_EDITS)
@example([("count", 0, 2, b"", "map")])  # x of two values per point
@example([("count", 7, 3, b"", "map")])  # pos_var of three
@example([("twice", 2, 0, b"", "map"), ("width", 0, 0, b"", "map")])  # an empty cloud with z twice
def test_clouds_decode_or_raise_malformed(edits):
    msg = _edited_cloud(edits)
    _decoded(sm.unpack_cloud, msg)
    xyz = _decoded(sm.cloud_to_xyz, msg)
    if xyz is not None:
        assert xyz.ndim == 2 and xyz.shape[1] == 3
        _finite(xyz)
    for frame in ("map", None):
        persons = _decoded(sc.decode_persons, msg, frame_id=frame)
        for person in persons or ():
            rows = np.isfinite(person.keypoints).all(axis=1)
            assert person.keypoints.shape == (17, 3) and rows.any()
            assert np.isnan(person.keypoints[~rows]).all()  # a keypoint is there or NaN, never half
            _finite(person.velocity, person.position_cov, person.velocity_cov, person.track_id)


OBJECTS = [SceneObject("table_1", ObjectClass.TABLE, np.array([1.0, 2.0, 0.3]), (1.6, 0.8, 0.75), stamp=2.0, mesh="m"),
           SceneObject("chair_1", ObjectClass.CHAIR, np.array([3.0, 2.0, 0.3]), (0.5, 0.5, 0.9), stamp=2.0,
                       confidence=0.5)]
POSES, SIDECAR = sc.encode_objects(OBJECTS, 2.0)
_JSON_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.integers(-(10**30), 10**30), _FLOATS,
                          st.text(max_size=4), st.sampled_from(["table", "chair", "", [], {}]))
_JSON = st.recursive(_JSON_SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                            st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                     max_leaves=8)
_RAW_JSON = ["", "{", "null", "[]", "{}", "1e400", "NaN", "Infinity", "[" * 100_000, '{"a": ' * 50_000,
             '{"stamp": {"sec": 1e400, "nanosec": 0}, "frame_id": "map", "objects": []}',
             '{"stamp": {"sec": 2, "nanosec": 0}, "frame_id": "map", "objects": [' + "1" * 5000 + "]}"]


def _json_paths(doc: Any, path: tuple = ()) -> list[tuple]:
    out = [path]
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        out += _json_paths(value, (*path, key))
    return out


@st.composite
def _sidecars(draw) -> str:
    """The objects' sidecar with values replaced or deleted at any depth, or raw text."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.sampled_from(_RAW_JSON))
    doc = json.loads(SIDECAR.data)
    for _ in range(draw(st.integers(0, 3))):
        paths = _json_paths(doc)
        path = paths[draw(st.integers(0, len(paths) - 1))]
        value = draw(_JSON)
        if not path:
            doc = value
            continue
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.booleans()) and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = value
    return json.dumps(doc)


@_examples(200)
@given(_sidecars(), st.lists(_POSES, max_size=3) | st.none(), _HEADERS | st.none())
def test_objects_and_their_sidecar_decode_or_raise_malformed(text, poses, header):
    msg = PoseArray(header=POSES.header if header is None else header,
                    poses=list(POSES.poses) if poses is None else poses)
    meta = String(data=text)
    for frame in ("map", None):
        for obj in _decoded(sc.decode_objects, msg, meta, frame) or ():
            assert isinstance(obj.object_id, str) and isinstance(obj.mesh, str) and 0.0 <= obj.confidence <= 1.0
            _finite(obj.pose, obj.size, obj.covariance, obj.stamp)
    for order in ((msg, meta), (meta, msg)):
        assembler = sc.SceneAssembler()
        assembler.on_objects(PoseArray(header=POSES.header, poses=list(POSES.poses)))
        assembler.on_objects_meta(SIDECAR)
        before = [o.object_id for o in assembler.objects]
        for part in order:
            _decoded(assembler.on_objects if isinstance(part, PoseArray) else assembler.on_objects_meta, part)
        model = assembler.scene_model()
        assert len(model.objects) in (0, len(before), len(msg.poses))  # the old objects, or the new ones whole


@_examples(100)
@given(st.one_of(_sidecars(), st.sampled_from(['{"table": "table_1", "side": 1}', '{"table": "t", "side": true}',
                                               '{"table": 3, "side": -1}', '{"side": 1}'])))
def test_touchscreen_entries_decode_or_raise_malformed(text):
    entry = _decoded(parse_touchscreen, text)
    assert entry is None or (isinstance(entry["table"], str) and entry["side"] in (1, -1))


# ---- sensors --------------------------------------------------------------------------------------

_ENCODINGS = ["rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8UC1", "8UC3", "32FC1", "16UC1", "mono16", "32SC1", "",
              "jpeg", "64FC1", "RGB8"]


@_examples(200)
@given(st.sampled_from(_ENCODINGS), st.integers(0, 5), st.integers(0, 5),
       st.sampled_from([None, 0, 1, 3, 4, 12, 24, 2**32 - 1]), st.binary(max_size=200) | st.none(), st.booleans(),
       st.lists(_FLOATS, min_size=9, max_size=9), st.sampled_from([0, 1, 5, 640, 2**32 - 1]))
def test_images_and_camera_info_decode_or_raise_malformed(encoding, height, width, step, data, bigendian, k, side):
    image = Image(height=height, width=width, encoding=encoding, is_bigendian=bigendian)
    channels, size = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "8UC3": 3}.get(encoding, 1), \
        {"32FC1": 4, "32SC1": 4, "16UC1": 2, "mono16": 2}.get(encoding, 1)
    image.step = width * channels * size if step is None else step
    image.data = data if data is not None else bytes(image.step * height) if image.step < 1000 else b""
    _decoded(sm.image_to_numpy, image)
    rgb = _decoded(sm.image_to_rgb, image)
    if rgb is not None:
        assert rgb.dtype == np.uint8 and rgb.shape == (height, width, 3)
    depth = _decoded(sm.image_to_depth, image)
    if depth is not None:
        assert depth.shape == (height, width) and not np.any(depth <= 0.0)  # NaN where invalid
    intrinsics = _decoded(sm.camera_info_to_intrinsics, CameraInfo(k=k, width=side, height=side))
    if intrinsics is not None:
        _finite(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy)


@_examples(100)
@given(_HEADERS, st.tuples(_FLOATS, _FLOATS, _FLOATS, _FLOATS), st.lists(_FLOATS, max_size=6),
       st.integers(0, 4), st.integers(0, 4), _FLOATS, _POSES, st.lists(st.integers(-128, 127), max_size=20))
def test_laser_scans_and_maps_decode_or_raise_malformed(header, angles, ranges, height, width, resolution, origin,
                                                        cells):
    scan = LaserScanMsg(header=header, angle_min=angles[0], angle_max=angles[0], angle_increment=angles[1],
                        range_min=angles[2], range_max=angles[3])
    scan.ranges = ranges
    got = _decoded(sm.msg_to_laser_scan, scan, (0.0, 0.0, 0.0))
    if got is not None:
        assert not np.any(np.isnan(got.ranges))  # no return: inf
        _finite(got.angle_min, got.angle_increment)
    grid = OccupancyGrid(header=header)
    grid.info.height, grid.info.width, grid.info.resolution, grid.info.origin = height, width, resolution, origin
    grid.data = cells
    got = _decoded(sm.grid_to_static_map, grid)
    if got is not None:
        assert got.occupancy.shape == (height, width)
        _finite(got.resolution, got.origin)


# ---- TF and snapshots -----------------------------------------------------------------------------

_TRANSFORMS = st.lists(st.tuples(_FRAMES, _FRAMES, _STAMPS, _FLOATS, _FLOATS, _FLOATS, _QUATERNIONS), max_size=6)


def _tf_message(transforms: list[tuple]) -> TFMessage:
    msg = TFMessage()
    for parent, child, stamp, x, y, z, rotation in transforms:
        ts = TransformStamped(child_frame_id=child)
        ts.header.frame_id, ts.header.stamp = parent, stamp
        ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = x, y, z
        ts.transform.rotation = rotation
        msg.transforms.append(ts)
    return msg


@_examples(120)
@given(_TRANSFORMS, _TRANSFORMS, st.lists(st.tuples(_FRAMES, _FRAMES, _FLOATS | st.none()), max_size=4))
@example([("map", "base_link", Time(), 1e308, 0.0, 0.0, Quaternion()),  # composed: beyond a float
          ("base_link", "odom", Time(), 1e308, 0.0, 0.0, Quaternion())], [], [("map", "odom", None)])
def test_tf_messages_apply_what_they_can_and_lookups_stay_finite(static, dynamic, lookups):
    buffer = TfBuffer()
    tm.apply_tf_message(buffer, _tf_message(static), static=True)
    tm.apply_tf_message(buffer, _tf_message(dynamic), static=False)
    tm.apply_tf_message(buffer, _tf_message(static), static=False)  # dynamic on a static edge: refused
    for target, source, time in lookups:
        try:
            _finite(buffer.lookup(target.lstrip("/"), source.lstrip("/"), time))
        except TfError:
            pass
        try:
            latest = buffer.latest_common_time(target, source)
        except TfError:
            continue
        assert latest is None or math.isfinite(latest)


def _snapshot() -> BehaviourTree:
    root = py_trees.composites.Sequence("Root", memory=True, children=[
        py_trees.composites.Selector("Choose", memory=False, children=[
            py_trees.behaviours.Failure("No"), py_trees.behaviours.Running("Busy")]),
        py_trees.decorators.Inverter("Not", child=py_trees.behaviours.Success("Yes"))])
    root.tick_once()
    return snap.tree_message(root, {n.id for n in root.iterate()}, True)


SNAPSHOT = _snapshot()
_UUIDS = st.one_of(st.sampled_from([b.own_id for b in SNAPSHOT.behaviours]), st.just(UUID()),
                   st.binary(min_size=16, max_size=16).map(lambda b: UUID(uuid=list(b))))


@_examples(200)
@given(st.lists(st.tuples(st.sampled_from(["own_id", "parent_id", "tip_id", "child", "children", "status", "drop",
                                           "twice", "reorder"]),
                          st.integers(0, 10), _UUIDS, st.integers(0, 255)), max_size=4))
@example([("children", 1, UUID(), 0),  # "No" and "Busy" each other's parent, not under the root
          ("parent_id", 2, SNAPSHOT.behaviours[3].own_id, 0), ("parent_id", 3, SNAPSHOT.behaviours[2].own_id, 0),
          ("child", 2, SNAPSHOT.behaviours[3].own_id, 0), ("child", 3, SNAPSHOT.behaviours[2].own_id, 0)])
def test_snapshots_read_back_as_one_tree_or_raise_malformed(edits):
    behaviours = [type(b)() for b in SNAPSHOT.behaviours]
    for copy, b in zip(behaviours, SNAPSHOT.behaviours, strict=True):
        for name in b.get_fields_and_field_types():
            setattr(copy, name, getattr(b, name))
    for kind, i, value, number in edits:
        if not behaviours:
            break
        b = behaviours[i % len(behaviours)]
        if kind in ("own_id", "parent_id", "tip_id"):
            setattr(b, kind, value)
        elif kind == "child":
            b.child_ids = [*b.child_ids, value]
        elif kind == "children":
            b.child_ids = list(reversed(b.child_ids))[: number % 3]
        elif kind == "status":
            b.status = number
        elif kind == "drop":
            behaviours.pop(i % len(behaviours))
        elif kind == "twice":
            behaviours.append(b)
        elif kind == "reorder":
            behaviours.insert(0, behaviours.pop(i % len(behaviours)))
    tree = _decoded(snap.parse_behaviour_tree, BehaviourTree(behaviours=behaviours, statistics=SNAPSHOT.statistics))
    if tree is not None:  # one tree: every node under the root, each parent listing its children once
        seen, stack = [], [tree.root]
        while stack:
            seen.append(stack.pop())
            stack.extend(tree.nodes[seen[-1]].children)
        assert sorted(seen) == sorted(tree.nodes)


# ---- subscriptions --------------------------------------------------------------------------------


class _Graphless:
    """Stands in for a node: records each subscription's callback by topic; publishes nowhere."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Any] = {}
        self.published: list[Any] = []

    def create_subscription(self, msg_type, topic, callback, qos):
        self.callbacks[topic] = callback

    def create_publisher(self, msg_type, topic, qos):
        return SimpleNamespace(publish=self.published.append)

    def get_logger(self):
        return SimpleNamespace(warning=lambda *args, **kwargs: None)


URDF = (Path(models.__file__).parent / "tiago.urdf").read_text()
_T = ROS.topics
_INTRINSICS = CameraIntrinsics(4, 3, 3.0, 3.0, 2.0, 1.5)


def _pose_cov(header: Header, pose: Pose, covariance: list[float] | None = None) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped(header=header)
    msg.pose.pose = pose
    if covariance is not None:
        msg.pose.covariance = covariance
    return msg


def _odometry(header: Header, child: str, pose: Pose) -> Odometry:
    msg = Odometry(header=header, child_frame_id=child)
    msg.pose.pose = pose
    return msg


def _grid(height: int, width: int, cells: list[int]) -> OccupancyGrid:
    msg = OccupancyGrid(header=Header(frame_id="map"), data=cells)
    msg.info.height, msg.info.width, msg.info.resolution = height, width, 0.1
    return msg


def _messages() -> st.SearchStrategy[tuple[str, Any]]:
    """``(topic, message)`` of every state topic: a valid one, one whose fields are random or one
    edited as the tests above edit them."""
    pose_cov = st.builds(_pose_cov, _HEADERS | st.just(Header(frame_id="map")), _POSES,
                         st.lists(_FLOATS, min_size=36, max_size=36))
    odom = st.builds(_odometry, _HEADERS | st.just(Header(frame_id="odom")), st.sampled_from(["base_link", "", "x"]),
                     _POSES)
    valid_odom = st.builds(lambda t, x: m.make_odometry((x, 0.0, 0.1), (0.1, 0.0, 0.0), t), st.floats(0, 5),
                           st.floats(-3, 3))
    valid_fix = st.builds(lambda t: m.make_pose_with_covariance((1.0, 2.0, 0.3), np.eye(3), "map", t), st.floats(0, 5))
    joints = st.builds(lambda h, n, p: JointState(header=h, name=n, position=p), _HEADERS,
                       st.lists(st.sampled_from(_JOINTS), max_size=4), st.lists(_FLOATS, max_size=4))
    valid_joints = st.builds(lambda t, q: m.make_joint_state({n: q for n in _JOINTS[:9]}, t), st.floats(0, 5),
                             st.floats(-1, 1))
    images = st.builds(lambda e, h, w, s, d: Image(encoding=e, height=h, width=w, step=s, data=d,
                                                   header=Header(frame_id=ROS.frames.camera)),
                       st.sampled_from(_ENCODINGS), st.integers(0, 3), st.integers(0, 4), st.integers(0, 20),
                       st.binary(max_size=60))
    valid_rgb = st.builds(lambda t: sm.numpy_to_image(np.zeros((3, 4, 3), np.uint8), "rgb8", ROS.frames.camera, t),
                          st.sampled_from([1.0, 1.01, 2.0]))
    valid_depth = st.builds(lambda t: sm.depth_to_image(np.ones((3, 4)), ROS.frames.camera, t),
                            st.sampled_from([1.0, 1.01, 2.0]))
    info = st.builds(lambda k, s: CameraInfo(k=k, width=s, height=s), st.lists(_FLOATS, min_size=9, max_size=9),
                     st.integers(0, 5)) | st.just(sm.intrinsics_to_camera_info(_INTRINSICS, ROS.frames.camera, 1.0))
    scan = st.builds(lambda a, b, r: LaserScanMsg(angle_min=a, angle_increment=b, range_max=10.0, ranges=r),
                     _FLOATS, _FLOATS, st.lists(_FLOATS, max_size=4))
    grid = st.builds(_grid, st.integers(0, 3), st.integers(0, 3), st.lists(st.integers(-1, 100), max_size=9)) \
        | st.just(sm.static_map_to_grid(StaticMap(np.zeros((3, 3), bool), 0.1, (0.0, 0.0)), "map", 0.0))
    description = st.builds(lambda i, j, s: String(data=URDF[:i] + s + URDF[j:]), st.integers(0, len(URDF)),
                            st.integers(0, len(URDF)),
                            st.sampled_from(["", "nan", "abc", "<joint/>", "<robot>", "\x00", "<!ENTITY a 'b'>"]))
    robot = st.builds(lambda t: sc.encode_robot_estimate(RobotModelState(np.array([1.0, 2.0, 0.0]), np.zeros(3), t)),
                      st.floats(0, 5))
    return st.one_of(
        st.tuples(st.just(_T.joint_states), joints | valid_joints),
        st.tuples(st.just(_T.odom), odom | valid_odom),
        st.tuples(st.just(_T.map_pose), pose_cov | valid_fix),
        st.tuples(st.just(_T.robot_estimate), pose_cov | robot),
        st.tuples(st.just(_T.persons), _CLOUD_EDITS.map(_edited_cloud)),
        st.tuples(st.just(_T.objects), st.builds(lambda p, h: PoseArray(header=h or POSES.header, poses=p),
                                                 st.lists(_POSES, max_size=2), _HEADERS | st.none())),
        st.tuples(st.just(_T.objects_meta), _sidecars().map(lambda text: String(data=text))),
        st.tuples(st.sampled_from([_T.rgb, _T.depth]), images | valid_rgb | valid_depth),
        st.tuples(st.just(_T.camera_info), info),
        st.tuples(st.just(_T.scan), scan),
        st.tuples(st.just(_T.map), grid),
        st.tuples(st.sampled_from([_T.tf, _T.tf_static]), _TRANSFORMS.map(_tf_message)),
        st.tuples(st.just(_T.robot_description), description),
        st.tuples(st.just(_T.touchscreen), _sidecars().map(lambda text: String(data=text))),
    )


@_examples(150)
@given(st.lists(_messages(), min_size=1, max_size=8))
def test_state_subscriptions_drop_malformed_messages_and_keep_reading(messages):
    node, warnings = _Graphless(), []
    state = StateSubscriptions(node, Config(), ROS, threading.RLock(), lambda key, text: warnings.append(text),
                               lambda: 10.0)
    state._guarded = lambda topic, handler: handler  # the handlers bare: only MalformedMessage may leave them
    state.subscribe()
    arm = ROS.joints.arms["left"]
    for topic, msg in messages:
        _decoded(node.callbacks[topic], msg)
        state.map_pose()
        state.is_stale()
        state.scene_model()
        state.rgbd()
        state.joints_stalled(arm)
        if not state.missing_topics():
            robot = state.robot_state(None)
            _finite(robot.pose, robot.velocity)


@_examples(100)
@given(st.lists(st.one_of(
    st.tuples(st.just(_T.odom), st.builds(lambda t, x, frame: m.make_odometry((x, 0.0, 0.0), (0.0, 0.0, 0.0), t,
                                                                               frame_id=frame),
                                           _FLOATS, _FLOATS, st.sampled_from(["odom", "map"]))),
    st.tuples(st.sampled_from([_T.map_pose, _T.robot_estimate]),
              st.builds(lambda t, x, y, q: _pose_cov(Header(frame_id="map", stamp=t),
                                                     Pose(position=Point(x=x, y=y), orientation=q)),
                        _STAMPS, _FLOATS, _FLOATS, _QUATERNIONS))), min_size=1, max_size=10))
def test_the_sensor_network_relay_drops_malformed_messages(messages):
    """The AMCL re-seed relay the sensor network node runs: its guard catches MalformedMessage
    only, so any other exception would leave its callbacks here."""
    node = _Graphless()
    relay = InitialPoseRelay(node, ROS)
    for topic, msg in messages:
        node.callbacks[topic](msg)
    for judgement in relay.judged:
        _finite(judgement.distance, judgement.yaw)
