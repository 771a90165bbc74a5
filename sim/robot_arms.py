"""Position control of the simulated arms, torso and head, and the player of arm motions.

Joints under position control get PyBullet ``POSITION_CONTROL`` targets with the configured
gains (``config.robot.arm_position_gain`` per 1/240 s, converted per step, and
``arm_velocity_gain``) and their URDF effort limits. While the arms are compliant
(:mod:`anticipate.sim.compliance`), a target for an arm joint moves its compliance setpoint
instead.

An :class:`ArmMotion` plays a trajectory (joint space or Cartesian, anything with
``joint_names``, ``duration`` and ``sample(t) -> (q, qd)``): every physics step until the
trajectory's end it sends the sampled position and velocity as targets; after the end it holds
the last sample and succeeds once every joint is within the motion's tolerance (at once when
compliant: a compliant arm need not reach its setpoint), or fails ``settle_time`` later.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.sim.compliance import Compliance
from anticipate.sim.physics_rate import step_fraction
from anticipate.sim.robot_body import BulletBody

__all__ = ["Trajectory", "ArmMotion", "JointControl"]


class Trajectory(Protocol):
    """What an :class:`ArmMotion` plays."""

    @property
    def joint_names(self) -> Sequence[str]:
        """The joints it moves, in the order of its samples."""
        ...

    @property
    def duration(self) -> float:
        """Its length, s."""
        ...

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities ``t`` seconds after its start."""
        ...


class ArmMotion:
    """A trajectory being executed on some arm joints (position targets or compliance setpoint).

    Args:
        trajectory: The trajectory (see :class:`Trajectory`).
        start_time: Simulated time at which it starts.
        settle_time: After the trajectory ends, how long to wait for the joints to converge, s.
        tolerance: Tracking error under which the motion counts as done, rad.

    Attributes:
        state: ``running``, ``succeeded``, ``failed`` or ``cancelled``.
        message: Why it failed.
        progress: Fraction of the trajectory's duration played, 0..1.
    """

    def __init__(self, trajectory: Trajectory, start_time: float, settle_time: float = 1.0,
                 tolerance: float = 0.01) -> None:
        self.trajectory = trajectory
        self.joint_names = list(trajectory.joint_names)
        self.start_time = start_time
        self.settle_time = settle_time
        self.tolerance = tolerance
        self.state = "running"  # running | succeeded | failed | cancelled
        self.message = ""
        self.progress = 0.0

    @property
    def end_time(self) -> float:
        """Simulated time at which the trajectory ends."""
        return self.start_time + self.trajectory.duration


