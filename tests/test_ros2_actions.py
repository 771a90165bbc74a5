"""Nav2's ``NavigateToPose`` and ros2_control's ``FollowJointTrajectory`` over real DDS on loopback
(domain 74): the backend's action clients (:class:`~anticipate.robot.ros2.backend.Ros2Robot`)
against the sim bridge's action servers (:class:`~anticipate.sim.ros2.bridge.SimBridge` in a thread
of its own, in lockstep with this test's ticks, on a small lab: a room split by a wall whose
door two chairs block).

An abort reaches the tree as a named failure within 2 s of robot clock; a moved goal preempts;
cancel cancels; the controllers' path and goal tolerances, unknown joints and old stamps come back
with their error codes; a rejected goal and a missing server are named failures; the base
controller's watchdog stops a base whose ``cmd_vel`` stopped.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from _ros_env import EVENT_TIMEOUT, loopback_domain
from _ros_scenarios import room

pytestmark = pytest.mark.ros2

DOMAIN_ID = 74

SCENARIO = room("A 9 x 6 m room split at x = 6 by a wall with a door, two chairs in the door "
                "(actions test).", "actions_test", 9.0, 6.0, seed=5,
                inner_walls=[((6.0, 0.0), (6.0, 2.3)), ((6.0, 3.7), (6.0, 6.0))]) + """\
robot:
  model: tiago
  start: [3.0, 3.0, 0.0]
furniture:
  - {id: chair_1, class: chair, pose: [6.0, 2.72, 0.0]}
  - {id: chair_2, class: chair, pose: [6.0, 3.28, 0.0]}
"""

WALL_GOAL = (6.0, 1.0, 0.0)
"""Inside the splitting wall: no plan (ComputePathToPose GOAL_OCCUPIED, 206)."""
BEHIND_THE_DOOR = (7.5, 3.0, 0.0)
"""Planned through the door, which the chairs block for good (FollowPath FAILED_TO_MAKE_PROGRESS, 105)."""


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


@pytest.fixture(scope="module")
def bridge(tmp_path_factory) -> Iterator:
    """The lab served over ROS in a thread of its own, in lockstep with the ticks of the test's
    robot (a short recovery budget: a blocked navigation fails after twice 5 s without progress)."""
    from anticipate.app.commands.run import resolve_ros_config
    from anticipate.app.commands.sim_bridge import LOCKSTEP_TOPIC
    from anticipate.config import Config, apply_overrides
    from anticipate.sim.lab import build_lab
    from anticipate.sim.ros2.bridge import SimBridge

    path = Path(tmp_path_factory.mktemp("actions")) / "actions_test.yaml"
    path.write_text(SCENARIO)
    config = apply_overrides(Config(), {"nav": {"progress_timeout": 5.0, "max_recoveries": 1}})
    lab = build_lab(str(path), config, cocarrier=False)
    sim = SimBridge(lab, config, resolve_ros_config("sim"), domain_id=DOMAIN_ID, rtf_limit=0,
                    sim_clock=True, camera_rate=0, report_every=0, log=None,
                    lockstep_topic=LOCKSTEP_TOPIC)
    stop = threading.Event()
    thread = threading.Thread(target=sim.run, kwargs={"should_stop": stop.is_set}, daemon=True)
    thread.start()
    try:
        yield sim
    finally:
        stop.set()
        thread.join(timeout=30)
        sim.close()
        lab.close()


def _robot(bridge, overrides: dict | None = None, name: str = "actions_test_robot"):
    """The backend on the bridge's domain, on the simulated clock, publishing a tick snapshot
    each spin (the lockstep bridge steps with it)."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from anticipate.app.commands.run import sim_time_spin, wait_for_fresh_state
    from anticipate.app.commands.sim_bridge import LOCKSTEP_TOPIC
    from anticipate.config import Config
    from anticipate.robot.ros2.backend import Ros2Robot
    from anticipate.robot.ros2.config import apply_ros2_overrides

    ros = apply_ros2_overrides(bridge.ros, overrides or {})
    robot = Ros2Robot(Config(), ros, name, domain_id=DOMAIN_ID)
    try:
        robot.node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        pub = robot.node.create_publisher(String, LOCKSTEP_TOPIC, 10)
        spin = sim_time_spin(robot)

        def ticking(duration: float) -> None:
            pub.publish(String(data=json.dumps({"time": robot.now()})))
            spin(duration)

        robot.require_state(timeout=EVENT_TIMEOUT)
        robot.spin = ticking  # type: ignore[method-assign]  # on the simulated clock
        assert wait_for_fresh_state(robot, EVENT_TIMEOUT)
    except BaseException:
        robot.close()
        raise
    return robot


@pytest.fixture
def robot(bridge) -> Iterator:
    rob = _robot(bridge)
    yield rob
    rob.close()


