"""Algorithm 3 (compliant carrying with goal anticipation): every branch of lines 8-23."""

import math

import numpy as np
import pytest

from anticipate.config import CarryConfig
from anticipate.control import carry
from anticipate.control.carry import CarryController, compliant_carry_velocity, ee_displacement

CFG = CarryConfig()
INIT = {"left": np.array([0.6, 0.25, 0.8]), "right": np.array([0.6, -0.25, 0.8])}
ROBOT = np.array([1.0, 2.0, math.pi / 2])


def moved(dx=0.0, dy=0.0, dz=0.0):
    return {k: v + np.array([dx, dy, dz]) for k, v in INIT.items()}


def goal_at_base(gx, gy, gth=0.0):
    """A goal given in the robot's base_link, returned in map."""
    c, s = math.cos(ROBOT[2]), math.sin(ROBOT[2])
    return np.array([ROBOT[0] + c * gx - s * gy, ROBOT[1] + s * gx + c * gy, ROBOT[2] + gth])


def test_displacement_is_mean_of_both_arms_in_base_link():
    now = {"left": INIT["left"] + [0.04, 0.0, 0.0], "right": INIT["right"] + [0.0, 0.02, 0.0]}
    np.testing.assert_allclose(ee_displacement(INIT, now), [0.02, 0.01, 0.0])
    assert ee_displacement(INIT, {"left": [np.nan, 0, 0], "right": [0, 0, 0]}) is None
    assert ee_displacement(INIT, np.zeros((2, 3))) is None


def test_lines_8_10_goal_reached_stops():
    cmd = compliant_carry_velocity(INIT, moved(0.1), ROBOT, goal_at_base(0.01, 0.005), CFG)
    assert cmd.branch == "reached" and cmd.reached
    np.testing.assert_array_equal(cmd.velocity, 0.0)


def test_position_reached_but_yaw_off_keeps_turning_directly():
    cmd = compliant_carry_velocity(INIT, INIT, ROBOT, goal_at_base(0.0, 0.0, 0.1), CFG)
    assert cmd.branch == "direct" and not cmd.reached
    assert cmd.velocity[2] == pytest.approx(CFG.k_direct * CFG.k_a_rot * 0.1)


def test_lines_11_12_forward_displacement_drives_forward_plus_goal_term_line_21():
    g = goal_at_base(3.0, 0.0)
    cmd = compliant_carry_velocity(INIT, moved(dx=0.05), ROBOT, g, CFG)
    assert cmd.branch == "guided"
    np.testing.assert_allclose(cmd.dx_goal, [3.0, 0.0], atol=1e-12)
    expect = np.array([CFG.k_e_lin * 0.05 + CFG.k_a_lin * 3.0, 0.0, 0.0])
    expect[:2] *= min(1.0, CFG.max_lin / np.hypot(*expect[:2]))
    np.testing.assert_allclose(cmd.velocity, expect, atol=1e-12)


def test_backward_displacement_drives_backward():
    cmd = compliant_carry_velocity(INIT, moved(dx=-0.05), ROBOT, None, CFG, use_goal=False)
    assert cmd.branch == "guided"
    np.testing.assert_allclose(cmd.velocity, [-CFG.k_e_lin * 0.05, 0.0, 0.0])


def test_lines_13_15_lateral_while_forward_turns():
    cmd = compliant_carry_velocity(INIT, moved(dx=0.04, dy=0.05), ROBOT, None, CFG, use_goal=False)
    np.testing.assert_allclose(cmd.velocity, [CFG.k_e_lin * 0.04, 0.0, CFG.k_e_rot * 0.05])


def test_lines_16_17_lateral_without_forward_strafes():
    cmd = compliant_carry_velocity(INIT, moved(dx=0.01, dy=-0.05), ROBOT, None, CFG, use_goal=False)
    np.testing.assert_allclose(cmd.velocity, [0.0, -CFG.k_e_lin * 0.05, 0.0])


