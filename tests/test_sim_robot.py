"""Tests of anticipate.sim.robot.SimRobot and its parts on a plain PyBullet client (plane + boxes)."""

import math

import numpy as np
import pybullet as p
import pytest

from anticipate.config import Config, apply_overrides
from anticipate.control.trajectory import JointTrajectory, MotionLimits
from anticipate.sim.grippers import FINGER_OPEN_POSITION, OPEN_TOLERANCE
from anticipate.sim.physics_rate import physics_dt, step_fraction
from anticipate.sim.robot import SimRobot
from anticipate.sim.robot_arms import ArmMotion
from anticipate.sim.world import CONSTRAINT_ERP, CONTACT_ERP, FRICTION_ERP, SOLVER_ITERATIONS

DT = physics_dt(Config())
# Grasp frame: approach (z) along base_link +x, opening (y) vertical, x = y cross z = base +y.
FORWARD_VERTICAL_OPENING = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


class Rig:
    def __init__(self, config=None, start=(0.0, 0.0, 0.0), model="tiago", dt=None):
        self.client = p.connect(p.DIRECT)
        self.dt = DT if dt is None else dt
        cid = {"physicsClientId": self.client}
        p.setGravity(0, 0, -9.81, **cid)
        p.setTimeStep(self.dt, **cid)
        # as SimWorld does
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS,
                                    erp=step_fraction(CONSTRAINT_ERP, self.dt),
                                    contactERP=step_fraction(CONTACT_ERP, self.dt),
                                    frictionERP=step_fraction(FRICTION_ERP, self.dt), **cid)
        self.plane = p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE, **cid), **cid)
        self.labels = {}
        self.robot = SimRobot(self.client, model, start, config or Config(), rng=np.random.default_rng(0),
                              label_fn=lambda body, link: self.labels.get(body), dt=self.dt)
        self.hooks = []

    def box(self, half, pos, mass=0.0, label=None):
        cid = {"physicsClientId": self.client}
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, **cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.6, 0.4, 0.2, 1], **cid)
        body = p.createMultiBody(mass, col, vis, basePosition=pos, **cid)
        if label:
            self.labels[body] = label
        return body

    def run(self, seconds):
        for _ in range(int(round(seconds / self.dt))):
            for h in self.hooks:
                h()
            self.robot.step(self.dt)
            p.stepSimulation(physicsClientId=self.client)

    def close(self):
        p.disconnect(self.client)


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_base_follows_velocity_command_and_clips(rig):
    robot = rig.robot
    cmd = robot.set_base_velocity(0.6, 0.3, 0.4)
    assert np.allclose(cmd, [0.6, 0.3, 0.4])
    rig.run(1.5)
    v = robot.measured_velocity()
    assert np.allclose(v, [0.6, 0.3, 0.4], rtol=0.05, atol=0.01)
    clipped = robot.set_base_velocity(3.0, 4.0, -5.0)
    assert math.hypot(clipped[0], clipped[1]) == pytest.approx(1.0)
    assert clipped[2] == pytest.approx(-1.0)
    assert clipped[1] / clipped[0] == pytest.approx(4.0 / 3.0)
    rig.run(2.0)
    v = robot.measured_velocity()
    assert np.allclose(v, clipped, rtol=0.05, atol=0.02)
    assert np.allclose(robot.set_base_velocity(np.nan, 0.0, 0.0), 0.0)


def test_base_acceleration_is_limited(rig):
    robot = rig.robot
    robot.set_base_velocity(1.0, 0.0, 0.0)
    rig.run(0.25)
    # 1 m/s^2 for 0.25 s: about 0.25 m/s, certainly not the full command.
    assert 0.15 < robot.measured_velocity()[0] < 0.35


def test_odometry_drifts_and_correction_sets_the_believed_pose():
    config = apply_overrides(Config(), {"perception": {"odom_drift_lin": 0.05}})
    rig = Rig(config)
    try:
        robot = rig.robot
        robot.set_base_velocity(0.8, 0.0, 0.0)
        rig.run(4.0)
        robot.set_base_velocity(0.0, 0.0, 0.0)
        rig.run(1.5)
        truth, believed = robot.ground_truth_pose(), robot.estimated_pose()
        err = np.linalg.norm(truth[:2] - believed[:2])
        travelled = np.linalg.norm(truth[:2])
        assert travelled > 2.0
        assert 0.0 < err < 0.25 * travelled
        robot.correct_localization(truth)
        assert np.allclose(robot.estimated_pose(), truth, atol=1e-9)
        robot.set_base_velocity(0.0, 0.5, 0.0)
        rig.run(1.0)
        # After the correction only the new motion's drift remains.
        assert np.linalg.norm(robot.estimated_pose()[:2] - robot.ground_truth_pose()[:2]) < 0.05
    finally:
        rig.close()