def _until(robot, predicate: Callable[[], bool], sim_seconds: float, period: float = 0.05) -> bool:
    """Ticks (``period`` of robot clock each) until ``predicate()`` or ``sim_seconds`` of robot
    clock (bounded in wall time by :data:`EVENT_TIMEOUT` beyond a slow simulation's pace)."""
    end = robot.now() + sim_seconds
    wall_end = time.monotonic() + EVENT_TIMEOUT + 20 * sim_seconds
    while robot.now() < end and time.monotonic() < wall_end:
        if predicate():
            return True
        robot.spin(period)
    return predicate()


def _drive_home(robot, goal=(3.0, 3.0, 0.0)) -> None:
    handle = robot.navigate_to(goal)
    assert _until(robot, lambda: handle.status().state.done, 40.0), handle.status()
    assert handle.status().state.name == "SUCCEEDED", handle.status()


def test_navigation_feedback_success_and_cancel(bridge, robot):
    from anticipate.robot.interface import ActionState

    server = bridge.side.navigation_server
    before = len(server.outcomes)
    handle = robot.navigate_to((4.5, 4.2, math.pi / 2))
    seen: list[float] = []

    def done() -> bool:
        st = handle.status()
        seen.append(st.progress)
        return st.state.done
    assert _until(robot, done, 40.0)
    assert handle.status().state is ActionState.SUCCEEDED, handle.status()
    assert any(0.0 < p < 1.0 for p in seen)  # the feedback's distance drove the progress
    assert handle._remaining is not None and handle._remaining < 0.2
    assert server.outcomes[before][1] == "succeeded"
    pose = robot.state().pose
    assert np.hypot(*(pose[:2] - (4.5, 4.2))) <= robot.config.nav.goal_tolerance

    handle = robot.navigate_to((2.0, 1.5, 0.0))
    assert _until(robot, lambda: handle.status().progress > 0.2, 30.0), handle.status()
    handle.cancel()
    assert handle.status().state is ActionState.CANCELLED
    assert _until(robot, lambda: len(server.outcomes) > before + 1, 5.0)
    assert server.outcomes[-1][1] == "canceled"
    assert _until(robot, lambda: np.allclose(robot.state().velocity, 0.0, atol=0.02), 3.0)
    _drive_home(robot)


def test_a_moved_goal_preempts_the_running_one(bridge, robot):
    from anticipate.robot.interface import ActionState

    server = bridge.side.navigation_server
    before = len(server.outcomes)
    handle = robot.navigate_to((2.0, 4.5, 0.0))
    assert _until(robot, lambda: handle.status().progress > 0.1, 30.0), handle.status()
    handle.update_goal((4.5, 1.5, 0.0))
    assert _until(robot, lambda: handle.status().state.done, 40.0)
    assert handle.status().state is ActionState.SUCCEEDED, handle.status()
    first, second = server.outcomes[before:before + 2]
    assert first[1:] == ("aborted", 0, "preempted by a new goal")  # as Nav2 ends a preempted goal
    assert second[1] == "succeeded"
    assert np.hypot(*(robot.state().pose[:2] - (4.5, 1.5))) <= robot.config.nav.goal_tolerance
    _drive_home(robot)


@pytest.mark.parametrize(("goal", "code"), [(WALL_GOAL, 206), (BEHIND_THE_DOOR, 105)],
                         ids=["goal_in_a_wall", "door_blocked"])
def test_an_abort_ends_in_the_tree_as_a_named_failure_within_2s(bridge, robot, goal, code):
    """The must-hold of issue 14: the tree fails with ``nav_aborted`` within 2 s of robot clock
    of the server's abort (not after the backend's progress timeout)."""
    import py_trees
    from py_trees.common import Status

    from anticipate.app.runner import MissionRunner
    from anticipate.behaviors.common import Keys
    from anticipate.behaviors.navigation import NavigateTo

    server = bridge.side.navigation_server
    before = len(server.outcomes)
    leaf = NavigateTo("drive", Keys.NAV_GOAL, robot.config)
    runner = MissionRunner(leaf, robot, robot.config, {Keys.NAV_GOAL: np.array(goal, dtype=float)})
    try:
        runner.tick_until(lambda: leaf.status is Status.FAILURE, max_ticks=1200)
        failed_at = robot.now()
        assert leaf.status is Status.FAILURE, leaf.feedback_message
        failure, message = (py_trees.blackboard.Blackboard.get(k) for k in (Keys.FAILURE,
                                                                             Keys.FAILURE_MESSAGE))
    finally:
        runner.close()
    assert failure == "nav_aborted", message
    t_abort, how, error, text = server.outcomes[before]
    assert (how, error) == ("aborted", code), text
    assert f"error {code}" in message
    assert failed_at - t_abort <= 2.0, (failed_at, t_abort)
    assert failed_at - t_abort < robot.ros.navigation.no_progress_timeout
    _drive_home(robot)