def test_small_displacements_below_tau_ee_are_ignored_idle_in_baseline():
    cmd = compliant_carry_velocity(INIT, moved(dx=0.02, dy=-0.02), ROBOT, None, CFG, use_goal=False)
    assert cmd.branch == "idle"
    np.testing.assert_array_equal(cmd.velocity, 0.0)


def test_lines_18_21_far_with_hands_at_rest_drifts_toward_goal():
    g = goal_at_base(2.0, -1.0, 0.2)
    cmd = compliant_carry_velocity(INIT, INIT, ROBOT, g, CFG)
    assert cmd.branch == "guided"
    np.testing.assert_allclose(cmd.velocity, [CFG.k_a_lin * 2.0, CFG.k_a_lin * -1.0, CFG.k_a_rot * 0.2])


def test_lines_20_21_close_but_guided_forward_combines():
    g = goal_at_base(0.5, 0.0)
    cmd = compliant_carry_velocity(INIT, moved(dx=0.05), ROBOT, g, CFG)
    assert cmd.branch == "guided"
    assert cmd.velocity[0] == pytest.approx(CFG.k_e_lin * 0.05 + CFG.k_a_lin * 0.5)


def test_lines_22_23_close_and_at_rest_direct_approach():
    g = goal_at_base(0.3, 0.1, -0.05)
    # lateral-only displacement does not prevent the direct approach (paper line 20 tests dx only)
    cmd = compliant_carry_velocity(INIT, moved(dy=0.05), ROBOT, g, CFG)
    assert cmd.branch == "direct"
    np.testing.assert_allclose(cmd.velocity, CFG.k_direct * np.array(
        [CFG.k_a_lin * 0.3, CFG.k_a_lin * 0.1, CFG.k_a_rot * -0.05]), atol=1e-12)


def test_limits_are_respected():
    cmd = compliant_carry_velocity(INIT, moved(dx=0.5, dy=0.5), ROBOT, goal_at_base(9, 9), CFG)
    assert np.hypot(*cmd.velocity[:2]) <= CFG.max_lin + 1e-12
    assert abs(cmd.velocity[2]) <= CFG.max_rot + 1e-12


def test_bad_input_gives_invalid_zero():
    for args in [(INIT, moved(), [np.nan, 0, 0], goal_at_base(1, 0)),
                 (INIT, moved(), ROBOT, [1, 2]),
                 (INIT, {"left": [np.inf, 0, 0]}, ROBOT, goal_at_base(1, 0))]:
        cmd = compliant_carry_velocity(*args, CFG)
        assert cmd.branch == "invalid"
        np.testing.assert_array_equal(cmd.velocity, 0.0)


def test_controller_smooths_latches_reached_and_looks_at_goal():
    ctl = CarryController(CFG)
    ctl.start(INIT, 0.0)
    g = goal_at_base(3.0, 0.0)
    s = ctl.step(0.05, moved(dx=0.1), ROBOT, g)
    assert s.state == "carrying"
    assert s.velocity[0] == pytest.approx(CFG.max_lin_acc * 0.05)  # acceleration limited
    np.testing.assert_allclose(s.look_at, [g[0], g[1], CFG.look_at_height])
    for i in range(2, 40):
        s = ctl.step(0.05 * i, moved(dx=0.1), ROBOT, g)
    assert s.velocity[0] == pytest.approx(CFG.max_lin)
    s = ctl.step(2.05, moved(), ROBOT, ROBOT.copy())
    assert s.state == "reached"
    np.testing.assert_array_equal(s.velocity, 0.0)
    assert ctl.step(2.1, moved(dx=0.1), ROBOT, g).state == "reached"  # latched


