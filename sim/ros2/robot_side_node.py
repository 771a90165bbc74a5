"""The robot's half of the wire for a simulator: what a TIAGo++'s drivers, controllers, AMCL and
Nav2 do for :class:`~anticipate.robot.ros2.backend.Ros2Robot`.

``RobotSideNode`` publishes the robot's state and turns what the backend sends into plain numpy
callbacks; :class:`~anticipate.sim.ros2.bridge.SimBridge` wires those callbacks to the simulated
robot, and the backend's tests use the node as their robot. A real robot's own drivers do this
instead. Topic names, types and QoS come from the same
:class:`~anticipate.robot.ros2.config.Ros2Config` as the backend's, so both halves always match.

Published (reliable QoS unless said otherwise):

- ``topics.joint_states`` (``sensor_msgs/JointState``), ``topics.odom`` (``nav_msgs/Odometry``,
  ``odom`` -> ``base_link``), ``topics.map_pose`` (``geometry_msgs/PoseWithCovarianceStamped`` in
  ``map``, latched when ``qos.map_pose_transient_local``, as AMCL publishes it);
- ``topics.scan`` (``sensor_msgs/LaserScan``), ``topics.rgb`` / ``topics.depth``
  (``sensor_msgs/Image``, ``rgb8`` / ``32FC1`` metres, NaN where invalid) and
  ``topics.camera_info`` (``sensor_msgs/CameraInfo``), in the camera's optical frame;
- ``topics.map`` (``nav_msgs/OccupancyGrid``, latched when ``qos.map_transient_local``).

Subscribed (reliable), each only when its callback is given: ``topics.cmd_vel``
(``TwistStamped`` or ``Twist``) -> ``on_cmd_vel``; ``topics.goal_pose`` (``PoseStamped`` in
``map``) -> ``on_goal``; every controller's ``JointTrajectory`` topic -> ``on_trajectory``;
``topics.virtual_cloud`` (``PointCloud2``) -> ``on_virtual_cloud``; and always
``topics.compliance_payload`` (``std_msgs/Float64``) -> :attr:`RobotSideNode.payload_kg`.

Served: ``topics.compliance_service`` (``std_srvs/SetBool``) -> ``on_compliance``; the response
is ``success`` with ``message`` ``applied`` / ``refused``, or not ``success`` with the exception's
text when the callback raised (a service always answers). Actions, each only when its target is
given: ``navigation.action`` (``nav2_msgs/NavigateToPose``) over ``navigation``
(:mod:`~anticipate.sim.ros2.navigate_server`), and every controller's
``control_msgs/FollowJointTrajectory`` over ``joints``
(:mod:`~anticipate.sim.ros2.trajectory_servers`); the host calls :meth:`RobotSideNode.update`
in its loop to advance them.

A malformed command is ignored, counted in :attr:`RobotSideNode.rejected` and warned about.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.context import Context
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2
from sensor_msgs.msg import LaserScan as LaserScanMsg
from std_msgs.msg import Float64
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from anticipate.robot.interface import LaserScan, RGBDFrame
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    make_joint_state,
    make_odometry,
    make_pose_with_covariance,
    parse_joint_trajectory,
    parse_pose_stamped,
    parse_twist,
)
from anticipate.robot.ros2.node_base import HostedNode
from anticipate.robot.ros2.sensor_messages import (
    cloud_to_xyz,
    depth_to_image,
    intrinsics_to_camera_info,
    laser_scan_to_msg,
    numpy_to_image,
    static_map_to_grid,
)
from anticipate.scene import StaticMap
from anticipate.sim.ros2.navigate_server import NavigateToPoseServer, NavigationTarget
from anticipate.sim.ros2.trajectory_servers import JointTarget, TrajectoryServers

__all__ = ["RobotSideNode"]

TrajectoryCallback = Callable[[str, list[str], np.ndarray, np.ndarray], None]
"""``(controller topic, joint names, positions (P, J), times from start (P,))``."""


class RobotSideNode(HostedNode):
    """Publishes the robot's state and receives the backend's commands.

    Args:
        ros: Topics, frames, QoS (the same config the backend uses).
        node_name: Name of the node.
        context: An initialised context to live in (None: create and own one, with ``domain_id``).
        on_cmd_vel: Called with ``(v_x, v_y, omega)`` for every base command.
        on_goal: Called with the Nav2 goal ``(x, y, theta)`` in ``map``.
        on_trajectory: Called for every arm, head or gripper trajectory.
        on_compliance: Called with ``(enabled, payload_kg)``; returns whether it was applied.
            None: no compliance service is offered.
        on_virtual_cloud: Called with the ``(N, 3)`` virtual obstacle points in ``base_link``.
        navigation: The navigator a ``NavigateToPose`` server drives (None: no server).
        joints: The joints ``FollowJointTrajectory`` servers move (None: no servers).
        clock: The robot clock of the action servers (None: the node's clock), s.
        on_rejected: Also called with the reason of every rejected command.
    """

    def __init__(self, ros: Ros2Config | None = None, *, node_name: str = "anticipate_robot_side",
                 context: Context | None = None, domain_id: int | None = None,
                 on_cmd_vel: Callable[[np.ndarray], None] | None = None,
                 on_goal: Callable[[np.ndarray], None] | None = None,
                 on_trajectory: TrajectoryCallback | None = None,
                 on_compliance: Callable[[bool, float], bool] | None = None,
                 on_virtual_cloud: Callable[[np.ndarray], None] | None = None,
                 navigation: NavigationTarget | None = None, joints: JointTarget | None = None,
                 clock: Callable[[], float] | None = None,
                 on_rejected: Callable[[str], None] | None = None) -> None:
        self.ros = ros or Ros2Config()
        self._on_rejected = on_rejected
        self.payload_kg = 0.0
        self.rejected = 0
        """Received commands that were malformed and ignored."""
        super().__init__(node_name, context, domain_id)

        t, depth, node = self.ros.topics, self.ros.qos.depth, self.node
        reliable = qos.reliable(depth)
        latched = qos.latched()
        self._pubs = {
            "joints": node.create_publisher(JointState, t.joint_states, reliable),
            "odom": node.create_publisher(Odometry, t.odom, reliable),
            "map_pose": node.create_publisher(PoseWithCovarianceStamped, t.map_pose,
                                              qos.latched(self.ros.qos.map_pose_transient_local)),
            "scan": node.create_publisher(LaserScanMsg, t.scan, reliable),
            "rgb": node.create_publisher(Image, t.rgb, reliable),
            "depth": node.create_publisher(Image, t.depth, reliable),
            "info": node.create_publisher(CameraInfo, t.camera_info, reliable),
            "map": node.create_publisher(OccupancyGrid, t.map,
                                         latched if self.ros.qos.map_transient_local else reliable),
        }

        def guard(fn):
            def cb(msg) -> None:
                try:
                    fn(msg)
                except (MalformedMessage, ValueError) as exc:
                    self.reject(f"ignored a malformed command: {exc}")
            return cb

        cmd_type = TwistStamped if t.cmd_vel_stamped else Twist
        if on_cmd_vel is not None:
            node.create_subscription(cmd_type, t.cmd_vel,
                                     guard(lambda msg: on_cmd_vel(parse_twist(msg))), reliable)
        if on_goal is not None:
            node.create_subscription(
                PoseStamped, t.goal_pose,
                guard(lambda msg: on_goal(parse_pose_stamped(msg, self.ros.frames.map)[0])),
                reliable)
        if on_trajectory is not None:
            for topic in [*t.arm_trajectory.values(), t.head_trajectory,
                          *t.gripper_trajectory.values()]:
                node.create_subscription(
                    JointTrajectory, topic,
                    guard(lambda msg, topic=topic: on_trajectory(topic, *parse_joint_trajectory(msg))),
                    reliable)
        if on_virtual_cloud is not None:
            node.create_subscription(PointCloud2, t.virtual_cloud,
                                     guard(lambda msg: on_virtual_cloud(cloud_to_xyz(msg))),
                                     reliable)
        node.create_subscription(Float64, t.compliance_payload, self._on_payload, reliable)
        if on_compliance is not None:
            def serve(request, response):
                try:
                    ok = bool(on_compliance(bool(request.data), self.payload_kg))
                except Exception as exc:  # a service must always answer
                    ok, response.message = False, f"{type(exc).__name__}: {exc}"
                else:
                    response.message = "applied" if ok else "refused"
                response.success = ok
                return response
            node.create_service(SetBool, t.compliance_service, serve)
        clock = clock or self.now
        self.navigation_server = None if navigation is None else NavigateToPoseServer(
            node, self.ros, navigation, clock, self.reject)
        """The ``NavigateToPose`` server (None without ``navigation``)."""
        self.trajectory_servers = None if joints is None else TrajectoryServers(
            node, self.ros, joints, clock, self.reject)
        """The ``FollowJointTrajectory`` servers (None without ``joints``)."""

    def reject(self, text: str) -> None:
        """Counts a rejected command in :attr:`rejected` and warns (throttled)."""
        self.rejected += 1
        self.node.get_logger().warning(text, throttle_duration_sec=2.0)
        if self._on_rejected is not None:
            self._on_rejected(text)

    def update(self) -> None:
        """Advances the action servers: feedback of the running goals, or their results."""
        if self.navigation_server is not None:
            self.navigation_server.update()
        if self.trajectory_servers is not None:
            self.trajectory_servers.update()

    def abort_goals(self) -> None:
        """Aborts every running action goal (the robot side stops); the results go out at the
        executor's next spin."""
        for server in (self.navigation_server, self.trajectory_servers):
            if server is not None:
                server.abort_all()

    def close(self) -> None:
        """Aborts the running goals (and, with an executor of its own, sends their results),
        then closes the node (see :class:`HostedNode`)."""
        if not self._closed:
            self.abort_goals()
            if self.executor is not None:
                self.spin(0.05)
        super().close()

    def _on_payload(self, msg: Float64) -> None:
        if np.isfinite(msg.data):
            self.payload_kg = float(msg.data)

    # ---- state out ----------------------------------------------------------------------
    def publish_joint_states(self, positions: Mapping[str, float], stamp: float | None = None,
                             velocities: Mapping[str, float] | None = None) -> None:
        self._pubs["joints"].publish(make_joint_state(positions, self._t(stamp), velocities))

    def publish_odometry(self, pose: Sequence[float] | np.ndarray, velocity: Sequence[float] | np.ndarray,
                         stamp: float | None = None) -> None:
        """Odometry pose in ``odom`` and velocity in ``base_link``."""
        self._pubs["odom"].publish(make_odometry(pose, velocity, self._t(stamp),
                                                 self.ros.frames.odom, self.ros.frames.base))

    def publish_map_pose(self, pose: Sequence[float] | np.ndarray, covariance: np.ndarray | None = None,
                         stamp: float | None = None) -> None:
        """The localisation's pose in ``map`` (as AMCL would)."""
        self._pubs["map_pose"].publish(make_pose_with_covariance(
            pose, np.eye(3) * 1e-3 if covariance is None else covariance, self.ros.frames.map,
            self._t(stamp)))

    def publish_scan(self, scan: LaserScan, frame_id: str = "base_laser_link") -> None:
        self._pubs["scan"].publish(laser_scan_to_msg(scan, frame_id))

    def publish_rgbd(self, frame: RGBDFrame, frame_id: str | None = None) -> None:
        """Colour (rgb8), depth (32FC1, metres, NaN where invalid) and camera info of one
        head-camera frame, in the optical frame ``frame_id`` (None: ``frames.camera``)."""
        cam = frame_id or self.ros.frames.camera
        self._pubs["rgb"].publish(numpy_to_image(frame.rgb, "rgb8", cam, frame.stamp))
        self._pubs["depth"].publish(depth_to_image(frame.depth, cam, frame.stamp))
        self._pubs["info"].publish(intrinsics_to_camera_info(frame.intrinsics, cam, frame.stamp))

    def publish_map(self, static_map: StaticMap, stamp: float | None = None) -> None:
        """The static map (latched: late subscribers get it too)."""
        self._pubs["map"].publish(static_map_to_grid(static_map, self.ros.frames.map,
                                                     self._t(stamp)))

    def _t(self, stamp: float | None) -> float:
        return self.now() if stamp is None else float(stamp)

