"""One typed parameter config for every algorithm, with the paper's defaults.

The paper fixes t_pred = 2 s and tau_direct = 1 m and names the other parameters of Algorithms
1-3 without values; the defaults below for those are ours, chosen for a TIAGo++-class robot and a
1.6 x 0.8 m table, and documented per field.

Load and override from YAML::

    cfg = load_config("my.yaml")            # defaults, then the file's values
    cfg = apply_overrides(cfg, {"alg1": {"t_pred": 3.0}})

A YAML file mirrors the dataclass tree. Every number has finite bounds (``bounded(default, low,
high)``, inclusive); an unknown section or key, a value of the wrong type or out of its bounds
raises :class:`ConfigError` with ONE line: the file, the dotted key and what is wrong
(:mod:`anticipate.validation`). The dataclasses stay plain: ``dataclasses.replace`` and
``dataclasses.asdict`` work as on any dataclass, and nothing is checked for a config built in code.

The module is one concept, the parameter tree, and stays whole: it is long because every
parameter is declared with its bounds and documented, and a YAML file mirrors the one tree.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anticipate.errors import ValidationError
from anticipate.furniture import TABLE_SIZE
from anticipate.robot.model import TIAGO
from anticipate.validation import Invalid, bounded, from_mapping
from anticipate.yaml_reader import load_yaml_mapping

__all__ = [
    "ConfigError",
    "Alg1Config",
    "PickupConfig",
    "CarryConfig",
    "GraspConfig",
    "ChairConfig",
    "RobotLimits",
    "NavConfig",
    "PerceptionConfig",
    "BaselineConfig",
    "SafetyConfig",
    "SeparationConfig",
    "TreeConfig",
    "Config",
    "load_config",
    "apply_overrides",
    "config_to_dict",
    "MIN_IMAGE_SIDE",
    "MAX_IMAGE_SIDE",
    "MAX_IMAGE_PIXELS",
    "MAX_COSTMAP_CELLS",
    "MAX_ROLLOUT_STEPS",
]

MIN_IMAGE_SIDE = 16
"""Smallest width or height of a rendered camera image, pixels."""

MAX_IMAGE_SIDE = 4096
"""Largest width or height of a rendered camera image, pixels."""

MAX_IMAGE_PIXELS = 3840 * 2160
"""Largest pixel count of one rendered camera image (4K UHD; a render holds colour, depth and
segmentation of every pixel)."""

MAX_COSTMAP_CELLS = 1000
"""Most cells per side of the local cost map (``nav.costmap_size / nav.costmap_resolution``)."""

MAX_ROLLOUT_STEPS = 200
"""Most steps of a local planner rollout (``nav.sim_time / nav.sim_dt``)."""


class ConfigError(ValidationError):
    """A bad config file or override; the message names the file, the key and what is wrong."""


@dataclass
class Alg1Config:
    """Algorithm 1, anticipatory navigation cost map (paper Sec. III-C)."""

    t_pred: float = bounded(2.0, 0.1, 10.0, unit="s")
    """Prediction horizon, s (paper: 2 s)."""
    t_step: float = bounded(0.25, 0.01, 2.0, unit="s")
    """Prediction step, s."""
    max_range: float = bounded(6.0, 0.1, 50.0, unit="m")
    """filter_outlier: tracks whose root is farther than this from the robot are dropped, m."""
    min_keypoint_fraction: float = bounded(0.5, 0.0, 1.0)
    """filter_outlier: tracks with fewer than this fraction of valid keypoints are dropped."""
    safety_margin: float = bounded(0.3, 0.0, 3.0, unit="m")
    """Inflation radius around every predicted keypoint, m."""
    inflation_samples: int = bounded(8, 0, 64)
    """Points on the inflation circle around each predicted keypoint (0: centre only)."""
    ground_z: float = bounded(0.1, -1.0, 3.0, unit="m")
    """Height of the projected points in ``base_link``, m (inside a Nav2 obstacle layer's band)."""
    covariance_inflation: bool = False
    """Beyond the paper: grow the margin with the predicted position std, r = r0 + z * sigma(dt)."""
    covariance_z: float = bounded(2.0, 0.0, 10.0)
    """The z of r(dt) = r0 + z * sigma(dt)."""
    max_inflation: float = bounded(1.0, 0.0, 5.0, unit="m")
    """Upper bound of the grown margin, m."""
    stale_after: float = bounded(1.0, 0.01, 60.0, unit="s")
    """Tracks older than this (s) relative to the scene model stamp are ignored."""
    publish_rate: float = bounded(10.0, 0.1, 100.0, unit="Hz")
    """Rate of the virtual point cloud, Hz."""


@dataclass
class PickupConfig:
    """Algorithm 2, pickup pose anticipation (paper Sec. III-C)."""

    delta_grasp: float = bounded(1.25, 0.3, 5.0, unit="m")
    """Distance from table centre to the robot base centre along the table's x-axis, m."""
    tau_p: float = bounded(3.0, 0.0, 20.0, unit="m")
    """A person counts when within this distance of the pickup area's centre, m."""
    tau_goal: float = bounded(0.08, 0.001, 1.0, unit="m")
    """Done when the robot is this close to the goal position, m."""
    tau_vel: float = bounded(0.05, 0.001, 1.0, unit="m/s")
    """... and slower than this, m/s."""
    tau_yaw: float = bounded(math.radians(5.0), 0.001, math.pi, unit="rad")
    """... and within this yaw of the goal, rad (beyond the paper's position test)."""


@dataclass
class CarryConfig:
    """Algorithm 3, compliant carrying with goal anticipation (paper Sec. III-D)."""

    tau_ee: float = bounded(0.03, 0.001, 0.5, unit="m")
    """End-effector displacement that counts as the person guiding, m."""
    tau_goal: float = bounded(0.02, 0.001, 1.0, unit="m")
    """Goal reached: stop, leave compliance, place, m."""
    tau_goal_yaw: float = bounded(math.radians(1.0), 0.001, math.pi, unit="rad")
    """Yaw tolerance at the goal, rad (beyond the paper)."""
    tau_direct: float = bounded(1.0, 0.0, 10.0, unit="m")
    """Within this distance (and hands at rest) the robot approaches directly, m (paper: 1 m)."""
    k_e_lin: float = bounded(4.0, 0.0, 50.0, unit="1/s")
    """Base linear velocity per metre of end-effector displacement, 1/s."""
    k_e_rot: float = bounded(6.0, 0.0, 50.0, unit="rad/(m s)")
    """Base angular velocity per metre of lateral end-effector displacement, rad/(m s)."""
    k_a_lin: float = bounded(0.15, 0.0, 10.0, unit="1/s")
    """Linear velocity toward the anticipated goal per metre of distance, 1/s."""
    k_a_rot: float = bounded(0.15, 0.0, 10.0, unit="1/s")
    """Angular velocity toward the goal per radian of yaw error, 1/s."""
    k_direct: float = bounded(4.0, 0.0, 50.0)
    """Gain of the direct approach (scales v_a up for small differences)."""
    max_lin: float = bounded(0.5, 0.0, 2.0, unit="m/s")
    """Velocity limit while carrying, m/s."""
    max_rot: float = bounded(0.5, 0.0, 3.0, unit="rad/s")
    """Angular velocity limit while carrying, rad/s."""
    release_timeout: float = bounded(3.0, 0.1, 60.0, unit="s")
    """A co-carrier that lets go: hands without load for this long stop the carry, s."""
    release_drop: float = bounded(0.06, 0.001, 0.5, unit="m")
    """Mean downward end-effector displacement that means the partner no longer holds its end, m."""
    max_lin_acc: float = bounded(0.6, 0.01, 10.0, unit="m/s^2")
    """Smoothing of the carry command: linear acceleration limit, m/s^2."""
    max_rot_acc: float = bounded(1.0, 0.01, 20.0, unit="rad/s^2")
    """Smoothing of the carry command: angular acceleration limit, rad/s^2."""
    look_at_height: float = bounded(0.75, 0.0, 3.0, unit="m")
    """Height of the head's look-at point above the goal (table top), m."""
    partner_hand_distance: float = bounded(0.5, 0.0, 3.0, unit="m")
    """A person's wrist within this of the far end edge of the carried table holds it, m."""
    partner_body_distance: float = bounded(0.8, 0.0, 5.0, unit="m")
    """A person standing this close to the far end edge whose wrists the cameras do not see
    (hidden by the table or the robot) still holds it, m."""
    partner_done_time: float = bounded(1.0, 0.0, 60.0, unit="s")
    """A partner's hands away from the table this long with the table at its slot: it set its
    end down (stop and place), s."""
    table_length: float = bounded(TABLE_SIZE[0], 0.1, 10.0, unit="m")
    """Length of a carried table when perception gives no size, m."""
    approach_half_width: float = bounded(1.6, 0.0, 10.0, unit="m")
    """Half-width of the band a carried table sweeps on its way from the pickup area to a slot
    (half its length plus the person or the robot at its end): a free slot inside another free
    slot's band is anticipated after it (``placement.fillable_slots``), m."""
    edge_offset_max_jump: float = bounded(0.3, 0.0, 5.0, unit="m")
    """The carried table's pose from its near edge replaces the perceived centre unless they
    differ by more than this (then the edge fit is suspect), m."""


@dataclass
class GraspConfig:
    """Grasp and place: pre-grasp motion (ruckig), two-step Cartesian path (pinocchio IK)."""

    pregrasp_offset: float = bounded(0.10, 0.0, 0.5, unit="m")
    """First Cartesian step ends this far before the grasp along the approach direction, m."""
    ik_tolerance: float = bounded(0.005, 1e-5, 0.1, unit="m")
    """IK position tolerance, m."""
    ik_max_iters: int = bounded(200, 1, 10000)
    ik_damping: float = bounded(1e-3, 1e-9, 1.0)
    max_joint_vel: float = bounded(1.0, 0.01, 10.0, unit="rad/s")
    max_joint_acc: float = bounded(2.0, 0.01, 50.0, unit="rad/s^2")
    max_joint_jerk: float = bounded(10.0, 0.1, 1000.0, unit="rad/s^3")
    cartesian_speed: float = bounded(0.10, 0.001, 2.0, unit="m/s")
    """Cartesian path speed, m/s."""
    grasp_retries: int = bounded(2, 0, 10)
    """A slipped or failed grasp is retried this many times with re-perception."""
    align_distance: float = bounded(0.55, 0.1, 3.0, unit="m")
    """Base-to-object-edge distance the base re-aligns to before grasping, m."""
    align_tolerance: float = bounded(0.02, 0.001, 0.5, unit="m")
    align_yaw_tolerance: float = bounded(math.radians(2.0), 0.001, math.pi, unit="rad")
    lift_height: float = bounded(0.05, 0.0, 0.5, unit="m")
    """Lift after grasping a table, m."""
    release_lower: float = bounded(0.02, 0.0, 0.3, unit="m")
    """Placing: the opened hands first move this far down, then back along the approach (a
    table's edge settles onto the lower fingers when they open; pulling straight back drags it), m."""


@dataclass
class ChairConfig:
    """Chair handling: the robot alone pushes or pulls the chair by its backrest."""

    standoff: float = bounded(0.72, 0.2, 3.0, unit="m")
    """Robot base centre to chair centre while holding the backrest, m (the backrest, grasped
    from above, is within the arms' reach from about 0.65 to 0.8)."""
    tau_goal: float = bounded(0.02, 0.001, 1.0, unit="m")
    tau_goal_yaw: float = bounded(math.radians(1.5), 0.001, math.pi, unit="rad")
    k_lin: float = bounded(1.2, 0.0, 20.0, unit="1/s")
    k_rot: float = bounded(1.5, 0.0, 20.0, unit="1/s")
    max_lin: float = bounded(0.3, 0.0, 2.0, unit="m/s")
    max_rot: float = bounded(0.5, 0.0, 3.0, unit="rad/s")
    fine_radius: float = bounded(0.15, 0.0, 5.0, unit="m")
    """Final precise approach: within this distance of the goal the speed limit drops, m."""
    fine_max_lin: float = bounded(0.08, 0.0, 2.0, unit="m/s")
    """Linear speed limit of the final approach, m/s."""
    min_lin: float = bounded(0.01, 0.0, 1.0, unit="m/s")
    """Speed floor outside tau_goal so friction cannot stall the last millimetres, m/s."""
    reapproach_distance: float = bounded(0.03, 0.0, 1.0, unit="m")
    """After stopping at the goal: a robot pose estimate that settles farther than this from
    the goal (it lags behind a base that turned the chair round) drives the base again, m."""
    reapproach_yaw: float = bounded(math.radians(2.0), 0.0, math.pi, unit="rad")
    """... or with a larger yaw error, rad."""
    max_reapproaches: int = bounded(4, 0, 50)
    """Re-approaches after stopping before the chair is judged where it stands."""
    place_tolerance: float = bounded(0.02, 0.001, 1.0, unit="m")
    """Final check: the chair, re-perceived by the scene model once the base stopped, within this
    of its slot is placed; farther, the robot corrects its goal from that perception, m."""
    place_yaw_tolerance: float = bounded(math.radians(1.5), 0.001, math.pi, unit="rad")
    """Final check: yaw tolerance of the re-perceived chair, rad."""
    max_corrections: int = bounded(3, 0, 50)
    """Corrective pushes after re-perceiving the chair (it slides in the grasp while the base
    turns it); after the last one the chair is placed where it stands."""
    perception_settle: float = bounded(0.6, 0.0, 60.0, unit="s")
    """Final check: wait for a chair estimate stamped this long after the base stopped, s."""
    perception_timeout: float = bounded(6.0, 0.0, 600.0, unit="s")
    """Final check: without a settled estimate this long after the stop, the chair is placed
    as it stands (no correction on an unsettled estimate), s."""
    max_correction: float = bounded(0.25, 0.0, 5.0, unit="m")
    """Final check: a re-perceived chair farther than this from its slot did not slide that far
    in the grasp (the estimate is wrong): it is placed without a correction, m."""
    max_correction_yaw: float = bounded(math.radians(8.0), 0.0, math.pi, unit="rad")
    """Final check: ... or with a larger yaw error, rad."""
    perception_agreement: float = bounded(0.01, 0.0, 1.0, unit="m")
    """Final check: an estimate counts once two successive ones (different stamps) agree within
    this (the track's filter is still converging after the motion), m."""
    perception_yaw_agreement: float = bounded(math.radians(0.5), 0.0, math.pi, unit="rad")
    """Final check: ... and within this yaw, rad."""
    perception_fallback_spread: float = bounded(0.04, 0.0, 1.0, unit="m")
    """Final check, no settled estimate by ``perception_timeout``: the estimates stamped after
    the stop that lie within this of their mean still locate a chair that ended farther off its
    slot than ``place_tolerance`` plus their spread (a slide in the grasp, or a robot pose belief
    off near the slot): their mean is acted on, m."""
    perception_fallback_yaw_spread: float = bounded(math.radians(2.0), 0.0, math.pi, unit="rad")
    """Final check: ... and within this yaw of their mean, rad."""
    verify_tolerance: float = bounded(0.04, 0.001, 1.0, unit="m")
    """After letting go and backing off, the chair seen by the sensor network (the robot no
    longer hides it, the grippers no longer hold it) farther than this from its slot is grasped
    again and corrected. A re-grasp cannot do better than the push's goal tolerance
    (``tau_goal``) plus the estimate's error, which is larger next to a table (its top hides the
    seat from some views), m."""
    verify_yaw_tolerance: float = bounded(math.radians(2.5), 0.001, math.pi, unit="rad")
    """... or with a larger yaw error (``tau_goal_yaw`` plus the estimate's yaw scatter), rad."""
    verify_max_error: float = bounded(0.6, 0.0, 10.0, unit="m")
    """A released chair seen farther than this from its slot is not judged (the estimate, or the
    chair it names, is wrong): it is left as it stands, m."""
    verify_max_yaw_error: float = bounded(math.radians(30.0), 0.0, math.pi, unit="rad")
    """... or with a larger yaw error, rad."""
    verify_timeout: float = bounded(5.0, 0.0, 600.0, unit="s")
    """Seconds the check waits for two agreeing estimates stamped after it started; without
    them the chair is left as it stands (unverified)."""
    max_regrasps: int = bounded(2, 0, 20)
    """Re-grasps to correct a chair found off its slot after the release; then it is left as it
    stands."""


@dataclass
class RobotLimits:
    """Base limits of the TIAGo++-class robot, its simulated motors and its head camera."""

    radius: float = bounded(TIAGO.footprint_radius, 0.05, 2.0, unit="m")
    max_lin: float = bounded(1.0, 0.0, 5.0, unit="m/s")
    max_rot: float = bounded(1.0, 0.0, 10.0, unit="rad/s")
    max_lin_acc: float = bounded(1.0, 0.01, 20.0, unit="m/s^2")
    max_rot_acc: float = bounded(1.5, 0.01, 50.0, unit="rad/s^2")
    max_lin_jerk: float = bounded(5.0, 0.01, 500.0, unit="m/s^3")
    max_rot_jerk: float = bounded(8.0, 0.01, 500.0, unit="rad/s^3")
    base_max_force: float = bounded(300.0, 1.0, 100000.0, unit="N")
    """Force limit of the base's planar x/y motors, N: a harder push moves the base."""
    base_max_torque: float = bounded(100.0, 1.0, 100000.0, unit="N m")
    """Torque limit of the base's yaw motor, N m."""
    base_hold_slip: float = bounded(0.02, 0.0, 1.0, unit="m")
    """A stopped base holds its pose (wheels braked in a position loop, within the same force
    limits) instead of creeping under a steady load such as a held chair; pushed farther than
    this from the held pose, it holds where it was pushed, m."""
    base_hold_slip_yaw: float = bounded(0.035, 0.0, math.pi, unit="rad")
    """The same for the heading, rad."""
    control_rate: float = bounded(50.0, 1.0, 1000.0, unit="Hz")
    """Rate of the backend's base controllers (navigator, watchdogs), Hz."""
    physics_rate: float = bounded(120.0, 30.0, 2000.0, unit="Hz")
    """Simulated physics rate of the PyBullet backend, Hz. The simulator's per-step gains, ERPs
    and settle counts are expressed per second, so 120 and 240 behave alike."""
    torso_height: float = bounded(0.0, 0.0, 0.5, unit="m")
    """Torso lift held by default, m (0: shoulders at 0.85 m, head camera at 1.31 m)."""
    arm_position_gain: float = bounded(0.3, 0.0, 1.0)
    """PyBullet POSITION_CONTROL position gain of the arm joints (position mode): the share of the
    error corrected per 1/240 s (the simulator converts it per physics step)."""
    arm_velocity_gain: float = bounded(1.0, 0.0, 10.0)
    """PyBullet POSITION_CONTROL velocity gain of the arm joints (position mode)."""
    compliance_stiffness: float = bounded(15.0, 0.0, 1000.0, unit="N m/rad")
    """Compliance: joint stiffness of shoulder and elbow joints (1-4) about the held configuration, N m/rad."""
    compliance_wrist_stiffness: float = bounded(6.0, 0.0, 1000.0, unit="N m/rad")
    """Compliance: joint stiffness of the wrist joints (5-7), N m/rad."""
    compliance_damping: float = bounded(2.0, 0.0, 100.0, unit="N m s/rad")
    """Compliance: joint damping of shoulder and elbow joints, N m s/rad (wrist joints: a third)."""
    gripper_force: float = bounded(60.0, 0.0, 1000.0, unit="N")
    """Force limit of each finger motor, N."""
    gripper_speed: float = bounded(0.08, 0.001, 1.0, unit="m/s")
    """Finger speed, m/s."""
    grasp_min_opening: float = bounded(0.002, 0.0, 0.05, unit="m")
    """A closed finger farther than this from fully closed (with contact) holds something, m."""
    grasp_max_force: float = bounded(400.0, 1.0, 100000.0, unit="N")
    """Force limit of the grasp constraint between gripper and object, N: beyond it the object slips."""
    grasp_slip_distance: float = bounded(0.02, 0.001, 1.0, unit="m")
    """The held object moved this far from where it was grasped: a slip, m."""
    head_camera_width: int = bounded(640, MIN_IMAGE_SIDE, MAX_IMAGE_SIDE, unit="px")
    head_camera_height: int = bounded(480, MIN_IMAGE_SIDE, MAX_IMAGE_SIDE, unit="px")
    head_camera_vfov_deg: float = bounded(45.0, 5.0, 170.0, unit="deg")
    """Vertical field of view of the head camera, degrees."""
    head_camera_near: float = bounded(0.1, 0.01, 10.0, unit="m")
    head_camera_far: float = bounded(10.0, 0.1, 100.0, unit="m")
    """Depth range of the head camera, m (beyond: invalid depth 0)."""
    head_tolerance: float = bounded(0.02, 0.001, 0.5, unit="rad")
    """Head look-at done when both joints are within this of their targets, rad."""

    def validate(self) -> None:
        """Checks across fields: the head camera's pixel count and depth range."""
        pixels = self.head_camera_width * self.head_camera_height
        if pixels > MAX_IMAGE_PIXELS:
            raise Invalid("head_camera_width", f"an image of {self.head_camera_width} x "
                                               f"{self.head_camera_height} pixels has more than "
                                               f"{MAX_IMAGE_PIXELS} pixels")
        if self.head_camera_near >= self.head_camera_far:
            raise Invalid("head_camera_near", f"must be less than head_camera_far "
                                              f"({self.head_camera_far:g}), got {self.head_camera_near:g}")


@dataclass
class NavConfig:
    """The robot's navigation: local cost map, global planner, local controller."""

    costmap_size: float = bounded(6.0, 1.0, 30.0, unit="m")
    costmap_resolution: float = bounded(0.05, 0.01, 1.0, unit="m")
    mark_expiry: float = bounded(0.5, 0.0, 60.0, unit="s")
    """Marks from a sensor source expire after this long unless re-observed, s."""
    inflation_radius: float = bounded(0.55, 0.0, 5.0, unit="m")
    """Cost inflation beyond the footprint, m."""
    cost_scaling: float = bounded(6.0, 0.0, 100.0, unit="1/m")
    """Exponential decay of inflated cost with distance, 1/m."""
    global_resolution: float = bounded(0.1, 0.02, 1.0, unit="m")
    replan_rate: float = bounded(10.0, 1.0, 100.0, unit="Hz")
    """Local replanning rate, Hz (>= 10)."""
    goal_tolerance: float = bounded(0.05, 0.001, 2.0, unit="m")
    goal_yaw_tolerance: float = bounded(math.radians(3.0), 0.001, math.pi, unit="rad")
    cruise_speed: float = bounded(0.6, 0.01, 5.0, unit="m/s")
    """Nominal speed along the path, m/s."""
    lookahead: float = bounded(0.8, 0.05, 10.0, unit="m")
    """Carrot distance along the path, m."""
    laser_range: float = bounded(10.0, 0.1, 100.0, unit="m")
    laser_fov: float = bounded(math.radians(220.0), 0.01, 2.0 * math.pi, unit="rad")
    laser_beams: int = bounded(440, 1, 4096)
    progress_timeout: float = bounded(8.0, 0.1, 600.0, unit="s")
    """No progress for this long: recovery, s."""
    max_recoveries: int = bounded(3, 0, 100)
    recovery_wait: float = bounded(3.0, 0.0, 600.0, unit="s")
    """The "wait" recovery stands still this long before trying again, s."""
    progress_epsilon: float = bounded(0.1, 0.0, 5.0, unit="m")
    """Distance to go must shrink by this much to count as progress, m."""
    sim_time: float = bounded(1.6, 0.1, 10.0, unit="s")
    """Local planner rollout horizon, s."""
    sim_dt: float = bounded(0.1, 0.01, 1.0, unit="s")
    """Local planner rollout step, s."""
    lin_samples: int = bounded(7, 1, 25)
    """Velocity samples per linear axis (v_x, v_y) in the dynamic window."""
    rot_samples: int = bounded(7, 1, 25)
    """Angular velocity samples in the dynamic window."""
    window_time: float = bounded(0.3, 0.01, 5.0, unit="s")
    """Dynamic window: velocities reachable within this time at the acceleration limits, s."""
    approach_distance: float = bounded(0.4, 0.0, 5.0, unit="m")
    """Within this distance of the goal the controller drives straight to it, m."""
    w_progress: float = bounded(2.0, 0.0, 100.0, unit="1/m")
    """Local planner weight of progress along the path, per m."""
    w_path: float = bounded(1.5, 0.0, 100.0, unit="1/m")
    """Weight of the distance of the rollout's end from the path, per m."""
    w_obstacle: float = bounded(1.5, 0.0, 100.0)
    """Weight of the largest inflated cost along the rollout (0..1)."""
    w_heading: float = bounded(0.3, 0.0, 100.0, unit="1/rad")
    """Weight of the heading error at the rollout's end, per rad."""
    global_replan_period: float = bounded(1.0, 0.0, 60.0, unit="s")
    """A moved goal (or a robot off its path) re-plans the global path at most this often, s."""

    def validate(self) -> None:
        """Checks across fields: the cost map's cells per side and the rollout's steps."""
        cells = self.costmap_size / self.costmap_resolution
        if cells > MAX_COSTMAP_CELLS:
            raise Invalid("costmap_resolution", f"a {self.costmap_size:g} m cost map at "
                                                f"{self.costmap_resolution:g} m has {cells:.0f} cells "
                                                f"per side (at most {MAX_COSTMAP_CELLS})")
        steps = self.sim_time / self.sim_dt
        if steps > MAX_ROLLOUT_STEPS:
            raise Invalid("sim_dt", f"a {self.sim_time:g} s rollout at {self.sim_dt:g} s has "
                                    f"{steps:.0f} steps (at most {MAX_ROLLOUT_STEPS})")


@dataclass
class PerceptionConfig:
    """Sensor network and onboard perception rates and filters (paper Sec. III-B)."""

    person_rate: float = bounded(15.0, 0.1, 100.0, unit="Hz")
    """Person keypoint rate of the sensor network, Hz."""
    object_rate: float = bounded(2.0, 0.1, 100.0, unit="Hz")
    """Object pose rate while something moves, Hz (static objects are not re-rendered)."""
    robot_rate: float = bounded(5.0, 0.1, 100.0, unit="Hz")
    """External robot pose estimate rate, Hz."""
    keypoint_pixel_noise: float = bounded(2.0, 0.0, 50.0, unit="px")
    """Std of simulated detector pixel noise, px."""
    occlusion_tolerance: float = bounded(0.08, 0.0, 2.0, unit="m")
    """A keypoint is occluded when the depth image is this much nearer than it, m."""
    dp_epsilon_frac: float = bounded(0.02, 0.0001, 0.5)
    """Douglas-Peucker epsilon as a fraction of the contour perimeter."""
    outlier_trans: float = bounded(0.15, 0.001, 10.0, unit="m")
    """Per-view estimates this far from the fused median are rejected, m."""
    outlier_yaw: float = bounded(math.radians(8.0), 0.001, math.pi, unit="rad")
    icp_iters: int = bounded(15, 0, 200)
    track_confirm_hits: int = bounded(3, 1, 100)
    track_lost_after: float = bounded(2.0, 0.01, 600.0, unit="s")
    """A track not updated for this long is dropped, s."""
    person_max_gate: float = bounded(1.0, 0.01, 10.0, unit="m")
    """Association gate for person tracks, m."""
    odom_drift_lin: float = bounded(0.01, 0.0, 0.5)
    """Simulated odometry drift: std of scale error per metre travelled."""
    odom_drift_rot: float = bounded(0.005, 0.0, 0.5)
    """Simulated odometry yaw drift per radian turned."""
    odom_yaw_drift: float = bounded(0.003, 0.0, 0.5, unit="rad/m")
    """Simulated odometry yaw bias: std of the per-run heading drift per metre driven forward
    (a wheel-radius mismatch of ~0.1 % on a 0.4 m track), rad/m."""
    robot_fit_outlier_px: float = bounded(8.0, 0.1, 1000.0, unit="px")
    """A view whose RMS reprojection residual of the robot's keypoints exceeds this (and 3x the
    views' median) is dropped from the external robot pose fit, px."""
    robot_track_accel_noise: float = bounded(0.3, 1e-6, 100.0, unit="(m/s^2)^2/Hz")
    """Process noise of the external robot pose filter's position (constant velocity),
    (m/s^2)^2/Hz."""
    robot_track_yaw_accel_noise: float = bounded(0.02, 1e-6, 100.0, unit="(rad/s^2)^2/Hz")
    """Process noise of the external robot pose filter's yaw, (rad/s^2)^2/Hz: the base turns
    smoothly, and the yaw of a single fit from far cameras scatters by degrees."""
    robot_track_gate: float = bounded(16.3, 0.1, 1000.0)
    """Chi-square (3 DoF) gate of an external robot pose fit against its filter; a fit outside
    is rejected as an outlier (16.3: 0.1 % false rejections)."""
    localization_odom_noise_lin: float = bounded(0.03, 0.0, 1.0)
    """Localization filter: odometry translation noise, std per metre driven (fraction)."""
    localization_odom_noise_rot: float = bounded(0.05, 0.0, 1.0)
    """Localization filter: odometry rotation noise, std per radian turned (fraction)."""
    localization_odom_noise_yaw_per_m: float = bounded(0.03, 0.0, 1.0, unit="rad/m")
    """Localization filter: odometry heading noise per metre driven, rad/m."""
    localization_time_noise_lin: float = bounded(0.003, 0.0, 1.0, unit="m/sqrt(s)")
    """Localization filter: position random walk regardless of motion (slip, pushes), m/sqrt(s)."""
    localization_time_noise_yaw: float = bounded(0.002, 0.0, 1.0, unit="rad/sqrt(s)")
    """Localization filter: heading random walk regardless of motion, rad/sqrt(s)."""
    localization_initial_std_lin: float = bounded(0.05, 0.0001, 10.0, unit="m")
    """Localization filter: position std of the initial belief (the start pose), m."""
    localization_initial_std_yaw: float = bounded(0.03, 0.0001, math.pi, unit="rad")
    """Localization filter: heading std of the initial belief, rad."""
    localization_max_step_lin: float = bounded(0.02, 0.0001, 10.0, unit="m")
    """Largest change of the robot's believed position per external correction, m: a larger
    correction is spread over the next updates, so navigation never sees a jump."""
    localization_max_step_yaw: float = bounded(math.radians(0.5), 0.0001, math.pi, unit="rad")
    """Largest change of the robot's believed heading per external correction, rad."""
    localization_gate: float = bounded(16.3, 0.1, 1000.0)
    """Chi-square (3 DoF) gate of an external fix against the localization filter."""
    localization_reset_after: int = bounded(25, 1, 10000)
    """After this many consecutive gated-out fixes the filter re-initialises on the fix (the
    belief is lost rather than the fixes wrong)."""
    table_length: float = bounded(TABLE_SIZE[0], 0.05, 10.0, unit="m")
    """Known tabletop length (model prior for PnP, outlier test and ICP) when the scene gives none, m."""
    table_width: float = bounded(TABLE_SIZE[1], 0.05, 10.0, unit="m")
    """Known tabletop width, m."""
    table_height: float = bounded(TABLE_SIZE[2], 0.05, 3.0, unit="m")
    """Known height of the tabletop's top surface above the floor, m."""
    table_top_thickness: float = bounded(0.04, 0.0, 0.5, unit="m")
    """Tabletop slab thickness: its side faces are part of the tabletop mask, m (0: a flat top)."""
    table_height_tolerance: float = bounded(0.02, 0.0, 1.0, unit="m")
    """The tabletop height measured from the instance's depth points replaces the known resting
    height when they differ by more than this (a carried table is lifted), m (0: always the
    known height)."""
    table_min_iou: float = bounded(0.85, 0.0, 1.0)
    """A table mask whose best 4-point quadrilateral has a lower IoU is rejected (merged blobs)."""
    table_max_reproj_px: float = bounded(6.0, 0.1, 1000.0, unit="px")
    """Per-view table estimates with a larger RMS corner reprojection error are rejected, px."""
    table_side_tolerance: float = bounded(0.12, 0.001, 1.0)
    """Relative tolerance of the measured tabletop side lengths against the known size."""
    mask_edge_offset_px: float = bounded(0.0, -5.0, 5.0, unit="px")
    """Outward shift of an edge line fitted to a mask contour, px: 0.5 for a pixel-centre
    rasteriser (boundary pixel centres lie half a pixel inside the edge), 0 for a conservative one."""
    table_border_margin_px: int = bounded(3, 0, 100, unit="px")
    """Mask corners this close to the image border are unreliable (the table is cut), px."""
    chair_seat_height: float = bounded(0.45, 0.05, 2.0, unit="m")
    """Seat height of the chair model; points above it (plus a margin) are the backrest, m."""
    chair_depth: float = bounded(0.45, 0.05, 2.0, unit="m")
    """Chair seat depth: distance from the backrest plane to the seat's front edge, m."""
    grasp_half_spacing: float = bounded(0.2, 0.0, 1.0, unit="m")
    """The two grasp poses sit this far on either side of the edge/backrest centre, m."""
    chair_grasp_half_fraction: float = bounded(0.25, 0.0, 0.5)
    """Chairs: at most this fraction of the backrest's width on either side of its centre, so the
    fingers close on the panel clear of the side posts (a finger that rubs a post turns the
    released chair as it opens)."""
    grasp_inset: float = bounded(0.03, 0.0, 0.5, unit="m")
    """Table grasp points lie this far inside the front edge, m."""
    grasp_below_top: float = bounded(0.015, 0.0, 0.2, unit="m")
    """Table grasp points lie this far below the tabletop's top surface, m."""
    object_gate: float = bounded(0.5, 0.01, 10.0, unit="m")
    """Association gate of object observations (across views and to tracks), m."""
    render_near_distance: float = bounded(2.0, 0.0, 20.0, unit="m")
    """A tracked object with a person or the robot this close counts as possibly moving (the
    object tracker's process noise of a carried object), m."""
    render_contact_distance: float = bounded(0.8, 0.0, 10.0, unit="m")
    """A person or the robot whose centre is this close to a tracked object's footprint is in
    contact with it and may carry or push it: its views are re-rendered while it moves, m."""
    render_contact_hold: float = bounded(2.0, 1.0, 10.0)
    """A mover in contact with an object stays in contact out to this many times
    ``render_contact_distance`` (hysteresis: the object's track may lag behind it, e.g. the robot
    pulling a chair backwards)."""
    render_moved_distance: float = bounded(0.1, 0.0, 10.0, unit="m")
    """A person or the robot in contact with an object has moved when it travelled this far
    (plus 0.5 m per radian of the robot's turn) since a view's last render, m."""
    render_settle_period: float = bounded(2.0, 0.01, 600.0, unit="s")
    """An object that moved is re-rendered at full resolution once the movers in contact with it
    stand still, and retried after this long (then 2, 4 and 8 times as long) until it is seen
    there or its track is dropped, s."""
    render_settle_checks: int = bounded(2, 0, 100)
    """Settle views of a moved object while a mover is still in contact with it (one standing at
    a set-down table may still nudge it: lowering, letting go)."""
    object_motion_render_scale: float = bounded(0.5, 0.05, 1.0)
    """Resolution scale of the views re-rendered while furniture moves (start-up views, views of
    unconfirmed tracks and the settle views of moved objects render at full resolution): a
    smaller scale renders faster at a larger per-view error. A view in which the object would be
    too small at this scale renders larger: a far table at the smallest scale at which it is
    large enough, a chair at full resolution."""
    table_motion_render_period: float = bounded(1.0, 0.0, 600.0, unit="s")
    """A moving table gets a motion view at most once per this long (tables move only when
    carried, and the track of a carried table moves with its carriers between renders); a
    chair, pushed by the robot alone, gets one at every object update, s (0: every update)."""
    object_max_views_per_update: int = bounded(1, 0, 100)
    """At most this many motion-triggered object views per object update, least recently
    rendered first (0: all that are due); bounds the rendering cost while people move furniture."""


@dataclass
class BaselineConfig:
    """The baseline without anticipation: the person enters the table and its end on a touchscreen."""

    touchscreen_delay: float = bounded(8.0, 0.0, 600.0, unit="s")
    """Time for the person to walk to the robot and enter table and side on the touchscreen, s."""


@dataclass
class SafetyConfig:
    """Faults: stale state, stalled ticks."""

    stale_state_timeout: float = bounded(0.5, 0.01, 60.0, unit="s")
    """No fresh pose for this long: zero velocity, s."""
    tick_stall_timeout: float = bounded(0.5, 0.01, 60.0, unit="s")
    """No tick for this long: the base stops, s."""
    min_person_clearance: float = bounded(0.5, 0.0, 5.0, unit="m")
    """Clearance the navigation keeps to people, m."""


@dataclass
class SeparationConfig:
    """The speed-and-separation guard on every base velocity (ISO/TS 15066;
    :mod:`anticipate.robot.separation`, ``docs/architecture.md``).

    The protective separation toward a person is
    ``S_p(v_r) = v_h (T_r + T_s) + v_r T_r + B(v_r) + C + Z_d + Z_r`` with ``T_r`` one tree tick
    (``1 / tree.tick_rate``) plus :attr:`backend_delay`, ``T_s = v_r / a`` and
    ``B = v_r^2 / (2 a)`` from the base's deceleration ``a = robot.max_lin_acc`` (the limit the
    base controller brakes at), ``C`` :attr:`intrusion_distance`, ``Z_d`` and ``Z_r`` the track's
    and the localization's position uncertainty.
    """

    enabled: bool = True
    """Apply the guard (off only for experiments that measure what it changes)."""
    unknown_person_speed: float = bounded(1.6, 0.0, 10.0, unit="m/s")
    """v_h of a track without a finite velocity, m/s (ISO 13855's walking speed, the value
    ISO/TS 15066 uses when the speed is not measured)."""
    backend_delay: float = bounded(0.1, 0.0, 5.0, unit="s")
    """T_r beyond one tick: the backend's re-send period (20 Hz over ROS 2), transport and the
    base controller's cycle, s."""
    intrusion_distance: float = bounded(0.2, 0.0, 2.0, unit="m")
    """C: how far a body part reaches beyond its nearest keypoint (a hand beyond its wrist), m."""
    track_sigma_z: float = bounded(2.0, 0.0, 10.0)
    """Z_d = this many standard deviations of the track's position (largest axis on the ground)."""
    localization_sigma_z: float = bounded(2.0, 0.0, 10.0)
    """Z_r = this many standard deviations of the robot's position estimate."""
    resume_margin: float = bounded(0.1, 0.0, 2.0, unit="m")
    """Hysteresis: after a stop the base resumes only once every person is this much farther
    than S_p(0) (a track's noise would otherwise toggle stop and go), m."""
    exempt_co_carrier: bool = True
    """While co-carrying, the co-carrier's track is exempt (its hands are on the table: that
    contact is the task); nobody else is."""


@dataclass
class TreeConfig:
    """Behavior-tree runner."""

    tick_rate: float = bounded(20.0, 1.0, 200.0, unit="Hz")
    """Ticks per second of the mission tree."""
    person_wait_timeout: float = bounded(60.0, 0.0, 3600.0, unit="s")
    """Waiting for a person who left: give up after this long, s."""
    goal_update_distance: float = bounded(0.05, 0.0, 5.0, unit="m")
    """A running navigation gets the new goal when the goal key moved more than this, m."""
    goal_update_yaw: float = bounded(math.radians(3.0), 0.0, math.pi, unit="rad")
    """... or turned more than this, rad."""
    nav_recovery_wait: float = bounded(2.0, 0.0, 600.0, unit="s")
    """Navigation recovery: stand still this long (cost map marks expire) before retrying, s."""
    stale_state_abort: float = bounded(10.0, 0.0, 3600.0, unit="s")
    """The safety guard holds the mission while the state is stale; after this long it fails, s."""
    perception_timeout: float = bounded(3.0, 0.0, 600.0, unit="s")
    """Onboard perception that finds nothing for this long fails with ``object_not_perceived``, s."""
    align_max_time: float = bounded(10.0, 0.0, 600.0, unit="s")
    """Re-aligning the base to the perceived object gives up after this long, s."""
    baseline_rest_time: float = bounded(2.0, 0.0, 600.0, unit="s")
    """Baseline carry: the person's hands at rest this long near a slot ends the carry, s."""
    baseline_slot_radius: float = bounded(0.5, 0.0, 10.0, unit="m")
    """Baseline carry: ... with the carried object within this distance of a slot, m."""
    look_at_period: float = bounded(1.0, 0.0, 60.0, unit="s")
    """Head look-at commands are re-sent at most this often unless the target moved 0.2 m, s."""
    task_attempts: int = bounded(2, 1, 20)
    """A table or chair task that fails is started again (from the arms stowed) up to this many
    attempts in all before its failure ends the mission."""


@dataclass
class Config:
    """Every parameter of the system, by section."""

    alg1: Alg1Config = field(default_factory=Alg1Config)
    pickup: PickupConfig = field(default_factory=PickupConfig)
    carry: CarryConfig = field(default_factory=CarryConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    chair: ChairConfig = field(default_factory=ChairConfig)
    robot: RobotLimits = field(default_factory=RobotLimits)
    nav: NavConfig = field(default_factory=NavConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    separation: SeparationConfig = field(default_factory=SeparationConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)


def apply_overrides(config: Config, overrides: Any, source: str = "overrides") -> Config:
    """A new config with ``overrides`` (a nested mapping like the YAML file) applied and validated.

    Raises:
        ConfigError: ``"<source>: <dotted.key>: <problem>"``.
    """
    return from_mapping(Config, overrides, source=source, error=ConfigError, base=config)


def load_config(path: str | Path | None = None, base: Config | None = None) -> Config:
    """``base`` (default: the defaults), overridden by the YAML file at ``path`` (if given).

    Raises:
        ConfigError: The file cannot be read, is too large or too deeply nested, is not YAML, or
            has an unknown key or a bad value.
    """
    config = base or Config()
    if path is None:
        return config
    data = load_yaml_mapping(path, error=ConfigError)
    return apply_overrides(config, data, str(path))


def config_to_dict(config: Config) -> dict:
    """The config as a nested plain dict (for reports and for writing a YAML template)."""
    return dataclasses.asdict(config)
