"""``Ros2Robot`` over real DDS on loopback (domain 71): a peer node plays the robot's drivers, its
controllers' ``FollowJointTrajectory`` servers and Nav2's ``NavigateToPose`` server (ending goals
as each test tells it), and the stacks without the actions (``goal_pose``, ``joint_trajectory``)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TwistStamped
from nav2_msgs.action import NavigateToPose
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, JointState, LaserScan, PointCloud2
from std_msgs.msg import Float64
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from _ros_env import EVENT_TIMEOUT, loopback_domain
from anticipate.config import Config, apply_overrides
from anticipate.robot.interface import ActionState, CameraIntrinsics
from anticipate.robot.interface import LaserScan as ScanData
from anticipate.robot.ros2 import messages as m
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2 import sensor_messages as sm
from anticipate.robot.ros2.backend import Ros2Robot, Ros2TimeoutError
from anticipate.robot.ros2.config import Ros2Config, apply_ros2_overrides
from anticipate.robot.ros2.node_base import destroy_node
from anticipate.robot.ros2.tf_broadcast import TfBroadcaster
from anticipate.scene import StaticMap
from anticipate.sim.ros2.action_goals import end_goal, unexpected_execute

pytestmark = pytest.mark.ros2

DOMAIN_ID = 71


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


ROS = Ros2Config()
T = ROS.topics
GOAL_POSE = {"ros": {"navigation": {"interface": "goal_pose"}}}
"""A stack without Nav2's action: goals on ``goal_pose``."""
TOPICS = {"controllers": {"interface": "topic"}}
"""A stack without the controllers' actions: trajectories on ``joint_trajectory`` topics."""


class Peer:
    """The robot's side: drivers, controllers, Nav2, AMCL, a compliance service. The action
    servers keep every goal accepted (``nav_goals``, ``traj_goals``: ``(controller key, handle)``)
    for the test to give feedback and end it (:func:`end_goal`); ``reject`` refuses goals."""

    def __init__(self, compliance_ok: bool | None = True) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = rclpy.create_node("peer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        n = self.node
        self.pub = {
            "odom": n.create_publisher(Odometry, T.odom, 10),
            "joints": n.create_publisher(JointState, T.joint_states, 10),
            "amcl": n.create_publisher(PoseWithCovarianceStamped, T.map_pose, qos.latched()),
            "rgb": n.create_publisher(Image, T.rgb, 10),
            "depth": n.create_publisher(Image, T.depth, 10),
            "info": n.create_publisher(CameraInfo, T.camera_info, 10),
            "scan": n.create_publisher(LaserScan, T.scan, 10),
            "persons": n.create_publisher(PointCloud2, T.persons, 10),
            "map": n.create_publisher(OccupancyGrid, T.map, QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL)),
        }
        self.got: dict[str, list] = {k: [] for k in ("cmd", "goal", "cloud", "traj", "payload")}
        n.create_subscription(TwistStamped, T.cmd_vel, self.got["cmd"].append, 50)
        n.create_subscription(PoseStamped, T.goal_pose, self.got["goal"].append, 10)
        n.create_subscription(PointCloud2, T.virtual_cloud, self.got["cloud"].append, 10)
        n.create_subscription(Float64, T.compliance_payload, self.got["payload"].append, 10)
        for topic in [*T.arm_trajectory.values(), T.head_trajectory, *T.gripper_trajectory.values()]:
            n.create_subscription(JointTrajectory, topic,
                                  lambda msg, topic=topic: self.got["traj"].append((topic, msg)), 10)
        self.reject = False
        self.nav_goals: list = []
        self.traj_goals: list = []
        self.cancels: list = []

        def cancel(handle):
            self.cancels.append(handle)
            return CancelResponse.ACCEPT

        def decide(_goal):
            return GoalResponse.REJECT if self.reject else GoalResponse.ACCEPT
        ActionServer(n, NavigateToPose, ROS.navigation.action, unexpected_execute, goal_callback=decide,
                     handle_accepted_callback=self.nav_goals.append, cancel_callback=cancel)
        for key, action in [*((f"arm_{a}", x) for a, x in ROS.controllers.arm.items()),
                            ("head", ROS.controllers.head),
                            *((f"gripper_{a}", x) for a, x in ROS.controllers.gripper.items())]:
            ActionServer(n, FollowJointTrajectory, action, unexpected_execute, goal_callback=decide,
                         handle_accepted_callback=lambda h, key=key: self.traj_goals.append((key, h)),
                         cancel_callback=cancel)
        self.service_calls: list[bool] = []
        if compliance_ok is not None:
            def serve(req, res):
                self.service_calls.append(req.data)
                res.success, res.message = compliance_ok, "ok" if compliance_ok else "refused"
                return res
            n.create_service(SetBool, T.compliance_service, serve)

    def odom(self, pose, vel=(0.0, 0.0, 0.0), stamp=None):
        self.pub["odom"].publish(m.make_odometry(pose, vel, self.now() if stamp is None else stamp))

    def amcl(self, pose):
        self.pub["amcl"].publish(m.make_pose_with_covariance(pose, np.eye(3) * 0.01, "map",
                                                             self.now()))

    def joints(self, positions, velocities=None):
        self.pub["joints"].publish(m.make_joint_state(positions, self.now(), velocities))

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        destroy_node(self.node)  # with its action servers
        self.context.try_shutdown()


def pump(robot, peer, seconds, until=None, every=None):
    """Spins both sides for ``seconds``, or until ``until()`` holds (then for at least ``seconds``
    and at most :data:`EVENT_TIMEOUT`: waiting on an event, not on a margin); ``every()`` runs each
    round (a driver's loop)."""
    end = time.monotonic() + (seconds if until is None else max(seconds, EVENT_TIMEOUT))
    while time.monotonic() < end:
        if every is not None:
            every()
        robot.spin(0.004)
        peer.executor.spin_once(timeout_sec=0.004)
        if until is not None and until():
            return True
    return until() if until is not None else True


