"""``Ros2Robot`` against ``RobotSideNode`` (domain 73): a closed loop through DDS on loopback.

The robot side integrates the base commands into odometry, serves ``NavigateToPose`` (recording
the goals) and ``FollowJointTrajectory`` (joints jump to the last point) and echoes the joints as
joint states, as a simulator bridge would.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from _ros_env import EVENT_TIMEOUT, loopback_domain
from anticipate.config import Config
from anticipate.geometry import se2_compose
from anticipate.robot.interface import ActionState, ActionStatus, CameraIntrinsics, LaserScan, RGBDFrame
from anticipate.robot.ros2.backend import Ros2Robot
from anticipate.robot.ros2.config import Ros2Config, apply_ros2_overrides
from anticipate.robot.ros2.tf_broadcast import TfBroadcaster
from anticipate.scene import StaticMap
from anticipate.sim.ros2.robot_side_node import RobotSideNode

pytestmark = pytest.mark.ros2

DOMAIN_ID = 73


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


ROS = apply_ros2_overrides(Ros2Config(), {"behaviour": {"use_odom_as_map": True}})


class KinematicRobot:
    """A base that integrates its velocity command and joints that jump to their targets; the
    target of the robot side's action servers (a navigation that runs until cancelled)."""

    def __init__(self) -> None:
        self.pose = np.zeros(3)
        self.cmd = np.zeros(3)
        self.cmd_log: list[tuple[float, np.ndarray]] = []
        self.goals: list[np.ndarray] = []
        self.joints = {n: 0.0 for names in ROS.joints.arms.values() for n in names}
        self.joints.update({n: 0.0 for n in ROS.joints.head})
        self.joints.update({n: ROS.joints.gripper_open for names in ROS.joints.grippers.values()
                            for n in names})
        self.trajectories: list[tuple[str, list[str], np.ndarray, np.ndarray]] = []
        self.compliance: list[tuple[bool, float]] = []
        self.cloud = np.zeros((0, 3))
        self.navigating = False
        self.side = RobotSideNode(ROS, domain_id=DOMAIN_ID, on_cmd_vel=self._on_cmd,
                                  on_compliance=self._on_compliance,
                                  on_virtual_cloud=self._on_cloud, navigation=self, joints=self)

    # ---- the NavigateToPose server's target ---------------------------------------------
    def start_navigation(self, goal: np.ndarray, stamp: float) -> None:
        self.goals.append(np.asarray(goal, dtype=float))
        self.navigating = True

    def cancel_navigation(self) -> None:
        self.navigating = False

    def navigation_status(self) -> ActionStatus | None:
        return ActionStatus(ActionState.RUNNING if self.navigating else ActionState.CANCELLED)

    def navigation_feedback(self) -> tuple[np.ndarray, float, float]:
        return self.pose.copy(), float(np.hypot(*(self.goals[-1][:2] - self.pose[:2]))), 0.0

    # ---- the FollowJointTrajectory servers' target --------------------------------------
    def has_joints(self, names) -> bool:
        return all(n in self.joints for n in names)

    def joint_states(self) -> tuple[dict[str, float], dict[str, float]]:
        return dict(self.joints), {}

    def play(self, controller, names, positions, times, start) -> None:
        self._on_traj(controller.key, list(names), positions, times)

    def hold(self, controller, names) -> None:
        pass

    def tracks(self, name: str) -> bool:
        return True

    def _on_cmd(self, v: np.ndarray) -> None:
        self.cmd = v
        self.cmd_log.append((time.monotonic(), v))

    def _on_traj(self, topic, names, q, t) -> None:
        self.trajectories.append((topic, names, q, t))
        self.joints.update(zip(names, q[-1].tolist(), strict=True))

    def _on_compliance(self, enabled: bool, payload: float) -> bool:
        self.compliance.append((enabled, payload))
        return True

    def _on_cloud(self, pts: np.ndarray) -> None:
        self.cloud = pts

    def step(self, dt: float) -> None:
        self.pose = se2_compose(self.pose, self.cmd * dt)
        self.side.publish_odometry(self.pose, self.cmd)
        self.side.publish_joint_states(self.joints)
        self.side.update()


