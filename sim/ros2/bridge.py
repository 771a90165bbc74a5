"""The simulated lab on ROS 2: what a TIAGo++'s drivers, controllers, localisation and Nav2 and
the external sensor network would publish and serve, so that
:class:`~anticipate.robot.ros2.backend.Ros2Robot` can be tried and tested without a robot
(``anticipate sim-bridge``).

:class:`SimBridge` wires a :class:`~anticipate.sim.lab.SimLab` to one rclpy context holding two
nodes:

- ``sim_robot``, a :class:`~anticipate.sim.ros2.robot_side_node.RobotSideNode` (the robot's half
  of the wire, see there for its topics): joint states (as :mod:`~anticipate.sim.ros2.joint_report`
  reports them), odometry, the ``map`` pose (the lab's localisation estimate: drifting odometry
  corrected by the sensor network, as AMCL would give), the laser, the head RGB-D camera
  (rendered on the schedule of :mod:`~anticipate.sim.ros2.camera_schedule`, stamped in the
  model's optical frame) and the static map (latched); TF (``odom -> base_link``, ``map -> odom``,
  the joints' links, the fixed frames) and the robot description, see
  :mod:`~anticipate.sim.ros2.tf_broadcast`; ``/initialpose`` re-seeds the lab's localisation, see
  :mod:`~anticipate.sim.ros2.initial_pose`. The backend's commands (base velocity, Nav2 goals,
  trajectories, compliance, the virtual cloud) are carried out by
  :mod:`~anticipate.sim.ros2.actuation`, which is also the target of the node's
  ``NavigateToPose`` server (over the lab's cost-map navigator) and ``FollowJointTrajectory``
  servers (one per controller, over the simulated joints), advanced after every chunk;
- ``sim_sensor_network``, a :class:`~anticipate.robot.ros2.sensor_network_node.SensorNetworkNode`:
  the scene model of the simulated sensor network, published whenever the sensor network updated
  it (its own timers only repeat it once a second for late joiners).

The bridge's own topics on ``sim_robot`` (reliable QoS):

- in, optional: ``lockstep_topic`` (``std_msgs/String`` JSON), see :mod:`~anticipate.sim.ros2.lockstep`;
- out: ``topics.touchscreen`` (``std_msgs/String`` JSON, latched): the simulated person's
  touchscreen entry (the baseline's), when it changed;
- out, for evaluation only: :data:`~anticipate.sim.ros2.ground_truth.GROUND_TRUTH_TOPIC`
  (``std_msgs/String`` JSON), and the renderer's
  :data:`~anticipate.sim.ros2.camera_feed.SEGMENTATION_TOPIC` (``sensor_msgs/Image`` ``32SC1``) and
  :data:`~anticipate.sim.ros2.camera_feed.SEGMENTATION_LABELS_TOPIC` (``std_msgs/String`` JSON);
- out, with ``sim_clock=True``: ``/clock`` (``rosgraph_msgs/Clock``) carrying the simulated time,
  every message then stamped in simulated time (run the backend with ``use_sim_time``). Without
  ``sim_clock`` every message is stamped with the bridge node's (wall) clock and the simulation is
  paced to ``rtf_limit`` times real time.

Everything runs in the calling thread: PyBullet is stepped in chunks of about ``1 / state_rate``
simulated seconds, and between chunks (and while waiting for real time) the executor processes
callbacks, so no lock is needed. The action servers take goals and cancel requests in those
callbacks and finish them after a chunk, so a goal never blocks the loop. The class is long
because it is one loop: stepping, pacing and the publications it interleaves; the policies it
applies live in the modules above.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import String

from anticipate.config import Config
from anticipate.robot.interface import ActionStatus
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.messages import sec_to_stamp
from anticipate.robot.ros2.node_base import init_context
from anticipate.robot.ros2.sensor_messages import numpy_to_image
from anticipate.robot.ros2.sensor_network_node import SensorNetworkNode
from anticipate.sim.ros2.actuation import SimActuation
from anticipate.sim.ros2.camera_feed import SEGMENTATION_LABELS_TOPIC, SEGMENTATION_TOPIC
from anticipate.sim.ros2.camera_schedule import HeadCameraSchedule
from anticipate.sim.ros2.ground_truth import GROUND_TRUTH_TOPIC, ground_truth_message
from anticipate.sim.ros2.initial_pose import InitialPoseInput
from anticipate.sim.ros2.joint_report import JointReport
from anticipate.sim.ros2.lockstep import Lockstep
from anticipate.sim.ros2.robot_side_node import RobotSideNode
from anticipate.sim.ros2.stats import BridgeStats
from anticipate.sim.ros2.tf_broadcast import SimTransforms

if TYPE_CHECKING:  # the lab module builds the whole simulation: only its type is needed here
    from anticipate.sim.lab import SimLab

__all__ = ["SimBridge"]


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
        lockstep_start: For evaluation, with ``lockstep_topic``: the world runs to this simulated
            instant on its own, publishing nothing of the robot until then, and holds there until
            the robot's first tick (a snapshot that is not ``WAITING``), so a mission starts at
            this instant however long the robot's process takes to come up (None: held one lead
            after the start; snapshots of a waiting robot advance it).
        report_every: Wall seconds between real-time-factor lines (0: none).
        log: Where those lines go.
    """

    def __init__(self, lab: SimLab, config: Config | None = None, ros: Ros2Config | None = None, *,
                 context: Context | None = None, domain_id: int | None = None,
                 rtf_limit: float = 1.0, sim_clock: bool = False, state_rate: float = 50.0,
                 scan_rate: float = 10.0, camera_rate: float = 1.0,
                 ground_truth_rate: float = 10.0, ground_truth_topic: str = GROUND_TRUTH_TOPIC,
                 lockstep_topic: str | None = None, lockstep_lead: float | None = None,
                 lockstep_release: float = 60.0, lockstep_keepalive: float = 0.25,
                 lockstep_start: float | None = None,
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
        # The bridge stands for the robot's own base controller, which has no person guard: the
        # speed-and-separation guard is the ROS 2 backend's, which alone knows the co-carrier.
        lab.robot.separation.enabled = False
        dt = float(lab.world.dt)
        self._chunk = max(1, int(round(1.0 / (max(state_rate, 1.0) * dt))))
        self._periods = {"scan": 1.0 / scan_rate if scan_rate > 0 else math.inf,
                         "truth": 1.0 / ground_truth_rate if ground_truth_rate > 0 else math.inf}
        self._due = {k: 0.0 for k in self._periods}
        self.camera = HeadCameraSchedule(1.0 / camera_rate if camera_rate > 0 else math.inf)
        """When head frames are rendered (``settle`` and ``keepalive`` may be changed)."""
        self.actuation = SimActuation(lab, self.ros, self.stats, self.sim_clock, clock=self._stamp)
        """Carries out the backend's commands on the simulated robot."""
        self._closed = False
        self._shut = False
        self._held: set[str] = set()
        self._joints = JointReport(self.ros)
        self._view_joints = [n for names in self.ros.joints.arms.values() for n in names] + \
            list(self.ros.joints.head)

        self._owns_context = context is None
        if context is None:
            context = init_context(domain_id)
        self.context = context
        try:
            self.side = RobotSideNode(self.ros, node_name="sim_robot", context=context,
                                      on_trajectory=self.actuation.on_trajectory,
                                      on_compliance=self.actuation.on_compliance,
                                      on_virtual_cloud=self.actuation.on_virtual_cloud,
                                      navigation=self.actuation, joints=self.actuation,
                                      clock=self._stamp, on_rejected=self.actuation.count_rejected)
            # The scene model is published when the simulated sensor network updates it (see
            # _publish_scene_updates), as a real one does; the node's own timers only repeat it
            # for late joiners.
            self.sensors = SensorNetworkNode(lambda: lab.sensors.scene_model(), self.config, self.ros,
                                             node_name="sim_sensor_network", context=context,
                                             use_model_stamps=self.sim_clock,
                                             layout_source=lambda: lab.scenario.layout(),
                                             person_rate=1.0, object_rate=1.0, robot_rate=1.0)
            self._scene_counts: tuple[int, ...] | None = None
            node = self.side.node
            reliable = qos.reliable(self.ros.qos.depth)
            self.actuation.subscribe(node)
            self.transforms = SimTransforms(node, self.ros, self._sim.robot_model.urdf, self._stamp())
            """TF and the robot description."""
            self.initial_pose = InitialPoseInput(node, self.ros, self.transforms.odometry_since,
                                                 lab.robot.correct_localization)
            """AMCL's re-seed input."""
            self._truth_pub = node.create_publisher(String, ground_truth_topic, reliable)
            self._seg_pub = node.create_publisher(Image, SEGMENTATION_TOPIC, reliable)
            self._labels_pub = node.create_publisher(String, SEGMENTATION_LABELS_TOPIC, reliable)
            self._clock_pub = node.create_publisher(Clock, "/clock", reliable) if self.sim_clock \
                else None
            self._touch_pub = node.create_publisher(String, self.ros.topics.touchscreen, qos.latched())
            self._touch_text: str | None = None
            if lockstep_lead is None:
                rate = float(self.config.tree.tick_rate)
                lockstep_lead = 1.0 / rate if rate > 0 and math.isfinite(rate) else 0.05
            self._state_wall = -math.inf
            self._dt = dt
            self._clock_wall = -math.inf
            self.lockstep: Lockstep | None = None
            """The hold of ``lockstep_topic`` (None: free running)."""
            if lockstep_topic is not None:
                self.lockstep = Lockstep(self.sim_time(), lockstep_lead, lockstep_release,
                                         lockstep_keepalive, start_at=lockstep_start)
                node.create_subscription(String, lockstep_topic, self.lockstep.on_tick, reliable)
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(self.side.node)
            self.executor.add_node(self.sensors.node)
        except Exception:
            if self._owns_context:
                context.try_shutdown()
            raise
        self.side.publish_map(lab.world.static_map(), stamp=self._stamp())
        if self.lockstep is None or not self.lockstep.warming_up(self.sim_time()):
            self._publish_state()

    # ---- clocks -------------------------------------------------------------------------
    def sim_time(self) -> float:
        """Simulated seconds since the lab was built."""
        return float(self.lab.world.time)

    def _stamp(self) -> float:
        return self.sim_time() if self.sim_clock else self.side.now()

    # ---- lockstep ---------------------------------------------------------------------
    def _lockstep_steps(self) -> int | None:
        """Physics steps the simulation may still take before it is the lockstep's lead ahead of
        the robot's last tick (0: held); None when not in lockstep (or released)."""
        if self.lockstep is None:
            return None
        return self.lockstep.steps_allowed(self.sim_time(), self._dt)

    def _held_by_lockstep(self) -> bool:
        """True while the simulation is the lockstep's lead ahead of the robot's last tick."""
        return self._lockstep_steps() == 0

    def navigation_status(self) -> ActionStatus | None:
        """Status of the navigation the last goal started (None before any goal)."""
        return self.actuation.navigation_status()

    # ---- state out ----------------------------------------------------------------------
    def _publish_state(self) -> None:
        sim, stamp = self._sim, self._stamp()
        pos, vel = self._joints.report(sim)
        self.actuation.set_joint_report(pos, vel)
        self.side.publish_joint_states(pos, stamp=stamp, velocities=vel)
        self.side.publish_odometry(sim.odometry_pose(), sim.measured_velocity(), stamp=stamp)
        self.side.publish_map_pose(sim.estimated_pose(), stamp=stamp)
        self.transforms.publish(sim.odometry_pose(), sim.estimated_pose(), pos, stamp)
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
        if self.camera.due(now, self._standing_still, self._view):
            frame = self.lab.robot.rgbd()
            if frame is not None:
                stamp = self._stamp()
                self.side.publish_rgbd(dataclasses.replace(frame, stamp=stamp),
                                       frame_id=self.transforms.camera_frame)
                if frame.segmentation is not None:
                    self._seg_pub.publish(numpy_to_image(np.asarray(frame.segmentation, np.int32),
                                                         "32SC1", self.transforms.camera_frame, stamp))
                    labels = {str(k): list(v) for k, v in frame.instance_labels.items()}
                    self._labels_pub.publish(String(data=json.dumps({"stamp": stamp,
                                                                     "labels": labels})))
                self.stats.renders += 1
        if now + 1e-9 >= self._due["truth"]:
            self._due["truth"] = now + self._periods["truth"]
            self._truth_pub.publish(String(data=json.dumps(ground_truth_message(self.lab))))

    def _standing_still(self) -> bool:
        """The simulated base and head move slower than 0.01 m/s, rad/s."""
        sim = self._sim
        vel = np.abs(np.asarray(sim.measured_velocity(), dtype=float))
        head = sim.joint_velocities()
        return bool(np.all(vel < 0.01)) and all(abs(head.get(n, 0.0)) < 0.01
                                                for n in self.ros.joints.head)

    def _view(self) -> np.ndarray:
        """What a head frame sees from: the believed base pose, the head and arm joints."""
        sim = self._sim
        joints = sim.joint_positions()
        return np.concatenate([np.asarray(sim.estimated_pose(), dtype=float)[:3],
                               [joints[n] for n in self._view_joints if n in joints]])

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
        if self.lab.robot.compliance_enabled() and self.side.payload_kg != self.actuation.applied_payload:
            self.actuation.on_compliance(True, self.side.payload_kg)  # the payload came after the switch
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
        if self.lockstep is not None and self.lockstep.warming_up(self.sim_time()):
            return  # before the lockstep's start the robot is not on: it publishes nothing
        self._publish_state()
        self.actuation.update()  # the base controller's cmd_vel watchdog
        self.side.update()  # the action servers: feedback, or the goals' results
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
            changed = [True] * 3 if before is None else [a != b for a, b in zip(counts, before, strict=True)]
            if changed[0]:
                self.sensors.publish_persons(model)
            if changed[1]:
                self.sensors.publish_objects(model)
            if changed[2]:
                self.sensors.publish_robot(model)
        except Exception as exc:  # a bad model must not stop the simulation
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
            if self.lockstep is not None and self._held_by_lockstep():
                tick_before = self.lockstep.tick_time
                self._spin_until(time.perf_counter() + 0.002)
                pace_w, pace_s = time.perf_counter(), self.sim_time()
                if self.lockstep.tick_time != tick_before:
                    # the tick's commands were published before its snapshot, on other topics:
                    # let them arrive before the physics acts on the instant they were meant for
                    self._spin_until(time.perf_counter() + 0.001)
                elif pace_w - self._state_wall > self.lockstep.keepalive:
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
        try:  # the running goals end ABORTED, their results sent before the nodes go
            self.side.abort_goals()
            self._spin_until(time.perf_counter() + 0.05)
        except Exception:  # closing must not raise
            pass
        self._shut = self._closed = True
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # closing must not raise
            pass
        self.sensors.close()
        self.side.close()
        if self._owns_context:
            self.context.try_shutdown()

    def __enter__(self) -> SimBridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
