"""Performance figures of `anticipate bench perf` (SPEC section 11 budgets).

Each ``bench_*`` function returns a flat ``{name: number}`` dict for the ``metrics`` object.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["bench_alg1"]


def _alg1_scene(num_persons: int, seed: int = 0):
    from anticipate.scene import NUM_KEYPOINTS, Person

    rng = np.random.default_rng(seed)
    persons = []
    for i in range(num_persons):
        centre = np.array([rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0), 0.0])
        kp = centre + rng.normal(0.0, 0.15, size=(NUM_KEYPOINTS, 3))
        kp[:, 2] = np.linspace(0.1, 1.7, NUM_KEYPOINTS)
        persons.append(Person(track_id=i, keypoints=kp, velocity=rng.uniform(-1.2, 1.2, 3),
                              stamp=10.0))
    return persons


def bench_alg1(repeats: int = 200) -> dict:
    """Algorithm 1 for 10 persons x 17 keypoints x 9 steps (the SPEC budget case).

    Returns:
        ``alg1_median_ms``: median wall time of the vectorised function, ms;
        ``alg1_naive_ratio``: median time of the per-point loop over the vectorised one, measured
        in the same run; ``alg1_points``: size of the point cloud.
    """
    from anticipate.config import Alg1Config
    from anticipate.control.anticipation import (
        anticipatory_cost_points,
        naive_anticipatory_cost_points,
    )

    cfg = Alg1Config()
    persons = _alg1_scene(10)
    pose = np.array([0.5, -0.2, 0.3])
    repeats = max(int(repeats), 1)
    points = anticipatory_cost_points(persons, pose, cfg, now=10.0)  # warm-up
    fast = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        anticipatory_cost_points(persons, pose, cfg, now=10.0)
        fast.append(time.perf_counter() - t0)
    slow = []
    for _ in range(max(repeats // 10, 3)):
        t0 = time.perf_counter()
        naive_anticipatory_cost_points(persons, pose, cfg, now=10.0)
        slow.append(time.perf_counter() - t0)
    fast_med = float(np.median(fast))
    return {
        "alg1_median_ms": 1e3 * fast_med,
        "alg1_naive_ratio": float(np.median(slow)) / fast_med,
        "alg1_points": float(len(points)),
    }


if __name__ == "__main__":  # pragma: no cover - manual run
    print(bench_alg1())
