"""Local cost map: marking, inflation, raytrace clearing, expiry, rolling window, cost to go."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _nav_sim import empty_room
from anticipate.config import NavConfig
from anticipate.control.cost_to_go import CostToGo
from anticipate.control.costmap import LETHAL_COST, LocalCostmap
from anticipate.robot.interface import LaserScan
from anticipate.robot.model import TIAGO

R = TIAGO.footprint_radius


def _costmap(**kw) -> LocalCostmap:
    cm = LocalCostmap(NavConfig(**kw), R)
    cm.recentre((0.0, 0.0))
    return cm


def test_mark_and_inflation_profile():
    cm = _costmap()
    cm.mark("virtual", np.array([[1.0, 0.0], [np.nan, 2.0]]), stamp=0.0)
    cm.update(0.0)
    assert cm.cost_at((1.0, 0.0)) == LETHAL_COST
    assert not cm.is_free((1.0 + R - 0.06, 0.0))          # robot centre inside the footprint
    assert cm.is_free((1.0 + R + 0.06, 0.0))
    far = 1.0 + R + cm.cfg.inflation_radius + 0.1
    assert cm.cost_at((far, 0.0)) == 0.0
    xs = np.linspace(1.0 + R + 0.06, far, 12)
    costs = cm.cost_at(np.stack([xs, np.zeros_like(xs)], axis=1))
    assert np.all(np.diff(costs) <= 1e-12) and costs[0] > 0.5   # exponential decay outward
    assert cm.cost_at((50.0, 0.0)) == 0.0                       # outside the window: unknown
    occ = cm.occupied_points()
    assert len(occ) == 1 and np.allclose(occ[0], [1.025, 0.025])


def test_expiry_and_reobservation():
    cm = _costmap(mark_expiry=0.5)
    cm.mark("laser", [[1.0, 1.0]], stamp=0.0)
    cm.mark("virtual", [[-1.0, 1.0]], stamp=0.0)
    cm.update(0.4)
    assert not cm.is_free((1.0, 1.0)) and not cm.is_free((-1.0, 1.0))
    cm.mark("laser", [[1.0, 1.0]], stamp=0.45)               # re-observed
    cm.update(0.8)
    assert not cm.is_free((1.0, 1.0))
    assert cm.is_free((-1.0, 1.0))                            # expired
    cm.clear_source("laser")
    cm.update(0.8)
    assert cm.is_free((1.0, 1.0))


def test_raytrace_clearing_is_per_source():
    cm = _costmap()
    cm.mark("laser", [[1.5, 0.0]], stamp=0.0)
    cm.mark("virtual", [[1.0, 0.0]], stamp=0.0)
    # A beam from the origin to (2.5, 0): passes the laser mark, which is cleared...
    cm.mark("laser", [[2.5, 0.0]], stamp=0.1, sensor_origin=(0.0, 0.0))
    cm.update(0.1)
    row, col, _ = cm.world_to_cell(np.array([1.5, 0.0]))
    assert not cm.active_marks("laser")[row, col]
    assert not cm.is_free((2.5, 0.0))
    # ... but the virtual layer is not a laser observation and stays.
    assert not cm.is_free((1.0, 0.0))
    assert cm.active_marks("virtual").sum() == 1


def test_scan_clears_free_beams_and_marks_returns():
    cm = _costmap()
    cm.mark("laser", [[1.0, 0.0], [0.0, 1.0]], stamp=0.0)
    # Robot at the origin facing +x; the only beam straight ahead has no return (inf) and clears
    # along its way; a beam to the left returns at 2 m.
    scan = LaserScan(ranges=np.array([np.inf, 2.0 - 0.0]), angle_min=0.0,
                     angle_increment=math.pi / 2, range_min=0.05, range_max=10.0, stamp=0.1,
                     origin=(0.0, 0.0, 0.1))
    n = cm.mark_scan(scan, (0.0, 0.0, 0.0))
    cm.update(0.1)
    assert n == 1
    assert cm.is_free((1.0, 0.0))                 # cleared by the free beam
    assert not cm.is_free((0.0, 2.0))             # the return
    row, col, _ = cm.world_to_cell(np.array([0.0, 1.0]))
    assert not cm.active_marks("laser")[row, col]
    assert cm.mark_scan(scan, (np.nan, 0.0, 0.0)) == 0


def test_rolling_window_keeps_world_positions():
    cm = _costmap()
    cm.mark("laser", [[1.0, 0.5]], stamp=0.0)
    assert cm.recentre((1.3, -0.4))
    cm.update(0.0)
    assert not cm.is_free((1.0, 0.5))
    assert len(cm.occupied_points()) == 1
    assert np.allclose(cm.occupied_points()[0], [1.025, 0.525])
    cm.recentre((20.0, 0.0))                      # moved far: the old mark left the window
    cm.update(0.0)
    assert len(cm.occupied_points()) == 0


def test_static_layer_and_extent():
    room = empty_room(10.0, 8.0)
    cm = LocalCostmap(NavConfig(), R, static_map=room)
    cm.recentre((1.0, 4.0))
    cm.update(0.0)
    assert not cm.is_free((0.1, 4.0))            # the wall at x = 0
    assert cm.is_free((1.0, 4.0))
    assert not cm.is_free((-1.0, 4.0))           # off the static map counts as occupied
    x0, x1, y0, y1 = cm.extent
    assert x1 - x0 == pytest.approx(6.0) and y1 - y0 == pytest.approx(6.0)
    assert cm.cost.shape == (120, 120)


def test_cost_to_go_goes_around_a_wall():
    cm = _costmap()
    wall = np.stack([np.full(41, 1.0), np.linspace(-1.0, 1.0, 41)], axis=1)
    cm.mark("virtual", wall, 0.0)
    cm.update(0.0)
    ctg = CostToGo(cm, (2.0, 0.0))
    straight = 2.0
    around = ctg.at((0.0, 0.0))
    assert np.isfinite(around) and around > straight + 1.0
    assert ctg.at((1.0, 0.0)) == np.inf                        # lethal cells are unreachable
    cm.mark("virtual", np.stack([np.linspace(-3, 3, 121), np.full(121, 1.5)], axis=1), 0.0)
    cm.mark("virtual", np.stack([np.linspace(-3, 3, 121), np.full(121, -1.5)], axis=1), 0.0)
    cm.update(0.0)
    assert CostToGo(cm, (2.0, 0.0)).at((0.0, 0.0)) == np.inf   # walled in
