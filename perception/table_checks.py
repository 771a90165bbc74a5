"""Checks and refinements of one view's table estimate: outlier test, ICP, top height, confidence.

:func:`check_table_estimate` rejects estimates whose reprojection error, quadrilateral IoU or side
lengths disagree with a table; :func:`estimate_tabletop_height` measures the top surface of a
lifted table in the instance's depth points; :func:`icp_refine_table` refines the pose by ICP of
the tabletop against those points; :func:`table_confidence` scores the estimate.
"""

from __future__ import annotations

import math

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.geometry import fold_pi, wrap_angle
from anticipate.perception.icp import icp_se2, rectangle_closest_points

__all__ = ["check_table_estimate", "icp_refine_table", "estimate_tabletop_height", "table_confidence"]


def check_table_estimate(ground_points: np.ndarray, reliable: np.ndarray, shift: int,
                         length: float, width: float, rms_px: float, iou: float,
                         cfg: PerceptionConfig) -> tuple[bool, float, str]:
    """Outlier rejection of one view's estimate.

    Rejects when the RMS reprojection error exceeds ``cfg.table_max_reproj_px``, when the IoU of
    the quadrilateral is below ``cfg.table_min_iou`` (a blob that is no quadrilateral, e.g. two
    tables merged), or when a measured side between two reliable corners differs from the known
    side by more than ``cfg.table_side_tolerance`` (relative).

    Returns:
        ``(ok, worst relative side error, reason)``.
    """
    if not np.isfinite(rms_px) or rms_px > cfg.table_max_reproj_px:
        return False, float("inf"), f"reprojection {rms_px:.1f} px"
    if iou < cfg.table_min_iou:
        return False, float("inf"), f"iou {iou:.2f}"
    worst = 0.0
    for i in range(4):
        j = (i + 1) % 4
        if not (reliable[i] and reliable[j]):
            continue
        measured = float(np.linalg.norm(ground_points[j, :2] - ground_points[i, :2]))
        expected = length if (i + shift) % 2 == 0 else width
        worst = max(worst, abs(measured - expected) / expected)
    if worst > cfg.table_side_tolerance:
        return False, worst, f"side error {worst:.2f}"
    return True, worst, ""


def icp_refine_table(pose: np.ndarray, points_world: np.ndarray, length: float, width: float,
                     height: float, iterations: int, max_shift: float = 0.08,
                     max_turn: float = math.radians(4.0)) -> tuple[np.ndarray, bool, float]:
    """3-DoF ICP of the tabletop mesh's top surface against the instance point cloud.

    The cloud's points within 5 cm of the tabletop height (at most 400, evenly subsampled) are
    projected on the ground plane and matched by :func:`anticipate.perception.icp.icp_se2` to
    their exact closest points on the top face of the tabletop
    (:func:`~anticipate.perception.icp.rectangle_closest_points`). The refinement is kept only
    when at least 80 % of the points match and it stays within ``max_shift`` and ``max_turn``
    of the PnP pose (ICP on a partly seen, featureless surface can slide; PnP then stays).

    Returns:
        ``(pose, applied, rms)``.
    """
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    top = pts[np.abs(pts[:, 2] - height) < 0.05]
    if len(top) < 30:
        return pose, False, float("inf")
    if len(top) > 400:
        top = top[np.linspace(0, len(top) - 1, 400).astype(int)]
    res = icp_se2(None, None, top[:, :2], pose, iterations=iterations, max_corr=0.08,
                  closest=rectangle_closest_points(length, width))
    dpos = float(np.hypot(*(res.pose[:2] - pose[:2])))
    dyaw = abs(wrap_angle(res.pose[2] - pose[2]))
    if res.inlier_fraction < 0.8 or dpos > max_shift or dyaw > max_turn or not np.isfinite(res.rms):
        return pose, False, res.rms
    return np.array([res.pose[0], res.pose[1], fold_pi(res.pose[2])]), True, res.rms


def estimate_tabletop_height(points_world: np.ndarray, nominal: float, thickness: float,
                             tolerance: float, min_points: int = 30) -> float:
    """The tabletop's top-surface height from the instance point cloud, or ``nominal``.

    The mask holds the top surface and the slab's visible side faces (up to ``thickness``
    lower); the points above the cloud's median minus the thickness are mostly the top, and
    their median is its height (for a tilted, carried table: the height at about its centre).
    A measured height within ``tolerance`` of ``nominal`` is the resting table: ``nominal`` is
    returned so that depth noise does not perturb the resting case. Too few valid points also
    give ``nominal``.

    Args:
        points_world: ``(N, 3)`` instance points in ``map`` (NaN rows ignored).
        nominal: The model's resting top height, m.
        thickness: Slab thickness, m.
        tolerance: Deviation below which the nominal height stands, m.
        min_points: Fewest valid points for a measurement.

    Returns:
        Height of the top surface, m.
    """
    pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
    z = pts[np.all(np.isfinite(pts), axis=1), 2]
    if len(z) < min_points:
        return float(nominal)
    top = z[z >= float(np.median(z)) - max(thickness, 0.01)]
    if len(top) < min_points:
        return float(nominal)
    measured = float(np.median(top))
    if abs(measured - nominal) <= tolerance:
        return float(nominal)
    return measured


def table_confidence(rms_px: float, iou: float, side_error: float, truncated: bool,
                     n_reliable: int, cfg: PerceptionConfig) -> float:
    r"""0..1 confidence of a view's estimate from reprojection, IoU and side-length agreement.

    .. math:: c = e^{-(r / r_{max})^2}
              \sqrt{\max\Big(0, \frac{\mathrm{IoU} - \mathrm{IoU}_{min}}{1 - \mathrm{IoU}_{min}}\Big)}
              \; e^{-(\varepsilon / \varepsilon_{max})^2}

    with ``r_max = cfg.table_max_reproj_px``, ``IoU_min = cfg.table_min_iou`` and
    ``epsilon_max = cfg.table_side_tolerance``; a table cut by the image border (or an occluder)
    gets ``c * 0.5 * n_reliable / 4``. Clipped to [0, 1].
    """
    conf = math.exp(-(rms_px / cfg.table_max_reproj_px) ** 2)
    conf *= max(0.0, (iou - cfg.table_min_iou) / max(1e-6, 1.0 - cfg.table_min_iou)) ** 0.5
    conf *= math.exp(-(side_error / cfg.table_side_tolerance) ** 2)
    if truncated:
        conf *= 0.5 * n_reliable / 4.0
    return float(np.clip(conf, 0.0, 1.0))
