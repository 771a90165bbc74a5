"""The simulated lab on ROS 2: what a TIAGo++'s drivers, controllers, localisation and Nav2 and
the external sensor network would publish and serve, so that :class:`~anticipate.robot.ros2.Ros2Robot`
can be tried and tested without a robot (``anticipate sim-bridge``).

:class:`SimBridge` wires a :class:`~anticipate.sim.lab.SimLab` (duck-typed: ``world``, ``robot``
(the PyBullet backend), ``sensors``) to one rclpy context holding two nodes:

- a :class:`~anticipate.robot.ros2.robot_side_node.RobotSideNode` (the robot's half of the wire):
  joint states, odometry (``odom``), the ``map`` pose (the lab's localisation estimate: drifting
  odometry corrected by the sensor network, as AMCL would give), the laser, the head RGB-D camera
  (rendered only while the base and head stand still, at most ``camera_rate``, and every
  ``camera_keepalive`` s while nothing moves: a render costs 0.1-0.2 s), the static map
  (latched), the baseline's touchscreen entry of the simulated person (latched); it executes
  ``JointTrajectory`` commands on the simulated arms, head and grippers, serves the compliance
  ``SetBool`` service, drives the base from ``cmd_vel`` and hands ``goal_pose`` to the lab's own
  cost-map navigator, which also takes the backend's virtual ``PointCloud2`` (Alg. 1) as an
  obstacle source (what Nav2's local cost map would do);
- a :class:`~anticipate.robot.ros2.sensor_network_node.SensorNetworkNode`: the scene model of the
  simulated sensor network (persons, objects, the external robot estimate, markers), published
  whenever the sensor network updated it.

Beside those, for evaluation only: ``/sim/ground_truth`` (``std_msgs/String``, JSON, see
:func:`ground_truth_message`) with the true robot pose, object poses and person keypoints, which
``anticipate run`` uses for the report's metrics and nothing else; and, with ``sim_clock=True``,
``/clock`` (``rosgraph_msgs/Clock``) carrying the simulated time, with every message stamped in
simulated time (run the backend with ``use_sim_time``). Without ``sim_clock`` every message is
stamped with the bridge node's (wall) clock and the simulation is paced to ``rtf_limit`` times
real time.

For evaluation, ``lockstep_topic`` makes the bridge wait for the robot's ticks as the in-process
world does (see :class:`SimBridge`). While the sim holds an object in a gripper, that gripper's
fingers are reported where they stopped on it and not moving (the sim's position-controlled
fingers jitter against its rigid grasp constraint, which a stalled real gripper does not).

Everything runs in the calling thread: PyBullet is stepped in chunks of about ``1 / state_rate``
simulated seconds, and between chunks (and while waiting for real time) the executor processes
callbacks, so no lock is needed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

import anticipate.robot.ros2  # noqa: F401  (DDS environment defaults)
import rclpy
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String

from anticipate.config import Config
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import (MalformedMessage, image_to_numpy, numpy_to_image,
                                            parse_joint_state, parse_odometry,
                                            parse_pose_stamped, parse_twist, sec_to_stamp,
                                            stamp_to_sec)
from anticipate.robot.ros2.robot_side_node import RobotSideNode
from anticipate.robot.ros2.sensor_network_node import SensorNetworkNode

__all__ = ["SimBridge", "BridgeStats", "PlaybackTrajectory", "SimCameraFeed",
           "ground_truth_message", "parse_ground_truth", "GROUND_TRUTH_TOPIC",
           "SEGMENTATION_TOPIC", "SEGMENTATION_LABELS_TOPIC"]

GROUND_TRUTH_TOPIC = "/sim/ground_truth"
"""Default topic of the evaluation-only ground truth (JSON in ``std_msgs/String``)."""
SEGMENTATION_TOPIC = "/head_front_camera/segmentation/image_raw"
"""The head camera's instance ids (``32SC1``, same stamp as the colour image): the simulator's
stand-in for an onboard instance detector."""
SEGMENTATION_LABELS_TOPIC = "/head_front_camera/segmentation/labels"
"""JSON ``{"stamp": s, "labels": {id: [class, object id]}}`` of the segmentation ids."""

_BASE_JOINTS = ("base_x_joint", "base_y_joint", "base_yaw_joint")


class PlaybackTrajectory:
    """A received ``JointTrajectory`` as the sim's arm motion player wants it.

    Positions are interpolated linearly between the points (the backend samples its jerk-limited
    plans every 0.1 s, so this follows them closely) from the current positions at ``t = 0`` when
    the first point is later than 0, and held after the last one; the velocity is the slope of
    the segment (zero after the end).

    Args:
        joint_names: Joint names, one per column.
        start: Current positions ``(J,)``.
        positions: ``(P, J)`` points.
        times: ``(P,)`` times from start, s (non-decreasing).
    """

    def __init__(self, joint_names: Sequence[str], start: np.ndarray, positions: np.ndarray,
                 times: np.ndarray) -> None:
        self.joint_names = list(joint_names)
        pos = np.asarray(positions, dtype=float).reshape(-1, len(self.joint_names))
        t = np.maximum.accumulate(np.maximum(np.asarray(times, dtype=float).reshape(-1), 0.0))
        if t.size != pos.shape[0]:
            raise ValueError("one time per trajectory point is needed")
        if t[0] > 1e-9:
            t = np.concatenate([[0.0], t])
            pos = np.vstack([np.asarray(start, dtype=float).reshape(1, -1), pos])
        self._t, self._q = t, pos
        self.duration = float(t[-1])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q, qd)`` at ``t`` s from the start."""
        tt, q = self._t, self._q
        if t >= tt[-1] or tt.size == 1:
            return q[-1].copy(), np.zeros(q.shape[1])
        t = max(t, 0.0)
        i = int(np.searchsorted(tt, t, side="right")) - 1
        i = min(max(i, 0), tt.size - 2)
        span = tt[i + 1] - tt[i]
        if span <= 1e-9:
            return q[i + 1].copy(), np.zeros(q.shape[1])
        a = (t - tt[i]) / span
        return q[i] + a * (q[i + 1] - q[i]), (q[i + 1] - q[i]) / span


