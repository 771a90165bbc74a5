"""The simulated robot in PyBullet: base, torso, arms, grippers, head camera, laser, odometry.

:class:`SimRobot` owns one robot body in a PyBullet client. It knows nothing of behaviors or of
the robot interface (that is :mod:`anticipate.sim.backend`); it offers the actuators and sensors a
real robot's drivers would, and :meth:`SimRobot.step` must run once before every physics step
(``SimWorld.add_step_hook(robot.step)``).

* Base: the URDF's three planar joints under velocity control. Commands are in ``base_link``,
  rotated into the world every step, clipped to ``config.robot`` limits, acceleration-limited, and
  force-limited (``base_max_force``) so that a hard enough push moves the base.
* Arms: position control (PyBullet POSITION_CONTROL) or compliance: the default motors off and
  joint torques = gravity compensation (pinocchio RNEA, holding a payload at the grasp frames) plus
  a low joint stiffness and damping about the configuration held when compliance started, so an
  external pull on a held object displaces the end-effectors.
* Grippers: two prismatic fingers; a grasp is detected when both fingers touch the same body and
  stopped before closing fully; while grasped, a force-limited fixed constraint joins the grasp
  frame and the object, and a slip (the object moved away from where it was grasped) is detected
  and reported.
* Head: pan/tilt position control and look-at; the RGB-D camera renders on demand.
* Laser: ``rayTestBatch`` in the laser plane, starting outside the base so the robot does not see
  itself.
* Odometry: integrates the measured base velocity with a per-run scale error
  (``config.perception.odom_drift_lin/rot``) and a heading bias per metre driven
  (``odom_yaw_drift``); the believed pose is the odometry composed with a
  map->odom correction set by :meth:`SimRobot.correct_localization`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.control.kinematics import ArmKinematics, RobotDynamics, grasp_frame_name
from anticipate.geometry import se2_compose, se2_inverse, wrap_angle
from anticipate.robot.interface import CameraIntrinsics, LaserScan, RGBDFrame
from anticipate.sim.cameras import render_rgbd
from anticipate.sim.physics_rate import REFERENCE_DT, physics_dt, step_fraction

__all__ = [
    "MODELS_DIR",
    "RobotSpec",
    "ROBOT_SPECS",
    "SimRobot",
    "ArmMotion",
    "quaternion_matrix",
    "pose_matrix",
]

MODELS_DIR = Path(__file__).resolve().parent / "models"

FINGER_CLEARANCE = 0.02
"""Opened this much wider than where they held an object, fingers collide with it again, m."""

GRIPPER_STILL_SPEED = 5e-3
"""Fingers slower than this (m/s) count as still: closed on a light chair that the squeeze
creeps over a low-friction floor, they never get slower than ~2 mm/s."""

GRIPPER_SETTLE_TIME = 12.0 / 240.0
"""Fingers still (see ``GRIPPER_STILL_SPEED``) this long have settled after a command, s."""

GRASP_STILL_TIME = 6.0 / 240.0
"""Fingers closed on the same body and still this long hold it (the grasp is attached), s."""

FINGER_POSITION_GAIN = 0.5
"""POSITION_CONTROL position gain of the finger motors per 1/240 s (converted per step)."""

BASE_HOLD_POSITION_GAIN = 0.1
"""POSITION_CONTROL position gain of the braked base per 1/240 s (PyBullet's default at 240 Hz)."""

COMPLIANCE_CAP_MIN_STEP = REFERENCE_DT
"""The compliance's gain caps (``SimRobot._explicit_gain_caps``) are computed for a step of at
least this, s: the same physical stiffness and damping at 240 and 120 Hz (at 120 Hz they keep
``d dt / m <= 0.6`` and ``k dt^2 / m <= 0.8`` per joint, inside the explicit limits of 2 and 4;
the light coupled mode of the shoulder's first and third joints reaches about twice the per-joint
damping figure, 1.2, which is why the URDF's joint damping must be inside the capped damping, see
``SimRobot._set_urdf_damping``); a coarser step than 1/120 s scales them down with it."""

GRAVITY_REUSE_TOLERANCE = 0.00025
"""The compliance's gravity torques are reused while no arm, torso or head joint moved more than
this since they were computed, rad (see ``SimRobot._gravity_torques``): with a held table the
gravity torque's gradient (~55 N m/rad at the shoulder) exceeds the compliance stiffness
(15 N m/rad), so the tolerance must keep the error (~0.014 N m) far below what the carry reads
from the hands (about 1 mrad, under a millimetre at the hand)."""


@dataclass(frozen=True)
class RobotSpec:
    """What differs between the robot models."""

    urdf: Path
    arms: tuple[str, ...]
    footprint_radius: float
    home: Mapping[str, tuple[float, ...]]
    """Home joint positions of each arm, shoulder to wrist."""


ROBOT_SPECS: dict[str, RobotSpec] = {
    "tiago": RobotSpec(
        MODELS_DIR / "tiago.urdf", ("left", "right"), 0.27,
        {"left": (0.1, 1.3, 0.0, -2.2, 0.0, 0.9, 0.0), "right": (-0.1, 1.3, 0.0, -2.2, 0.0, 0.9, 0.0)},
    ),
    "hsr": RobotSpec(MODELS_DIR / "hsr.urdf", ("right",), 0.22, {"right": (1.0, 0.0, -1.0, 0.0, 0.0)}),
}


def quaternion_matrix(quat: Sequence[float]) -> np.ndarray:
    """``(3, 3)`` rotation of a PyBullet quaternion ``(x, y, z, w)``."""
    return np.asarray(p.getMatrixFromQuaternion(quat), dtype=float).reshape(3, 3)


def pose_matrix(pos: Sequence[float], quat: Sequence[float]) -> np.ndarray:
    """``(4, 4)`` homogeneous transform of a position and a PyBullet quaternion."""
    t = np.eye(4)
    t[:3, :3] = quaternion_matrix(quat)
    t[:3, 3] = pos
    return t


def _planar_matrix(pose: Sequence[float]) -> np.ndarray:
    x, y, th = (float(v) for v in pose)
    t = np.eye(4)
    c, s = math.cos(th), math.sin(th)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:2, 3] = (x, y)
    return t


