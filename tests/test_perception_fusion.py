"""Cross-view fusion and object tracks (perception/fusion.py)."""

import math

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.geometry import circular_mean, yaw_error_symmetric
from anticipate.perception.fusion import ObjectObservation, ObjectTracker, fuse_object_observations

CFG = PerceptionConfig()


def _obs(x, y, th, cam, conf=0.9, cls="table", hint=None, stamp=0.0):
    return ObjectObservation(cls=cls, pose=np.array([x, y, th]), confidence=conf,
                             size=(1.6, 0.8, 0.75), stamp=stamp, object_hint=hint, camera=cam)


def test_circular_mean_with_fold():
    # 0.01 and pi - 0.01 are 0.02 rad apart for a table
    m = circular_mean(np.array([0.01, math.pi - 0.01]), symmetry=2)
    assert yaw_error_symmetric(m, 0.0, 2) < 1e-9
    assert 0.0 <= m < math.pi
    m1 = circular_mean(np.array([3.1, -3.1]), symmetry=1)
    assert abs(abs(m1) - math.pi) < 1e-9


def test_fusion_rejects_outlier_and_weights():
    obs = [_obs(1.00, 2.00, 0.02, "a"), _obs(1.01, 2.01, math.pi - 0.01, "b"),
           _obs(1.30, 2.00, 0.5, "c", conf=0.95),  # outlier, even though most confident
           _obs(5.0, 5.0, 1.0, "a")]               # another table
    fused = fuse_object_observations(obs, CFG)
    assert len(fused) == 2
    near = min(fused, key=lambda o: np.hypot(o.pose[0] - 1, o.pose[1] - 2))
    assert np.hypot(near.pose[0] - 1.005, near.pose[1] - 2.005) < 0.01
    assert yaw_error_symmetric(near.pose[2], 0.005, 2) < math.radians(1)
    assert "c" not in near.camera.split(",")


def test_fusion_classes_never_merge_and_bad_input():
    obs = [_obs(1, 1, 0, "a", cls="table"), _obs(1.05, 1, 0, "b", cls="chair"),
           _obs(np.nan, 1, 0, "c"), _obs(1, 1, 0, "d", conf=0.0)]
    fused = fuse_object_observations(obs, CFG)
    assert sorted(o.cls for o in fused) == ["chair", "table"]
    assert fuse_object_observations([], CFG) == []


def test_tracker_confirm_fold_and_hint_id():
    tr = ObjectTracker(CFG)
    yaws = [0.01, math.pi - 0.01, 0.02, math.pi - 0.02, 0.0]
    for k, y in enumerate(yaws):
        tr.update([_obs(2.0, 1.0, y, "a", hint="table_3")], now=0.5 * k)
        if k + 1 < CFG.track_confirm_hits:
            assert tr.objects() == []
    objs = tr.objects()
    assert len(objs) == 1 and objs[0].object_id == "table_3"
    assert yaw_error_symmetric(objs[0].pose[2], 0.0, 2) < math.radians(1.0)
    assert 0.0 <= objs[0].pose[2] < math.pi
    assert np.hypot(objs[0].pose[0] - 2, objs[0].pose[1] - 1) < 0.01


def test_tracker_follows_moving_object():
    tr = ObjectTracker(CFG)
    for k in range(20):
        t = 0.5 * k
        tr.update([_obs(0.2 * t, 0.0, 0.3, "a")], now=t)
    o = tr.objects()[0]
    assert abs(o.pose[0] - 0.2 * 9.5) < 0.05


def test_track_lost_only_when_looked_at():
    tr = ObjectTracker(CFG)
    for k in range(4):
        tr.update([_obs(0, 0, 0, "a")], now=0.5 * k)
    # nobody re-renders its camera: the track stays however long
    for k in range(4, 40):
        tr.update([], now=0.5 * k, looked_at=lambda t: False)
    assert len(tr.objects()) == 1
    # now its camera is rendered and the object is gone: dropped after track_lost_after of
    # misses (each update counts one object_rate period at most: the first miss after a long
    # pause without renders does not drop it at once)
    period = 1.0 / CFG.object_rate
    t0 = 0.5 * 40
    tr.update([], now=t0, looked_at=lambda t: True)
    assert len(tr.objects()) == 1
    n = int(round(CFG.track_lost_after / period))
    for k in range(1, n):
        tr.update([], now=t0 + k * period, looked_at=lambda t: True)
    assert len(tr.objects()) == 1
    tr.update([], now=t0 + (n + 1) * period, looked_at=lambda t: True)
    assert tr.objects() == []


def test_cross_view_association_ignores_instance_ids():
    # per-camera instance ids mean nothing: two cameras, hints swapped, still one object each
    obs = [_obs(0, 0, 0.1, "a", hint="x"), _obs(0.01, 0, 0.1, "b", hint="y"),
           _obs(3, 0, 0.1, "a", hint="y"), _obs(3.01, 0, 0.1, "b", hint="x")]
    fused = fuse_object_observations(obs, CFG)
    assert len(fused) == 2


def _confirmed_tracker(x=2.0, y=1.0, hint="table_3"):
    tr = ObjectTracker(CFG)
    for k in range(CFG.track_confirm_hits):
        tr.update([_obs(x, y, 0.3, "a", hint=hint)], now=0.5 * k)
    assert [o.object_id for o in tr.objects()] == [hint]
    return tr


def test_observation_outside_gate_relocates_the_named_track_when_movable():
    tr = _confirmed_tracker()
    old_id = tr.tracks[0].track_id
    # carried 1.2 m between two sightings (beyond the 0.5 m gate)
    tr.update([_obs(3.2, 1.0, 0.35, "a", hint="table_3")], now=2.0, relocatable=lambda t: True)
    objs = tr.objects()
    assert len(objs) == 1 and len(tr.tracks) == 1
    assert tr.tracks[0].track_id == old_id and objs[0].object_id == "table_3"
    assert np.hypot(objs[0].pose[0] - 3.2, objs[0].pose[1] - 1.0) < 1e-6


def test_no_relocation_without_permission_or_other_name():
    tr = _confirmed_tracker()
    tr.update([_obs(3.2, 1.0, 0.3, "a", hint="table_3")], now=2.0, relocatable=lambda t: False)
    assert len(tr.tracks) == 2 and len(tr.objects()) == 1
    assert abs(tr.objects()[0].pose[0] - 2.0) < 1e-6  # the old track stays where it was
    tr2 = _confirmed_tracker()
    tr2.update([_obs(3.2, 1.0, 0.3, "a", hint="table_1")], now=2.0, relocatable=lambda t: True)
    assert len(tr2.tracks) == 2
    assert abs(min(t.pose[0] for t in tr2.tracks) - 2.0) < 1e-6


def test_new_track_of_a_known_object_is_confirmed_at_once():
    tr = _confirmed_tracker()
    # the old track is lost (looked at, unseen for longer than track_lost_after)
    for k in range(1, 20):
        tr.update([], now=1.0 + 0.5 * k)
    assert tr.tracks == []
    tr.update([_obs(6.0, 1.0, 0.3, "a", hint="table_3")], now=10.0)
    objs = tr.objects()
    assert [o.object_id for o in objs] == ["table_3"]
    # an object never confirmed before still needs its hits
    tr.update([_obs(9.0, 9.0, 0.3, "a", hint="table_9"), _obs(6.0, 1.0, 0.3, "b", hint="table_3")],
              now=10.5)
    assert [o.object_id for o in tr.objects()] == ["table_3"]