def ground_truth_message(lab, clearance_robot_radius: float | None = None) -> dict:
    """The lab's ground truth as the JSON of ``/sim/ground_truth`` (evaluation only).

    ``{"stamp": simulated s, "robot": {"pose": [x, y, theta], "radius": m},
    "objects": [{"id", "class", "pose": [x, y, theta]}], "persons": [{"id", "keypoints":
    [[x, y, z], ...]}]}`` in ``map``, rounded to 1 mm / 1 mrad.
    """
    truth = lab.world.ground_truth()
    radius = lab.robot.footprint_radius if clearance_robot_radius is None else clearance_robot_radius
    pose = np.asarray(lab.robot.ground_truth_pose(), dtype=float)
    return {
        "stamp": round(float(lab.world.time), 4),
        "robot": {"pose": np.round(pose[:3], 4).tolist(), "radius": float(radius)},
        "objects": [{"id": o.object_id, "class": o.cls.value,
                     "pose": np.round(np.asarray(o.pose, dtype=float), 4).tolist()}
                    for o in truth.objects],
        "persons": [{"id": int(p.track_id), "keypoints": _finite_rows(p.keypoints)}
                    for p in truth.persons],
    }


def _finite_rows(points) -> list:
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.round(pts[np.all(np.isfinite(pts), axis=1)], 3).tolist()