def run(robot: Ros2Robot, sim: KinematicRobot, seconds: float, tick=None, until=None) -> bool:
    """20 Hz ticks and a 50 Hz robot, interleaved in one thread, for ``seconds`` or until
    ``until()`` holds (then at most :data:`EVENT_TIMEOUT`)."""
    end = time.monotonic() + (seconds if until is None else max(seconds, EVENT_TIMEOUT))
    next_tick = next_step = time.monotonic()
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_step:
            sim.step(0.02)
            next_step += 0.02
        if now >= next_tick:
            if tick is not None:
                tick()
            next_tick += 0.05
        robot.spin(0.003)
        sim.side.spin(0.002)
        if until is not None and until():
            return True
    return until() if until is not None else True


@pytest.fixture
def loop():
    sim = KinematicRobot()
    robot = Ros2Robot(Config(), ROS, "closed_loop_robot", domain_id=DOMAIN_ID)
    yield robot, sim
    robot.close()
    sim.side.close()


def test_closed_loop_base_drive_and_stop(loop):
    robot, sim = loop
    assert run(robot, sim, 3.0, until=lambda: robot.wait_for_state(0.0))
    start = robot.state().pose.copy()
    t0 = time.monotonic()
    run(robot, sim, 1.0, tick=lambda: robot.set_base_velocity(0.5, 0.0, 0.2))
    moved = robot.state().pose - start
    assert 0.3 < math.hypot(moved[0], moved[1]) < 0.6
    assert 0.1 < moved[2] < 0.25
    assert all(np.allclose(v, (0.5, 0.0, 0.2)) for t, v in sim.cmd_log if t > t0 + 0.1)
    # the tree stops ticking: the base is stopped by the stall guard
    run(robot, sim, 1.0)
    assert np.allclose(sim.cmd, 0.0)
    assert np.allclose(robot.state().velocity, 0.0)


def test_goal_trajectories_compliance_cloud_and_sensors(loop):
    robot, sim = loop
    assert run(robot, sim, 3.0, until=lambda: robot.wait_for_state(0.0))
    nav = robot.navigate_to((1.0, 0.0, 0.0))
    assert run(robot, sim, 1.0, tick=nav.status, until=lambda: sim.goals)
    assert np.allclose(sim.goals[-1], (1.0, 0.0, 0.0))
    nav.cancel()
    assert run(robot, sim, 1.0, tick=nav.status, until=lambda: not sim.navigating)
    assert sim.side.navigation_server.outcomes[-1][1] == "canceled"
    h = robot.move_arm_joints({"left": [0.1] * 7, "right": [-0.1] * 7}, duration=0.3)
    assert run(robot, sim, 2.0, until=lambda: h.done)
    assert h.status().state is ActionState.SUCCEEDED, h.status()
    assert {tr[0] for tr in sim.trajectories} >= {"arm_left", "arm_right"}
    assert [o[1:3] for o in sim.side.trajectory_servers.outcomes[-2:]] in (
        [("arm_left", "succeeded"), ("arm_right", "succeeded")],
        [("arm_right", "succeeded"), ("arm_left", "succeeded")])
    head = robot.look_at((3.0, 0.0, 1.25), frame="map")
    assert run(robot, sim, 2.0, until=lambda: head.done)
    assert head.status().state is ActionState.SUCCEEDED
    assert run(robot, sim, 2.0, until=robot.compliance.client.service_is_ready)
    robot.set_compliance(True, 7.5)
    assert run(robot, sim, 2.0, until=robot.compliance_enabled)
    assert [c[0] for c in sim.compliance] == [True]
    # payload and request travel on different DDS entities: the newest payload is what counts
    assert run(robot, sim, 1.0, until=lambda: sim.side.payload_kg == 7.5)
    pts = np.array([[1.0, 0.5, 0.1], [2.0, -0.5, 0.1]])
    assert run(robot, sim, 1.0, tick=lambda: robot.publish_virtual_obstacles(pts, robot.now()),
               until=lambda: len(sim.cloud) == 2)
    assert np.allclose(sim.cloud, pts, atol=1e-6)
    # sensors published by the robot side reach the backend's getters
    intr = CameraIntrinsics.from_fov(16, 12, 45.0)
    frame = RGBDFrame(rgb=np.full((12, 16, 3), 9, np.uint8), depth=np.full((12, 16), 1.5, np.float32),
                      intrinsics=intr, camera_pose=np.eye(4), frame_id="base_link", stamp=2.0)
    scan = LaserScan(ranges=np.full(10, 3.0), angle_min=-1.0, angle_increment=0.2,
                     range_min=0.05, range_max=10.0, stamp=2.0)
    sim.side.publish_map(StaticMap(np.eye(5, dtype=bool), 0.5, (0.0, 0.0)))
    camera = np.array([[0.0, 0.0, 1.0, 0.1], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.2],
                       [0.0, 0.0, 0.0, 1.0]])
    TfBroadcaster(sim.side.node, ROS).send_static([(ROS.frames.base, ROS.frames.camera, 0.0, camera)])

    def sensors():
        sim.side.publish_rgbd(frame)
        sim.side.publish_scan(scan)
    assert run(robot, sim, 2.0, tick=sensors, until=lambda: robot.rgbd() is not None
               and robot.laser_scan() is not None and robot.subscriptions.static_map is not None)
    got = robot.rgbd()
    assert np.array_equal(got.rgb, frame.rgb) and np.allclose(got.depth, 1.5)
    assert got.intrinsics == intr
    assert np.allclose(got.camera_pose, camera, atol=1e-9)
    assert np.allclose(robot.laser_scan().ranges, 3.0)
    assert np.array_equal(robot.static_map().occupancy, np.eye(5, dtype=bool))


