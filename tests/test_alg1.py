"""Algorithm 1: the anticipatory virtual point cloud, checked against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anticipate.config import Alg1Config
from anticipate.control.anticipation import (
    _constant_arrays,
    anticipatory_cost_points,
    filter_outlier,
    inflation_radii,
    inflation_ring,
    naive_anticipatory_cost_points,
    prediction_steps,
)
from anticipate.scene import NUM_KEYPOINTS, Person


def _person(centre, velocity=(0.0, 0.0, 0.0), stamp=10.0, track_id=1, spread=0.1, rng=None):
    rng = rng or np.random.default_rng(0)
    kp = np.asarray(centre, dtype=float) + rng.uniform(-spread, spread, size=(NUM_KEYPOINTS, 3))
    kp[:, 2] = rng.uniform(0.1, 1.7, size=NUM_KEYPOINTS)
    return Person(track_id=track_id, keypoints=kp, velocity=np.asarray(velocity, dtype=float),
                  stamp=stamp)


def test_prediction_steps_inclusive():
    steps = prediction_steps(Alg1Config(t_pred=2.0, t_step=0.25))
    assert len(steps) == 9
    assert steps[0] == 0.0 and steps[-1] == pytest.approx(2.0)
    assert len(prediction_steps(Alg1Config(t_pred=0.3, t_step=0.1))) == 4


def test_hand_computed_single_keypoint():
    """Robot at (1, 2) facing +y; one valid-enough person: transform, extrapolate, inflate."""
    cfg = Alg1Config(t_pred=1.0, t_step=0.5, safety_margin=0.3, inflation_samples=4, ground_z=0.1)
    kp = np.full((NUM_KEYPOINTS, 3), np.nan)
    # 9 of 17 keypoints valid (>= half); only the first is used for the hand check below,
    # the others sit at the same place.
    kp[:9] = [3.0, 2.0, 1.0]
    person = Person(1, kp, velocity=np.array([0.0, 1.0, 0.0]), stamp=5.0)
    pts = anticipatory_cost_points([person], (1.0, 2.0, math.pi / 2), cfg, now=5.0)
    # map (3, 2) -> base_link: dx = 2, dy = 0, theta = 90 deg -> (0, -2); v (0, 1) -> (1, 0).
    # steps 0, 0.5, 1.0 -> centres (0, -2), (0.5, -2), (1, -2); ring r = 0.3 at 0, 90, 180, 270 deg.
    assert pts.shape == (9 * 3 * 5, 3)
    first = pts[:15]
    expected = []
    for cx in (0.0, 0.5, 1.0):
        for ox, oy in ((0, 0), (0.3, 0), (0, 0.3), (-0.3, 0), (0, -0.3)):
            expected.append((cx + ox, -2.0 + oy, 0.1))
    np.testing.assert_allclose(first, np.array(expected), atol=1e-12)
    assert np.all(pts[:, 2] == 0.1)


def test_filtering_range_incomplete_stale():
    cfg = Alg1Config(max_range=6.0)
    near = _person((2.0, 0.0, 0.0), track_id=1)
    far = _person((7.0, 0.0, 0.0), track_id=2)
    incomplete = _person((1.0, 1.0, 0.0), track_id=3)
    incomplete.keypoints[:9] = np.nan                      # 8 of 17 valid: fewer than half
    stale = _person((1.0, -1.0, 0.0), track_id=4, stamp=10.0 - 1.5)
    kept = filter_outlier([near, far, incomplete, stale], (0.0, 0.0, 0.0), cfg, now=10.0)
    assert [p.track_id for p in kept] == [1]
    pts = anticipatory_cost_points([far, incomplete, stale], (0.0, 0.0, 0.0), cfg, now=10.0)
    assert pts.shape == (0, 3)


def test_nan_keypoints_dropped_and_no_velocity_gives_current_only():
    cfg = Alg1Config(inflation_samples=8)
    p = _person((2.0, 0.0, 0.0), velocity=(np.nan, np.nan, np.nan))
    p.keypoints[[0, 3, 5]] = np.nan
    p.keypoints[7, 2] = np.nan                              # a partially NaN keypoint also drops
    pts = anticipatory_cost_points([p], (0.0, 0.0, 0.0), cfg, now=p.stamp)
    assert np.all(np.isfinite(pts))
    assert pts.shape == ((NUM_KEYPOINTS - 4) * 1 * 9, 3)   # current positions only, 9 ring points
    moving = _person((2.0, 0.0, 0.0), velocity=(1.0, 0.0, 0.0))
    pts_m = anticipatory_cost_points([moving], (0.0, 0.0, 0.0), cfg, now=moving.stamp)
    assert pts_m.shape == (NUM_KEYPOINTS * 9 * 9, 3)
    assert pts_m[:, 0].max() == pytest.approx(moving.keypoints[:, 0].max() + 2.0 + 0.3)


def test_empty_and_bad_robot_pose():
    cfg = Alg1Config()
    assert anticipatory_cost_points([], (0.0, 0.0, 0.0), cfg).shape == (0, 3)
    p = _person((1.0, 0.0, 0.0))
    assert anticipatory_cost_points([p], (np.nan, 0.0, 0.0), cfg).shape == (0, 3)
    assert naive_anticipatory_cost_points([], (0.0, 0.0, 0.0), cfg).shape == (0, 3)


def test_covariance_inflation_grows_and_caps():
    cfg = Alg1Config(covariance_inflation=True, covariance_z=2.0, safety_margin=0.3,
                     max_inflation=0.6, t_pred=2.0, t_step=1.0)
    p = _person((1.0, 0.0, 0.0), velocity=(0.5, 0.0, 0.0))
    p.position_cov = np.diag([0.01, 0.01, 0.0])
    p.velocity_cov = np.diag([0.0025, 0.0025, 0.0])
    r = inflation_radii([p], prediction_steps(cfg), cfg)[0]
    # sigma(0) = sqrt(0.02/2) = 0.1 -> 0.5; sigma(1) = sqrt((0.02 + 0.005)/2) -> 0.3 + 2*0.1118;
    # sigma(2) = sqrt((0.02 + 0.02)/2) = 0.1414 -> 0.583
    np.testing.assert_allclose(r, [0.5, 0.3 + 2 * math.sqrt(0.0125), 0.3 + 2 * math.sqrt(0.02)])
    p.velocity_cov = np.diag([1.0, 1.0, 0.0])
    r = inflation_radii([p], prediction_steps(cfg), cfg)[0]
    assert r[-1] == pytest.approx(0.6)
    p.position_cov = np.full((3, 3), np.nan)               # unknown covariance counts as zero
    p.velocity_cov = np.zeros((3, 3))
    np.testing.assert_allclose(inflation_radii([p], prediction_steps(cfg), cfg)[0], 0.3)


@pytest.mark.parametrize("cov", [False, True])
def test_vectorised_equals_naive(cov):
    rng = np.random.default_rng(42)
    cfg = Alg1Config(covariance_inflation=cov)
    persons = []
    for i in range(6):
        p = _person(rng.uniform(-5, 5, size=3), velocity=rng.uniform(-1.5, 1.5, size=3),
                    stamp=10.0 - 0.1 * i, track_id=i, rng=rng)
        p.keypoints[rng.random(NUM_KEYPOINTS) < 0.2] = np.nan
        p.position_cov = np.eye(3) * rng.uniform(0, 0.02)
        p.velocity_cov = np.eye(3) * rng.uniform(0, 0.05)
        persons.append(p)
    persons[2].velocity = np.array([np.nan, 0.0, 0.0])
    pose = (0.4, -0.3, 0.7)
    fast = anticipatory_cost_points(persons, pose, cfg, now=10.0)
    slow = naive_anticipatory_cost_points(persons, pose, cfg, now=10.0)
    assert len(fast) > 0
    np.testing.assert_allclose(fast, slow, atol=1e-12)


def test_constant_arrays_are_built_once_per_value():
    cfg = Alg1Config()
    steps, ring = _constant_arrays(cfg)
    assert np.array_equal(steps, prediction_steps(cfg)) and np.array_equal(ring, inflation_ring(cfg))
    assert _constant_arrays(Alg1Config())[0] is steps          # same values: the same arrays
    assert not steps.flags.writeable and not ring.flags.writeable
    cfg.t_pred, cfg.inflation_samples = 1.0, 4                 # an edited config: fresh arrays
    steps2, ring2 = _constant_arrays(cfg)
    assert np.array_equal(steps2, prediction_steps(cfg)) and len(ring2) == 5
