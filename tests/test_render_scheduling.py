"""The render-scheduling policy on hand-made scenes, without PyBullet (sim/render_scheduling.py,
sim/view_geometry.py).

Two cameras 2.5 m high face each other across a 10 m room, tilted down; a table stands between
them. The policy is fed movers, tracks and times by hand, and told of the renders it asked for.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from anticipate.config import Config
from anticipate.furniture import TABLE_SIZE
from anticipate.geometry import rectangle_corners
from anticipate.perception.pointcloud import project_points
from anticipate.robot.interface import CameraIntrinsics
from anticipate.sim.render_scheduling import (
    SEARCH_TIME,
    RenderJob,
    RenderPlan,
    RenderScheduler,
    TrackedObject,
    carry_shift,
    mover_motion,
)
from anticipate.sim.view_geometry import (
    WINDOW_MARGIN,
    WINDOW_MAX_FRACTION,
    expected_area,
    scaled_image,
    view_window,
)

CFG = Config().perception
TILT = math.radians(20.0)


@dataclass
class Camera:
    """A fixed camera with the attributes the policy reads."""

    name: str
    position: np.ndarray
    pose: np.ndarray
    intrinsics: CameraIntrinsics = field(default_factory=lambda: CameraIntrinsics.from_fov(640, 480, 60.0))
    fov: float = 60.0
    near: float = 0.1
    far: float = 30.0


def _camera(name: str, x: float, facing: float) -> Camera:
    """A camera at ``(x, 0, 2.5)`` looking along ``facing`` * x (+1 or -1), tilted down by TILT."""
    c, s = math.cos(TILT), math.sin(TILT)
    z_axis = np.array([facing * c, 0.0, -s])   # optical axis
    x_axis = np.array([0.0, -facing, 0.0])     # image right
    y_axis = np.cross(z_axis, x_axis)          # image down
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x_axis, y_axis, z_axis
    pose[:3, 3] = (x, 0.0, 2.5)
    return Camera(name, pose[:3, 3].copy(), pose)


CAMERAS = {"west": _camera("west", 0.0, 1.0), "east": _camera("east", 10.0, -1.0)}


def _table(pose=(5.0, 0.0, 0.0), last_update: float = 0.0, track_id: int = 1) -> TrackedObject:
    return TrackedObject(track_id, "table_1", "table", np.array(pose, dtype=float), TABLE_SIZE, True,
                         last_update, {"table_1": 5})


def _person(x: float, y: float) -> dict[str, np.ndarray]:
    return {"person_1": np.array([x, y, math.nan])}


AWAY = _person(2.0, 4.0)            # 3.6 m from the table's footprint
AT_TABLE = _person(6.1, 0.0)        # 0.3 m beyond the table's +x end: in contact


def _execute(scheduler: RenderScheduler, plan: RenderPlan, now: float,
             movers: dict[str, np.ndarray]) -> list[RenderJob]:
    """What the sensor network does with a plan: render every job (here: only report it)."""
    for job in plan.jobs:
        scheduler.rendered(job.camera, now, movers, job.movers)
    return plan.jobs


def _started(movers=AWAY) -> RenderScheduler:
    """A scheduler past its start-up renders (every view once, at t = 0)."""
    scheduler = RenderScheduler(CFG)
    plan = scheduler.plan(0.0, movers, [_table()], CAMERAS)
    jobs = _execute(scheduler, plan, 0.0, movers)
    assert [(j.camera, j.scale, j.window, j.movers) for j in jobs] == [
        ("west", 1.0, None, None), ("east", 1.0, None, None)]
    scheduler.after_update(0.0, [_table()], {"west", "east"})
    return scheduler


def test_the_policy_needs_no_simulator():
    code = ("import sys, anticipate.sim.render_scheduling, anticipate.sim.view_geometry; "
            "sys.exit('pybullet' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_both_cameras_see_the_table():
    for cam in CAMERAS.values():
        assert expected_area(cam, _table(), CFG.table_top_thickness) > 1500.0


def test_a_still_scene_renders_nothing():
    scheduler = _started()
    for now in (0.5, 1.0, 5.0, 30.0):
        assert scheduler.plan(now, AWAY, [_table(last_update=now)], CAMERAS).jobs == []


def test_people_walking_past_without_contact_render_nothing():
    scheduler = _started()
    for k, x in enumerate(np.linspace(1.0, 9.0, 9)):
        assert scheduler.plan(0.5 * (k + 1), _person(x, 2.0), [_table()], CAMERAS).jobs == []


def test_motion_in_contact_starts_a_window_render_of_one_view():
    scheduler = _started()
    plan = scheduler.plan(0.5, AT_TABLE, [_table()], CAMERAS)
    assert len(plan.jobs) == CFG.object_max_views_per_update == 1
    job = plan.jobs[0]
    assert job.camera in CAMERAS and 0.0 < job.scale <= 1.0
    assert job.window is not None and job.movers == frozenset({"person_1"})
    assert scheduler.moved_tracks == {1}
    # rendered: the same mover standing still asks for no further motion view
    _execute(scheduler, plan, 0.5, AT_TABLE)
    again = scheduler.plan(1.0, AT_TABLE, [_table()], CAMERAS)
    assert [j for j in again.jobs if j.scale != 1.0 or j.window is None] == []


def test_a_settle_view_once_after_the_motion_stops():
    scheduler = _started()
    _execute(scheduler, scheduler.plan(0.5, AT_TABLE, [_table()], CAMERAS), 0.5, AT_TABLE)
    scheduler.after_update(0.5, [_table(last_update=0.5)], set())
    gone = _person(5.0, 3.0)  # let go and stepped back: no contact
    plan = scheduler.plan(1.0, gone, [_table(last_update=0.5)], CAMERAS)
    assert len(plan.jobs) == 1
    settle = plan.jobs[0]
    best = max(CAMERAS, key=lambda n: expected_area(CAMERAS[n], _table(), CFG.table_top_thickness))
    assert (settle.camera, settle.scale) == (best, 1.0) and settle.window is not None
    _execute(scheduler, plan, 1.0, gone)
    scheduler.after_update(1.0, [_table(last_update=1.0)], {settle.camera})  # seen where tracked
    assert scheduler.moved_tracks == set()
    for now in (1.5, 3.0, 10.0):
        assert scheduler.plan(now, gone, [_table(last_update=1.0)], CAMERAS).jobs == []


def test_a_settle_view_that_missed_is_retried_with_backoff_on_the_whole_image():
    scheduler = _started()
    _execute(scheduler, scheduler.plan(0.5, AT_TABLE, [_table()], CAMERAS), 0.5, AT_TABLE)
    gone = _person(5.0, 3.0)
    times = []
    for k in range(1, 80):
        now = 0.5 + 0.5 * k
        plan = scheduler.plan(now, gone, [_table()], CAMERAS)
        _execute(scheduler, plan, now, gone)
        scheduler.after_update(now, [_table()], {j.camera for j in plan.jobs})  # never seen again
        if plan.jobs:
            times.append((now, plan.jobs[0].window is None))
    period = CFG.render_settle_period
    assert [t for t, _ in times] == [1.0, 1.0 + period, 1.0 + 3 * period, 1.0 + 7 * period,
                                     1.0 + 15 * period]
    assert [whole for _, whole in times] == [False, True, True, True, True]


def test_a_mover_still_in_contact_gets_the_settle_view_checked_again():
    cfg = replace(CFG, render_settle_checks=2)
    scheduler = RenderScheduler(cfg)
    west = {"west": CAMERAS["west"]}  # one view: no motion view of a second one
    _execute(scheduler, scheduler.plan(0.0, AWAY, [_table()], west), 0.0, AWAY)
    _execute(scheduler, scheduler.plan(0.5, AT_TABLE, [_table()], west), 0.5, AT_TABLE)
    renders = []
    for k in range(1, 20):
        now = 0.5 + 0.5 * k
        plan = scheduler.plan(now, AT_TABLE, [_table(last_update=now)], west)
        _execute(scheduler, plan, now, AT_TABLE)
        scheduler.after_update(now, [_table(last_update=now)], {j.camera for j in plan.jobs})
        renders += [(now, j.scale) for j in plan.jobs]
    assert renders == [(1.0, 1.0), (1.0 + cfg.render_settle_period, 1.0)]
    assert scheduler.moved_tracks == set()


def test_search_near_the_movers_of_a_lost_moved_track_within_the_search_time():
    scheduler = _started()
    _execute(scheduler, scheduler.plan(0.5, AT_TABLE, [_table()], CAMERAS), 0.5, AT_TABLE)
    scheduler.after_update(0.5, [], set())  # the moved table's track was dropped
    carrier = _person(8.0, 0.5)              # carried it toward the east camera
    searched = []
    for k in range(1, 40):
        now = 0.5 + 0.5 * k
        plan = scheduler.plan(now, carrier, [], CAMERAS)
        _execute(scheduler, plan, now, carrier)
        searched += [(now, j.camera, j.scale, j.window) for j in plan.jobs]
    period = CFG.render_settle_period
    expected_times = [1.0 + k * period for k in range(int(SEARCH_TIME / period) + 1)
                      if 1.0 + k * period <= 0.5 + SEARCH_TIME]
    assert [t for t, *_ in searched] == expected_times
    assert {(cam, sc, win) for _, cam, sc, win in searched} == {("east", 1.0, None)}  # nearest, whole


def test_a_search_ends_when_the_object_is_confirmed_at_its_movers():
    scheduler = _started()
    _execute(scheduler, scheduler.plan(0.5, AT_TABLE, [_table()], CAMERAS), 0.5, AT_TABLE)
    scheduler.after_update(0.5, [], set())
    carrier = _person(8.0, 0.5)
    assert [j.camera for j in scheduler.plan(1.0, carrier, [], CAMERAS).jobs] == ["east"]
    found = TrackedObject(7, "table_t7", "table", np.array([8.0, 1.3, 0.0]), TABLE_SIZE, True, 1.0,
                          {"table_1": 3})
    assert [j for j in scheduler.plan(3.5, carrier, [found], CAMERAS).jobs if j.window is None] == []


def test_contact_holds_out_to_twice_the_distance_for_a_mover_already_in_contact():
    scheduler = RenderScheduler(CFG)
    reach = CFG.render_contact_distance
    between = _person(5.8 + 1.5 * reach, 0.0)
    assert scheduler.contacts(between, [_table()]) == {}
    scheduler.plan(0.0, AT_TABLE, [_table()], CAMERAS)  # in contact at this update
    assert scheduler.contacts(between, [_table()]) == {1: ["person_1"]}
    assert scheduler.contacts(_person(5.8 + 2.5 * reach, 0.0), [_table()]) == {}


def test_a_window_is_clipped_to_the_image():
    cam = CAMERAS["west"]
    w, h = cam.intrinsics.width, cam.intrinsics.height
    near_edge = _table(pose=(5.0, 3.0, 0.0))  # its grown box reaches past the image's left edge
    grown = rectangle_corners(near_edge.pose, TABLE_SIZE[0] + 2 * WINDOW_MARGIN, TABLE_SIZE[1] + 2 * WINDOW_MARGIN)
    uv, _ = project_points(np.column_stack([grown, np.zeros(4)]), cam.intrinsics, cam.pose)
    assert uv[:, 0].min() < 0.0 < uv[:, 0].max()
    window = view_window(cam, [near_edge])
    assert window is not None
    u0, v0, u1, v1 = window
    assert u0 == 0 and 0 <= v0 < v1 <= h and 0 < u1 <= w
    assert (u1 - u0) * (v1 - v0) <= WINDOW_MAX_FRACTION * w * h
    centred = view_window(cam, [_table()])
    assert centred is not None and centred[0] > 0 and centred[2] < w
    # at half resolution the same window covers half the pixels of a half-size image
    image, half = scaled_image(cam, 0.5, centred)
    assert (image.width, image.height) == (w // 2, h // 2)
    assert half == (centred[0] // 2, centred[1] // 2, -(-centred[2] // 2), -(-centred[3] // 2))


def test_a_window_larger_than_the_limit_is_the_whole_image():
    spread = [_table(pose=pose) for pose in ((2.0, 1.5, 0.0), (2.0, -1.5, 0.0), (8.0, 0.0, 0.0))]
    assert view_window(CAMERAS["west"], spread) is None
    assert view_window(CAMERAS["west"], spread[:1]) is not None
    assert view_window(CAMERAS["west"], []) is None


def test_mover_motion_counts_turns():
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.4, 0.2])
    assert mover_motion(None, b) == math.inf
    assert mover_motion(a, b) == pytest.approx(0.5 + 0.5 * 0.2)
    assert mover_motion(np.array([0.0, 0.0, math.nan]), np.array([0.3, 0.4, math.nan])) == pytest.approx(0.5)


def test_a_track_is_carried_along_only_by_two_movers_moving_alike():
    limit = CFG.render_moved_distance
    before = {"robot": np.array([0.0, 0.0, 0.0]), "person_1": np.array([2.0, 0.0, np.nan])}
    alike = {"robot": np.array([0.3, 0.1, 0.0]), "person_1": np.array([2.3, 0.1, np.nan])}
    assert carry_shift(["robot"], before, alike, limit) is None  # one mover: no shift
    apart = {"robot": np.array([-0.3, 0.0, 0.0]), "person_1": np.array([2.3, 0.0, np.nan])}
    assert carry_shift(["robot", "person_1"], before, apart, limit) is None  # not alike
    still = {"robot": np.array([0.3, 0.1, 0.0]), "person_1": np.array([2.02, 0.0, np.nan])}
    assert carry_shift(["robot", "person_1"], before, still, limit) is None  # one stood still
    assert carry_shift(["robot", "person_1"], before, alike, limit) == pytest.approx((0.3, 0.1))


def test_a_table_carried_between_two_movers_moves_its_track():
    movers = {"robot": np.array([3.8, 0.0, 0.0]), "person_1": np.array([6.2, 0.0, math.nan])}
    scheduler = _started(movers)
    table = _table(last_update=0.0)
    scheduler.plan(0.5, movers, [table], CAMERAS)  # both in contact at this update
    carried = {k: m + np.array([0.3, 0.0, 0.0]) for k, m in movers.items()}
    table = _table(last_update=0.5)
    plan = scheduler.plan(1.0, carried, [table], CAMERAS)
    assert plan.shifts == {1: pytest.approx((0.3, 0.0))}
    assert table.pose[0] == pytest.approx(5.3)


def test_a_moved_track_no_camera_verifies_is_searched_for_at_its_movers():
    """Its movers went on and no camera sees where it is tracked (a gap in the coverage): the
    object may have gone with them; the views at them are searched (it was dropped from the
    moved tracks without a render before: nothing ever looked for it again)."""
    gap = _table(pose=(5.0, 4.5, 0.0))  # beyond both views' sides
    assert all(expected_area(cam, gap, CFG.table_top_thickness) < 1500.0 for cam in CAMERAS.values())
    scheduler = _started()
    at_gap = _person(5.0, 5.2)
    scheduler.plan(0.5, at_gap, [gap], CAMERAS)
    scheduler.plan(1.0, _person(5.2, 5.3), [gap], CAMERAS)  # moves it: a moved track
    assert scheduler.moved_tracks == {1}
    went_on = _person(8.0, 0.5)  # far from the track, in the east view
    jobs = scheduler.plan(1.5, went_on, [gap], CAMERAS).jobs
    assert scheduler.moved_tracks == set() and jobs == []
    searched = scheduler.plan(2.0, went_on, [gap], CAMERAS).jobs
    assert [(j.camera, j.scale, j.window) for j in searched] == [("east", 1.0, None)]