def _planar_inverse(pose: Sequence[float]) -> np.ndarray:
    """``(4, 4)`` inverse of :func:`_planar_matrix` (closed form: no matrix inversion)."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    t = np.eye(4)
    t[:2, :2] = [[c, s], [-s, c]]
    t[0, 3] = -(c * x + s * y)
    t[1, 3] = s * x - c * y
    return t


class ArmMotion:
    """A trajectory being executed on some arm joints (position targets or compliance setpoint).

    Args:
        trajectory: Anything with ``joint_names``, ``duration`` and ``sample(t) -> (q, qd)``.
        start_time: Simulated time at which it starts.
        settle_time: After the trajectory ends, how long to wait for the joints to converge.
        tolerance: Tracking error (rad) under which the motion counts as done.
    """

    def __init__(self, trajectory, start_time: float, settle_time: float = 1.0, tolerance: float = 0.01):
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
        return self.start_time + self.trajectory.duration


class SimRobot:
    """One robot body in a PyBullet client (see the module docstring).

    Args:
        client: PyBullet physics client id.
        model: ``tiago`` or ``hsr``.
        start_pose: ``(x, y, theta)`` of ``base_link`` in the world (= ``map``).
        config: The typed config (defaults when None).
        rng: Random generator for the odometry errors (seeded: deterministic).
        label_fn: ``(body, link) -> (class, object id) | None`` for camera segmentation (the world's
            ``label_link``); None gives an all-zero mask.
        label_id: Stable compact id of a label (the world's ``label_id``).
        dt: Physics time step, s (None: ``1 / config.robot.physics_rate``).
    """

    def __init__(self, client: int, model: str = "tiago", start_pose: Sequence[float] = (0.0, 0.0, 0.0),
                 config: Config | None = None, rng: np.random.Generator | None = None,
                 label_fn: Callable[[int, int], tuple[str, str] | None] | None = None,
                 label_id: Callable[[tuple[str, str]], int] | None = None, dt: float | None = None):
        if model not in ROBOT_SPECS:
            raise ValueError(f"unknown robot model {model!r} (known: {', '.join(ROBOT_SPECS)})")
        self.client = client
        self.model = model
        self.spec = ROBOT_SPECS[model]
        self.config = config or Config()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.label_fn = label_fn
        self.label_id = label_id
        self.dt = physics_dt(self.config) if dt is None else float(dt)
        self.time = 0.0
        # PyBullet's position gains are per step: the configured ones are per 1/240 s.
        self._arm_gain = step_fraction(self.config.robot.arm_position_gain, self.dt)
        self._finger_gain = step_fraction(FINGER_POSITION_GAIN, self.dt)
        self._hold_gain = step_fraction(BASE_HOLD_POSITION_GAIN, self.dt)
        self.state_version = 0
        """Incremented whenever the state changes other than by a time step (a teleport of the
        joints, a localization correction): caches of the robot's state key on it."""
        cid = {"physicsClientId": client}
        self._cid = cid
        self.body = p.loadURDF(str(self.spec.urdf), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, **cid)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        self.joint_limits: dict[str, tuple[float, float]] = {}
        self.joint_effort: dict[str, float] = {}
        self.joint_damping: dict[str, float] = {}
        """The URDF's joint damping, N m s/rad (PyBullet applies it explicitly every step)."""
        for j in range(p.getNumJoints(self.body, **cid)):
            info = p.getJointInfo(self.body, j, **cid)
            name, jtype = info[1].decode(), info[2]
            self.link_index[info[12].decode()] = j
            if jtype != p.JOINT_FIXED:
                self.joint_index[name] = j
                self.joint_limits[name] = (info[8], info[9])
                self.joint_effort[name] = info[10]
                self.joint_damping[name] = info[6]
        self.movable = list(self.joint_index)
        self._movable_idx = [self.joint_index[n] for n in self.movable]
        self.arms = self.spec.arms
        self.footprint_radius = self.spec.footprint_radius
        self.kinematics = {a: ArmKinematics(self.spec.urdf, a, torso=self.config.robot.torso_height,
                                            ik_tolerance=self.config.grasp.ik_tolerance,
                                            ik_max_iters=self.config.grasp.ik_max_iters,
                                            ik_damping=self.config.grasp.ik_damping, seed=7)
                           for a in self.arms}
        self.arm_joints = {a: self.kinematics[a].joint_names for a in self.arms}
        self.dynamics = RobotDynamics(self.spec.urdf)
        self._dyn_q_index = np.array([self.dynamics.index_of(n) for n in self.movable])
        lim = self.config.robot
        comp_names = [n for a in self.arms for n in self.arm_joints[a]]
        wrist = np.array([i >= 4 for a in self.arms for i in range(len(self.arm_joints[a]))])
        self._comp = {
            "names": comp_names,
            "bullet": [self.joint_index[n] for n in comp_names],
            "dyn": np.array([self.dynamics.index_of(n) for n in comp_names]),
            "mov": np.array([self.movable.index(n) for n in comp_names]),
            "effort": np.array([self.joint_effort[n] for n in comp_names]),
            "k": np.where(wrist, lim.compliance_wrist_stiffness, lim.compliance_stiffness),
            # The URDF's damping of these joints is part of the compliance's while it is on (and
            # PyBullet's own off): both are explicit torques, so the caps must bound their sum.
            "d": np.where(wrist, lim.compliance_damping / 3.0, lim.compliance_damping)
                 + np.array([self.joint_damping[n] for n in comp_names]),
        }
        self._setpoint_array = np.zeros(len(comp_names))
        self._base_idx = [self.joint_index[n] for n in ("base_x_joint", "base_y_joint", "base_yaw_joint")]
        self._laser_link = self.link_index["base_laser_link"]
        self._camera_link = self.link_index["head_camera_optical_frame"]
        self._grasp_link = {a: self.link_index[grasp_frame_name(a)] for a in self.arms}
        self._finger_names = {a: (f"gripper_{a}_left_finger_joint", f"gripper_{a}_right_finger_joint")
                              for a in self.arms}
        self._finger_links = {a: {self.joint_index[n] for n in self._finger_names[a]} for a in self.arms}
        # Zero friction on the planar joints' own links: the base floats and is driven by its joints.
        for j in range(-1, p.getNumJoints(self.body, **cid)):
            p.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0, **cid)
        for a in self.arms:
            for link in self._finger_links[a]:
                p.changeDynamics(self.body, link, lateralFriction=1.5, **cid)

        # --- initial state
        start = np.asarray(start_pose, dtype=float)
        for name, value in zip(("base_x_joint", "base_y_joint", "base_yaw_joint"), start):
            p.resetJointState(self.body, self.joint_index[name], float(value), 0.0, **cid)
        self._torso_target = self.config.robot.torso_height
        p.resetJointState(self.body, self.joint_index["torso_lift_joint"], self._torso_target, **cid)
        self._position_targets: dict[str, float] = {}
        for arm in self.arms:
            for name, value in zip(self.arm_joints[arm], self.spec.home[arm]):
                p.resetJointState(self.body, self.joint_index[name], value, **cid)
                self._position_targets[name] = value
            for name in self._finger_names[arm]:
                p.resetJointState(self.body, self.joint_index[name], 0.045, **cid)
        for name in ("head_1_joint", "head_2_joint"):
            self._position_targets[name] = 0.0
        self._apply_position_control(self.movable[3:])

        # --- base
        self._cmd_target = np.zeros(3)  # commanded (vx, vy, w) in base_link
        self._cmd = (0.0, 0.0, 0.0)  # acceleration-limited command being sent
        self._base_q = (0.0, 0.0, 0.0)  # (x, y, yaw) joint positions of the last step
        self._base_hold: tuple[float, float, float] | None = None  # pose held while stopped
        # --- compliance
        self._compliant = False
        self._payload = 0.0
        self._compliance_setpoint: dict[str, float] = {}
        self._gain_caps: tuple[np.ndarray, np.ndarray] | None = None
        self._gain_caps_time = -1.0
        self._gravity_cache: tuple[tuple, np.ndarray, np.ndarray] | None = None
        # --- grippers
        self._gripper_closed = {a: False for a in self.arms}
        self._gripper_change_time = {a: -1.0 for a in self.arms}
        self._grasp: dict[str, dict] = {}
        self._slipped = {a: False for a in self.arms}
        # per arm, while a grasp keeps fingers and object from colliding: (opening, body, pairs)
        self._uncollided: dict[str, tuple[float, int, list[tuple[int, int]]]] = {}
        self._gripper_settled = {a: True for a in self.arms}
        self._still_time = {a: 0.0 for a in self.arms}  # how long the fingers have been still, s
        for arm in self.arms:
            self._apply_gripper(arm)
        # --- motions
        self._motions: list[ArmMotion] = []
        # --- odometry: a per-run scale error on translation and rotation and a heading bias per
        # metre driven (wheel-radius mismatch)
        drift = self.config.perception
        self._odom_scale_lin = 1.0 + float(self.rng.normal(0.0, drift.odom_drift_lin))
        self._odom_scale_rot = 1.0 + float(self.rng.normal(0.0, drift.odom_drift_rot))
        self._odom_yaw_per_m = float(self.rng.normal(0.0, drift.odom_yaw_drift)) if drift.odom_yaw_drift > 0 else 0.0
        self._odom = (float(start[0]), float(start[1]), float(start[2]))  # plain floats: per step
        self._map_from_odom = np.zeros(3)
        self._velocity = (0.0, 0.0, 0.0)
        self._yaw = float(start[2])
        self.intrinsics = CameraIntrinsics.from_fov(self.config.robot.head_camera_width,
                                                    self.config.robot.head_camera_height,
                                                    self.config.robot.head_camera_vfov_deg)

    # =========================================================================================
    # stepping
    # =========================================================================================
    def step(self, dt: float | None = None) -> None:
        """Runs the robot's controllers for one physics step of ``dt`` (before stepSimulation)."""
        dt = self.dt if dt is None else dt
        self.time += dt
        self._update_odometry(dt)
        self._update_base(dt)
        self._update_motions()
        if self._compliant:
            self._apply_compliance()
        self._update_grippers(dt)

    # =========================================================================================
    # base
    # =========================================================================================
    def clip_base_command(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """``(vx, vy, omega)`` within the limits (linear speed scaled as a vector); NaN -> 0."""
        cmd = np.array([vx, vy, omega], dtype=float)
        if not np.all(np.isfinite(cmd)):
            return np.zeros(3)
        lim = self.config.robot
        speed = math.hypot(cmd[0], cmd[1])
        if speed > lim.max_lin:
            cmd[:2] *= lim.max_lin / speed
        cmd[2] = float(np.clip(cmd[2], -lim.max_rot, lim.max_rot))
        return cmd

    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """Sets the base velocity target in ``base_link``; returns it after clipping."""
        self._cmd_target = self.clip_base_command(vx, vy, omega)
        return self._cmd_target.copy()

    @property
    def base_command(self) -> np.ndarray:
        """The (acceleration-limited) command currently sent to the base, ``base_link``."""
        return np.array(self._cmd, dtype=float)

    def _update_base(self, dt: float) -> None:
        # Plain floats: this runs every physics step.
        lim = self.config.robot
        tx, ty, tw = self._cmd_target
        cx, cy, cw = self._cmd
        dx, dy, dw = tx - cx, ty - cy, tw - cw
        lin = math.hypot(dx, dy)
        max_lin = lim.max_lin_acc * dt
        if lin > max_lin:
            dx, dy = dx * max_lin / lin, dy * max_lin / lin
        max_rot = lim.max_rot_acc * dt
        dw = max(-max_rot, min(max_rot, dw))
        vx, vy, w = cx + dx, cy + dy, cw + dw
        if vx == 0.0 and vy == 0.0 and w == 0.0:
            self._hold_base(lim)
            return
        self._base_hold = None
        self._cmd = (vx, vy, w)
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        p.setJointMotorControlArray(
            self.body, self._base_idx, p.VELOCITY_CONTROL,
            targetVelocities=[c * vx - s * vy, s * vx + c * vy, w],
            forces=[lim.base_max_force, lim.base_max_force, lim.base_max_torque], **self._cid)

    def _hold_base(self, lim) -> None:
        """Holds a stopped base where it stands: a velocity loop at zero yields a steady creep
        under a steady load (a chair held against the floor's friction); a position loop does
        not. Pushed beyond ``base_hold_slip`` the hold moves to where the push left the base."""
        q = self._base_q
        hold = self._base_hold
        if hold is not None:
            if (math.hypot(q[0] - hold[0], q[1] - hold[1]) <= lim.base_hold_slip
                    and abs(math.remainder(q[2] - hold[2], 2.0 * math.pi)) <= lim.base_hold_slip_yaw):
                return  # the motors already hold it
        self._cmd = (0.0, 0.0, 0.0)
        self._base_hold = q
        p.setJointMotorControlArray(
            self.body, self._base_idx, p.POSITION_CONTROL, targetPositions=list(q),
            targetVelocities=[0.0, 0.0, 0.0], positionGains=[self._hold_gain] * 3,
            velocityGains=[1.0] * 3,
            forces=[lim.base_max_force, lim.base_max_force, lim.base_max_torque], **self._cid)

    def ground_truth_pose(self) -> np.ndarray:
        """True ``(x, y, theta)`` of ``base_link`` in the world (simulator only)."""
        states = p.getJointStates(self.body, self._base_idx, **self._cid)
        return np.array([states[0][0], states[1][0], wrap_angle(states[2][0])])

    def measured_velocity(self) -> np.ndarray:
        """Measured ``(vx, vy, omega)`` in ``base_link`` (from the planar joints)."""
        return np.array(self._velocity, dtype=float)

    def _update_odometry(self, dt: float) -> None:
        (qx, vxw, *_), (qy, vyw, *_), (yaw, w, *_) = p.getJointStates(self.body, self._base_idx, **self._cid)
        self._yaw = yaw
        self._base_q = (qx, qy, yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy = c * vxw + s * vyw, -s * vxw + c * vyw
        self._velocity = (vx, vy, w)
        sx, sy = vx * self._odom_scale_lin * dt, vy * self._odom_scale_lin * dt
        dth = w * self._odom_scale_rot * dt + self._odom_yaw_per_m * sx
        # Midpoint integration of the body-frame increment.
        ox, oy, oth = self._odom
        mid = oth + 0.5 * dth
        c, s = math.cos(mid), math.sin(mid)
        self._odom = (ox + c * sx - s * sy, oy + s * sx + c * sy,
                      math.remainder(oth + dth, 2.0 * math.pi))

    @property
    def odometry_errors(self) -> tuple[float, float, float]:
        """This run's odometry errors: ``(translation scale error, rotation scale error,
        heading bias per metre driven forward in rad/m)`` (simulator only)."""
        return self._odom_scale_lin - 1.0, self._odom_scale_rot - 1.0, self._odom_yaw_per_m

    def set_odometry_errors(self, lin: float, rot: float, yaw_per_m: float) -> None:
        """Replaces the sampled odometry errors (see :attr:`odometry_errors`), e.g. to drive a
        benchmark at a fixed drift level."""
        self._odom_scale_lin = 1.0 + float(lin)
        self._odom_scale_rot = 1.0 + float(rot)
        self._odom_yaw_per_m = float(yaw_per_m)

    def odometry_pose(self) -> np.ndarray:
        """Pose by odometry alone (in the odom frame, which starts equal to ``map``)."""
        return np.array(self._odom, dtype=float)

    def estimated_pose(self) -> np.ndarray:
        """The pose the robot believes, in ``map``: correction composed with odometry."""
        return se2_compose(self._map_from_odom, np.array(self._odom, dtype=float))

    def correct_localization(self, pose: Sequence[float]) -> None:
        """Sets the map->odom correction so that the believed pose becomes ``pose``."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            return
        self._map_from_odom = se2_compose(pose, se2_inverse(np.array(self._odom, dtype=float)))
        self.state_version += 1

    def base_pose_matrix(self) -> np.ndarray:
        """``(4, 4)`` true pose of ``base_link`` in the world."""
        return _planar_matrix(self.ground_truth_pose())

    # =========================================================================================
    # joints and arms
    # =========================================================================================
    def joint_positions(self) -> dict[str, float]:
        """Positions of all movable joints (base joints included), by name."""
        states = p.getJointStates(self.body, self._movable_idx, **self._cid)
        return {n: s[0] for n, s in zip(self.movable, states)}

    def joint_velocities(self) -> dict[str, float]:
        states = p.getJointStates(self.body, self._movable_idx, **self._cid)
        return {n: s[1] for n, s in zip(self.movable, states)}

    def arm_positions(self, arm: str) -> np.ndarray:
        idx = [self.joint_index[n] for n in self.arm_joints[arm]]
        return np.array([s[0] for s in p.getJointStates(self.body, idx, **self._cid)])

    def torso_position(self) -> float:
        return p.getJointState(self.body, self.joint_index["torso_lift_joint"], **self._cid)[0]

    def ee_pose(self, arm: str) -> np.ndarray:
        """``(4, 4)`` grasp frame of ``arm`` in ``base_link`` (from the joint encoders)."""
        return self.link_pose_in_base(self._grasp_link[arm])

    def ee_poses(self) -> dict[str, np.ndarray]:
        """:meth:`ee_pose` of every arm, by arm (one forward-kinematics call for all)."""
        poses = self.link_poses_in_base([self._grasp_link[a] for a in self.arms])
        return dict(zip(self.arms, poses))

    def link_pose_in_base(self, link: int) -> np.ndarray:
        """``(4, 4)`` pose of link ``link`` in ``base_link``."""
        return self.link_poses_in_base([link])[0]

    def link_poses_in_base(self, links: Sequence[int]) -> list[np.ndarray]:
        """``(4, 4)`` poses of several links in ``base_link`` (one PyBullet call for all)."""
        links = [int(j) for j in links]
        if not links:
            return []
        states = p.getLinkStates(self.body, links, computeForwardKinematics=True, **self._cid)
        base_inv = _planar_inverse(self.ground_truth_pose())
        return [base_inv @ pose_matrix(st[4], st[5]) for st in states]

    def reset_joints(self, positions: Mapping[str, float]) -> None:
        """Teleports joints (scenario setup and tests) and holds them there."""
        for n, v in positions.items():
            p.resetJointState(self.body, self.joint_index[n], float(v), 0.0, **self._cid)
        self.state_version += 1
        names = [n for n in positions if n not in ("base_x_joint", "base_y_joint", "base_yaw_joint")]
        self.set_joint_targets(names, [positions[n] for n in names])
        if "base_yaw_joint" in positions:
            self._yaw = float(positions["base_yaw_joint"])
        if any(n in positions for n in ("base_x_joint", "base_y_joint", "base_yaw_joint")):
            self._base_hold = None  # a stopped base holds the teleported pose, not the old one

    def set_joint_targets(self, names: Sequence[str], positions: Sequence[float],
                          velocities: Sequence[float] | None = None) -> None:
        """Position targets for joints (in compliance mode: moves the compliance setpoint)."""
        for i, n in enumerate(names):
            self._position_targets[n] = float(positions[i])
            if self._compliant and n in self._compliance_setpoint:
                self._compliance_setpoint[n] = float(positions[i])
                self._setpoint_array[self._comp["names"].index(n)] = float(positions[i])
        if not self._compliant:
            self._apply_position_control(names, velocities)
        else:
            other = [n for n in names if n not in self._compliance_setpoint]
            if other:
                self._apply_position_control(other)

    def _apply_position_control(self, names: Sequence[str], velocities: Sequence[float] | None = None) -> None:
        lim = self.config.robot
        idx = [self.joint_index[n] for n in names]
        targets = [self._position_targets.get(n, self._torso_target if n == "torso_lift_joint" else 0.0)
                   for n in names]
        kw = dict(targetPositions=targets, forces=[self.joint_effort[n] for n in names],
                  positionGains=[self._arm_gain] * len(names),
                  velocityGains=[lim.arm_velocity_gain] * len(names))
        if velocities is not None:
            kw["targetVelocities"] = list(velocities)
        p.setJointMotorControlArray(self.body, idx, p.POSITION_CONTROL, **kw, **self._cid)

    def start_motion(self, motion: ArmMotion) -> ArmMotion:
        """Runs ``motion``; motions already running on any of its joints are cancelled."""
        joints = set(motion.joint_names)
        for m in self._motions:
            if m.state == "running" and joints & set(m.joint_names):
                m.state = "cancelled"
        self._motions = [m for m in self._motions if m.state == "running"] + [motion]
        return motion

    def cancel_motion(self, motion: ArmMotion) -> None:
        if motion.state == "running":
            motion.state = "cancelled"
            # Hold where the arm is now.
            now = self.joint_positions()
            self.set_joint_targets(motion.joint_names, [now[n] for n in motion.joint_names])

    def _update_motions(self) -> None:
        if not self._motions:
            return
        for m in self._motions:
            if m.state != "running":
                continue
            t = self.time - m.start_time
            q, qd = m.trajectory.sample(t)
            if t <= m.trajectory.duration:
                self.set_joint_targets(m.joint_names, q, qd)
                m.progress = min(1.0, t / max(m.trajectory.duration, 1e-9))
                continue
            self.set_joint_targets(m.joint_names, q, np.zeros(len(q)))
            now = self.joint_positions()
            err = max((abs(now[n] - v) for n, v in zip(m.joint_names, q)), default=0.0)
            m.progress = 1.0
            if err < m.tolerance or self._compliant:
                m.state = "succeeded"
            elif t > m.trajectory.duration + m.settle_time:
                m.state = "failed"
                m.message = f"joints did not converge (error {err:.3f} rad)"
        self._motions = [m for m in self._motions if m.state == "running"]

    # ---- compliance -------------------------------------------------------------------------
    @property
    def compliant(self) -> bool:
        return self._compliant

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        """Arms to torque mode (gravity compensation + low stiffness) or back to position mode.

        Either way the arms hold the configuration they are in at the moment of the switch.
        """
        payload = float(payload_kg) if np.isfinite(payload_kg) and payload_kg > 0 else 0.0
        arm_names = [n for a in self.arms for n in self.arm_joints[a]]
        now = self.joint_positions()
        if enabled:
            self._payload = payload
            if not self._compliant:
                self._compliance_setpoint = {n: now[n] for n in arm_names}
                self._setpoint_array = np.array([now[n] for n in self._comp["names"]])
                self._gain_caps = None
                idx = [self.joint_index[n] for n in arm_names]
                p.setJointMotorControlArray(self.body, idx, p.VELOCITY_CONTROL, forces=[0.0] * len(idx),
                                            **self._cid)
                self._set_urdf_damping(arm_names, on=False)
                self._compliant = True
        elif self._compliant:
            self._compliant = False
            self._payload = 0.0
            self._set_urdf_damping(arm_names, on=True)
            for n in arm_names:
                self._position_targets[n] = now[n]
            self._apply_position_control(arm_names)

    def _set_urdf_damping(self, names: Sequence[str], on: bool) -> None:
        """PyBullet's own (explicit) joint damping of ``names``: the URDF's, or off while the
        compliance applies it within its capped damping. Applied on top of capped compliance
        damping it made the light coupled mode of the shoulder's first and third joints diverge
        at 120 Hz (``d dt / m`` past the explicit limit of 2)."""
        for n in names:
            p.changeDynamics(self.body, self.joint_index[n],
                             jointDamping=self.joint_damping[n] if on else 0.0, **self._cid)

    def _explicit_gain_caps(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Largest stiffness and damping per joint that explicit torques keep stable at this dt.

        The torques are applied explicitly once per step, so a joint of effective inertia m
        (``1 / (M^-1)_jj``: the other joints free) needs ``d h / m`` and ``k h^2 / m`` well below 1;
        light wrist joints would otherwise oscillate. ``h`` is the step but at least
        ``COMPLIANCE_CAP_MIN_STEP`` (see there): the caps are physical gains, alike at 240 and 120 Hz.
        """
        import pinocchio as pin  # pure dependency of the kinematics module already

        m = pin.crba(self.dynamics.model, self.dynamics.data, q)
        m = np.triu(m) + np.triu(m, 1).T
        eff = 1.0 / np.maximum(np.diag(np.linalg.inv(m)), 1e-12)
        h = max(COMPLIANCE_CAP_MIN_STEP, 0.5 * self.dt)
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
        tau_g = self.dynamics.gravity_vector(q, key[0], holding)
        self._gravity_cache = (key, pos[3:].copy(), tau_g)
        return tau_g

    def compliance_setpoint(self) -> dict[str, float]:
        return dict(self._compliance_setpoint)

    def _apply_compliance(self) -> None:
        # Vectorised: this runs every physics step while compliant.
        states = p.getJointStates(self.body, self._movable_idx, **self._cid)
        pos = np.fromiter((st[0] for st in states), float, len(states))
        vel = np.fromiter((st[1] for st in states), float, len(states))
        q = np.zeros(self.dynamics.model.nq)
        q[self._dyn_q_index] = pos
        holding = [a for a in self.arms if a in self._grasp]
        tau_g = self._gravity_torques(q, pos, holding)
        c = self._comp
        if self._gain_caps is None or self.time - self._gain_caps_time > 0.1:
            k_cap, d_cap = self._explicit_gain_caps(q)
            k, d = np.minimum(c["k"], k_cap[c["dyn"]]), np.minimum(c["d"], d_cap[c["dyn"]])
            self._gain_caps = (k, d)
            self._gain_caps_time = self.time
        k, d = self._gain_caps
        tau = tau_g[c["dyn"]] + k * (self._setpoint_array - pos[c["mov"]]) - d * vel[c["mov"]]
        tau = np.clip(tau, -c["effort"], c["effort"])
        p.setJointMotorControlArray(self.body, c["bullet"], p.TORQUE_CONTROL, forces=tau.tolist(), **self._cid)

    # ---- grippers ---------------------------------------------------------------------------
    def set_gripper(self, arm: str, closed: bool) -> None:
        """Closes or opens the gripper of ``arm``; opening releases a held object."""
        if arm not in self.arms:
            raise ValueError(f"no arm {arm!r}")
        if not closed:
            self._release(arm)
            self._slipped[arm] = False
        if closed and not self._gripper_closed[arm]:
            self._slipped[arm] = False
        self._gripper_closed[arm] = bool(closed)
        self._gripper_change_time[arm] = self.time
        self._gripper_settled[arm] = False
        self._still_time[arm] = 0.0
        self._apply_gripper(arm)

    def _apply_gripper(self, arm: str) -> None:
        if self._gripper_closed[arm] and arm in self._grasp:
            return  # holding: the fingers stay where they closed on the object (see _attach)
        lim = self.config.robot
        target = 0.0 if self._gripper_closed[arm] else 0.045
        for n in self._finger_names[arm]:
            p.setJointMotorControl2(self.body, self.joint_index[n], p.POSITION_CONTROL, targetPosition=target,
                                    force=lim.gripper_force, maxVelocity=lim.gripper_speed,
                                    positionGain=self._finger_gain, **self._cid)

    def gripper_opening(self, arm: str) -> float:
        """Distance between the fingers' inner faces, m."""
        idx = [self.joint_index[n] for n in self._finger_names[arm]]
        return float(sum(s[0] for s in p.getJointStates(self.body, idx, **self._cid)))

    def gripper_commanded_closed(self, arm: str) -> bool:
        """The last command to the gripper of ``arm`` was to close."""
        return self._gripper_closed[arm]

    def gripper_settled(self, arm: str) -> bool:
        """The fingers have stopped after the last open/close command."""
        return self._gripper_settled[arm]

    def grasp_detected(self, arm: str) -> bool:
        """True while the gripper of ``arm`` holds an object."""
        return arm in self._grasp

    def grasped_body(self, arm: str) -> int | None:
        g = self._grasp.get(arm)
        return None if g is None else g["body"]

    def grasp_slipped(self, arm: str) -> bool:
        """True when the last grasp of ``arm`` was lost by slipping (until the next command)."""
        return self._slipped[arm]

    def _finger_contact_bodies(self, arm: str) -> list[set[tuple[int, int]]]:
        """Per finger, the ``(body, link)`` pairs it touches (the robot itself excluded)."""
        out = []
        for link in sorted(self._finger_links[arm]):
            contacts = p.getContactPoints(bodyA=self.body, linkIndexA=link, **self._cid)
            out.append({(c[2], c[4]) for c in contacts if c[2] != self.body})
        return out

    def _com_pose(self, body: int, link: int) -> tuple[tuple, tuple]:
        """World pose of the inertial frame of ``(body, link)`` (constraint frames are relative to it)."""
        if link < 0:
            return p.getBasePositionAndOrientation(body, **self._cid)
        st = p.getLinkState(body, link, computeForwardKinematics=True, **self._cid)
        return st[0], st[1]

    def _update_grippers(self, dt: float) -> None:
        lim = self.config.robot
        # Durations compared with half a step of slack: the sum of n steps is n * dt in floats.
        slack = 0.5 * dt
        for arm in self.arms:
            if not self._gripper_settled[arm]:
                idx = [self.joint_index[n] for n in self._finger_names[arm]]
                vel = max(abs(s[1]) for s in p.getJointStates(self.body, idx, **self._cid))
                self._still_time[arm] = self._still_time[arm] + dt if vel < GRIPPER_STILL_SPEED else 0.0
                if (self._still_time[arm] >= GRIPPER_SETTLE_TIME - slack
                        and self.time - self._gripper_change_time[arm] > 0.05):
                    self._gripper_settled[arm] = True
            if self._gripper_closed[arm] and arm not in self._grasp and not self._slipped[arm]:
                if self.gripper_opening(arm) > 2 * lim.grasp_min_opening:
                    left, right = self._finger_contact_bodies(arm)
                    common = {b for b, _ in left} & {b for b, _ in right}
                    if common and self._still_time[arm] >= GRASP_STILL_TIME - slack:
                        body = min(common)
                        # The link the fingers touch (a chair's backrest is a link of its own).
                        links = sorted(l for b, l in left | right if b == body)
                        self._attach(arm, body, links[0], touched=links)
            elif arm in self._grasp:
                self._check_slip(arm)
            if arm in self._uncollided and not self._gripper_closed[arm] and (
                    self.gripper_opening(arm) > self._uncollided[arm][0] + FINGER_CLEARANCE
                    or self.time - self._gripper_change_time[arm] > 1.0):
                self._restore_finger_collisions(arm)

    def _grasp_frame_world(self, arm: str) -> tuple[tuple, tuple]:
        st = p.getLinkState(self.body, self._grasp_link[arm], computeForwardKinematics=True, **self._cid)
        return st[0], st[1]

    def _attach(self, arm: str, body: int, link: int = -1, touched: Sequence[int] = ()) -> None:
        """Joins the grasped link to the gripper with a fixed constraint (the grasp). The fingers
        stop where they closed on it and stop colliding with it: the constraint is the grasp,
        and fingers pressing on the same link fought it (jitter that opened a finger, lifted and
        tipped a held chair, and jammed the fingers on opening)."""
        idx = [self.joint_index[n] for n in self._finger_names[arm]]
        held = [st[0] for st in p.getJointStates(self.body, idx, **self._cid)]
        lim = self.config.robot
        for j, q in zip(idx, held):
            p.setJointMotorControl2(self.body, j, p.POSITION_CONTROL, targetPosition=q,
                                    force=lim.gripper_force, maxVelocity=lim.gripper_speed,
                                    positionGain=self._finger_gain, **self._cid)
        pairs = [(f, l) for f in sorted(self._finger_links[arm]) for l in sorted(set(touched) | {link})]
        for f, l in pairs:
            p.setCollisionFilterPair(self.body, body, f, l, 0, **self._cid)
        self._uncollided[arm] = (float(sum(held)), body, pairs)
        gpos, gorn = self._grasp_frame_world(arm)
        opos, oorn = self._com_pose(body, link)
        inv_pos, inv_orn = p.invertTransform(opos, oorn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, gpos, gorn)
        cid = p.createConstraint(self.body, self._grasp_link[arm], body, link, p.JOINT_FIXED, [0, 0, 0],
                                 [0, 0, 0], rel_pos, [0, 0, 0, 1], rel_orn, **self._cid)
        p.changeConstraint(cid, maxForce=self.config.robot.grasp_max_force, **self._cid)
        self._grasp[arm] = {"body": body, "link": link, "constraint": cid, "rel_pos": np.array(rel_pos),
                            "rel_orn": rel_orn}

    def _release(self, arm: str) -> None:
        g = self._grasp.pop(arm, None)
        if g is not None:
            p.removeConstraint(g["constraint"], **self._cid)

    def _restore_finger_collisions(self, arm: str) -> None:
        """Fingers collide with a released object again once they opened clear of it."""
        _, body, pairs = self._uncollided.pop(arm)
        try:
            for f, l in pairs:
                p.setCollisionFilterPair(self.body, body, f, l, 1, **self._cid)
        except p.error:  # the object was removed from the world
            pass

    def _check_slip(self, arm: str) -> None:
        g = self._grasp[arm]
        gpos, gorn = self._grasp_frame_world(arm)
        try:
            opos, oorn = self._com_pose(g["body"], g["link"])
        except p.error:  # the object was removed from the world
            self._grasp.pop(arm, None)
            return
        inv_pos, inv_orn = p.invertTransform(opos, oorn)
        rel_pos, _ = p.multiplyTransforms(inv_pos, inv_orn, gpos, gorn)
        r0 = g["rel_pos"]
        slip = math.dist(rel_pos, (float(r0[0]), float(r0[1]), float(r0[2])))
        if slip > self.config.robot.grasp_slip_distance:
            self._release(arm)
            self._slipped[arm] = True

    # ---- head -------------------------------------------------------------------------------
    def set_head(self, pan: float, tilt: float) -> tuple[float, float]:
        """Head joint targets, clipped to the joint limits; returns them."""
        out = []
        for name, value in (("head_1_joint", pan), ("head_2_joint", tilt)):
            lo, hi = self.joint_limits[name]
            v = float(np.clip(value, lo, hi)) if np.isfinite(value) else 0.0
            self._position_targets[name] = v
            out.append(v)
        self._apply_position_control(["head_1_joint", "head_2_joint"])
        return out[0], out[1]

    def look_at_base(self, point: Sequence[float]) -> tuple[float, float]:
        """Pan/tilt targets so the camera's optical axis passes through ``point`` in ``base_link``."""
        target = np.asarray(point, dtype=float)
        pan_origin = self.link_pose_in_base(self.link_index["head_1_link"])[:3, 3]
        tilt_frame = self.link_pose_in_base(self.link_index["head_2_link"])
        camera = self.link_pose_in_base(self._camera_link)
        offset = np.linalg.inv(tilt_frame) @ camera  # camera in the tilt frame: constant
        dx, dy = target[0] - pan_origin[0], target[1] - pan_origin[1]
        pan = math.atan2(dy, dx)
        tilt_origin = tilt_frame[:3, 3]
        d = math.hypot(target[0] - tilt_origin[0], target[1] - tilt_origin[1])
        h = tilt_origin[2] - target[2]  # positive when the target is below
        cz = offset[2, 3]
        r = math.hypot(d, h)
        # Tilt t (positive looks down) puts the camera, cz above the tilt axis, on a ray through the
        # target when d sin t - h cos t = cz, i.e. t = atan2(h, d) + asin(cz / r).
        tilt = math.atan2(h, d) + math.asin(float(np.clip(cz / r, -1.0, 1.0))) if r > 1e-6 else 0.0
        return self.set_head(pan, tilt)

    def head_error(self) -> float:
        """Largest distance of the head joints from their targets, rad."""
        now = self.joint_positions()
        return max(abs(now[n] - self._position_targets[n]) for n in ("head_1_joint", "head_2_joint"))

    def camera_pose_base(self) -> np.ndarray:
        """``(4, 4)`` head camera optical frame in ``base_link``."""
        return self.link_pose_in_base(self._camera_link)

    def camera_pose_world(self) -> np.ndarray:
        st = p.getLinkState(self.body, self._camera_link, computeForwardKinematics=True, **self._cid)
        return pose_matrix(st[4], st[5])

    def render_head_camera(self, stamp: float | None = None) -> RGBDFrame:
        """Renders the head RGB-D image now (TinyRenderer: about 0.1 s of wall time at 640 x 480).

        The frame's ``camera_pose`` is the optical frame in ``base_link``; segmentation ids and
        labels come from the world's label function (none without one).
        """
        lim = self.config.robot
        return render_rgbd(self.client, self.camera_pose_world(), self.intrinsics, lim.head_camera_near,
                           lim.head_camera_far, self.label_fn, label_id=self.label_id, frame_id="base_link",
                           stamp=self.time if stamp is None else stamp, camera="head",
                           camera_pose_out=self.camera_pose_base())

    # ---- laser ------------------------------------------------------------------------------
    def laser_origin_base(self) -> np.ndarray:
        return self.link_pose_in_base(self._laser_link)[:3, 3]

    def laser_scan(self, stamp: float | None = None) -> LaserScan:
        """A planar scan (``config.nav`` range, field of view and beams) in ``base_link``."""
        nav = self.config.nav
        n = max(int(nav.laser_beams), 2)
        angle_min = -nav.laser_fov / 2.0
        inc = nav.laser_fov / (n - 1)
        angles = angle_min + inc * np.arange(n)
        origin = self.laser_origin_base()
        dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        # Start every ray where it leaves the base cylinder, so the robot does not see itself.
        radius = self.footprint_radius + 0.01
        o = origin[:2]
        od = dirs @ o
        t_exit = -od + np.sqrt(np.maximum(od ** 2 - (o @ o - radius ** 2), 0.0))
        t_exit = np.maximum(t_exit, 0.0)
        base = self.base_pose_matrix()
        def to_world(pts2d):
            pts = np.column_stack([pts2d, np.full(len(pts2d), origin[2]), np.ones(len(pts2d))])
            return (base @ pts.T).T[:, :3]
        starts = to_world(o + dirs * t_exit[:, None])
        ends = to_world(o + dirs * nav.laser_range)
        hits = p.rayTestBatch(starts.tolist(), ends.tolist(), **self._cid)
        ranges = np.full(n, np.inf)
        span = nav.laser_range - t_exit
        for i, h in enumerate(hits):
            if h[0] < 0:
                continue
            if h[0] == self.body:  # an arm hanging into the laser plane: see past it
                again = p.rayTest(np.asarray(h[3]) + (ends[i] - starts[i]) / nav.laser_range * 0.02,
                                  ends[i].tolist(), **self._cid)[0]
                if again[0] < 0 or again[0] == self.body:
                    continue
                ranges[i] = float(np.linalg.norm(np.asarray(again[3]) - to_world(o[None])[0]))
                continue
            ranges[i] = t_exit[i] + h[2] * span[i]
        return LaserScan(ranges=ranges, angle_min=angle_min, angle_increment=inc, range_min=0.05,
                         range_max=nav.laser_range, stamp=self.time if stamp is None else stamp,
                         origin=(float(origin[0]), float(origin[1]), float(origin[2])))

    def ignore_collisions_with(self, body: int) -> None:
        """No contacts between any link of the robot and ``body`` (the floor: the base floats above
        it and is driven by its joints, so those contact pairs only cost time)."""
        for link in range(-1, p.getNumJoints(self.body, **self._cid)):
            p.setCollisionFilterPair(self.body, body, link, -1, 0, **self._cid)

    def remove(self) -> None:
        for arm in list(self._grasp):
            self._release(arm)
        p.removeBody(self.body, **self._cid)