def test_arm_reaches_a_joint_target(rig):
    robot = rig.robot
    names = robot.arm_joints["left"] + robot.arm_joints["right"]
    start = [robot.joint_positions()[n] for n in names]
    goal = [0.4, 0.8, 0.2, -1.2, 0.3, 0.4, -0.5, -0.4, 0.8, -0.2, -1.2, -0.3, 0.4, 0.5]
    traj = JointTrajectory(names, start, goal, MotionLimits(1.0, 2.0, 10.0))
    motion = robot.start_motion(ArmMotion(traj, robot.time))
    rig.run(traj.duration + 1.0)
    assert motion.state == "succeeded"
    now = robot.joint_positions()
    assert np.allclose([now[n] for n in names], goal, atol=0.01)


def test_laser_sees_a_box_at_the_right_range(rig):
    rig.box([0.2, 0.2, 0.4], [3.0, 0.0, 0.4])
    rig.box([0.2, 0.2, 0.4], [0.2, -2.0, 0.4])
    scan = rig.robot.laser_scan()
    angles = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
    ahead = np.argmin(np.abs(angles))
    assert scan.ranges[ahead] == pytest.approx(2.8 - scan.origin[0], abs=0.01)
    right = np.argmin(np.abs(angles + math.pi / 2))
    assert scan.ranges[right] == pytest.approx(1.8, abs=0.01)  # the box right of the laser
    # Nothing of the robot itself: no return closer than its footprint.
    assert np.all(scan.ranges[np.isfinite(scan.ranges)] > rig.robot.footprint_radius - scan.origin[0] - 0.05)
    assert np.sum(np.isfinite(scan.ranges)) < len(scan.ranges)  # open space elsewhere
    pts = scan.points()
    assert np.any(np.linalg.norm(pts - [2.8, 0.0], axis=1) < 0.02)


def test_head_look_at_and_segmentation(rig):
    box = rig.box([0.3, 0.3, 0.3], [2.5, -1.2, 0.3], label=("table", "box_1"))
    robot = rig.robot
    robot.look_at_base([2.5, -1.2, 0.3])
    rig.run(1.5)
    assert robot.head_error() < 0.02
    cam = robot.camera_pose_base()
    ray = np.array([2.5, -1.2, 0.3]) - cam[:3, 3]
    # The optical axis (z) points at the target.
    assert np.degrees(np.arccos(cam[:3, 2] @ ray / np.linalg.norm(ray))) < 1.0
    assert 1.25 < cam[2, 3] < 1.6
    frame = robot.render_head_camera()
    assert frame.frame_id == "base_link" and frame.rgb.shape == (480, 640, 3)
    ids = [k for k, v in frame.instance_labels.items() if v == ("table", "box_1")]
    assert ids
    mask = frame.segmentation == ids[0]
    assert mask.sum() > 1000
    rows, cols = np.nonzero(mask)
    # Centred in the image, at the right depth.
    assert abs(cols.mean() - 320) < 40 and abs(rows.mean() - 240) < 40
    depth = np.median(frame.depth[mask])
    assert 2.0 < depth < np.linalg.norm(ray)
    assert box in rig.labels


def _grasp_plate(rig, plate_mass=2.0):
    """Both grippers closed on a horizontal bar (its weight acts at the grasp line, as the point
    payload of the gravity compensation assumes); returns the bar's body."""
    robot = rig.robot
    q = {}
    for arm, y in (("left", 0.22), ("right", -0.22)):
        target = np.eye(4)
        target[:3, :3] = FORWARD_VERTICAL_OPENING
        target[:3, 3] = [0.55, y, 0.85]
        kin = robot.kinematics[arm]
        sol, ok, _ = kin.ik(target, robot.arm_positions(arm), torso=robot.torso_position())
        assert ok
        q.update(dict(zip(robot.arm_joints[arm], sol, strict=True)))
    robot.reset_joints(q)
    rig.run(0.3)
    plate = rig.box([0.05, 0.4, 0.015], [0.56, 0.0, 0.85], mass=plate_mass)
    hold = p.createConstraint(plate, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], [0.56, 0.0, 0.85],
                              physicsClientId=rig.client)
    for arm in robot.arms:
        robot.set_gripper(arm, True)
    rig.run(1.0)
    assert robot.grasp_detected("left") and robot.grasp_detected("right")
    assert robot.grasped_body("left") == plate
    p.removeConstraint(hold, physicsClientId=rig.client)
    rig.run(0.5)
    return plate