class JointControl:
    """Position targets of the torso, arm and head joints, and the running arm motions.

    Args:
        body: The robot's body.
        config: The typed config (``robot.arm_position_gain``, ``arm_velocity_gain``,
            ``torso_height``).
        dt: Physics time step, s.
        compliance: The arms' compliance (targets of its joints go to its setpoint while on).
    """

    def __init__(self, body: BulletBody, config: Config, dt: float, compliance: Compliance) -> None:
        self._body = body
        self._config = config
        self._compliance = compliance
        # PyBullet's position gains are per step: the configured ones are per 1/240 s.
        self._arm_gain = step_fraction(config.robot.arm_position_gain, dt)
        self._torso_target = config.robot.torso_height
        self._targets: dict[str, float] = {"head_1_joint": 0.0, "head_2_joint": 0.0}
        self._motions: list[ArmMotion] = []

    # ---- start-up ---------------------------------------------------------------------------
    def reset_torso(self) -> None:
        """Teleports the torso to ``config.robot.torso_height``."""
        body = self._body
        p.resetJointState(body.body, body.joint_index["torso_lift_joint"], self._torso_target, **body.cid)

    def reset_home(self, names: Sequence[str], positions: Sequence[float]) -> None:
        """Teleports joints to ``positions`` and makes those their targets."""
        body = self._body
        for name, value in zip(names, positions, strict=False):
            p.resetJointState(body.body, body.joint_index[name], value, **body.cid)
            self._targets[name] = value

    # ---- targets ----------------------------------------------------------------------------
    def target(self, name: str) -> float:
        """The position target of joint ``name``."""
        return self._targets[name]

    def hold(self, names: Sequence[str], positions: Sequence[float]) -> None:
        """Position targets for ``names`` under position control (no compliance setpoint)."""
        for n, v in zip(names, positions, strict=False):
            self._targets[n] = v
        self.apply_position_control(names)

    def set_joint_targets(self, names: Sequence[str], positions: Sequence[float] | np.ndarray,
                          velocities: Sequence[float] | np.ndarray | None = None) -> None:
        """Position targets for joints (while compliant: moves the compliance setpoint)."""
        comp = self._compliance
        for i, n in enumerate(names):
            self._targets[n] = float(positions[i])
            if comp.enabled and comp.holds(n):
                comp.move_setpoint(n, float(positions[i]))
        if not comp.enabled:
            self.apply_position_control(names, velocities)
        else:
            other = [n for n in names if not comp.holds(n)]
            if other:
                self.apply_position_control(other)

    def apply_position_control(self, names: Sequence[str],
                               velocities: Sequence[float] | np.ndarray | None = None) -> None:
        """Sends the targets of ``names`` (and ``velocities``) to their position motors; a joint
        without a target is held at 0 (the torso at ``torso_height``)."""
        lim = self._config.robot
        body = self._body
        idx = [body.joint_index[n] for n in names]
        targets = [self._targets.get(n, self._torso_target if n == "torso_lift_joint" else 0.0)
                   for n in names]
        kw: dict[str, Any] = dict(targetPositions=targets, forces=[body.joint_effort[n] for n in names],
                                  positionGains=[self._arm_gain] * len(names),
                                  velocityGains=[lim.arm_velocity_gain] * len(names))
        if velocities is not None:
            kw["targetVelocities"] = list(velocities)
        p.setJointMotorControlArray(body.body, idx, p.POSITION_CONTROL, **kw, **body.cid)

    # ---- motions ----------------------------------------------------------------------------
    def start_motion(self, motion: ArmMotion) -> ArmMotion:
        """Runs ``motion``; motions already running on any of its joints are cancelled."""
        joints = set(motion.joint_names)
        for m in self._motions:
            if m.state == "running" and joints & set(m.joint_names):
                m.state = "cancelled"
        self._motions = [m for m in self._motions if m.state == "running"] + [motion]
        return motion

    def cancel_motion(self, motion: ArmMotion) -> None:
        """Cancels ``motion`` (if running): its joints hold where they are now."""
        if motion.state == "running":
            motion.state = "cancelled"
            now = self._body.joint_positions()
            self.set_joint_targets(motion.joint_names, [now[n] for n in motion.joint_names])

    def update_motions(self, time: float) -> None:
        """Plays the running motions at simulated ``time`` (module docstring)."""
        if not self._motions:
            return
        for m in self._motions:
            if m.state != "running":
                continue
            t = time - m.start_time
            q, qd = m.trajectory.sample(t)
            if t <= m.trajectory.duration:
                self.set_joint_targets(m.joint_names, q, qd)
                m.progress = min(1.0, t / max(m.trajectory.duration, 1e-9))
                continue
            self.set_joint_targets(m.joint_names, q, np.zeros(len(q)))
            now = self._body.joint_positions()
            err = max((abs(now[n] - v) for n, v in zip(m.joint_names, q, strict=False)), default=0.0)
            m.progress = 1.0
            if err < m.tolerance or self._compliance.enabled:
                m.state = "succeeded"
            elif t > m.trajectory.duration + m.settle_time:
                m.state = "failed"
                m.message = f"joints did not converge (error {err:.3f} rad)"
        self._motions = [m for m in self._motions if m.state == "running"]
