"""Constant-velocity Kalman filter building blocks shared by the object, person and robot trackers.

filterpy's helpers are not used for the model matrices (``kinematic_kf`` of filterpy 2.0 builds a
wrong H): F, Q and H are built here for a state ``(p_1..p_n, v_1..v_n)``.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike

__all__ = ["cv_transition", "cv_process_noise", "cv_measurement", "make_cv_filter", "CV3_MEASUREMENT",
           "kf_predict", "kf_update", "kf_update_many", "CVPredictor"]


def cv_transition(n: int, dt: float) -> np.ndarray:
    r"""``(2n, 2n)`` F of a constant-velocity model: :math:`p' = p + \Delta t\, v`, :math:`v' = v`.

    .. math:: F = \begin{bmatrix} I_n & \Delta t\, I_n \\ 0 & I_n \end{bmatrix}
    """
    F = np.eye(2 * n)
    F[:n, n:] = np.eye(n) * dt
    return F


def cv_process_noise(n: int, dt: float, q: ArrayLike) -> np.ndarray:
    r"""``(2n, 2n)`` Q of a white-acceleration model with spectral density ``q_i`` per axis ``i``.

    .. math:: Q_i = q_i \begin{bmatrix} \Delta t^3 / 3 & \Delta t^2 / 2 \\
              \Delta t^2 / 2 & \Delta t \end{bmatrix}

    on the rows and columns ``(i, n + i)`` (position and velocity of axis ``i``).
    """
    qv = np.broadcast_to(np.asarray(q, dtype=float), (n,))
    Q = np.zeros((2 * n, 2 * n))
    for i in range(n):
        Q[i, i] = qv[i] * dt ** 3 / 3.0
        Q[i, i + n] = Q[i + n, i] = qv[i] * dt ** 2 / 2.0
        Q[i + n, i + n] = qv[i] * dt
    return Q


def cv_measurement(n: int) -> np.ndarray:
    """``(n, 2n)`` H measuring the positions of a constant-velocity state: ``[I_n 0]``."""
    return np.hstack([np.eye(n), np.zeros((n, n))])


def make_cv_filter(position: np.ndarray, position_var: ArrayLike, velocity_var: ArrayLike) -> KalmanFilter:
    """A filterpy KalmanFilter on ``(p, v)`` started at ``position`` with zero velocity."""
    p = np.asarray(position, dtype=float).ravel()
    n = len(p)
    kf = KalmanFilter(dim_x=2 * n, dim_z=n)
    kf.x = np.concatenate([p, np.zeros(n)]).reshape(-1, 1)
    kf.P = np.diag(np.concatenate([np.broadcast_to(np.asarray(position_var, float), (n,)),
                                   np.broadcast_to(np.asarray(velocity_var, float), (n,))]))
    kf.H = cv_measurement(n)
    kf.F = cv_transition(n, 0.0)
    return kf


def kf_predict(kf: KalmanFilter) -> None:
    """``kf.predict()`` of filterpy (no control input, no fading memory) without its
    bookkeeping: the same products in the same order."""
    F = kf.F
    kf.x = np.dot(F, kf.x)
    kf.P = np.dot(np.dot(F, kf.P), F.T) + kf.Q


CV3_MEASUREMENT = cv_measurement(3)
CV3_MEASUREMENT.setflags(write=False)
"""H of a 3D constant-velocity filter measuring the position (``[I 0]``): :func:`kf_update`
recognises it by identity and uses its structure."""


def kf_update_many(kfs: list[KalmanFilter], zs: list[np.ndarray]) -> None:
    """:func:`kf_update` of several filters measuring with :data:`CV3_MEASUREMENT` at once:
    stacked products, each the same as the filter's own (the others one by one)."""
    fast = [k for k, kf in enumerate(kfs) if kf.H is CV3_MEASUREMENT and kf.x.shape == (6, 1)]
    for k in sorted(set(range(len(kfs))) - set(fast)):
        kf_update(kfs[k], zs[k])
    if len(fast) < 2:
        for k in fast:
            kf_update(kfs[k], zs[k])
        return
    x = np.array([kfs[k].x for k in fast])
    P = np.array([kfs[k].P for k in fast])
    R = np.array([kfs[k].R for k in fast])
    y = np.array([zs[k] for k in fast]) - x[:, :3]
    PHT = P[:, :, :3]
    K = np.matmul(PHT, np.linalg.inv(P[:, :3, :3] + R))
    x = x + np.matmul(K, y)
    I_KH = np.repeat(np.eye(6)[None], len(fast), axis=0)
    I_KH[:, :, :3] -= K
    P = (np.matmul(np.matmul(I_KH, P), I_KH.transpose(0, 2, 1))
         + np.matmul(np.matmul(K, R), K.transpose(0, 2, 1)))
    for n, k in enumerate(fast):
        kfs[k].x, kfs[k].P = x[n], P[n]


def kf_update(kf: KalmanFilter, z: np.ndarray) -> None:
    """``kf.update(z)`` of filterpy (``z`` a column, ``kf.R`` and ``kf.H`` set) without its
    bookkeeping: the same products in the same order. With ``kf.H`` :data:`CV3_MEASUREMENT`
    the products with H are selections (``H x`` is ``x[:3]``, ``P H^T`` is ``P[:, :3]``,
    ``K H`` is ``[K 0]``: each sum has one non-zero term, the same value)."""
    H, P, R = kf.H, kf.P, kf.R
    if H is CV3_MEASUREMENT:
        y = z - kf.x[:3]
        PHT = P[:, :3]
        S = P[:3, :3] + R
        K = np.dot(PHT, np.linalg.inv(S))
        kf.x = kf.x + np.dot(K, y)
        I_KH = kf._I.copy()
        I_KH[:, :3] -= K
    else:
        y = z - np.dot(H, kf.x)
        PHT = np.dot(P, H.T)
        S = np.dot(H, PHT) + R
        K = np.dot(PHT, np.linalg.inv(S))
        kf.x = kf.x + np.dot(K, y)
        I_KH = kf._I - np.dot(K, H)
    kf.P = np.dot(np.dot(I_KH, P), I_KH.T) + np.dot(np.dot(K, R), K.T)


class CVPredictor:
    """The predict step of constant-velocity filters updated at a fixed rate: F and Q built once
    per step length (such a tracker sees only a few distinct ones, equal to 1e-9 s).

    Args:
        n: Position dimensions.
        accel_noise: Spectral density of the white acceleration per axis.
    """

    MAX_MODELS = 64

    def __init__(self, n: int, accel_noise: ArrayLike) -> None:
        self.n = int(n)
        self.accel_noise = accel_noise
        self._models: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def predict(self, kf: KalmanFilter, dt: float) -> None:
        """Predicts ``kf`` by ``dt`` seconds (:func:`kf_predict`)."""
        key = round(dt, 9)
        model = self._models.get(key)
        if model is None:
            if len(self._models) >= self.MAX_MODELS:
                self._models.clear()
            model = self._models[key] = (cv_transition(self.n, dt),
                                         cv_process_noise(self.n, dt, self.accel_noise))
        kf.F, kf.Q = model
        kf_predict(kf)
