"""The collaborative carrying experiment end to end in PyBullet (paper Table II).

Each run is the table task of the mission on the simulated lab of the ``carry`` scenario, with
the simulated co-carrier; metrics from ground truth (:func:`anticipate.experiments.carry.run_carry_trial`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from anticipate.config import Config
from anticipate.experiments.carry import ARMS, CarryRecord, format_carry_table, run_carry_trial, summarise_records

# A person without the random hesitations and changes of mind keeps the runs short; the
# remaining parameters are those of subject 1.
STEADY_PERSON = {"subject": "subject_1", "p_switch": 0.0, "hesitation_rate": 0.0}


@pytest.mark.timeout(240)
def test_anticipation_grasps_carries_and_places_the_table_at_its_slot():
    rec = run_carry_trial("carry", arm="anticipation", subject=STEADY_PERSON, seed=3, max_time=90.0)
    assert rec.status == "success", rec.events
    assert rec.placed
    assert rec.table_trans_m <= 0.05, rec
    assert rec.table_yaw_deg <= 3.0, rec
    assert rec.robot_trans_m <= 0.05, rec
    assert 0.0 < rec.duration_s < 90.0
    # The carry was Alg. 3's: compliance on after a real grasp, then off at the goal.
    assert math.isfinite(rec.carry_end_s) and rec.carry_end_s < rec.duration_s
    names = [e["name"] for e in rec.cocarrier_events]
    assert "lift" in names and "handover" in names  # the person lifted with the robot holding


@pytest.mark.timeout(240)
def test_co_carrier_who_lets_go_mid_carry_stops_the_robot_with_a_named_failure():
    rec = run_carry_trial("carry", arm="anticipation", subject=STEADY_PERSON, seed=3, max_time=60.0,
                          cocarrier_overrides={"let_go_at": 18.0})
    assert any(e["name"] == "let_go" for e in rec.cocarrier_events)
    assert rec.status == "co_carrier_released", rec.events
    assert not rec.placed
    assert any("co_carrier_released" in line for line in rec.events)


@pytest.mark.timeout(120)
def test_unreachable_grasp_pose_gives_ik_unreachable():
    import py_trees

    from anticipate.app.runner import MissionRunner
    from anticipate.behaviors.common import Keys
    from anticipate.behaviors.manipulation import ReachGrasp
    from anticipate.behaviors.perception import PerceivedObject, grasp_frame
    from anticipate.scene import ObjectClass
    from anticipate.sim.lab import build_lab

    cfg = Config()
    with build_lab("carry", cfg, seed=0, cocarrier=False) as lab:
        # Approach along base_link x, 2.5 m ahead: far beyond the arms' reach.
        far = {arm: grasp_frame((2.5, y, 0.75), 0.0) for arm, y in (("left", 0.2), ("right", -0.2))}
        perceived = PerceivedObject("table_1", ObjectClass.TABLE, np.array([2.9, 0.0, 0.0]), far)
        leaf = ReachGrasp("Reach grasp poses", cfg)
        with MissionRunner(leaf, lab.robot, cfg, {Keys.PERCEIVED: perceived}) as runner:
            result = runner.run(10.0)
    assert result.status == "ik_unreachable"
    assert leaf.status is py_trees.common.Status.FAILURE


def test_metrics_and_table_from_records():
    recs = [
        CarryRecord("anticipation", "subject_1", 0, "success", None, True, 0.02, 0.4, 0.01, 0.1, 40.0),
        CarryRecord("anticipation", "subject_1", 1, "co_carrier_released", "x", False),
        CarryRecord("baseline", "subject_1", 0, "success", None, True, 0.12, 6.0, 0.2, 3.0, 50.0),
    ]
    m = summarise_records(recs)
    for arm in ARMS:
        for key in ("table_trans_mean_m", "table_yaw_mean_deg", "robot_trans_mean_m",
                    "duration_mean_s", "placed_fraction", "runs"):
            assert f"{arm}_{key}" in m
    assert m["anticipation_runs"] == 2 and m["anticipation_placed_fraction"] == 0.5
    assert m["anticipation_table_trans_mean_m"] == pytest.approx(0.02)
    assert m["duration_ratio"] == pytest.approx(0.8)
    table = format_carry_table(recs)
    assert "anticipation" in table and "S1" in table and "1/2" in table


def test_held_object_offset_follows_the_rigid_motion_of_both_hands():
    from anticipate.control.carried_object import held_object_offset
    from anticipate.geometry import se2_compose

    offset = np.array([1.3, 0.0, math.pi])
    init = {"left": np.array([0.55, 0.2, 0.75]), "right": np.array([0.55, -0.2, 0.75])}
    # The hands turned 3 degrees about a point and shifted: the object moves the same way.
    move = np.array([0.01, 0.04, math.radians(3.0)])
    now = {arm: np.array([*se2_compose(move, (p[0], p[1], 0.0))[:2], p[2]]) for arm, p in init.items()}
    got = held_object_offset(offset, init, now)
    want = se2_compose(move, offset)
    np.testing.assert_allclose(got[:2], want[:2], atol=1e-9)
    assert abs(math.remainder(got[2] - want[2], 2 * math.pi)) < 1e-9
    # Hands at rest: the offset as measured at the grasp.
    rest = held_object_offset(offset, init, init)
    np.testing.assert_allclose(rest[:2], offset[:2])
    assert abs(math.remainder(rest[2] - offset[2], 2 * math.pi)) < 1e-12
    # Bad input: a defined None.
    assert held_object_offset(offset, init, {"left": np.array([np.nan, 0.0, 0.0])}) is None
    assert held_object_offset([np.nan, 0, 0], init, init) is None


def test_partner_release_is_told_from_the_scene_model_hands():
    from anticipate.control.carried_object import partner_holds_table
    from anticipate.testing.people import standing_person

    table = (5.0, 2.0, 0.0)
    robot_xy = (3.9, 2.0)  # at the table's -x end: the partner holds the +x end at x = 5.8
    holding = standing_person(1, (6.1, 2.0), heading=math.pi)
    holding.keypoints[[9, 10], :2] = [[5.75, 2.25], [5.75, 1.75]]
    gone = standing_person(2, (7.5, 2.0))
    assert partner_holds_table([holding], table, 1.6, robot_xy, 0.5)
    assert not partner_holds_table([gone], table, 1.6, robot_xy, 0.5)
    assert not partner_holds_table([], table, 1.6, robot_xy, 0.5)
