"""Placement geometry: robot goal for a slot, table symmetry, update_goal (Algorithm 3, line 2)."""

import math

import numpy as np
import pytest

from anticipate.control.placement import object_in_base, robot_goal_for_slot, update_goal
from anticipate.geometry import angle_diff, se2_compose, yaw_error_symmetric
from anticipate.scene import Layout, ObjectClass, Slot

OFFSET = np.array([1.25, 0.0, 0.0])  # table centre 1.25 m ahead of the robot, aligned


def test_goal_puts_object_on_slot():
    slot = Slot("s1", ObjectClass.CHAIR, 3.0, 1.0, 0.7)
    offset = np.array([0.5, 0.1, 0.2])
    goal = robot_goal_for_slot(slot, offset)
    np.testing.assert_allclose(se2_compose(goal, offset), slot.pose, atol=1e-12)


@pytest.mark.parametrize("robot_yaw", [0.1, 0.1 + math.pi])
def test_table_symmetry_picks_orientation_closest_to_carry(robot_yaw):
    slot = Slot("s1", ObjectClass.TABLE, 5.0, 5.0, 0.0)
    robot = np.array([2.0, 5.0, robot_yaw])
    goal = robot_goal_for_slot(slot, OFFSET, robot)
    table_at_goal = se2_compose(goal, OFFSET)
    np.testing.assert_allclose(table_at_goal[:2], [5.0, 5.0], atol=1e-12)
    assert yaw_error_symmetric(table_at_goal[2], 0.0, 2) < 1e-9
    # no half turn: the goal yaw is the one closest to the current robot yaw
    assert abs(angle_diff(goal[2], robot_yaw)) == pytest.approx(0.1)
    # the robot ends on the side of the slot it comes from along the table axis
    expect_x = 5.0 - 1.25 if abs(angle_diff(robot_yaw, 0.0)) < 1 else 5.0 + 1.25
    assert goal[0] == pytest.approx(expect_x)


def test_chair_has_no_symmetry():
    slot = Slot("c", ObjectClass.CHAIR, 0.0, 0.0, 0.0)
    goal = robot_goal_for_slot(slot, [0.55, 0.0, 0.0], robot_pose=[0.0, 0.0, math.pi])
    assert goal[2] == pytest.approx(0.0)


def test_update_goal_picks_closest_slot_of_class_by_robot_goal():
    layout = Layout([
        Slot("t_far", ObjectClass.TABLE, 10.0, 0.0, 0.0),
        Slot("t_near", ObjectClass.TABLE, 4.0, 3.0, math.pi / 2),
        Slot("c_near", ObjectClass.CHAIR, 1.0, 0.0, 0.0),
    ])
    robot = np.array([0.0, 0.0, 0.0])
    slot, goal = update_goal(layout, robot, OFFSET, "table")
    assert slot.slot_id == "t_near"
    np.testing.assert_allclose(se2_compose(goal, OFFSET)[:2], [4.0, 3.0], atol=1e-12)
    assert update_goal(layout, robot, OFFSET, ObjectClass.CHAIR)[0].slot_id == "c_near"
    layout.remove("c_near")
    assert update_goal(layout, robot, OFFSET, "chair") is None
    assert update_goal(layout, [np.nan, 0, 0], OFFSET, "table") is None


def test_closest_is_measured_at_the_robot_goal_not_the_slot():
    # Slot A's centre is nearer the robot, but its robot goal (1.25 m behind along -x) is farther.
    layout = [Slot("A", ObjectClass.TABLE, 1.0, 0.0, 0.0), Slot("B", ObjectClass.TABLE, 2.6, 0.0, 0.0)]
    robot = np.array([1.4, 0.0, 0.0])
    slot, goal = update_goal(layout, robot, OFFSET, "table")
    assert slot.slot_id == "B" and goal[0] == pytest.approx(1.35)


def test_object_in_base_roundtrip():
    robot = np.array([1.0, 2.0, 0.3])
    obj = np.array([2.0, 3.0, 1.0])
    np.testing.assert_allclose(se2_compose(robot, object_in_base(robot, obj)), obj, atol=1e-12)


def test_fillable_slots_hold_back_a_slot_in_the_way_of_another():
    from anticipate.control.placement import fillable_slots

    near = Slot("near", ObjectClass.TABLE, 5.0, 0.2, 0.0)
    far = Slot("far", ObjectClass.TABLE, 9.0, 0.0, 0.0)
    aside = Slot("aside", ObjectClass.TABLE, 5.0, 4.0, 0.0)
    got = [s.slot_id for s in fillable_slots([near, far, aside], (0.0, 0.0), 1.0)]
    assert got == ["far", "aside"]
    assert [s.slot_id for s in fillable_slots([near, aside], (0.0, 0.0), 1.0)] == ["near", "aside"]
    assert fillable_slots([near, far], None, 1.0) == [near, far]
    assert fillable_slots([], (0.0, 0.0), 1.0) == []


def test_update_goal_with_an_origin_anticipates_the_far_slot_first():
    from anticipate.control.placement import update_goal

    near = Slot("near", ObjectClass.TABLE, 5.0, 0.0, 0.0)
    far = Slot("far", ObjectClass.TABLE, 9.0, 0.0, 0.0)
    offset = np.array([1.2, 0.0, 0.0])
    robot = np.array([1.0, 0.0, 0.0])
    assert update_goal([near, far], robot, offset, ObjectClass.TABLE)[0].slot_id == "near"
    slot, goal = update_goal([near, far], robot, offset, ObjectClass.TABLE, origin=(0.0, 0.0),
                             half_width=1.0)
    assert slot.slot_id == "far"
    np.testing.assert_allclose(goal, [7.8, 0.0, 0.0], atol=1e-9)
