"""Anticipatory navigation cost map: the virtual point cloud of predicted person occupancy.

Paper Sec. III-C, Algorithm 1. The sensor network tracks persons (3D keypoints and root velocity);
the robot avoids where they are *and will be* over the next ``t_pred`` seconds by handing this
point cloud to its local cost map as one more obstacle source beside the laser scan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from anticipate.config import Alg1Config
from anticipate.scene import ROOT_KEYPOINTS, Person

__all__ = [
    "filter_outlier",
    "prediction_steps",
    "inflation_ring",
    "inflation_radii",
    "anticipatory_cost_points",
    "naive_anticipatory_cost_points",
]

_EMPTY = np.zeros((0, 3))


def prediction_steps(cfg: Alg1Config) -> np.ndarray:
    """The prediction offsets dt = 0, t_step, ..., t_pred (inclusive), seconds.

    A non-positive ``t_step`` or ``t_pred`` gives only dt = 0 (current positions).
    """
    if not (cfg.t_step > 0.0 and cfg.t_pred > 0.0) or not math.isfinite(cfg.t_step / cfg.t_pred):
        return np.zeros(1)
    # The small epsilon keeps t_pred itself when t_pred / t_step is an integer up to rounding.
    n = int(math.floor(cfg.t_pred / cfg.t_step + 1e-9))
    return np.arange(n + 1, dtype=float) * cfg.t_step


def inflation_ring(cfg: Alg1Config) -> np.ndarray:
    """Unit offsets ``(1 + n, 2)`` of the inflation: the centre, then ``n`` points on the circle."""
    n = max(int(cfg.inflation_samples), 0)
    ang = 2.0 * np.pi * np.arange(n) / max(n, 1)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return np.vstack([np.zeros((1, 2)), ring])


_CONSTANTS: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _constant_arrays(cfg: Alg1Config) -> tuple[np.ndarray, np.ndarray]:
    """:func:`prediction_steps` and :func:`inflation_ring` of ``cfg``, built once per value of
    the fields they depend on (the cache key: ``t_step``, ``t_pred``, ``inflation_samples``;
    a config edited in place gets fresh arrays). Read-only: callers must not modify them."""
    key = (cfg.t_step, cfg.t_pred, cfg.inflation_samples)
    found = _CONSTANTS.get(key)
    if found is None:
        steps, ring = prediction_steps(cfg), inflation_ring(cfg)
        steps.flags.writeable = False
        ring.flags.writeable = False
        if len(_CONSTANTS) > 64:  # configs swept in a test or a benchmark: stay small
            _CONSTANTS.clear()
        found = _CONSTANTS[key] = (steps, ring)
    return found


class _Tracks:
    """The persons' data stacked into arrays once (the vectorised path works on these).

    The covariance traces (``pos_var``, ``vel_var``) are only needed with
    ``alg1.covariance_inflation``; they are computed on first access.
    """

    __slots__ = ("persons", "keypoints", "velocity", "stamp", "_pos_var", "_vel_var")

    def __init__(self, persons: Sequence[Person]) -> None:
        n = len(persons)
        self.persons = list(persons)
        arrays = [np.asarray(p.keypoints, dtype=float) for p in persons]
        first = arrays[0].shape if arrays else None
        if (first is not None and len(first) == 2 and first[1] == 3
                and all(a.shape == first for a in arrays)):
            kp = np.stack(arrays)
        else:  # mixed keypoint counts or malformed rows: NaN-pad to a common K
            k_max = max((len(a) for a in arrays if a.ndim == 2 and a.shape[-1] == 3), default=0)
            kp = np.full((n, k_max, 3), np.nan)
            for i, a in enumerate(arrays):
                if a.ndim == 2 and a.shape[1] == 3:
                    kp[i, :len(a)] = a
        self.keypoints = kp
        vels = [np.asarray(p.velocity, dtype=float).reshape(-1) for p in persons]
        if vels and vels[0].shape[0] >= 2 and all(v.shape == vels[0].shape for v in vels):
            vel = np.stack(vels)[:, :2].copy()
        else:
            vel = np.full((n, 2), np.nan)
            for i, v in enumerate(vels):
                if v.shape[0] >= 2:
                    vel[i] = v[:2]
        self.velocity = vel
        self.stamp = np.array([float(p.stamp) for p in persons], dtype=float)
        self._pos_var: np.ndarray | None = None
        self._vel_var: np.ndarray | None = None

    @property
    def pos_var(self) -> np.ndarray:
        """``(P,)`` xy trace of each track's position covariance (0 when unknown)."""
        if self._pos_var is None:
            self._pos_var = np.array([_xy_variance(p.position_cov) for p in self.persons])
        return self._pos_var

    @property
    def vel_var(self) -> np.ndarray:
        """``(P,)`` xy trace of each track's velocity covariance (0 when unknown)."""
        if self._vel_var is None:
            self._vel_var = np.array([_xy_variance(p.velocity_cov) for p in self.persons])
        return self._vel_var

    def subset(self, keep: np.ndarray) -> _Tracks:
        out = object.__new__(_Tracks)
        out.persons = [p for p, k in zip(self.persons, keep, strict=True) if k]
        out.keypoints = self.keypoints[keep]
        out.velocity = self.velocity[keep]
        out.stamp = self.stamp[keep]
        out._pos_var = None if self._pos_var is None else self._pos_var[keep]
        out._vel_var = None if self._vel_var is None else self._vel_var[keep]
        return out