ALL_JOINTS = {n: 0.0 for names in ROS.joints.arms.values() for n in names}
ALL_JOINTS.update({n: 0.0 for n in ROS.joints.head})
ALL_JOINTS.update({n: ROS.joints.gripper_open for names in ROS.joints.grippers.values()
                   for n in names})


@pytest.fixture
def pair(request):
    overrides = getattr(request, "param", {}) or {}
    config = apply_overrides(Config(), overrides.get("config", {}))
    ros = apply_ros2_overrides(ROS, overrides.get("ros", {}))
    peer = Peer(overrides.get("compliance_ok", True))
    robot = Ros2Robot(config, ros, "robot_under_test", domain_id=DOMAIN_ID,
                      kinematics=overrides.get("kinematics"))
    yield robot, peer
    robot.close()
    peer.close()


def feed_state(robot, peer, pose=(1.0, 2.0, 0.5), joints=None):
    """Publishes odom + joints + amcl until the robot has a state."""
    joints = joints or ALL_JOINTS

    def every():
        peer.odom(pose)
        peer.joints(joints)
        peer.amcl(pose)
    assert pump(robot, peer, 3.0, until=lambda: not robot.subscriptions.missing_topics(), every=every)


# ---- tests ----------------------------------------------------------------------------------
def test_missing_topics_time_out_clearly_and_nothing_moves(pair):
    robot, peer = pair
    assert robot.wait_for_state(0.2) is False
    with pytest.raises(Ros2TimeoutError, match=r"/mobile_base_controller/odom.*/joint_states"):
        robot.require_state(0.1)
    with pytest.raises(Ros2TimeoutError, match="/amcl_pose"):
        robot.state()
    sent = robot.set_base_velocity(0.5, 0.0, 0.2)
    assert np.allclose(sent, 0.0)
    nav = robot.navigate_to((3.0, 0.0, 0.0))
    assert nav.status().state is ActionState.FAILED and nav.status().failure == "stale_state"
    pump(robot, peer, 0.5, until=lambda: len(peer.got["cmd"]) >= 3)
    assert peer.got["cmd"] and all(c.twist.linear.x == 0.0 and c.twist.angular.z == 0.0
                                   for c in peer.got["cmd"])
    assert peer.got["goal"] == [] and peer.nav_goals == []
    with pytest.raises(Ros2TimeoutError, match="/map"):
        robot.static_map()


def test_state_round_trip_and_dead_reckoning_from_the_map_fix(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(1.0, 2.0, 0.5))
    st = robot.state()
    assert np.allclose(st.pose, (1.0, 2.0, 0.5), atol=1e-9)
    assert st.joint_positions["arm_left_3_joint"] == 0.0 and st.ee_poses == {}
    assert robot.now() - st.pose_stamp < 1.0
    # AMCL said (1, 2, 0.5) when odometry was at (1, 2, 0.5); odometry now moved 1 m forward
    # and a different map fix arrives for the same odometry pose
    peer.amcl((5.0, 5.0, math.pi / 2))
    pump(robot, peer, 1.0, until=lambda: np.allclose(robot.state().pose[:2], (5.0, 5.0)))
    target = (1.0 + math.cos(0.5), 2.0 + math.sin(0.5), 0.5)
    pump(robot, peer, 1.0, every=lambda: peer.odom(target, (0.3, 0.0, 0.0)),
         until=lambda: np.allclose(robot.state().velocity, (0.3, 0, 0)))
    st = robot.state()
    assert np.allclose(st.pose, (5.0, 6.0, math.pi / 2), atol=1e-6)
    assert np.allclose(st.velocity, (0.3, 0.0, 0.0))


def test_base_command_is_clipped_stamped_and_zeroed_when_odometry_stops(pair):
    robot, peer = pair
    feed_state(robot, peer)
    sent = robot.set_base_velocity(3.0, 0.0, -2.0)
    assert np.allclose(sent, (1.0, 0.0, -1.0))
    pump(robot, peer, 1.0, until=lambda: any(c.twist.linear.x == 1.0 for c in peer.got["cmd"]))
    cmd = [c for c in peer.got["cmd"] if c.twist.linear.x == 1.0][0]
    assert cmd.header.frame_id == "base_link" and cmd.twist.angular.z == -1.0
    # odometry at 20 Hz while a behavior commands 0.3 m/s at 20 Hz: motion
    clock = {"next": 0.0}

    def drive(with_odom: bool):
        def every():
            t = time.monotonic()
            if t >= clock["next"]:
                clock["next"] = t + 0.05
                robot.set_base_velocity(0.3, 0.0, 0.0)
                if with_odom:
                    peer.odom((1.0, 2.0, 0.5))
        return every
    pump(robot, peer, 0.5, every=drive(True))
    peer.got["cmd"].clear()
    pump(robot, peer, 0.3, every=drive(True))
    assert peer.got["cmd"] and all(abs(c.twist.linear.x - 0.3) < 1e-9 for c in peer.got["cmd"])
    # odometry stops; the behavior keeps commanding: zero after the stale timeout
    stopped = time.monotonic()
    peer.got["cmd"].clear()
    pump(robot, peer, 1.2, every=drive(False))
    late = list(peer.got["cmd"])
    assert late, "commands must keep coming"
    assert late[-1].twist.linear.x == 0.0
    assert sum(c.twist.linear.x == 0.0 for c in late) >= 5
    assert any("no fresh odometry" in w for w in robot.warnings)
    assert time.monotonic() - stopped >= ROS.behaviour.command_rate ** -1


