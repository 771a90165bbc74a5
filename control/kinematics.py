"""Arm kinematics and gravity torques of the robot models (pinocchio + numpy; no simulator).

Two classes:

* :class:`ArmKinematics`: torso + one arm with the base fixed (frame ``base_link``): forward
  kinematics of the gripper's grasping frame, its Jacobian, and damped-least-squares inverse
  kinematics that stays inside the joint limits (clamped at every iteration, seeded from the
  current configuration, with a few random restarts inside the limits when the seeded solve fails).
* :class:`RobotDynamics`: the whole robot; gravity torques by RNEA plus a payload held at the
  grasp frames and shared between the arms that hold it.

The arm's configuration ``q`` is the vector of the arm's joints, shoulder to wrist; the torso
lift height is a separate argument (the torso is shared by both arms, so an arm's IK never moves
it).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

__all__ = [
    "GRAVITY",
    "IKResult",
    "ArmKinematics",
    "RobotDynamics",
    "arm_joint_names_of",
    "grasp_frame_name",
]

GRAVITY = 9.81
_ROTATION_TOLERANCE = np.radians(1.0)


def grasp_frame_name(arm: str) -> str:
    """Name of the grasping frame of ``arm`` in the project's URDFs."""
    return f"gripper_{arm}_grasping_frame"


def arm_joint_names_of(model: pin.Model, arm: str) -> list[str]:
    """``arm_<arm>_1_joint``, ``arm_<arm>_2_joint``... present in ``model``, in order."""
    names = []
    i = 1
    while model.existJointName(f"arm_{arm}_{i}_joint"):
        names.append(f"arm_{arm}_{i}_joint")
        i += 1
    return names


@dataclass
class IKResult:
    """What :meth:`ArmKinematics.ik` returns (also unpackable as ``q, ok, error``)."""

    q: np.ndarray
    ok: bool
    error: float
    """Position error of the solution, m."""
    rotation_error: float = 0.0
    """Rotation error of the solution, rad (0 for a position-only solve)."""
    iterations: int = 0

    def __iter__(self) -> Iterator[Any]:
        return iter((self.q, self.ok, self.error))


