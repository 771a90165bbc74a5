"""The PyBullet backend of the robot interface: :class:`PyBulletRobot`.

It puts a :class:`~anticipate.sim.robot.SimRobot` into a :class:`~anticipate.sim.world.SimWorld`
and implements :class:`~anticipate.robot.interface.RobotInterface` on top of it. Nothing blocks:
long actions return handles that the caller polls while :meth:`PyBulletRobot.spin` steps the
world.

What the robot knows comes from its own sensors: the pose in :meth:`state` is the localization
estimate (odometry corrected through :meth:`correct_localization`), never the ground truth; the
scene model comes from an injected ``scene_source`` (the perception service), never from the
simulator's ground truth. :meth:`ground_truth_pose` exists for metrics only.

Navigation sits behind the small :class:`Navigator` protocol (``start``, ``update``, ``status``,
``cancel``); the default :class:`DirectGoalNavigator` is a proportional omnidirectional goal
controller with the base's limits, to be replaced by the cost-map planner
(:meth:`PyBulletRobot.set_navigator`).

Safety (SPEC section 12): a base command on stale state (no fresh pose for
``safety.stale_state_timeout``) is replaced by zero, and the base stops when no command arrives
for ``safety.tick_stall_timeout`` while no navigation runs.
"""

from __future__ import annotations

import inspect
import math
from typing import Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from anticipate.config import Config
from anticipate.control.trajectory import CartesianPath, JointTrajectory, MotionLimits
from anticipate.geometry import inverse_transform_points, wrap_angle
from anticipate.robot.interface import (
    ActionHandle, ActionState, ActionStatus, LaserScan, RGBDFrame, RobotInterface, RobotState,
)
from anticipate.scene import SceneModel, StaticMap
from anticipate.sim.robot import ArmMotion, SimRobot

__all__ = [
    "Navigator",
    "DirectGoalNavigator",
    "NavigationHandle",
    "ArmMotionHandle",
    "GripperHandle",
    "HeadHandle",
    "FinishedHandle",
    "PyBulletRobot",
]


# =============================================================================================
# navigation
# =============================================================================================
@runtime_checkable
class Navigator(Protocol):
    """What the backend needs of a navigation controller."""

    def start(self, goal: Sequence[float], tolerance: float, yaw_tolerance: float) -> None:
        """Begins driving to ``goal`` ``(x, y, theta)`` in ``map``."""

    def update_goal(self, goal: Sequence[float]) -> None:
        """Moves the goal of the running navigation."""

    def update(self, dt: float, state: RobotState) -> tuple[float, float, float]:
        """One control step: the base velocity ``(vx, vy, omega)`` in ``base_link``."""

    def status(self) -> ActionStatus:
        """Where the navigation is."""

    def cancel(self) -> None:
        """Stops the navigation (status CANCELLED)."""


JOINT_GOAL_TOLERANCE = 0.02
"""A joint-space motion succeeds when every joint is this close to its goal, rad."""
CARTESIAN_GOAL_TOLERANCE = 0.01
"""A Cartesian motion succeeds when every joint is this close to its last IK solution, rad."""
ROTATION_WEIGHT = 0.3
"""Metres of progress a radian of yaw error counts for (no-progress detection)."""


