"""Navigation to a pose through the anticipatory cost map: global path, local planner, recovery.

A backend (PyBullet or ROS 2 without Nav2) owns one :class:`Navigator` and calls
:meth:`Navigator.update` every control step with the robot pose, its laser scan and the newest
virtual person cloud of Algorithm 1; it sends the returned twist to the base and reports
:meth:`Navigator.status` through its ``ActionHandle``.

Recovery when the distance to go stops shrinking for ``progress_timeout``: first clear the local
cost map and re-plan, then wait ``recovery_wait`` seconds, alternating, ``max_recoveries`` times
in all; then fail with ``no_progress``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.config import Config
from anticipate.control.costmap import LocalCostmap
from anticipate.control.global_planner import GlobalPlanner, PlanningError
from anticipate.control.local_planner import LocalPlanner
from anticipate.geometry import transform_points, wrap_angle
from anticipate.robot.interface import ActionState, ActionStatus, LaserScan, RobotState
from anticipate.scene import StaticMap

__all__ = ["Navigator", "BackendNavigator"]

_ZERO = (0.0, 0.0, 0.0)


class Navigator:
    """Goal-directed navigation of an omnidirectional base (protocol in the module docstring).

    Args:
        static_map: Walls and fixed obstacles (global planning and the cost map's static layer).
        cfg: The whole config (``nav`` and ``robot`` sections are used).
        footprint_radius: Robot base radius, m.
    """

    def __init__(self, static_map: StaticMap, cfg: Config, footprint_radius: float) -> None:
        self.cfg = cfg
        self.nav = cfg.nav
        self.footprint_radius = float(footprint_radius)
        self._costmap = LocalCostmap(cfg.nav, footprint_radius, static_map)
        self.global_planner = GlobalPlanner(static_map, cfg.nav, footprint_radius)
        self.local_planner = LocalPlanner(cfg.nav, cfg.robot)
        self._goal: NDArray[np.float64] | None = None
        self._path: np.ndarray | None = None
        self._state = ActionState.PENDING  # idle: no goal yet
        self._failure: str | None = None
        self._message = "idle"
        self._progress = 0.0
        self._initial_distance = 0.0
        self._needs_plan = False
        self._last_global_plan = -math.inf
        self._best_distance = math.inf
        self._last_progress_time: float | None = None
        self._recoveries = 0
        self._wait_until: float | None = None
        self._pending_scan: tuple[LaserScan, np.ndarray] | None = None
        self._pending_virtual: tuple[np.ndarray, np.ndarray | None, float] | None = None
        self._last_sensor_tick = -math.inf
        self.update_ms = 0.0

    # ---- properties --------------------------------------------------------------------
    @property
    def costmap(self) -> LocalCostmap:
        """The local cost map (arrays for plotting: ``cost``, ``occupancy``, ``extent``)."""
        return self._costmap

    @property
    def path(self) -> np.ndarray | None:
        """The global path ``(N, 2)`` in ``map`` (None before planning or after a failure)."""
        return self._path

    @property
    def goal(self) -> np.ndarray | None:
        return None if self._goal is None else self._goal.copy()

    @property
    def running(self) -> bool:
        """A goal is set and neither reached, failed nor cancelled."""
        return self._goal is not None and self._state in (ActionState.PENDING,
                                                          ActionState.RUNNING)

    # ---- protocol ----------------------------------------------------------------------
    def start(self, goal_pose: ArrayLike, tolerance: float | None = None,
              yaw_tolerance: float | None = None) -> None:
        """Starts navigating to ``goal_pose`` ``(x, y, theta)`` in ``map``.

        A goal inside a wall fails at once (``goal_in_collision``).
        """
        goal = self._checked_goal(goal_pose)
        self._recoveries = 0
        self._best_distance = math.inf
        self._last_progress_time = None
        self._wait_until = None
        self._path = None
        self._goal = None
        self._initial_distance = 0.0
        self.local_planner.clear()
        self.local_planner.tolerance = (self.nav.goal_tolerance if tolerance is None
                                        else float(tolerance))
        self.local_planner.yaw_tolerance = (self.nav.goal_yaw_tolerance if yaw_tolerance is None
                                            else float(yaw_tolerance))
        if goal is None:
            return
        self._goal = goal
        self._state = ActionState.PENDING
        self._failure = None
        self._message = "planning"
        self._progress = 0.0
        self._needs_plan = True
        self._last_global_plan = -math.inf

    def update_goal(self, goal_pose: ArrayLike) -> None:
        """Moves the goal of a running navigation (the path follows within
        ``global_replan_period``; the final approach uses the new goal at once)."""
        current = self._goal
        if not self.running or current is None:
            return
        goal = self._checked_goal(goal_pose)
        if goal is None:
            return
        moved = float(np.hypot(*(goal[:2] - current[:2])))
        turned = abs(float(wrap_angle(goal[2] - current[2])))
        if moved < 1e-3 and turned < 1e-3:
            return
        self._goal = goal
        self.local_planner.set_goal(goal)
        if moved > 0.5 * self.nav.goal_tolerance:
            self._needs_plan = True
        if moved > self.nav.progress_epsilon:
            # A goal that moved away is not a lack of progress: measure afresh from here.
            self._best_distance = math.inf
            self._last_progress_time = None

    def cancel(self) -> None:
        """Stops navigating (the base brakes within the jerk limits)."""
        if self.running:
            self._state = ActionState.CANCELLED
            self._message = "cancelled"
        self.local_planner.clear()

    def status(self) -> ActionStatus:
        return ActionStatus(self._state, self._progress, self._message, self._failure)

    def set_virtual_obstacles(self, points: ArrayLike, stamp: float) -> None:
        """Hands over Algorithm 1's cloud ``(N, 3)`` in ``base_link`` outside :meth:`update`
        (as ``RobotInterface.publish_virtual_obstacles`` does); it is put into the cost map at the
        next sensor tick with the pose of that update."""
        pts = np.asarray(points, dtype=float)
        self._pending_virtual = (pts.reshape(-1, pts.shape[-1]) if pts.size else np.zeros((0, 3)),
                                 None, float(stamp))

    # ---- control step ------------------------------------------------------------------
    def update(self, now: float, pose: ArrayLike, velocity: ArrayLike | None, scan: LaserScan | None = None,
               virtual_points_base: ArrayLike | None = None) -> tuple[float, float, float]:
        """One control step.

        Args:
            now: Backend clock, s.
            pose: Robot pose ``(x, y, theta)`` in ``map``.
            velocity: Measured ``(v_x, v_y, omega)`` in ``base_link``.
            scan: The newest laser scan, or None if nothing new.
            virtual_points_base: Algorithm 1's cloud ``(N, 3)`` in ``base_link`` (replaces the
                previous one; an empty array clears it), or None if nothing new.

        Returns:
            The base command ``(v_x, v_y, omega)`` in ``base_link``.
        """
        t0 = time.perf_counter()
        try:
            return self._update(float(now), pose, velocity, scan, virtual_points_base)
        finally:
            self.update_ms = 1e3 * (time.perf_counter() - t0)

    def _update(self, now: float, pose_in: ArrayLike, velocity: ArrayLike | None, scan: LaserScan | None,
                virtual: ArrayLike | None) -> tuple[float, float, float]:
        pose = np.asarray(pose_in, dtype=float).reshape(-1)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)) or not math.isfinite(now):
            # No trustworthy pose: do not move.
            self.local_planner.smoother.reset()
            return _ZERO
        self._resync_smoother(velocity)
        if scan is not None:
            self._pending_scan = (scan, pose.copy())
        if virtual is not None:
            self._pending_virtual = (np.asarray(virtual, dtype=float), pose.copy(), now)

        period = 1.0 / max(self.nav.replan_rate, 1e-6)
        if now - self._last_sensor_tick >= period - 1e-9 or self._last_sensor_tick > now:
            self._integrate_sensors(now, pose)
            self._last_sensor_tick = now

        if not self.running:
            return self._brake(now)
        if self._needs_plan and (now - self._last_global_plan >= self.nav.global_replan_period
                                 or self._path is None):
            if not self._plan(pose, now):
                return self._brake(now)
        if self._wait_until is not None:
            if now < self._wait_until:
                self._message = "waiting (recovery)"
                return self._brake(now)
            self._wait_until = None
            self._last_progress_time = now
            self.local_planner.reset_timing()

        cmd = self.local_planner.update(now, pose, self._costmap)
        self._track_progress(now, pose)
        if self.local_planner.reached:
            self._state = ActionState.SUCCEEDED
            self._progress = 1.0
            self._message = "goal reached"
            self.local_planner.clear()
            return self._brake(now)
        if not self.running:
            return self._brake(now)
        self._state = ActionState.RUNNING
        if self._off_path(pose) and now - self._last_global_plan >= self.nav.global_replan_period:
            self._needs_plan = True
        return (float(cmd[0]), float(cmd[1]), float(cmd[2]))

    # ---- internals ---------------------------------------------------------------------
    def _checked_goal(self, goal_pose: ArrayLike) -> NDArray[np.float64] | None:
        goal = np.asarray(goal_pose, dtype=float).reshape(-1)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            self._fail("goal_in_collision", f"goal {goal.tolist()} is not a finite (x, y, theta)")
            return None
        if self.global_planner.goal_in_collision(goal[:2]):
            self._goal = goal
            self._fail("goal_in_collision",
                       f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside a wall or closer than the "
                       f"robot radius {self.footprint_radius:.2f} m to one")
            return None
        return goal

    def _fail(self, failure: str, message: str) -> None:
        self._state = ActionState.FAILED
        self._failure = failure
        self._message = message
        self._path = None
        self.local_planner.clear()

    def _resync_smoother(self, velocity: ArrayLike | None) -> None:
        """If the base did not follow the command (blocked, stopped by the backend), restart
        the smoother from the measured velocity so the next command is reachable."""
        v = np.asarray(velocity, dtype=float).reshape(-1) if velocity is not None else None
        if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
            return
        sm = self.local_planner.smoother
        if np.hypot(*(sm.velocity[:2] - v[:2])) > 0.3 or abs(sm.velocity[2] - v[2]) > 0.5:
            sm.reset(v)

    def _integrate_sensors(self, now: float, pose: np.ndarray) -> None:
        cm = self._costmap
        cm.recentre(pose[:2])
        if self._pending_scan is not None:
            scan, scan_pose = self._pending_scan
            cm.mark_scan(scan, scan_pose, source="laser")
            self._pending_scan = None
        if self._pending_virtual is not None:
            pts, v_pose, stamp = self._pending_virtual
            v_pose = pose if v_pose is None else v_pose
            stamp = now if not math.isfinite(stamp) else stamp
            cm.clear_source("virtual")
            if pts.ndim == 2 and pts.shape[1] >= 2 and len(pts):
                cm.mark("virtual", transform_points(v_pose, pts[:, :2]), stamp)
            self._pending_virtual = None
        cm.update(now)

    def _plan(self, pose: np.ndarray, now: float) -> bool:
        goal = self._goal
        assert goal is not None  # only a running navigation plans
        self._needs_plan = False
        self._last_global_plan = now
        try:
            path = self.global_planner.plan(pose, goal)
        except PlanningError as err:
            self._fail(err.failure, str(err))
            return False
        self._path = path
        self.local_planner.set_path(path, goal)
        self.local_planner.reset_timing()
        if self._initial_distance <= 0.0:
            self._initial_distance = max(self.local_planner.distance_to_go(pose), 1e-6)
        return True

    def _off_path(self, pose: np.ndarray) -> bool:
        if self._path is None or len(self._path) == 0:
            return False
        d = np.hypot(self._path[:, 0] - pose[0], self._path[:, 1] - pose[1])
        return float(d.min()) > 1.0

    def _track_progress(self, now: float, pose: np.ndarray) -> None:
        remaining = self.local_planner.distance_to_go(pose)
        self._progress = float(np.clip(1.0 - remaining / max(self._initial_distance, 1e-6),
                                       0.0, 1.0))
        blocked = " (blocked, waiting)" if self.local_planner.blocked else ""
        self._message = f"{remaining:.1f} m to go{blocked}"
        if (self._last_progress_time is None
                or remaining < self._best_distance - self.nav.progress_epsilon):
            self._best_distance = remaining
            self._last_progress_time = now
            return
        if self.local_planner.approaching:
            # The final approach moves centimetres: count getting closer at all as progress.
            if remaining < self._best_distance - 0.2 * self.nav.goal_tolerance:
                self._best_distance = remaining
                self._last_progress_time = now
                return
        if now - self._last_progress_time < self.nav.progress_timeout:
            return
        if self._recoveries >= self.nav.max_recoveries:
            self._fail("no_progress",
                       f"no progress for {self.nav.progress_timeout:.0f} s after "
                       f"{self._recoveries} recoveries, {remaining:.1f} m from the goal")
            return
        if self._recoveries % 2 == 0:
            self._costmap.clear()
            self._costmap.update(now)
            self._needs_plan = True
            self._last_global_plan = -math.inf
            self._message = "recovery: cleared the local cost map, re-planning"
        else:
            self._wait_until = now + self.nav.recovery_wait
            self._message = "recovery: waiting"
        self._recoveries += 1
        self._last_progress_time = now
        self._best_distance = remaining

    def _brake(self, now: float) -> tuple[float, float, float]:
        lp = self.local_planner
        cmd = lp.smooth(now, np.zeros(3))
        if np.max(np.abs(cmd)) < 1e-4:
            lp.smoother.reset()
            return _ZERO
        return (float(cmd[0]), float(cmd[1]), float(cmd[2]))


class BackendNavigator:
    """:class:`Navigator` behind the PyBullet backend's navigator protocol.

    The backend calls ``start(goal, tolerance, yaw_tolerance)``, ``update(dt, state)`` every
    control step, ``set_virtual_obstacles(points, stamp)`` when a behavior publishes Algorithm 1's
    cloud, ``status()`` and ``cancel()``. The laser scan is pulled from ``scan_source`` at the
    replan rate (a scan costs the simulator ray casts).

    Args:
        static_map: Walls and fixed obstacles.
        cfg: The whole config.
        footprint_radius: Robot base radius, m.
        scan_source: Returns the newest :class:`LaserScan` (or None), e.g. ``robot.laser_scan``.
    """

    def __init__(self, static_map: StaticMap, cfg: Config, footprint_radius: float,
                 scan_source: Callable[[], LaserScan | None] | None = None) -> None:
        self.navigator = Navigator(static_map, cfg, footprint_radius)
        self.scan_source = scan_source
        self._scan_period = 1.0 / max(cfg.nav.replan_rate, 1e-6)
        self._last_scan = -math.inf

    @property
    def costmap(self) -> LocalCostmap:
        return self.navigator.costmap

    @property
    def path(self) -> np.ndarray | None:
        return self.navigator.path

    def start(self, goal: ArrayLike, tolerance: float | None = None,
              yaw_tolerance: float | None = None) -> None:
        self.navigator.start(goal, tolerance, yaw_tolerance)

    def update_goal(self, goal: ArrayLike) -> None:
        self.navigator.update_goal(goal)

    def cancel(self) -> None:
        self.navigator.cancel()

    def status(self) -> ActionStatus:
        return self.navigator.status()

    def set_virtual_obstacles(self, points: ArrayLike, stamp: float) -> None:
        self.navigator.set_virtual_obstacles(points, stamp)

    def update(self, dt: float, state: RobotState) -> tuple[float, float, float]:
        """One control step at the state's stamp (the backend clock)."""
        now = float(state.stamp)
        scan = None
        if self.scan_source is not None and now - self._last_scan >= self._scan_period - 1e-9:
            self._last_scan = now
            scan = self.scan_source()
        return self.navigator.update(now, state.pose, state.velocity, scan, None)
