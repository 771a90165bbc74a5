"""The simulated robot in PyBullet: one body, composed of the drivers a real robot would have.

:class:`SimRobot` owns one robot body in a PyBullet client. It knows nothing of behaviors or of
the robot interface (that is :mod:`anticipate.sim.backend`); it offers the actuators and sensors
a real robot's drivers would, and :meth:`SimRobot.step` must run once before every physics step
(``SimWorld.add_step_hook(robot.step)``). Its parts, one module each:

* :mod:`~anticipate.sim.robot_body`: the URDF's joint and link tables, encoders, link poses;
* :mod:`~anticipate.sim.robot_base`: base velocity control and the hold of a stopped base;
* :mod:`~anticipate.sim.odometry`: odometry with drift and the map->odom correction;
* :mod:`~anticipate.sim.robot_arms`: position control of torso, arms and head; arm motions;
* :mod:`~anticipate.sim.compliance`: gravity compensation with low, capped stiffness;
* :mod:`~anticipate.sim.grippers`: fingers, settling, grasp constraints, slip;
* :mod:`~anticipate.sim.robot_head`: pan/tilt, look-at and the head RGB-D camera;
* :mod:`~anticipate.sim.laser`: the planar laser scanner.

Each physics step runs, in this order: the base's encoders and the odometry, the base's
controller, the arm motions, the compliance torques (while compliant), the grippers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.control.kinematics import ArmKinematics, RobotDynamics, grasp_frame_name
from anticipate.robot.interface import LaserScan, RGBDFrame
from anticipate.robot.model import ROBOT_MODELS
from anticipate.sim.compliance import Compliance
from anticipate.sim.grippers import Grippers
from anticipate.sim.laser import Laser
from anticipate.sim.odometry import Odometry
from anticipate.sim.physics_rate import physics_dt
from anticipate.sim.robot_arms import ArmMotion, JointControl
from anticipate.sim.robot_base import BaseDrive
from anticipate.sim.robot_body import BASE_JOINTS, BulletBody
from anticipate.sim.robot_head import Head

__all__ = ["SimRobot"]


class SimRobot:
    """One robot body in a PyBullet client (see the module docstring).

    Args:
        client: PyBullet physics client id.
        model: A name of :data:`anticipate.robot.model.ROBOT_MODELS` (``tiago`` or ``hsr``).
        start_pose: ``(x, y, theta)`` of ``base_link`` in the world (= ``map``).
        config: The typed config (defaults when None).
        rng: Random generator for the odometry errors (seeded: deterministic).
        label_fn: ``(body, link) -> (class, object id) | None`` for camera segmentation (the world's
            ``label_link``); None gives an all-zero mask.
        label_id: Stable compact id of a label (the world's ``label_id``).
        dt: Physics time step, s (None: ``1 / config.robot.physics_rate``).

    Raises:
        ValueError: ``model`` is not a known robot model.
    """

    def __init__(self, client: int, model: str = "tiago", start_pose: Sequence[float] = (0.0, 0.0, 0.0),
                 config: Config | None = None, rng: np.random.Generator | None = None,
                 label_fn: Callable[[int, int], tuple[str, str] | None] | None = None,
                 label_id: Callable[[tuple[str, str]], int] | None = None, dt: float | None = None) -> None:
        if model not in ROBOT_MODELS:
            raise ValueError(f"unknown robot model {model!r} (known: {', '.join(ROBOT_MODELS)})")
        self.client = client
        self.model = model
        self.robot_model = ROBOT_MODELS[model]
        self.config = config or Config()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.label_fn = label_fn
        self.label_id = label_id
        self.dt = physics_dt(self.config) if dt is None else float(dt)
        self.time = 0.0
        self.state_version = 0
        """Incremented whenever the state changes other than by a time step (a teleport of the
        joints, a localization correction): caches of the robot's state key on it."""
        urdf = self.robot_model.urdf
        self.arms = self.robot_model.arms
        self.footprint_radius = self.robot_model.footprint_radius
        # The start-up below issues its PyBullet calls in a fixed order (the simulation depends
        # on it): load, link damping, finger friction, joint resets, motor commands.
        self.bullet_body = body = BulletBody(client, urdf)
        self.body = body.body
        self.joint_index = body.joint_index
        self.link_index = body.link_index
        self.joint_limits = body.joint_limits
        self.joint_effort = body.joint_effort
        self.joint_damping = body.joint_damping
        self.movable = body.movable
        grasp = self.config.grasp
        self.kinematics = {a: ArmKinematics(urdf, a, torso=self.config.robot.torso_height,
                                            ik_tolerance=grasp.ik_tolerance, ik_max_iters=grasp.ik_max_iters,
                                            ik_damping=grasp.ik_damping, seed=7)
                           for a in self.arms}
        self.arm_joints = {a: self.kinematics[a].joint_names for a in self.arms}
        self.dynamics = RobotDynamics(urdf)
        self.compliance = Compliance(body, self.dynamics, self.arm_joints, self.config, self.dt)
        self._grasp_link = {a: body.link_index[grasp_frame_name(a)] for a in self.arms}
        self.grippers = Grippers(body, self.arms, self._grasp_link, self.config, self.dt)
        body.float_links()
        self.grippers.set_finger_friction()
        start = np.asarray(start_pose, dtype=float)
        body.reset_joints(zip(BASE_JOINTS, start, strict=False))
        self.joints = JointControl(body, self.config, self.dt, self.compliance)
        self.joints.reset_torso()
        for arm in self.arms:
            self.joints.reset_home(self.arm_joints[arm], self.robot_model.home[arm])
            self.grippers.reset_open(arm)
        self.joints.apply_position_control(self.movable[3:])
        for arm in self.arms:
            self.grippers.apply(arm)
        self.base = BaseDrive(body, self.config, self.dt, float(start[2]))
        self.odometry = Odometry(self.config, self.rng, start)
        self.head = Head(body, self.joints, self.config, label_fn, label_id)
        self.intrinsics = self.head.intrinsics
        self.laser = Laser(body, self.footprint_radius, self.config)

    # ---- stepping ---------------------------------------------------------------------------
    def step(self, dt: float | None = None) -> None:
        """Runs the robot's controllers for one physics step of ``dt`` (before stepSimulation)."""
        dt = self.dt if dt is None else dt
        self.time += dt
        self.odometry.integrate(self.base.measure(), dt)
        self.base.update(dt)
        self.joints.update_motions(self.time)
        if self.compliance.enabled:
            self.compliance.apply(self.time, [a for a in self.arms if self.grippers.grasp_detected(a)])
        self.grippers.update(dt, self.time)

    # ---- base and odometry ------------------------------------------------------------------
    def clip_base_command(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """``(vx, vy, omega)`` within the limits (:meth:`BaseDrive.clip`)."""
        return self.base.clip(vx, vy, omega)

    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """Sets the base velocity target in ``base_link``; returns it after clipping."""
        return self.base.set_velocity(vx, vy, omega)

    @property
    def base_command(self) -> np.ndarray:
        """The (acceleration-limited) command currently sent to the base, ``base_link``."""
        return self.base.command

    def ground_truth_pose(self) -> np.ndarray:
        """True ``(x, y, theta)`` of ``base_link`` in the world (simulator only)."""
        return self.bullet_body.ground_truth_pose()

    def base_pose_matrix(self) -> np.ndarray:
        """``(4, 4)`` true pose of ``base_link`` in the world."""
        return self.bullet_body.base_pose_matrix()

    def measured_velocity(self) -> np.ndarray:
        """Measured ``(vx, vy, omega)`` in ``base_link`` (from the planar joints)."""
        return self.base.measured_velocity()

    @property
    def odometry_errors(self) -> tuple[float, float, float]:
        """This run's odometry errors (:attr:`Odometry.errors`; simulator only)."""
        return self.odometry.errors

    def set_odometry_errors(self, lin: float, rot: float, yaw_per_m: float) -> None:
        """Replaces the sampled odometry errors, e.g. to drive a benchmark at a fixed drift level."""
        self.odometry.set_errors(lin, rot, yaw_per_m)

    def odometry_pose(self) -> np.ndarray:
        """Pose by odometry alone (in the odom frame, which starts equal to ``map``)."""
        return self.odometry.pose()

    def estimated_pose(self) -> np.ndarray:
        """The pose the robot believes, in ``map``: correction composed with odometry."""
        return self.odometry.estimated_pose()

    def correct_localization(self, pose: ArrayLike) -> None:
        """Sets the map->odom correction so that the believed pose becomes ``pose`` (ignored
        unless three finite numbers)."""
        if self.odometry.correct(pose):
            self.state_version += 1

    # ---- joints and arms --------------------------------------------------------------------
    def joint_positions(self) -> dict[str, float]:
        """Positions of all movable joints (base joints included), by name."""
        return self.bullet_body.joint_positions()

    def joint_velocities(self) -> dict[str, float]:
        """Velocities of all movable joints (base joints included), by name."""
        return self.bullet_body.joint_velocities()

    def arm_positions(self, arm: str) -> np.ndarray:
        """Joint positions of ``arm``, shoulder to wrist."""
        return np.array(self.bullet_body.positions_of(self.arm_joints[arm]))

    def torso_position(self) -> float:
        """Height of the torso lift joint, m."""
        return self.bullet_body.joint_position("torso_lift_joint")

    def ee_pose(self, arm: str) -> np.ndarray:
        """``(4, 4)`` grasp frame of ``arm`` in ``base_link`` (from the joint encoders)."""
        return self.link_pose_in_base(self._grasp_link[arm])

    def ee_poses(self) -> dict[str, np.ndarray]:
        """:meth:`ee_pose` of every arm, by arm (one forward-kinematics call for all)."""
        poses = self.link_poses_in_base([self._grasp_link[a] for a in self.arms])
        return dict(zip(self.arms, poses, strict=False))

    def link_pose_in_base(self, link: int) -> np.ndarray:
        """``(4, 4)`` pose of link ``link`` in ``base_link``."""
        return self.bullet_body.link_poses_in_base([link])[0]

    def link_poses_in_base(self, links: Sequence[int]) -> list[np.ndarray]:
        """``(4, 4)`` poses of several links in ``base_link`` (one PyBullet call for all)."""
        return self.bullet_body.link_poses_in_base(links)

    def reset_joints(self, positions: Mapping[str, float]) -> None:
        """Teleports joints (scenario setup and tests) and holds them there."""
        self.bullet_body.reset_joints(positions.items())
        self.state_version += 1
        names = [n for n in positions if n not in BASE_JOINTS]
        self.set_joint_targets(names, [positions[n] for n in names])
        if any(n in positions for n in BASE_JOINTS):
            self.base.teleported(positions.get("base_yaw_joint"))

    def set_joint_targets(self, names: Sequence[str], positions: Sequence[float] | np.ndarray,
                          velocities: Sequence[float] | np.ndarray | None = None) -> None:
        """Position targets for joints (in compliance mode: moves the compliance setpoint)."""
        self.joints.set_joint_targets(names, positions, velocities)

    def start_motion(self, motion: ArmMotion) -> ArmMotion:
        """Runs ``motion``; motions already running on any of its joints are cancelled."""
        return self.joints.start_motion(motion)

    def cancel_motion(self, motion: ArmMotion) -> None:
        """Cancels ``motion``; its joints hold where they are."""
        self.joints.cancel_motion(motion)

    # ---- compliance -------------------------------------------------------------------------
    @property
    def compliant(self) -> bool:
        """Whether the arms are compliant."""
        return self.compliance.enabled

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        """Arms to torque mode (gravity compensation + low stiffness) or back to position mode.

        Either way the arms hold the configuration they are in at the moment of the switch.
        """
        payload = float(payload_kg) if np.isfinite(payload_kg) and payload_kg > 0 else 0.0
        now = self.joint_positions()
        if enabled:
            self.compliance.enable(payload, now)
        elif self.compliance.enabled:
            self.compliance.disable()
            names = self.compliance.joint_names
            self.joints.hold(names, [now[n] for n in names])

    def compliance_setpoint(self) -> dict[str, float]:
        """The configuration the compliance pulls towards, by joint name."""
        return self.compliance.setpoint()

    # ---- grippers ---------------------------------------------------------------------------
    def set_gripper(self, arm: str, closed: bool) -> None:
        """Closes or opens the gripper of ``arm``; opening releases a held object."""
        self.grippers.command(arm, closed, self.time)

    def gripper_opening(self, arm: str) -> float:
        """Distance between the fingers' inner faces, m."""
        return self.grippers.opening(arm)

    def gripper_commanded_closed(self, arm: str) -> bool:
        """The last command to the gripper of ``arm`` was to close."""
        return self.grippers.commanded_closed(arm)

    def gripper_settled(self, arm: str) -> bool:
        """The fingers have stopped after the last open/close command."""
        return self.grippers.settled(arm)

    def grasp_detected(self, arm: str) -> bool:
        """True while the gripper of ``arm`` holds an object."""
        return self.grippers.grasp_detected(arm)

    def grasped_body(self, arm: str) -> int | None:
        """The body the gripper of ``arm`` holds, or None."""
        g = self.grippers.grasp(arm)
        return None if g is None else g.body

    def grasp_slipped(self, arm: str) -> bool:
        """True when the last grasp of ``arm`` was lost by slipping (until the next command)."""
        return self.grippers.slipped(arm)

    def attach_grasp(self, arm: str, body: int, link: int = -1) -> None:
        """Joins link ``link`` of ``body`` to the gripper of ``arm`` where they are (what a detected
        grasp does; for tests and experiments that stand in for the grasp)."""
        self.grippers.attach(arm, body, link)

    # ---- head and camera --------------------------------------------------------------------
    def set_head(self, pan: float, tilt: float) -> tuple[float, float]:
        """Head joint targets, clipped to the joint limits; returns them."""
        return self.head.set(pan, tilt)

    def look_at_base(self, point: ArrayLike) -> tuple[float, float]:
        """Pan/tilt targets so the camera's optical axis passes through ``point`` in ``base_link``."""
        return self.head.look_at_base(point)

    def head_error(self) -> float:
        """Largest distance of the head joints from their targets, rad."""
        return self.head.error()

    def camera_pose_base(self) -> np.ndarray:
        """``(4, 4)`` head camera optical frame in ``base_link``."""
        return self.head.camera_pose_base()

    def camera_pose_world(self) -> np.ndarray:
        """``(4, 4)`` head camera optical frame in the world."""
        return self.head.camera_pose_world()

    def render_head_camera(self, stamp: float | None = None) -> RGBDFrame:
        """Renders the head RGB-D image now (stamped ``stamp``, default the robot's time)."""
        return self.head.render(self.time if stamp is None else stamp)

    # ---- laser ------------------------------------------------------------------------------
    def laser_origin_base(self) -> np.ndarray:
        """The laser scanner's position in ``base_link``."""
        return self.laser.origin_base()

    def laser_scan(self, stamp: float | None = None) -> LaserScan:
        """A planar scan (``config.nav`` range, field of view and beams) in ``base_link``."""
        return self.laser.scan(self.time if stamp is None else stamp)

    # ---- world ------------------------------------------------------------------------------
    def ignore_collisions_with(self, body: int) -> None:
        """No contacts between any link of the robot and ``body`` (the floor: the base floats above
        it and is driven by its joints, so those contact pairs only cost time)."""
        self.bullet_body.ignore_collisions_with(body)

    def remove(self) -> None:
        """Releases every grasp and removes the body from the client."""
        self.grippers.release_all()
        self.bullet_body.remove()