def test_tick_stall_stops_the_base_then_leaves_cmd_vel_alone(pair):
    robot, peer = pair
    feed_state(robot, peer)
    robot.set_base_velocity(0.4, 0.0, 0.0)
    pump(robot, peer, 1.2, every=lambda: peer.odom((1.0, 2.0, 0.5)))
    xs = [c.twist.linear.x for c in peer.got["cmd"]]
    assert xs[0] == 0.4 and xs[-1] == 0.0
    n = len(peer.got["cmd"])
    pump(robot, peer, 0.3, every=lambda: peer.odom((1.0, 2.0, 0.5)))
    assert len(peer.got["cmd"]) == n  # silent again: Nav2 may drive


def test_malformed_and_wrong_frame_messages_are_dropped_with_a_warning(pair, capfd):
    robot, peer = pair
    feed_state(robot, peer, pose=(1.0, 2.0, 0.5))
    bad_nan = m.make_odometry((np.nan, 0.0, 0.0), (0, 0, 0), peer.now())
    bad_frame = m.make_odometry((9.0, 9.0, 0.0), (0, 0, 0), peer.now(), frame_id="world")
    bad_child = m.make_odometry((9.0, 9.0, 0.0), (0, 0, 0), peer.now(), child_frame_id="map")
    bad_joints = JointState(name=["arm_left_1_joint", "arm_left_2_joint"], position=[1.0])
    bad_amcl = m.make_pose_with_covariance((7.0, 7.0, 0.0), None, "odom", peer.now())
    bad_persons = sm.xyz_to_cloud(np.ones((3, 3)), "map", peer.now())  # no track_id field
    for msg in (bad_nan, bad_frame, bad_child):
        peer.pub["odom"].publish(msg)
    peer.pub["joints"].publish(bad_joints)
    peer.pub["amcl"].publish(bad_amcl)
    peer.pub["persons"].publish(bad_persons)
    pump(robot, peer, 2.0, until=lambda: sum(robot.dropped.values()) >= 6)
    assert robot.dropped[T.odom] == 3 and robot.dropped[T.joint_states] == 1
    assert robot.dropped[T.map_pose] == 1 and robot.dropped[T.persons] == 1
    st = robot.state()
    assert np.allclose(st.pose, (1.0, 2.0, 0.5)) and st.joint_positions["arm_left_1_joint"] == 0.0
    assert robot.scene_model().persons == []
    assert any("frame_id 'world'" in w for w in robot.warnings)
    err = capfd.readouterr().err
    assert "dropped a message on /mobile_base_controller/odom" in err


def test_virtual_cloud_decodes_to_the_given_points_and_clears(pair):
    robot, peer = pair
    pts = np.random.default_rng(5).uniform(-3, 3, size=(57, 3))
    pts[:, 2] = 0.1
    robot.publish_virtual_obstacles(pts, robot.now())
    pump(robot, peer, 1.0, until=lambda: any(c.width == 57 for c in peer.got["cloud"]))
    cloud = [c for c in peer.got["cloud"] if c.width == 57][-1]
    assert cloud.header.frame_id == "base_link"
    assert [f.name for f in cloud.fields] == ["x", "y", "z"]
    back = sm.cloud_to_xyz(cloud)
    assert np.allclose(back, pts.astype(np.float32), atol=0) and np.allclose(back, pts, atol=1e-6)
    robot.publish_virtual_obstacles(np.zeros((0, 3)), robot.now())
    peer.got["cloud"].clear()
    pump(robot, peer, 0.5, until=lambda: len(peer.got["cloud"]) >= 2)
    assert all(c.width == 0 for c in peer.got["cloud"])
    # a fixed rate: several clouds in half a second even without new calls
    robot.publish_virtual_obstacles(pts[:4], robot.now())
    peer.got["cloud"].clear()
    pump(robot, peer, 0.5)
    assert 3 <= len(peer.got["cloud"]) <= 7


@pytest.mark.parametrize("pair", [{"ros": {"behaviour": {"virtual_cloud_stale": 0.3}}}],
                         indirect=True)
def test_virtual_cloud_goes_empty_when_the_producer_stops(pair):
    robot, peer = pair
    robot.publish_virtual_obstacles(np.ones((5, 3)), robot.now())
    pump(robot, peer, 0.25, until=lambda: any(c.width == 5 for c in peer.got["cloud"]))
    pump(robot, peer, 0.6)
    assert peer.got["cloud"][-1].width == 0


@pytest.mark.parametrize("pair", [{"config": {"nav": {"progress_timeout": 0.6}}, **GOAL_POSE}],
                         indirect=True)
