"""Algorithm 2 (pickup pose anticipation) on hand-made scenes."""

import math

import numpy as np
import pytest

from anticipate.config import PickupConfig
from anticipate.control.pickup import anticipate_pickup_pose, approach_side, baseline_pickup_pose, pickup_goal_pose
from anticipate.scene import NUM_KEYPOINTS, Area, ObjectClass, Person, SceneObject

AREA = Area("table_pickup", ((0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)))  # centre (3, 2)
CFG = PickupConfig()


def person_at(x, y, track_id=1):
    kp = np.zeros((NUM_KEYPOINTS, 3))
    kp[:, 0], kp[:, 1], kp[:, 2] = x, y, 1.0
    return Person(track_id, kp, np.zeros(3), 0.0)


def table(tid, x, y, th):
    return SceneObject(tid, ObjectClass.TABLE, np.array([x, y, th]), (1.6, 0.8, 0.75))


TABLES = [table("t1", 2.0, 2.0, 0.0), table("t2", 4.5, 2.0, math.pi / 2), table("t_out", 9.0, 2.0, 0.0)]


def test_person_at_minus_x_end_robot_goes_to_plus_x_end_facing_table():
    d = anticipate_pickup_pose([person_at(1.0, 2.1)], TABLES, AREA, [8, 8, 0], [0, 0, 0], CFG)
    assert d.table_id == "t1" and d.side == 1 and d.person_id == 1
    np.testing.assert_allclose(d.goal[:2], [2.0 + CFG.delta_grasp, 2.0])
    # facing the table: heading points from the goal to the table centre
    heading = np.array([math.cos(d.goal[2]), math.sin(d.goal[2])])
    to_table = np.array([2.0, 2.0]) - d.goal[:2]
    assert heading @ to_table / np.linalg.norm(to_table) == pytest.approx(1.0)
    assert not d.done


def test_person_at_plus_x_end_robot_goes_to_minus_x_end():
    d = anticipate_pickup_pose([person_at(2.9, 1.9)], TABLES[:1], AREA, [8, 8, 0], [0, 0, 0], CFG)
    assert d.side == -1
    np.testing.assert_allclose(d.goal, [2.0 - CFG.delta_grasp, 2.0, 0.0], atol=1e-12)


def test_rotated_table_goal_on_its_long_axis():
    # t2 is rotated by 90 deg: its x-axis is map +y. Person below it (y smaller) -> s = +1.
    d = anticipate_pickup_pose([person_at(4.5, 0.8)], TABLES, AREA, [8, 8, 0], [0, 0, 0], CFG)
    assert d.table_id == "t2" and d.side == 1
    np.testing.assert_allclose(d.goal[:2], [4.5, 2.0 + CFG.delta_grasp], atol=1e-12)
    assert d.goal[2] == pytest.approx(-math.pi / 2)


def test_goal_follows_person_switching_side_and_table():
    p_seq = [(1.0, 2.0), (3.2, 2.0), (4.6, 0.9)]
    got = [anticipate_pickup_pose([person_at(*p)], TABLES, AREA, [8, 8, 0], [0, 0, 0], CFG)
           for p in p_seq]
    assert [(d.table_id, d.side) for d in got] == [("t1", 1), ("t1", -1), ("t2", 1)]


def test_no_person_or_too_far_or_no_table_gives_none():
    assert anticipate_pickup_pose([], TABLES, AREA, [0, 0, 0], [0, 0, 0], CFG) is None
    far = person_at(3.0, 2.0 + CFG.tau_p + 0.1)
    assert anticipate_pickup_pose([far], TABLES, AREA, [0, 0, 0], [0, 0, 0], CFG) is None
    assert anticipate_pickup_pose([person_at(1, 2)], [TABLES[2]], AREA, [0, 0, 0], [0, 0, 0], CFG) is None
    nan_person = Person(3, np.full((NUM_KEYPOINTS, 3), np.nan), np.zeros(3), 0.0)
    assert anticipate_pickup_pose([nan_person], TABLES, AREA, [0, 0, 0], [0, 0, 0], CFG) is None


def test_person_closest_to_area_centre_is_followed():
    a = person_at(1.0, 2.0, track_id=7)     # 2.0 m from the centre
    b = person_at(3.5, 2.0, track_id=8)     # 0.5 m from the centre, near t1's +x end
    d = anticipate_pickup_pose([a, b], TABLES, AREA, [8, 8, 0], [0, 0, 0], CFG)
    assert d.person_id == 8 and d.table_id == "t2"


def test_done_flag_needs_position_speed_and_yaw():
    p = [person_at(1.0, 2.0)]
    goal = pickup_goal_pose(TABLES[0].pose, 1, CFG.delta_grasp)
    at_goal = goal + np.array([0.03, -0.02, 0.01])
    assert anticipate_pickup_pose(p, TABLES, AREA, at_goal, [0.01, 0.0, 0.0], CFG).done
    assert not anticipate_pickup_pose(p, TABLES, AREA, at_goal, [0.2, 0.0, 0.0], CFG).done
    assert not anticipate_pickup_pose(p, TABLES, AREA, goal + [0.2, 0, 0], [0, 0, 0], CFG).done
    assert not anticipate_pickup_pose(p, TABLES, AREA, goal + [0, 0, 0.3], [0, 0, 0], CFG).done


def test_exact_zero_projection_counts_as_plus_one_and_baseline_matches():
    assert approach_side([2.0, 2.0, 0.0], [2.0, 3.0]) == 1
    np.testing.assert_allclose(baseline_pickup_pose(TABLES[0], -1, CFG),
                               pickup_goal_pose(TABLES[0].pose, -1, CFG.delta_grasp))
    with pytest.raises(ValueError):
        pickup_goal_pose(TABLES[0].pose, 0, 1.0)


def test_touchscreen_model_enters_after_delay_robot_takes_other_end():
    from anticipate.sim.touchscreen import TouchscreenModel

    ts = TouchscreenModel(delay=8.0)
    assert ts.update(0.0, False, "t1", -1) is None          # not in the area yet
    assert ts.update(1.0, True, "t1", -1) is None           # arrives at t = 1
    assert ts.update(8.9, True, "t1", -1) is None
    assert ts.update(9.0, True, "t1", -1) == {"table": "t1", "side": 1}
    assert ts.update(30.0, False, None, None) == {"table": "t1", "side": 1}  # stays until reset
    ts.reset()
    assert ts.update(31.0, True, "t2", 1) is None
    assert ts.update(31.0 + 8.0, True, "t2", 1) == {"table": "t2", "side": -1}
    with pytest.raises(ValueError):
        TouchscreenModel(delay=float("nan"))


def test_touchscreen_jitter_is_seeded():
    from anticipate.sim.touchscreen import TouchscreenModel

    def entry_time(seed):
        ts = TouchscreenModel(4.0, np.random.default_rng(seed), jitter=1.0)
        t = 0.0
        while ts.update(t, True, "t1", 1) is None:
            t += 0.01
        return round(t, 2)

    assert entry_time(5) == entry_time(5)
    assert 3.0 <= entry_time(5) <= 5.01
