"""``anticipate sim-bridge`` + the ROS 2 backend over real DDS on loopback (domains 81, 83, 89).

A bridge subprocess serves a small simulated lab (one chair, no people); the test drives it through
:class:`~anticipate.robot.ros2.backend.Ros2Robot` (simulated time from ``/clock``): navigation through
the ``NavigateToPose`` action to the lab's cost-map navigator, arm / gripper / head trajectories
through the controllers' ``FollowJointTrajectory`` actions and the compliance service;
``anticipate run --backend ros2`` runs the one-chair mission through the bridge and must place the
chair as the same mission does in process, writing the demo's ``report.json`` keys; a second
bridge (domain 83) serves one table with the simulated co-carrier, and the table mission over ROS
(grasp, compliant carry with the person, placing), started at a fixed simulated instant, must
place it and keep its clearance to the person within 10 % of the same mission in process from
that instant;
``run`` without a robot exits 2 naming the topic and never commands the base. The pure parts
(trajectory playback, ground truth codec, report builder, layout files) are tested without DDS.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from _ros_env import EVENT_TIMEOUT
from _ros_procs import PYTHON, ROOT, start_bridge, start_run, stop_bridge, subprocess_env
from _ros_scenarios import room

DOMAIN_ID = 81
TABLE_DOMAIN_ID = 83
EMPTY_DOMAIN_ID = 89


SCENARIO = room("One chair, one chair slot, two cameras, no people (sim-bridge test).",
                 "bridge_test", 9.0, 6.0) + """\
cameras:
  - {name: cam_1, position: [0.3, 0.3, 2.5], look_at: [4.5, 3.0, 0.3], fov: 70}
  - {name: cam_2, position: [8.7, 5.7, 2.5], look_at: [4.5, 3.0, 0.3], fov: 70}
robot:
  model: tiago
  start: [4.5, 3.0, 3.14159265]
furniture:
  - {id: chair_1, class: chair, pose: [2.0, 3.0, 0.0]}
areas:
  chair_pickup: [[1.0, 2.0], [3.0, 2.0], [3.0, 4.0], [1.0, 4.0]]
  layout: [[5.5, 2.0], [8.0, 2.0], [8.0, 4.0], [5.5, 4.0]]
slots:
  - {id: slot_c1, class: chair, pose: [6.5, 3.0, 0.0]}
"""


TABLE_SCENARIO = room("One table with the co-carrier, one table slot 2.5 m away, three cameras "
                       "(sim-bridge test).", "bridge_table_test", 8.0, 6.0) + """\
cameras:
  - {name: cam_1, position: [0.3, 0.3, 2.5], look_at: [3.5, 3.0, 0.3], fov: 70}
  - {name: cam_2, position: [0.3, 5.7, 2.5], look_at: [3.5, 3.0, 0.3], fov: 70}
  - {name: cam_3, position: [7.7, 3.0, 2.5], look_at: [4.0, 3.0, 0.3], fov: 70}
robot:
  model: tiago
  start: [3.5, 4.6, -1.57079633]
furniture:
  - {id: table_1, class: table, pose: [2.3, 3.0, 0.0]}
areas:
  table_pickup: [[1.0, 2.0], [3.6, 2.0], [3.6, 4.0], [1.0, 4.0]]
  layout: [[4.2, 2.0], [7.2, 2.0], [7.2, 4.0], [4.2, 4.0]]
slots:
  - {id: slot_t1, class: table, pose: [5.0, 3.0, 0.0]}
people:
  - id: operator
    role: co-carrier
    start: [0.8, 3.0, 0.0]
    params: {p_switch: 0.0, hesitation_rate: 0.0}  # steady: no change of mind, no hesitation
