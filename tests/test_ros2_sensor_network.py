"""``SensorNetworkNode`` -> DDS (loopback, domain 72) -> ``Ros2Robot.scene_model`` and RViz topics."""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from _ros_env import EVENT_TIMEOUT, loopback_domain, spin_until
from anticipate.config import Config
from anticipate.robot.ros2 import messages as m
from anticipate.robot.ros2 import sensor_messages as sm
from anticipate.robot.ros2.backend import Ros2Robot
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.sensor_network_node import SensorNetworkNode
from anticipate.scene import Layout, ObjectClass, Person, RobotModelState, SceneModel, SceneObject, Slot

pytestmark = pytest.mark.ros2

DOMAIN_ID = 72


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


ROS = Ros2Config()


def make_scene(stamp: float) -> SceneModel:
    rng = np.random.default_rng(11)
    kp = rng.uniform(0.0, 1.8, size=(17, 3)) + [3.0, 1.0, 0.0]
    kp[4] = np.nan
    persons = [Person(1, kp, np.array([0.8, -0.2, 0.0]), stamp),
               Person(42, kp + [1.0, 0.0, 0.0], np.zeros(3), stamp,
                      velocity_cov=np.eye(3) * 0.09)]
    objects = [SceneObject("table_1", ObjectClass.TABLE, np.array([2.0, -1.0, 0.3]),
                           (1.6, 0.8, 0.75), stamp=stamp),
               SceneObject("chair_1", ObjectClass.CHAIR, np.array([-2.0, 1.0, 2.0]),
                           (0.5, 0.5, 0.9), stamp=stamp, confidence=0.7)]
    robot = RobotModelState(pose=np.array([0.5, 0.5, 0.1]), velocity=np.zeros(3), stamp=stamp,
                            covariance=np.diag([0.01, 0.01, 0.002]))
    return SceneModel(stamp=stamp, persons=persons, robot=robot, objects=objects)


def test_scene_model_round_trip_and_rviz_topics():
    sensor = SensorNetworkNode(lambda: make_scene(sensor.now()), Config(), ROS,
                               domain_id=DOMAIN_ID,
                               layout_source=lambda: Layout([Slot("s", ObjectClass.TABLE, 4, 4, 0)]),
                               goal_source=lambda: (1.0, 2.0, 0.5),
                               virtual_cloud_source=lambda: (np.array([[1.0, 0.0, 0.1]]), 0.0),
                               person_rate=20.0, object_rate=10.0, robot_rate=10.0,
                               marker_rate=10.0)
    robot = Ros2Robot(Config(), ROS, "scene_robot", domain_id=DOMAIN_ID)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    viewer = rclpy.create_node("rviz_like", context=ctx)
    viewer_exec = SingleThreadedExecutor(context=ctx)
    viewer_exec.add_node(viewer)
    got: dict[str, list] = {"markers": [], "goal": [], "cloud": []}
    viewer.create_subscription(MarkerArray, ROS.topics.markers, got["markers"].append, 10)
    viewer.create_subscription(PoseStamped, ROS.topics.anticipated_goal, got["goal"].append, 10)
    viewer.create_subscription(PointCloud2, ROS.topics.virtual_cloud, got["cloud"].append, 10)
    try:
        expected = make_scene(0.0)

        def ready():
            sc = robot.scene_model()
            return (len(sc.persons) == 2 and len(sc.objects) == 2 and sc.robot is not None
                    and all(got.values()))
        end = time.monotonic() + EVENT_TIMEOUT
        while time.monotonic() < end and not ready():
            sensor.spin(0.005)
            robot.spin(0.005)
            viewer_exec.spin_once(timeout_sec=0.005)
        assert ready(), {k: len(v) for k, v in got.items()}
        scene = robot.scene_model()
        by_id = {p.track_id: p for p in scene.persons}
        for p in expected.persons:
            q = by_id[p.track_id]
            assert np.array_equal(np.isnan(q.keypoints), np.isnan(p.keypoints))
            ok = np.isfinite(p.keypoints)
            assert np.allclose(q.keypoints[ok], p.keypoints[ok], atol=1e-5)
            assert np.allclose(q.velocity, p.velocity, atol=1e-6)
            assert np.isclose(q.velocity_cov[0, 0], p.velocity_cov[0, 0], atol=1e-7)
            assert abs(q.stamp - robot.now()) < 2.0  # node-clock stamps, comparable with now()
        objs = {o.object_id: o for o in scene.objects}
        assert objs["table_1"].cls is ObjectClass.TABLE
        assert np.allclose(objs["table_1"].pose, (2.0, -1.0, 0.3))
        assert objs["chair_1"].confidence == 0.7 and objs["chair_1"].size == (0.5, 0.5, 0.9)
        assert np.allclose(scene.robot.pose, (0.5, 0.5, 0.1))
        assert np.allclose(scene.robot.covariance, np.diag([0.01, 0.01, 0.002]))
        assert np.allclose(m.pose_to_pose2d(got["goal"][-1].pose), (1.0, 2.0, 0.5))
        assert {mk.ns for mk in got["markers"][-1].markers} >= {"persons", "objects", "slots",
                                                                 "anticipated_goal"}
        assert got["cloud"][-1].header.frame_id == "base_link"
        assert np.allclose(sm.cloud_to_xyz(got["cloud"][-1]), [[1.0, 0.0, 0.1]], atol=1e-6)
        assert sensor.published[ROS.topics.persons] >= 1
        # the estimate (the scene model's robot above) has a topic of its own; with no AMCL pose
        # the relay judges nothing and re-seeds nothing
        assert ROS.topics.robot_estimate == "/sensor_network/robot_pose"
        assert sensor.relay is not None
        assert spin_until([sensor], lambda: sensor.relay.unjudged >= 1)
        assert sensor.relay.sent == 0 and not sensor.relay.judged
    finally:
        viewer_exec.shutdown(timeout_sec=1.0)
        viewer.destroy_node()
        ctx.try_shutdown()
        robot.close()
        sensor.close()


def test_a_failing_source_is_logged_not_fatal():
    calls = {"n": 0}

    def flaky() -> SceneModel:
        calls["n"] += 1
        if calls["n"] % 2:
            raise RuntimeError("camera 3 unplugged")
        return make_scene(1.0)
    sensor = SensorNetworkNode(flaky, Config(), ROS, domain_id=DOMAIN_ID, person_rate=50.0,
                               object_rate=0.0, robot_rate=0.0, marker_rate=0.0)
    try:
        sensor.spin(0.3)
        assert calls["n"] >= 4 and sensor.published.get(ROS.topics.persons, 0) >= 2
    finally:
        sensor.close()


def test_node_can_live_in_a_bridge_context():
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    executor = SingleThreadedExecutor(context=ctx)
    sensor = SensorNetworkNode(lambda: make_scene(1.0), Config(), ROS, context=ctx,
                               person_rate=50.0)
    executor.add_node(sensor.node)
    try:
        with pytest.raises(RuntimeError, match="executor"):
            sensor.spin(0.1)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        assert sensor.published.get(ROS.topics.persons, 0) >= 3
        sensor.publish_all()
    finally:
        executor.shutdown(timeout_sec=1.0)
        sensor.close()
        ctx.try_shutdown()