def _usable_mask(tracks: _Tracks, robot_xy: np.ndarray, cfg: Alg1Config, now: float) -> np.ndarray:
    kp = tracks.keypoints
    if kp.shape[1] == 0:
        return np.zeros(len(kp), dtype=bool)
    finite = np.isfinite(kp).all(axis=2)                                   # (P, K)
    complete = finite.sum(axis=1) >= cfg.min_keypoint_fraction * kp.shape[1]
    fresh = np.isfinite(tracks.stamp) & (now - tracks.stamp <= cfg.stale_after)
    # Root = hip centre, or the mean of the valid keypoints without both hips (scene.person_root).
    xy = np.where(finite[:, :, None], kp[:, :, :2], 0.0)
    count = np.maximum(finite.sum(axis=1), 1)[:, None]
    root = xy.sum(axis=1) / count
    hip_a, hip_b = ROOT_KEYPOINTS
    if kp.shape[1] > max(hip_a, hip_b):
        hips_ok = finite[:, hip_a] & finite[:, hip_b]
        root = np.where(hips_ok[:, None], 0.5 * (xy[:, hip_a] + xy[:, hip_b]), root)
    near = np.hypot(root[:, 0] - robot_xy[0], root[:, 1] - robot_xy[1]) <= cfg.max_range
    return complete & fresh & near


def _reference_time(persons: Sequence[Person], now: float | None) -> float:
    if now is not None:
        return float(now)
    stamps = [float(p.stamp) for p in persons if math.isfinite(float(p.stamp))]
    return max(stamps) if stamps else 0.0


def _finite_pose(robot_pose: ArrayLike) -> NDArray[np.float64] | None:
    pose = np.asarray(robot_pose, dtype=float).reshape(-1)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        return None
    return pose


def filter_outlier(persons: Sequence[Person], robot_pose: ArrayLike, cfg: Alg1Config,
                   now: float | None = None) -> list[Person]:
    """Algorithm 1, line 2: the tracks worth predicting.

    Drops tracks whose root is farther than ``cfg.max_range`` from the robot, that have fewer than
    ``cfg.min_keypoint_fraction`` of their keypoints valid (finite), or that are older than
    ``cfg.stale_after`` relative to ``now`` (default: the newest track stamp).

    Args:
        persons: Tracked persons in ``map``.
        robot_pose: Robot pose ``(x, y, theta)`` in ``map``.
        cfg: Algorithm 1 parameters.
        now: Reference time, s.

    Returns:
        The usable tracks, in input order (empty for a non-finite robot pose).
    """
    pose = _finite_pose(robot_pose)
    if pose is None or len(persons) == 0:
        return []
    keep = _usable_mask(_Tracks(persons), pose[:2], cfg, _reference_time(persons, now))
    return [p for p, k in zip(persons, keep, strict=True) if k]


def _sanitised_velocity(person: Person) -> np.ndarray | None:
    v = np.asarray(person.velocity, dtype=float).reshape(-1)
    if v.shape[0] < 2 or not np.all(np.isfinite(v[:2])):
        return None
    return v[:2]


def _xy_variance(cov: ArrayLike) -> float:
    c = np.asarray(cov, dtype=float)
    if c.shape != (3, 3) or not np.all(np.isfinite(c[:2, :2])):
        return 0.0
    return max(float(c[0, 0] + c[1, 1]), 0.0)


