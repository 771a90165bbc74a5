r"""Person tracks from the sensor network: association, a Kalman filter per person, root velocity.

Each step :meth:`PersonTracker.update` takes the external cameras' :class:`KeypointView` s,
groups them per person and triangulates their keypoints
(:mod:`anticipate.perception.triangulation`, all persons in one batch), associates the
triangulated persons to tracks (Hungarian on the root distance, gated by ``person_max_gate``) and
filters each track's measured point with a constant-velocity Kalman filter on
``x = (p, v) = (x, y, z, v_x, v_y, v_z)``:

.. math:: x_{k+1} = \begin{bmatrix} I & \Delta t\, I \\ 0 & I \end{bmatrix} x_k + w_k,
          \qquad z_k = \begin{bmatrix} I & 0 \end{bmatrix} x_k + n_k

(white-acceleration process noise :math:`w_k`, :mod:`anticipate.perception.tracking`), giving the
root velocity and its covariance. Tracks coast while unseen and are dropped after
``track_lost_after`` seconds. Algorithm 1 filters these tracks
(:func:`anticipate.control.anticipation.filter_outlier`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from anticipate.config import PerceptionConfig
from anticipate.perception.keypoint_views import KeypointView, ViewBatch
from anticipate.perception.tracking import CV3_MEASUREMENT, CVPredictor, kf_update_many
from anticipate.perception.triangulation import TriangulatedPerson, cluster_indices, triangulate_batch
from anticipate.scene import Person

__all__ = ["PersonTrack", "PersonTracker"]


@dataclass
class PersonTrack:
    """A tracked person: the latest keypoints and a CV Kalman filter on the root."""

    track_id: int
    kf: KalmanFilter
    keypoints: np.ndarray
    keypoints_root: np.ndarray
    last_update: float
    last_predict: float
    hits: int = 1
    confirmed: bool = False
    hint: str | None = None

    def predicted_root(self) -> np.ndarray:
        """The filter's current track point ``(3,)`` (a copy)."""
        return self.kf.x[:3, 0].copy()

    def to_person(self, stamp: float) -> Person:
        """The track as a :class:`~anticipate.scene.Person` with the filter's velocity and covariances."""
        # coasting: the last keypoints move with the filtered track point
        shift = self.kf.x[:3, 0] - self.keypoints_root
        if not np.all(np.isfinite(shift)):
            shift = np.zeros(3)
        return Person(track_id=self.track_id, keypoints=self.keypoints + shift,
                      velocity=self.kf.x[3:, 0].copy(), stamp=stamp,
                      velocity_cov=np.array(self.kf.P[3:, 3:]),
                      position_cov=np.array(self.kf.P[:3, :3]))


