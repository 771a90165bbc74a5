"""The sensor network's scene model: the object part is rebuilt only when a track changed
(sim/object_pipeline.py ``ObjectPipeline.scene_objects``)."""

from __future__ import annotations

import numpy as np

from anticipate.config import Config
from anticipate.furniture import CHAIR_SIZE, TABLE_SIZE
from anticipate.perception.fusion import ObjectObservation, ObjectTracker
from anticipate.sim.object_pipeline import ObjectPipeline


def _pipeline_with_tracks():
    tracker = ObjectTracker(Config().perception)
    obs = [ObjectObservation("table", np.array([1.0, 2.0, 0.3]), 0.9, TABLE_SIZE, 0.0,
                             object_hint="table_1"),
           ObjectObservation("chair", np.array([-1.0, 0.5, 1.0]), 0.8, CHAIR_SIZE, 0.0,
                             object_hint="chair_1")]
    for k in range(4):                      # confirmed after track_confirm_hits updates
        tracker.update([ObjectObservation(o.cls, o.pose, o.confidence, o.size, 0.5 * k,
                                          object_hint=o.object_hint) for o in obs], 0.5 * k)
    return ObjectPipeline(Config().perception, tracker), tracker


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
