"""TF over DDS (loopback, domain 76): the robot state publisher's ``/tf``, ``/tf_static`` and
``/robot_description`` for late joiners, the frame chain the backend resolves, and the head
camera's pose of an RGB-D frame from TF and from the URDF (they agree)."""

from __future__ import annotations

import numpy as np
import pytest
from std_msgs.msg import String

from _ros_env import loopback_domain, spin_until
from anticipate.config import Config
from anticipate.geometry import se2_compose, se2_inverse, se2_matrix_3d
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.robot.model import TIAGO
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.node_base import HostedNode
from anticipate.robot.ros2.robot_frames import FrameUnavailable, RobotFrames
from anticipate.robot.ros2.robot_state_publisher import RobotStatePublisher
from anticipate.robot.ros2.urdf_tree import UrdfTree

pytestmark = pytest.mark.ros2

DOMAIN_ID = 76
CAMERA = "head_camera_optical_frame"
ROS = Ros2Config()
F = ROS.frames
URDF = UrdfTree.from_file(TIAGO.urdf)
JOINTS = {j.name: 0.0 for j in URDF.moving_joints() if not j.name.startswith("base_")} | {
    "torso_lift_joint": 0.12, "head_1_joint": 0.35, "head_2_joint": -0.25, "arm_right_4_joint": -1.2}


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


def _base_transforms(stamp: float, odom_pose, map_pose):
    map_odom = se2_matrix_3d(se2_compose(map_pose, se2_inverse(odom_pose)))
    return [(F.map, F.odom, stamp, map_odom), (F.odom, F.base, stamp, se2_matrix_3d(odom_pose))]


def test_static_frames_and_description_reach_a_late_joiner_and_the_chain_resolves():
    robot = HostedNode("tf_robot", domain_id=DOMAIN_ID)
    listener = None
    try:
        rsp = RobotStatePublisher(robot.node, URDF, ROS, stamp=0.0)
        robot.spin(0.05)
        # joins after the static frames and the description were published (latched)
        listener = HostedNode("tf_listener", domain_id=DOMAIN_ID)
        frames = RobotFrames(listener.node, ROS)
        frames.subscribe()
        assert spin_until([robot, listener], lambda: frames.urdf is not None
                          and frames.tf.can_transform("head_camera_link", CAMERA))
        assert frames.urdf.xml == URDF.xml
        assert {"base_laser_link", "gripper_left_grasping_frame"} <= set(frames.frames())
        # the moving joints, the base and the localisation, one message per state
        odom_pose, map_pose = np.array([1.0, 0.5, 0.3]), np.array([1.2, 0.4, 0.35])
        stamps = [10.0, 10.02, 10.04]

        def state(k: int) -> None:
            rsp.broadcaster.send([*_base_transforms(stamps[k], odom_pose + 0.01 * k, map_pose + 0.01 * k),
                                  *rsp.transforms(JOINTS, stamps[k])])
        assert spin_until([robot, listener], lambda: frames.tf.can_transform(F.map, CAMERA, stamps[0]),
                          every=lambda: state(0))
        state(1)
        state(2)
        assert spin_until([robot, listener], lambda: frames.tf.can_transform(F.map, CAMERA, stamps[2]))
        got = frames.tf.lookup(F.map, CAMERA, stamps[1])
        expected = se2_matrix_3d(map_pose + 0.01) @ URDF.pose(F.base, CAMERA, JOINTS)
        assert np.allclose(got, expected, atol=1e-6)
        # halfway between two states: interpolated, not the nearest
        half = frames.tf.lookup(F.odom, F.base, 10.01)
        assert half[0, 3] == pytest.approx(1.005, abs=1e-6)
        assert frames.tf.parent(F.base) == F.odom and frames.tf.parent(F.odom) == F.map
        assert rsp.broadcaster.sent >= 3
    finally:
        if listener is not None:
            listener.close()
        robot.close()


def _frame(stamp: float) -> RGBDFrame:
    intr = CameraIntrinsics.from_fov(8, 6, 45.0)
    depth = np.full((6, 8), 2.0, np.float32)
    depth[0, 0] = np.nan
    return RGBDFrame(rgb=np.zeros((6, 8, 3), np.uint8), depth=depth, intrinsics=intr,
                     camera_pose=np.eye(4), frame_id=F.base, stamp=stamp)