class DirectGoalNavigator:
    """Proportional omnidirectional goal controller (no obstacle avoidance).

    Drives straight at the goal in ``base_link`` with ``v = k_lin * error`` capped at
    ``nav.cruise_speed`` and ``omega = k_rot * yaw error``; succeeds when within the tolerances and
    nearly stopped; fails with ``no_progress`` when distance + 0.3 m/rad * yaw error has not shrunk
    by 5 cm for ``nav.progress_timeout``.

    Args:
        config: The typed config (``nav`` and ``robot`` sections).
        k_lin: Linear gain, 1/s.
        k_rot: Angular gain, 1/s.
    """

    def __init__(self, config: Config, k_lin: float = 1.2, k_rot: float = 1.5):
        self.config = config
        self.k_lin = k_lin
        self.k_rot = k_rot
        self._goal: np.ndarray | None = None
        self._state = ActionState.PENDING
        self._message = ""
        self._failure: str | None = None
        self._progress = 0.0
        self._start_dist = 0.0
        self._best = math.inf
        self._best_time = 0.0
        self._time = 0.0
        self._tolerance = config.nav.goal_tolerance
        self._yaw_tolerance = config.nav.goal_yaw_tolerance
        self.virtual_obstacles = np.zeros((0, 3))

    def start(self, goal: Sequence[float], tolerance: float, yaw_tolerance: float) -> None:
        self._goal = np.asarray(goal, dtype=float).copy()
        self._tolerance = tolerance
        self._yaw_tolerance = yaw_tolerance
        self._state = ActionState.RUNNING
        self._failure = None
        self._message = "started"
        self._start_dist = -1.0
        self._best = math.inf
        self._best_time = self._time

    def update_goal(self, goal: Sequence[float]) -> None:
        if self._state is ActionState.RUNNING:
            self._goal = np.asarray(goal, dtype=float).copy()
            self._best = math.inf
            self._best_time = self._time

    def set_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        """Kept for a planner that uses them; this controller does not avoid obstacles."""
        self.virtual_obstacles = np.asarray(points, dtype=float).reshape(-1, 3)

    def update(self, dt: float, state: RobotState) -> tuple[float, float, float]:
        self._time += dt
        if self._state is not ActionState.RUNNING or self._goal is None:
            return 0.0, 0.0, 0.0
        pose = np.asarray(state.pose, dtype=float)
        err = inverse_transform_points(pose, self._goal[None, :2])[0, :2]
        dist = float(np.linalg.norm(err))
        yaw_err = wrap_angle(self._goal[2] - pose[2])
        if self._start_dist < 0:
            self._start_dist = max(dist, 1e-6)
        self._progress = float(np.clip(1.0 - dist / self._start_dist, 0.0, 1.0))
        self._message = f"{dist:.2f} m to go"
        speed = float(np.linalg.norm(state.velocity[:2]))
        if dist < self._tolerance and abs(yaw_err) < self._yaw_tolerance and speed < 0.05 \
                and abs(state.velocity[2]) < 0.05:
            self._state = ActionState.SUCCEEDED
            self._progress = 1.0
            self._message = "goal reached"
            return 0.0, 0.0, 0.0
        remaining = dist + ROTATION_WEIGHT * abs(yaw_err)
        if remaining < self._best - 0.05:
            self._best = remaining
            self._best_time = self._time
        if self._time - self._best_time > self.config.nav.progress_timeout:
            self._state = ActionState.FAILED
            self._failure = "no_progress"
            self._message = f"no progress for {self.config.nav.progress_timeout:.0f} s, {dist:.2f} m to go"
            return 0.0, 0.0, 0.0
        # Speed that can still stop within the remaining distance at the base's deceleration.
        lim = self.config.robot
        v_stop = math.sqrt(2.0 * lim.max_lin_acc * 0.8 * dist)
        v = min(self.k_lin * dist, self.config.nav.cruise_speed, v_stop)
        vx, vy = (err / dist * v) if dist > 1e-9 else (0.0, 0.0)
        w_stop = math.sqrt(2.0 * lim.max_rot_acc * 0.8 * abs(yaw_err))
        w = math.copysign(min(self.k_rot * abs(yaw_err), lim.max_rot, w_stop), yaw_err)
        return float(vx), float(vy), float(w)

    def status(self) -> ActionStatus:
        return ActionStatus(self._state, self._progress, self._message, self._failure)

    def cancel(self) -> None:
        if not self._state.done:
            self._state = ActionState.CANCELLED
            self._message = "cancelled"


class NavigationHandle(ActionHandle):
    """A navigation started by :meth:`PyBulletRobot.navigate_to`."""

    def __init__(self, backend: "PyBulletRobot", navigator: Navigator):
        self._backend = backend
        self._navigator = navigator
        self._final: ActionStatus | None = None

    def status(self) -> ActionStatus:
        if self._final is not None:
            return self._final
        return self._navigator.status()

    def cancel(self) -> None:
        if self._final is None and not self._navigator.status().state.done:
            self._navigator.cancel()
            self._backend._navigation_ended(self)
        self._freeze()

    def _freeze(self, status: ActionStatus | None = None) -> None:
        if self._final is None:
            self._final = status or self._navigator.status()

    def update_goal(self, goal: Sequence[float]) -> None:
        """Moves the goal of this navigation (ignored once it is done or a bad goal)."""
        goal = np.asarray(goal, dtype=float)
        if self._final is None and goal.shape == (3,) and np.all(np.isfinite(goal)):
            self._navigator.update_goal(goal)


class FinishedHandle(ActionHandle):
    """An action that ended as soon as it was asked (a failure before moving, a no-op)."""

    def __init__(self, status: ActionStatus):
        self._status = status

    def status(self) -> ActionStatus:
        return self._status

    def cancel(self) -> None:
        pass


class ArmMotionHandle(ActionHandle):
    """An arm motion executed by the simulated robot."""

    def __init__(self, robot: SimRobot, motion: ArmMotion):
        self._robot = robot
        self._motion = motion

    def status(self) -> ActionStatus:
        m = self._motion
        state = {"running": ActionState.RUNNING, "succeeded": ActionState.SUCCEEDED,
                 "failed": ActionState.FAILED, "cancelled": ActionState.CANCELLED}[m.state]
        failure = "did_not_converge" if m.state == "failed" else None
        return ActionStatus(state, m.progress, m.message, failure)

    def cancel(self) -> None:
        self._robot.cancel_motion(self._motion)

    @property
    def duration(self) -> float:
        return self._motion.trajectory.duration