def test_path_and_goal_tolerance_violations_come_back_with_their_codes(bridge, robot):
    from control_msgs.action import FollowJointTrajectory

    R = FollowJointTrajectory.Result
    names = bridge.ros.joints.arms["right"]
    q0 = np.array([robot.joint_position(n) for n in names])
    # a path tolerance tighter than the simulated arm tracks its trajectory
    tight = _robot(bridge, {"controllers": {"path_tolerance": {names[1]: 1e-4}}}, "tight_robot")
    try:
        handle = tight.move_arm_joints({"right": q0 + 0.3})
        assert _until(tight, lambda: handle.status().state.done, 15.0)
        st = handle.status()
        assert st.failure == "path_tolerance_violated", st
        assert f"error {R.PATH_TOLERANCE_VIOLATED}" in st.message and names[1] in st.message
    finally:
        tight.close()
    # a target beyond a joint's limit: the controller stops at the limit, the goal is missed
    target = np.array([robot.joint_position(n) for n in names])
    target[3] = bridge.lab.robot.robot.joint_limits[names[3]][1] + 0.1
    handle = robot.move_arm_joints({"right": target})
    assert _until(robot, lambda: handle.status().state.done, 20.0)
    st = handle.status()
    assert st.failure == "goal_tolerance_violated", st
    assert names[3] in st.message
    outcome = bridge.side.trajectory_servers.outcomes[-1]
    assert outcome[1:4] == ("arm_right", "aborted", R.GOAL_TOLERANCE_VIOLATED)
    back = robot.move_arm_joints({"right": q0})
    assert _until(robot, lambda: back.status().state.done, 20.0)
    assert back.status().state.name == "SUCCEEDED", back.status()


def test_unknown_joints_and_an_old_stamp_are_refused_with_their_codes(bridge, robot):
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient

    from anticipate.robot.ros2.messages import make_follow_joint_trajectory_goal, make_joint_trajectory

    client = ActionClient(robot.node, FollowJointTrajectory, bridge.ros.controllers.head)
    assert _until(robot, client.server_is_ready, 10.0)
    results = []
    for names, stamp in ((["head_1_joint", "no_such_joint"], 0.0),
                         (list(bridge.ros.joints.head), max(robot.now() - 5.0, 0.1))):
        trajectory = make_joint_trajectory(names, [[0.0] * len(names)], [0.5], stamp=stamp)
        goal = make_follow_joint_trajectory_goal(trajectory, {}, {}, 0.0)
        box: dict = {}
        client.send_goal_async(goal).add_done_callback(
            lambda f, box=box: f.result().get_result_async().add_done_callback(
                lambda r: box.__setitem__("r", r.result())))
        assert _until(robot, lambda box=box: "r" in box, 10.0)
        results.append(box["r"].result)
    R = FollowJointTrajectory.Result
    assert [r.error_code for r in results] == [R.INVALID_JOINTS, R.OLD_HEADER_TIMESTAMP]
    assert "no_such_joint" in results[0].error_string
    client.destroy()


def test_a_rejected_goal_and_missing_servers_are_named_failures(bridge):
    from nav2_msgs.action import NavigateToPose
    from rclpy.action import ActionServer, GoalResponse

    overrides = {"navigation": {"action": "/refusing_navigator", "server_timeout": 1.0},
                 "controllers": {"head": "/nobody/follow_joint_trajectory", "server_timeout": 1.0}}
    rob = _robot(bridge, overrides, "refused_robot")
    try:
        refusing = ActionServer(rob.node, NavigateToPose, "/refusing_navigator", lambda h: None,
                                goal_callback=lambda goal: GoalResponse.REJECT)
        assert _until(rob, rob._nav_client.server_is_ready, 10.0)
        handle = rob.navigate_to((4.0, 3.0, 0.0))
        assert _until(rob, lambda: handle.status().state.done, 10.0)
        assert handle.status().failure == "nav_rejected", handle.status()
        refusing.destroy()
        assert _until(rob, lambda: not rob._nav_client.server_is_ready(), 10.0)
        t0 = rob.now()
        handle = rob.navigate_to((4.0, 3.0, 0.0))
        assert _until(rob, lambda: handle.status().state.done, 10.0)
        assert handle.status().failure == "nav_unavailable", handle.status()
        assert rob.now() - t0 >= 1.0
        head = rob.look_at((5.0, 3.0, 1.0))
        assert _until(rob, lambda: head.status().state.done, 10.0)
        assert head.status().failure == "controller_unavailable", head.status()
    finally:
        rob.close()


def test_the_base_stops_when_cmd_vel_stops(bridge, robot):
    """The robot side's watchdog: one command, then silence (no backend guard involved)."""
    from geometry_msgs.msg import TwistStamped

    from anticipate.robot.ros2.messages import make_twist

    pub = robot.node.create_publisher(TwistStamped, bridge.ros.topics.cmd_vel, 10)
    stops = bridge.actuation.watchdog_stops
    sim = bridge.lab.robot.robot
    sent = robot.now()
    pub.publish(make_twist((0.2, 0.0, 0.0), True, "base_link", sent))
    assert _until(robot, lambda: sim.base_command[0] > 0.1, 5.0)
    assert _until(robot, lambda: bridge.actuation.watchdog_stops > stops, 5.0)
    assert robot.now() - sent >= bridge.ros.controllers.cmd_vel_timeout - 1e-6
    assert _until(robot, lambda: np.allclose(sim.base_command, 0.0), 2.0)
    robot.node.destroy_publisher(pub)
