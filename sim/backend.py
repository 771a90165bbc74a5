"""The PyBullet backend of the robot interface: :class:`PyBulletRobot`.

It puts a :class:`~anticipate.sim.robot.SimRobot` into a :class:`~anticipate.sim.world.SimWorld`
and implements :class:`~anticipate.robot.interface.RobotInterface` on top of it. Nothing blocks:
long actions return handles (:mod:`anticipate.sim.handles`) that the caller polls while
:meth:`PyBulletRobot.spin` steps the world.

What the robot knows comes from its own sensors: the pose in :meth:`PyBulletRobot.state` is the
localization estimate (odometry corrected through :meth:`PyBulletRobot.correct_localization`),
never the ground truth; the scene model comes from an injected ``scene_source`` (the perception
service), never from the simulator's ground truth. :meth:`PyBulletRobot.ground_truth_pose`
exists for metrics only.

Navigation sits behind :class:`~anticipate.control.navigator_protocol.NavigatorProtocol`; the
default :class:`~anticipate.control.direct_navigator.DirectGoalNavigator` drives straight at the
goal, and :meth:`PyBulletRobot.set_navigator` puts the cost-map planner in its place. The
navigator and the base's safety checks run at ``robot.control_rate``, on a fixed grid of
simulated time.

Safety: a base command on stale state (no fresh pose for ``safety.stale_state_timeout``) is
replaced by zero, and the base stops when no command arrives for ``safety.tick_stall_timeout``
while no navigation runs. Every other base velocity, the tree's direct commands (re-checked every
control period while they hold) and the navigator's output alike, passes through the
speed-and-separation guard (:class:`~anticipate.robot.separation.SeparationGuard`, its state in
:meth:`PyBulletRobot.separation_status`) against the persons of the robot's scene model and its
believed pose (the scene model's robot covariance for ``Z_r``), never the ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.control.direct_navigator import DirectGoalNavigator
from anticipate.control.navigator_protocol import NavigatorProtocol
from anticipate.control.trajectory import CartesianPath, JointTrajectory, MotionLimits
from anticipate.geometry import clip_planar_velocity, inverse_transform_points
from anticipate.robot.interface import (
    ActionHandle,
    ActionState,
    ActionStatus,
    FinishedHandle,
    LaserScan,
    RGBDFrame,
    RobotInterface,
    RobotState,
)
from anticipate.robot.separation import SeparationGuard, SeparationStatus
from anticipate.scene import SceneModel, StaticMap
from anticipate.sim.handles import ArmMotionHandle, GripperHandle, HeadHandle, SimNavigationHandle
from anticipate.sim.robot import SimRobot
from anticipate.sim.robot_arms import ArmMotion
from anticipate.sim.robot_body import BASE_JOINTS
from anticipate.sim.world import SimWorld

__all__ = ["JOINT_GOAL_TOLERANCE", "CARTESIAN_GOAL_TOLERANCE", "PyBulletRobot"]

JOINT_GOAL_TOLERANCE = 0.02
"""A joint-space motion succeeds when every joint is this close to its goal, rad."""
CARTESIAN_GOAL_TOLERANCE = 0.01
"""A Cartesian motion succeeds when every joint is this close to its last IK solution, rad."""


class PyBulletRobot(RobotInterface):
    """The robot interface on the simulated lab (see the module docstring).

    Args:
        world: The simulated lab; the robot is the scenario's (``world.scenario.robot``).
        config: The typed config (default: the world's).
        scene_source: Callable returning the current scene model from the sensor network (the
            perception service); None gives an empty scene model stamped now.
        navigator: Navigation controller (default :class:`DirectGoalNavigator`).
    """

    def __init__(self, world: SimWorld, config: Config | None = None,
                 scene_source: Callable[[], SceneModel] | None = None,
                 navigator: NavigatorProtocol | None = None) -> None:
        self.world = world
        self.config = config or world.config
        spec = world.scenario.robot
        self.robot = SimRobot(world.client, spec.model, spec.start, self.config, rng=world.rng,
                              label_fn=world.label_link, label_id=world.label_id, dt=world.dt)
        self.robot.time = world.time
        self.arms = self.robot.arms
        self.footprint_radius = self.robot.footprint_radius
        self.scene_source = scene_source
        self.navigator: NavigatorProtocol = navigator or DirectGoalNavigator(self.config)
        self._nav_handle: SimNavigationHandle | None = None
        self.separation = SeparationGuard.from_config(self.config, self.footprint_radius)
        """The speed-and-separation guard of every base velocity."""
        self._direct_cmd: np.ndarray | None = None  # the tree's direct command while it holds
        self._virtual_obstacles = (np.zeros((0, 3)), 0.0)
        self._last_cmd_time = world.time
        self._pose_stamp = world.time
        self._dropout_until = -math.inf
        self._control_period = 1.0 / max(self.config.robot.control_rate, 1.0)
        self._next_control = world.time
        self._rgbd: RGBDFrame | None = None
        self._state_cache: tuple[tuple[float, float, int, float], RobotState] | None = None
        self._scan: LaserScan | None = None
        self._touchscreen: Callable[[], dict | None] | None = None
        self._limits = MotionLimits.from_config(self.config.grasp)
        world.attach_robot(self.robot.body, self.robot.footprint_radius,
                           pose_fn=self.robot.ground_truth_pose, velocity_fn=self.robot.measured_velocity)
        self.robot.ignore_collisions_with(world.floor_id)
        world.add_step_hook(self._on_step)

    # ---- stepping --------------------------------------------------------------------------
    def _on_step(self, dt: float) -> None:
        now = self.world.time
        if now >= self._dropout_until:  # during a simulated dropout the estimate goes stale
            self._pose_stamp = now
        if now + 1e-9 >= self._next_control:
            # Due times on a fixed grid: the controllers run at control_rate on average whatever
            # the physics step (now + period would round each period up to whole steps: 48 Hz at
            # 240 Hz physics, 40 Hz at 120 Hz).
            self._next_control = max(self._next_control + self._control_period,
                                     now + 0.5 * self.world.dt)
            self._control(now)
        self.robot.step(dt)

    def _control(self, now: float) -> None:
        safety = self.config.safety
        stale = self._stale(now)
        if stale:
            self.robot.set_base_velocity(0.0, 0.0, 0.0)
            self._direct_cmd = None
            if self._nav_handle is not None:
                return
        if self._nav_handle is not None:
            st = self.navigator.status()
            if st.state.done:
                self._navigation_ended(self._nav_handle)
                self.robot.set_base_velocity(0.0, 0.0, 0.0)
            else:
                cmd = self.navigator.update(self._control_period, self.state())
                self.robot.set_base_velocity(*self._guarded(cmd))
                self._last_cmd_time = now
                if self.navigator.status().state.done:
                    self._navigation_ended(self._nav_handle)
                    self.robot.set_base_velocity(0.0, 0.0, 0.0)
        elif now - self._last_cmd_time > safety.tick_stall_timeout:
            self.robot.set_base_velocity(0.0, 0.0, 0.0)
            self._direct_cmd = None
        elif not stale and self._direct_cmd is not None and np.any(self._direct_cmd):
            # the tree's command holds until its next tick: the guard re-checks it meanwhile
            self.robot.set_base_velocity(*self._guarded(self._direct_cmd))

    def _guarded(self, cmd: ArrayLike) -> np.ndarray:
        """``cmd`` clipped to the limits and through the separation guard, against the scene
        model's persons and the believed pose."""
        lim = self.config.robot
        twist = clip_planar_velocity(cmd, lim.max_lin, lim.max_rot)
        scene = self.scene_model()
        cov = scene.robot.covariance if scene.robot is not None else None
        return self.separation.limit(twist, self.now(), self.robot.estimated_pose(), cov, scene.persons)

    def _stale(self, now: float) -> bool:
        return now - self._pose_stamp > self.config.safety.stale_state_timeout

    def _navigation_ended(self, handle: SimNavigationHandle) -> None:
        if self._nav_handle is handle:
            handle.freeze()
            self._nav_handle = None
            self.robot.set_base_velocity(0.0, 0.0, 0.0)

    # ---- clock -----------------------------------------------------------------------------
    def now(self) -> float:
        return float(self.world.time)

    def spin(self, duration: float) -> None:
        if not np.isfinite(duration) or duration <= 0:
            return
        self.world.step(max(1, int(round(duration / self.world.dt))))

    # ---- state -----------------------------------------------------------------------------
    def state(self) -> RobotState:
        """The robot's state (see :class:`RobotState`); computed once per simulated instant
        (behaviors, the navigator and the guards ask for it many times per step) and handed out
        as a copy."""
        now = self.now()
        key = (now, self.robot.time, self.robot.state_version, self._pose_stamp)
        if self._state_cache is None or self._state_cache[0] != key:
            joints = self.robot.joint_positions()
            for name in BASE_JOINTS:
                joints.pop(name, None)  # the base pose is the localization estimate, not an encoder
            state = RobotState(pose=self.robot.estimated_pose(), velocity=self.robot.measured_velocity(),
                               joint_positions=joints, ee_poses=self.robot.ee_poses(),
                               stamp=now, pose_stamp=self._pose_stamp)
            self._state_cache = (key, state)
        st = self._state_cache[1]
        return RobotState(pose=st.pose.copy(), velocity=st.velocity.copy(),
                          joint_positions=dict(st.joint_positions),
                          ee_poses={a: T.copy() for a, T in st.ee_poses.items()},
                          stamp=st.stamp, pose_stamp=st.pose_stamp)

    def scene_model(self) -> SceneModel:
        if self.scene_source is None:
            return SceneModel(stamp=self.now())
        return self.scene_source()

    def static_map(self) -> StaticMap:
        return self.world.static_map()

    # ---- base ------------------------------------------------------------------------------
    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """Commands the base (``base_link``); cancels a running navigation; zero on stale state;
        limited by the separation guard (re-checked every control period until the next
        command)."""
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        self._last_cmd_time = self.now()
        if self._stale(self.now()):
            self._direct_cmd = None
            return self.robot.set_base_velocity(0.0, 0.0, 0.0)
        lim = self.config.robot
        self._direct_cmd = clip_planar_velocity((vx, vy, omega), lim.max_lin, lim.max_rot)
        return self.robot.set_base_velocity(*self._guarded(self._direct_cmd))

    def separation_status(self) -> SeparationStatus:
        return self.separation.status()

    def set_separation_exempt(self, track_ids: Iterable[int]) -> None:
        self.separation.set_exempt(track_ids)

    def navigate_to(self, goal: ArrayLike, *, tolerance: float | None = None,
                    yaw_tolerance: float | None = None) -> ActionHandle:
        target = np.asarray(goal, dtype=float).reshape(-1)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, f"bad goal {target.tolist()}", "bad_goal"))
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        self._direct_cmd = None
        nav = self.config.nav
        self.navigator.start(target, nav.goal_tolerance if tolerance is None else float(tolerance),
                             nav.goal_yaw_tolerance if yaw_tolerance is None else float(yaw_tolerance))
        self._nav_handle = SimNavigationHandle(self.navigator, self._navigation_ended)
        return self._nav_handle

    def set_navigator(self, navigator: NavigatorProtocol) -> None:
        """Replaces the navigation controller (cancels a running navigation)."""
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        self.navigator = navigator
        points, stamp = self._virtual_obstacles
        if hasattr(navigator, "set_virtual_obstacles"):
            navigator.set_virtual_obstacles(points, stamp)

    def publish_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        pts = np.asarray(points, dtype=float).reshape(-1, 3) if np.size(points) else np.zeros((0, 3))
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        self._virtual_obstacles = (pts, float(stamp))
        if hasattr(self.navigator, "set_virtual_obstacles"):
            self.navigator.set_virtual_obstacles(pts, float(stamp))

    def virtual_obstacles(self) -> tuple[np.ndarray, float]:
        """The last cloud handed over by :meth:`publish_virtual_obstacles` and its stamp."""
        return self._virtual_obstacles

    # ---- arms ------------------------------------------------------------------------------
    def arm_joint_names(self, arm: str) -> list[str]:
        if arm not in self.arms:
            return []
        return list(self.robot.arm_joints[arm])

    def _fail(self, message: str, failure: str) -> ActionHandle:
        return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, message, failure))

    def move_arm_joints(self, targets: Mapping[str, Sequence[float]],
                        duration: float | None = None) -> ActionHandle:
        names: list[str] = []
        start: list[float] = []
        goal: list[float] = []
        joints = self.robot.joint_positions()
        for arm, target in targets.items():
            if arm not in self.arms:
                return self._fail(f"no arm {arm!r} on this robot", "unknown_arm")
            q = np.asarray(target, dtype=float).reshape(-1)
            arm_names = self.robot.arm_joints[arm]
            if q.shape != (len(arm_names),) or not np.all(np.isfinite(q)):
                return self._fail(f"{arm} arm: expected {len(arm_names)} finite joint positions", "bad_target")
            q = self.robot.kinematics[arm].clamp(q.tolist())
            names += arm_names
            start += [joints[n] for n in arm_names]
            goal += q.tolist()
        if not names:
            return FinishedHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "nothing to move"))
        if duration is not None and not (np.isfinite(duration) and duration >= 0):
            duration = None
        try:
            traj = JointTrajectory(names, start, goal, self._limits, duration=duration)
        except ValueError as exc:
            return self._fail(str(exc), "planning_failed")
        motion = self.robot.start_motion(ArmMotion(traj, self.robot.time, tolerance=JOINT_GOAL_TOLERANCE))
        return ArmMotionHandle(self.robot, motion)

    def move_arm_cartesian(self, paths: Mapping[str, Sequence[np.ndarray]],
                           speed: float | None = None) -> ActionHandle:
        """Cartesian paths by chained IK (see :class:`CartesianPath`). The parallel grippers are
        symmetric: a waypoint may be reached rolled half a turn about its approach axis when that
        is the smaller rotation from the current grasp frame (same position, same approach and
        opening lines)."""
        for arm in paths:
            if arm not in self.arms:
                return self._fail(f"no arm {arm!r} on this robot", "unknown_arm")
        if not paths:
            return FinishedHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "nothing to move"))
        speed = self.config.grasp.cartesian_speed if speed is None or not np.isfinite(speed) or speed <= 0 \
            else float(speed)
        torso = self.robot.torso_position()
        q_start = {a: self.robot.arm_positions(a).tolist() for a in paths}
        path = CartesianPath({a: self.robot.kinematics[a] for a in paths}, paths, q_start, self._limits,
                             speed=speed, torso=torso, gripper_symmetric=True)
        if not path.ok:
            return self._fail(path.message, path.failure or "ik_unreachable")
        motion = self.robot.start_motion(ArmMotion(path, self.robot.time, tolerance=CARTESIAN_GOAL_TOLERANCE))
        return ArmMotionHandle(self.robot, motion)

    def set_grippers(self, arms: Sequence[str], closed: bool) -> ActionHandle:
        arms = list(arms)
        for arm in arms:
            if arm not in self.arms:
                return self._fail(f"no arm {arm!r} on this robot", "unknown_arm")
        for arm in arms:
            self.robot.set_gripper(arm, closed)
        return GripperHandle(self.robot, arms, closed, self.robot.time)

    def grasp_detected(self, arm: str) -> bool:
        return arm in self.arms and self.robot.grasp_detected(arm)

    def holding(self, object_id: str) -> bool:
        """True while a gripper is closed on ``object_id``'s body (beyond the interface: the
        simulated co-carrier's cue that the robot holds the other end)."""
        body = self.world.object_bodies.get(object_id)
        return body is not None and any(self.robot.grasped_body(a) == body for a in self.arms)

    def set_touchscreen(self, source: Callable[[], dict | None] | None) -> None:
        """Connects the baseline's touchscreen: ``source()`` returns the person's entry or None."""
        self._touchscreen = source

    def touchscreen_input(self) -> dict | None:
        """The person's touchscreen entry (``{"table": id, "side": +1|-1}``, the robot's end) or
        None (also when no touchscreen is connected, see :meth:`set_touchscreen`)."""
        source = self._touchscreen
        return None if source is None else source()

    def grasp_slipped(self, arm: str) -> bool:
        """True when the last grasp of ``arm`` was lost by slipping (beyond the interface)."""
        return arm in self.arms and self.robot.grasp_slipped(arm)

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        self.robot.set_compliance(bool(enabled), payload_kg)

    def compliance_enabled(self) -> bool:
        return self.robot.compliant

    # ---- head and sensors ------------------------------------------------------------------
    def look_at(self, point: ArrayLike, frame: str = "map") -> ActionHandle:
        pt = np.asarray(point, dtype=float).reshape(-1)
        if pt.shape != (3,) or not np.all(np.isfinite(pt)):
            return self._fail(f"bad point {pt.tolist()}", "bad_target")
        if frame == "map":
            pt = inverse_transform_points(self.robot.estimated_pose(), pt[None])[0]
        elif frame != "base_link":
            return self._fail(f"unknown frame {frame!r} (map or base_link)", "unknown_frame")
        self.robot.look_at_base(pt)
        return HeadHandle(self.robot, self.robot.time, self.config.robot.head_tolerance)

    def rgbd(self) -> RGBDFrame | None:
        """Renders the head camera now (once per simulated instant; cached otherwise)."""
        now = self.now()
        if self._rgbd is None or self._rgbd.stamp != now:
            self._rgbd = self.robot.render_head_camera(stamp=now)
        return self._rgbd

    def laser_scan(self) -> LaserScan | None:
        now = self.now()
        if self._scan is None or self._scan.stamp != now:
            self._scan = self.robot.laser_scan(stamp=now)
        return self._scan

    # ---- simulator only --------------------------------------------------------------------
    def ground_truth_pose(self) -> np.ndarray:
        """GROUND TRUTH base pose (metrics and tests only)."""
        return self.robot.ground_truth_pose()

    def correct_localization(self, pose: ArrayLike) -> None:
        """Sets the believed pose to ``pose`` (the sensor network's estimate)."""
        self.robot.correct_localization(pose)

    def simulate_localization_dropout(self, duration: float) -> None:
        """Fault injection: the pose estimate stops refreshing for ``duration`` seconds."""
        self._dropout_until = self.now() + max(0.0, float(duration))

    def close(self) -> None:
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        self.world.remove_step_hook(self._on_step)