"""


# ---- pure parts ---------------------------------------------------------------------------
def test_playback_trajectory_interpolates_from_the_current_position():
    from anticipate.sim.ros2.playback import PlaybackTrajectory

    traj = PlaybackTrajectory(["a", "b"], np.array([0.0, 1.0]), np.array([[1.0, 1.0], [2.0, 0.0]]),
                              np.array([1.0, 2.0]))
    assert traj.duration == pytest.approx(2.0)
    q, qd = traj.sample(0.5)
    np.testing.assert_allclose(q, [0.5, 1.0])
    np.testing.assert_allclose(qd, [1.0, 0.0])
    q, qd = traj.sample(1.5)
    np.testing.assert_allclose(q, [1.5, 0.5])
    np.testing.assert_allclose(qd, [1.0, -1.0])
    q, qd = traj.sample(5.0)
    np.testing.assert_allclose(q, [2.0, 0.0])
    np.testing.assert_allclose(qd, [0.0, 0.0])
    with pytest.raises(ValueError):
        PlaybackTrajectory(["a"], np.zeros(1), np.zeros((2, 1)), np.array([1.0]))


def test_sim_time_spin_raises_when_the_clock_stops():
    """A simulator that died leaves /clock frozen: the runner's spin names it instead of hanging."""
    from anticipate.app.commands.run import sim_time_spin
    from anticipate.robot.ros2.backend import Ros2TimeoutError

    clock = {"t": 10.0, "advancing": True}

    def original(duration: float) -> None:
        time.sleep(duration)
        if clock["advancing"]:
            clock["t"] += duration

    fake = SimpleNamespace(now=lambda: clock["t"], spin=original)
    spin = sim_time_spin(fake, wall_factor=2.0, poll=0.01, clock_timeout=0.3)
    spin(0.05)
    assert clock["t"] >= 10.05 - 1e-6  # within the spin's tolerance of integer-ns clock stamps
    clock["advancing"] = False
    with pytest.raises(Ros2TimeoutError, match="/clock has not advanced"):
        for _ in range(100):
            spin(0.05)


def test_ground_truth_codec_rejects_bad_messages():
    from anticipate.sim.ros2.ground_truth import parse_ground_truth

    good = {"stamp": 1.0, "robot": {"pose": [1, 2, 0.5], "radius": 0.27},
            "objects": [{"id": "chair_1", "class": "chair", "pose": [1, 1, 0]}],
            "persons": [{"id": 1, "keypoints": [[0, 0, 1], [1, 1, 1]]}, {"id": 2, "keypoints": []}]}
    assert parse_ground_truth(json.dumps(good))["objects"][0]["id"] == "chair_1"
    assert parse_ground_truth("not json") is None
    assert parse_ground_truth(json.dumps({**good, "robot": {"pose": [1, 2]}})) is None
    assert parse_ground_truth(json.dumps({**good, "robot": {"pose": [1, "x", 0]}})) is None
    assert parse_ground_truth(json.dumps({k: v for k, v in good.items() if k != "objects"})) is None
    bad_kp = {**good, "persons": [{"id": 1, "keypoints": [[0, 0]]}]}
    assert parse_ground_truth(json.dumps(bad_kp)) is None


def test_report_uses_ground_truth_symmetry_and_nulls():
    from anticipate.app.report import REPORT_KEYS, GroundTruthRecorder, build_report
    from anticipate.app.runner import RunResult
    from anticipate.scene import Layout, ObjectClass, Slot

    layout = Layout([Slot("T1", ObjectClass.TABLE, 5.0, 5.0, 0.0),
                     Slot("C1", ObjectClass.CHAIR, 2.0, 2.0, 0.0)])
    placements = [{"id": "T1", "object": "table_1", "class": "table", "trans_error_m": 0.01,
                   "yaw_error_deg": 1.0, "time": 10.0},
                  {"id": "C1", "object": "chair_1", "class": "chair", "trans_error_m": float("nan"),
                   "yaw_error_deg": float("nan"), "time": 20.0}]
    result = RunResult("success", None, 100, 40.0, 8.0, placements)
    truth = {"table_1": [5.03, 5.04, math.pi - 0.02], "chair_1": [2.0, 2.1, math.pi]}
    recorder = GroundTruthRecorder(0.3)
    for t, x in ((0.0, 0.0), (1.0, 0.5)):
        recorder.update({"stamp": t, "robot": {"pose": [x, 0.0, 0.0], "radius": 0.27},
                         "objects": [], "persons": [{"id": 1, "keypoints": [[1.0, 0.0, 1.0]]},
                                                    {"id": 2, "keypoints": []}]})
    report = build_report(result, None, slots=layout, ground_truth=truth,
                          clearance=recorder.clearance, sim_time=recorder.sim_elapsed())
    assert set(REPORT_KEYS) <= set(report)
    assert report["tables_placed"] == 1 and report["chairs_placed"] == 1
    table, chair = report["placements"]
    assert table["trans_error_m"] == pytest.approx(0.05, abs=1e-4)
    assert table["yaw_error_deg"] == pytest.approx(math.degrees(0.02), abs=0.01)  # 180 deg symmetry
    assert chair["yaw_error_deg"] == pytest.approx(180.0, abs=0.01)  # chairs have none
    assert chair["estimated_trans_error_m"] is None  # NaN -> null
    assert report["min_clearance_m"] == pytest.approx(0.5 - 0.3)
    assert report["collisions"] == 0
    assert report["sim_time_s"] == pytest.approx(1.0) and report["rtf"] == pytest.approx(1.0 / 8.0)
    blind = build_report(result, None, slots=layout)
    assert blind["placements"][0]["trans_error_m"] is None and blind["min_clearance_m"] is None
    assert blind["ground_truth"] is False and blind["rtf"] == pytest.approx(5.0)


