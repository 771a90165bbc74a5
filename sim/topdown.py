"""Top-down plots of a scenario and a run (matplotlib; callers choose the backend, e.g. Agg).

:func:`plot_topdown` draws, on one axes: walls and occluders, areas (shaded, labelled), layout
slots (dashed), furniture (rectangles with ids; initial poses from the scenario or current poses
given), cameras with their view direction, the robot's footprint and path, and the people with
their paths. The demo reuses it for ``DIR/topdown.png``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from anticipate.furniture import FURNITURE_SIZE
from anticipate.geometry import rectangle_corners
from anticipate.scenario_specs import PERSON_RADIUS, Scenario

if TYPE_CHECKING:  # (matplotlib is imported only when a plot is drawn)
    from matplotlib.axes import Axes

__all__ = ["plot_topdown", "save_topdown"]

_AREA_STYLE = {
    "table_pickup": ("#f3c98b", "table pickup"),
    "chair_pickup": ("#a9d3f5", "chair pickup"),
    "layout": ("#b8e0b0", "layout"),
}
_PERSON_COLORS = ["#1f4fbf", "#b33030", "#2f9944", "#997326", "#7f3f99"]


def plot_topdown(ax: Axes, scenario: Scenario, *,
                 objects: Mapping[str, Sequence[float]] | None = None,
                 robot_pose: Sequence[float] | None = None,
                 robot_radius: float | None = None,
                 robot_path: np.ndarray | None = None,
                 people: Mapping[str, Sequence[float]] | None = None,
                 people_paths: Mapping[str, np.ndarray] | None = None,
                 filled_slots: Sequence[str] = (),
                 show_cameras: bool = True,
                 title: str | None = None) -> None:
    """Draws the scenario (and optionally the state of a run) on ``ax``.

    Args:
        ax: A matplotlib axes.
        scenario: The scenario.
        objects: Object id -> current ``(x, y, theta)``; defaults to the scenario's initial poses.
        robot_pose: Current robot pose; defaults to the scenario's start.
        robot_radius: Footprint radius; defaults to the robot model's.
        robot_path: ``(N, 2+)`` robot positions over time.
        people: Person id -> current ``(x, y, theta)``; defaults to the scenario's starts.
        people_paths: Person id -> ``(N, 2+)`` positions over time.
        filled_slots: Slot ids drawn as filled (solid).
        show_cameras: Draw the external cameras.
        title: Axes title.
    """
    from matplotlib.patches import Circle, Polygon

    for name, poly in scenario.area_polygons.items():
        color, label = _AREA_STYLE.get(name, ("#dddddd", name))
        verts = np.asarray(poly)
        ax.add_patch(Polygon(verts, closed=True, facecolor=color, edgecolor="none", alpha=0.45, zorder=1))
        ax.text(verts[:, 0].min() + 0.1, verts[:, 1].max() - 0.1, label, ha="left", va="top",
                fontsize=8, color="#444444", zorder=2, style="italic")
    for wall in scenario.walls:
        ax.add_patch(Polygon(wall.corners(), closed=True, zorder=3,
                             facecolor="#a04040" if wall.occluder else "#555555",
                             edgecolor="none"))
    for slot in scenario.slots:
        size = FURNITURE_SIZE[slot.cls]
        corners = rectangle_corners(slot.pose, size[0], size[1])
        filled = slot.slot_id in filled_slots
        ax.add_patch(Polygon(corners, closed=True, fill=filled, facecolor="#7fbf7f" if filled else "none",
                             edgecolor="#2d7a2d", linestyle="--", linewidth=1.0, zorder=4))
        _arrow(ax, slot.pose, 0.3, "#2d7a2d", zorder=4)
        ax.text(slot.pose[0], slot.pose[1], slot.slot_id, fontsize=6, color="#2d7a2d",
                ha="center", va="center", zorder=4)
    for furniture in scenario.furniture:
        pose = np.asarray(objects[furniture.object_id] if objects and furniture.object_id in objects
                          else furniture.pose, dtype=float)
        corners = rectangle_corners(pose, furniture.size[0], furniture.size[1])
        color = "#c8964f" if furniture.cls == "table" else "#4f6fa8"
        ax.add_patch(Polygon(corners, closed=True, facecolor=color, edgecolor="black", linewidth=0.8,
                             alpha=0.9, zorder=5))
        _arrow(ax, pose, 0.3, "black", zorder=6)
        ax.text(pose[0], pose[1], furniture.object_id, fontsize=6, ha="center", va="center", zorder=6)
    if show_cameras:
        for cam in scenario.cameras:
            x, y = cam.position[:2]
            d = np.subtract(cam.look_at[:2], cam.position[:2])
            yaw = math.atan2(d[1], d[0])
            ax.plot([x], [y], marker="s", color="#222222", markersize=5, zorder=7)
            half = math.radians(cam.fov * cam.width / cam.height) / 2.0
            for a in (yaw - half, yaw + half):
                ax.plot([x, x + 1.2 * math.cos(a)], [y, y + 1.2 * math.sin(a)], color="#222222",
                        linewidth=0.6, zorder=7)
            ax.annotate("", xy=(x + 1.0 * math.cos(yaw), y + 1.0 * math.sin(yaw)), xytext=(x, y),
                        arrowprops=dict(arrowstyle="->", color="#222222", lw=0.8), zorder=7)
            ax.text(x, y, " " + cam.name, fontsize=6, zorder=7, va="bottom")
    if robot_path is not None and len(robot_path) > 1:
        rp = np.asarray(robot_path)
        ax.plot(rp[:, 0], rp[:, 1], color="#d62728", linewidth=1.0, zorder=8)
    rpose = np.asarray(robot_pose if robot_pose is not None else scenario.robot.start, dtype=float)
    rr = robot_radius if robot_radius is not None else scenario.robot.radius
    ax.add_patch(Circle((rpose[0], rpose[1]), rr, facecolor="#ff9896", edgecolor="#d62728", zorder=9))
    _arrow(ax, rpose, rr + 0.2, "#d62728", zorder=9)
    ax.text(rpose[0], rpose[1] - rr - 0.15, scenario.robot.model, fontsize=6, ha="center",
            va="top", color="#d62728", zorder=9)
    if scenario.robot.goal is not None:
        g = scenario.robot.goal
        ax.plot([g[0]], [g[1]], marker="x", color="#d62728", markersize=8, zorder=9)
    for k, spec in enumerate(scenario.people):
        color = _PERSON_COLORS[k % len(_PERSON_COLORS)]
        path = people_paths.get(spec.person_id) if people_paths else None
        if spec.waypoints:  # the scripted path, dotted
            pts = np.array([spec.start[:2]] + [w.xy for w in spec.waypoints])
            if spec.loop:
                pts = np.vstack([pts, pts[1:2]])
            ax.plot(pts[:, 0], pts[:, 1], color=color, linewidth=0.8, linestyle=":", zorder=8)
        if path is not None and len(path) > 1:  # the path walked so far, solid
            pp = np.asarray(path)
            ax.plot(pp[:, 0], pp[:, 1], color=color, linewidth=1.2, linestyle="-", zorder=8)
        pose = np.asarray(people[spec.person_id] if people and spec.person_id in people else spec.start,
                          dtype=float)
        ax.add_patch(Circle((pose[0], pose[1]), PERSON_RADIUS, facecolor=color, edgecolor="black", alpha=0.85,
                            zorder=10))
        _arrow(ax, pose, 0.45, color, zorder=10)
        label = spec.person_id + (" (co-carrier)" if spec.role == "co-carrier" else "")
        ax.text(pose[0] + 0.3, pose[1] + 0.3, label, fontsize=6, color=color, zorder=10)
    x0, x1, y0, y1 = scenario.bounds(margin=0.5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.set_title(title or f"scenario {scenario.name}")


def _arrow(ax: Axes, pose: ArrayLike, length: float, color: str, zorder: int) -> None:
    x, y, th = (float(v) for v in np.asarray(pose, dtype=float)[:3])
    ax.annotate("", xy=(x + length * math.cos(th), y + length * math.sin(th)), xytext=(x, y),
                arrowprops=dict(arrowstyle="->", color=color, lw=0.8), zorder=zorder)


def save_topdown(path: str | Path, scenario: Scenario, **kwargs: Any) -> None:
    """Draws :func:`plot_topdown` into a new figure and saves it to ``path`` (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    x0, x1, y0, y1 = scenario.bounds(margin=0.5)
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    fig, ax = plt.subplots(figsize=(12, max(4.0, 12 * aspect)))
    try:
        plot_topdown(ax, scenario, **kwargs)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
    finally:
        plt.close(fig)
