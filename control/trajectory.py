"""Time-parameterised arm motions (ruckig; no simulator).

* :class:`JointTrajectory`: jerk-limited point-to-point motion of any set of joints (one or both
  arms), all joints synchronised to finish together.
* :class:`CartesianPath`: grasp-frame waypoints per arm -> a dense chain of IK solutions (each seeded
  from the previous one, so the arm moves along the straight Cartesian segments between the
  waypoints) -> jerk-limited motion along that chain, stopping at every given waypoint, all arms
  synchronised segment by segment. If any waypoint (or a point on the way to it) has no IK solution
  the path is not built: ``ok`` is False and ``failure`` is ``ik_unreachable``.

Both expose ``joint_names``, ``duration`` and ``sample(t) -> (q, qd)`` over the flat vector of
``joint_names``, so an executor runs either the same way.

Ruckig's community version has no intermediate waypoints; the Cartesian path therefore
parameterises each segment by one path coordinate per arm (the index along the dense IK chain) and
lets ruckig plan those coordinates, with limits scaled so that no joint exceeds its own limits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from ruckig import InputParameter, Result, Ruckig, Trajectory

from anticipate.config import GraspConfig
from anticipate.control.kinematics import ArmKinematics

__all__ = ["MotionLimits", "JointTrajectory", "CartesianPath", "ROTATION_RADIUS"]

ROTATION_RADIUS = 0.2
"""Rotation of the grasp frame counts as motion of a point this far from its origin, m."""


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint velocity, acceleration and jerk limits (scalars apply to every joint)."""

    velocity: float | Sequence[float]
    acceleration: float | Sequence[float]
    jerk: float | Sequence[float]

    @classmethod
    def from_config(cls, grasp: GraspConfig) -> MotionLimits:
        return cls(grasp.max_joint_vel, grasp.max_joint_acc, grasp.max_joint_jerk)

    def arrays(self, dof: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(velocity, acceleration, jerk)`` limits, one per joint of ``dof``."""
        vel, acc, jerk = (np.broadcast_to(np.asarray(v, dtype=float), (dof,)).copy()
                          for v in (self.velocity, self.acceleration, self.jerk))
        return vel, acc, jerk


def _plan(start: np.ndarray, goal: np.ndarray, vel: np.ndarray, acc: np.ndarray, jerk: np.ndarray,
          start_velocity: np.ndarray | None = None, min_duration: float | None = None) -> Trajectory | None:
    """A synchronised ruckig trajectory, or None if ruckig rejects the input."""
    dof = len(start)
    inp = InputParameter(dof)
    inp.current_position = start.tolist()
    inp.current_velocity = (np.zeros(dof) if start_velocity is None else start_velocity).tolist()
    inp.current_acceleration = [0.0] * dof
    inp.target_position = goal.tolist()
    inp.target_velocity = [0.0] * dof
    inp.target_acceleration = [0.0] * dof
    inp.max_velocity = vel.tolist()
    inp.max_acceleration = acc.tolist()
    inp.max_jerk = jerk.tolist()
    if min_duration is not None and min_duration > 0:
        inp.minimum_duration = float(min_duration)
    traj = Trajectory(dof)
    try:
        result = Ruckig(dof).calculate(inp, traj)
    except Exception:  # ruckig raises RuckigError on invalid input
        return None
    if result not in (Result.Working, Result.Finished):
        return None
    return traj


class JointTrajectory:
    """Jerk-limited, synchronised motion of ``joint_names`` from ``start`` to ``goal``.

    Args:
        joint_names: Names of the joints, in the order of ``start`` and ``goal``.
        start: Current positions.
        goal: Target positions.
        limits: Velocity, acceleration and jerk limits.
        duration: Stretch the motion to at least this long (None: the fastest feasible).
        start_velocity: Current velocities (default zero).

    Raises:
        ValueError: On mismatched lengths, non-finite values or limits ruckig rejects.
    """

    def __init__(self, joint_names: Sequence[str], start: Sequence[float], goal: Sequence[float],
                 limits: MotionLimits, duration: float | None = None,
                 start_velocity: Sequence[float] | None = None):
        self.joint_names = list(joint_names)
        self.start = np.asarray(start, dtype=float).copy()
        self.goal = np.asarray(goal, dtype=float).copy()
        dof = len(self.joint_names)
        if self.start.shape != (dof,) or self.goal.shape != (dof,):
            raise ValueError(f"expected {dof} start and goal positions, got {self.start.shape} and {self.goal.shape}")
        if not (np.all(np.isfinite(self.start)) and np.all(np.isfinite(self.goal))):
            raise ValueError("start and goal must be finite")
        vel, acc, jerk = limits.arrays(dof)
        sv = None if start_velocity is None else np.asarray(start_velocity, dtype=float)
        self._traj = _plan(self.start, self.goal, vel, acc, jerk, sv, duration) if dof else None
        if dof and self._traj is None:
            raise ValueError("ruckig could not plan the motion (check the limits)")

    @property
    def duration(self) -> float:
        return float(self._traj.duration) if self._traj is not None else 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at time ``t`` (clamped to ``[0, duration]``)."""
        if self._traj is None:
            return self.goal.copy(), np.zeros(0)
        t = min(max(float(t), 0.0), self.duration)
        q, qd, _ = self._traj.at_time(t)
        return np.asarray(q), np.asarray(qd)


_HALF_TURN_ABOUT_Z = np.diag([-1.0, -1.0, 1.0, 1.0])


def _orthonormal(rot: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(rot)
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def _interpolate_pose(a: pin.SE3, b: pin.SE3, s: float) -> pin.SE3:
    rot = a.rotation @ pin.exp3(s * pin.log3(a.rotation.T @ b.rotation))
    return pin.SE3(rot, (1.0 - s) * a.translation + s * b.translation)


@dataclass
class _Segment:
    """One waypoint-to-waypoint segment of one arm: dense joint points and their Cartesian step."""

    points: np.ndarray  # (m + 1, dof) IK chain including both ends
    step_length: float  # translation per dense step, m
    step_rotation: float  # rotation per dense step, rad

    @property
    def steps(self) -> int:
        return len(self.points) - 1


class CartesianPath:
    """Grasp-frame waypoints per arm, followed in order by chained IK and jerk-limited timing.

    Args:
        kinematics: Arm kinematics by arm name.
        waypoints: ``{arm: [T_1, T_2, ...]}``, ``(4, 4)`` grasp-frame poses in ``base_link``.
        q_start: ``{arm: current joint positions}``.
        limits: Joint limits for the timing.
        speed: Cartesian speed limit of the grasp frame, m/s (rotation: speed / ROTATION_RADIUS).
        torso: Torso lift during the motion (None: each kinematics' default).
        max_step: Longest Cartesian step between two chained IK solutions, m.
        max_rotation_step: Largest rotation between two chained IK solutions, rad.
        max_joint_jump: Largest joint change between two chained IK solutions, rad; a bigger one
            means the IK switched branches, which a straight-line motion cannot do.
        gripper_symmetric: Treat each waypoint and the same frame rolled half a turn about its
            approach axis (z) as equivalent (a parallel gripper grasps the same either way) and
            follow whichever needs less rotation.

    After construction, ``ok`` tells whether the path exists; on failure ``failure`` is
    ``ik_unreachable`` and ``message`` names the arm and waypoint.
    """

    def __init__(self, kinematics: Mapping[str, ArmKinematics], waypoints: Mapping[str, Sequence[np.ndarray]],
                 q_start: Mapping[str, Sequence[float]], limits: MotionLimits, speed: float = 0.1,
                 torso: float | None = None, max_step: float = 0.01,
                 max_rotation_step: float = math.radians(3.0), max_joint_jump: float = 0.6,
                 gripper_symmetric: bool = False):
        self.arms = [a for a in waypoints]
        self.gripper_symmetric = gripper_symmetric
        self.ok = True
        self.failure: str | None = None
        self.message = ""
        self.joint_names: list[str] = []
        self._offsets: dict[str, slice] = {}
        self._segments: dict[str, list[_Segment]] = {}
        self._timings: list[tuple[float, list[str], Trajectory]] = []
        self._start = {a: np.asarray(q_start[a], dtype=float).copy() for a in self.arms if a in q_start}
        self.final: dict[str, np.ndarray] = {}
        for arm in self.arms:
            if arm not in kinematics or arm not in self._start:
                self._fail(f"no kinematics or start configuration for arm {arm!r}")
                return
            kin = kinematics[arm]
            start = len(self.joint_names)
            self.joint_names += kin.joint_names
            self._offsets[arm] = slice(start, len(self.joint_names))
            segments = self._build_arm(kin, waypoints[arm], self._start[arm], torso, max_step,
                                       max_rotation_step, max_joint_jump)
            if segments is None:
                return
            self._segments[arm] = segments
            self.final[arm] = segments[-1].points[-1].copy() if segments else self._start[arm].copy()
        self._time(kinematics, limits, speed)

    def _fail(self, message: str) -> None:
        self.ok = False
        self.failure = "ik_unreachable"
        self.message = message

    def _build_arm(self, kin: ArmKinematics, poses: Sequence[np.ndarray], q0: np.ndarray, torso: float | None,
                   max_step: float, max_rot: float, max_jump: float) -> list[_Segment] | None:
        q = kin.clamp(q0)
        current = pin.SE3(kin.fk(q, torso))
        segments = []
        for k, pose in enumerate(poses):
            pose = np.asarray(pose, dtype=float)
            if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
                self._fail(f"{kin.arm} arm: waypoint {k + 1} is not a finite 4x4 pose")
                return None
            if self.gripper_symmetric:
                # A parallel gripper rolled half a turn about its approach axis grasps the same way:
                # take whichever of the two frames is the smaller rotation from where the arm is.
                flipped = pose @ _HALF_TURN_ABOUT_Z
                turn = np.linalg.norm(pin.log3(current.rotation.T @ _orthonormal(pose[:3, :3])))
                turn_flipped = np.linalg.norm(pin.log3(current.rotation.T @ _orthonormal(flipped[:3, :3])))
                if turn_flipped < turn:
                    pose = flipped
            # The waypoint itself first: it decides reachability (and gives a clear message).
            end = kin.ik(pose, q, torso=torso)
            if not end.ok:
                self._fail(f"IK failed for {kin.arm} arm at waypoint {k + 1} "
                           f"(position error {end.error:.3f} m)")
                return None
            target = pin.SE3(_orthonormal(pose[:3, :3]), pose[:3, 3])
            trans = float(np.linalg.norm(target.translation - current.translation))
            rot = float(np.linalg.norm(pin.log3(current.rotation.T @ target.rotation)))
            m = max(1, int(math.ceil(max(trans / max_step, rot / max_rot))))
            points = [q.copy()]
            for i in range(1, m + 1):
                sub = _interpolate_pose(current, target, i / m)
                res = kin.ik(sub.homogeneous, points[-1], torso=torso)
                if not res.ok or np.max(np.abs(res.q - points[-1])) > max_jump:
                    self._fail(f"IK failed for {kin.arm} arm on the way to waypoint {k + 1} "
                               f"({i}/{m} along the segment)")
                    return None
                points.append(res.q)
            segments.append(_Segment(np.array(points), trans / m, rot / m))
            q = points[-1]
            current = target
        return segments

    def _time(self, kinematics: Mapping[str, ArmKinematics], limits: MotionLimits, speed: float) -> None:
        n_segments = max((len(s) for s in self._segments.values()), default=0)
        t0 = 0.0
        speed = max(float(speed), 1e-3)
        for k in range(n_segments):
            arms = [a for a in self.arms if k < len(self._segments[a]) and self._segments[a][k].steps > 0]
            if not arms:
                continue
            vel, acc, jerk = [], [], []
            for a in arms:
                seg = self._segments[a][k]
                jv, ja, jj = limits.arrays(kinematics[a].dof)
                dq = np.max(np.abs(np.diff(seg.points, axis=0)), axis=0)  # per joint, per step
                dq = np.maximum(dq, 1e-9)
                cart = max(seg.step_length, seg.step_rotation * ROTATION_RADIUS, 1e-9)
                # Limits of the path coordinate (steps/s...) so every joint stays within its own.
                vel.append(min(np.min(jv / dq), speed / cart))
                acc.append(min(np.min(ja / dq), 4.0 * speed / cart))
                jerk.append(min(np.min(jj / dq), 40.0 * speed / cart))
            start = np.zeros(len(arms))
            goal = np.array([float(self._segments[a][k].steps) for a in arms])
            traj = _plan(start, goal, np.array(vel), np.array(acc), np.array(jerk))
            if traj is None:
                self._fail(f"could not time segment {k + 1}")
                return
            self._timings.append((t0, arms, traj))
            t0 += traj.duration
        self._duration = t0

    @property
    def duration(self) -> float:
        return getattr(self, "_duration", 0.0) if self.ok else 0.0

    def _arm_at(self, arm: str, k_done: int, u: float | None, ud: float) -> tuple[np.ndarray, np.ndarray]:
        """Arm state after ``k_done`` full segments, ``u`` steps into the next (None: none)."""
        segs = self._segments[arm]
        if u is None or k_done >= len(segs) or segs[k_done].steps == 0:
            if k_done == 0:
                return self._start[arm].copy(), np.zeros(len(self._start[arm]))
            last = segs[min(k_done, len(segs)) - 1].points[-1]
            return last.copy(), np.zeros(len(last))
        pts = segs[k_done].points
        u = min(max(u, 0.0), float(len(pts) - 1))
        i = min(int(math.floor(u)), len(pts) - 2)
        frac = u - i
        q = (1.0 - frac) * pts[i] + frac * pts[i + 1]
        return q, (pts[i + 1] - pts[i]) * ud

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of ``joint_names`` at time ``t`` (clamped to the path)."""
        q = np.zeros(len(self.joint_names))
        qd = np.zeros(len(self.joint_names))
        if not self.ok:
            for a, sl in self._offsets.items():
                if a in self._start:
                    q[sl] = self._start[a]
            return q, qd
        t = min(max(float(t), 0.0), self.duration)
        # Index of the active timing: the last one that started at or before t.
        active = None
        for idx, (t0, _arms, _traj) in enumerate(self._timings):
            if t0 <= t:
                active = idx
        for a in self.arms:
            sl = self._offsets[a]
            if active is None:
                q[sl], qd[sl] = self._arm_at(a, 0, None, 0.0)
                continue
            t0, arms, traj = self._timings[active]
            seg_index = self._segment_index(active)
            if a in arms:
                pos, vel, _ = traj.at_time(min(t - t0, traj.duration))
                j = arms.index(a)
                q[sl], qd[sl] = self._arm_at(a, seg_index, pos[j], vel[j])
            else:
                q[sl], qd[sl] = self._arm_at(a, min(seg_index + 1, len(self._segments[a])), None, 0.0)
        return q, qd

    def _segment_index(self, timing_index: int) -> int:
        """Segment number of a timing entry (entries skip segments where no arm moves)."""
        if not hasattr(self, "_seg_of_timing"):
            n_segments = max((len(s) for s in self._segments.values()), default=0)
            mapping = []
            for k in range(n_segments):
                if any(k < len(self._segments[a]) and self._segments[a][k].steps > 0 for a in self.arms):
                    mapping.append(k)
            self._seg_of_timing = mapping
        return self._seg_of_timing[timing_index]