def test_controller_detects_partner_letting_go_after_timeout():
    ctl = CarryController(CFG, use_goal=False)
    ctl.start(INIT, 10.0)
    assert ctl.step(10.1, moved(dx=0.1), ROBOT).state == "carrying"
    s = ctl.step(10.2, moved(dx=0.1, dz=-0.1), ROBOT)  # the far end dropped
    assert s.state == "waiting"
    np.testing.assert_array_equal(s.velocity, 0.0)
    s = ctl.step(10.2 + CFG.release_timeout / 2, moved(), ROBOT, grasp_ok=False)
    assert s.state == "waiting"
    s = ctl.step(10.2 + CFG.release_timeout, moved(), ROBOT, grasp_ok=False)
    assert s.state == "released" and s.unloaded_for == pytest.approx(CFG.release_timeout)
    assert ctl.step(20.0, moved(dx=0.1), ROBOT).state == "released"


def test_controller_recovers_from_brief_unload():
    ctl = CarryController(CFG, use_goal=False)
    ctl.start(INIT, 0.0)
    assert ctl.step(0.1, moved(), ROBOT, grasp_ok=False).state == "waiting"
    assert ctl.step(0.2, moved(dx=0.1), ROBOT).state == "carrying"
    assert ctl.step(0.2 + CFG.release_timeout * 0.9, moved(), ROBOT, grasp_ok=False).state == "waiting"


def test_kinematic_loop_direct_approach_converges_to_goal():
    ctl = CarryController(CFG)
    ctl.start(INIT, 0.0)
    pose = ROBOT.copy()
    goal = goal_at_base(0.8, -0.3, 0.15)
    dt, t = 0.05, 0.0
    state = "carrying"
    for _ in range(800):
        t += dt
        s = ctl.step(t, INIT, pose, goal)
        state = s.state
        if state == "reached":
            break
        v = s.velocity
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        pose = pose + dt * np.array([c * v[0] - sn * v[1], sn * v[0] + c * v[1], v[2]])
    assert state == "reached"
    assert np.hypot(*(pose[:2] - goal[:2])) < CFG.tau_goal


def test_controller_partner_done_latches_set_down_and_partner_absence_releases():
    ctl = CarryController(CFG, use_goal=False)
    ctl.start(INIT, 0.0)
    assert ctl.step(0.1, moved(dx=0.1), ROBOT).state == "carrying"
    s = ctl.step(0.2, moved(dx=0.1), ROBOT, partner_done=True)
    assert s.state == "set_down"
    np.testing.assert_array_equal(s.velocity, 0.0)
    assert ctl.step(0.3, moved(dx=0.1), ROBOT).state == "set_down"
    ctl.start(INIT, 1.0)
    assert ctl.step(1.1, moved(), ROBOT, partner_holding=False).state == "waiting"
    assert ctl.step(1.1 + CFG.release_timeout, moved(), ROBOT, partner_holding=False).state == "released"


def test_partner_holds_table_from_wrist_keypoints():
    from anticipate.control.carried_object import partner_holds_table
    from anticipate.scene import NUM_KEYPOINTS, Person

    table = [5.0, 3.0, 0.0]
    robot_xy = [6.25, 3.0]          # robot at the +x end: the far end is at x = 4.2
    kp = np.full((NUM_KEYPOINTS, 3), np.nan)
    kp[9] = [4.25, 3.2, 0.8]
    kp[10] = [4.25, 2.8, 0.8]
    holder = Person(1, kp, np.zeros(3), 0.0)
    assert partner_holds_table([holder], table, 1.6, robot_xy)
    walked_off = Person(1, kp + [-1.0, 0.0, 0.0], np.zeros(3), 0.0)
    assert not partner_holds_table([walked_off], table, 1.6, robot_xy)
    assert not partner_holds_table([], table, 1.6, robot_xy)
    assert not partner_holds_table([holder], [np.nan, 0, 0], 1.6, robot_xy)
    # the same person at the robot's end does not count
    assert not partner_holds_table([holder], table, 1.6, [3.75, 3.0])