def _push(rig, plate, force, seconds):
    before = {a: rig.robot.ee_pose(a)[:3, 3] for a in rig.robot.arms}

    def hook():
        pos, _ = p.getBasePositionAndOrientation(plate, physicsClientId=rig.client)
        p.applyExternalForce(plate, -1, force, pos, p.WORLD_FRAME, physicsClientId=rig.client)

    rig.hooks.append(hook)
    rig.run(seconds)
    rig.hooks.remove(hook)
    return max(np.linalg.norm(rig.robot.ee_pose(a)[:3, 3] - before[a]) for a in rig.robot.arms)


def test_compliance_lets_an_external_pull_displace_the_end_effectors(rig):
    robot = rig.robot
    plate = _grasp_plate(rig)
    stiff = _push(rig, plate, [50.0, 0.0, 0.0], 1.0)
    assert stiff < 0.01
    assert robot.grasp_detected("left") and robot.grasp_detected("right")
    robot.set_compliance(True, payload_kg=2.0)
    assert robot.compliant
    z_grasp = robot.ee_pose("left")[2, 3]
    rig.run(0.5)
    z_before = robot.ee_pose("left")[2, 3]
    assert abs(z_before - z_grasp) < 0.02  # the switch to torque mode does not drop the load
    compliant = _push(rig, plate, [50.0, 0.0, 0.0], 1.0)
    assert compliant > 0.05
    # Gravity compensation holds the payload: it does not sag much while being pulled forward.
    assert abs(robot.ee_pose("left")[2, 3] - z_before) < 0.05
    assert robot.grasp_detected("left") and robot.grasp_detected("right")
    robot.set_compliance(False)
    assert not robot.compliant
    held = robot.ee_pose("left")[:3, 3]
    rig.run(0.5)
    assert np.linalg.norm(robot.ee_pose("left")[:3, 3] - held) < 0.02


def test_grasp_slip_is_detected_and_reported():
    config = apply_overrides(Config(), {"robot": {"grasp_max_force": 30.0}})
    rig = Rig(config)
    try:
        plate = _grasp_plate(rig, plate_mass=1.0)
        robot = rig.robot
        _push(rig, plate, [0.0, 0.0, -400.0], 0.5)
        assert not robot.grasp_detected("left") or not robot.grasp_detected("right")
        assert robot.grasp_slipped("left") or robot.grasp_slipped("right")
        robot.set_gripper("left", False)
        assert not robot.grasp_slipped("left") and not robot.grasp_detected("left")
    finally:
        rig.close()


def test_empty_gripper_closes_without_a_grasp(rig):
    robot = rig.robot
    robot.set_gripper("right", True)
    rig.run(1.0)
    assert robot.gripper_settled("right")
    assert not robot.grasp_detected("right")
    assert robot.gripper_opening("right") < 0.005


def test_hsr_model_loads_and_drives():
    rig = Rig(model="hsr", start=(1.0, 2.0, 0.5))
    try:
        robot = rig.robot
        assert robot.arms == ("right",) and robot.footprint_radius == pytest.approx(0.22)
        assert np.allclose(robot.ground_truth_pose(), [1.0, 2.0, 0.5])
        robot.set_base_velocity(0.3, 0.0, 0.0)
        rig.run(1.5)
        assert robot.measured_velocity()[0] == pytest.approx(0.3, rel=0.05)
        scan = robot.laser_scan()
        assert len(scan.ranges) == Config().nav.laser_beams
    finally:
        rig.close()


def test_unknown_model_raises_value_error():
    client = p.connect(p.DIRECT)
    try:
        with pytest.raises(ValueError):
            SimRobot(client, "r2d2")
    finally:
        p.disconnect(client)


def test_base_yields_to_a_push_beyond_its_force_limit(rig):
    robot = rig.robot
    base_link = robot.link_index["base_link"]
    rig.run(0.2)

    def pushed(force):
        start = robot.ground_truth_pose()

        def hook():
            p.applyExternalForce(robot.body, base_link, [0.0, force, 0.0], [0.0, 0.0, 0.15], p.LINK_FRAME,
                                 physicsClientId=rig.client)

        rig.hooks.append(hook)
        rig.run(0.5)
        rig.hooks.remove(hook)
        return np.linalg.norm(robot.ground_truth_pose()[:2] - start[:2])

    assert pushed(100.0) < 0.01  # below base_max_force: the velocity motors hold
    assert pushed(900.0) > 0.05  # far beyond it: the base gives way