def test_navigation_over_goal_pose_arrival_no_progress_and_cancel(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    nav = robot.navigate_to((2.0, 1.0, 0.5))
    pump(robot, peer, 1.0, until=lambda: peer.got["goal"])
    goal = peer.got["goal"][-1]
    assert goal.header.frame_id == "map"
    assert np.allclose(m.pose_to_pose2d(goal.pose), (2.0, 1.0, 0.5))
    assert nav.status().state is ActionState.RUNNING
    # Nav2 drives there: the odometry (and AMCL) follow
    pose = {"p": np.array([0.0, 0.0, 0.0])}

    def drive():
        pose["p"] = pose["p"] + 0.02 * (np.array([2.0, 1.0, 0.5]) - pose["p"]) / max(
            np.linalg.norm(np.array([2.0, 1.0, 0.5]) - pose["p"]), 0.02)
        peer.odom(pose["p"])
    assert pump(robot, peer, 4.0, every=drive,
                until=lambda: nav.status().state is ActionState.SUCCEEDED)
    assert nav.status().progress == 1.0
    # stuck: no progress for progress_timeout -> FAILED no_progress, goal reset to the pose
    nav2 = robot.navigate_to((5.0, 1.0, 0.0))
    peer.got["goal"].clear()
    assert pump(robot, peer, 2.0, every=lambda: peer.odom(pose["p"]),
                until=lambda: nav2.status().state is ActionState.FAILED)
    assert nav2.status().failure == "no_progress"
    assert pump(robot, peer, 0.5, until=lambda: bool(peer.got["goal"]) and np.allclose(
        m.pose_to_pose2d(peer.got["goal"][-1].pose), pose["p"], atol=1e-6))
    # cancel: current pose as goal, zero velocity; a new goal supersedes a running one
    nav3 = robot.navigate_to((5.0, 1.0, 0.0))
    nav4 = robot.navigate_to((6.0, 1.0, 0.0))
    assert nav3.status().state is ActionState.CANCELLED
    peer.got["goal"].clear()
    peer.got["cmd"].clear()
    nav4.cancel()
    assert nav4.status().state is ActionState.CANCELLED
    def goal_is_pose():
        return bool(peer.got["goal"]) and np.allclose(
            m.pose_to_pose2d(peer.got["goal"][-1].pose), pose["p"], atol=1e-6)
    assert pump(robot, peer, 0.5, until=lambda: goal_is_pose() and peer.got["cmd"])
    assert peer.got["cmd"][-1].twist.linear.x == 0.0
    bad = robot.navigate_to((np.nan, 0.0, 0.0))
    assert bad.status().failure == "bad_goal"


@pytest.mark.parametrize("pair", [{"ros": {"behaviour": {"trajectory_time_tolerance": 0.3}, **TOPICS}}],
                         indirect=True)
def test_arm_head_gripper_trajectories_over_topics_and_their_handles(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    target = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    h = robot.move_arm_joints({"left": target}, duration=0.4)
    pump(robot, peer, 1.0, until=lambda: peer.got["traj"])
    topic, traj = peer.got["traj"][-1]
    assert topic == "/arm_left_controller/joint_trajectory"
    names, q, t = m.parse_joint_trajectory(traj)
    assert names == robot.arm_joint_names("left") and np.allclose(q[-1], target)
    # jerk-limited (ruckig) and sampled: at least the given duration, within the joint limits
    assert t[-1] >= 0.4 and len(t) > 3 and np.all(np.diff(t) > 0)
    vel = np.array([p.velocities for p in traj.points])
    assert np.all(np.abs(vel) <= robot.config.grasp.max_joint_vel + 1e-9)
    assert np.allclose(vel[-1], 0.0) and np.allclose(q[0], 0.0, atol=0.05)
    assert h.status().state is ActionState.RUNNING
    joints = dict(ALL_JOINTS)
    joints.update(dict(zip(names, target, strict=True)))
    assert pump(robot, peer, 1.0, every=lambda: peer.joints(joints),
                until=lambda: h.status().state is ActionState.SUCCEEDED)
    # never reached: FAILED after duration + tolerance
    h2 = robot.move_arm_joints({"right": [0.05] * 7}, duration=0.2)
    assert pump(robot, peer, 1.5, every=lambda: peer.joints(joints),
                until=lambda: h2.done)
    assert h2.status().failure == "not_reached"
    assert robot.move_arm_joints({"left": [0.0] * 6}).status().failure == "bad_target"
    assert robot.move_arm_cartesian({"left": [np.eye(4)]}).status().failure == "ik_unreachable"
    # head: a point straight ahead at head height, then one to the left
    peer.got["traj"].clear()
    origin = np.array(ROS.head.pan_origin)
    robot.look_at(origin + (2.0, 2.0, 0.0), frame="base_link")
    pump(robot, peer, 1.0, until=lambda: peer.got["traj"])
    topic, traj = peer.got["traj"][-1]
    assert topic == T.head_trajectory
    assert np.allclose(m.parse_joint_trajectory(traj)[1][-1], (math.pi / 4, 0.0), atol=1e-9)
    assert robot.look_at((np.nan, 0, 0)).status().failure == "bad_target"
    # gripper: closing on an object stops the fingers at 2 cm -> grasp detected
    g = robot.set_grippers(["left"], closed=True)
    held = dict(joints)
    held.update({n: 0.02 for n in ROS.joints.grippers["left"]})
    assert pump(robot, peer, 1.5, every=lambda: peer.joints(held), until=lambda: g.done)
    assert g.status().state is ActionState.SUCCEEDED, g.status()
    assert "stopped" in g.status().message
    assert robot.grasp_detected("left") and not robot.grasp_detected("right")
    # a held object shakes the fingers while the base pushes it: still held
    shaking = {n: 0.05 for n in ROS.joints.grippers["left"]}
    assert pump(robot, peer, 0.5, every=lambda: peer.joints(held, {**{n: 0.0 for n in joints},
                                                                   **shaking}))
    assert robot.subscriptions.joint_speed(ROS.joints.grippers["left"][0]) > ROS.behaviour.grasp_stall_velocity
    assert robot.grasp_detected("left")
    empty = dict(held)
    empty.update({n: 0.0 for n in ROS.joints.grippers["left"]})
    pump(robot, peer, 0.6, every=lambda: peer.joints(empty))
    assert not robot.grasp_detected("left")  # closed fully: nothing in the hand
    robot.set_grippers(["left"], closed=False)
    assert not robot.grasp_detected("left")


class _GantryKinematics:
    """A test double of the kinematics protocol: joints 1-3 are the grasp point's x, y, z."""

    def forward(self, arm, q):
        pose = np.eye(4)
        pose[:3, 3] = q[:3]
        return pose

    def inverse(self, arm, target, seed):
        if np.linalg.norm(target[:3, 3]) > 1.0:
            return None
        q = np.array(seed, dtype=float)
        q[:3] = target[:3, 3]
        return q


@pytest.mark.parametrize("pair", [{"kinematics": _GantryKinematics(), "ros": TOPICS}], indirect=True)
def test_cartesian_path_through_kinematics(pair):
    robot, peer = pair
    feed_state(robot, peer)
    assert np.allclose(robot.state().ee_position("left"), 0.0)
    wp = [np.eye(4), np.eye(4)]
    wp[0][:3, 3], wp[1][:3, 3] = (0.3, 0.0, 0.0), (0.3, 0.2, 0.0)
    h = robot.move_arm_cartesian({"left": wp}, speed=0.5)
    pump(robot, peer, 1.0, until=lambda: peer.got["traj"])
    names, q, t = m.parse_joint_trajectory(peer.got["traj"][-1][1])
    assert q.shape == (2, 7) and np.allclose(q[:, :3], [[0.3, 0, 0], [0.3, 0.2, 0]])
    assert np.allclose(t, [0.6, 1.0])
    assert h.status().state is ActionState.RUNNING
    far = np.eye(4)
    far[:3, 3] = (2.0, 0.0, 0.0)
    assert robot.move_arm_cartesian({"left": [far]}).status().failure == "ik_unreachable"


def test_compliance_service_round_trip(pair):
    robot, peer = pair
    assert pump(robot, peer, 2.0, until=robot.compliance.client.service_is_ready)
    robot.set_compliance(True, payload_kg=7.5)
    req = robot.compliance_request()
    assert pump(robot, peer, 2.0, until=lambda: req.done)
    assert req.status().state is ActionState.SUCCEEDED and robot.compliance_enabled()
    assert peer.service_calls == [True]
    pump(robot, peer, 0.5, until=lambda: peer.got["payload"])
    assert peer.got["payload"][-1].data == 7.5
    robot.set_compliance(False)
    assert pump(robot, peer, 2.0, until=lambda: robot.compliance_request().done)
    assert not robot.compliance_enabled() and peer.service_calls == [True, False]


@pytest.mark.parametrize("pair", [{"compliance_ok": None}], indirect=True)
def test_compliance_without_service_is_a_named_failure(pair):
    robot, peer = pair
    robot.set_compliance(True, 5.0)
    assert robot.compliance_request().status().failure == "service_unavailable"
    assert not robot.compliance_enabled()


def test_sensors_rgbd_laser_and_latched_map(pair):
    robot, peer = pair
    occ = np.zeros((20, 30), dtype=bool)
    occ[0, :] = True
    peer.pub["map"].publish(sm.static_map_to_grid(StaticMap(occ, 0.1, (-1.0, -1.0)), "map", 0.0))
    optical = np.array([[0.0, 0.0, 1.0, 0.2], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.3],
                        [0.0, 0.0, 0.0, 1.0]])
    TfBroadcaster(peer.node, ROS).send_static([("base_link", "cam", 0.0, optical)])
    intr = CameraIntrinsics.from_fov(8, 6, 45.0)
    rgb = np.random.default_rng(7).integers(0, 255, size=(6, 8, 3), dtype=np.uint8)
    depth = np.full((6, 8), 2.0, dtype=np.float32)
    scan = ScanData(ranges=np.array([1.0, 2.0, np.inf]), angle_min=-0.1, angle_increment=0.1,
                    range_min=0.05, range_max=10.0, stamp=3.0)

    def sensors():  # a camera and a laser publish continuously (volatile)
        peer.pub["rgb"].publish(sm.numpy_to_image(rgb, "rgb8", "cam", 3.0))
        peer.pub["depth"].publish(sm.numpy_to_image(depth, "32FC1", "cam", 3.0))
        peer.pub["info"].publish(sm.intrinsics_to_camera_info(intr, "cam", 3.0))
        peer.pub["scan"].publish(sm.laser_scan_to_msg(scan))
    assert pump(robot, peer, 2.0, every=sensors, until=lambda: robot.rgbd() is not None
                and robot.laser_scan() is not None and robot.subscriptions.static_map is not None)
    frame = robot.rgbd()
    assert np.array_equal(frame.rgb, rgb) and np.allclose(frame.depth, 2.0)
    assert frame.intrinsics == intr and frame.frame_id == "base_link" and frame.stamp == 3.0
    # a depth image of another instant (its colour image lost): no RGB-D frame from the pair
    peer.pub["depth"].publish(sm.numpy_to_image(depth, "32FC1", "cam", 3.5))
    assert pump(robot, peer, 2.0, until=lambda: robot.rgbd() is None)
    assert any("not of the same instant" in w for w in robot.warnings)
    assert pump(robot, peer, 2.0, every=sensors, until=lambda: robot.rgbd() is not None)
    assert np.allclose(frame.camera_pose, optical, atol=1e-9)  # from TF at the image's stamp
    assert np.allclose(robot.laser_scan().points(), np.array([[1.202, 0.0], [2.202, 0.0]])
                       + np.array([[np.cos(-0.1) - 1, np.sin(-0.1)], [0, 0]]), atol=1e-6)
    smap = robot.static_map()
    assert np.array_equal(smap.occupancy, occ) and smap.origin == (-1.0, -1.0)
    # a late-joining robot still gets the latched map
    late = Ros2Robot(Config(), ROS, "late_robot", domain_id=DOMAIN_ID)
    try:
        assert pump(late, peer, 3.0, until=lambda: late.subscriptions.static_map is not None)
    finally:
        late.close()


def test_background_spin_thread_and_clean_close():
    peer = Peer()
    robot = Ros2Robot(Config(), ROS, "bg_robot", domain_id=DOMAIN_ID, background=True)
    try:
        end = time.monotonic() + EVENT_TIMEOUT
        while robot.subscriptions.missing_topics() and time.monotonic() < end:
            peer.odom((0.0, 0.0, 0.0))
            peer.joints(ALL_JOINTS)
            peer.amcl((0.0, 0.0, 0.0))
            peer.executor.spin_once(timeout_sec=0.02)
        assert robot.wait_for_state(1.0)
        assert robot._thread is not None and robot._thread.is_alive()
    finally:
        robot.close()
        peer.close()
    assert not robot._thread.is_alive()
    robot.close()  # idempotent


@pytest.mark.parametrize("pair", [GOAL_POSE], indirect=True)
def test_navigation_over_goal_pose_stops_on_stale_odometry_and_on_stalled_ticks(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    # odometry stops while the tree keeps polling: stale_state, the goal is reset to the pose
    nav = robot.navigate_to((3.0, 0.0, 0.0))
    assert pump(robot, peer, 2.0, until=lambda: nav.status().state is ActionState.FAILED)
    assert nav.status().failure == "stale_state"
    assert pump(robot, peer, 0.5, until=lambda: len(peer.got["goal"]) >= 2)
    assert np.allclose(m.pose_to_pose2d(peer.got["goal"][-1].pose), 0.0)
    # odometry flows but the tree stops polling: tick_stall, stopped without anyone asking
    pump(robot, peer, 0.2, every=lambda: peer.odom((0.0, 0.0, 0.0)))
    nav2 = robot.navigate_to((3.0, 0.0, 0.0))
    assert nav2 is not nav
    pump(robot, peer, 1.0, every=lambda: peer.odom((0.0, 0.0, 0.0)))
    assert nav2.status().failure == "tick_stall"
    assert any("not polled" in w for w in robot.warnings)


@pytest.mark.parametrize("pair", [GOAL_POSE], indirect=True)
def test_update_goal_resends_only_moved_goals(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    nav = robot.navigate_to((2.0, 0.0, 0.0))
    assert pump(robot, peer, 1.0, until=lambda: len(peer.got["goal"]) == 1)
    nav.update_goal((2.01, 0.0, 0.01))  # jitter of a per-tick re-evaluation: kept
    nav.update_goal((np.nan, 0.0, 0.0))  # ignored
    nav.update_goal((2.0, 1.0, 0.0))  # the person switched side: re-sent
    assert pump(robot, peer, 1.0, every=lambda: peer.odom((0.0, 0.0, 0.0)),
                until=lambda: len(peer.got["goal"]) >= 2)
    pump(robot, peer, 0.2, every=lambda: (peer.odom((0.0, 0.0, 0.0)), nav.status()))
    assert len(peer.got["goal"]) == 2
    assert np.allclose(m.pose_to_pose2d(peer.got["goal"][-1].pose), (2.0, 1.0, 0.0))
    assert np.allclose(nav.goal, (2.0, 1.0, 0.0))


def test_virtual_points_computed_for_an_old_stamp_are_not_published(pair):
    robot, peer = pair
    robot.publish_virtual_obstacles(np.ones((5, 3)), robot.now() - 10.0)
    pump(robot, peer, 0.4, until=lambda: len(peer.got["cloud"]) >= 2)
    assert peer.got["cloud"] and all(c.width == 0 for c in peer.got["cloud"])
    robot.publish_virtual_obstacles(np.ones((5, 3)), float("nan"))  # unknown stamp: now
    assert pump(robot, peer, 0.5, until=lambda: peer.got["cloud"][-1].width == 5)


def test_a_map_fix_before_any_odometry_is_dead_reckoned_afterwards(pair):
    robot, peer = pair
    assert pump(robot, peer, 2.0, every=lambda: (peer.amcl((3.0, 0.0, 0.0)),
                                                 peer.joints(ALL_JOINTS)),
                until=lambda: robot.subscriptions.map_fix is not None and robot.subscriptions.joint_pos)
    assert pump(robot, peer, 1.0, every=lambda: peer.odom((10.0, 10.0, 0.0)),
                until=lambda: robot.wait_for_state(0.0))
    pump(robot, peer, 0.8, every=lambda: peer.odom((10.5, 10.0, 0.0)))
    assert not robot.subscriptions.is_stale()  # odometry keeps the AMCL fix fresh
    assert np.allclose(robot.state().pose, (3.5, 0.0, 0.0), atol=1e-9)


def test_touchscreen_entry_comes_from_its_latched_topic(pair):
    """The baseline's touchscreen over ROS: the latest entry, None for ``null``, malformed
    entries dropped and counted."""
    from std_msgs.msg import String

    from anticipate.robot.ros2.messages import MalformedMessage
    from anticipate.robot.ros2.state import parse_touchscreen

    assert parse_touchscreen("null") is None and parse_touchscreen("{}") is None
    assert parse_touchscreen('{"table": "t1", "side": -1, "end_xy": [1, 2]}')["end_xy"] == [1, 2]
    for bad in ("not json", '{"table": "t1", "side": 0}', '{"side": 1}', "[1]"):
        with pytest.raises(MalformedMessage):
            parse_touchscreen(bad)
    robot, peer = pair
    assert robot.touchscreen_input() is None
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = peer.node.create_publisher(String, T.touchscreen, latched)
    pub.publish(String(data='{"table": "table_2", "side": 1}'))
    assert pump(robot, peer, 3.0, until=lambda: robot.touchscreen_input() is not None)
    assert robot.touchscreen_input() == {"table": "table_2", "side": 1}
    pub.publish(String(data='{"table": "table_2", "side": 2}'))
    assert pump(robot, peer, 3.0, until=lambda: robot.dropped[T.touchscreen] == 1)
    assert robot.touchscreen_input() == {"table": "table_2", "side": 1}  # the bad one is ignored
    pub.publish(String(data="null"))
    assert pump(robot, peer, 3.0, until=lambda: robot.touchscreen_input() is None)


# ---- the actions --------------------------------------------------------------------------
def _cancel_all(robot, peer, action: str, every=None) -> None:
    """Cancels every goal of ``action`` from another client (as ``ros2 action`` could);
    ``every()`` runs each round (the tree's ticks)."""
    from action_msgs.srv import CancelGoal

    client = peer.node.create_client(CancelGoal, f"{action}/_action/cancel_goal")
    assert pump(robot, peer, 0.1, every=every, until=client.service_is_ready)
    future = client.call_async(CancelGoal.Request())  # a zero goal id and stamp: all goals
    assert pump(robot, peer, 0.1, every=every, until=future.done)
    peer.node.destroy_client(client)


def _feedback(handle, distance: float) -> None:
    handle.publish_feedback(NavigateToPose.Feedback(distance_remaining=distance))


def test_navigation_action_goal_feedback_result_codes_and_preemption(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    nav = None

    def tick():  # the robot stands (its state stays fresh) and the tree polls the navigation
        peer.odom((0.0, 0.0, 0.0))
        if nav is not None:
            nav.status()
    assert pump(robot, peer, 0.1, every=tick, until=robot._nav_client.server_is_ready)
    nav = robot.navigate_to((2.0, 1.0, 0.5))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: peer.nav_goals)
    goal = peer.nav_goals[0].request
    assert goal.pose.header.frame_id == "map" and goal.behavior_tree == ""
    assert np.allclose(m.pose_to_pose2d(goal.pose.pose), (2.0, 1.0, 0.5))
    # Nav2 knows no path yet (0 m), then 4 m along its path, then 1 m: the progress follows
    _feedback(peer.nav_goals[0], 0.0)
    _feedback(peer.nav_goals[0], 4.0)
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav._remaining == pytest.approx(4.0))
    _feedback(peer.nav_goals[0], 1.0)
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().progress == pytest.approx(0.75))
    assert nav.status().state is ActionState.RUNNING and nav.status().message == "1.00 m to go"
    # a moved goal is a new goal; Nav2 ends the old one aborted, which does not end this navigation
    nav.update_goal((3.0, 1.0, 0.0))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: len(peer.nav_goals) == 2)
    assert np.allclose(m.pose_to_pose2d(peer.nav_goals[1].request.pose.pose), (3.0, 1.0, 0.0))
    end_goal(peer.nav_goals[0], "aborted", NavigateToPose.Result())
    pump(robot, peer, 0.3, every=tick)
    assert nav.status().state is ActionState.RUNNING
    # Nav2 aborts with a code: a named failure as soon as the result arrives
    end_goal(peer.nav_goals[1], "aborted", NavigateToPose.Result(error_code=208, error_msg="no valid path"))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().state.done)
    assert nav.status().failure == "nav_aborted" and "error 208: no valid path" in nav.status().message
    # someone else cancels the goal
    nav = robot.navigate_to((1.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: len(peer.nav_goals) == 3)
    _cancel_all(robot, peer, ROS.navigation.action, every=tick)
    assert pump(robot, peer, 0.1, every=tick,
                until=lambda: peer.nav_goals[2].status == GoalStatus.STATUS_CANCELING)
    end_goal(peer.nav_goals[2], "canceled", NavigateToPose.Result())
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().state.done)
    assert nav.status().failure == "nav_canceled", nav.status()
    # Nav2 succeeds while the robot stands 5 m away: not at the handle's goal
    nav = robot.navigate_to((5.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: len(peer.nav_goals) == 4)
    end_goal(peer.nav_goals[3], "succeeded", NavigateToPose.Result())
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().message == "Nav2 reached its goal")
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().state.done)
    assert nav.status().failure == "not_at_goal" and "5.000 m" in nav.status().message
    # ... and at the goal
    nav = robot.navigate_to((0.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: len(peer.nav_goals) == 5)
    end_goal(peer.nav_goals[4], "succeeded", NavigateToPose.Result())
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().state.done)
    assert nav.status().state is ActionState.SUCCEEDED
    # cancel: a cancel request reaches Nav2
    nav = robot.navigate_to((4.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: len(peer.nav_goals) == 6)
    nav.cancel()
    assert nav.status().state is ActionState.CANCELLED
    assert pump(robot, peer, 0.1, every=tick, until=lambda: peer.cancels and peer.cancels[-1] == peer.nav_goals[5])
    # a refused goal
    peer.reject = True
    nav = robot.navigate_to((4.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, every=tick, until=lambda: nav.status().state.done)
    assert nav.status().failure == "nav_rejected"


def test_navigation_action_cancelled_on_stale_odometry_and_on_stalled_ticks(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    assert pump(robot, peer, 2.0, until=robot._nav_client.server_is_ready)
    # odometry stops while the tree keeps polling: stale_state, and Nav2's goal is cancelled
    nav = robot.navigate_to((3.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, until=lambda: nav.status().state.done)
    assert nav.status().failure == "stale_state"
    assert pump(robot, peer, 0.1, until=lambda: len(peer.cancels) == 1 and peer.nav_goals)
    assert peer.cancels[0] == peer.nav_goals[0]
    # odometry flows but the tree stops polling: tick_stall, Nav2's goal cancelled unasked
    pump(robot, peer, 0.2, every=lambda: peer.odom((0.0, 0.0, 0.0)))
    nav = robot.navigate_to((3.0, 0.0, 0.0))
    assert pump(robot, peer, 0.1, every=lambda: peer.odom((0.0, 0.0, 0.0)),
                until=lambda: len(peer.cancels) == 2)
    assert nav.status().failure == "tick_stall" and peer.cancels[1] == peer.nav_goals[1]


@pytest.mark.parametrize("pair", [{"ros": {"controllers": {
    "path_tolerance": {"arm_left_2_joint": 0.05}, "goal_tolerance": {"arm_left_1_joint": 0.01}}}}],
    indirect=True)
def test_trajectory_actions_carry_tolerances_and_their_results_name_the_failure(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    def joints():  # the driver's loop
        peer.joints(ALL_JOINTS)
    assert pump(robot, peer, 0.1, every=joints,
                until=lambda: all(c.server_is_ready() for c in robot.trajectories.clients.values()))
    target = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    h = robot.move_arm_joints({"left": target, "right": target}, duration=0.4)
    assert pump(robot, peer, 0.1, every=joints, until=lambda: len(peer.traj_goals) == 2)
    goals = dict(peer.traj_goals)
    left = goals["arm_left"].request
    assert list(left.trajectory.joint_names) == robot.arm_joint_names("left")
    assert np.allclose(left.trajectory.points[-1].positions, target)
    tol = {t.name: t.position for t in left.goal_tolerance}
    assert tol["arm_left_1_joint"] == 0.01 and tol["arm_left_3_joint"] == ROS.behaviour.joint_tolerance
    assert [(t.name, t.position) for t in left.path_tolerance] == [("arm_left_2_joint", 0.05)]
    assert m.duration_to_sec(left.goal_time_tolerance) == ROS.behaviour.trajectory_time_tolerance
    assert goals["arm_right"].request.path_tolerance == []
    # one arm succeeds, the other violates its path tolerance: the motion fails with that
    end_goal(goals["arm_left"], "succeeded", FollowJointTrajectory.Result())
    pump(robot, peer, 0.2, every=joints)
    assert h.status().state is ActionState.RUNNING
    R = FollowJointTrajectory.Result
    end_goal(goals["arm_right"], "aborted", R(error_code=R.PATH_TOLERANCE_VIOLATED,
                                              error_string="arm_right_4_joint off its path"))
    assert pump(robot, peer, 0.1, every=joints, until=lambda: h.status().state.done)
    assert h.status().failure == "path_tolerance_violated"
    assert "arm_right" in h.status().message and "arm_right_4_joint off its path" in h.status().message
    # the head misses its goal
    head = robot.look_at((3.0, 0.0, 1.2))
    assert pump(robot, peer, 0.1, every=joints, until=lambda: len(peer.traj_goals) == 3)
    assert peer.traj_goals[2][0] == "head"
    end_goal(peer.traj_goals[2][1], "aborted", R(error_code=R.GOAL_TOLERANCE_VIOLATED))
    assert pump(robot, peer, 0.1, every=joints, until=lambda: head.status().state.done)
    assert head.status().failure == "goal_tolerance_violated"
    # a gripper closing on an object: the fingers stop at 2 cm, which is success, whatever the
    # controller then says of its goal tolerance
    held = dict(ALL_JOINTS)
    held.update({n: 0.02 for n in ROS.joints.grippers["left"]})
    g = robot.set_grippers(["left"], closed=True)
    assert pump(robot, peer, 0.1, every=lambda: peer.joints(held), until=lambda: len(peer.traj_goals) == 4)
    key, handle = peer.traj_goals[3]
    assert key == "gripper_left"
    assert {t.position for t in handle.request.goal_tolerance} == {ROS.behaviour.gripper_tolerance}
    pump(robot, peer, 0.4, every=lambda: peer.joints(held))
    end_goal(handle, "aborted", R(error_code=R.GOAL_TOLERANCE_VIOLATED))
    assert pump(robot, peer, 0.1, every=lambda: peer.joints(held), until=lambda: g.status().state.done)
    assert g.status().state is ActionState.SUCCEEDED and "stopped" in g.status().message
    # cancel reaches the controller; a refused goal is named
    h = robot.move_arm_joints({"left": [0.0] * 7}, duration=0.4)
    assert pump(robot, peer, 0.1, every=joints, until=lambda: len(peer.traj_goals) == 5)
    h.cancel()
    assert h.status().state is ActionState.CANCELLED
    assert pump(robot, peer, 0.1, every=joints, until=lambda: peer.cancels
                and peer.cancels[-1] == peer.traj_goals[4][1])
    peer.reject = True
    h = robot.move_arm_joints({"left": target}, duration=0.4)
    assert pump(robot, peer, 0.1, every=joints, until=lambda: h.status().state.done)
    assert h.status().failure == "trajectory_rejected"


@pytest.mark.parametrize("pair", [{"ros": {"controllers": {"head": "/nobody/follow_joint_trajectory",
                                                           "server_timeout": 0.3}}}], indirect=True)
def test_a_controller_without_an_action_server_is_a_named_failure(pair):
    robot, peer = pair
    feed_state(robot, peer, pose=(0.0, 0.0, 0.0))
    head = robot.look_at((3.0, 0.0, 1.2))
    assert head.status().state is ActionState.RUNNING  # waiting for the server
    assert pump(robot, peer, 0.1, every=lambda: peer.joints(ALL_JOINTS),
                until=lambda: head.status().state.done)
    assert head.status().failure == "controller_unavailable"
    assert "/nobody/follow_joint_trajectory" in head.status().message
