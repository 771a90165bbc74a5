"""The sensor network's scene model: the object part is rebuilt only when a track changed."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from anticipate.config import Config
from anticipate.perception.fusion import ObjectObservation, ObjectTracker
from anticipate.sim.sensor_network import SensorNetwork


def _network_with_tracks():
    tracker = ObjectTracker(Config().perception)
    obs = [ObjectObservation("table", np.array([1.0, 2.0, 0.3]), 0.9, (1.6, 0.8, 0.75), 0.0,
                             object_hint="table_1"),
           ObjectObservation("chair", np.array([-1.0, 0.5, 1.0]), 0.8, (0.5, 0.5, 0.9), 0.0,
                             object_hint="chair_1")]
    for k in range(4):                      # confirmed after track_confirm_hits updates
        tracker.update([ObjectObservation(o.cls, o.pose, o.confidence, o.size, 0.5 * k,
                                          object_hint=o.object_hint) for o in obs], 0.5 * k)
    return SimpleNamespace(object_tracker=tracker, _scene_objects_cache=None), tracker


def _fresh(tracker):
    return tracker.objects()


def _same(a, b):
    return ([(o.object_id, o.cls, tuple(o.pose), o.size, o.stamp, o.confidence, o.covariance.tobytes())
             for o in a] ==
            [(o.object_id, o.cls, tuple(o.pose), o.size, o.stamp, o.confidence, o.covariance.tobytes())
             for o in b])


def test_scene_objects_cached_until_a_track_changes():
    net, tracker = _network_with_tracks()
    first = SensorNetwork._scene_objects(net)
    assert len(first) == 2 and _same(first, _fresh(tracker))
    again = SensorNetwork._scene_objects(net)
    assert again is not first and all(a is b for a, b in zip(again, first))   # cached objects

    tracker.tracks[0].kf.x[0, 0] += 0.25          # a carried object shifted in place
    moved = SensorNetwork._scene_objects(net)
    assert moved[0] is not first[0] and _same(moved, _fresh(tracker))
    assert moved[0].pose[0] == first[0].pose[0] + 0.25

    tracker.tracks[1].object_id = "chair_9"       # an identity restored by name
    renamed = SensorNetwork._scene_objects(net)
    assert renamed[1].object_id == "chair_9" and _same(renamed, _fresh(tracker))

    tracker.update([], 5.0)                        # an update (prediction, unseen time)
    assert _same(SensorNetwork._scene_objects(net), _fresh(tracker))
    tracker.tracks.pop(0)                          # a track dropped
    assert _same(SensorNetwork._scene_objects(net), _fresh(tracker))
