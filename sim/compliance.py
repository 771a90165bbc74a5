r"""Compliant arms: joint torques of gravity compensation plus a low, capped stiffness and damping.

While compliance is on, the arm joints' default motors are off and every physics step sends

.. math:: \tau = g(q, m_{payload}) + k\,(q_{set} - q) - d\,\dot q,
          \qquad |\tau| \le \tau_{max}

with :math:`g` the gravity torques of the model (pinocchio RNEA, the payload shared between the
grasp frames of the arms that hold something), :math:`q_{set}` the configuration held when
compliance started (motions move it), and :math:`k`, :math:`d` the configured stiffness and
damping (a third of the damping on the wrist joints, plus the URDF's own joint damping, which
PyBullet stops applying meanwhile), so that an external pull on a held object displaces the
end-effectors.

The torques are explicit (applied once per step), so each joint's gains are capped for
stability at the step: with :math:`m_j = 1 / (M^{-1})_{jj}` the joint's effective inertia (the
other joints free) and :math:`h = \max(h_{min}, dt / 2)`,

.. math:: k_j \le 0.2\,m_j / h^2, \qquad d_j \le 0.3\,m_j / h

recomputed every 0.1 s of simulated time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin
import pybullet as p

from anticipate.config import Config
from anticipate.control.kinematics import RobotDynamics
from anticipate.sim.physics_rate import REFERENCE_DT
from anticipate.sim.robot_body import BulletBody

__all__ = ["COMPLIANCE_CAP_MIN_STEP", "GRAVITY_REUSE_TOLERANCE", "Compliance"]

COMPLIANCE_CAP_MIN_STEP = REFERENCE_DT
"""The gain caps are computed for a step of at least this, s (:math:`h_{min}`), so the same
physical stiffness and damping hold at 240 and at 120 Hz; a coarser step scales them down with
it. The light coupled mode of the shoulder's first and third joints reaches about twice the
per-joint damping figure, which is why the URDF's joint damping must be inside the capped
damping (:meth:`Compliance.enable` turns PyBullet's own off)."""

GRAVITY_REUSE_TOLERANCE = 0.00025
"""The gravity torques are reused while no arm, torso or head joint moved more than this since
they were computed, rad: with a held table the gravity torque's gradient at the shoulder exceeds
the compliance stiffness, so the tolerance keeps the torque error far below what the carry reads
from the hands."""

_GAIN_CAP_PERIOD = 0.1
"""Simulated time between two computations of the gain caps, s."""


class Compliance:
    """Torque control of the arm joints (see the module docstring).

    Args:
        body: The robot's body.
        dynamics: The robot's rigid-body model.
        arm_joints: Joint names of each arm, shoulder to wrist (joints 5 and later of an arm are
            its wrist).
        config: The typed config (``robot.compliance_*``).
        dt: Physics time step, s.
    """

    def __init__(self, body: BulletBody, dynamics: RobotDynamics, arm_joints: Mapping[str, Sequence[str]],
                 config: Config, dt: float) -> None:
        self._body = body
        self._dynamics = dynamics
        self._dt = dt
        self._dyn_q_index = np.array([dynamics.index_of(n) for n in body.movable])
        lim = config.robot
        names = [n for a in arm_joints for n in arm_joints[a]]
        wrist = np.array([i >= 4 for a in arm_joints for i in range(len(arm_joints[a]))])
        self.joint_names: list[str] = names
        """The compliant joints: every arm joint, arm by arm."""
        self._bullet = [body.joint_index[n] for n in names]
        self._dyn = np.array([dynamics.index_of(n) for n in names])
        self._mov = np.array([body.movable.index(n) for n in names])
        self._effort = np.array([body.joint_effort[n] for n in names])
        self._k = np.where(wrist, lim.compliance_wrist_stiffness, lim.compliance_stiffness)
        # The URDF's damping of these joints is part of the compliance's while it is on (and
        # PyBullet's own off): both are explicit torques, so the caps must bound their sum.
        self._d = (np.where(wrist, lim.compliance_damping / 3.0, lim.compliance_damping)
                   + np.array([body.joint_damping[n] for n in names]))
        self._enabled = False
        self._payload = 0.0
        self._setpoint: dict[str, float] = {}
        self._setpoint_array = np.zeros(len(names))
        self._gain_caps: tuple[np.ndarray, np.ndarray] | None = None
        self._gain_caps_time = -1.0
        self._gravity_cache: tuple[tuple[float, tuple[str, ...]], np.ndarray, np.ndarray] | None = None

    @property
    def enabled(self) -> bool:
        """Whether the arms are in torque mode."""
        return self._enabled

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The stiffness and damping in use per compliant joint, capped (None before the first
        torque step after :meth:`enable`)."""
        return self._gain_caps

    def setpoint(self) -> dict[str, float]:
        """The configuration the compliance pulls towards, by joint name."""
        return dict(self._setpoint)

    def holds(self, name: str) -> bool:
        """Whether joint ``name`` has a compliance setpoint (it is an arm joint and compliance has
        been on)."""
        return name in self._setpoint

    def move_setpoint(self, name: str, value: float) -> None:
        """Moves the setpoint of joint ``name`` (a motion while compliant)."""
        self._setpoint[name] = value
        self._setpoint_array[self.joint_names.index(name)] = value

    def enable(self, payload: float, now: Mapping[str, float]) -> None:
        """Torque mode holding ``payload`` kg, about the joint positions ``now`` if it was off
        (already on, only the payload changes)."""
        self._payload = payload
        if self._enabled:
            return
        names = self.joint_names
        self._setpoint = {n: now[n] for n in names}
        self._setpoint_array = np.array([now[n] for n in names])
        self._gain_caps = None
        body = self._body
        idx = [body.joint_index[n] for n in names]
        p.setJointMotorControlArray(body.body, idx, p.VELOCITY_CONTROL, forces=[0.0] * len(idx), **body.cid)
        self._set_urdf_damping(on=False)
        self._enabled = True

    def disable(self) -> None:
        """Ends torque mode and gives PyBullet its joint damping back; the caller puts the joints
        back under position control."""
        self._enabled = False
        self._payload = 0.0
        self._set_urdf_damping(on=True)

    def _set_urdf_damping(self, on: bool) -> None:
        """PyBullet's own (explicit) joint damping of the compliant joints: the URDF's, or off
        while the compliance applies it within its capped damping (on top of the capped damping
        it made the shoulder's light coupled mode diverge at 120 Hz)."""
        body = self._body
        for n in self.joint_names:
            p.changeDynamics(body.body, body.joint_index[n],
                             jointDamping=body.joint_damping[n] if on else 0.0, **body.cid)

    def _explicit_gain_caps(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Largest stiffness and damping per joint that explicit torques keep stable (module
        docstring), for every joint of the model."""
        m = pin.crba(self._dynamics.model, self._dynamics.data, q)
        m = np.triu(m) + np.triu(m, 1).T
        eff = 1.0 / np.maximum(np.diag(np.linalg.inv(m)), 1e-12)
        h = max(COMPLIANCE_CAP_MIN_STEP, 0.5 * self._dt)
        return 0.2 * eff / h ** 2, 0.3 * eff / h

    def _gravity_torques(self, q: np.ndarray, pos: np.ndarray, holding: list[str]) -> np.ndarray:
        """Gravity (and payload) torques at ``q``, recomputed only when a joint other than the
        planar base moved more than ``GRAVITY_REUSE_TOLERANCE`` since the last computation or the
        payload changed (arms held still, the usual case between motions, cost no rigid-body
        algorithm per step)."""
        key = (self._payload if holding else 0.0, tuple(holding))
        cache = self._gravity_cache
        if (cache is not None and cache[0] == key
                and float(np.max(np.abs(pos[3:] - cache[1]))) <= GRAVITY_REUSE_TOLERANCE):
            return cache[2]
        tau_g = self._dynamics.gravity_vector(q, key[0], holding)
        self._gravity_cache = (key, pos[3:].copy(), tau_g)
        return tau_g

    def apply(self, time: float, holding: list[str]) -> None:
        """One torque step at simulated ``time``; ``holding``: the arms whose grippers hold the
        payload."""
        # Vectorised: this runs every physics step while compliant.
        body = self._body
        states = p.getJointStates(body.body, body.movable_idx, **body.cid)
        pos = np.fromiter((st[0] for st in states), float, len(states))
        vel = np.fromiter((st[1] for st in states), float, len(states))
        q = np.zeros(self._dynamics.model.nq)
        q[self._dyn_q_index] = pos
        tau_g = self._gravity_torques(q, pos, holding)
        if self._gain_caps is None or time - self._gain_caps_time > _GAIN_CAP_PERIOD:
            k_cap, d_cap = self._explicit_gain_caps(q)
            k, d = np.minimum(self._k, k_cap[self._dyn]), np.minimum(self._d, d_cap[self._dyn])
            self._gain_caps = (k, d)
            self._gain_caps_time = time
        k, d = self._gain_caps
        tau = tau_g[self._dyn] + k * (self._setpoint_array - pos[self._mov]) - d * vel[self._mov]
        tau = np.clip(tau, -self._effort, self._effort)
        p.setJointMotorControlArray(body.body, self._bullet, p.TORQUE_CONTROL, forces=tau.tolist(), **body.cid)
