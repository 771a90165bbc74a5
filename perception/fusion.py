"""Fusion of per-view object estimates over cameras, then Kalman tracking per object.

Per-view estimates (tables, chairs) carry instance ids that mean nothing across cameras, so
:func:`fuse_object_observations` associates them by class and proximity, rejects those far from
the cluster's median and averages the rest weighted by confidence (yaw averaged on the circle,
with the 180 degree fold for tables). :class:`ObjectTracker` keeps one Kalman filter per object
(state ``x, y, theta``, a random walk whose noise depends on whether someone is at the object;
F and H built here) with track
management: tentative, confirmed after ``track_confirm_hits`` hits, dropped after
``track_lost_after`` seconds of misses *while the object's place was looked at* (objects nobody
re-observes keep their track: the sensor network renders sparsely). Identity survives moves
faster than the renders: an observation outside the gate that names (detector hint) a confirmed
track's object re-seeds that track when the caller says the object may have been moved, and a new
track named after an object confirmed before is confirmed at once (re-identified).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike
from scipy.optimize import linear_sum_assignment

from anticipate.config import PerceptionConfig
from anticipate.geometry import circular_mean, fold_pi, wrap_angle
from anticipate.scene import ObjectClass, SceneObject

__all__ = [
    "ObjectObservation",
    "fuse_object_observations",
    "ObjectTrack",
    "ObjectTracker",
]


@dataclass
class ObjectObservation:
    """One object pose estimate (one view, or fused over views).

    Attributes:
        cls: ``table`` or ``chair``.
        pose: ``(x, y, theta)`` in ``map``.
        confidence: 0..1 weight.
        size: ``(length, width, height)``.
        stamp: Capture time.
        object_hint: Simulator object id, if the detector knew one (a hint only).
        camera: Source camera (a fused observation lists several, comma-separated).
        sigma: Position std of the estimate, m (yaw std is ``sigma_yaw``).
        sigma_yaw: Yaw std, rad.
    """

    cls: str
    pose: np.ndarray
    confidence: float
    size: tuple[float, float, float]
    stamp: float
    object_hint: str | None = None
    camera: str = ""
    sigma: float = 0.02
    sigma_yaw: float = math.radians(1.0)
    n_views: int = 1
    """Views that agree on this observation (a fused one counts its members)."""

    @property
    def symmetry(self) -> int:
        """The class's yaw symmetry (2: theta and theta + pi are the same pose)."""
        return ObjectClass(self.cls).yaw_symmetry


def _yaw_dist(a: ArrayLike, b: ArrayLike, symmetry: int) -> np.ndarray:
    """Distance of yaws on the circle of period ``2 pi / symmetry``, in [0, pi / symmetry]."""
    period = 2.0 * np.pi / symmetry
    d = (np.asarray(a, float) - np.asarray(b, float)) % period
    return np.minimum(d, period - d)