class GripperHandle(ActionHandle):
    """Open or close of one or more grippers: done when the fingers stopped."""

    def __init__(self, robot: SimRobot, arms: Sequence[str], closed: bool, start: float, timeout: float = 3.0):
        self._robot = robot
        self._arms = list(arms)
        self._closed = closed
        self._start = start
        self._timeout = timeout
        self._cancelled = False

    def status(self) -> ActionStatus:
        if self._cancelled:
            return ActionStatus(ActionState.CANCELLED, 0.0, "cancelled")
        settled = [self._robot.gripper_settled(a) for a in self._arms]
        if all(settled):
            held = [a for a in self._arms if self._robot.grasp_detected(a)]
            what = "closed" if self._closed else "open"
            msg = f"{what}; holding with {', '.join(held)}" if held else what
            return ActionStatus(ActionState.SUCCEEDED, 1.0, msg)
        if self._robot.time - self._start > self._timeout:
            return ActionStatus(ActionState.FAILED, 0.5, "fingers still moving", "gripper_timeout")
        return ActionStatus(ActionState.RUNNING, sum(settled) / len(settled), "moving")

    def cancel(self) -> None:
        self._cancelled = True


class HeadHandle(ActionHandle):
    """A head look-at: done when both head joints are within ``robot.head_tolerance``."""

    def __init__(self, robot: SimRobot, start: float, tolerance: float, timeout: float = 3.0):
        self._robot = robot
        self._start = start
        self._tolerance = tolerance
        self._timeout = timeout
        self._cancelled = False

    def status(self) -> ActionStatus:
        if self._cancelled:
            return ActionStatus(ActionState.CANCELLED, 0.0, "cancelled")
        err = self._robot.head_error()
        if err < self._tolerance:
            return ActionStatus(ActionState.SUCCEEDED, 1.0, "looking at the point")
        if self._robot.time - self._start > self._timeout:
            return ActionStatus(ActionState.FAILED, 0.5, f"head {err:.3f} rad off", "head_timeout")
        return ActionStatus(ActionState.RUNNING, 0.5, f"head {err:.3f} rad off")

    def cancel(self) -> None:
        self._cancelled = True