class ArmKinematics:
    """Torso + one arm of a robot URDF, the base fixed, everything in ``base_link``.

    Args:
        urdf_path: Path to the robot URDF (:attr:`anticipate.robot.model.RobotModel.urdf`).
        arm: ``left`` or ``right``.
        torso: Default torso lift (m) used when a call does not give one.
        ik_tolerance: Position tolerance of :meth:`ik`, m.
        ik_max_iters: Iterations per IK attempt.
        ik_damping: Damping lambda^2 of the least-squares step.
        ik_restarts: Random restarts inside the limits after a failed seeded solve.
        seed: Seed of the restart generator (deterministic results).

    Raises:
        ValueError: When the URDF has no such arm.
    """

    def __init__(self, urdf_path: str | Path, arm: str, *, torso: float = 0.0,
                 ik_tolerance: float = 0.005, ik_max_iters: int = 200, ik_damping: float = 1e-3,
                 ik_restarts: int = 10, seed: int = 0):
        full = pin.buildModelFromUrdf(str(urdf_path))
        self.arm = arm
        self.joint_names = arm_joint_names_of(full, arm)
        if not self.joint_names:
            raise ValueError(f"{urdf_path}: no arm named {arm!r}")
        keep = set(self.joint_names)
        if full.existJointName("torso_lift_joint"):
            keep.add("torso_lift_joint")
        lock = [full.getJointId(full.names[j]) for j in range(1, full.njoints) if full.names[j] not in keep]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        self._has_torso = self.model.existJointName("torso_lift_joint")
        self._torso_idx = self.model.joints[self.model.getJointId("torso_lift_joint")].idx_q if self._has_torso else -1
        self._arm_idx = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in self.joint_names])
        self._base_frame = self.model.getFrameId("base_link")
        self._grasp_frame = self.model.getFrameId(grasp_frame_name(arm))
        if self._grasp_frame >= len(self.model.frames):
            raise ValueError(f"{urdf_path}: no frame {grasp_frame_name(arm)!r}")
        self._lower = self.model.lowerPositionLimit[self._arm_idx].copy()
        self._upper = self.model.upperPositionLimit[self._arm_idx].copy()
        self.torso = float(torso)
        self.ik_tolerance = ik_tolerance
        self.ik_max_iters = ik_max_iters
        self.ik_damping = ik_damping
        self.ik_restarts = ik_restarts
        self._rng = np.random.default_rng(seed)

    # ---- basics -----------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` of the arm joints, rad."""
        return self._lower.copy(), self._upper.copy()

    def clamp(self, q: ArrayLike) -> np.ndarray:
        """``q`` clipped into the joint limits."""
        return np.clip(np.asarray(q, dtype=float), self._lower, self._upper)

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> bool:
        qa = np.asarray(q, dtype=float)
        return bool(np.all(qa >= self._lower - tol) and np.all(qa <= self._upper + tol))

    def random_configuration(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """A configuration drawn uniformly inside the limits."""
        rng = rng or self._rng
        return rng.uniform(self._lower, self._upper)

    def _full(self, q: ArrayLike, torso: float | None) -> np.ndarray:
        qf = pin.neutral(self.model)
        qf[self._arm_idx] = np.asarray(q, dtype=float)
        if self._has_torso:
            qf[self._torso_idx] = self.torso if torso is None else float(torso)
        return qf

    def _placement(self, qf: np.ndarray) -> pin.SE3:
        pin.framesForwardKinematics(self.model, self.data, qf)
        return self.data.oMf[self._base_frame].actInv(self.data.oMf[self._grasp_frame])

    # ---- kinematics -------------------------------------------------------------------------
    def fk(self, q: ArrayLike, torso: float | None = None) -> np.ndarray:
        """``(4, 4)`` pose of the grasping frame in ``base_link``."""
        return self._placement(self._full(q, torso)).homogeneous.copy()

    def jacobian(self, q: ArrayLike, torso: float | None = None) -> np.ndarray:
        """``(6, dof)`` Jacobian of the grasping frame, linear rows first, in ``base_link`` axes."""
        qf = self._full(q, torso)
        pin.computeJointJacobians(self.model, self.data, qf)
        pin.updateFramePlacements(self.model, self.data)
        j = pin.getFrameJacobian(self.model, self.data, self._grasp_frame, pin.LOCAL_WORLD_ALIGNED)
        r = self.data.oMf[self._base_frame].rotation.T
        j = np.vstack([r @ j[:3], r @ j[3:]])
        return j[:, self._arm_idx]

    def gravity_torques(self, q: ArrayLike, payload_kg: float = 0.0,
                        payload_point: Sequence[float] = (0.0, 0.0, 0.0),
                        torso: float | None = None) -> np.ndarray:
        """``(dof,)`` arm torques holding ``q`` against gravity with ``payload_kg`` at this arm's
        grasp frame (offset ``payload_point`` in that frame). For a payload shared between arms
        use :class:`RobotDynamics`."""
        qf = self._full(q, torso)
        self.model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
        tau = pin.computeGeneralizedGravity(self.model, self.data, qf).copy()
        if payload_kg > 0.0:
            pin.computeJointJacobians(self.model, self.data, qf)
            pin.updateFramePlacements(self.model, self.data)
            j = pin.getFrameJacobian(self.model, self.data, self._grasp_frame, pin.LOCAL_WORLD_ALIGNED)
            r = self.data.oMf[self._grasp_frame].rotation @ np.asarray(payload_point, dtype=float)
            tau += (j[:3] - pin.skew(r) @ j[3:]).T @ np.array([0.0, 0.0, payload_kg * GRAVITY])
        return tau[self._arm_idx]

    def ik(self, target: np.ndarray, q_seed: ArrayLike, position_only: bool = False,
           torso: float | None = None) -> IKResult:
        """Joint positions putting the grasping frame at ``target`` (``(4, 4)`` in ``base_link``).

        Damped least squares from ``q_seed`` (clipped into the limits), clamped to the joint
        limits after every step; when that fails, up to ``ik_restarts`` restarts from random
        in-limit configurations. Never raises on an unreachable or malformed target: it returns
        ``ok=False`` with the best configuration found.

        Returns:
            :class:`IKResult` ``(q, ok, error)``: ``ok`` when the position error is below
            ``ik_tolerance`` (and, unless ``position_only``, the rotation error below 1 degree).
        """
        target = np.asarray(target, dtype=float)
        seed = self.clamp(np.nan_to_num(np.asarray(q_seed, dtype=float)))
        if target.shape != (4, 4) or not np.all(np.isfinite(target)):
            return IKResult(seed, False, float("inf"), float("inf"))
        try:
            goal = pin.SE3(target[:3, :3], target[:3, 3])
        except Exception:  # not a rigid transform
            return IKResult(seed, False, float("inf"), float("inf"))
        rot = goal.rotation
        u, _, vt = np.linalg.svd(rot)
        goal.rotation = u @ vt  # re-orthonormalise slightly noisy inputs
        best = self._solve(goal, seed, position_only, torso)
        restarts = 0
        while not best.ok and restarts < self.ik_restarts:
            restarts += 1
            trial = self._solve(goal, self.random_configuration(), position_only, torso)
            if trial.ok or trial.error + trial.rotation_error * 0.1 < best.error + best.rotation_error * 0.1:
                best = trial
        return best

    def _solve(self, goal: pin.SE3, q0: np.ndarray, position_only: bool, torso: float | None) -> IKResult:
        q = q0.copy()
        lam = self.ik_damping
        pos_err = rot_err = float("inf")
        base = None
        for it in range(self.ik_max_iters):
            qf = self._full(q, torso)
            pin.computeJointJacobians(self.model, self.data, qf)
            pin.updateFramePlacements(self.model, self.data)
            if base is None:
                base = self.data.oMf[self._base_frame]
            current = base.actInv(self.data.oMf[self._grasp_frame])
            dp = goal.translation - current.translation
            pos_err = float(np.linalg.norm(dp))
            if position_only:
                rot_err = 0.0
                err = dp
                j = pin.getFrameJacobian(self.model, self.data, self._grasp_frame, pin.LOCAL_WORLD_ALIGNED)
                j = base.rotation.T @ j[:3, self._arm_idx]
            else:
                # Error twist in the current grasp frame (log of the residual motion).
                err6 = pin.log6(current.actInv(goal)).vector
                rot_err = float(np.linalg.norm(err6[3:]))
                err = err6
                j = pin.getFrameJacobian(self.model, self.data, self._grasp_frame, pin.LOCAL)[:, self._arm_idx]
            if pos_err < self.ik_tolerance * 0.5 and rot_err < _ROTATION_TOLERANCE * 0.5:
                return IKResult(q, True, pos_err, rot_err, it)
            jj = j @ j.T
            dq = j.T @ np.linalg.solve(jj + lam * np.eye(jj.shape[0]), err)
            step = np.max(np.abs(dq))
            if step > 0.3:  # keep steps small so clamping does not throw the solve around
                dq *= 0.3 / step
            q = np.clip(q + dq, self._lower, self._upper)
        ok = pos_err < self.ik_tolerance and rot_err < _ROTATION_TOLERANCE
        return IKResult(q, ok, pos_err, rot_err, self.ik_max_iters)


class RobotDynamics:
    """Gravity torques of a whole robot URDF (pinocchio RNEA), with a payload at the grasp frames.

    Args:
        urdf_path: Path to the robot URDF.
    """

    def __init__(self, urdf_path: str | Path):
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
        self.data = self.model.createData()
        self.joint_names = [self.model.names[j] for j in range(1, self.model.njoints)]
        self._idx_q = {n: self.model.joints[self.model.getJointId(n)].idx_q for n in self.joint_names}
        self._idx_v = {n: self.model.joints[self.model.getJointId(n)].idx_v for n in self.joint_names}

    def index_of(self, joint: str) -> int:
        """Index of ``joint`` in this model's configuration vector."""
        return self._idx_q[joint]

    def q_from(self, positions: Mapping[str, float]) -> np.ndarray:
        """A configuration vector from joint positions by name (missing joints at 0)."""
        q = pin.neutral(self.model)
        for n, v in positions.items():
            if n in self._idx_q:
                q[self._idx_q[n]] = v
        return q

    def gravity_vector(self, q: np.ndarray, payload_kg: float = 0.0,
                       payload_arms: Sequence[str] = ("left", "right"),
                       payload_point: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        """Generalised torques that hold configuration ``q`` (model order) against gravity.

        Args:
            q: Configuration vector of :attr:`model`.
            payload_kg: Mass held by the grippers of ``payload_arms``, shared equally.
            payload_arms: Arms holding the payload.
            payload_point: Where the payload's share acts, in each grasp frame, m.
        """
        tau = pin.computeGeneralizedGravity(self.model, self.data, q).copy()
        arms = [a for a in payload_arms if self.model.existFrame(grasp_frame_name(a))]
        if payload_kg > 0.0 and arms:
            share = payload_kg * GRAVITY / len(arms)
            pin.computeJointJacobians(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            for arm in arms:
                fid = self.model.getFrameId(grasp_frame_name(arm))
                j = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
                r = self.data.oMf[fid].rotation @ np.asarray(payload_point, dtype=float)
                j_lin = j[:3] - pin.skew(r) @ j[3:]
                tau += j_lin.T @ np.array([0.0, 0.0, share])
        return tau

    def gravity_torques(self, q_full: Mapping[str, float], payload_kg: float = 0.0,
                        payload_arms: Sequence[str] = ("left", "right"),
                        payload_point: Sequence[float] = (0.0, 0.0, 0.0)) -> dict[str, float]:
        """Like :meth:`gravity_vector`, by joint name in and out."""
        tau = self.gravity_vector(self.q_from(q_full), payload_kg, payload_arms, payload_point)
        return {n: float(tau[self._idx_v[n]]) for n in self.joint_names}
