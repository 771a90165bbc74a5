"""The TF buffer and its TFMessage conversions (no DDS: messages are built and read in process)."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from anticipate.robot.ros2 import tf_messages as tfm
from anticipate.robot.ros2.messages import stamp_to_sec
from anticipate.robot.ros2.tf_buffer import (
    ConnectivityError,
    CycleError,
    ExtrapolationError,
    FrameConflictError,
    TfBuffer,
    TfError,
    UnknownFrameError,
)
from anticipate.se3 import pose_matrix


def _planar(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    return pose_matrix((x, y, z), (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)))


def _yaw(t: np.ndarray) -> float:
    return math.atan2(t[1, 0], t[0, 0])


CAMERA = pose_matrix((0.1, 0.0, 1.2), (0.5, -0.5, 0.5, -0.5))  # head_camera in base_link, static


def _robot(buffer: TfBuffer) -> TfBuffer:
    """map -> odom (localization, 1 Hz), odom -> base_link (odometry, 10 Hz), base_link ->
    head_camera (static)."""
    for k in range(6):
        buffer.set_transform("map", "odom", float(k), _planar(0.5, 0.0, 0.0))
    for k in range(51):
        t = 0.1 * k
        buffer.set_transform("odom", "base_link", t, _planar(t, 0.0, 0.2 * t))
    buffer.set_transform("base_link", "head_camera", 0.0, CAMERA, static=True)
    return buffer


# ---- interpolation --------------------------------------------------------------------------
def test_dynamic_edge_interpolates_halfway_and_is_exact_at_the_stamps():
    buf = TfBuffer()
    t0, t1 = _planar(0.0, 0.0, 0.0), _planar(2.0, 1.0, 0.5 * math.pi, z=0.4)
    buf.set_transform("odom", "base_link", 10.0, t0)
    buf.set_transform("odom", "base_link", 12.0, t1)
    mid = buf.lookup("odom", "base_link", 11.0)
    assert np.allclose(mid[:3, 3], [1.0, 0.5, 0.2])
    assert _yaw(mid) == pytest.approx(0.25 * math.pi)
    quarter = buf.lookup("odom", "base_link", 10.5)
    assert _yaw(quarter) == pytest.approx(0.125 * math.pi)
    assert np.array_equal(buf.lookup("odom", "base_link", 10.0), t0)
    assert np.array_equal(buf.lookup("odom", "base_link", 12.0), t1)


def test_the_inverse_lookup_is_the_inverse_matrix():
    buf = _robot(TfBuffer())
    forward = buf.lookup("map", "head_camera", 2.35)
    backward = buf.lookup("head_camera", "map", 2.35)
    assert np.allclose(forward @ backward, np.eye(4), atol=1e-12)
    assert np.array_equal(buf.lookup("odom", "odom", 3.0), np.eye(4))


# ---- a chain of three frames, static and dynamic mixed --------------------------------------
def test_chain_map_odom_base_link_head_camera():
    buf = _robot(TfBuffer())
    t = 2.35
    expected = _planar(0.5, 0.0, 0.0) @ _planar(t, 0.0, 0.2 * t) @ CAMERA
    got = buf.lookup("map", "head_camera", t)
    assert np.allclose(got, expected, atol=1e-12)
    # a point one metre ahead of the camera's optical axis (z) lands where the chain puts it
    ahead = got @ [0.0, 0.0, 1.0, 1.0]
    assert np.allclose(ahead, expected @ [0.0, 0.0, 1.0, 1.0])


def test_a_static_sensor_frame_follows_the_moving_base():
    buf = _robot(TfBuffer())
    early, late = buf.lookup("odom", "head_camera", 1.0), buf.lookup("odom", "head_camera", 4.0)
    assert np.allclose(early[:3, 3] - late[:3, 3], [1.0 + 0.1 * math.cos(0.2) - 4.0 - 0.1 * math.cos(0.8),
                                                    0.1 * math.sin(0.2) - 0.1 * math.sin(0.8), 0.0])
    assert np.allclose(buf.lookup("base_link", "head_camera", 1.0), CAMERA)
    assert np.allclose(buf.lookup("base_link", "head_camera", 1e6), CAMERA)  # static: every time


def test_a_lookup_between_siblings_goes_through_their_common_ancestor():
    buf = TfBuffer()
    buf.set_transform("base_link", "arm_left_tool_link", 0.0, _planar(0.3, 0.4, 0.0, z=1.0), static=True)
    buf.set_transform("base_link", "arm_right_tool_link", 0.0, _planar(0.3, -0.4, 0.0, z=1.0), static=True)
    left_in_right = buf.lookup("arm_right_tool_link", "arm_left_tool_link")
    assert np.allclose(left_in_right[:3, 3], [0.0, 0.8, 0.0])


# ---- time=None: the latest common time ------------------------------------------------------
def test_lookup_without_time_uses_the_latest_time_every_edge_knows():
    buf = _robot(TfBuffer())  # map -> odom known until 5.0, odom -> base_link until 5.0
    buf.set_transform("map", "odom", 6.0, _planar(0.7, 0.0, 0.0))
    assert buf.latest_common_time("map", "head_camera") == 5.0
    assert np.allclose(buf.lookup("map", "head_camera"), buf.lookup("map", "head_camera", 5.0))
    assert buf.latest_common_time("odom", "base_link") == 5.0
    assert buf.latest_common_time("map", "odom") == 6.0
    assert buf.latest_common_time("base_link", "head_camera") is None  # static only
    assert np.allclose(buf.lookup("base_link", "head_camera"), CAMERA)


def test_lookup_without_time_refuses_edges_whose_intervals_do_not_overlap():
    buf = TfBuffer()
    buf.set_transform("map", "odom", 1.0, np.eye(4))
    buf.set_transform("map", "odom", 2.0, np.eye(4))
    buf.set_transform("odom", "base_link", 3.0, np.eye(4))
    with pytest.raises(ExtrapolationError, match="no common time.*2.000.*3.000"):
        buf.lookup("map", "base_link")
    assert not buf.can_transform("map", "base_link")


# ---- refusals --------------------------------------------------------------------------------
def test_extrapolation_into_the_past_and_the_future_is_refused_with_the_interval():
    buf = _robot(TfBuffer())
    buf.set_transform("map", "odom", 6.0, _planar(0.5, 0.0, 0.0))  # localization ahead of odometry
    with pytest.raises(ExtrapolationError, match=r"into the future.*'base_link' in 'odom'.*0\.000 to 5\.000"):
        buf.lookup("map", "head_camera", 5.2)
    with pytest.raises(ExtrapolationError, match=r"into the past.*0\.000 to 6\.000"):
        buf.lookup("map", "head_camera", -0.1)
    assert buf.can_transform("map", "head_camera", 5.0)
    assert not buf.can_transform("map", "head_camera", 5.2)
    assert issubclass(ExtrapolationError, TfError) and issubclass(TfError, LookupError)


def test_a_single_dynamic_transform_holds_only_at_its_stamp():
    buf = TfBuffer()
    buf.set_transform("odom", "base_link", 3.0, _planar(1.0, 0.0, 0.0))
    assert np.allclose(buf.lookup("odom", "base_link", 3.0), _planar(1.0, 0.0, 0.0))
    with pytest.raises(ExtrapolationError, match="future"):
        buf.lookup("odom", "base_link", 3.001)


def test_unknown_frames_and_disconnected_trees_are_named():
    buf = _robot(TfBuffer())
    buf.set_transform("world", "lab_camera_1", 0.0, np.eye(4), static=True)
    with pytest.raises(UnknownFrameError, match="'gripper'"):
        buf.lookup("map", "gripper", 1.0)
    with pytest.raises(UnknownFrameError, match="'nowhere'"):
        buf.lookup("nowhere", "base_link", 1.0)
    with pytest.raises(ConnectivityError, match=r"'lab_camera_1' \(tree of 'world'\).*'base_link' \(tree of 'map'\)"):
        buf.lookup("base_link", "lab_camera_1", 1.0)
    assert not buf.can_transform("base_link", "lab_camera_1", 1.0)
    with pytest.raises(UnknownFrameError):
        buf.parent("gripper")
    assert buf.parent("base_link") == "odom" and buf.parent("map") is None
    for k in range(20):  # a robot's many frames: the message names a few and the count
        buf.set_transform("base_link", f"link_{k:02d}", 0.0, np.eye(4), static=True)
    with pytest.raises(UnknownFrameError, match=r"\(known: base_link, head_camera, lab_camera_1, link_00, "
                                                r"link_01, link_02, link_03, link_04, \.\.\. \(26 in all\)\)"):
        buf.lookup("map", "gripper", 1.0)


def test_cycles_second_parents_and_dynamic_on_static_are_refused_when_set():
    buf = _robot(TfBuffer())
    with pytest.raises(CycleError, match="'map'"):
        buf.set_transform("head_camera", "map", 0.0, np.eye(4))
    with pytest.raises(CycleError):
        buf.set_transform("loop", "loop", 0.0, np.eye(4))
    with pytest.raises(FrameConflictError, match="already has the parent 'odom'"):
        buf.set_transform("map", "base_link", 1.0, np.eye(4))
    with pytest.raises(FrameConflictError, match="static"):
        buf.set_transform("base_link", "head_camera", 1.0, np.eye(4))
    assert "loop" not in buf.frames()
    assert buf.parent("map") is None
    with pytest.raises(ValueError, match="finite 4x4"):
        buf.set_transform("odom", "base_link", 6.0, np.full((4, 4), np.nan))


def test_a_static_transform_republished_replaces_the_old_one():
    buf = _robot(TfBuffer())
    moved = pose_matrix((0.2, 0.0, 1.1), (0.5, -0.5, 0.5, -0.5))
    buf.set_transform("base_link", "head_camera", 3.0, moved, static=True)
    assert np.allclose(buf.lookup("base_link", "head_camera", 0.0), moved)


# ---- the cache -------------------------------------------------------------------------------
def test_dynamic_transforms_older_than_the_cache_time_are_dropped():
    buf = TfBuffer(cache_time=2.0)
    for k in range(11):
        buf.set_transform("odom", "base_link", float(k), _planar(float(k), 0.0, 0.0))
    assert buf.can_transform("odom", "base_link", 8.0)
    with pytest.raises(ExtrapolationError, match=r"into the past.*8\.000 to 10\.000"):
        buf.lookup("odom", "base_link", 7.5)
    buf.set_transform("odom", "base_link", 3.0, np.eye(4))  # a late one, already too old: dropped
    assert not buf.can_transform("odom", "base_link", 3.0)
    buf.set_transform("odom", "base_link", 9.5, _planar(42.0, 0.0, 0.0))  # out of order, kept sorted
    assert buf.lookup("odom", "base_link", 9.5)[0, 3] == 42.0
    assert buf.lookup("odom", "base_link", 9.25)[0, 3] == pytest.approx(0.5 * (9.0 + 42.0))
    buf.set_transform("odom", "base_link", 10.0, _planar(-1.0, 0.0, 0.0))  # same stamp: replaced
    assert buf.lookup("odom", "base_link", 10.0)[0, 3] == -1.0
    assert TfBuffer().cache_time == 10.0
    with pytest.raises(ValueError):
        TfBuffer(cache_time=0.0)


def test_the_default_cache_keeps_ten_seconds():
    buf = TfBuffer()
    for k in range(31):
        buf.set_transform("odom", "base_link", 0.5 * k, np.eye(4))
    assert buf.can_transform("odom", "base_link", 5.0)
    assert not buf.can_transform("odom", "base_link", 4.9)


def test_clear_forgets_everything():
    buf = _robot(TfBuffer())
    buf.clear()
    assert buf.frames() == []
    with pytest.raises(UnknownFrameError, match="known: none"):
        buf.lookup("map", "odom")


def test_concurrent_writers_and_readers_see_a_consistent_history():
    buf = TfBuffer(cache_time=1.0)
    buf.set_transform("odom", "base_link", 0.0, np.eye(4))
    errors: list[BaseException] = []
    done = threading.Event()

    def write() -> None:
        for k in range(1, 2000):
            buf.set_transform("odom", "base_link", 0.01 * k, _planar(0.01 * k, 0.0, 0.0))
        done.set()

    def read() -> None:
        try:
            while not done.is_set():
                t = buf.latest_common_time("odom", "base_link")
                assert t is not None
                buf.lookup("odom", "base_link")
        except BaseException as err:  # reported in the main thread
            errors.append(err)

    threads = [threading.Thread(target=write), threading.Thread(target=read)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert errors == []
    assert buf.lookup("odom", "base_link")[0, 3] == pytest.approx(19.99)


# ---- TFMessage ---------------------------------------------------------------------------------
def test_tf_message_round_trip_into_a_buffer():
    odom = _planar(1.0, 2.0, 0.3)
    msg = tfm.make_tf_message([("odom", "base_link", 12.25, odom), ("base_link", "head_camera", 12.25, CAMERA)])
    assert isinstance(msg, TFMessage) and len(msg.transforms) == 2
    ts = msg.transforms[0]
    assert (ts.header.frame_id, ts.child_frame_id) == ("odom", "base_link")
    assert stamp_to_sec(ts.header.stamp) == pytest.approx(12.25)
    assert ts.header.stamp.sec == 12 and ts.header.stamp.nanosec == 250_000_000
    assert ts.transform.rotation.z == pytest.approx(math.sin(0.15))
    buf = TfBuffer()
    assert tfm.apply_tf_message(buf, msg) == []
    assert np.allclose(buf.lookup("odom", "base_link", 12.25), odom, atol=1e-12)
    assert np.allclose(buf.lookup("odom", "head_camera", 12.25), odom @ CAMERA, atol=1e-12)


def test_tf_static_messages_hold_for_every_time():
    buf = TfBuffer()
    static = tfm.make_tf_message([("base_link", "head_camera", 0.0, CAMERA)])
    assert tfm.apply_tf_message(buf, static, static=True) == []
    assert buf.latest_common_time("base_link", "head_camera") is None
    assert np.allclose(buf.lookup("base_link", "head_camera", 1e9), CAMERA, atol=1e-12)


def test_bad_transforms_of_a_message_are_skipped_and_named():
    good = tfm.make_transform_stamped("/odom", "base_link", 1.0, np.eye(4))
    nan = tfm.make_transform_stamped("odom", "left", 1.0, np.eye(4))
    nan.transform.translation.x = float("nan")
    scaled = tfm.make_transform_stamped("odom", "right", 1.0, np.eye(4))
    scaled.transform.rotation.w = 2.0
    nameless = TransformStamped()
    nameless.header.stamp = Time(sec=1)
    cycle = tfm.make_transform_stamped("base_link", "odom", 1.0, np.eye(4))
    buf = TfBuffer()
    problems = tfm.apply_tf_message(buf, TFMessage(transforms=[good, nan, scaled, nameless, cycle]))
    assert len(problems) == 4
    assert "transforms[1]" in problems[0] and "translation: not finite" in problems[0]
    assert "transforms[2]" in problems[1] and "norm 2.000" in problems[1]
    assert "empty frame id" in problems[2]
    assert "own ancestor" in problems[3]
    assert buf.frames() == ["base_link", "odom"]  # the leading slash dropped
    assert buf.can_transform("odom", "base_link", 1.0)


def test_a_slightly_denormalised_quaternion_is_accepted_and_normalised():
    ts = tfm.make_transform_stamped("odom", "base_link", 0.0, _planar(0.0, 0.0, 1.0))
    ts.transform.rotation.z *= 1.002
    ts.transform.rotation.w *= 1.002
    r = tfm.transform_to_matrix(ts.transform)[:3, :3]
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert _yaw(tfm.transform_to_matrix(ts.transform)) == pytest.approx(1.0)


# ---- the URDF as a frame tree (what robot_state_publisher publishes) ----------------------------
_MINI = """<robot name="mini">
  <link name="base_link"/><link name="torso"/><link name="pan"/><link name="tilt"/>
  <link name="cam"/><link name="cam_optical"/><link name="finger_a"/><link name="finger_b"/>
  <link name="free"/>
  <joint name="lift" type="prismatic"><parent link="base_link"/><child link="torso"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 2"/></joint>
  <joint name="pan_joint" type="revolute"><parent link="torso"/><child link="pan"/>
    <origin xyz="0.1 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="tilt_joint" type="continuous"><parent link="pan"/><child link="tilt"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="cam_joint" type="fixed"><parent link="tilt"/><child link="cam"/>
    <origin xyz="0.05 0 0.02"/></joint>
  <joint name="optical" type="fixed"><parent link="cam"/><child link="cam_optical"/>
    <origin rpy="-1.5708 0 -1.5708"/></joint>
  <joint name="finger_a_joint" type="prismatic"><parent link="tilt"/><child link="finger_a"/>
    <axis xyz="0 1 0"/></joint>
  <joint name="finger_b_joint" type="prismatic"><parent link="tilt"/><child link="finger_b"/>
    <axis xyz="0 -1 0"/><mimic joint="finger_a_joint" multiplier="2" offset="0.01"/></joint>
  <joint name="float" type="floating"><parent link="base_link"/><child link="free"/></joint>