def test_the_backends_camera_pose_from_tf_and_from_the_urdf_agree():
    from anticipate.robot.ros2.backend import Ros2Robot
    from anticipate.sim.ros2.robot_side_node import RobotSideNode

    expected = URDF.pose(F.base, CAMERA, JOINTS)
    side = RobotSideNode(ROS, node_name="tf_side", domain_id=DOMAIN_ID)
    backend = Ros2Robot(Config(), ROS, "tf_backend", domain_id=DOMAIN_ID)
    loop = [side, backend]
    try:
        # TF: the robot state publisher on the robot's node, the image in the optical frame
        rsp = RobotStatePublisher(side.node, URDF, ROS, stamp=0.0)
        stamp = side.now()

        def publish(image_stamp: float):
            side.publish_joint_states(JOINTS, stamp=image_stamp)
            rsp.broadcaster.send([*_base_transforms(image_stamp, np.zeros(3), np.zeros(3)),
                                  *rsp.transforms(JOINTS, image_stamp)])
            side.publish_rgbd(_frame(image_stamp), frame_id=CAMERA)
        assert spin_until(loop, lambda: backend.subscriptions.frames.tf.can_transform(F.base, CAMERA, stamp)
                          and backend.rgbd() is not None, every=lambda: publish(stamp))
        frame = backend.rgbd()
        assert frame.frame_id == F.base and frame.stamp == pytest.approx(stamp)
        assert np.allclose(frame.camera_pose, expected, atol=1e-6)
        assert backend.subscriptions.frames.sources["tf"] >= 1
        assert np.isnan(frame.depth[0, 0]) and np.allclose(frame.depth.flat[1:], 2.0)  # REP-118
        # the URDF (from robot_description) on the newest joint states where TF lacks the frame:
        # the same pose; without either, no frame and a warning that says so
        frames = backend.subscriptions.frames
        assert spin_until(loop, lambda: frames.urdf is not None  # latched, on a topic of its own
                          and backend.subscriptions.joint_positions().get("head_2_joint") == -0.25)
        assert frames.urdf.xml == URDF.xml
        no_tf = RobotFrames(backend.node, ROS, urdf=frames.urdf)
        pose, source = no_tf.pose(F.base, CAMERA, stamp, backend.subscriptions.joint_positions())
        assert source == "urdf" and np.allclose(pose, frame.camera_pose, atol=1e-6)
        with pytest.raises(FrameUnavailable, match="no URDF"):
            RobotFrames(backend.node, ROS).pose(F.base, CAMERA, stamp, JOINTS)
    finally:
        backend.close()
        side.close()


def test_a_late_backend_gets_the_latched_amcl_pose_and_a_urdf_only_camera_pose():
    """AMCL publishes ``/amcl_pose`` latched and only after motion: a backend started later still
    has the pose. A robot serving no TF but its description: the camera pose from the URDF."""
    from anticipate.robot.ros2.backend import Ros2Robot
    from anticipate.sim.ros2.robot_side_node import RobotSideNode

    side = RobotSideNode(ROS, node_name="amcl_side", domain_id=DOMAIN_ID)
    backend = None
    try:
        description = side.node.create_publisher(String, ROS.topics.robot_description, qos.latched())
        description.publish(String(data=URDF.xml))
        side.publish_map_pose((2.0, -1.0, 0.5))  # once, as AMCL after a motion
        side.spin(0.05)
        backend = late = Ros2Robot(Config(), ROS, "amcl_backend", domain_id=DOMAIN_ID)
        loop = [side, late]
        assert spin_until(loop, lambda: late.subscriptions.map_fix is not None
                          and late.subscriptions.frames.urdf is not None)
        assert np.allclose(late.subscriptions.map_fix[0], (2.0, -1.0, 0.5))
        stamp = side.now()

        def sensors():
            side.publish_joint_states(JOINTS, stamp=stamp)
            side.publish_rgbd(_frame(stamp), frame_id=CAMERA)
        assert spin_until(loop, lambda: late.subscriptions.joint_positions().get("head_1_joint") == 0.35
                          and late.rgbd() is not None, every=sensors)
        assert np.allclose(late.rgbd().camera_pose, URDF.pose(F.base, CAMERA, JOINTS), atol=1e-6)
        sources = late.subscriptions.frames.sources
        assert sources["tf"] == 0 and sources["urdf"] >= 1
    finally:
        if backend is not None:
            backend.close()
        side.close()