def fuse_object_observations(observations: list[ObjectObservation],
                             cfg: PerceptionConfig) -> list[ObjectObservation]:
    r"""Per object: cross-view association, outlier rejection against the median, weighted mean.

    Association is greedy by confidence: an observation joins the first cluster of its class
    whose seed is within ``cfg.object_gate`` and that has no observation from the same camera
    yet. In each cluster the members farther than ``cfg.outlier_trans`` (or ``cfg.outlier_yaw``)
    from the cluster's median are rejected (with two members that disagree, the more confident
    one stays); the rest (``c_i`` their confidences) are averaged, the yaw by
    :func:`anticipate.geometry.circular_mean` with the same weights:

    .. math:: \bar p = \frac{\sum_i c_i p_i}{\sum_i c_i}, \quad
              \sigma = \Big(\sum_i \sigma_i^{-2}\Big)^{-1/2}, \quad
              c = 1 - \prod_i \big(1 - \operatorname{clip}(c_i, 0, 0.999)\big)

    Returns:
        One fused observation per cluster (its ``object_hint`` is the members' most common hint).
    """
    obs = [o for o in observations
           if o is not None and np.all(np.isfinite(np.asarray(o.pose, float))) and o.confidence > 0]
    obs.sort(key=lambda o: -o.confidence)
    clusters: list[list[ObjectObservation]] = []
    for o in obs:
        for cl in clusters:
            seed = cl[0]
            if seed.cls != o.cls:
                continue
            if np.hypot(*(np.asarray(seed.pose[:2]) - o.pose[:2])) > cfg.object_gate:
                continue
            if o.camera and any(m.camera == o.camera for m in cl):
                continue
            cl.append(o)
            break
        else:
            clusters.append([o])
    fused: list[ObjectObservation] = []
    for cl in clusters:
        sym = cl[0].symmetry
        poses = np.array([m.pose for m in cl], dtype=float)
        w = np.array([m.confidence for m in cl], dtype=float)
        if len(cl) >= 3:
            med_xy = np.median(poses[:, :2], axis=0)
            med_yaw = circular_mean(poses[:, 2], None, sym)
            # the circular "median": the member yaw closest to the mean of all
            med_yaw = poses[np.argmin(_yaw_dist(poses[:, 2], med_yaw, sym)), 2]
            keep = ((np.hypot(*(poses[:, :2] - med_xy).T) <= cfg.outlier_trans)
                    & (_yaw_dist(poses[:, 2], med_yaw, sym) <= cfg.outlier_yaw))
            if not keep.any():
                keep = np.zeros(len(cl), bool)
                keep[0] = True
        elif len(cl) == 2:
            agree = (np.hypot(*(poses[0, :2] - poses[1, :2])) <= cfg.outlier_trans
                     and _yaw_dist(poses[0, 2], poses[1, 2], sym) <= cfg.outlier_yaw)
            keep = np.array([True, bool(agree)])
        else:
            keep = np.array([True])
        members = [m for m, k in zip(cl, keep, strict=True) if k]
        P, wk = poses[keep], w[keep]
        xy = (wk[:, None] * P[:, :2]).sum(axis=0) / wk.sum()
        yaw = circular_mean(P[:, 2], wk, sym)
        hints = Counter(m.object_hint for m in members if m.object_hint)
        sigma = float(np.sqrt(1.0 / np.sum(1.0 / np.array([m.sigma for m in members]) ** 2)))
        sigma_yaw = float(np.sqrt(1.0 / np.sum(1.0 / np.array([m.sigma_yaw for m in members]) ** 2)))
        fused.append(ObjectObservation(
            cls=cl[0].cls, pose=np.array([xy[0], xy[1], yaw]),
            confidence=float(min(1.0, 1.0 - np.prod(1.0 - np.clip(wk, 0.0, 0.999)))),
            size=members[0].size, stamp=max(m.stamp for m in members),
            object_hint=hints.most_common(1)[0][0] if hints else None,
            camera=",".join(sorted({m.camera for m in members if m.camera})),
            sigma=sigma, sigma_yaw=sigma_yaw, n_views=sum(m.n_views for m in members)))
    return fused


@dataclass
class ObjectTrack:
    """A tracked object: a Kalman filter on its pose ``(x, y, theta)``.

    Attributes:
        track_id: Numeric id.
        object_id: Stable name (the detector's hint when it had one, else ``<cls>_t<n>``).
        cls: Class name.
        kf: The filter.
        size: Object model size.
        hits: Number of confirming views over the updates (a fused observation from k agreeing
            cameras counts k: independent confirmations).
        confirmed: Reached ``track_confirm_hits``.
        last_update: Stamp of the last update.
        last_predict: Time the filter was last predicted to.
        unseen_time: Time the object's place was looked at without finding it, s.
        confidence: Latest fused confidence.
        hints: How often each detector hint named this track's object.
    """

    track_id: int
    object_id: str
    cls: str
    kf: KalmanFilter
    size: tuple[float, float, float]
    hits: int = 1
    confirmed: bool = False
    last_update: float = 0.0
    last_predict: float = 0.0
    unseen_time: float = 0.0
    confidence: float = 0.0
    hints: Counter[str] = field(default_factory=Counter)

    @property
    def symmetry(self) -> int:
        """The class's yaw symmetry (2: theta and theta + pi are the same pose)."""
        return ObjectClass(self.cls).yaw_symmetry

    @property
    def pose(self) -> np.ndarray:
        """The filtered ``(x, y, theta)``, theta folded by the class's symmetry."""
        x = self.kf.x.ravel()
        th = fold_pi(x[2]) if self.symmetry == 2 else wrap_angle(x[2])
        return np.array([x[0], x[1], th])

    def to_scene_object(self, stamp: float | None = None) -> SceneObject:
        """The track as a scene object, stamped with its last update unless ``stamp`` is given."""
        length, width, height = self.size
        return SceneObject(object_id=self.object_id, cls=ObjectClass(self.cls), pose=self.pose,
                           size=(length, width, height), stamp=self.last_update if stamp is None else stamp,
                           covariance=np.array(self.kf.P[:3, :3], dtype=float),
                           confidence=float(self.confidence))


