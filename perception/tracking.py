"""Constant-velocity Kalman filter building blocks shared by the object, person and robot trackers.

filterpy's helpers are not used for the model matrices (``kinematic_kf`` of filterpy 2.0 builds a
wrong H): F, Q and H are built here for a state ``(p_1..p_n, v_1..v_n)``.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

__all__ = ["cv_transition", "cv_process_noise", "cv_measurement", "make_cv_filter"]


def cv_transition(n: int, dt: float) -> np.ndarray:
    """``(2n, 2n)`` F of a constant-velocity model: p' = p + dt v, v' = v."""
    F = np.eye(2 * n)
    F[:n, n:] = np.eye(n) * dt
    return F


def cv_process_noise(n: int, dt: float, q) -> np.ndarray:
    """``(2n, 2n)`` Q of a white-acceleration model with spectral density ``q`` per axis."""
    qv = np.broadcast_to(np.asarray(q, dtype=float), (n,))
    Q = np.zeros((2 * n, 2 * n))
    for i in range(n):
        Q[i, i] = qv[i] * dt ** 3 / 3.0
        Q[i, i + n] = Q[i + n, i] = qv[i] * dt ** 2 / 2.0
        Q[i + n, i + n] = qv[i] * dt
    return Q


def cv_measurement(n: int) -> np.ndarray:
    """``(n, 2n)`` H measuring the positions of a constant-velocity state."""
    return np.hstack([np.eye(n), np.zeros((n, n))])


def make_cv_filter(position: np.ndarray, position_var, velocity_var) -> KalmanFilter:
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
