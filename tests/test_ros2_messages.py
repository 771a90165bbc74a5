"""Pure message conversions, the scene codec and the ROS 2 config (no DDS traffic)."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Quaternion
from sensor_msgs.msg import JointState, PointField

from anticipate.config import ConfigError
from anticipate.furniture import TABLE_SIZE
from anticipate.robot.interface import CameraIntrinsics, LaserScan
from anticipate.robot.ros2 import config as rcfg
from anticipate.robot.ros2 import markers as mk
from anticipate.robot.ros2 import messages as m
from anticipate.robot.ros2 import scene_codec as sc
from anticipate.robot.ros2 import sensor_messages as sm
from anticipate.scene import Layout, ObjectClass, Person, RobotModelState, SceneModel, SceneObject, Slot, StaticMap


def _person(rng, tid, missing=()):
    kp = rng.normal(size=(17, 3)) + [2.0, 1.0, 1.0]
    kp[list(missing)] = np.nan
    return Person(track_id=tid, keypoints=kp, velocity=rng.normal(size=3), stamp=12.5,
                  velocity_cov=np.eye(3) * 0.04, position_cov=np.diag([0.01, 0.02, 0.03]))


def test_stamp_round_trip_and_rounding():
    for t in (0.0, 1.5, 1234567.123456789, 3.9999999999):
        assert abs(m.stamp_to_sec(m.sec_to_stamp(t)) - t) < 2e-9
    assert m.stamp_to_sec(m.sec_to_stamp(float("nan"))) == 0.0


def test_pose_and_yaw_round_trip():
    for yaw in np.linspace(-3.1, 3.1, 9):
        pose = m.pose_to_pose2d(m.pose2d_to_pose((1.0, -2.0, yaw)))
        assert np.allclose(pose, (1.0, -2.0, yaw))
    with pytest.raises(m.MalformedMessage, match="norm"):
        m.quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))
    with pytest.raises(m.MalformedMessage, match="not finite"):
        m.quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=float("nan"), w=1.0))


def test_pose_with_covariance_keeps_xy_yaw_block():
    cov = np.array([[0.1, 0.01, 0.0], [0.01, 0.2, 0.02], [0.0, 0.02, 0.3]])
    msg = m.make_pose_with_covariance((1.0, 2.0, 0.5), cov, "map", 3.0)
    pose, cov_back, stamp = m.parse_pose_with_covariance(msg, "map")
    assert np.allclose(pose, (1.0, 2.0, 0.5)) and np.allclose(cov_back, cov) and stamp == 3.0
    with pytest.raises(m.MalformedMessage, match="frame_id"):
        m.parse_pose_with_covariance(msg, "odom")


def test_odometry_and_twist():
    msg = m.make_odometry((1.0, 2.0, 0.3), (0.4, -0.1, 0.2), 5.0)
    pose, vel, stamp = m.parse_odometry(msg, "odom", "base_link")
    assert np.allclose(pose, (1.0, 2.0, 0.3)) and np.allclose(vel, (0.4, -0.1, 0.2))
    with pytest.raises(m.MalformedMessage, match="child_frame_id"):
        m.parse_odometry(msg, "odom", "base_footprint")
    msg.twist.twist.linear.x = float("inf")
    with pytest.raises(m.MalformedMessage):
        m.parse_odometry(msg)
    stamped = m.make_twist((0.1, 0.2, 0.3), True, "base_link", 1.0)
    assert stamped.header.frame_id == "base_link"
    assert np.allclose(m.parse_twist(stamped), (0.1, 0.2, 0.3))
    assert np.allclose(m.parse_twist(m.make_twist((0.1, 0.2, 0.3), False)), (0.1, 0.2, 0.3))


def test_joint_state_validation():
    pos, vel, _ = m.parse_joint_state(m.make_joint_state({"a": 1.0, "b": 2.0}, 1.0, {"a": 0.5}))
    assert pos == {"a": 1.0, "b": 2.0} and vel == {"a": 0.5, "b": 0.0}
    with pytest.raises(m.MalformedMessage, match="positions"):
        m.parse_joint_state(JointState(name=["a", "b"], position=[1.0]))
    with pytest.raises(m.MalformedMessage, match="not finite"):
        m.parse_joint_state(JointState(name=["a"], position=[float("nan")]))


def test_joint_trajectory_round_trip():
    msg = m.make_joint_trajectory(["j1", "j2"], [[0.0, 1.0], [0.5, 1.5]], [1.0, 2.5])
    names, q, t = m.parse_joint_trajectory(msg)
    assert names == ["j1", "j2"] and np.allclose(q, [[0, 1], [0.5, 1.5]]) and np.allclose(t, [1, 2.5])
    with pytest.raises(ValueError):
        m.make_joint_trajectory(["j1"], [[0.0, 1.0]], [1.0])


def test_xyz_cloud_round_trip_float32_precision_and_empty():
    pts = np.random.default_rng(0).uniform(-5, 5, size=(200, 3))
    msg = sm.xyz_to_cloud(pts, "base_link", 1.0)
    assert [f.name for f in msg.fields] == ["x", "y", "z"]
    assert all(f.datatype == PointField.FLOAT32 for f in msg.fields)
    assert msg.point_step == 12 and msg.width == 200 and len(msg.data) == 2400
    assert np.allclose(sm.cloud_to_xyz(msg), pts, atol=1e-6 * 5)
    empty = sm.xyz_to_cloud(np.zeros((0, 3)), "base_link", 1.0)
    assert empty.width == 0 and sm.cloud_to_xyz(empty).shape == (0, 3)
    with_nan = sm.xyz_to_cloud(np.array([[1.0, 2.0, 3.0], [np.nan, 0, 0]]), "base_link", 0.0)
    assert with_nan.width == 1


def test_unpack_cloud_rejects_inconsistent_sizes():
    msg = sm.xyz_to_cloud(np.ones((4, 3)), "base_link", 0.0)
    msg.data = bytes(msg.data)[:-5]
    with pytest.raises(m.MalformedMessage, match="bytes"):
        sm.unpack_cloud(msg)
    msg = sm.xyz_to_cloud(np.ones((4, 3)), "base_link", 0.0)
    with pytest.raises(m.MalformedMessage, match="missing"):
        sm.unpack_cloud(msg, ("x", "intensity"))


def test_images_and_camera_info():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 255, size=(4, 5, 3), dtype=np.uint8)
    assert np.array_equal(sm.image_to_rgb(sm.numpy_to_image(rgb, "rgb8", "cam", 0.0)), rgb)
    bgr = sm.numpy_to_image(rgb[:, :, ::-1], "bgr8", "cam", 0.0)
    assert np.array_equal(sm.image_to_rgb(bgr), rgb)
    depth = rng.uniform(0.5, 4, size=(4, 5)).astype(np.float32)
    assert np.allclose(sm.image_to_depth(sm.numpy_to_image(depth, "32FC1", "cam", 0.0)), depth)
    mm = (depth * 1000).astype(np.uint16)
    assert np.allclose(sm.image_to_depth(sm.numpy_to_image(mm, "16UC1", "cam", 0.0)), mm / 1000.0)
    bad = sm.numpy_to_image(rgb, "rgb8", "cam", 0.0)
    # REP-118: invalid depth is NaN, written so and read so; the 0 of 16UC1 (and of 32FC1
    # drivers that still write it) and the infinities are read as NaN too
    holes = depth.copy()
    holes[0, :4] = (np.nan, 0.0, np.inf, -1.0)
    msg = sm.depth_to_image(holes, "cam", 0.0)
    assert msg.encoding == "32FC1"
    raw = sm.image_to_numpy(msg)
    assert np.isnan(raw[0, :4]).all() and np.array_equal(raw[1:], depth[1:])
    for image in (msg, sm.numpy_to_image(holes, "32FC1", "cam", 0.0)):
        back = sm.image_to_depth(image)
        assert back.dtype == np.float32 and np.isnan(back[0, :4]).all()
        assert np.array_equal(back[0, 4:], depth[0, 4:]) and np.array_equal(back[1:], depth[1:])
    mm[0, 0] = 0
    assert np.isnan(sm.image_to_depth(sm.numpy_to_image(mm, "16UC1", "cam", 0.0))[0, 0])
    bad.encoding = "yuv422"
    with pytest.raises(m.MalformedMessage, match="encoding"):
        sm.image_to_numpy(bad)
    intr = CameraIntrinsics.from_fov(640, 480, 45.0)
    assert sm.camera_info_to_intrinsics(sm.intrinsics_to_camera_info(intr, "cam", 0.0)) == intr


def test_laser_and_map_round_trip():
    scan = LaserScan(ranges=np.array([1.0, np.inf, 2.0]), angle_min=-0.5, angle_increment=0.5,
                     range_min=0.05, range_max=10.0, stamp=2.0)
    back = sm.msg_to_laser_scan(sm.laser_scan_to_msg(scan), (0.2, 0.0, 0.1))
    assert np.allclose(back.points(), scan.points())
    occ = np.zeros((6, 8), dtype=bool)
    occ[2, 3] = occ[5, 7] = True
    smap = StaticMap(occupancy=occ, resolution=0.1, origin=(-1.0, 2.0))
    back_map = sm.grid_to_static_map(sm.static_map_to_grid(smap, "map", 0.0))
    assert np.array_equal(back_map.occupancy, occ) and back_map.origin == (-1.0, 2.0)
    grid = sm.static_map_to_grid(smap, "map", 0.0)
    grid.info.width = 9
    with pytest.raises(m.MalformedMessage, match="cells"):
        sm.grid_to_static_map(grid)


def test_persons_codec_round_trip_with_missing_keypoints():
    rng = np.random.default_rng(2)
    persons = [_person(rng, 7, missing=(0, 3)), _person(rng, 3)]
    msg = sc.encode_persons(persons, 12.5)
    names = [f.name for f in msg.fields]
    assert names[:3] == ["x", "y", "z"] and {"track_id", "keypoint", "vx", "vy", "vz"} <= set(names)
    assert msg.width == 15 + 17
    back = {p.track_id: p for p in sc.decode_persons(msg)}
    assert set(back) == {3, 7}
    for p in persons:
        q = back[p.track_id]
        same_nan = np.isnan(p.keypoints) == np.isnan(q.keypoints)
        assert same_nan.all()
        ok = ~np.isnan(p.keypoints)
        assert np.allclose(q.keypoints[ok], p.keypoints[ok], atol=1e-5)
        assert np.allclose(q.velocity, p.velocity, atol=1e-6)
        assert np.isclose(np.trace(q.position_cov), np.trace(p.position_cov), atol=1e-6)
        assert q.stamp == 12.5
    assert sc.decode_persons(sc.encode_persons([], 1.0)) == []
    with pytest.raises(m.MalformedMessage, match="frame_id"):
        sc.decode_persons(sc.encode_persons(persons, 1.0, frame_id="odom"))
    with pytest.raises(m.MalformedMessage, match="keypoint index"):
        sc.decode_persons(msg, num_keypoints=10)


def test_objects_codec_round_trip_and_mismatch():
    objs = [SceneObject("table_1", ObjectClass.TABLE, np.array([1.0, 2.0, 2.5]), (1.6, 0.8, 0.75),
                        stamp=3.0, confidence=0.9),
            SceneObject("chair_1", "chair", np.array([-1.0, 0.5, -2.0]), (0.5, 0.5, 0.9))]
    poses, meta = sc.encode_objects(objs, 4.0)
    back = sc.decode_objects(poses, meta)
    assert [o.object_id for o in back] == ["table_1", "chair_1"]
    assert back[0].cls is ObjectClass.TABLE and np.allclose(back[0].pose, objs[0].pose)
    assert np.isclose(back[1].pose[2], -2.0) and back[0].size == (1.6, 0.8, 0.75)
    assert back[0].confidence == 0.9
    poses.poses.pop()
    with pytest.raises(m.MalformedMessage, match="entries"):
        sc.decode_objects(poses, meta)
    poses2, _ = sc.encode_objects(objs, 5.0)
    with pytest.raises(m.MalformedMessage, match="stamp"):
        sc.decode_objects(poses2, meta)


def test_scene_assembler_pairs_objects_by_stamp_in_any_order():
    objs = [SceneObject("table_1", "table", np.array([1.0, 2.0, 0.5]), (1.6, 0.8, 0.75))]
    p1, m1 = sc.encode_objects(objs, 1.0)
    p2, m2 = sc.encode_objects(objs[:0], 2.0)
    asm = sc.SceneAssembler()
    asm.on_objects_meta(m1)
    assert asm.objects == []
    asm.on_objects(p1)
    assert [o.object_id for o in asm.objects] == ["table_1"]
    asm.on_objects(p2)  # its sidecar is late
    assert len(asm.objects) == 1
    asm.on_objects_meta(m2)
    assert asm.objects == [] and asm.objects_stamp == 2.0
    robot = RobotModelState(pose=np.array([1.0, 2.0, 0.1]), velocity=np.zeros(3), stamp=3.0)
    asm.on_robot(sc.encode_robot_estimate(robot))
    model = asm.scene_model()
    assert np.allclose(model.robot.pose, robot.pose) and model.stamp == 3.0


def test_markers_cover_persons_objects_slots_goal():
    rng = np.random.default_rng(3)
    scene = SceneModel(stamp=1.0, persons=[_person(rng, 1)],
                       objects=[SceneObject("t", "table", np.array([0.0, 0.0, 0.0]),
                                            (1.6, 0.8, 0.75))])
    layout = Layout([Slot("s1", ObjectClass.TABLE, 3.0, 3.0, 0.0)])
    arr = mk.scene_markers(scene, 1.0, layout=layout, goal=(1.0, 1.0, 0.0))
    ns = [marker.ns for marker in arr.markers]
    assert arr.markers[0].action == 3  # DELETEALL
    assert {"persons", "objects", "object_ids", "slots", "anticipated_goal"} <= set(ns)
    skeleton = arr.markers[ns.index("persons")]
    assert len(skeleton.points) == 2 * len(mk.COCO_SKELETON)
    slot = arr.markers[ns.index("slots")]
    assert (slot.scale.x, slot.scale.y) == pytest.approx(TABLE_SIZE[:2])  # the nominal table


def test_ros2_config_defaults_yaml_matches_and_overrides():
    assert rcfg.load_ros2_config(rcfg.DEFAULTS_YAML) == rcfg.Ros2Config()
    ros = rcfg.apply_ros2_overrides(rcfg.Ros2Config(), {"topics": {"cmd_vel_stamped": False,
                                                                   "odom": "/odom"}})
    assert ros.topics.odom == "/odom" and not ros.topics.cmd_vel_stamped
    with pytest.raises(ConfigError, match="topics.odm: unknown key"):
        rcfg.apply_ros2_overrides(rcfg.Ros2Config(), {"topics": {"odm": "/odom"}})
    with pytest.raises(ConfigError, match="joints.arms.left: expected 7"):
        rcfg.apply_ros2_overrides(rcfg.Ros2Config(), {"joints": {"arms": {"left": ["a"]}}})
    with pytest.raises(ConfigError, match="sensor_reliability"):
        rcfg.apply_ros2_overrides(rcfg.Ros2Config(), {"qos": {"sensor_reliability": "sometimes"}})


def test_ros2_config_bad_file(tmp_path):
    bad = tmp_path / "r.yaml"
    bad.write_text("behaviour: {command_rate: .nan}\n")
    with pytest.raises(ConfigError, match="behaviour.command_rate"):
        rcfg.load_ros2_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        rcfg.load_ros2_config(tmp_path / "missing.yaml")
