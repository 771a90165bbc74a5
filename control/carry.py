r"""Compliant collaborative carrying with goal anticipation (paper Sec. III-D, Algorithm 3).

While robot and person carry a table, the robot's arms are compliant (gravity compensation holding
the table's weight); the person moves the robot's end-effectors through the table. The base follows
the end-effector displacement and, with anticipation, is drawn toward the robot pose that puts the
table on the anticipated layout slot (see :mod:`anticipate.control.placement` for ``update_goal``).

:func:`compliant_carry_velocity` is one pass of the loop body (lines 4-23), a pure function.
:class:`CarryController` wraps it with the state a behavior needs: the look-at target (line 3),
the partner who lets go, latching of the reached state, acceleration-limited smoothing of the
command, and (beyond the paper) a passive partner's drag taken for load, not guidance: the
guided branch (line 21) stands still where the hands, held back by a partner who only follows,
cancel the goal term (``k_e,lin |dx| = k_a,lin ||dx_goal||``, 1-1.5 m from the goal for a drag of
4-6 cm); a deflection against the goal that has held the base still for
:data:`PASSIVE_DRAG_TIME` is the partner's drag, and the displacement is measured from it from
then on. Where the held object sits and whether the partner holds it:
:mod:`anticipate.control.carried_object`. Pure: numpy and :mod:`anticipate` core types.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.config import CarryConfig
from anticipate.geometry import angle_diff, clip_planar_velocity, rotate_vectors

__all__ = [
    "PASSIVE_DRAG_TIME",
    "PASSIVE_DRAG_MAX",
    "PASSIVE_DRAG_SPEED",
    "ArmPositions",
    "CarryCommand",
    "CarryStep",
    "CarryController",
    "ee_displacement",
    "compliant_carry_velocity",
]

PASSIVE_DRAG_TIME = 1.0
"""A hand deflection against the goal that holds the base still this long is the partner's drag, s."""

PASSIVE_DRAG_MAX = 0.1
"""Deflections against the goal up to this are taken for drag; a partner holding the table back
harder holds the robot, m."""

PASSIVE_DRAG_SPEED = 0.02
"""A guided command slower than this (linear) holds the base still, m/s."""

ArmPositions = (Mapping[str, NDArray[np.float64] | Sequence[float]] | Sequence[Sequence[float]]
                | NDArray[np.float64])
"""End-effector positions in ``base_link``: by arm (``arm -> (3,)``) or an ``(n_arms, 2|3)`` array."""


@dataclass(frozen=True)
class CarryCommand:
    """Result of one pass of Algorithm 3.

    Attributes:
        velocity: ``(v_x, v_y, omega)`` in ``base_link``, clipped to the carry limits.
        branch: ``"reached"`` (lines 8-10), ``"guided"`` (line 21: ``v_ee + v_a``), ``"direct"``
            (line 23: ``k_direct * v_a``), ``"idle"`` (baseline with the hands at rest: zero), or
            ``"invalid"`` (NaN or malformed input: zero).
        dx_ee: Mean end-effector displacement ``(dx, dy)`` in ``base_link``, m.
        dx_goal: Vector to the goal ``(dx, dy)`` in ``base_link``, m (zeros without a goal).
        dth: Yaw error ``theta_goal - theta_r`` wrapped, rad (0 without a goal).
        reached: True on the ``reached`` branch.
    """

    velocity: NDArray[np.float64]
    branch: str
    dx_ee: NDArray[np.float64]
    dx_goal: NDArray[np.float64]
    dth: float
    reached: bool = False