def test_partner_with_hidden_wrists_at_the_far_end_still_holds():
    """The cameras lose the co-carrier's wrists behind the table: occluded is not let go."""
    from anticipate.control.carried_object import partner_holds_table
    from anticipate.scene import NUM_KEYPOINTS, Person

    table = [5.0, 3.0, 0.0]
    robot_xy = [6.25, 3.0]          # far end at x = 4.2
    kp = np.full((NUM_KEYPOINTS, 3), np.nan)
    kp[11] = [3.85, 3.1, 0.9]       # hips seen, wrists hidden
    kp[12] = [3.85, 2.9, 0.9]
    hidden = Person(1, kp, np.zeros(3), 0.0)
    assert not partner_holds_table([hidden], table, 1.6, robot_xy, 0.5)
    assert partner_holds_table([hidden], table, 1.6, robot_xy, 0.5, occluded_within=0.8)
    # walked off with hidden wrists: not holding
    away = Person(1, kp + [-1.5, 0.0, 0.0], np.zeros(3), 0.0)
    assert not partner_holds_table([away], table, 1.6, robot_xy, 0.5, occluded_within=0.8)
    # wrists seen away from the table: not holding, whatever the body
    kp2 = kp.copy()
    kp2[9] = [3.0, 3.6, 1.0]
    kp2[10] = [3.0, 2.4, 1.0]
    assert not partner_holds_table([Person(1, kp2, np.zeros(3), 0.0)], table, 1.6, robot_xy, 0.5,
                                   occluded_within=0.8)


def _carry_with_a_passive_partner(drag: float, seconds: float = 60.0) -> tuple[float, str]:
    """A kinematic carry toward a goal 3 m ahead; the partner only follows, holding the robot's
    compliant hands ``drag`` back against the goal, moving or standing. The distance left and the
    last state."""
    ctl = CarryController(CFG)
    ctl.start(INIT, 0.0)
    pose = ROBOT.copy()
    goal = goal_at_base(3.0, 0.0)
    ahead = np.array([math.cos(ROBOT[2]), math.sin(ROBOT[2])])
    dt, t, state = 0.05, 0.0, "carrying"
    for _ in range(int(seconds / dt)):
        t += dt
        s = ctl.step(t, moved(dx=-drag), pose, goal)
        state = s.state
        if state == "reached":
            break
        pose = pose + dt * np.array([*(s.velocity[0] * ahead), 0.0])
    return float(np.hypot(*(goal[:2] - pose[:2]))), state


def test_a_passive_partner_s_drag_no_longer_holds_the_guided_branch_short_of_the_goal(monkeypatch):
    """The guided branch (line 21) alone stands still where the drag cancels the goal term,
    k_e,lin * drag = k_a,lin * distance: 1.33 m short of the goal for a 5 cm drag. A deflection
    against the goal that holds the base still for PASSIVE_DRAG_TIME is the partner's drag."""
    drag = 0.05
    stall = CFG.k_e_lin * drag / CFG.k_a_lin
    assert 1.0 < stall < 1.5
    cmd = compliant_carry_velocity(INIT, moved(dx=-drag), ROBOT, goal_at_base(stall, 0.0), CFG)
    assert cmd.branch == "guided" and np.hypot(*cmd.velocity[:2]) < 1e-9  # Alg. 3 as the paper has it
    monkeypatch.setattr(carry, "PASSIVE_DRAG_TIME", math.inf)  # the drag taken for guidance
    left, state = _carry_with_a_passive_partner(drag)
    assert state == "carrying" and left == pytest.approx(stall, abs=0.02)  # stood still there
    monkeypatch.undo()
    left, state = _carry_with_a_passive_partner(drag)
    assert state == "reached" and left < CFG.tau_goal


def test_a_partner_pulling_back_harder_than_a_drag_still_guides_the_robot():
    """Guidance, not drag: the base follows the hands away from the goal (it never stood still)."""
    left, state = _carry_with_a_passive_partner(0.16, seconds=10.0)
    assert state == "carrying" and left > 3.5
