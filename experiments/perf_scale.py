"""The sensor network's cost against its size: cameras and people in ``lab25``.

The variants are ``lab25`` itself with its first ``n`` cameras (:data:`CAMERA_COUNTS`; its first 8
are ``lab``'s) or with ``n`` people (:data:`PEOPLE_COUNTS`: the co-carrier and the first walkers,
or more walkers walking the existing walkers' loops from their middle waypoint on). Each variant
runs as the idle lab (:func:`anticipate.experiments.perf_lab.run_lab`, no mission) and its cost
is the sensor network's stages together per simulated second (:class:`StepSplit`'s
``SENSOR_PARTS``). The slope is a least-squares line's; growth is at most linear when the cost per
camera (per person) of the largest variant is no more than :data:`LINEAR_TOLERANCE` above the
smallest's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from anticipate.experiments.perf_lab import run_lab
from anticipate.scenario import load_scenario
from anticipate.scenario_specs import PersonSpec, Scenario

__all__ = ["CAMERA_COUNTS", "PEOPLE_COUNTS", "LINEAR_TOLERANCE", "camera_variant", "people_variant",
           "least_squares_slope", "unit_cost_growth", "bench_sensor_scaling"]

CAMERA_COUNTS = (8, 16, 25)
"""External cameras of the camera variants (6 people each)."""

PEOPLE_COUNTS = (2, 6, 10)
"""People of the people variants (25 cameras each)."""

LINEAR_TOLERANCE = 0.2
"""How much more the cost per unit of the largest variant may be than the smallest's and still
count as linear growth (run-to-run spread), relative."""


def camera_variant(scenario: Scenario, cameras: int) -> Scenario:
    """``scenario`` with its first ``cameras`` cameras.

    Raises:
        ValueError: It has fewer.
    """
    if not 0 < cameras <= len(scenario.cameras):
        raise ValueError(f"{scenario.name} has {len(scenario.cameras)} cameras, not {cameras}")
    return dataclasses.replace(scenario, name=f"{scenario.name}_cameras_{cameras}",
                               cameras=scenario.cameras[:cameras])


def _extra_walker(source: PersonSpec, person_id: str) -> PersonSpec:
    """A walker on ``source``'s route, starting at its middle waypoint and walking on from there
    (behind ``source``, 3 s later, when the route has one waypoint)."""
    wps = source.waypoints
    if len(wps) < 2:
        return dataclasses.replace(source, person_id=person_id, start_time=source.start_time + 3.0)
    m = len(wps) // 2
    x, y = wps[m].xy
    return dataclasses.replace(source, person_id=person_id, start=(float(x), float(y), 0.0),
                               waypoints=wps[m + 1:] + wps[:m + 1], start_time=source.start_time + 1.0)


def people_variant(scenario: Scenario, people: int) -> Scenario:
    """``scenario`` with ``people`` people: its co-carrier and first walkers, or all of them and
    more walkers on the walkers' routes (:func:`_extra_walker`).

    Raises:
        ValueError: ``people`` is not positive, or more walkers are wanted and it has none.
    """
    if people < 1:
        raise ValueError(f"people must be positive, got {people}")
    carriers = [s for s in scenario.people if s.role == "co-carrier"]
    walkers = [s for s in scenario.people if s.role == "scripted"]
    chosen = (carriers + walkers)[:people]
    if len(chosen) < people and not walkers:
        raise ValueError(f"{scenario.name} has no walkers to add more people from")
    k = 0
    taken = {s.person_id for s in scenario.people}
    while len(chosen) < people:
        pid = f"walker_extra_{k + 1}"
        if pid not in taken:
            chosen.append(_extra_walker(walkers[k % len(walkers)], pid))
        k += 1
    return dataclasses.replace(scenario, name=f"{scenario.name}_people_{people}", people=tuple(chosen))


def least_squares_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """The slope of the least-squares line through ``(x, y)``.

    Raises:
        ValueError: Fewer than two points, or every ``x`` the same.
    """
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if xa.shape != ya.shape or xa.size < 2:
        raise ValueError("least_squares_slope: needs two or more (x, y) points")
    dx = xa - xa.mean()
    var = float(dx @ dx)
    if var == 0.0:
        raise ValueError("least_squares_slope: every x is the same")
    return float(dx @ (ya - ya.mean())) / var


def unit_cost_growth(x: Sequence[float], y: Sequence[float]) -> float:
    """The cost per unit of the largest ``x`` over the smallest's: at most 1 (+ spread) when the
    cost grows at most linearly."""
    k_lo, k_hi = int(np.argmin(x)), int(np.argmax(x))
    return (y[k_hi] / x[k_hi]) / (y[k_lo] / x[k_lo])


def bench_sensor_scaling(scenario: Scenario | str = "lab25", seconds: float = 20.0, seed: int = 0) -> dict:
    """The sensor network's cost per simulated second for each variant (idle lab, ``seconds``).

    Returns:
        ``sensor_ms_per_s_cameras_<n>`` and ``sensor_ms_per_s_people_<n>`` (wall ms per simulated
        second), ``sensor_slope_ms_per_s_per_camera`` / ``..._per_person`` (least squares),
        ``sensor_unit_growth_cameras`` / ``..._people`` (:func:`unit_cost_growth`) and
        ``sensor_at_most_linear_cameras`` / ``..._people`` (1 or 0, :data:`LINEAR_TOLERANCE`).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    full = len(scenario.cameras)
    base_people = len(scenario.people)
    costs: dict[tuple[int, int], float] = {}

    def cost(cameras: int, people: int) -> float:
        if (cameras, people) not in costs:
            variant = people_variant(camera_variant(scenario, cameras), people)
            run = run_lab(variant, seconds, mission=False, seed=seed)
            costs[cameras, people] = 1e3 * run.split.sensor_seconds() / run.sim_s
        return costs[cameras, people]

    out: dict[str, float] = {}
    for axis, counts, key in (("cameras", CAMERA_COUNTS, lambda n: (n, base_people)),
                              ("people", PEOPLE_COUNTS, lambda n: (full, n))):
        ys = [cost(*key(n)) for n in counts]
        for n, v in zip(counts, ys, strict=True):
            out[f"sensor_ms_per_s_{axis}_{n}"] = v
        unit = axis[:-1] if axis == "cameras" else "person"
        out[f"sensor_slope_ms_per_s_per_{unit}"] = least_squares_slope(counts, ys)
        growth = unit_cost_growth(counts, ys)
        out[f"sensor_unit_growth_{axis}"] = growth
        out[f"sensor_at_most_linear_{axis}"] = float(growth <= 1.0 + LINEAR_TOLERANCE)
    return out