def _as_arm_array(positions: ArmPositions, keys: Sequence[str] | None) -> NDArray[np.float64]:
    if isinstance(positions, Mapping):
        assert keys is not None  # ee_displacement passes the arms of both mappings
        return np.array([np.asarray(positions[k], dtype=float)[:3] for k in keys], dtype=float)
    arr = np.asarray(positions, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    return arr


def ee_displacement(ee_init: ArmPositions, ee_now: ArmPositions) -> NDArray[np.float64] | None:
    """Mean over the arms of ``x_ee - x_ee,init`` in ``base_link`` (Algorithm 3, line 4).

    Accepts mappings ``arm -> (3,)`` (arms present in both are used) or arrays ``(n_arms, 2|3)``.

    Returns:
        ``(dx, dy, dz)`` (dz = 0 for 2D input), or None for malformed, empty or NaN input.
    """
    try:
        keys = None
        if isinstance(ee_init, Mapping) or isinstance(ee_now, Mapping):
            if not (isinstance(ee_init, Mapping) and isinstance(ee_now, Mapping)):
                return None
            keys = sorted(set(ee_init) & set(ee_now))
            if not keys:
                return None
        a = _as_arm_array(ee_init, keys)
        b = _as_arm_array(ee_now, keys)
    except (TypeError, ValueError, KeyError, IndexError):
        return None
    if a.shape != b.shape or a.ndim != 2 or a.shape[0] == 0 or a.shape[1] not in (2, 3):
        return None
    d = (b - a).mean(axis=0)
    if not np.all(np.isfinite(d)):
        return None
    return d if d.shape[0] == 3 else np.array([d[0], d[1], 0.0])


def _zero_command(branch: str, dx_ee: NDArray[np.float64] | None = None,
                  dx_goal: NDArray[np.float64] | None = None, dth: float = 0.0,
                  reached: bool = False) -> CarryCommand:
    return CarryCommand(np.zeros(3), branch,
                        np.zeros(2) if dx_ee is None else np.asarray(dx_ee, float)[:2].copy(),
                        np.zeros(2) if dx_goal is None else np.asarray(dx_goal, float).copy(),
                        float(dth), reached)


def compliant_carry_velocity(ee_init: ArmPositions, ee_now: ArmPositions,
                             robot_pose: ArrayLike | None, goal_pose: ArrayLike | None,
                             cfg: CarryConfig, *, use_goal: bool = True) -> CarryCommand:
    r"""Collaborative carrying and goal anticipation: Algorithm 3, lines 4-23.

    With the mean hand displacement :math:`(\Delta x, \Delta y)` in ``base_link`` (line 4),
    the goal :math:`\Delta x_g = R(-\theta_r)(x_{goal} - x_r)`, :math:`\Delta\theta =
    \operatorname{wrap}(\theta_{goal} - \theta_r)` (lines 5-6) and :math:`[\cdot]` the indicator:

    .. math::

        f = [|\Delta x| > \tau_{ee}], \qquad s = [|\Delta y| > \tau_{ee}]

        v_{ee} = \big(k_{e,lin}\,\Delta x\,f,\;\; k_{e,lin}\,\Delta y\,s\,(1 - f),\;\;
                 k_{e,rot}\,\Delta y\,s\,f\big) \qquad \text{(lines 11-17)}

        v_a = \big(k_{a,lin}\,\Delta x_g,\;\; k_{a,rot}\,\Delta\theta\big)
              \qquad \text{(lines 18-19)}

        v_r = \begin{cases} v_{ee} + v_a & \lVert \Delta x_g \rVert > \tau_{direct}
              \ \text{or}\ f \quad \text{(line 21)} \\
              k_{direct}\, v_a & \text{otherwise} \quad \text{(line 23)} \end{cases}

    :math:`v_r` is zero when :math:`\lVert \Delta x_g \rVert < \tau_{goal}` and (beyond the
    paper) :math:`|\Delta\theta| < \tau_{goal,yaw}` (lines 8-10), and is clipped to the carry
    limits (:func:`anticipate.geometry.clip_planar_velocity`). Without the goal the command is
    :math:`v_{ee}` alone.

    Args:
        ee_init: End-effector positions in ``base_link`` when the compliant carry started.
        ee_now: Current end-effector positions in ``base_link``.
        robot_pose: ``(x, y, theta)`` of the robot in ``map``.
        goal_pose: Robot goal pose in ``map`` from ``update_goal`` (line 2); ignored (may be None)
            with ``use_goal=False``.
        cfg: Thresholds, gains and limits.
        use_goal: False gives the baseline: no goal term, no direct approach, no goal-reached
            stop (the person decides where the table goes).

    Returns:
        The command; see :class:`CarryCommand` for the branches.
    """
    # Line 4: end-effector displacement (mean of both arms).
    d_ee = ee_displacement(ee_init, ee_now)
    pose = np.asarray(robot_pose, dtype=float) if robot_pose is not None else None
    if d_ee is None or pose is None or pose.shape != (3,) or not np.all(np.isfinite(pose)):
        return _zero_command("invalid")
    dx, dy = float(d_ee[0]), float(d_ee[1])

    dx_goal = np.zeros(2)
    dth = 0.0
    if use_goal:
        goal = np.asarray(goal_pose, dtype=float) if goal_pose is not None else None
        if goal is None or goal.shape != (3,) or not np.all(np.isfinite(goal)):
            return _zero_command("invalid", d_ee)
        # Line 5: vector to the goal, expressed in base_link (velocities are commanded there).
        dx_goal = rotate_vectors(-pose[2], goal[:2] - pose[:2])
        # Line 6: yaw error.
        dth = float(angle_diff(goal[2], pose[2]))
        dist = float(np.hypot(*dx_goal))
        # Lines 8-10: goal reached (beyond the paper: the yaw must be within tolerance too).
        if dist < cfg.tau_goal and abs(dth) < cfg.tau_goal_yaw:
            return _zero_command("reached", d_ee, dx_goal, dth, reached=True)

    # Line 7: v_ee = v_a = v_r = 0.
    v_ee = np.zeros(3)
    v_a = np.zeros(3)
    moving_forward = abs(dx) > cfg.tau_ee
    # Lines 11-12: forward displacement drives forward (or backward).
    if moving_forward:
        v_ee[0] = cfg.k_e_lin * dx
    # Lines 13-17: lateral displacement turns while moving forward, strafes otherwise.
    if abs(dy) > cfg.tau_ee:
        if moving_forward:
            v_ee[2] = cfg.k_e_rot * dy  # line 15
        else:
            v_ee[1] = cfg.k_e_lin * dy  # line 17

    if not use_goal:
        branch = "guided" if np.any(v_ee != 0.0) else "idle"
        return CarryCommand(clip_planar_velocity(v_ee, cfg.max_lin, cfg.max_rot), branch,
                            d_ee[:2].copy(), dx_goal, dth)

    # Lines 18-19: velocity toward the anticipated goal.
    v_a[:2] = cfg.k_a_lin * dx_goal
    v_a[2] = cfg.k_a_rot * dth
    # Lines 20-23: far from the goal or guided forward: combine; close and hands at rest: direct.
    if float(np.hypot(*dx_goal)) > cfg.tau_direct or moving_forward:
        v_r, branch = v_ee + v_a, "guided"  # line 21
    else:
        v_r, branch = cfg.k_direct * v_a, "direct"  # line 23
    return CarryCommand(clip_planar_velocity(v_r, cfg.max_lin, cfg.max_rot), branch,
                        d_ee[:2].copy(), dx_goal, dth)


@dataclass
class CarryStep:
    """What :meth:`CarryController.step` tells the behavior.

    Attributes:
        velocity: Smoothed ``(v_x, v_y, omega)`` in ``base_link`` to send to the base.
        state: ``"carrying"``, ``"reached"`` (stop, leave compliance, place), ``"set_down"`` (the
            partner signalled it set its end down: stop and place; the baseline's end),
            ``"released"`` (the partner let go, or the grasp was lost, for ``release_timeout``:
            stop and report a failure), or ``"waiting"`` (unloaded for less than the timeout:
            holding still).
        command: The raw Algorithm 3 command of this step (None before the first valid step).
        look_at: Head target ``(x, y, z)`` in ``map`` (the goal, line 3), or None without a goal.
        unloaded_for: How long the hands have been without their load, s.
    """

    velocity: NDArray[np.float64]
    state: str
    command: CarryCommand | None
    look_at: NDArray[np.float64] | None
    unloaded_for: float = 0.0


@dataclass
class CarryController:
    """Stateful wrapper of Algorithm 3 for a behavior ticking at a few tens of Hz.

    Call :meth:`start` when the compliant carry begins (it records ``x_ee,init``), then
    :meth:`step` every tick. ``reached``, ``set_down`` and ``released`` latch until the next
    :meth:`start`.

    Attributes:
        cfg: Carry parameters.
        use_goal: False for the baseline (no goal term, no direct approach).
    """

    cfg: CarryConfig
    use_goal: bool = True
    ee_init: ArmPositions | None = field(default=None, init=False)
    state: str = field(default="idle", init=False)
    _last_t: float | None = field(default=None, init=False)
    _last_v: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3), init=False)
    _unloaded_since: float | None = field(default=None, init=False)
    drag: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3), init=False)
    """The partner's passive drag: the hand displacement Algorithm 3 measures from, ``base_link``."""
    _stalled_since: float | None = field(default=None, init=False)

    def start(self, ee_init: ArmPositions, t: float) -> None:
        """Begins a carry: ``ee_init`` are the end-effector positions in ``base_link`` now."""
        self.ee_init = ({k: np.asarray(v, float).copy() for k, v in ee_init.items()}
                        if isinstance(ee_init, Mapping) else np.asarray(ee_init, float).copy())
        self.state = "carrying"
        self._last_t = float(t)
        self._last_v = np.zeros(3)
        self._unloaded_since = None
        self.drag = np.zeros(3)
        self._stalled_since = None

    def _hands_less_drag(self, ee_now: ArmPositions) -> ArmPositions:
        """The hand positions less :attr:`drag` (Algorithm 3 measures the displacement from it)."""
        if not np.any(self.drag):
            return ee_now
        if isinstance(ee_now, Mapping):
            return {k: np.asarray(v, dtype=float)[:3] - self.drag for k, v in ee_now.items()}
        arr = np.asarray(ee_now, dtype=float)
        return arr - self.drag[:arr.shape[-1]]

    def _passive_drag(self, t: float, cmd: CarryCommand) -> None:
        """Takes the hands' deflection for the partner's drag once it has held the base still on
        the guided branch, against the goal, for :data:`PASSIVE_DRAG_TIME` (see the module
        docstring); forgets it once the hands are no longer held back."""
        dist = float(np.hypot(*cmd.dx_goal))
        if np.any(self.drag) and (dist == 0.0 or float((cmd.dx_ee + self.drag[:2]) @ cmd.dx_goal) >= 0.0):
            self.drag = np.zeros(3)  # the hands no longer held back: the partner let the drag go
        against = dist > 0.0 and float(cmd.dx_ee @ cmd.dx_goal) < 0.0
        still = float(np.hypot(*cmd.velocity[:2])) < PASSIVE_DRAG_SPEED
        if not (cmd.branch == "guided" and against and still):
            self._stalled_since = None
            return
        if self._stalled_since is None:
            self._stalled_since = t
            return
        if t - self._stalled_since < PASSIVE_DRAG_TIME - 1e-9:
            return
        # the deflection along the goal direction (at most PASSIVE_DRAG_MAX in all) is drag
        u = cmd.dx_goal / dist
        along = float(cmd.dx_ee @ u)
        total = self.drag[:2] + along * u
        norm = float(np.hypot(*total))
        if norm > PASSIVE_DRAG_MAX:
            total *= PASSIVE_DRAG_MAX / norm
        self.drag[:2] = total
        self._stalled_since = None

    def _smooth(self, target: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        r"""The command moved from the last one toward ``target`` by at most the acceleration
        limits over the time since, then clipped to the carry limits:

        .. math:: \Delta v_{xy} \leftarrow \Delta v_{xy}
                  \min\!\Big(1, \frac{a_{lin}\,\Delta t}{\lVert \Delta v_{xy} \rVert}\Big),
                  \qquad |\Delta\omega| \le a_{rot}\,\Delta t
        """
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        dv = target - self._last_v
        max_dv_lin = self.cfg.max_lin_acc * dt
        lin = float(np.hypot(dv[0], dv[1]))
        if lin > max_dv_lin:
            dv[:2] *= (max_dv_lin / lin) if lin > 0 else 0.0
        dv[2] = float(np.clip(dv[2], -self.cfg.max_rot_acc * dt, self.cfg.max_rot_acc * dt))
        return clip_planar_velocity(self._last_v + dv, self.cfg.max_lin, self.cfg.max_rot)

    def _stop(self, t: float) -> NDArray[np.float64]:
        self._last_t = t
        self._last_v = np.zeros(3)
        return np.zeros(3)

    def step(self, t: float, ee_now: ArmPositions, robot_pose: ArrayLike | None,
             goal_pose: ArrayLike | None = None, grasp_ok: bool = True,
             partner_holding: bool = True, partner_done: bool = False) -> CarryStep:
        """One tick.

        Args:
            t: Current time, s.
            ee_now: End-effector positions in ``base_link``.
            robot_pose: Robot pose in ``map``.
            goal_pose: Robot goal pose in ``map`` (from ``update_goal``); None for the baseline.
            grasp_ok: Both grippers still hold the object.
            partner_holding: The co-carrier holds its end (e.g.
                :func:`anticipate.control.carried_object.partner_holds_table`).
            partner_done: The partner signalled that it set its end down (baseline touchscreen).
        """
        t = float(t)
        look_at = None
        if goal_pose is not None and np.all(np.isfinite(np.asarray(goal_pose, float))):
            g = np.asarray(goal_pose, float)
            look_at = np.array([g[0], g[1], self.cfg.look_at_height])
        if partner_done and self.state == "carrying":
            self.state = "set_down"
        if self.state in ("reached", "released", "set_down") or self.ee_init is None:
            state = self.state if self.ee_init is not None else "idle"
            return CarryStep(self._stop(t), state, None, look_at)

        d_ee = ee_displacement(self.ee_init, ee_now)
        dropped = d_ee is not None and d_ee[2] < -self.cfg.release_drop
        if not grasp_ok or not partner_holding or dropped:
            if self._unloaded_since is None:
                self._unloaded_since = t
            unloaded_for = t - self._unloaded_since
            if unloaded_for >= self.cfg.release_timeout - 1e-9:
                self.state = "released"
            return CarryStep(self._stop(t), self.state if self.state == "released" else "waiting",
                             None, look_at, unloaded_for)
        self._unloaded_since = None

        use_goal = self.use_goal and goal_pose is not None
        cmd = compliant_carry_velocity(self.ee_init, self._hands_less_drag(ee_now), robot_pose, goal_pose,
                                       self.cfg, use_goal=use_goal)
        if use_goal:
            self._passive_drag(t, cmd)
        if cmd.reached:
            self.state = "reached"
            return CarryStep(self._stop(t), "reached", cmd, look_at)
        if cmd.branch == "invalid":
            return CarryStep(self._stop(t), "carrying", cmd, look_at)
        v = self._smooth(cmd.velocity, t)
        self._last_t = t
        self._last_v = v
        return CarryStep(v, "carrying", cmd, look_at)
