"""Navigator protocol in a pure kinematic simulation: goals, failures, recovery, avoidance."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from _nav_sim import circle_scan, empty_room, integrate, standing_person
from anticipate.config import Config
from anticipate.control.anticipation import anticipatory_cost_points
from anticipate.control.navigator import Navigator
from anticipate.robot.interface import ActionState
from anticipate.robot.model import TIAGO

R = TIAGO.footprint_radius


def _run(nav: Navigator, pose, steps: int, dt: float = 0.02, persons=(), obstacles=(),
         cfg: Config | None = None, t0: float = 0.0, vel=None):
    """Closed loop: Alg. 1 cloud at 10 Hz, laser of circular obstacles at 10 Hz."""
    cfg = cfg or nav.cfg
    pose = np.asarray(pose, dtype=float).copy()
    vel = np.zeros(3) if vel is None else np.asarray(vel, dtype=float).copy()
    t = t0
    log = {"pose": [], "cmd": [], "t": [], "ms": []}
    for k in range(steps):
        cloud = scan = None
        if k % 5 == 0:
            for p in persons:
                p.stamp = t
            cloud = anticipatory_cost_points(list(persons), pose, cfg.alg1, now=t)
            if obstacles:
                scan = circle_scan(pose, list(obstacles), 0.2, t)
        cmd = nav.update(t, pose, vel, scan, cloud)
        vel = np.array(cmd)
        pose = integrate(pose, cmd, dt)
        t += dt
        log["pose"].append(pose.copy())
        log["cmd"].append(vel.copy())
        log["t"].append(t)
        log["ms"].append(nav.update_ms)
        if nav.status().state.done and not np.any(vel):
            break
    return pose, {k: np.array(v) for k, v in log.items()}


def test_reaches_goal_precisely_within_limits():
    cfg = Config()
    nav = Navigator(empty_room(), cfg, R)
    goal = (9.0, 6.0, math.pi / 2)
    nav.start(goal)
    assert nav.status().state is ActionState.PENDING
    pose, log = _run(nav, (2.0, 3.0, 0.0), 2500)
    st = nav.status()
    assert st.state is ActionState.SUCCEEDED, st
    assert np.hypot(pose[0] - goal[0], pose[1] - goal[1]) < cfg.nav.goal_tolerance
    assert abs(math.remainder(pose[2] - goal[2], 2 * math.pi)) < cfg.nav.goal_yaw_tolerance
    speed = np.hypot(log["cmd"][:, 0], log["cmd"][:, 1])
    assert speed.max() <= cfg.robot.max_lin + 1e-6
    acc = np.diff(log["cmd"], axis=0) / 0.02
    assert np.abs(acc[:, :2]).max() <= cfg.robot.max_lin_acc * 1.01
    assert np.abs(acc[:, 2]).max() <= cfg.robot.max_rot_acc * 1.01
    jerk = np.diff(acc, axis=0) / 0.02
    assert np.abs(jerk[:, :2]).max() <= cfg.robot.max_lin_jerk * 1.05
    assert np.abs(jerk[:, 2]).max() <= cfg.robot.max_rot_jerk * 1.05
    assert nav.path is not None and len(nav.path) > 2
    print(f"navigator update: median {np.median(log['ms']):.3f} ms, "
          f"p95 {np.percentile(log['ms'], 95):.2f} ms, max {log['ms'].max():.2f} ms")


def test_progress_message_while_running():
    nav = Navigator(empty_room(), Config(), R)
    nav.start((9.0, 5.0, 0.0))
    _run(nav, (2.0, 5.0, 0.0), 100)
    st = nav.status()
    assert st.state is ActionState.RUNNING
    assert st.message.endswith("m to go") and 0.0 < st.progress < 1.0


def test_goal_in_wall_fails_at_once_with_zero_motion():
    nav = Navigator(empty_room(), Config(), R)
    nav.start((0.02, 5.0, 0.0))
    st = nav.status()
    assert st.state is ActionState.FAILED and st.failure == "goal_in_collision"
    assert nav.update(0.0, (2.0, 5.0, 0.0), (0, 0, 0), None, None) == (0.0, 0.0, 0.0)
    assert nav.update(0.1, (2.0, 5.0, 0.0), (0, 0, 0), None, None) == (0.0, 0.0, 0.0)
    nav.start((np.nan, 5.0, 0.0))
    assert nav.status().failure == "goal_in_collision"


def test_no_path_is_named():
    room = empty_room()
    occ = room.occupancy.copy()
    occ[:, 150:152] = True
    nav = Navigator(dataclasses.replace(room, occupancy=occ), Config(), R)
    nav.start((12.0, 5.0, 0.0))
    nav.update(0.0, (2.0, 5.0, 0.0), (0, 0, 0))
    st = nav.status()
    assert st.state is ActionState.FAILED and st.failure == "no_path"


def test_cancel_brakes_to_zero_and_nan_pose_stops():
    nav = Navigator(empty_room(), Config(), R)
    nav.start((12.0, 5.0, 0.0))
    pose, log = _run(nav, (2.0, 5.0, 0.0), 150)
    assert np.hypot(*log["cmd"][-1][:2]) > 0.3
    nav.cancel()
    assert nav.status().state is ActionState.CANCELLED
    pose, log2 = _run(nav, pose, 200, t0=log["t"][-1], vel=log["cmd"][-1])
    assert np.all(log2["cmd"][-1] == 0.0)
    assert np.abs(np.diff(log2["cmd"], axis=0) / 0.02).max() <= 1.01  # braking within acc limits
    nav.start((12.0, 5.0, 0.0))
    assert nav.update(10.0, (np.nan, 5.0, 0.0), (0, 0, 0)) == (0.0, 0.0, 0.0)


def test_swerves_around_anticipated_person_with_margin():
    cfg = Config()
    nav = Navigator(empty_room(), cfg, R)
    person = standing_person(7.0, 5.0)
    nav.start((12.0, 5.0, 0.0))
    pose, log = _run(nav, (2.0, 5.0, 0.0), 2000, persons=[person])
    assert nav.status().state is ActionState.SUCCEEDED, nav.status()
    clear = np.min(np.hypot(log["pose"][:, None, 0] - person.keypoints[None, :, 0],
                            log["pose"][:, None, 1] - person.keypoints[None, :, 1]), axis=1) - R
    assert clear.min() >= cfg.alg1.safety_margin
    assert np.abs(log["pose"][:, 1] - 5.0).max() > 0.5


def test_avoids_laser_obstacle():
    nav = Navigator(empty_room(), Config(), R)
    nav.start((12.0, 5.0, 0.0))
    pose, log = _run(nav, (2.0, 5.0, 0.0), 2000, obstacles=[(7.0, 5.05)])
    assert nav.status().state is ActionState.SUCCEEDED, nav.status()
    d = np.hypot(log["pose"][:, 0] - 7.0, log["pose"][:, 1] - 5.05) - 0.2
    assert d.min() >= R                                    # the footprint never touched it


def test_blocked_goal_recovers_then_fails_no_progress():
    cfg = Config()
    cfg.nav.progress_timeout = 1.0
    cfg.nav.recovery_wait = 0.5
    nav = Navigator(empty_room(), cfg, R)
    person = standing_person(6.0, 5.0)                     # stands on the goal
    nav.start((6.0, 5.0, 0.0))
    messages = []
    pose = np.array([2.0, 5.0, 0.0])
    t, vel = 0.0, np.zeros(3)
    for _ in range(40):
        pose, log = _run(nav, pose, 25, persons=[person], t0=t, vel=vel)
        t, vel = log["t"][-1], log["cmd"][-1]
        messages.append(nav.status().message)
        if nav.status().state.done:
            break
    st = nav.status()
    assert st.state is ActionState.FAILED and st.failure == "no_progress", st
    assert "recoveries" in st.message
    clear = np.min(np.hypot(*(person.keypoints[:, :2] - pose[:2]).T)) - R
    assert clear >= cfg.alg1.safety_margin


def test_update_goal_moves_the_target():
    nav = Navigator(empty_room(), Config(), R)
    nav.start((8.0, 5.0, 0.0))
    pose, log = _run(nav, (2.0, 5.0, 0.0), 200)
    nav.update_goal((8.0, 3.0, 0.0))
    pose, log = _run(nav, pose, 2500, t0=log["t"][-1], vel=log["cmd"][-1])
    assert nav.status().state is ActionState.SUCCEEDED
    assert np.hypot(pose[0] - 8.0, pose[1] - 3.0) < 0.05


def test_replan_and_sensor_rate_follow_the_given_clock():
    cfg = Config()
    cfg.nav.replan_rate = 10.0
    nav = Navigator(empty_room(), cfg, R)
    nav.start((12.0, 5.0, 0.0))
    pose = np.array([2.0, 5.0, 0.0])
    for k in range(400):                                   # 2 s of clock at 200 Hz
        nav.update(k * 0.005, pose, (0, 0, 0))
    assert nav.local_planner.plan_count == 20


def test_virtual_cloud_replaces_and_empty_clears():
    nav = Navigator(empty_room(), Config(), R)
    nav.start((12.0, 5.0, 0.0))
    pose = (2.0, 5.0, 0.0)
    nav.update(0.0, pose, (0, 0, 0), None, np.array([[1.5, 0.0, 0.1]]))
    assert not nav.costmap.is_free((3.5, 5.0))
    nav.update(0.1, pose, (0, 0, 0), None, np.array([[1.5, 1.0, 0.1]]))
    assert nav.costmap.is_free((3.5, 5.0)) and not nav.costmap.is_free((3.5, 6.0))
    nav.update(0.2, pose, (0, 0, 0), None, np.zeros((0, 3)))
    assert nav.costmap.is_free((3.5, 6.0))
    nav.update(0.3, pose, (0, 0, 0), None, np.full((4, 3), np.nan))   # bad points: ignored
    assert len(nav.costmap.occupied_points("virtual")) == 0


def test_backend_adapter_protocol():
    from anticipate.control.navigator import BackendNavigator
    from anticipate.robot.interface import RobotState

    cfg = Config()
    scans = []

    def scan_source():
        scans.append(1)
        return circle_scan(pose, [(6.0, 5.0)], 0.2, t)

    nav = BackendNavigator(empty_room(), cfg, R, scan_source=scan_source)
    nav.start((9.0, 5.0, 0.0), cfg.nav.goal_tolerance, cfg.nav.goal_yaw_tolerance)
    nav.set_virtual_obstacles(np.array([[2.0, 1.0, 0.1]]), 0.0)
    pose, vel, t = np.array([2.0, 5.0, 0.0]), np.zeros(3), 0.0
    for k in range(1500):
        state = RobotState(pose=pose.copy(), velocity=vel.copy(), joint_positions={}, ee_poses={},
                           stamp=t, pose_stamp=t)
        vel = np.array(nav.update(0.02, state))
        if k == 0:
            assert not nav.costmap.is_free((4.0, 6.0))      # the virtual point, in map
        pose = integrate(pose, vel, 0.02)
        t += 0.02
        if nav.status().state.done:
            break
    assert nav.status().state is ActionState.SUCCEEDED
    assert 0.8 * t / 0.1 <= len(scans) <= t / 0.1 + 1      # pulled at the replan rate


def test_person_crossing_the_path_is_anticipated():
    """The Table I situation in miniature: a person walks across the robot's path."""
    cfg = Config()
    nav = Navigator(empty_room(16.0, 10.0), cfg, R)
    nav.start((14.0, 5.0, 0.0))
    person = standing_person(8.0, 1.5)
    base = person.keypoints.copy()
    pose, vel, t, dt = np.array([2.0, 5.0, 0.0]), np.zeros(3), 0.0, 0.02
    speed, t_start = 0.8, 6.0
    min_clear = np.inf
    for k in range(2500):
        walked = min(max(t - t_start, 0.0) * speed, 7.0)
        person.keypoints = base + np.array([0.0, walked, 0.0])
        person.velocity = np.array([0.0, speed if 0.0 < walked < 7.0 else 0.0, 0.0])
        person.stamp = t
        cloud = anticipatory_cost_points([person], pose, cfg.alg1, now=t) if k % 5 == 0 else None
        vel = np.array(nav.update(t, pose, vel, None, cloud))
        pose = integrate(pose, vel, dt)
        t += dt
        min_clear = min(min_clear, np.min(np.hypot(*(person.keypoints[:, :2] - pose[:2]).T)) - R)
        if nav.status().state.done:
            break
    assert nav.status().state is ActionState.SUCCEEDED
    assert min_clear >= cfg.alg1.safety_margin