</robot>"""


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return {"y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def test_urdf_forward_kinematics_composes_origins_and_motions():
    from anticipate.robot.ros2.urdf_tree import UrdfTree

    tree = UrdfTree.from_xml(_MINI)
    assert tree.root == "base_link" and tree.name == "mini"
    q = {"lift": 0.2, "pan_joint": 0.4, "tilt_joint": -0.3}
    pose = tree.pose("base_link", "cam_optical", q)
    r_tilt = _rot("z", 0.4) @ _rot("y", -0.3)
    expected = np.array([0.1, 0.0, 0.5 + 0.2 + 0.3]) + _rot("z", 0.4) @ np.array([0.0, 0.0, 0.1]) \
        + r_tilt @ np.array([0.05, 0.0, 0.02])  # the axis (0 0 2) is a unit axis: 0.2 m, not 0.4
    assert np.allclose(pose[:3, 3], expected, atol=1e-12)
    optical = r_tilt @ np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    assert np.allclose(pose[:3, :3], optical, atol=1e-4)  # z forward, x right, y down
    # a chain between two links of one branch; the inverse direction is not a chain
    assert np.allclose(tree.pose("pan", "cam_optical", q), np.linalg.inv(tree.pose("base_link", "pan", q)) @ pose)
    from anticipate.robot.ros2.urdf_tree import UrdfError
    with pytest.raises(UrdfError, match="not an ancestor"):
        tree.pose("cam_optical", "base_link", q)
    with pytest.raises(UrdfError, match="no position of the joint 'tilt_joint'"):
        tree.pose("base_link", "cam", {"lift": 0.0, "pan_joint": 0.0})
    with pytest.raises(UrdfError, match="no link 'nose'"):
        tree.pose("base_link", "nose", q)
    with pytest.raises(UrdfError, match="floating"):
        tree.pose("base_link", "free", q)


def test_urdf_static_and_joint_transforms_as_robot_state_publisher_gives_them():
    from anticipate.robot.ros2.urdf_tree import UrdfTree

    tree = UrdfTree.from_xml(_MINI)
    assert {(p, c) for p, c, _ in tree.static_transforms()} == {("tilt", "cam"), ("cam", "cam_optical")}
    q = {"lift": 0.2, "pan_joint": 0.4, "tilt_joint": -0.3, "finger_a_joint": 0.02}
    moving = {c: m for _, c, m in tree.joint_transforms(q)}
    assert set(moving) == {"torso", "pan", "tilt", "finger_a", "finger_b"}  # not the floating one
    assert np.allclose(moving["finger_b"][:3, 3], (0.0, -(2 * 0.02 + 0.01), 0.0))  # the mimic
    assert set(c for _, c, _ in tree.joint_transforms({"pan_joint": 0.1})) == {"pan"}
    # published into a buffer, TF's chain is the forward kinematics
    buf = TfBuffer()
    for parent, child, m in tree.static_transforms():
        buf.set_transform(parent, child, 0.0, m, static=True)
    for parent, child, m in tree.joint_transforms(q):
        buf.set_transform(parent, child, 5.0, m)
    assert np.allclose(buf.lookup("base_link", "cam_optical", 5.0), tree.pose("base_link", "cam_optical", q),
                       atol=1e-12)


def test_the_projects_urdf_agrees_with_pinocchio_and_has_the_sensor_frames():
    from anticipate.control.kinematics import ArmKinematics
    from anticipate.robot.model import TIAGO
    from anticipate.robot.ros2.urdf_tree import UrdfTree

    tree = UrdfTree.from_file(TIAGO.urdf)
    q = np.array([0.3, 0.9, -0.2, -1.5, 0.4, 0.7, 0.2])
    solver = ArmKinematics(TIAGO.urdf, "right", torso=0.15)
    positions = dict(zip(solver.joint_names, q, strict=True)) | {"torso_lift_joint": 0.15}
    assert np.allclose(tree.pose("base_link", "gripper_right_grasping_frame", positions), solver.fk(q),
                       atol=1e-12)
    fixed = {c for _, c, _ in tree.static_transforms()}
    assert {"base_laser_link", "head_camera_optical_frame"} <= fixed


@pytest.mark.parametrize("text, match", [
    ("<robot><link name='a'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
     "</joint></robot>", "unknown link 'b'"),
    ("<robot><link name='a'/><link name='b'/><joint name='j' type='hinge'><parent link='a'/>"
     "<child link='b'/></joint></robot>", "a type of"),
    ("<robot><link name='a'/><link name='b'/><joint name='j' type='fixed'><parent link='a'/>"
     "<child link='b'/><origin xyz='1 nan 0'/></joint></robot>", "finite"),
    ("<robot><link name='a'/><link name='b'/></robot>", "one root link, this one has 2"),
    ("<robot><link name='a'/><link name='b'/><link name='c'/>"
     "<joint name='j' type='fixed'><parent link='b'/><child link='c'/></joint>"
     "<joint name='k' type='fixed'><parent link='c'/><child link='b'/></joint></robot>", "cycle"),
    ("<robot><link name='a'/><link name='b'/><joint name='j' type='prismatic'><parent link='a'/>"
     "<child link='b'/><axis xyz='0 0 0'/></joint></robot>", "zero axis"),
    ("<model/>", "not <robot>"),
    ("<robot", "not XML"),
    ("<!DOCTYPE r [<!ENTITY a 'x'>]><robot/>", "entity"),
])
def test_a_bad_urdf_is_refused_with_the_reason(text, match):
    from anticipate.robot.ros2.urdf_tree import UrdfError, UrdfTree

    with pytest.raises(UrdfError, match=match):
        UrdfTree.from_xml(text)