def test_write_report_is_strict_json(tmp_path):
    from anticipate.app.report import write_report
    from anticipate.errors import UserError

    path = write_report(tmp_path / "a" / "report.json", {"x": float("inf"), "y": np.float32(1.5),
                                                         "z": [np.int64(3)]})
    assert json.loads(path.read_text()) == {"x": None, "y": 1.5, "z": [3]}
    (tmp_path / "file").write_text("")
    with pytest.raises(UserError):
        write_report(tmp_path / "file" / "report.json", {})


def test_layout_file_errors_name_the_key(tmp_path):
    from anticipate.errors import UserError
    from anticipate.scenario import load_layout_file

    good = tmp_path / "layout.yaml"
    good.write_text("slots:\n  - {id: s1, class: table, pose: [1, 2, 0]}\n"
                    "areas:\n  table_pickup: [[0, 0], [1, 0], [1, 1]]\n")
    layout, areas = load_layout_file(good)
    assert [s.slot_id for s in layout.slots] == ["s1"] and "table_pickup" in areas
    bad = tmp_path / "bad.yaml"
    bad.write_text("slots:\n  - {id: s1, class: sofa, pose: [1, 2, 0]}\n")
    with pytest.raises(UserError, match=r"bad.yaml: slots\[0\].class"):
        load_layout_file(bad)
    with pytest.raises(UserError, match="cannot read"):
        load_layout_file(tmp_path / "missing.yaml")