def _arm_and_gripper_timeline(dt):
    """Joint error of a step target after 0.05 / 0.1 / 0.2 s, and when an empty gripper settles."""
    rig = Rig(dt=dt)
    try:
        robot = rig.robot
        names = robot.arm_joints["left"][:2]
        start = np.array([robot.joint_positions()[n] for n in names])
        goal = start + np.array([0.2, -0.2])
        robot.set_joint_targets(names, goal.tolist())
        robot.set_gripper("right", True)
        errors, settled_at = [], None
        for t_end in (0.05, 0.1, 0.2, 1.0):
            while robot.time < t_end - 1e-9:
                rig.run(dt)
                if settled_at is None and robot.gripper_settled("right"):
                    settled_at = robot.time
            now = robot.joint_positions()
            errors.append(float(np.max(np.abs([now[n] - g for n, g in zip(names, goal, strict=True)]))))
        return np.array(errors[:3]), settled_at
    finally:
        rig.close()


def test_position_gains_and_gripper_settling_are_alike_at_120_and_240_hz():
    err_240, settled_240 = _arm_and_gripper_timeline(1.0 / 240.0)
    err_120, settled_120 = _arm_and_gripper_timeline(1.0 / 120.0)
    assert err_240[-1] < 0.5 * err_240[0]  # the arm converges
    # the error decays per second, not per step: alike at both rates (it would lag ~2x at 120
    # Hz with the 240 Hz per-step gain)
    assert np.allclose(err_120, err_240, rtol=0.25, atol=2e-3)
    assert settled_240 is not None and settled_120 is not None
    assert abs(settled_120 - settled_240) < 0.03


def test_compliance_takes_over_the_urdf_joint_damping_and_gives_it_back(rig, monkeypatch):
    """While compliant, PyBullet's own (explicit) joint damping of the arms is off and the
    compliance's capped damping includes it: on top of the caps it made the shoulder's light
    coupled mode diverge at 120 Hz."""
    robot = rig.robot
    names = [n for a in robot.arms for n in robot.arm_joints[a]]
    urdf = {n: robot.joint_damping[n] for n in names}
    assert max(urdf.values()) > 0.0
    set_to = {}
    real = p.changeDynamics

    def spy(body, link, **kw):
        if body == robot.body and "jointDamping" in kw:
            set_to[link] = kw["jointDamping"]
        return real(body, link, **kw)

    monkeypatch.setattr(p, "changeDynamics", spy)
    robot.set_compliance(True)
    rig.run(0.2)
    assert set_to == {robot.joint_index[n]: 0.0 for n in names}
    shoulder = robot.compliance.joint_names.index(robot.arm_joints["left"][1])  # its cap does not bind
    assert robot.compliance.gains is not None
    assert robot.compliance.gains[1][shoulder] == pytest.approx(
        Config().robot.compliance_damping + urdf[robot.arm_joints["left"][1]])
    robot.set_compliance(False)
    assert set_to == {robot.joint_index[n]: urdf[n] for n in names}


def test_an_open_gripper_settles_though_a_released_edge_makes_its_finger_jitter(rig):
    """The edge of a released table resting on a finger pushes it a little past its open
    position and the contact makes it jitter there (the finger's speed stayed ~3 cm/s for over
    3 s: the release timed out with the table on its slot). Open is open: it settles."""
    robot = rig.robot
    robot.set_gripper("left", True)
    rig.run(1.0)
    robot.set_gripper("left", False)
    finger = robot.joint_index["gripper_left_left_finger_joint"]
    kick = [0]

    def jitter():  # a finger at (or past) its open position pushed outward at 3 cm/s
        q = p.getJointState(robot.body, finger, physicsClientId=rig.client)[0]
        if q >= FINGER_OPEN_POSITION - 1e-3:
            kick[0] += 1
            p.resetJointState(robot.body, finger, q, targetVelocity=0.03, physicsClientId=rig.client)

    rig.hooks.append(jitter)
    rig.run(2.0)
    assert kick[0] > 1.0 / rig.dt  # it jittered for the last second at least
    assert robot.gripper_opening("left") >= 2 * FINGER_OPEN_POSITION - OPEN_TOLERANCE
    assert robot.gripper_settled("left")
