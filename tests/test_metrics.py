"""Clearance, placement error and summaries of the experiments' metrics."""

import math

import numpy as np
import pytest

from anticipate.app.metrics import ClearanceMonitor, PathMonitor, placement_error, summarise


def test_clearance_min_and_collision_count():
    m = ClearanceMonitor(robot_radius=0.27)
    kp = np.zeros((17, 3))
    kp[:, 0] = 2.0
    assert m.update([0, 0], [kp]) == pytest.approx(1.73)
    kp[:, 0] = 0.2
    m.update([0, 0], [kp])
    m.update([0, 0], [kp])
    kp[:, 0] = 3.0
    m.update([0, 0], [kp])
    kp[:, 0] = 0.1
    m.update([0, 0], [kp])
    assert m.collisions == 2
    assert m.min_clearance == pytest.approx(-0.17)


def test_clearance_ignores_nan_and_empty():
    m = ClearanceMonitor(robot_radius=0.27)
    assert m.update([0, 0], []) == math.inf
    kp = np.full((17, 3), np.nan)
    assert m.update([0, 0], [kp]) == math.inf
    assert m.collisions == 0


def test_placement_error_symmetry():
    t, y = placement_error([1.0, 1.0, math.pi + 0.01], [1.0, 1.03, 0.0], symmetry=2)
    assert t == pytest.approx(0.03) and y == pytest.approx(math.degrees(0.01))
    _, y1 = placement_error([0, 0, math.pi], [0, 0, 0], symmetry=1)
    assert y1 == pytest.approx(180.0)


def test_path_and_summary():
    p = PathMonitor()
    for x in range(4):
        p.update([x, 0, 0])
    assert p.length == pytest.approx(3.0)
    s = summarise([1.0, 2.0, 3.0, float("nan")])
    assert s["mean"] == 2.0 and s["n"] == 3 and s["median"] == 2.0
    assert math.isnan(summarise([])["mean"])
