"""The sensor network's scene model: the object part is rebuilt only when a track changed
(sim/object_pipeline.py ``ObjectPipeline.scene_objects``); tracks keep their tables through a carry
in the lab's eight views, the object pipeline and the render-scheduling policy fed with synthetic
observations instead of renders (sim/object_pipeline.py, sim/render_scheduling.py)."""

from __future__ import annotations

import math

import numpy as np

from anticipate.config import Config
from anticipate.furniture import CHAIR_SIZE, TABLE_SIZE
from anticipate.geometry import se2_compose
from anticipate.perception.fusion import ObjectObservation, ObjectTracker
from anticipate.scenario import load_scenario
from anticipate.sim.cameras import ExternalCamera
from anticipate.sim.object_pipeline import ObjectPipeline
from anticipate.sim.render_scheduling import RenderScheduler, TrackedObject
from anticipate.sim.view_geometry import MIN_OBJECT_AREA_PX, CameraModel, Window, expected_area

CFG = Config().perception


def _pipeline_with_tracks():
    tracker = ObjectTracker(CFG)
    obs = [ObjectObservation("table", np.array([1.0, 2.0, 0.3]), 0.9, TABLE_SIZE, 0.0,
                             object_hint="table_1"),
           ObjectObservation("chair", np.array([-1.0, 0.5, 1.0]), 0.8, CHAIR_SIZE, 0.0,
                             object_hint="chair_1")]
    for k in range(4):                      # confirmed after track_confirm_hits updates
        tracker.update([ObjectObservation(o.cls, o.pose, o.confidence, o.size, 0.5 * k,
                                          object_hint=o.object_hint) for o in obs], 0.5 * k)
    return ObjectPipeline(CFG, tracker), tracker


def _fresh(tracker):
    return tracker.objects()


def _same(a, b):
    return ([(o.object_id, o.cls, tuple(o.pose), o.size, o.stamp, o.confidence, o.covariance.tobytes())
             for o in a] ==
            [(o.object_id, o.cls, tuple(o.pose), o.size, o.stamp, o.confidence, o.covariance.tobytes())
             for o in b])


def test_scene_objects_cached_until_a_track_changes():
    pipeline, tracker = _pipeline_with_tracks()
    first = pipeline.scene_objects()
    assert len(first) == 2 and _same(first, _fresh(tracker))
    again = pipeline.scene_objects()
    assert again is not first and all(a is b for a, b in zip(again, first, strict=True))   # cached objects

    tracker.tracks[0].kf.x[0, 0] += 0.25          # a carried object shifted in place
    moved = pipeline.scene_objects()
    assert moved[0] is not first[0] and _same(moved, _fresh(tracker))
    assert moved[0].pose[0] == first[0].pose[0] + 0.25

    tracker.tracks[1].object_id = "chair_9"       # an identity restored by name
    renamed = pipeline.scene_objects()
    assert renamed[1].object_id == "chair_9" and _same(renamed, _fresh(tracker))

    tracker.update([], 5.0)                        # an update (prediction, unseen time)
    assert _same(pipeline.scene_objects(), _fresh(tracker))
    tracker.tracks.pop(0)                          # a track dropped
    assert _same(pipeline.scene_objects(), _fresh(tracker))


class _LabViews:
    """The sensor network's object updates in the lab's eight views, each rendered view replaced by
    the true poses of the tables it shows whole and large enough (nothing hides them but
    :attr:`hidden`: the carriers standing in the way).

    Args:
        tables: True ``(x, y, theta)`` of each table by id (a carry moves them in place).
    """

    def __init__(self, tables: dict[str, np.ndarray]) -> None:
        scenario = load_scenario("lab")
        self.cameras: dict[str, CameraModel] = {
            c.name: ExternalCamera(c.name, c.position, c.look_at, c.fov, c.width, c.height)
            for c in scenario.cameras}
        self.truth = tables
        self.hidden: set[str] = set()
        self.tracker = ObjectTracker(CFG)
        self.pipeline = ObjectPipeline(CFG, self.tracker)
        self.scheduler = RenderScheduler(CFG)

    def _shows(self, cam: CameraModel, pose: np.ndarray, scale: float, window: Window | None) -> bool:
        table = TrackedObject(0, "", "table", pose, TABLE_SIZE, True, 0.0)
        whole = expected_area(cam, table, CFG.table_top_thickness)
        part = expected_area(cam, table, CFG.table_top_thickness, 1.0, window)
        return whole * scale ** 2 >= MIN_OBJECT_AREA_PX and part >= 0.98 * whole

    def update(self, now: float, movers: dict[str, np.ndarray]) -> None:
        """One object update at ``now`` with the movers' poses (perfect person and robot tracks)."""
        jobs = self.pipeline.plan(self.scheduler, now, movers, self.cameras)
        observations, views = [], []
        for job in jobs:
            cam = self.cameras[job.camera]
            self.scheduler.rendered(job.camera, now, movers, job.movers)
            views.append((cam, job.scale, job.window))
            observations += [ObjectObservation("table", pose.copy(), 0.9, TABLE_SIZE, now,
                                               object_hint=oid, camera=job.camera)
                             for oid, pose in self.truth.items()
                             if oid not in self.hidden and self._shows(cam, pose, job.scale, job.window)]
        if views:
            self.pipeline.finish(self.scheduler, observations, now, views,
                                 [m[:2] for m in movers.values()])

    def error(self, object_id: str) -> float:
        """How far the scene model's ``object_id`` is from the table, m (inf when it has none)."""
        obj = next((o for o in self.pipeline.scene_objects() if o.object_id == object_id), None)
        return math.inf if obj is None else float(np.hypot(*(obj.pose[:2] - self.truth[object_id][:2])))