def test_bridge_commands_in_process(tmp_path):
    """The bridge's command handlers on a real lab (no peer): trajectories, grippers, stale
    commands, unknown joints, compliance and the published ground truth."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from geometry_msgs.msg import TwistStamped

    from anticipate.config import Config
    from anticipate.robot.ros2.messages import make_pose_stamped, make_twist
    from anticipate.sim.lab import build_lab
    from anticipate.sim.ros2.bridge import SimBridge
    from anticipate.sim.ros2.ground_truth import ground_truth_message, parse_ground_truth

    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO)
    with build_lab(str(path), Config()) as lab:
        bridge = SimBridge(lab, domain_id=EMPTY_DOMAIN_ID - 1, report_every=0, log=None, rtf_limit=0,
                           sim_clock=True, camera_rate=0)
        try:
            sim = lab.robot.robot
            names = sim.arm_joints["right"]
            q0 = np.array([sim.joint_positions()[n] for n in names])
            bridge.actuation.on_trajectory("/arm_right_controller/joint_trajectory", names,
                                  (q0 + 0.2)[None], np.array([1.0]))
            bridge.actuation.on_trajectory("/arm_right_controller/joint_trajectory", ["no_such_joint"],
                                  np.zeros((1, 1)), np.array([1.0]))
            bridge.actuation.on_trajectory("/arm_right_controller/joint_trajectory", ["base_x_joint"],
                                  np.zeros((1, 1)), np.array([1.0]))
            bridge.actuation.on_trajectory("/gripper_right_controller/joint_trajectory",
                                  list(bridge.ros.joints.grippers["right"]), np.zeros((1, 2)),
                                  np.array([1.0]))
            assert bridge.stats.rejected == 2
            bridge.run(duration=2.0)
            q = np.array([sim.joint_positions()[n] for n in names])
            np.testing.assert_allclose(q, q0 + 0.2, atol=0.03)
            assert sim.gripper_opening("right") < 0.01  # closed

            goal = make_pose_stamped([lab.robot.state().pose[0] + 1.0, 3.0, math.pi], "map", 5.0)
            bridge.actuation.on_goal(goal)
            assert bridge.navigation_status() is not None and not bridge.navigation_status().state.done
            stale = make_twist([0.0, 0.0, 0.0], True, "base_link", 4.0)  # older than the goal
            assert isinstance(stale, TwistStamped)
            bridge.actuation.on_cmd_vel(stale)
            assert bridge.stats.rejected == 3 and not bridge.navigation_status().state.done
            bridge.actuation.on_cmd_vel(make_twist([0.0, 0.0, 0.0], True, "base_link", 6.0))
            assert bridge.navigation_status() is None  # a newer command takes the base

            assert bridge.actuation.on_compliance(True, 3.0) and lab.robot.compliance_enabled()
            assert bridge.actuation.on_compliance(False, 0.0) and not lab.robot.compliance_enabled()
            truth = parse_ground_truth(json.dumps(ground_truth_message(lab)))
            assert truth is not None and truth["objects"][0]["id"] == "chair_1"
            assert bridge.stats.sim_time == pytest.approx(2.0, abs=0.05)
        finally:
            bridge.close()


# ---- over DDS -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bridge") / "bridge_test.yaml"
    path.write_text(SCENARIO)
    return path


LOCKSTEP = ("--rtf-limit", "0", "--lockstep")
"""The bridges' pacing here: simulated /clock, as fast as it goes, in lockstep with the ticks
published on the snapshot topic (by ``run``, and by this test's polls)."""


TABLE_WARM_UP = 2.0
"""Simulated instant the table mission starts at, over ROS (the bridge holds there until the
first tick, ``--lockstep-start``) and in process: the sensor network's person track settles
first (at 0.2 s one in-process run took the person's side wrong)."""


@pytest.fixture(scope="module")
def table_run(tmp_path_factory):
    """The table mission over ROS, started in the background when the module's first DDS test
    starts (its own bridge and domain, 83): it runs while the chair bridge's tests run, and
    ``test_table_mission_over_ros_matches_in_process`` waits for it (the lockstep makes its
    simulated course independent of the wall time it gets)."""
    path = tmp_path_factory.mktemp("table") / "bridge_table_test.yaml"
    path.write_text(TABLE_SCENARIO)
    b = start_bridge(path, TABLE_DOMAIN_ID, *LOCKSTEP, "--lockstep-start", str(TABLE_WARM_UP))
    run = start_run(b, path.parent / "out", 90.0)
    yield run
    if run.proc.poll() is None:
        run.proc.kill()
        run.proc.wait()
    stop_bridge(b)


@pytest.fixture(scope="module")
def bridge(scenario_file, table_run):  # table_run: started first, see there
    """The bridge of the one-chair scenario (domain 81)."""
    b = start_bridge(scenario_file, DOMAIN_ID, *LOCKSTEP)
    yield b
    stop_bridge(b)


@pytest.fixture
def robot(bridge):
    """The backend on the bridge's domain, following /clock, with the project's arm kinematics."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from rclpy.parameter import Parameter

    from anticipate.app.commands.run import _kinematics, resolve_ros_config, wait_for_fresh_state
    from anticipate.config import Config
    from anticipate.robot.ros2.backend import Ros2Robot

    config, ros = Config(), resolve_ros_config("sim")
    kin = _kinematics(None, ros, config)
    rob = Ros2Robot(config, ros, node_name="bridge_test_robot", kinematics=kin, domain_id=DOMAIN_ID)
    kin.torso = lambda: rob.joint_position("torso_lift_joint")
    try:
        rob.node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        assert bridge.proc.poll() is None, bridge.log.read_text()
        rob.require_state(timeout=40.0)
        rob.spin = _ticking_spin(rob)
        assert wait_for_fresh_state(rob, 10.0)
        yield rob
    finally:
        rob.close()


def _ticking_spin(robot):
    """``spin`` in simulated time that also publishes a tick (as ``run`` does), so the lockstep
    bridge waits for this test's polls instead of racing ahead of them."""
    from std_msgs.msg import String

    from anticipate.app.commands.run import sim_time_spin
    from anticipate.app.commands.sim_bridge import LOCKSTEP_TOPIC

    pub = robot.node.create_publisher(String, LOCKSTEP_TOPIC, 10)
    spin = sim_time_spin(robot)

    def ticking(duration: float) -> None:
        pub.publish(String(data=json.dumps({"time": robot.now()})))
        spin(duration)

    return ticking


def _wait(robot, handle, sim_seconds: float):
    end = robot.now() + sim_seconds
    wall_end = time.monotonic() + 4 * sim_seconds + 10
    while robot.now() < end and time.monotonic() < wall_end:
        st = handle.status()
        if st.state.done:
            return st
        robot.spin(0.05)
    return handle.status()


def _ground_truth(robot, timeout: float = 5.0) -> dict:
    from std_msgs.msg import String

    from anticipate.sim.ros2.ground_truth import GROUND_TRUTH_TOPIC, parse_ground_truth

    box = {}
    sub = robot.node.create_subscription(String, GROUND_TRUTH_TOPIC,
                                         lambda m: box.__setitem__("gt", parse_ground_truth(m.data)), 10)
    end = time.monotonic() + timeout
    while box.get("gt") is None and time.monotonic() < end:
        robot.spin(0.05)
    robot.node.destroy_subscription(sub)
    assert box.get("gt") is not None, "no /sim/ground_truth"
    return box["gt"]


def test_navigation_through_navigate_to_pose(robot):
    from anticipate.robot.interface import ActionState

    static_map = None
    end = time.monotonic() + 10
    while static_map is None and time.monotonic() < end:
        try:
            static_map = robot.static_map()
        except Exception:  # latched map not here yet
            robot.spin(0.1)
    assert static_map is not None and static_map.occupancy.any()
    # to a free spot of the room (drive and turn), then back to the start for the mission test
    start = robot.state().pose.copy()
    nav = robot.config.nav
    for goal in (np.array([3.6, 4.4, math.pi / 2]), start):
        handle = robot.navigate_to(goal)
        status = _wait(robot, handle, 40.0)
        assert status.state is ActionState.SUCCEEDED, status
        pose = robot.state().pose
        assert np.hypot(*(pose[:2] - goal[:2])) <= nav.goal_tolerance + 1e-6
        truth = np.asarray(_ground_truth(robot)["robot"]["pose"])
        assert np.hypot(*(truth[:2] - goal[:2])) < nav.goal_tolerance + 0.1  # localisation error
    assert robot.dropped == {} or sum(robot.dropped.values()) == 0


def test_arm_gripper_head_and_compliance_round_trips(robot):
    from anticipate.robot.interface import ActionState

    names = robot.arm_joint_names("right")
    q0 = np.array([robot.joint_position(n) for n in names])
    target = q0 + np.array([0.3, -0.2, 0.2, 0.3, 0.0, 0.2, 0.0])
    st = _wait(robot, robot.move_arm_joints({"right": target}), 15.0)
    assert st.state is ActionState.SUCCEEDED, st
    q = np.array([robot.joint_position(n) for n in names])
    assert np.max(np.abs(q - target)) < robot.ros.behaviour.joint_tolerance
    ee = robot.state().ee_poses["right"]
    assert ee.shape == (4, 4)

    st = _wait(robot, robot.set_grippers(["right"], closed=True), 8.0)
    assert st.state is ActionState.SUCCEEDED, st
    fingers = [robot.joint_position(n) for n in robot.ros.joints.grippers["right"]]
    assert max(fingers) < 0.01 and not robot.grasp_detected("right")  # closed on nothing
    st = _wait(robot, robot.set_grippers(["right"], closed=False), 8.0)
    assert st.state is ActionState.SUCCEEDED, st

    pose = robot.state().pose
    point = [pose[0] + 2.0 * math.cos(pose[2] + 0.4), pose[1] + 2.0 * math.sin(pose[2] + 0.4), 0.3]
    st = _wait(robot, robot.look_at(point), 8.0)
    assert st.state is ActionState.SUCCEEDED, st
    assert robot.joint_position("head_1_joint") == pytest.approx(0.4, abs=0.1)

    robot.set_compliance(True, 2.0)
    st = _wait(robot, robot.compliance_request(), 5.0)
    assert st.state is ActionState.SUCCEEDED, st
    assert robot.compliance_enabled()
    robot.set_compliance(False)
    st = _wait(robot, robot.compliance_request(), 5.0)
    assert st.state is ActionState.SUCCEEDED and not robot.compliance_enabled()
    st = _wait(robot, robot.move_arm_joints({"right": q0}), 15.0)  # as the mission test expects
    assert st.state is ActionState.SUCCEEDED, st


def _in_process_mission(scenario_file: Path, start_time: float, max_time: float) -> dict:
    """The same mission in process (PyBulletRobot), started at the same simulated time, with the
    clearance taken as over ROS (the bridge's ground truth at 10 Hz from the mission's start)."""
    from anticipate.app.report import GroundTruthRecorder, build_report
    from anticipate.app.runner import MissionRunner
    from anticipate.config import Config
    from anticipate.sim.lab import build_lab
    from anticipate.sim.ros2.ground_truth import ground_truth_message
    from anticipate.trees import load_builtin, mission_blackboard

    config = Config()
    with build_lab(str(scenario_file), config) as lab:
        lab.world.step(max(1, int(round(start_time / lab.world.dt))))
        truth = GroundTruthRecorder(config.robot.radius)
        lab.world.add_step_hook(lambda dt: truth.update(ground_truth_message(lab)), rate=10.0)
        areas = lab.scenario.areas()
        runner = MissionRunner(load_builtin("mission", config), lab.robot, config,
                               mission_blackboard(lab.scenario.layout(), areas.get("table_pickup"),
                                                  areas.get("chair_pickup")))
        return build_report(runner.run(max_time), lab, clearance=truth.clearance)


def _finish_mission(run: SimpleNamespace, timeout: float = 420.0) -> tuple[dict, str]:
    """Waits for a mission over ROS (:func:`start_run`): its report and its stdout, checked."""
    from anticipate.app.report import REPORT_KEYS

    try:
        run.proc.wait(timeout=timeout)
        timed_out = False
    except subprocess.TimeoutExpired:
        run.proc.kill()
        run.proc.wait()
        timed_out = True
    stdout, stderr = (path.read_text() for path in run.logs)
    if timed_out:
        pytest.fail(f"the mission over ROS did not end within {timeout:.0f} s: {stdout[-1500:]}")
    assert "following the simulated clock" in stdout, stdout + stderr
    report = json.loads((run.out / "report.json").read_text())
    print(stdout[-1500:])
    proc = SimpleNamespace(stdout=stdout, stderr=stderr, returncode=run.proc.returncode)
    print(json.dumps({k: report.get(k) for k in ("status", "placements", "min_clearance_m",
                                                 "sim_time_s", "wall_time_s", "rtf", "stalls",
                                                 "latency")}, indent=1))
    assert set(REPORT_KEYS) <= set(report)
    assert report["ground_truth"] is True and report["sim_clock"] is True
    assert report["collisions"] == 0
    # the issue asks the mission over ROS to succeed: a run that did not is a failure
    assert report["status"] == "success", proc.stdout + proc.stderr
    assert proc.returncode == 0
    assert report["latency"]["trajectory"]["n"] >= 1 and report["latency"]["cmd_vel"]["n"] >= 1
    assert report["stalls"] == 0  # in lockstep no tick leaves the robot uncommanded
    return report, proc.stdout


def _assert_placement_matches(ros_p: dict, local_p: dict) -> None:
    """Within 10 % of the in-process error, or 1.5 cm / ``chair.verify_yaw_tolerance``: two
    in-process runs started 1.5 s apart already differ by 1.2 cm (0.020 vs 0.032 m), so DDS timing
    alone moves it that much; and the mission accepts a chair anywhere within that yaw of its slot
    (the push stops within ``tau_goal_yaw``, the check after the release lets up to it pass), so
    two correct runs differ by up to it (seen: 2.29 vs 0.62 deg)."""
    from anticipate.config import Config

    print("over ROS", ros_p, "\nin process", local_p)
    tol = max(0.1 * local_p["trans_error_m"], 0.015)
    yaw_tol = max(0.1 * local_p["yaw_error_deg"], math.degrees(Config().chair.verify_yaw_tolerance))
    assert abs(ros_p["trans_error_m"] - local_p["trans_error_m"]) <= tol, (ros_p, local_p)
    assert abs(ros_p["yaw_error_deg"] - local_p["yaw_error_deg"]) <= yaw_tol, (ros_p, local_p)


def test_chair_mission_over_ros_matches_in_process(bridge, scenario_file, tmp_path):
    """``run --backend ros2`` through the bridge places the chair like the in-process mission, and
    writes the demo's report keys with ground-truth metrics and latency figures.

    Through the bridge: navigation (NavigateToPose), pre-grasp arms (FollowJointTrajectory), head,
    onboard perception of the
    rendered head camera, base alignment, Cartesian reach and both grippers holding the backrest,
    then the push, the re-perception from the sensor network's scene model and the release."""
    # the scenario's own time limit: a chair that slid in the grasp is corrected, and one found
    # off its slot after the release is grasped again, which takes up to a minute more
    report, stdout = _finish_mission(start_run(bridge, tmp_path / "out", 120.0))
    assert "] grasped" in stdout and report["chairs_placed"] == 1
    assert report["latency"]["goal"]["n"] >= 1
    local = _in_process_mission(scenario_file, report["mission_start_s"], 120.0)
    if local["status"] != "success":
        # The in-process reference itself (no ROS in it) sometimes loses the backrest mid-push
        # (the sim's grasp slip, sim/robot.py _check_slip; e.g. started at 3.7 s or 14.8 s, while
        # at 0.6 s and 14.7 s it places): nothing to compare with. The ROS run was checked above.
        pytest.xfail(f"the in-process reference mission did not place the chair: "
                     f"{local['status']} ({local.get('failure')})")
    assert report["min_clearance_m"] == local["min_clearance_m"]  # nobody in this room: both null
    ros_p, local_p = report["placements"][0], local["placements"][0]
    # Both within the chair bound of the short demo test (15 cm / 6 deg).
    for p in (ros_p, local_p):
        assert p["trans_error_m"] <= 0.15 and p["yaw_error_deg"] <= 6.0, p
    _assert_placement_matches(ros_p, local_p)


def test_table_mission_over_ros_matches_in_process(table_run):
    """The table mission with the simulated co-carrier over ROS: the person's keypoints (Alg. 2's
    side, Alg. 3's hands) from the sensor network's topics, the compliant arms' displacement
    from the joint states, compliance through the service, the grasp from the fingers; placed
    and clear of the person within 10 % of the same mission in process."""
    report, stdout = _finish_mission(table_run)
    assert "] grasped" in stdout and "carried to slot" in stdout and report["tables_placed"] == 1
    # both start at the same simulated instant (the bridge held there for the first tick), so
    # the in-process reference is the same mission from the same world
    assert report["mission_start_s"] == pytest.approx(TABLE_WARM_UP, abs=1e-3)
    local = _in_process_mission(table_run.bridge.scenario, TABLE_WARM_UP, 90.0)
    assert local["status"] == "success", local
    ros_p, local_p = report["placements"][0], local["placements"][0]
    for p in (ros_p, local_p):  # the carry test's own bounds (test_carry_sim.py)
        assert p["trans_error_m"] <= 0.05 and p["yaw_error_deg"] <= 3.0, p
    _assert_placement_matches(ros_p, local_p)
    ros_c, local_c = report["min_clearance_m"], local["min_clearance_m"]
    print(f"clearance to the person: over ROS {ros_c} m, in process {local_c} m")
    assert ros_c is not None and local_c is not None and local_c > 0
    assert abs(ros_c - local_c) <= 0.1 * local_c, (ros_c, local_c)


def test_run_without_a_robot_names_the_topic_and_never_moves(tmp_path):
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from anticipate.sim.ros2.robot_side_node import RobotSideNode

    commands = []
    listener = RobotSideNode(node_name="bridge_test_listener", domain_id=EMPTY_DOMAIN_ID,
                             on_cmd_vel=commands.append, on_goal=commands.append)
    try:
        proc = subprocess.Popen([PYTHON, "-m", "anticipate.app.cli", "run", "--backend", "ros2",
                                 "--scenario", "carry", "--out", str(tmp_path / "o"),
                                 "--state-timeout", "1.5"],
                                cwd=ROOT, env=subprocess_env(EMPTY_DOMAIN_ID), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < end:
            listener.spin(0.1)
        listener.spin(0.5)
        stdout, stderr = proc.communicate(timeout=10)
    finally:
        listener.close()
    assert proc.returncode == 2, stdout + stderr
    assert "/mobile_base_controller/odom" in stderr and "Traceback" not in stderr
    assert len(stderr.strip().splitlines()) == 1
    assert commands == []
    assert not (tmp_path / "o" / "report.json").exists()


def test_run_preflight_lists_what_the_bridge_serves(bridge, tmp_path):
    """``run --preflight`` on the bridge: every topic, action, service, frame and the clock
    served, one table, exit 0, nothing moved (no mission, no report)."""
    proc = subprocess.run([PYTHON, "-m", "anticipate.app.cli", "run", "--backend", "ros2",
                           "--scenario", str(bridge.scenario), "--ros-config", "sim", "--out",
                           str(tmp_path / "o"), "--state-timeout", "40", "--use-sim-time",
                           "--preflight", "--preflight-timeout", str(EVENT_TIMEOUT)],
                          cwd=ROOT, env=subprocess_env(bridge.domain), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines()
            if line.split()[:1] and line.split()[0] in ("topic", "command", "service", "action",
                                                         "frame", "clock")]
    kinds = {row[0] for row in rows}
    assert kinds == {"topic", "command", "service", "action", "frame", "clock"}
    assert all("ok" in row for row in rows), proc.stdout
    names = {row[1] for row in rows}
    assert {"/navigate_to_pose", "/arm_left_controller/follow_joint_trajectory",
            "/mobile_base_controller/cmd_vel", "base_link", "/clock"} <= names
    assert "ready; nothing moved" in proc.stdout
    assert not (tmp_path / "o" / "report.json").exists()


def test_run_refuses_a_robot_without_its_action_servers(tmp_path):
    """A robot that publishes its state but serves no actions, no TF and no compliance: ``run``
    names what is missing in one line, exits 2 and never commands the base."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from anticipate.robot.ros2.config import Ros2Config
    from anticipate.sim.ros2.robot_side_node import RobotSideNode

    ros = Ros2Config()
    joints = {n: 0.0 for names in ros.joints.arms.values() for n in names}
    commands: list = []
    side = RobotSideNode(ros, node_name="bridge_test_state_only", domain_id=EMPTY_DOMAIN_ID,
                         on_cmd_vel=commands.append)
    try:
        proc = subprocess.Popen([PYTHON, "-m", "anticipate.app.cli", "run", "--backend", "ros2",
                                 "--scenario", "carry", "--out", str(tmp_path / "o"),
                                 "--state-timeout", "40", "--preflight-timeout", "3"],
                                cwd=ROOT, env=subprocess_env(EMPTY_DOMAIN_ID), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < end:
            side.publish_joint_states(joints)
            side.publish_odometry((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            side.publish_map_pose((0.0, 0.0, 0.0))
            side.spin(0.05)
        stdout, stderr = proc.communicate(timeout=10)
    finally:
        side.close()
    assert proc.returncode == 2, stdout + stderr
    last = stderr.strip().splitlines()[-1]  # after the node's own log lines, if any
    assert last.startswith("anticipate run: error: preflight:") and "Traceback" not in stderr, stderr
    for missing in ("action /navigate_to_pose missing",
                    "action /arm_left_controller/follow_joint_trajectory missing",
                    "service /arm_compliance/set_enabled missing", "frame base_link missing"):
        assert missing in last
    assert commands == []
    assert not (tmp_path / "o" / "report.json").exists()