class PersonTracker:
    """Tracks of persons from per-camera keypoint views (see the module docstring).

    Args:
        cfg: ``person_max_gate`` (association gate), ``track_lost_after``,
            ``track_confirm_hits``.
        accel_noise: White-acceleration process noise of the CV model, (m/s^2)^2 / Hz.
        sigma_multi: Root measurement std from >= 2 views when the views' noise is unknown, m.
        sigma_single: Root measurement std from one view with depth, m.
        pixel_noise: Detector pixel noise std (default ``cfg.keypoint_pixel_noise``): the
            measurement std of a multi-view root is derived from it and the views' distances.
    """

    def __init__(self, cfg: PerceptionConfig, accel_noise: float = 0.5,
                 sigma_multi: float = 0.03, sigma_single: float = 0.10,
                 pixel_noise: float | None = None) -> None:
        self.cfg = cfg
        self.pixel_noise = cfg.keypoint_pixel_noise if pixel_noise is None else pixel_noise
        self.accel_noise = accel_noise
        self.sigma_multi = sigma_multi
        self.sigma_single = sigma_single
        self.tracks: list[PersonTrack] = []
        self._next_id = 1
        self._predictor = CVPredictor(3, accel_noise)

    def _predict(self, t: PersonTrack, now: float) -> None:
        dt = now - t.last_predict
        if dt <= 0:
            return
        self._predictor.predict(t.kf, dt)
        t.last_predict = now

    def _sigma(self, p: TriangulatedPerson) -> float:
        """Measurement std of ``p``'s track point, m."""
        if not p.multi_view:
            return self.sigma_single
        if math.isfinite(p.sigma):
            return float(min(max(p.sigma, 0.015), self.sigma_single))
        return self.sigma_multi

    def _new(self, p: TriangulatedPerson, now: float) -> PersonTrack:
        kf = KalmanFilter(dim_x=6, dim_z=3)
        root = p.track_point
        kf.x = np.concatenate([root, np.zeros(3)]).reshape(6, 1)
        s = self._sigma(p)
        kf.P = np.diag([s ** 2] * 3 + [1.0] * 3)
        kf.H = CV3_MEASUREMENT
        t = PersonTrack(track_id=self._next_id, kf=kf, keypoints=p.keypoints.copy(),
                        keypoints_root=root.copy(), last_update=now, last_predict=now,
                        hint=p.hint)
        t.confirmed = t.hits >= self.cfg.track_confirm_hits
        self._next_id += 1
        return t

    def _multiview_sigma(self, views: list[KeypointView], point: np.ndarray) -> float:
        """Std of a triangulated torso point: per view ``noise_px * distance / f``, combined over
        the views (the depth direction is worse conditioned than the lateral ones; averaging the
        four torso keypoints does not make up for it, so no further reduction)."""
        centres = np.array([np.asarray(v.camera_pose, float)[:3, 3] for v in views]).reshape(-1, 3)
        focal = np.array([0.5 * (v.intrinsics.fx + v.intrinsics.fy) for v in views], dtype=float)
        return self._combined_sigma(centres, focal, point)

    def _batch_sigma(self, batch: ViewBatch, views: np.ndarray, point: np.ndarray) -> float:
        """:meth:`_multiview_sigma` of the views ``views`` (indices) of ``batch``."""
        return self._combined_sigma(batch.t[views], 0.5 * (batch.intr[views, 0] + batch.intr[views, 1]),
                                    point)

    def _combined_sigma(self, centres: np.ndarray, focal: np.ndarray, point: np.ndarray) -> float:
        r"""The torso point's std from the views' optical centres ``c_v`` ``(V, 3)`` and focal
        lengths ``f_v``, with the pixel noise :math:`\sigma_{px}`:

        .. math:: \sigma_v = \frac{\sigma_{px} \lVert c_v - p \rVert}{f_v}, \qquad
                  \sigma = \Big(\sum_v \max(\sigma_v, 10^{-4})^{-2}\Big)^{-1/2}
        """
        if len(centres) == 0:
            return float("nan")
        s = self.pixel_noise * np.linalg.norm(centres - point, axis=1) / np.maximum(focal, 1e-6)
        inv = float(np.sum(1.0 / np.maximum(s, 1e-4) ** 2))
        return 1.0 / math.sqrt(inv) if inv > 0 else float("nan")

    def update(self, views: list[KeypointView], now: float) -> list[TriangulatedPerson]:
        """One step: cluster views, triangulate, associate, filter; drops tracks unseen too long.

        Returns:
            The triangulated persons of this step (for diagnostics and benchmarks).
        """
        people: list[TriangulatedPerson] = []
        views = [v for v in views if v is not None]
        batch = ViewBatch(views)
        clusters = cluster_indices(batch, 0.6)
        for cl, (kp, nv) in zip(clusters, triangulate_batch(batch, clusters), strict=True):
            tp = TriangulatedPerson(kp, nv, now,
                                    hint=next((views[i].hint for i in cl if views[i].hint), None))
            if np.isfinite(tp.root).all():
                tp.sigma = self._batch_sigma(batch, cl, tp.root)
                people.append(tp)
        for t in self.tracks:
            self._predict(t, now)
        matched_t, matched_p = set(), set()
        if self.tracks and people:
            cost = np.full((len(self.tracks), len(people)), 1e6)
            gate = self.cfg.person_max_gate
            roots = [p.root[:2] for p in people]
            for i, t in enumerate(self.tracks):
                predicted = t.kf.x[:2, 0]
                for j, r in enumerate(roots):
                    diff = predicted - r
                    d = math.sqrt(diff.dot(diff))  # (as np.linalg.norm)
                    if d <= gate:
                        cost[i, j] = d
            rows, cols = linear_sum_assignment(cost)
            pairs = [(i, j) for i, j in zip(rows.tolist(), cols.tolist(), strict=True) if cost[i, j] < 1e6]
            sigmas = [self._sigma(people[j]) for _, j in pairs]
            for (i, _), s in zip(pairs, sigmas, strict=True):
                self.tracks[i].kf.R = np.eye(3) * s ** 2
            kf_update_many([self.tracks[i].kf for i, _ in pairs],
                            [people[j].track_point.reshape(3, 1) for _, j in pairs])
            for (i, j), s in zip(pairs, sigmas, strict=True):
                t, p = self.tracks[i], people[j]
                root = p.track_point
                dt = now - t.last_update
                if t.hits == 1 and dt > 1e-3:
                    # two-point start: the first velocity is the finite difference
                    t.kf.x[3:, 0] = (root - t.keypoints_root) / dt
                    t.kf.x[:3, 0] = root
                    var = min(1.0, 2.0 * s ** 2 / dt ** 2)
                    t.kf.P = np.diag([s ** 2] * 3 + [var] * 3)
                t.keypoints = p.keypoints.copy()
                t.keypoints_root = root.copy()
                t.last_update = now
                t.hits += 1
                t.confirmed = t.confirmed or t.hits >= self.cfg.track_confirm_hits
                matched_t.add(i)
                matched_p.add(j)
        self.tracks = [t for t in self.tracks if now - t.last_update <= self.cfg.track_lost_after]
        for j, p in enumerate(people):
            if j not in matched_p:
                self.tracks.append(self._new(p, now))
        return people

    def persons(self, now: float, include_tentative: bool = False) -> list[Person]:
        """The confirmed tracks as :class:`Person` (coasting ones predicted to ``now``)."""
        out = []
        for t in self.tracks:
            if not (t.confirmed or include_tentative):
                continue
            self._predict(t, now)
            out.append(t.to_person(now))
        return out