class ObjectTracker:
    """Kalman tracks of the furniture objects from fused observations.

    The state is the pose ``(x, y, theta)`` with a random-walk motion model (F = I, H = I):
    furniture stands still unless someone moves it, and then starts and stops abruptly, which a
    constant-velocity model overshoots. The process noise is that of a carried object
    (``move_speed``) for tracks that ``mobile(track)`` says someone is at, and a tiny drift
    otherwise, so a static object averages its observations and a carried one follows them.

    Args:
        cfg: Perception parameters (``track_confirm_hits``, ``track_lost_after``, ``object_gate``).
        move_speed: Typical speed of a moved object, m/s (position noise density ``speed^2``).
        turn_speed: Typical yaw rate of a moved object, rad/s.
        static_fraction: Process noise scale of an object nobody is at.
    """

    def __init__(self, cfg: PerceptionConfig, move_speed: float = 0.5, turn_speed: float = 0.5,
                 static_fraction: float = 1e-4) -> None:
        self.cfg = cfg
        self.move_speed = move_speed
        self.turn_speed = turn_speed
        self.static_fraction = static_fraction
        self._mobile: Callable[[ObjectTrack], bool] | None = None
        self.tracks: list[ObjectTrack] = []
        self._next_id = 1
        self._last_time: float | None = None
        self._known: set[str] = set()
        """Names of the objects whose tracks were confirmed (hint names only)."""

    def _new_track(self, o: ObjectObservation, now: float) -> ObjectTrack:
        kf = KalmanFilter(dim_x=3, dim_z=3)
        kf.x = np.array([o.pose[0], o.pose[1], o.pose[2]], dtype=float).reshape(3, 1)
        kf.P = np.diag([o.sigma ** 2, o.sigma ** 2, o.sigma_yaw ** 2])
        kf.F = np.eye(3)
        kf.H = np.eye(3)
        taken = {t.object_id for t in self.tracks}
        oid = o.object_hint if o.object_hint and o.object_hint not in taken else f"{o.cls}_t{self._next_id}"
        t = ObjectTrack(track_id=self._next_id, object_id=oid, cls=o.cls, kf=kf, size=o.size,
                        hits=max(1, o.n_views), last_update=now, last_predict=now,
                        confidence=o.confidence)
        if o.object_hint:
            t.hints[o.object_hint] += 1
        # re-identified: a track named after an object confirmed before (its old track was
        # dropped while it was carried out of sight) needs no new confirmation
        t.confirmed = t.hits >= self.cfg.track_confirm_hits or oid in self._known
        self._next_id += 1
        return t

    def _predict(self, t: ObjectTrack, now: float) -> None:
        dt = now - t.last_predict
        if dt <= 0:
            return
        scale = 1.0 if (self._mobile is None or self._mobile(t)) else self.static_fraction
        t.kf.F = np.eye(3)
        t.kf.Q = np.diag([self.move_speed ** 2, self.move_speed ** 2, self.turn_speed ** 2]) * dt * scale
        t.kf.predict()
        t.last_predict = now

    def _update(self, t: ObjectTrack, o: ObjectObservation, now: float) -> None:
        pred = t.kf.x.ravel()
        period = 2.0 * np.pi / t.symmetry
        # measurement yaw unwrapped to the branch nearest the prediction
        dyaw = (o.pose[2] - pred[2] + period / 2.0) % period - period / 2.0
        z = np.array([o.pose[0], o.pose[1], pred[2] + dyaw])
        t.kf.R = np.diag([o.sigma ** 2, o.sigma ** 2, o.sigma_yaw ** 2])
        t.kf.update(z.reshape(3, 1))
        t.kf.x[2, 0] = wrap_angle(t.kf.x[2, 0])
        t.hits += max(1, o.n_views)
        t.last_update = now
        t.unseen_time = 0.0
        t.confidence = o.confidence
        if o.object_hint:
            t.hints[o.object_hint] += 1
        if t.hits >= self.cfg.track_confirm_hits:
            t.confirmed = True

    def _relocate(self, t: ObjectTrack, o: ObjectObservation, now: float) -> None:
        """Re-seeds a confirmed track at an observation of its object found outside its gate
        (the object was carried or pushed farther than the gate between two sightings): the
        track keeps its identity and confirmation, its state restarts at the observation."""
        t.kf.x = np.array([o.pose[0], o.pose[1], o.pose[2]], dtype=float).reshape(3, 1)
        t.kf.P = np.diag([o.sigma ** 2, o.sigma ** 2, o.sigma_yaw ** 2])
        t.hits += max(1, o.n_views)
        t.last_update = now
        t.last_predict = now
        t.unseen_time = 0.0
        t.confidence = o.confidence
        if o.object_hint:
            t.hints[o.object_hint] += 1

    @staticmethod
    def _identity(t: ObjectTrack) -> str:
        """The name the track's observations give its object (its most common hint), else its id."""
        if t.hints:
            return max(sorted(t.hints), key=lambda h: t.hints[h])
        return t.object_id

    def update(self, observations: list[ObjectObservation], now: float,
               looked_at: Callable[[ObjectTrack], bool] | None = None,
               mobile: Callable[[ObjectTrack], bool] | None = None,
               relocatable: Callable[[ObjectTrack], bool] | None = None) -> None:
        """One tracking step at time ``now`` with fused observations.

        Tracks and observations of the same class are matched by the Hungarian method on the
        distance between the predicted and observed positions, gated by ``cfg.object_gate``.
        An unmatched observation that names (by its detector hint, the stand-in for
        re-identification by appearance) the object of an unmatched confirmed track of its class
        for which ``relocatable(track)`` holds (someone was moving that object) moves that track
        there (:meth:`_relocate`): identity and confirmation survive a carry or push faster than
        the renders (default: no relocation). Other unmatched observations start tentative
        tracks. An unmatched track accumulates unseen time (since the previous update, at most
        one ``cfg.object_rate`` period) only if ``looked_at(track)`` says a
        camera that should see it was processed (default: always); past
        ``cfg.track_lost_after`` it is dropped. ``mobile(track)`` tells whether someone may be
        moving the object (default: always, the cautious model).
        """
        self._mobile = mobile
        for t in self.tracks:
            self._predict(t, now)
        obs = [o for o in observations if np.all(np.isfinite(o.pose))]
        matched_t: set[int] = set()
        matched_o: set[int] = set()
        if self.tracks and obs:
            cost = np.full((len(self.tracks), len(obs)), 1e6)
            for i, t in enumerate(self.tracks):
                p = t.kf.x.ravel()[:2]
                for j, o in enumerate(obs):
                    if o.cls != t.cls:
                        continue
                    d = float(np.hypot(*(p - o.pose[:2])))
                    if d <= self.cfg.object_gate:
                        cost[i, j] = d
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols, strict=True):
                if cost[i, j] < 1e6:
                    self._update(self.tracks[i], obs[j], now)
                    matched_t.add(i)
                    matched_o.add(j)
        if relocatable is not None:
            for j, o in enumerate(obs):
                if j in matched_o or not o.object_hint:
                    continue
                for i, t in enumerate(self.tracks):
                    if (i not in matched_t and t.confirmed and t.cls == o.cls
                            and self._identity(t) == o.object_hint and relocatable(t)):
                        self._relocate(t, o, now)
                        matched_t.add(i)
                        matched_o.add(j)
                        break
        step = 0.0 if self._last_time is None else max(0.0, now - self._last_time)
        if self.cfg.object_rate > 0:
            # a miss counts one update period at most: after a long pause without renders (the
            # sensor network renders sparsely) a single miss must not drop a track at once
            step = min(step, 1.0 / self.cfg.object_rate)
        self._last_time = now
        keep: list[ObjectTrack] = []
        for i, t in enumerate(self.tracks):
            if i not in matched_t and (looked_at is None or looked_at(t)):
                t.unseen_time += step
            if t.unseen_time <= self.cfg.track_lost_after:
                keep.append(t)
        self.tracks = keep
        for j, o in enumerate(obs):
            if j not in matched_o:
                self.tracks.append(self._new_track(o, now))
        self._known.update(t.object_id for t in self.tracks
                           if t.confirmed and t.hints and t.object_id in t.hints)

    def objects(self, stamp: float | None = None, include_tentative: bool = False) -> list[SceneObject]:
        """Scene objects of the confirmed tracks (and tentative ones if asked)."""
        return [t.to_scene_object(stamp) for t in self.tracks
                if t.confirmed or include_tentative]