def inflation_radii(persons: Sequence[Person], steps: np.ndarray, cfg: Alg1Config) -> np.ndarray:
    r"""Safety margin ``(P, S)`` per person and prediction step.

    Without ``cfg.covariance_inflation`` this is ``cfg.safety_margin`` :math:`r_0` everywhere.
    With it (beyond the paper), the margin grows with the track's predicted position uncertainty
    under the constant-velocity model:

    .. math:: \sigma(\Delta t)^2 = \tfrac{1}{2}\operatorname{tr}_{xy}\big(P_{pos} + \Delta t^2 P_{vel}\big),
              \qquad r(\Delta t) = \operatorname{clip}\big(r_0 + z\,\sigma(\Delta t),\; r_0,\; \max(r_0, r_{max})\big)

    with :math:`z` = ``cfg.covariance_z`` and :math:`r_{max}` = ``cfg.max_inflation``. Unknown or
    invalid covariances count as zero. The trace is rotation invariant, so the ``map``
    covariance serves in ``base_link``.
    """
    if len(persons) == 0:
        return np.zeros((0, len(steps)))
    pos_var = np.array([_xy_variance(p.position_cov) for p in persons])
    vel_var = np.array([_xy_variance(p.velocity_cov) for p in persons])
    return _radii(pos_var, vel_var, np.asarray(steps, dtype=float), cfg)


def _radii(pos_var: np.ndarray, vel_var: np.ndarray, steps: np.ndarray,
           cfg: Alg1Config) -> np.ndarray:
    r0 = float(cfg.safety_margin)
    if not cfg.covariance_inflation:
        return np.full((len(pos_var), len(steps)), r0)
    sigma = np.sqrt(0.5 * (pos_var[:, None] + steps[None, :] ** 2 * vel_var[:, None]))
    grown = r0 + cfg.covariance_z * sigma
    return np.clip(grown, r0, max(r0, float(cfg.max_inflation)))


