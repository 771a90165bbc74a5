"""One typed parameter config for every algorithm, with the paper's defaults.

The paper (``shared/seeds/000_5d8841be7ddadb00.txt``) fixes t_pred = 2 s and tau_direct = 1 m and
names the other parameters of Algorithms 1-3 without values; the defaults below for those are
ours, chosen for a TIAGo++-class robot and a 1.6 x 0.8 m table, and documented per field.

Load and override from YAML::

    cfg = load_config("my.yaml")            # defaults, then the file's values
    cfg = apply_overrides(cfg, {"alg1": {"t_pred": 3.0}})

A YAML file mirrors the dataclass tree; an unknown section or key, or a value of the wrong type,
raises :class:`ConfigError` with the file, the dotted key and what is wrong.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import yaml

from anticipate.errors import UserError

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
    "TreeConfig",
    "Config",
    "load_config",
    "apply_overrides",
    "apply_dataclass_overrides",
    "config_to_dict",
]


class ConfigError(UserError, ValueError):
    """A bad config file or override; the message names the file, the key and what is wrong."""


@dataclass
class Alg1Config:
    """Algorithm 1, anticipatory navigation cost map (paper Sec. III-C)."""

    t_pred: float = 2.0
    """Prediction horizon, s (paper: 2 s)."""
    t_step: float = 0.25
    """Prediction step, s."""
    max_range: float = 6.0
    """filter_outlier: tracks whose root is farther than this from the robot are dropped, m."""
    min_keypoint_fraction: float = 0.5
    """filter_outlier: tracks with fewer than this fraction of valid keypoints are dropped."""
    safety_margin: float = 0.3
    """Inflation radius around every predicted keypoint, m."""
    inflation_samples: int = 8
    """Points on the inflation circle around each predicted keypoint (0: centre only)."""
    ground_z: float = 0.1
    """Height of the projected points in ``base_link``, m (inside a Nav2 obstacle layer's band)."""
    covariance_inflation: bool = False
    """Beyond the paper: grow the margin with the predicted position std, r = r0 + z * sigma(dt)."""
    covariance_z: float = 2.0
    """The z of r(dt) = r0 + z * sigma(dt)."""
    max_inflation: float = 1.0
    """Upper bound of the grown margin, m."""
    stale_after: float = 1.0
    """Tracks older than this (s) relative to the scene model stamp are ignored."""
    publish_rate: float = 10.0
    """Rate of the virtual point cloud, Hz."""


@dataclass
class PickupConfig:
    """Algorithm 2, pickup pose anticipation (paper Sec. III-C)."""

    delta_grasp: float = 1.25
    """Distance from table centre to the robot base centre along the table's x-axis, m."""
    tau_p: float = 3.0
    """A person counts when within this distance of the pickup area's centre, m."""
    tau_goal: float = 0.08
    """Done when the robot is this close to the goal position, m."""
    tau_vel: float = 0.05
    """... and slower than this, m/s."""
    tau_yaw: float = math.radians(5.0)
    """... and within this yaw of the goal, rad (beyond the paper's position test)."""


@dataclass
class CarryConfig:
    """Algorithm 3, compliant carrying with goal anticipation (paper Sec. III-D)."""

    tau_ee: float = 0.03
    """End-effector displacement that counts as the person guiding, m."""
    tau_goal: float = 0.02
    """Goal reached: stop, leave compliance, place, m."""
    tau_goal_yaw: float = math.radians(1.0)
    """Yaw tolerance at the goal, rad (beyond the paper)."""
    tau_direct: float = 1.0
    """Within this distance (and hands at rest) the robot approaches directly, m (paper: 1 m)."""
    k_e_lin: float = 4.0
    """Base linear velocity per metre of end-effector displacement, 1/s."""
    k_e_rot: float = 6.0
    """Base angular velocity per metre of lateral end-effector displacement, rad/(m s)."""
    k_a_lin: float = 0.15
    """Linear velocity toward the anticipated goal per metre of distance, 1/s."""
    k_a_rot: float = 0.15
    """Angular velocity toward the goal per radian of yaw error, 1/s."""
    k_direct: float = 4.0
    """Gain of the direct approach (scales v_a up for small differences)."""
    max_lin: float = 0.5
    """Velocity limit while carrying, m/s."""
    max_rot: float = 0.5
    """Angular velocity limit while carrying, rad/s."""
    table_mass: float = 15.0
    """Payload held by gravity compensation, kg (the robot holds half: the person the rest)."""
    release_timeout: float = 3.0
    """A co-carrier that lets go: hands without load for this long stop the carry, s."""
    release_drop: float = 0.06
    """Mean downward end-effector displacement that means the partner no longer holds its end, m."""
    max_lin_acc: float = 0.6
    """Smoothing of the carry command: linear acceleration limit, m/s^2."""
    max_rot_acc: float = 1.0
    """Smoothing of the carry command: angular acceleration limit, rad/s^2."""
    look_at_height: float = 0.75
    """Height of the head's look-at point above the goal (table top), m."""
    partner_hand_distance: float = 0.5
    """A person's wrist within this of the far end edge of the carried table holds it, m."""
    partner_body_distance: float = 0.8
    """A person standing this close to the far end edge whose wrists the cameras do not see
    (hidden by the table or the robot) still holds it, m."""
    partner_done_time: float = 1.0
    """A partner's hands away from the table this long with the table at its slot: it set its
    end down (stop and place), s."""
    table_length: float = 1.6
    """Length of a carried table when perception gives no size, m."""
    approach_half_width: float = 1.6
    """Half-width of the band a carried table sweeps on its way from the pickup area to a slot
    (half its length plus the person or the robot at its end): a free slot inside another free
    slot's band is anticipated after it (``placement.fillable_slots``), m."""
    edge_offset_max_jump: float = 0.3
    """The carried table's pose from its near edge replaces the perceived centre unless they
    differ by more than this (then the edge fit is suspect), m."""


@dataclass
class GraspConfig:
    """Grasp and place: pre-grasp motion (ruckig), two-step Cartesian path (pinocchio IK)."""

    pregrasp_offset: float = 0.10
    """First Cartesian step ends this far before the grasp along the approach direction, m."""
    ik_tolerance: float = 0.005
    """IK position tolerance, m."""
    ik_max_iters: int = 200
    ik_damping: float = 1e-3
    max_joint_vel: float = 1.0
    max_joint_acc: float = 2.0
    max_joint_jerk: float = 10.0
    cartesian_speed: float = 0.10
    """Cartesian path speed, m/s."""
    grasp_retries: int = 2
    """A slipped or failed grasp is retried this many times with re-perception."""
    align_distance: float = 0.55
    """Base-to-object-edge distance the base re-aligns to before grasping, m."""
    align_tolerance: float = 0.02
    align_yaw_tolerance: float = math.radians(2.0)
    lift_height: float = 0.05
    """Lift after grasping a table, m."""
    release_lower: float = 0.02
    """Placing: the opened hands first move this far down, then back along the approach (a
    table's edge settles onto the lower fingers when they open; pulling straight back drags it), m."""


@dataclass
class ChairConfig:
    """Chair handling: the robot alone pushes or pulls the chair by its backrest."""

    standoff: float = 0.72
    """Robot base centre to chair centre while holding the backrest, m (0.55 put the backrest,
    grasped from above, out of the arms' reach; 0.65-0.8 is reachable)."""
    tau_goal: float = 0.02
    tau_goal_yaw: float = math.radians(1.5)
    k_lin: float = 1.2
    k_rot: float = 1.5
    max_lin: float = 0.3
    max_rot: float = 0.5
    fine_radius: float = 0.15
    """Final precise approach: within this distance of the goal the speed limit drops, m."""
    fine_max_lin: float = 0.08
    """Linear speed limit of the final approach, m/s."""
    min_lin: float = 0.01
    """Speed floor outside tau_goal so friction cannot stall the last millimetres, m/s."""
    reapproach_distance: float = 0.03
    """After stopping at the goal: a robot pose estimate that settles farther than this from
    the goal (it lags behind a base that turned the chair round) drives the base again, m."""
    reapproach_yaw: float = math.radians(2.0)
    """... or with a larger yaw error, rad."""
    max_reapproaches: int = 4
    """Re-approaches after stopping before the chair is judged where it stands."""
    place_tolerance: float = 0.02
    """Final check: the chair, re-perceived by the scene model once the base stopped, within this
    of its slot is placed; farther, the robot corrects its goal from that perception, m."""
    place_yaw_tolerance: float = math.radians(1.5)
    """Final check: yaw tolerance of the re-perceived chair, rad."""
    max_corrections: int = 3
    """Corrective pushes after re-perceiving the chair (it slides in the grasp while the base
    turns it); after the last one the chair is placed where it stands."""
    perception_settle: float = 0.6
    """Final check: wait for a chair estimate stamped this long after the base stopped, s."""
    perception_timeout: float = 6.0
    """Final check: without a settled estimate this long after the stop, the chair is placed
    as it stands (no correction on an unsettled estimate), s."""
    max_correction: float = 0.25
    """Final check: a re-perceived chair farther than this from its slot did not slide that far
    in the grasp (slides measured in simulation: up to about 10 cm and 5 deg, plus a robot pose
    belief up to about 10 cm off at the stop: full demo chairs ended 10-18 cm off, seen so by
    the scene model; farther, the estimate is wrong): it is placed without a correction, m."""
    max_correction_yaw: float = math.radians(8.0)
    """Final check: ... or with a larger yaw error, rad."""
    perception_agreement: float = 0.01
    """Final check: an estimate counts once two successive ones (different stamps) agree within
    this (the track's filter is still converging after the motion), m."""
    perception_yaw_agreement: float = math.radians(0.5)
    """Final check: ... and within this yaw, rad."""
    perception_fallback_spread: float = 0.04
    """Final check, no settled estimate by ``perception_timeout``: the estimates stamped after
    the stop that lie within this of their mean still locate a chair that ended farther off its
    slot than ``place_tolerance`` plus their spread (a slide in the grasp, or a robot pose belief
    off near the slot, of 10-18 cm): their mean is acted on, m."""
    perception_fallback_yaw_spread: float = math.radians(2.0)
    """Final check: ... and within this yaw of their mean, rad."""
    verify_tolerance: float = 0.04
    """After letting go and backing off, the chair seen by the sensor network (the robot no
    longer hides it, the grippers no longer hold it) farther than this from its slot is grasped
    again and corrected. A re-grasp cannot do better than the push's goal tolerance
    (``tau_goal``) plus the estimate's error, which next to a table reaches 2-3 cm (its top
    hides the seat from some views: chairs truly 1.9 cm off were seen 2.9-3.8 cm off), m."""
    verify_yaw_tolerance: float = math.radians(2.5)
    """... or with a larger yaw error (``tau_goal_yaw`` plus the estimate's yaw scatter of
    ~0.5-1 deg; at 1.5-2 deg re-grasps came for chairs truly 1.5 deg off that they could not
    improve), rad."""
    verify_max_error: float = 0.6
    """A released chair seen farther than this from its slot is not judged (the estimate, or the
    chair it names, is wrong): it is left as it stands, m."""
    verify_max_yaw_error: float = math.radians(30.0)
    """... or with a larger yaw error, rad."""
    verify_timeout: float = 5.0
    """Seconds the check waits for two agreeing estimates stamped after it started; without
    them the chair is left as it stands (unverified)."""
    max_regrasps: int = 2
    """Re-grasps to correct a chair found off its slot after the release; then it is left as it
    stands."""


@dataclass
class RobotLimits:
    """Base limits of the TIAGo++-class robot (SPEC section 7)."""

    radius: float = 0.27
    max_lin: float = 1.0
    max_rot: float = 1.0
    max_lin_acc: float = 1.0
    max_rot_acc: float = 1.5
    max_lin_jerk: float = 5.0
    max_rot_jerk: float = 8.0
    base_max_force: float = 300.0
    """Force limit of the base's planar x/y motors, N: a harder push moves the base."""
    base_max_torque: float = 100.0
    """Torque limit of the base's yaw motor, N m."""
    base_hold_slip: float = 0.02
    """A stopped base holds its pose (wheels braked in a position loop, within the same force
    limits) instead of creeping under a steady load such as a held chair; pushed farther than
    this from the held pose, it holds where it was pushed, m."""
    base_hold_slip_yaw: float = 0.035
    """The same for the heading, rad."""
    control_rate: float = 50.0
    """Rate of the backend's base controllers (navigator, watchdogs), Hz."""
    physics_rate: float = 120.0
    """Simulated physics rate of the PyBullet backend, Hz (positive and finite). The simulator's
    per-step gains, ERPs and settle counts are expressed per second, so 120 and 240 behave alike;
    at 120 a simulated second costs ~14 % less CPU than at 240 in the demo (physics ~30 % less,
    the per-step controllers called half as often); 240 remains a valid choice."""
    torso_height: float = 0.0
    """Torso lift held by default, m (0: shoulders at 0.85 m, head camera at 1.31 m)."""
    arm_position_gain: float = 0.3
    """PyBullet POSITION_CONTROL position gain of the arm joints (position mode): the share of the
    error corrected per 1/240 s (the simulator converts it per physics step)."""
    arm_velocity_gain: float = 1.0
    """PyBullet POSITION_CONTROL velocity gain of the arm joints (position mode)."""
    compliance_stiffness: float = 15.0
    """Compliance: joint stiffness of shoulder and elbow joints (1-4) about the held configuration, N m/rad."""
    compliance_wrist_stiffness: float = 6.0
    """Compliance: joint stiffness of the wrist joints (5-7), N m/rad."""
    compliance_damping: float = 2.0
    """Compliance: joint damping of shoulder and elbow joints, N m s/rad (wrist joints: a third)."""
    gripper_force: float = 60.0
    """Force limit of each finger motor, N."""
    gripper_speed: float = 0.08
    """Finger speed, m/s."""
    grasp_min_opening: float = 0.002
    """A closed finger farther than this from fully closed (with contact) holds something, m."""
    grasp_max_force: float = 400.0
    """Force limit of the grasp constraint between gripper and object, N: beyond it the object slips."""
    grasp_slip_distance: float = 0.02
    """The held object moved this far from where it was grasped: a slip, m."""
    head_camera_width: int = 640
    head_camera_height: int = 480
    head_camera_vfov_deg: float = 45.0
    """Vertical field of view of the head camera, degrees."""
    head_camera_near: float = 0.1
    head_camera_far: float = 10.0
    """Depth range of the head camera, m (beyond: invalid depth 0)."""
    head_tolerance: float = 0.02
    """Head look-at done when both joints are within this of their targets, rad."""


@dataclass
class NavConfig:
    """The robot's navigation: local cost map, global planner, local controller."""

    costmap_size: float = 6.0
    costmap_resolution: float = 0.05
    mark_expiry: float = 0.5
    """Marks from a sensor source expire after this long unless re-observed, s."""
    inflation_radius: float = 0.55
    """Cost inflation beyond the footprint, m."""
    cost_scaling: float = 6.0
    """Exponential decay of inflated cost with distance, 1/m."""
    global_resolution: float = 0.1
    replan_rate: float = 10.0
    """Local replanning rate, Hz (>= 10)."""
    goal_tolerance: float = 0.05
    goal_yaw_tolerance: float = math.radians(3.0)
    cruise_speed: float = 0.6
    """Nominal speed along the path, m/s."""
    lookahead: float = 0.8
    """Carrot distance along the path, m."""
    laser_range: float = 10.0
    laser_fov: float = math.radians(220.0)
    laser_beams: int = 440
    progress_timeout: float = 8.0
    """No progress for this long: recovery, s."""
    max_recoveries: int = 3
    recovery_wait: float = 3.0
    """The "wait" recovery stands still this long before trying again, s."""
    progress_epsilon: float = 0.1
    """Distance to go must shrink by this much to count as progress, m."""
    sim_time: float = 1.6
    """Local planner rollout horizon, s."""
    sim_dt: float = 0.1
    """Local planner rollout step, s."""
    lin_samples: int = 7
    """Velocity samples per linear axis (v_x, v_y) in the dynamic window."""
    rot_samples: int = 7
    """Angular velocity samples in the dynamic window."""
    window_time: float = 0.3
    """Dynamic window: velocities reachable within this time at the acceleration limits, s."""
    approach_distance: float = 0.4
    """Within this distance of the goal the controller drives straight to it, m."""
    w_progress: float = 2.0
    """Local planner weight of progress along the path, per m."""
    w_path: float = 1.5
    """Weight of the distance of the rollout's end from the path, per m."""
    w_obstacle: float = 1.5
    """Weight of the largest inflated cost along the rollout (0..1)."""
    w_heading: float = 0.3
    """Weight of the heading error at the rollout's end, per rad."""
    global_replan_period: float = 1.0
    """A moved goal (or a robot off its path) re-plans the global path at most this often, s."""


@dataclass
class PerceptionConfig:
    """Sensor network and onboard perception rates and filters (paper Sec. III-B)."""

    person_rate: float = 15.0
    """Person keypoint rate of the sensor network, Hz."""
    object_rate: float = 2.0
    """Object pose rate while something moves, Hz (static objects are not re-rendered)."""
    robot_rate: float = 5.0
    """External robot pose estimate rate, Hz."""
    keypoint_pixel_noise: float = 2.0
    """Std of simulated detector pixel noise, px."""
    occlusion_tolerance: float = 0.08
    """A keypoint is occluded when the depth image is this much nearer than it, m."""
    dp_epsilon_frac: float = 0.02
    """Douglas-Peucker epsilon as a fraction of the contour perimeter."""
    outlier_trans: float = 0.15
    """Per-view estimates this far from the fused median are rejected, m."""
    outlier_yaw: float = math.radians(8.0)
    icp_iters: int = 15
    track_confirm_hits: int = 3
    track_lost_after: float = 2.0
    """A track not updated for this long is dropped, s."""
    person_max_gate: float = 1.0
    """Association gate for person tracks, m."""
    odom_drift_lin: float = 0.01
    """Simulated odometry drift: std of scale error per metre travelled."""
    odom_drift_rot: float = 0.005
    """Simulated odometry yaw drift per radian turned."""
    odom_yaw_drift: float = 0.003
    """Simulated odometry yaw bias: std of the per-run heading drift per metre driven forward
    (a wheel-radius mismatch of ~0.1 % on a 0.4 m track), rad/m."""
    robot_fit_outlier_px: float = 8.0
    """A view whose RMS reprojection residual of the robot's keypoints exceeds this (and 3x the
    views' median) is dropped from the external robot pose fit, px."""
    robot_track_accel_noise: float = 0.3
    """Process noise of the external robot pose filter's position (constant velocity),
    (m/s^2)^2/Hz."""
    robot_track_yaw_accel_noise: float = 0.02
    """Process noise of the external robot pose filter's yaw, (rad/s^2)^2/Hz: the base turns
    smoothly, and a per-fit yaw std of 2-3 deg (far cameras) needs the smoothing."""
    robot_track_gate: float = 16.3
    """Chi-square (3 DoF) gate of an external robot pose fit against its filter; a fit outside
    is rejected as an outlier (16.3: 0.1 % false rejections)."""
    localization_odom_noise_lin: float = 0.03
    """Localization filter: odometry translation noise, std per metre driven (fraction)."""
    localization_odom_noise_rot: float = 0.05
    """Localization filter: odometry rotation noise, std per radian turned (fraction)."""
    localization_odom_noise_yaw_per_m: float = 0.03
    """Localization filter: odometry heading noise per metre driven, rad/m."""
    localization_time_noise_lin: float = 0.003
    """Localization filter: position random walk regardless of motion (slip, pushes), m/sqrt(s)."""
    localization_time_noise_yaw: float = 0.002
    """Localization filter: heading random walk regardless of motion, rad/sqrt(s)."""
    localization_initial_std_lin: float = 0.05
    """Localization filter: position std of the initial belief (the start pose), m."""
    localization_initial_std_yaw: float = 0.03
    """Localization filter: heading std of the initial belief, rad."""
    localization_max_step_lin: float = 0.02
    """Largest change of the robot's believed position per external correction, m: a larger
    correction is spread over the next updates, so navigation never sees a jump."""
    localization_max_step_yaw: float = math.radians(0.5)
    """Largest change of the robot's believed heading per external correction, rad."""
    localization_gate: float = 16.3
    """Chi-square (3 DoF) gate of an external fix against the localization filter."""
    localization_reset_after: int = 25
    """After this many consecutive gated-out fixes the filter re-initialises on the fix (the
    belief is lost rather than the fixes wrong)."""
    table_length: float = 1.6
    """Known tabletop length (model prior for PnP, outlier test and ICP) when the scene gives none, m."""
    table_width: float = 0.8
    """Known tabletop width, m."""
    table_height: float = 0.75
    """Known height of the tabletop's top surface above the floor, m."""
    table_top_thickness: float = 0.04
    """Tabletop slab thickness: its side faces are part of the tabletop mask, m (0: a flat top)."""
    table_height_tolerance: float = 0.02
    """The tabletop height measured from the instance's depth points replaces the known resting
    height when they differ by more than this (a carried table is lifted), m (0: always the
    known height)."""
    table_min_iou: float = 0.85
    """A table mask whose best 4-point quadrilateral has a lower IoU is rejected (merged blobs)."""
    table_max_reproj_px: float = 6.0
    """Per-view table estimates with a larger RMS corner reprojection error are rejected, px."""
    table_side_tolerance: float = 0.12
    """Relative tolerance of the measured tabletop side lengths against the known size."""
    mask_edge_offset_px: float = 0.0
    """Outward shift of an edge line fitted to a mask contour, px: 0.5 for a pixel-centre
    rasteriser (boundary pixel centres lie half a pixel inside the edge), 0 for a conservative one."""
    table_border_margin_px: int = 3
    """Mask corners this close to the image border are unreliable (the table is cut), px."""
    chair_seat_height: float = 0.45
    """Seat height of the chair model; points above it (plus a margin) are the backrest, m."""
    chair_depth: float = 0.45
    """Chair seat depth: distance from the backrest plane to the seat's front edge, m."""
    grasp_half_spacing: float = 0.2
    """The two grasp poses sit this far on either side of the edge/backrest centre, m."""
    chair_grasp_half_fraction: float = 0.25
    """Chairs: at most this fraction of the backrest's width on either side of its centre, so the
    fingers close on the panel clear of the side posts (at 0.35 a finger rubbed a post and,
    opening, turned the released chair 5 deg)."""
    grasp_inset: float = 0.03
    """Table grasp points lie this far inside the front edge, m."""
    grasp_below_top: float = 0.015
    """Table grasp points lie this far below the tabletop's top surface, m."""
    object_gate: float = 0.5
    """Association gate of object observations (across views and to tracks), m."""
    render_near_distance: float = 2.0
    """A tracked object with a person or the robot this close counts as possibly moving (the
    object tracker's process noise of a carried object), m."""
    render_contact_distance: float = 0.8
    """A person or the robot whose centre is this close to a tracked object's footprint is in
    contact with it and may carry or push it: its views are re-rendered while it moves, m."""
    render_contact_hold: float = 2.0
    """A mover in contact with an object stays in contact out to this many times
    ``render_contact_distance`` (hysteresis: the object's track may lag behind it, e.g. the robot
    pulling a chair backwards)."""
    render_moved_distance: float = 0.1
    """A person or the robot in contact with an object has moved when it travelled this far
    (plus 0.5 m per radian of the robot's turn) since a view's last render, m."""
    render_settle_period: float = 2.0
    """An object that moved is re-rendered at full resolution once the movers in contact with it
    stand still, and retried after this long (then 2, 4 and 8 times as long) until it is seen
    there or its track is dropped, s."""
    render_settle_checks: int = 2
    """Settle views of a moved object while a mover is still in contact with it (one standing at
    a set-down table may still nudge it: lowering, letting go)."""
    object_motion_render_scale: float = 0.5
    """Resolution scale of the views re-rendered while furniture moves (start-up views, views of
    unconfirmed tracks and the settle views of moved objects render at full resolution); 0.5
    renders 4x faster at about twice the per-view error (~2 cm instead of ~1 cm for a table).
    A view in which the object would be too small at this scale renders larger: a far table at
    the smallest scale at which it is large enough, a chair at full resolution."""
    table_motion_render_period: float = 1.0
    """A moving table gets a motion view at most once per this long (tables move only when
    carried, and the track of a carried table moves with its carriers between renders); a
    chair, pushed by the robot alone, gets one at every object update, s (0: every update)."""
    object_max_views_per_update: int = 1
    """At most this many motion-triggered object views per object update, least recently
    rendered first (0: all that are due); bounds the rendering cost while people move furniture."""


@dataclass
class BaselineConfig:
    """The baseline without anticipation (SPEC section 5)."""

    touchscreen_delay: float = 8.0
    """Time for the person to walk to the robot and enter table and side on the touchscreen, s."""


@dataclass
class SafetyConfig:
    """Faults: stale state, stalled ticks (SPEC section 12)."""

    stale_state_timeout: float = 0.5
    """No fresh pose for this long: zero velocity, s."""
    tick_stall_timeout: float = 0.5
    """No tick for this long: the base stops, s."""
    min_person_clearance: float = 0.5
    """Clearance the navigation keeps to people, m."""


@dataclass
class TreeConfig:
    """Behavior-tree runner."""

    tick_rate: float = 20.0
    """Ticks per second of the mission tree."""
    person_wait_timeout: float = 60.0
    """Waiting for a person who left: give up after this long, s."""
    goal_update_distance: float = 0.05
    """A running navigation gets the new goal when the goal key moved more than this, m."""
    goal_update_yaw: float = math.radians(3.0)
    """... or turned more than this, rad."""
    nav_recovery_wait: float = 2.0
    """Navigation recovery: stand still this long (cost map marks expire) before retrying, s."""
    stale_state_abort: float = 10.0
    """The safety guard holds the mission while the state is stale; after this long it fails, s."""
    perception_timeout: float = 3.0
    """Onboard perception that finds nothing for this long fails with ``object_not_perceived``, s."""
    align_max_time: float = 10.0
    """Re-aligning the base to the perceived object gives up after this long, s."""
    baseline_rest_time: float = 2.0
    """Baseline carry: the person's hands at rest this long near a slot ends the carry, s."""
    baseline_slot_radius: float = 0.5
    """Baseline carry: ... with the carried object within this distance of a slot, m."""
    look_at_period: float = 1.0
    """Head look-at commands are re-sent at most this often unless the target moved 0.2 m, s."""
    task_attempts: int = 2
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
    tree: TreeConfig = field(default_factory=TreeConfig)


def _coerce(value: Any, hint: Any, where: str, source: str) -> Any:
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{source}: {where}: expected true or false, got {value!r}")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: {where}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: {where}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{source}: {where}: must be finite, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{source}: {where}: expected a non-empty string, got {value!r}")
        return value
    origin = get_origin(hint)
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{source}: {where}: expected a list, got {value!r}")
        (item,) = get_args(hint)
        return [_coerce(v, item, f"{where}[{i}]", source) for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: {where}: expected a mapping, got {value!r}")
        _, item = get_args(hint)
        return {str(k): _coerce(v, item, f"{where}.{k}", source) for k, v in value.items()}
    return value


def apply_dataclass_overrides(obj: Any, data: Any, source: str, prefix: str = "") -> Any:
    """A copy of the dataclass ``obj`` with the nested mapping ``data`` applied, type-checked.

    Shared by this config and :mod:`anticipate.robot.ros2.config`. Unknown keys and values of the
    wrong type raise :class:`ConfigError` naming ``source``, the dotted key and the problem.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {prefix or 'top level'}: expected a mapping, got {type(data).__name__}")
    hints = get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}
    changes = {}
    for key, value in data.items():
        where = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            known = ", ".join(sorted(names))
            raise ConfigError(f"{source}: {where}: unknown key (known: {known})")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            changes[key] = apply_dataclass_overrides(current, value, source, where)
        else:
            changes[key] = _coerce(value, hints[key], where, source)
    return dataclasses.replace(obj, **changes)


def apply_overrides(config: Config, overrides: dict, source: str = "overrides") -> Config:
    """A new config with ``overrides`` (a nested mapping like the YAML file) applied."""
    return apply_dataclass_overrides(config, overrides, source)


def load_config(path: str | Path | None = None, base: Config | None = None) -> Config:
    """Defaults, overridden by the YAML file at ``path`` (if given)."""
    config = base or Config()
    if path is None:
        return config
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    return apply_overrides(config, data, str(path))


def config_to_dict(config: Config) -> dict:
    """The config as a nested plain dict (for reports and for writing a YAML template)."""
    return dataclasses.asdict(config)