# =============================================================================================
# the backend
# =============================================================================================
class PyBulletRobot(RobotInterface):
    """The robot interface on the simulated lab (see the module docstring).

    Args:
        world: The simulated lab (``SimWorld``: client, dt, time, rng, scenario, add_step_hook,
            step, static_map, label_link/label_id).
        config: The typed config.
        scene_source: Callable returning the current scene model from the sensor network (the
            perception service); None gives an empty scene model stamped now.
        navigator: Navigation controller (default :class:`DirectGoalNavigator`).
    """

    def __init__(self, world, config: Config | None = None,
                 scene_source: Callable[[], SceneModel] | None = None,
                 navigator: Navigator | None = None):
        self.world = world
        self.config = config or getattr(world, "config", None) or Config()
        spec = world.scenario.robot
        self.robot = SimRobot(world.client, spec.model, spec.start, self.config, rng=world.rng,
                              label_fn=getattr(world, "label_link", None),
                              label_id=getattr(world, "label_id", None), dt=world.dt)
        self.robot.time = world.time
        self.arms = self.robot.arms
        self.footprint_radius = self.robot.footprint_radius
        self.scene_source = scene_source
        self.navigator: Navigator = navigator or DirectGoalNavigator(self.config)
        self._nav_handle: NavigationHandle | None = None
        self._virtual_obstacles = (np.zeros((0, 3)), 0.0)
        self._last_cmd_time = world.time
        self._pose_stamp = world.time
        self._dropout_until = -math.inf
        self._control_period = 1.0 / max(self.config.robot.control_rate, 1.0)
        self._next_control = world.time
        self._rgbd: RGBDFrame | None = None
        self._state_cache: tuple[tuple, RobotState] | None = None
        self._scan: LaserScan | None = None
        self._limits = MotionLimits.from_config(self.config.grasp)
        self._attach_to_world()
        floor = getattr(world, "floor_id", None)
        if floor is not None:
            self.robot.ignore_collisions_with(floor)
        world.add_step_hook(self._on_step)

    def _attach_to_world(self) -> None:
        attach = getattr(self.world, "attach_robot", None)
        if attach is None:
            return
        kwargs = {"pose_fn": self.robot.ground_truth_pose, "velocity_fn": self.robot.measured_velocity}
        try:
            params = inspect.signature(attach).parameters
            kwargs = {k: v for k, v in kwargs.items() if k in params}
        except (TypeError, ValueError):
            kwargs = {}
        attach(self.robot.body, self.robot.footprint_radius, **kwargs)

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
        if self._stale(now):
            self.robot.set_base_velocity(0.0, 0.0, 0.0)
            if self._nav_handle is not None:
                return
        if self._nav_handle is not None:
            st = self.navigator.status()
            if st.state.done:
                self._navigation_ended(self._nav_handle)
                self.robot.set_base_velocity(0.0, 0.0, 0.0)
            else:
                cmd = self.navigator.update(self._control_period, self.state())
                self.robot.set_base_velocity(*cmd)
                self._last_cmd_time = now
                if self.navigator.status().state.done:
                    self._navigation_ended(self._nav_handle)
                    self.robot.set_base_velocity(0.0, 0.0, 0.0)
        elif now - self._last_cmd_time > safety.tick_stall_timeout:
            self.robot.set_base_velocity(0.0, 0.0, 0.0)

    def _stale(self, now: float) -> bool:
        return now - self._pose_stamp > self.config.safety.stale_state_timeout

    def _navigation_ended(self, handle: NavigationHandle) -> None:
        if self._nav_handle is handle:
            handle._freeze()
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
            for name in ("base_x_joint", "base_y_joint", "base_yaw_joint"):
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
        """Commands the base (``base_link``); cancels a running navigation; zero on stale state."""
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        self._last_cmd_time = self.now()
        if self._stale(self.now()):
            return self.robot.set_base_velocity(0.0, 0.0, 0.0)
        return self.robot.set_base_velocity(vx, vy, omega)

    def navigate_to(self, goal: Sequence[float], *, tolerance: float | None = None,
                    yaw_tolerance: float | None = None) -> ActionHandle:
        goal = np.asarray(goal, dtype=float).reshape(-1)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, f"bad goal {goal.tolist()}", "bad_goal"))
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        nav = self.config.nav
        self.navigator.start(goal, nav.goal_tolerance if tolerance is None else float(tolerance),
                             nav.goal_yaw_tolerance if yaw_tolerance is None else float(yaw_tolerance))
        self._nav_handle = NavigationHandle(self, self.navigator)
        return self._nav_handle

    def set_navigator(self, navigator: Navigator) -> None:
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
        names, start, goal = [], [], []
        joints = self.robot.joint_positions()
        for arm, q in targets.items():
            if arm not in self.arms:
                return self._fail(f"no arm {arm!r} on this robot", "unknown_arm")
            q = np.asarray(q, dtype=float).reshape(-1)
            arm_names = self.robot.arm_joints[arm]
            if q.shape != (len(arm_names),) or not np.all(np.isfinite(q)):
                return self._fail(f"{arm} arm: expected {len(arm_names)} finite joint positions", "bad_target")
            q = self.robot.kinematics[arm].clamp(q)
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
        q_start = {a: self.robot.arm_positions(a) for a in paths}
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
        body = getattr(self.world, "object_bodies", {}).get(object_id)
        return body is not None and any(self.robot.grasped_body(a) == body for a in self.arms)

    def set_touchscreen(self, source: Callable[[], dict | None] | None) -> None:
        """Connects the baseline's touchscreen: ``source()`` returns the person's entry or None."""
        self._touchscreen = source

    def touchscreen_input(self) -> dict | None:
        """The person's touchscreen entry (``{"table": id, "side": +1|-1}``, the robot's end) or
        None (also when no touchscreen is connected, see :meth:`set_touchscreen`)."""
        source = getattr(self, "_touchscreen", None)
        return None if source is None else source()

    def grasp_slipped(self, arm: str) -> bool:
        """True when the last grasp of ``arm`` was lost by slipping (beyond the interface)."""
        return arm in self.arms and self.robot.grasp_slipped(arm)

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        self.robot.set_compliance(bool(enabled), payload_kg)

    def compliance_enabled(self) -> bool:
        return self.robot.compliant

    # ---- head and sensors ------------------------------------------------------------------
    def look_at(self, point: Sequence[float], frame: str = "map") -> ActionHandle:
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

    def correct_localization(self, pose: Sequence[float]) -> None:
        """Sets the believed pose to ``pose`` (the sensor network's estimate)."""
        self.robot.correct_localization(pose)

    def simulate_localization_dropout(self, duration: float) -> None:
        """Fault injection: the pose estimate stops refreshing for ``duration`` seconds."""
        self._dropout_until = self.now() + max(0.0, float(duration))

    def close(self) -> None:
        if self._nav_handle is not None:
            self._nav_handle.cancel()
        remove = getattr(self.world, "remove_step_hook", None)
        if remove is not None:
            remove(self._on_step)