AWAY = {"robot": np.array([8.0, 4.0, math.pi]), "person_1": np.array([6.3, 6.4, math.nan])}
"""The robot and the co-carrier where the lab's mission starts, away from the tables."""


def _carriers(table: np.ndarray) -> dict[str, np.ndarray]:
    """The robot and the person at the two ends of a table, as they carry it."""
    half = TABLE_SIZE[0] / 2.0
    robot = se2_compose(table, np.array([-(half + 0.55), 0.0, 0.0]))
    person = se2_compose(table, np.array([half + 0.35, 0.0, 0.0]))
    return {"robot": robot, "person_1": np.array([person[0], person[1], math.nan])}


def _started(tables: dict[str, np.ndarray]) -> tuple[_LabViews, float]:
    """The lab's views past their start-up renders, the tables confirmed, the carriers at
    ``table_x`` (the last table given) for two seconds; and the time."""
    lab = _LabViews(tables)
    now = 0.0
    for _ in range(6):
        lab.update(now, AWAY)
        now += 0.5
    assert all(lab.error(oid) < 1e-6 for oid in tables)
    carried = list(tables.values())[-1]
    for _ in range(4):
        lab.update(now, _carriers(carried))
        now += 0.5
    return lab, now


def test_a_table_carried_across_the_gap_in_the_views_keeps_its_track():
    """The demo's table_1 carry to slot_t3 (0.4 m/s) crosses the lab's gap around (7, 4.7), where
    no view shows a table large enough and its carriers hide it from the views that might, for
    8 s. The track goes on with its carriers, seen or not. It stopped 2 s after the table was
    last seen and stayed behind, 4.5 m from the slot: the carriers out of contact with it and no
    view able to verify it there, nothing looked for the table again, and the placement read
    the stale pose."""
    start, slot = np.array([1.8, 8.8, math.pi / 2]), np.array([10.2, 2.1, math.pi / 2])
    table = start.copy()
    lab, now = _started({"table_1": table})
    steps = int(np.hypot(*(slot[:2] - start[:2])) / 0.4 / 0.5)
    worst = 0.0
    for k in range(steps + 1):
        table[:] = start + (slot - start) * (k / steps)
        lab.hidden = {"table_1"} if 19.0 <= now < 27.0 else set()
        lab.update(now, _carriers(table))
        worst = max(worst, lab.error("table_1"))
        now += 0.5
    assert worst < 0.3
    assert lab.error("table_1") < 0.02


def test_the_neighbour_of_a_lifted_table_keeps_its_track():
    """table_2 lifted away from table_1 standing 5 cm off: the carriers are in contact with both
    tracks, and table_1, hidden by them, is not seen for 4 s. Only the table nearest to the
    carriers goes with them; table_1's track was dragged along with table_2's until the
    carriers' contact with it ended."""
    table_1, table_2 = np.array([1.8, 8.8, math.pi / 2]), np.array([2.65, 8.8, math.pi / 2])
    slot = np.array([10.2, 5.6, math.pi / 2])
    start = table_2.copy()
    lab, now = _started({"table_1": table_1, "table_2": table_2})
    worst = 0.0
    for k in range(41):
        table_2[:] = start + (slot - start) * (k / 40)
        lab.hidden = {"table_1"} if k < 8 else set()
        lab.update(now, _carriers(table_2))
        worst = max(worst, lab.error("table_1"))
        assert lab.error("table_2") < 0.3
        now += 0.5
    assert worst < 0.05