def anticipatory_cost_points(persons: Sequence[Person], robot_pose: ArrayLike, cfg: Alg1Config,
                             now: float | None = None) -> NDArray[np.float64]:
    r"""Algorithm 1 (paper Sec. III-C), lines 1-11: the virtual point cloud in ``base_link``.

    - line 1: start from an empty set of predicted keypoints;
    - line 2: ``filter_outlier`` removes far-away, incomplete and stale tracks;
    - line 4: ``transform_frame`` maps each track's keypoints and root velocity from ``map`` into
      ``base_link`` with the robot pose p_r;
    - lines 5-8: every keypoint is extrapolated to kp_local + dt * v_local for
      dt = 0, t_step, ..., t_pred (dt = 0 is line 5's current keypoints, so they appear once);
    - line 10: ``inflate_and_proj_to_ground``: each predicted keypoint becomes its centre plus a
      ring of ``inflation_samples`` points at the safety margin r, all at height ``ground_z``;
    - line 11 (publishing) is the caller's: hand the result to the robot's local cost map.

    For keypoint :math:`k` of a track with root velocity :math:`v` (both in ``map``), robot pose
    :math:`(x_r, \theta_r)`, step :math:`\Delta t` and ring point :math:`j` of :math:`n`:

    .. math:: p = R(-\theta_r)\,(k_{xy} - x_r) + \Delta t\, R(-\theta_r)\, v_{xy}
              + r(\Delta t) \begin{pmatrix} \cos(2\pi j / n) \\ \sin(2\pi j / n) \end{pmatrix},
              \qquad p_z = z_{ground}

    (the ring's centre point is :math:`p` without the last term; :math:`r` from
    :func:`inflation_radii`).

    Vectorised over persons x keypoints x steps x ring (no Python loop over points). NaN keypoints
    are dropped; a track whose velocity is not finite contributes its current keypoints only.

    Args:
        persons: Tracked persons; keypoints and velocity in ``map``.
        robot_pose: Robot pose ``(x, y, theta)`` in ``map``.
        cfg: Algorithm 1 parameters.
        now: Reference time for staleness (default: the newest track stamp).

    Returns:
        ``(N, 3)`` float array of points in ``base_link``, ordered person, keypoint, step, ring
        (``(0, 3)`` when no track is usable or the robot pose is not finite).
    """
    pose = _finite_pose(robot_pose)                                  # line 1: empty result
    if pose is None or len(persons) == 0:
        return _EMPTY.copy()
    tracks = _Tracks(persons)
    keep_track = _usable_mask(tracks, pose[:2], cfg, _reference_time(persons, now))  # line 2
    if not keep_track.any():
        return _EMPTY.copy()
    tracks = tracks.subset(keep_track)
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(th), math.sin(th)

    # line 4: transform_frame(P, p_r): map -> base_link, keypoints and root velocity
    dx = tracks.keypoints[:, :, 0] - x
    dy = tracks.keypoints[:, :, 1] - y
    kx, ky = c * dx + s * dy, -s * dx + c * dy                       # (P, K)
    has_vel = np.isfinite(tracks.velocity).all(axis=1)
    vel = np.where(has_vel[:, None], tracks.velocity, 0.0)
    vx, vy = c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1]   # (P,)

    steps, ring = _constant_arrays(cfg)                              # (S,), (R, 2)
    if cfg.covariance_inflation:
        radii = _radii(tracks.pos_var, tracks.vel_var, steps, cfg)   # (P, S)
    else:
        radii = np.full((len(kx), len(steps)), float(cfg.safety_margin))
    n_p, n_k = kx.shape
    out = np.empty((n_p, n_k, len(steps), len(ring), 3))
    # lines 5-8: kp_local + dt * v_local; line 10: + r(dt) * ring offset, z = ground
    # (the same additions in the same order as term by term: bit-identical to the loops)
    out[..., 0] = ((kx[:, :, None] + (steps[None, :] * vx[:, None])[:, None, :])[..., None]
                   + (radii[:, :, None] * ring[None, None, :, 0])[:, None, :, :])
    out[..., 1] = ((ky[:, :, None] + (steps[None, :] * vy[:, None])[:, None, :])[..., None]
                   + (radii[:, :, None] * ring[None, None, :, 1])[:, None, :, :])
    out[..., 2] = cfg.ground_z

    keypoint_ok = np.isfinite(tracks.keypoints).all(axis=2)          # NaN keypoints drop
    step_ok = has_vel[:, None] | (steps[None, :] == 0.0)             # no velocity: dt = 0 only
    keep = keypoint_ok[:, :, None] & step_ok[:, None, :]             # (P, K, S)
    if keep.all():
        return out.reshape(-1, 3)
    return out[keep].reshape(-1, 3)


def naive_anticipatory_cost_points(persons: Sequence[Person], robot_pose: ArrayLike, cfg: Alg1Config,
                                   now: float | None = None) -> NDArray[np.float64]:
    """A reference for :func:`anticipatory_cost_points`, not a second home of Algorithm 1: the
    paper's loops, one point at a time.

    Gives the same points in the same order; only the benchmark's speed-up ratio and the
    equality test use it, the robot never does.
    """
    valid_persons = filter_outlier(persons, robot_pose, cfg, now)
    x, y, th = (float(v) for v in np.asarray(robot_pose, dtype=float).reshape(-1)) \
        if valid_persons else (0.0, 0.0, 0.0)
    c, s = math.cos(th), math.sin(th)
    steps = [float(t) for t in prediction_steps(cfg)]
    n = max(int(cfg.inflation_samples), 0)
    ring = [(0.0, 0.0)] + [(math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n))
                           for k in range(n)]
    radii = inflation_radii(valid_persons, np.asarray(steps), cfg)
    points: list[tuple[float, float, float]] = []
    for i, person in enumerate(valid_persons):
        v = _sanitised_velocity(person)
        vx_l = vy_l = 0.0
        if v is not None:
            vx_l = c * v[0] + s * v[1]
            vy_l = -s * v[0] + c * v[1]
        for kp in np.asarray(person.keypoints, dtype=float):
            if not all(math.isfinite(float(q)) for q in kp):
                continue
            dx, dy = float(kp[0]) - x, float(kp[1]) - y
            lx, ly = c * dx + s * dy, -s * dx + c * dy
            for j, dt in enumerate(steps):
                if v is None and dt != 0.0:
                    continue
                px, py = lx + dt * vx_l, ly + dt * vy_l
                r = float(radii[i, j])
                for ox, oy in ring:
                    points.append((px + r * ox, py + r * oy, cfg.ground_z))
    return np.array(points, dtype=float).reshape(-1, 3)
