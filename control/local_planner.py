"""Local planner for an omnidirectional base: a sampling controller with a jerk-limited output.

:class:`LocalPlanner` follows the global path against the local cost map. At ``replan_rate`` it
samples body twists ``(v_x, v_y, omega)`` inside the dynamic window that the acceleration limits
allow from the current command, rolls each out for ``sim_time`` seconds, rejects rollouts that
cross a lethal cell and scores the rest by progress along the path, distance from the path,
obstacle cost and heading (a DWA for a holonomic base). Near the goal it switches to a direct,
braking approach that converges within the goal tolerances. When every rollout is lethal it
waits (zero target); when the robot already stands in a lethal cell it picks the rollout that
leaves it fastest.

The chosen twist goes through :class:`~anticipate.control.velocity_smoother.VelocitySmoother`
(ruckig's velocity interface), so the command the base receives respects the velocity,
acceleration and jerk limits.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.config import NavConfig, RobotLimits
from anticipate.control.cost_to_go import CostToGo
from anticipate.control.costmap import LETHAL_COST, LocalCostmap
from anticipate.control.velocity_smoother import VelocitySmoother
from anticipate.geometry import wrap_angle

__all__ = ["LocalPlanner", "rollout"]


def rollout(pose: Sequence[float] | NDArray[np.float64], twists: NDArray[np.float64],
            times: ArrayLike) -> NDArray[np.float64]:
    r"""Poses ``(N, M, 3)`` reached from ``pose`` by each constant body twist ``(N, 3)`` at
    ``times`` ``(M,)``: the exact integration of a constant twist :math:`(v_x, v_y, \omega)`,

    .. math:: \theta(t) = \theta_0 + \omega t, \qquad
              \begin{pmatrix} x(t) \\ y(t) \end{pmatrix} = \begin{pmatrix} x_0 \\ y_0 \end{pmatrix}
              + \frac{1}{\omega} \begin{pmatrix} v_x (\sin\theta - \sin\theta_0)
              + v_y (\cos\theta - \cos\theta_0) \\ -v_x (\cos\theta - \cos\theta_0)
              + v_y (\sin\theta - \sin\theta_0) \end{pmatrix}

    and the straight line :math:`x_0 + t\,R(\theta_0) v_{xy}` for :math:`|\omega| < 10^{-6}`.
    """
    x0, y0, th0 = (float(v) for v in pose)
    vx, vy, w = (twists[:, i:i + 1] for i in range(3))
    t = np.asarray(times, dtype=float)[None, :]
    th = th0 + w * t
    straight = np.abs(w) < 1e-6
    w_safe = np.where(straight, 1.0, w)
    s0, c0 = math.sin(th0), math.cos(th0)
    s1, c1 = np.sin(th), np.cos(th)
    x_arc = x0 + (vx * (s1 - s0) + vy * (c1 - c0)) / w_safe
    y_arc = y0 + (-vx * (c1 - c0) + vy * (s1 - s0)) / w_safe
    x_lin = x0 + t * (vx * c0 - vy * s0)
    y_lin = y0 + t * (vx * s0 + vy * c0)
    x = np.where(straight, x_lin, x_arc)
    y = np.where(straight, y_lin, y_arc)
    return np.stack([x, y, th], axis=-1)


class LocalPlanner:
    """Path-following sampling controller with a jerk-limited output.

    Args:
        cfg: Navigation parameters (rates, samples, weights, tolerances, cruise speed).
        limits: Base limits (velocity, acceleration, jerk).

    Attributes:
        smoother: The output filter; its state is the command last sent.
        plan_count: How many times the sampling ran (for rate checks).
        last_plan_ms: Wall time of the last sampling, ms.
        blocked: True when the last plan found no admissible rollout (the robot waits).
        reached: True once the goal is within both tolerances.
    """

    def __init__(self, cfg: NavConfig, limits: RobotLimits) -> None:
        self.cfg = cfg
        self.limits = limits
        self.smoother = VelocitySmoother(limits)
        self.path: NDArray[np.float64] | None = None
        self.goal: NDArray[np.float64] | None = None
        self.tolerance = cfg.goal_tolerance
        self.yaw_tolerance = cfg.goal_yaw_tolerance
        self.plan_count = 0
        self.last_plan_ms = 0.0
        self.blocked = False
        self.detouring = False
        self.reached = False
        self.target: NDArray[np.float64] = np.zeros(3)
        self._last_plan_time: float | None = None
        self._last_update_time: float | None = None
        self._arc: np.ndarray = np.zeros(0)
        self._s_robot = 0.0
        self._approach = False
        n = max(int(round(cfg.sim_time / cfg.sim_dt)), 1)
        self._times = np.arange(1, n + 1) * (cfg.sim_time / n)

    # ---- goal and path -----------------------------------------------------------------
    def set_path(self, path: ArrayLike, goal: ArrayLike, tolerance: float | None = None,
                 yaw_tolerance: float | None = None) -> None:
        """Follows ``path`` ``(N, 2)`` in ``map`` to ``goal`` ``(x, y, theta)``."""
        self.path = np.asarray(path, dtype=float)[:, :2].copy()
        seg = np.hypot(*np.diff(self.path, axis=0).T) if len(self.path) > 1 else np.zeros(0)
        self._arc = np.concatenate([[0.0], np.cumsum(seg)])
        self._s_robot = 0.0
        self.set_goal(goal, tolerance, yaw_tolerance)

    def set_goal(self, goal: ArrayLike, tolerance: float | None = None,
                 yaw_tolerance: float | None = None) -> None:
        """Moves the goal without changing the path (the final approach uses the goal itself)."""
        self.goal = np.asarray(goal, dtype=float)[:3].copy()
        if tolerance is not None:
            self.tolerance = float(tolerance)
        if yaw_tolerance is not None:
            self.yaw_tolerance = float(yaw_tolerance)
        self.reached = False

    def clear(self) -> None:
        """Forgets path and goal: the target becomes zero."""
        self.path, self.goal = None, None
        self.target = np.zeros(3)
        self._approach = False
        self.reached = False

    @property
    def approaching(self) -> bool:
        """True during the final, direct approach to the goal."""
        return self._approach

    @property
    def path_length_remaining(self) -> float:
        """Arc length from the robot's projection on the path to its end, m."""
        if self.path is None or len(self._arc) == 0:
            return 0.0
        return float(max(self._arc[-1] - self._s_robot, 0.0))

    def distance_to_go(self, pose: ArrayLike) -> float:
        """Remaining path length plus the robot's offset from the path, m."""
        if self.goal is None:
            return 0.0
        pose = np.asarray(pose, dtype=float)
        if self.path is None or len(self.path) < 2:
            return float(np.hypot(*(self.goal[:2] - pose[:2])))
        i = int(np.searchsorted(self._arc, self._s_robot))
        i = min(i, len(self.path) - 1)
        return self.path_length_remaining + float(np.hypot(*(self.path[i] - pose[:2])))

    def _project(self, path: NDArray[np.float64], xy: NDArray[np.float64]) -> float:
        """Arc length of the robot's nearest point of ``path``, searched near the previous one so
        a path that passes close to itself cannot make the robot skip ahead."""
        lo = np.searchsorted(self._arc, self._s_robot - 0.5)
        hi = np.searchsorted(self._arc, self._s_robot + 2.0, side="right")
        seg = path[lo:hi]
        if len(seg) == 0:
            return self._s_robot
        d = np.hypot(seg[:, 0] - xy[0], seg[:, 1] - xy[1])
        return float(self._arc[lo + int(np.argmin(d))])

    # ---- control loop ------------------------------------------------------------------
    def update(self, now: float, pose: ArrayLike, costmap: LocalCostmap) -> NDArray[np.float64]:
        """One control step: re-plans if ``1 / replan_rate`` passed since the last plan, then
        advances the smoother by the time since the last update.

        Returns:
            The command ``(v_x, v_y, omega)`` in ``base_link``.
        """
        period = 1.0 / max(self.cfg.replan_rate, 1e-6)
        if self._last_plan_time is None or now - self._last_plan_time >= period - 1e-9:
            self.target = self.plan(pose, costmap)
            self._last_plan_time = now
        return self.smooth(now, self.target)

    def smooth(self, now: float, target: ArrayLike) -> NDArray[np.float64]:
        """Advances the smoother to ``now`` toward ``target``."""
        dt = 0.0 if self._last_update_time is None else now - self._last_update_time
        self._last_update_time = now
        return self.smoother.step(target, min(max(dt, 0.0), 0.2))

    def reset_timing(self) -> None:
        """Makes the next :meth:`update` plan at once (after a new goal or a recovery)."""
        self._last_plan_time = None

    def plan(self, pose: ArrayLike, costmap: LocalCostmap) -> NDArray[np.float64]:
        """Chooses the target twist for this control period (see the module docstring)."""
        t0 = time.perf_counter()
        try:
            return self._plan(np.asarray(pose, dtype=float), costmap)
        finally:
            self.plan_count += 1
            self.last_plan_ms = 1e3 * (time.perf_counter() - t0)

    def _plan(self, pose: np.ndarray, costmap: LocalCostmap) -> np.ndarray:
        self.blocked = False
        goal = self.goal
        if goal is None or not np.all(np.isfinite(pose)):
            return np.zeros(3)
        if self.path is not None and len(self.path) > 1:
            self._s_robot = self._project(self.path, pose[:2])
        to_goal = goal[:2] - pose[:2]
        dist_goal = float(np.hypot(*to_goal))
        yaw_err = float(wrap_angle(goal[2] - pose[2]))
        v = self.smoother.velocity
        settled = float(np.hypot(v[0], v[1])) < 0.025 and abs(float(v[2])) < 0.05
        if dist_goal < self.tolerance and abs(yaw_err) < self.yaw_tolerance and settled:
            self.reached = True
            return np.zeros(3)
        remaining = self.distance_to_go(pose)
        if self._approach:
            self._approach = dist_goal < 2.0 * self.cfg.approach_distance
        else:
            self._approach = remaining < self.cfg.approach_distance or self.path is None
        if self._approach:
            return self._final_approach(pose, goal, costmap, dist_goal, yaw_err)
        assert self.path is not None  # without a path the approach is direct
        return self._sample(pose, self.path, goal, costmap, remaining)

    def _final_approach(self, pose: NDArray[np.float64], goal: NDArray[np.float64],
                        costmap: LocalCostmap, dist: float, yaw_err: float) -> NDArray[np.float64]:
        lim = self.limits
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ex, ey = goal[0] - pose[0], goal[1] - pose[1]
        e_body = np.array([c * ex + s * ey, -s * ex + c * ey])
        brake = math.sqrt(2.0 * 0.5 * lim.max_lin_acc * max(dist, 0.0))
        speed = min(self.cfg.cruise_speed, lim.max_lin, 1.2 * dist, brake)
        if dist < 0.3 * self.tolerance:
            speed = 0.0  # close enough: hold position while the yaw finishes
        v = e_body / dist * speed if dist > 1e-9 else np.zeros(2)
        w_brake = math.sqrt(2.0 * 0.5 * lim.max_rot_acc * abs(yaw_err))
        w = math.copysign(min(lim.max_rot, 1.5 * abs(yaw_err), w_brake), yaw_err)
        if abs(yaw_err) < 0.3 * self.yaw_tolerance:
            w = 0.0
        twist = np.array([v[0], v[1], w])
        poses = rollout(pose, twist[None, :], self._times[: max(len(self._times) // 2, 1)])
        start_cost = costmap.cost_at(pose[:2])
        cost = costmap.cost_at(poses[0, :, :2])
        if np.max(cost) >= LETHAL_COST and start_cost < LETHAL_COST:
            self.blocked = True
            return np.zeros(3)
        return twist

    def _samples(self, vcap: float) -> np.ndarray:
        cfg, lim = self.cfg, self.limits
        v0 = self.smoother.velocity
        win = cfg.window_time
        n_lin, n_rot = max(cfg.lin_samples, 2), max(cfg.rot_samples, 2)
        axes = []
        for i, (amax, vmax, n) in enumerate(((lim.max_lin_acc, vcap, n_lin),
                                             (lim.max_lin_acc, vcap, n_lin),
                                             (lim.max_rot_acc, lim.max_rot, n_rot))):
            lo = max(v0[i] - amax * win, -vmax)
            hi = min(v0[i] + amax * win, vmax)
            if lo > hi:  # outside the cap (e.g. slowing for the goal): reach back toward it
                lo = hi = float(np.clip(v0[i], -vmax, vmax))
            axes.append(np.linspace(lo, hi, n))
        # The grid of the three axes (meshgrid "ij" order), then standing still, which is always
        # a candidate (the last row stays zero).
        twists = np.zeros((n_lin * n_lin * n_rot + 1, 3))
        grid = twists[:-1].reshape(n_lin, n_lin, n_rot, 3)
        grid[..., 0] = axes[0][:, None, None]
        grid[..., 1] = axes[1][None, :, None]
        grid[..., 2] = axes[2][None, None, :]
        speed = np.hypot(twists[:, 0], twists[:, 1])
        too_fast = speed > vcap + 1e-9
        twists[too_fast, :2] *= (vcap / speed[too_fast])[:, None]
        return twists

    def _sample(self, pose: NDArray[np.float64], path: NDArray[np.float64], goal: NDArray[np.float64],
                costmap: LocalCostmap, remaining: float) -> NDArray[np.float64]:
        cfg, lim = self.cfg, self.limits
        brake = math.sqrt(2.0 * 0.5 * lim.max_lin_acc * max(remaining, 0.0))
        vcap = max(min(cfg.cruise_speed, lim.max_lin, brake), 0.05)
        twists = self._samples(vcap)
        poses = rollout(pose, twists, self._times)                       # (N, M, 3)
        cost = costmap.cost_at(poses[..., :2])                           # (N, M)
        start_cost = costmap.cost_at(pose[:2])
        if start_cost >= LETHAL_COST:
            return self._escape(twists, poses, costmap, pose)
        ok = np.all(cost < LETHAL_COST, axis=1)
        moving = np.hypot(twists[:, 0], twists[:, 1]) > 1e-6
        if not np.any(ok & moving):
            self.blocked = True
            return np.zeros(3)
        ends = poses[:, -1, :]
        carrot_s = min(self._s_robot + cfg.lookahead, self._arc[-1])
        carrot = np.array([np.interp(carrot_s, self._arc, path[:, 0]),
                           np.interp(carrot_s, self._arc, path[:, 1])])
        if remaining < 3.0 * cfg.approach_distance:
            desired_yaw = float(goal[2])
        else:
            desired_yaw = math.atan2(carrot[1] - pose[1], carrot[0] - pose[0])
        heading = np.abs(wrap_angle(ends[:, 2] - desired_yaw))
        obstacle = np.max(cost, axis=1)
        detour = self._detour_target(path, costmap)
        self.detouring = isinstance(detour, np.ndarray)
        if detour is None:
            # Path ahead is free: follow it (progress along it, stay near it).
            lo = np.searchsorted(self._arc, self._s_robot - 0.2)
            hi = np.searchsorted(self._arc, self._s_robot + cfg.sim_time * vcap + cfg.lookahead,
                                 side="right")
            ahead = path[lo:max(hi, lo + 1)]
            d = np.hypot(ends[:, None, 0] - ahead[None, :, 0], ends[:, None, 1] - ahead[None, :, 1])
            nearest = np.argmin(d, axis=1)
            path_dist = d[np.arange(len(ends)), nearest]
            progress = self._arc[lo + nearest] - self._s_robot
            score = -cfg.w_progress * progress + cfg.w_path * path_dist
        elif detour is False:
            self.blocked = True  # the path is blocked and no way around it is in view: wait
            return np.zeros(3)
        else:
            # Path ahead is blocked: go around through the cost map toward the free path beyond.
            ctg = CostToGo(costmap, detour)
            start = ctg.at(pose[:2])
            if not np.isfinite(start):
                self.blocked = True
                return np.zeros(3)
            gain = start - ctg.at(ends[:, :2])
            ok &= np.isfinite(gain)
            progress = np.where(np.isfinite(gain), gain, 0.0)
            score = -cfg.w_progress * progress
        score = score + cfg.w_obstacle * obstacle + cfg.w_heading * heading
        score[~ok] = np.inf
        best = int(np.argmin(score))
        if not moving[best] and np.allclose(twists[best], 0.0):
            # Standing still only wins when nothing better is safe; report it as a wait.
            self.blocked = bool(progress[best] <= 0.0)
        return twists[best]

    def _detour_target(self, path: NDArray[np.float64],
                       costmap: LocalCostmap) -> NDArray[np.float64] | Literal[False] | None:
        """The first free point of ``path`` after a blockage of the path ahead (the detour's target);
        None if the path inside the window is free or the blockage reaches past the window;
        False if the path is blocked up to its end (the goal itself)."""
        cfg = self.cfg
        reach = 0.5 * cfg.costmap_size - 0.3
        lo = np.searchsorted(self._arc, self._s_robot)
        hi = np.searchsorted(self._arc, self._s_robot + reach, side="right")
        ahead = path[lo:hi]
        if len(ahead) == 0:
            return None
        cost = np.asarray(costmap.cost_at(ahead))
        lethal = cost >= LETHAL_COST
        if not lethal.any():
            return None
        last_blocked = int(np.nonzero(lethal)[0][-1])
        # Aim past the inflation band: the first point beyond the blockage with a modest cost.
        beyond = np.nonzero(cost[last_blocked + 1:] < 0.5 * LETHAL_COST)[0]
        if len(beyond):
            return ahead[last_blocked + 1 + int(beyond[0])]
        if last_blocked + 1 < len(ahead):
            return ahead[-1]
        if hi >= len(path):
            return False  # the goal itself is blocked
        return None  # the blockage reaches past the window: keep following until it is in view

    def _escape(self, twists: NDArray[np.float64], poses: NDArray[np.float64], costmap: LocalCostmap,
                pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """The robot stands in a lethal cell (an obstacle came to it): leave by the rollout that
        gains the most distance from obstacles, or wait if none gains any."""
        start = costmap.distance_at(pose[:2])
        dist = np.asarray(costmap.distance_at(poses[..., :2]))           # (N, M)
        worst = dist.min(axis=1)
        gain = dist[:, -1]
        # Never get closer than we are: the rollout's worst point must not be below the start.
        gain = np.where(worst >= start - 1e-9, gain, -np.inf)
        best = int(np.argmax(gain))
        if not np.isfinite(gain[best]) or gain[best] <= start + 1e-9:
            self.blocked = True
            return np.zeros(3)
        return twists[best]
