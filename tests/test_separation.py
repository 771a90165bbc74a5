"""The speed-and-separation guard's maths and state (``anticipate.robot.separation``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anticipate.config import Config, apply_overrides
from anticipate.robot.separation import (
    SeparationGuard,
    SeparationParams,
    allowed_speed,
    limit_twist,
    person_separations,
    position_sigma,
    protective_separation,
)
from anticipate.testing.people import standing_person

P = SeparationParams(latency=0.15, deceleration=1.0, intrusion=0.2, unknown_person_speed=1.6,
                     track_sigma_z=2.0, localization_sigma_z=2.0, footprint_radius=0.3, resume_margin=0.1)


def point_person(track_id, xy, velocity=(0.0, 0.0), stamp=0.0, cov=None):
    """A person whose keypoints all sit at ``xy`` (so the separation is exact)."""
    person = standing_person(track_id, xy, velocity, stamp)
    person.keypoints[:, :2] = xy
    if cov is not None:
        person.position_cov = np.asarray(cov, dtype=float)
    return person


def test_the_protective_separation_is_the_iso_formula():
    # v_h (T_r + v_r/a) + v_r T_r + v_r^2 / 2a + C + Z_d + Z_r
    expected = 1.2 * (0.15 + 0.5) + 0.5 * 0.15 + 0.125 + 0.2 + 0.1 + 0.05
    assert protective_separation(0.5, 1.2, P, 0.1, 0.05) == pytest.approx(expected)
    assert protective_separation(-1.0, -1.0, P) == pytest.approx(0.2)  # moving away counts as zero


@pytest.mark.parametrize("d, v_h", [(0.5, 0.0), (1.0, 0.5), (2.5, 1.6), (6.0, 2.5), (0.35, 0.8)])
def test_the_allowed_speed_is_the_root_of_the_quadratic(d, v_h):
    v = allowed_speed(d, v_h, P, 0.05, 0.02)
    if protective_separation(0.0, v_h, P, 0.05, 0.02) > d:
        assert v == 0.0
        return
    assert v > 0.0
    assert protective_separation(v, v_h, P, 0.05, 0.02) == pytest.approx(d, abs=1e-9)
    assert protective_separation(v * 1.001, v_h, P, 0.05, 0.02) > d


def test_no_speed_is_allowed_inside_the_rest_separation_or_for_nan():
    assert allowed_speed(0.19, 0.0, P) == 0.0
    assert allowed_speed(float("nan"), 0.0, P) == 0.0
    assert allowed_speed(math.inf, 1.0, P) == math.inf


def test_the_position_sigma_is_the_worst_ground_axis():
    assert position_sigma(np.diag([0.04, 0.01, 9.0])) == pytest.approx(0.2)
    assert position_sigma(None) == 0.0
    assert position_sigma(np.full((3, 3), np.nan)) == math.inf


def test_the_twist_is_scaled_as_a_whole_toward_a_person():
    person = point_person(1, (2.3, 0.0), velocity=(-1.5, 0.0))  # d = 2.0 m straight ahead, coming
    out = limit_twist((1.0, 0.0, 0.6), (0.0, 0.0, 0.0), [person], P)
    factor = allowed_speed(2.0, 1.5, P)
    assert 0.0 < factor < 1.0
    assert out.scale == pytest.approx(factor)
    np.testing.assert_allclose(out.cmd, np.array([1.0, 0.0, 0.6]) * factor)
    assert out.track_id == 1 and out.distance == pytest.approx(2.0)
    assert not out.stopped


def test_the_component_toward_the_person_counts_in_map():
    # the robot faces +y; its lateral command -y in base_link drives toward +x in map
    person = point_person(4, (1.3, 0.0), velocity=(-1.0, 0.0))
    ahead = limit_twist((0.0, -0.8, 0.0), (0.0, 0.0, math.pi / 2), [person], P)
    away = limit_twist((0.0, 0.8, 0.0), (0.0, 0.0, math.pi / 2), [person], P)
    assert ahead.scale < away.scale < 1.0  # driving away, the base still needs T_s to stand
    standing = point_person(4, (1.3, 0.0))
    free = limit_twist((0.0, 0.8, 0.0), (0.0, 0.0, math.pi / 2), [standing], P)
    np.testing.assert_allclose(free.cmd, [0.0, 0.8, 0.0])


def test_passing_a_walker_sideways_leaves_time_to_stop():
    # 1 m/s across the line to a person 0.8 m away walking at 2 m/s straight at the robot
    walker = point_person(1, (1.1, 0.0), velocity=(-2.0, 0.0))
    out = limit_twist((0.0, 1.0, 0.0), (0.0, 0.0, 0.0), [walker], P)
    speed = float(np.hypot(*out.cmd[:2]))
    # the walker's travel until the base stands fits in the separation
    assert 2.0 * (P.latency + speed / P.deceleration) + P.intrusion == pytest.approx(0.8)


def test_turning_on_the_spot_approaches_nobody():
    out = limit_twist((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), [point_person(1, (0.8, 0.0))], P)
    np.testing.assert_allclose(out.cmd, [0.0, 0.0, 1.0])
    assert out.scale == 1.0 and not out.stopped


def test_a_person_inside_the_rest_separation_stops_the_base():
    out = limit_twist((-0.5, 0.0, 0.3), (0.0, 0.0, 0.0), [point_person(2, (0.45, 0.0))], P)
    assert out.stopped and out.scale == 0.0
    np.testing.assert_allclose(out.cmd, 0.0)
    assert out.track_id == 2 and out.distance == pytest.approx(0.15)
    assert out.required == pytest.approx(0.2 + P.resume_margin)  # where it resumes


def test_the_tracked_speed_is_used_not_the_default():
    fast = point_person(3, (3.3, 0.0), velocity=(-2.5, 0.0))  # at 2.5 m/s straight at the robot
    sep = person_separations((0.0, 0.0, 0.0), [fast], P)[0]
    assert sep.v_h == pytest.approx(2.5)
    unknown = point_person(3, (3.3, 0.0), velocity=(np.nan, 0.0))
    assert person_separations((0.0, 0.0, 0.0), [unknown], P)[0].v_h == pytest.approx(1.6)
    away = point_person(3, (3.3, 0.0), velocity=(1.0, 0.0))
    assert person_separations((0.0, 0.0, 0.0), [away], P)[0].v_h == 0.0


def test_uncertainty_and_age_bring_a_person_closer():
    base = limit_twist((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), [point_person(1, (1.5, 0.0), (-1.0, 0.0), 5.0)],
                       P, now=5.0)
    aged = limit_twist((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), [point_person(1, (1.5, 0.0), (-1.0, 0.0), 4.5)],
                       P, now=5.0)
    unsure = limit_twist((1.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                         [point_person(1, (1.5, 0.0), (-1.0, 0.0), 5.0, np.eye(3) * 0.01)], P, now=5.0,
                         pose_cov=np.eye(3) * 0.0025)
    assert base.scale < 1.0
    assert aged.distance == pytest.approx(base.distance - 0.5)
    assert aged.scale < base.scale
    assert unsure.scale < base.scale
    assert unsure.required == pytest.approx(base.required + 2 * 0.1 + 2 * 0.05)


def test_the_most_constraining_person_binds():
    near = point_person(1, (1.2, 0.0), velocity=(-1.0, 0.0))
    far = point_person(2, (0.0, 3.0))
    behind = point_person(3, (-0.7, 0.0))  # outside S_p(0), behind the motion
    out = limit_twist((0.7, 0.7, 0.0), (0.0, 0.0, 0.0), [far, near, behind], P)
    assert out.track_id == 1
    for person in (near, far):
        sep = person_separations((0.0, 0.0, 0.0), [person], P)[0]
        toward = float(out.cmd[:2] @ sep.direction)
        assert protective_separation(toward, sep.v_h, P, sep.z_d) <= sep.distance + 1e-9


def test_bad_inputs_are_safe():
    person = point_person(1, (2.0, 0.0))
    assert limit_twist((np.nan, 0.0, 0.0), (0, 0, 0), [person], P).cmd.tolist() == [0.0, 0.0, 0.0]
    stopped = limit_twist((0.5, 0.0, 0.0), (np.nan, 0.0, 0.0), [person], P)
    assert stopped.stopped and not np.any(stopped.cmd)
    assert limit_twist((0.5, 0.0, 0.0), (0, 0, 0), [], P).cmd.tolist() == [0.5, 0.0, 0.0]
    blind = standing_person(7, (0.5, 0.0))
    blind.keypoints[:] = np.nan
    assert limit_twist((0.5, 0.0, 0.0), (0, 0, 0), [blind], P).scale == 1.0  # nothing to keep away from
    unknown_cov = point_person(8, (3.0, 0.0), cov=np.full((3, 3), np.nan))
    assert limit_twist((0.5, 0.0, 0.0), (0, 0, 0), [unknown_cov], P).stopped


def test_the_exempt_person_is_left_out():
    guard = SeparationGuard(P)
    partner = point_person(5, (0.45, 0.0))
    guard.set_exempt([5])
    np.testing.assert_allclose(guard.limit((0.3, 0.0, 0.0), 0.0, (0, 0, 0), None, [partner]), [0.3, 0.0, 0.0])
    assert guard.status().exempt == (5,)
    guard.set_exempt(())
    assert not np.any(guard.limit((0.3, 0.0, 0.0), 0.1, (0, 0, 0), None, [partner]))
    assert guard.status().state == "stopped"
    locked = SeparationGuard(P, allow_exempt=False)
    locked.set_exempt([5])
    assert locked.status().exempt == ()


def test_the_base_resumes_only_once_the_person_is_clear_by_the_margin():
    guard = SeparationGuard(P)
    cmd = (0.5, 0.0, 0.0)
    rest = 0.2  # S_p(0) of a person standing still
    for t, d, state in [(0.0, rest - 0.05, "stopped"), (0.1, rest + 0.05, "stopped"),
                        (0.2, rest + 0.09, "stopped"), (0.3, rest + 0.12, "limiting"),
                        (0.4, rest + 0.05, "limiting"), (0.5, rest - 0.01, "stopped"), (0.6, 5.0, "clear")]:
        out = guard.limit(cmd, t, (0.0, 0.0, 0.0), None, [point_person(1, (P.footprint_radius + d, 0.0))])
        st = guard.status()
        assert st.state == state, (t, d)
        assert (not np.any(out)) == (state == "stopped")
    assert guard.status().stops == 2


def test_counts_cover_commands_that_asked_the_base_to_move():
    guard = SeparationGuard(P)
    near = [point_person(1, (0.4, 0.0))]
    guard.limit((0.0, 0.0, 0.0), 0.0, (0, 0, 0), None, near)  # standing still: nothing withheld
    assert guard.status().state == "stopped" and guard.status().stops == 0
    for k in range(1, 11):
        guard.limit((0.4, 0.0, 0.0), 0.05 * k, (0, 0, 0), None, near)
    st = guard.status()
    assert st.stops == 1
    assert st.limited_time == pytest.approx(0.45)
    guard.limit((0.4, 0.0, 0.0), 10.0, (0, 0, 0), None, near)  # a long gap counts at most MAX_INTERVAL
    assert guard.status().limited_time == pytest.approx(0.45 + 0.25)


def test_a_disabled_guard_passes_every_command():
    cfg = apply_overrides(Config(), {"separation": {"enabled": False}})
    guard = SeparationGuard.from_config(cfg)
    np.testing.assert_allclose(guard.limit((0.5, 0, 0), 0.0, (0, 0, 0), None, [point_person(1, (0.3, 0.0))]),
                               [0.5, 0, 0])
    assert guard.status().state == "clear"


def test_the_params_come_from_the_config():
    cfg = apply_overrides(Config(), {"tree": {"tick_rate": 10.0}, "separation": {"backend_delay": 0.05}})
    params = SeparationParams.from_config(cfg, footprint_radius=0.22)
    assert params.latency == pytest.approx(0.15)
    assert params.deceleration == cfg.robot.max_lin_acc
    assert params.footprint_radius == 0.22
    assert params.intrusion == cfg.separation.intrusion_distance


def test_a_navigation_is_held_until_it_could_drive_at_full_speed():
    guard = SeparationGuard(P)
    walker = point_person(1, (1.0, 0.0), velocity=(-1.0, 0.0))  # d = 0.7 m, coming at 1 m/s
    # driving at 0.6 m/s toward them needs more than 0.7 m: hold
    assert guard.hold_navigation((0.6, 0.0, 0.0), 0.0, (0, 0, 0), None, [walker], resume_speed=1.0)
    assert guard.status().state == "stopped" and guard.status().stops == 1
    # standing still now: at 0.7 m the rest separation fits, but 1 m/s straight at them does not
    assert guard.hold_navigation((0.0, 0.0, 0.0), 0.1, (0, 0, 0), None, [walker], resume_speed=1.0)
    clear = protective_separation(1.0, 1.0, P) + P.resume_margin + P.footprint_radius + 0.01
    assert not guard.hold_navigation((0.0, 0.0, 0.0), 0.2, (0, 0, 0), None,
                                     [point_person(1, (clear, 0.0), (-1.0, 0.0), 0.2)], resume_speed=1.0)
    assert guard.status().state == "clear"
    # driving away from a person who stands still: no hold
    assert not guard.hold_navigation((-0.6, 0.0, 0.0), 0.3, (0, 0, 0), None, [point_person(1, (0.8, 0.0))],
                                     resume_speed=1.0)