def parse_ground_truth(text: str) -> dict | None:
    """The decoded ``/sim/ground_truth`` JSON, or None when it is not one (wrong keys, NaN...)."""
    try:
        data = json.loads(text)
        pose = np.asarray(data["robot"]["pose"], dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            return None
        float(data["stamp"])
        for obj in data["objects"]:
            if np.asarray(obj["pose"], dtype=float).shape != (3,):
                return None
            str(obj["id"]), str(obj["class"])
        for person in data["persons"]:
            kp = np.asarray(person["keypoints"], dtype=float)
            if kp.size and (kp.ndim != 2 or kp.shape[1] != 3):
                return None
    except (ValueError, KeyError, TypeError):
        return None
    return data


@dataclass
class BridgeStats:
    """What the bridge measured.

    Attributes:
        sim_time: Simulated seconds stepped.
        wall_time: Wall seconds of :meth:`SimBridge.run` so far.
        steps: Physics steps.
        commands: Base commands received.
        goals: Navigation goals received.
        trajectories: Joint trajectories executed (by kind: arm, head, gripper).
        rejected: Commands ignored (unknown joints, stale cmd_vel after a newer goal...).
        cmd_latency: Base-command header stamp to its callback in the bridge, s (wall-clock mode
            only: both clocks are the same host's).
        renders: Head-camera frames published.
        rtf_windows: Real-time factors of the periodic reports.
    """

    sim_time: float = 0.0
    wall_time: float = 0.0
    steps: int = 0
    commands: int = 0
    goals: int = 0
    trajectories: dict = field(default_factory=lambda: {"arm": 0, "head": 0, "gripper": 0})
    rejected: int = 0
    cmd_latency: list = field(default_factory=list)
    renders: int = 0
    rtf_windows: list = field(default_factory=list)

    @property
    def rtf(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else float("nan")


class SimBridge:
    """Serves a simulated lab over ROS 2 (see the module docstring).

    Args:
        lab: The :class:`~anticipate.sim.lab.SimLab`.
        config: Rates of the sensor network (``perception.*_rate``); default ``lab.config``.
        ros: Topics, frames, QoS and joint names (the backend must use the same).
        context: An initialised rclpy context (None: create and own one with ``domain_id``).
        domain_id: ROS domain of an owned context (None: ``ROS_DOMAIN_ID`` or 0).
        rtf_limit: Largest simulated / wall time ratio; 0 or inf: as fast as possible.
        sim_clock: Publish ``/clock`` and stamp every message with simulated time.
        state_rate: Joint states, odometry and map pose, Hz of simulated time (also the
            stepping chunk).
        scan_rate: Laser scans, Hz of simulated time.
        camera_rate: Head RGB-D frames while the robot stands still, Hz of simulated time (0:
            none); none while the base or the head moves.
        ground_truth_rate: ``/sim/ground_truth``, Hz of simulated time (0: none).
        ground_truth_topic: Its topic.
        lockstep_topic: For evaluation: a ``std_msgs/String`` JSON topic with the robot's tick
            ``time`` (``anticipate run`` publishes ``/anticipate_robot/tree_snapshot``); the
            simulation then never runs more than ``lockstep_lead`` simulated s ahead of the last
            tick, as in process where the world waits for each tick. A slow tick (onboard
            perception, a Cartesian plan on a loaded machine) then does not leave the robot
            uncommanded. While held, the state is re-published every ``lockstep_keepalive`` wall
            s (same stamps) so that a robot process joining late gets it. None: free running, as a
            real robot.
        lockstep_lead: That lead, s (None: one tick period, ``1 / tree.tick_rate``: the world
            steps exactly to the instant of the next tick, as in process, where a tick's
            commands act from its instant until the next one).
        lockstep_release: Wall seconds without a tick after which the simulation runs free again
            (the mission ended or the runner died); longer than any tick.
        lockstep_keepalive: See ``lockstep_topic``.
        report_every: Wall seconds between real-time-factor lines (0: none).
        log: Where those lines go.
    """

    def __init__(self, lab, config: Config | None = None, ros: Ros2Config | None = None, *,
                 context: Context | None = None, domain_id: int | None = None,
                 rtf_limit: float = 1.0, sim_clock: bool = False, state_rate: float = 50.0,
                 scan_rate: float = 10.0, camera_rate: float = 1.0,
                 ground_truth_rate: float = 10.0, ground_truth_topic: str = GROUND_TRUTH_TOPIC,
                 lockstep_topic: str | None = None, lockstep_lead: float | None = None,
                 lockstep_release: float = 60.0, lockstep_keepalive: float = 0.25,
                 report_every: float = 5.0, log: Callable[[str], None] | None = print) -> None:
        self.lab = lab
        self.config = config or getattr(lab, "config", None) or Config()
        self.ros = ros or Ros2Config()
        self.rtf_limit = float(rtf_limit) if rtf_limit and math.isfinite(rtf_limit) and rtf_limit > 0 \
            else math.inf
        self.sim_clock = bool(sim_clock)
        self.stats = BridgeStats()
        self.log = log
        self.report_every = report_every
        self._sim = lab.robot.robot  # the SimRobot: joints, odometry, head, grippers
        dt = float(lab.world.dt)
        self._chunk = max(1, int(round(1.0 / (max(state_rate, 1.0) * dt))))
        self._periods = {"scan": 1.0 / scan_rate if scan_rate > 0 else math.inf,
                         "camera": 1.0 / camera_rate if camera_rate > 0 else math.inf,
                         "truth": 1.0 / ground_truth_rate if ground_truth_rate > 0 else math.inf}
        self._due = {k: 0.0 for k in self._periods}
        self._nav = None
        self._last_goal_stamp = -math.inf
        self._applied_payload = 0.0
        self._closed = False
        self._shut = False
        self._still_since: float | None = None
        self._held: set[str] = set()
        self._finger_hold: dict[str, dict[str, float]] = {}
        self._last_view: np.ndarray | None = None
        self._last_render = -math.inf
        self._view_joints = [n for names in self.ros.joints.arms.values() for n in names] + \
            list(self.ros.joints.head)
        self.camera_settle = 0.1
        """Seconds the robot must stand still before a head frame is rendered."""
        self.camera_keepalive = 1.0
        """Seconds between head frames while nothing of the robot moves: a real head camera
        streams, and a behavior that stopped without moving (already aligned) waits for a frame
        taken after that instant; in process it renders one on demand."""
        self._t0_sim = float(lab.world.time)

        self._owns_context = context is None
        if context is None:
            context = Context()
            rclpy.init(context=context, domain_id=domain_id)
        self.context = context
        try:
            self.side = RobotSideNode(self.ros, node_name="sim_robot", context=context,
                                      on_trajectory=self._on_trajectory,
                                      on_compliance=self._on_compliance,
                                      on_virtual_cloud=self._on_virtual_cloud)
            # The scene model is published when the simulated sensor network updates it (see
            # _publish_scene_updates), as a real one does; the node's own timers only repeat it
            # for late joiners.
            self.sensors = SensorNetworkNode(lambda: lab.sensors.scene_model(), self.config, self.ros,
                                             node_name="sim_sensor_network", context=context,
                                             use_model_stamps=self.sim_clock,
                                             layout_source=lambda: lab.scenario.layout(),
                                             person_rate=1.0, object_rate=1.0, robot_rate=1.0)
            self._scene_counts: tuple | None = None
            node = self.side.node
            reliable = QoSProfile(depth=self.ros.qos.depth, history=HistoryPolicy.KEEP_LAST,
                                  reliability=ReliabilityPolicy.RELIABLE)
            t = self.ros.topics
            # cmd_vel and goal_pose are taken here rather than by RobotSideNode: their stamps
            # order them (a zero command queued before a newer goal must not cancel it)
            node.create_subscription(TwistStamped if t.cmd_vel_stamped else Twist, t.cmd_vel,
                                     self._guard(self._on_cmd_vel), reliable)
            node.create_subscription(PoseStamped, t.goal_pose, self._guard(self._on_goal), reliable)
            self._truth_pub = node.create_publisher(String, ground_truth_topic, reliable)
            self._seg_pub = node.create_publisher(Image, SEGMENTATION_TOPIC, reliable)
            self._labels_pub = node.create_publisher(String, SEGMENTATION_LABELS_TOPIC, reliable)
            self._clock_pub = node.create_publisher(Clock, "/clock", reliable) if self.sim_clock \
                else None
            latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self._touch_pub = node.create_publisher(String, t.touchscreen, latched)
            self._touch_text: str | None = None
            if lockstep_lead is None:
                rate = float(self.config.tree.tick_rate)
                lockstep_lead = 1.0 / rate if rate > 0 and math.isfinite(rate) else 0.05
            self.lockstep_lead = float(lockstep_lead)
            self.lockstep_release = float(lockstep_release)
            self.lockstep_keepalive = float(lockstep_keepalive)
            self._state_wall = -math.inf
            self._dt = dt
            # in lockstep the world waits for the robot's first tick too (held one lead after
            # the start), so that a mission starts at the same simulated instant however long
            # the robot's process takes to come up
            self._tick_time: float | None = self.sim_time() if lockstep_topic is not None else None
            self._tick_wall = time.perf_counter()
            self._clock_wall = -math.inf
            if lockstep_topic is not None:
                node.create_subscription(String, lockstep_topic, self._on_tick, reliable)
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(self.side.node)
            self.executor.add_node(self.sensors.node)
        except Exception:
            if self._owns_context:
                context.try_shutdown()
            raise
        self.side.publish_map(lab.world.static_map(), stamp=self._stamp())
        self._publish_state()

    # ---- clocks -------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Simulated seconds since the lab was built."""
        return float(self.lab.world.time)

    def _stamp(self) -> float:
        return self.sim_time() if self.sim_clock else self.side.now()

    # ---- commands in --------------------------------------------------------------------
    def _guard(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg) -> None:
            try:
                fn(msg)
            except (MalformedMessage, ValueError) as exc:
                self.stats.rejected += 1
                self.side.node.get_logger().warning(f"ignored a malformed command: {exc}",
                                                    throttle_duration_sec=2.0)
        return callback

    def _on_cmd_vel(self, msg) -> None:
        v = parse_twist(msg)
        if isinstance(msg, TwistStamped):
            stamp = stamp_to_sec(msg.header.stamp)
            if not self.sim_clock and stamp > 0:
                self.stats.cmd_latency.append(self.side.now() - stamp)
            if 0 < stamp < self._last_goal_stamp:
                self.stats.rejected += 1  # sent before the goal that followed it: stale
                return
        self.stats.commands += 1
        self.lab.robot.set_base_velocity(float(v[0]), float(v[1]), float(v[2]))
        self._nav = None

    def _on_goal(self, msg: PoseStamped) -> None:
        goal, stamp = parse_pose_stamped(msg, self.ros.frames.map)
        self._last_goal_stamp = max(self._last_goal_stamp, stamp)
        self.stats.goals += 1
        if self._nav is not None and not self._nav.done and hasattr(self._nav, "update_goal"):
            self._nav.update_goal(goal)
        else:
            self._nav = self.lab.robot.navigate_to(goal)

    def _on_tick(self, msg: String) -> None:
        try:
            t = float(json.loads(msg.data)["time"])
        except (ValueError, KeyError, TypeError):
            return
        if math.isfinite(t) and t > 0:  # 0: a node that has not received /clock yet
            self._tick_time = t if self._tick_time is None else max(self._tick_time, t)
            self._tick_wall = time.perf_counter()

    def _lockstep_steps(self) -> int | None:
        """Physics steps the simulation may still take before it is ``lockstep_lead`` ahead of
        the robot's last tick (0: held); None when not in lockstep (or released)."""
        if self._tick_time is None or time.perf_counter() - self._tick_wall > self.lockstep_release:
            return None
        ahead = self._tick_time + self.lockstep_lead - self.sim_time()
        return max(int(math.floor(ahead / self._dt + 1e-6)), 0)

    def _held_by_lockstep(self) -> bool:
        """True while the simulation is ``lockstep_lead`` ahead of the robot's last tick."""
        return self._lockstep_steps() == 0

    def navigation_status(self):
        """Status of the navigation the last goal started (None before any goal)."""
        return None if self._nav is None else self._nav.status()

    def _kind(self, topic: str) -> tuple[str, str | None]:
        t = self.ros.topics
        for arm, name in t.arm_trajectory.items():
            if name == topic:
                return "arm", arm
        for arm, name in t.gripper_trajectory.items():
            if name == topic:
                return "gripper", arm
        return ("head", None) if topic == t.head_trajectory else ("unknown", None)

    def _on_trajectory(self, topic: str, names: list[str], positions: np.ndarray,
                       times: np.ndarray) -> None:
        kind, arm = self._kind(topic)
        sim = self._sim
        unknown = [n for n in names if n not in sim.joint_index or n in _BASE_JOINTS]
        if kind == "unknown" or unknown:
            self.stats.rejected += 1
            self.side.node.get_logger().warning(
                f"{topic}: trajectory ignored (unknown joints {unknown})", throttle_duration_sec=2.0)
            return
        if kind == "gripper":
            if arm not in sim.arms:
                self.stats.rejected += 1
                return
            j = self.ros.joints
            closed = float(np.mean(positions[-1])) < 0.5 * (j.gripper_open + j.gripper_closed)
            sim.set_gripper(arm, closed)
            self.stats.trajectories["gripper"] += 1
            return
        lo = np.array([sim.joint_limits[n][0] for n in names])
        hi = np.array([sim.joint_limits[n][1] for n in names])
        target = np.clip(positions, np.minimum(lo, hi), np.maximum(lo, hi))
        now = sim.joint_positions()
        start = np.array([now[n] for n in names])
        from anticipate.sim.robot import ArmMotion  # the sim's motion player (lab is the sim)

        traj = PlaybackTrajectory(names, start, target, times)
        sim.start_motion(ArmMotion(traj, sim.time, tolerance=self.ros.behaviour.joint_tolerance))
        self.stats.trajectories[kind] += 1

    def _on_compliance(self, enabled: bool, payload_kg: float) -> bool:
        self.lab.robot.set_compliance(bool(enabled), float(payload_kg))
        self._applied_payload = float(payload_kg)
        return self.lab.robot.compliance_enabled() == bool(enabled)

    def _on_virtual_cloud(self, points: np.ndarray) -> None:
        self.lab.robot.publish_virtual_obstacles(np.asarray(points, dtype=float), self.sim_time())

    # ---- state out ----------------------------------------------------------------------
    def _publish_state(self) -> None:
        sim, stamp = self._sim, self._stamp()
        pos = sim.joint_positions()
        vel = sim.joint_velocities()
        for name in _BASE_JOINTS:
            pos.pop(name, None)
            vel.pop(name, None)
        for arm in sim.arms:
            # The sim models a grasp as a rigid attachment; the position-controlled fingers keep
            # jittering against it (1-2 mm, 0.02-0.1 m/s while a chair is pushed), which a real
            # gripper stalled on an object does not. Report the fingers as the driver of a rigid
            # grasp would: where they stopped on the object, not moving, until the sim lets go.
            names = [n for n in self.ros.joints.grippers.get(arm, []) if n in pos]
            if sim.grasp_detected(arm):
                held = self._finger_hold.setdefault(arm, {n: pos[n] for n in names})
                for n in names:
                    pos[n], vel[n] = held.get(n, pos[n]), 0.0
            else:
                self._finger_hold.pop(arm, None)
                if sim.gripper_commanded_closed(arm) and (sim.grasp_slipped(arm)
                                                         or sim.gripper_settled(arm)):
                    # The sim holds an object only through its grasp attachment: fingers that
                    # closed and settled without one (one finger on the backrest), or whose
                    # attachment broke (a slip), hold nothing in the model although they may
                    # stand apart on the object. A force-closed gripper holding nothing closes
                    # fully: report that, so the backend sees what the in-process one does.
                    for n in names:
                        pos[n], vel[n] = self.ros.joints.gripper_closed, 0.0
        self.side.publish_joint_states(pos, stamp=stamp, velocities=vel)
        self.side.publish_odometry(sim.odometry_pose(), sim.measured_velocity(), stamp=stamp)
        self.side.publish_map_pose(sim.estimated_pose(), stamp=stamp)
        self._state_wall = time.perf_counter()
        self._publish_clock()

    def _publish_clock(self) -> None:
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=sec_to_stamp(self.sim_time())))
            self._clock_wall = time.perf_counter()

    def _publish_due(self) -> None:
        now = self.sim_time()
        if now + 1e-9 >= self._due["scan"]:
            self._due["scan"] = now + self._periods["scan"]
            scan = self.lab.robot.laser_scan()
            if scan is not None:
                self.side.publish_scan(dataclasses.replace(scan, stamp=self._stamp()))
        if self._camera_due(now):
            self._due["camera"] = now + self._periods["camera"]
            frame = self.lab.robot.rgbd()
            if frame is not None:
                stamp = self._stamp()
                self.side.publish_rgbd(dataclasses.replace(frame, stamp=stamp))
                if frame.segmentation is not None:
                    self._seg_pub.publish(numpy_to_image(np.asarray(frame.segmentation, np.int32),
                                                         "32SC1", self.ros.frames.camera, stamp))
                    labels = {str(k): list(v) for k, v in frame.instance_labels.items()}
                    self._labels_pub.publish(String(data=json.dumps({"stamp": stamp,
                                                                     "labels": labels})))
                self.stats.renders += 1
        if now + 1e-9 >= self._due["truth"]:
            self._due["truth"] = now + self._periods["truth"]
            self._truth_pub.publish(String(data=json.dumps(ground_truth_message(self.lab))))

    def _camera_due(self, now: float) -> bool:
        """Head frames are rendered only while the base and the head stand still (a render costs
        0.1-0.2 s of wall time; onboard perception uses frames taken standing): ``camera_settle``
        s after the robot stopped, then at most ``camera_rate`` while the base pose, head or arm
        joints changed since the last frame, and every ``camera_keepalive`` s otherwise."""
        if not math.isfinite(self._periods["camera"]):
            return False
        sim = self._sim
        vel = np.abs(np.asarray(sim.measured_velocity(), dtype=float))
        head = sim.joint_velocities()
        still = bool(np.all(vel < 0.01)) and all(abs(head.get(n, 0.0)) < 0.01
                                                 for n in self.ros.joints.head)
        if not still:
            self._still_since = None
            return False
        if self._still_since is None:
            self._still_since = now
            self._due["camera"] = now + self.camera_settle
            self._last_view = None  # a new standpoint: render once settled
        if now + 1e-9 < self._due["camera"]:
            return False
        joints = sim.joint_positions()
        view = np.concatenate([np.asarray(sim.estimated_pose(), dtype=float)[:3],
                               [joints[n] for n in self._view_joints if n in joints]])
        last = self._last_view
        changed = last is None or last.shape != view.shape
        if not changed:
            delta = np.abs(view - last)
            delta[2] = abs(math.remainder(view[2] - last[2], 2.0 * math.pi))
            # the localisation estimate jitters by about 1 cm while standing: 2 cm / 0.02 rad
            changed = bool(np.max(delta[:3]) > 0.02 or np.max(delta[3:], initial=0.0) > 0.01)
        if not changed and now - self._last_render < self.camera_keepalive:
            return False
        self._last_view, self._last_render = view, now
        return True

    # ---- running ------------------------------------------------------------------------
    def _spin_until(self, deadline: float) -> None:
        """Processes callbacks until the wall-clock ``deadline`` (at least one pass)."""
        first = True
        while not self._closed:
            remaining = deadline - time.perf_counter()
            if remaining <= 0 and not first:
                return
            first = False
            try:
                self.executor.spin_once(timeout_sec=max(remaining, 0.0))
            except ExternalShutdownException:
                self._closed = True
                return

    def step(self) -> None:
        """One chunk: callbacks, physics, state publications (in lockstep a chunk ends at the
        instant of the robot's next tick)."""
        for _ in range(2):  # bounded: a burst of commands cannot starve the physics
            self._spin_until(0.0)
        if self.lab.robot.compliance_enabled() and self.side.payload_kg != self._applied_payload:
            self._on_compliance(True, self.side.payload_kg)  # the payload came after the switch
        steps = self._chunk
        allowed = self._lockstep_steps()
        if allowed is not None:
            steps = max(1, min(steps, allowed))
        self.lab.world.step(steps)
        self.stats.steps += steps
        held = {arm for arm in self._sim.arms if self._sim.grasp_detected(arm)}
        if held != self._held:
            if self.log is not None:
                self.log(f"sim-bridge: t = {self.sim_time():.2f} s: grippers holding "
                         f"{sorted(held) or 'nothing'}"
                         + (" (slipped)" if any(self._sim.grasp_slipped(a) for a in self._held - held)
                            else ""))
            self._held = held
        self._publish_state()
        self._publish_scene_updates()
        self._publish_touchscreen()
        self._publish_due()

    def _publish_touchscreen(self) -> None:
        """The simulated person's touchscreen entry (the baseline's), when it changed."""
        source = getattr(self.lab.robot, "touchscreen_input", None)
        entry = source() if callable(source) else None
        text = json.dumps(entry, sort_keys=True)
        if text != self._touch_text:
            self._touch_text = text
            self._touch_pub.publish(String(data=text))

    def _publish_scene_updates(self) -> None:
        """Publishes the parts of the scene model the simulated sensor network updated in the
        last chunk (persons, objects, the robot estimate) at once: on wall-clock timers a new
        estimate would reach the robot up to a timer period late, while in process the tree sees
        it at the next tick."""
        stats = getattr(self.lab.sensors, "stats", None)
        if stats is None:
            return
        counts = tuple(getattr(stats, k, 0) for k in ("person_updates", "object_updates",
                                                      "robot_updates"))
        before, self._scene_counts = self._scene_counts, counts
        if counts == before:
            return
        try:
            model = self.lab.sensors.scene_model()
            changed = [True] * 3 if before is None else [a != b for a, b in zip(counts, before)]
            if changed[0]:
                self.sensors.publish_persons(model)
            if changed[1]:
                self.sensors.publish_objects(model)
            if changed[2]:
                self.sensors.publish_robot(model)
        except Exception as exc:  # noqa: BLE001  a bad model must not stop the simulation
            self.side.node.get_logger().warning(f"scene model not published: {exc}",
                                                throttle_duration_sec=2.0)

    def run(self, duration: float | None = None, should_stop: Callable[[], bool] | None = None,
            max_wall: float | None = None) -> BridgeStats:
        """Steps the lab until ``duration`` simulated seconds passed, ``should_stop()`` or
        ``max_wall`` wall seconds; paced to ``rtf_limit``. Returns the statistics."""
        w0, s0 = time.perf_counter(), self.sim_time()
        window_w, window_s = w0, s0
        pace_w, pace_s = w0, s0
        wall_before, sim_before = self.stats.wall_time, self.stats.sim_time
        while not self._closed:
            if duration is not None and self.sim_time() - s0 >= duration - 1e-9:
                break
            if should_stop is not None and should_stop():
                break
            wall = time.perf_counter()
            if max_wall is not None and wall - w0 >= max_wall:
                break
            if self._held_by_lockstep():
                tick_before = self._tick_time
                self._spin_until(time.perf_counter() + 0.002)
                pace_w, pace_s = time.perf_counter(), self.sim_time()
                if self._tick_time != tick_before:
                    # the tick's commands were published before its snapshot, on other topics:
                    # let them arrive before the physics acts on the instant they were meant for
                    self._spin_until(time.perf_counter() + 0.001)
                elif pace_w - self._state_wall > self.lockstep_keepalive:
                    self._publish_state()  # late joiners must see the (paused) state and clock
                elif self._clock_pub is not None and pace_w - self._clock_wall > 0.05:
                    self._publish_clock()
                continue
            self.step()
            simulated = self.sim_time() - s0
            if math.isfinite(self.rtf_limit):
                target = pace_w + (self.sim_time() - pace_s) / self.rtf_limit
                if time.perf_counter() - target > 0.25:  # behind: do not race to catch up later
                    pace_w, pace_s = time.perf_counter(), self.sim_time()
                else:
                    self._spin_until(target)
            wall = time.perf_counter()
            self.stats.wall_time = wall_before + wall - w0
            self.stats.sim_time = sim_before + simulated
            if self.report_every and wall - window_w >= self.report_every:
                rtf = (self.sim_time() - window_s) / (wall - window_w)
                self.stats.rtf_windows.append(rtf)
                if self.log is not None:
                    self.log(f"sim-bridge: t = {self.sim_time():7.1f} s simulated, real-time factor "
                             f"{rtf:.2f} (limit {self.rtf_limit:g}), {self.stats.commands} base "
                             f"commands, {self.stats.goals} goals, "
                             f"{sum(self.stats.trajectories.values())} trajectories")
                window_w, window_s = wall, self.sim_time()
        return self.stats

    def close(self) -> None:
        """Destroys the nodes (and the context when the bridge owns it); the lab stays open."""
        if self._shut:
            return
        self._shut = self._closed = True
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001  closing must not raise
            pass
        self.sensors.close()
        self.side.close()
        if self._owns_context:
            self.context.try_shutdown()

    def __enter__(self) -> "SimBridge":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SimCameraFeed:
    """The backend's side of the simulated head camera (used by ``anticipate run`` when the bridge
    is the robot).

    Wraps ``robot.rgbd()`` of a :class:`~anticipate.robot.ros2.Ros2Robot` so that

    - a frame gets the bridge's segmentation and labels of the same stamp
      (:data:`SEGMENTATION_TOPIC`): in simulation the renderer's segmentation plays the onboard
      instance detector, as in-process;
    - a frame taken before the robot's last motion (base or head moving, from odometry and joint
      states) is withheld (``None``): the backend computes the camera pose from the *current*
      head joints and base pose, so an older frame would put the object in the wrong place.

    Args:
        robot: The backend (its node, ``ros`` config and ``rgbd``).
        motion_threshold: Speeds below this (m/s, rad/s) count as standing still.
    """

    def __init__(self, robot, motion_threshold: float = 0.01) -> None:
        self.robot = robot
        self.motion_threshold = motion_threshold
        self.last_motion = -math.inf
        self.withheld = 0
        self._segmentation: dict[float, np.ndarray] = {}
        self._labels: dict[float, dict[int, tuple[str, str]]] = {}
        self._rgbd = robot.rgbd
        ros = robot.ros
        node = robot.node
        qos = QoSProfile(depth=ros.qos.depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        sensor = QoSProfile(depth=ros.qos.depth, history=HistoryPolicy.KEEP_LAST,
                            reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(Image, SEGMENTATION_TOPIC, self._safe(self._on_segmentation), qos)
        node.create_subscription(String, SEGMENTATION_LABELS_TOPIC, self._safe(self._on_labels), qos)
        node.create_subscription(Odometry, ros.topics.odom, self._safe(self._on_odom), sensor)
        node.create_subscription(JointState, ros.topics.joint_states, self._safe(self._on_joints),
                                 sensor)
        robot.rgbd = self.rgbd

    @staticmethod
    def _safe(fn):
        def callback(msg) -> None:
            try:
                fn(msg)
            except (MalformedMessage, ValueError, KeyError, TypeError):
                pass  # the backend's own subscriptions count and report malformed messages
        return callback

    def _keep(self, store: dict, stamp: float, value) -> None:
        store[round(stamp, 6)] = value
        while len(store) > 4:
            store.pop(next(iter(store)))

    def _on_segmentation(self, msg: Image) -> None:
        self._keep(self._segmentation, stamp_to_sec(msg.header.stamp),
                   np.asarray(image_to_numpy(msg), dtype=np.int32))

    def _on_labels(self, msg: String) -> None:
        data = json.loads(msg.data)
        labels = {int(k): (str(v[0]), str(v[1])) for k, v in data["labels"].items()}
        self._keep(self._labels, float(data["stamp"]), labels)

    def _on_odom(self, msg: Odometry) -> None:
        _, vel, stamp = parse_odometry(msg)
        if np.any(np.abs(vel) > self.motion_threshold):
            self.last_motion = max(self.last_motion, stamp)

    def _on_joints(self, msg: JointState) -> None:
        _, velocities, stamp = parse_joint_state(msg)
        if any(abs(velocities.get(n, 0.0)) > self.motion_threshold for n in self.robot.ros.joints.head):
            self.last_motion = max(self.last_motion, stamp)

    def rgbd(self):
        frame = self._rgbd()
        if frame is None:
            return None
        if frame.stamp <= self.last_motion:
            self.withheld += 1
            return None
        key = round(frame.stamp, 6)
        seg = self._segmentation.get(key)
        if seg is not None and seg.shape == frame.depth.shape:
            frame = dataclasses.replace(frame, segmentation=seg,
                                        instance_labels=dict(self._labels.get(key, {})))
        return frame