def test_cartesian_path_with_the_projects_pinocchio_kinematics(loop):
    from anticipate.control.kinematics import ArmKinematics
    from anticipate.robot.model import TIAGO
    from anticipate.robot.ros2.arm_kinematics import PerArmKinematics
    robot, sim = loop
    urdf = TIAGO.urdf
    solvers = {arm: ArmKinematics(urdf, arm, torso=0.15, seed=1) for arm in ("left", "right")}
    robot.kinematics = PerArmKinematics(solvers)
    assert run(robot, sim, 3.0, until=lambda: robot.wait_for_state(0.0))
    lower, upper = solvers["left"].joint_limits()
    q0 = 0.5 * (lower + upper)
    h = robot.move_arm_joints({"left": q0}, duration=0.3)
    assert run(robot, sim, 2.0, until=lambda: h.done) and h.status().state is ActionState.SUCCEEDED
    ee = robot.state().ee_poses["left"]
    assert np.allclose(ee, solvers["left"].fk(q0))
    target = ee.copy()
    target[:3, 3] += (0.05, 0.0, 0.03)
    h = robot.move_arm_cartesian({"left": [target]}, speed=0.2)
    assert h.status().state is ActionState.RUNNING
    assert run(robot, sim, 3.0, until=lambda: h.done) and h.status().state is ActionState.SUCCEEDED
    controller, names, q, t = sim.trajectories[-1]
    assert controller == "arm_left" and len(t) > 3  # dense, timed chain
    along = np.array([solvers["left"].fk(qi)[:3, 3] for qi in q])
    line = target[:3, 3] - ee[:3, 3]
    off_line = np.cross(along - ee[:3, 3], line / np.linalg.norm(line))
    assert np.max(np.linalg.norm(off_line, axis=1)) < 0.01  # a straight Cartesian segment
    reached = robot.state().ee_poses["left"]
    assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) < 0.006
    far = ee.copy()
    far[:3, 3] += (3.0, 0.0, 0.0)
    assert robot.move_arm_cartesian({"left": [far]}).status().failure == "ik_unreachable"
