"""Navigation around the perceived furniture: the cost-map navigator with tables and chairs as obstacles.

The laser sees little of a table (thin legs below a tabletop that the base does not fit under),
so :class:`FurnitureAwareNavigator` adds the tables and chairs of the scene model (perception's
estimates, never ground truth) to the navigation maps: into the global planner's map when a
navigation starts (re-planned when the goal moves to another object) and as one more cost-map
source (``furniture``) re-marked at the replan rate. The object the goal is next to (within
``goal_clearance`` of its footprint: the one to grasp or to leave) is left out, or the goal would
lie in its inflation.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.control.costmap import LocalCostmap
from anticipate.control.global_planner import GlobalPlanner
from anticipate.control.navigator import BackendNavigator
from anticipate.geometry import inverse_transform_points, rectangle_corners
from anticipate.robot.interface import ActionStatus, RobotState
from anticipate.scene import SceneModel, SceneObject, StaticMap

__all__ = ["FurnitureAwareNavigator"]


class FurnitureAwareNavigator:
    """The cost-map navigator with the perceived furniture as obstacles (see the module docstring).

    A :class:`~anticipate.control.navigator_protocol.NavigatorProtocol`, like the
    :class:`~anticipate.control.navigator.BackendNavigator` it wraps.

    Args:
        inner: The :class:`~anticipate.control.navigator.BackendNavigator`.
        static_map: Walls and fixed obstacles.
        config: The typed config.
        footprint_radius: Robot base radius, m.
        scene_source: Returns the current scene model.
        goal_clearance: Objects whose footprint is this close to the goal are left out, m.

    Attributes:
        replans: Times the navigation maps were rebuilt.
    """

    def __init__(self, inner: BackendNavigator, static_map: StaticMap, config: Config,
                 footprint_radius: float, scene_source: Callable[[], SceneModel],
                 goal_clearance: float = 0.6) -> None:
        self.inner = inner
        self.static_map = static_map
        self.config = config
        self.footprint_radius = float(footprint_radius)
        self.scene_source = scene_source
        self.goal_clearance = float(goal_clearance)
        self._points = np.zeros((0, 2))
        self._excluded: str | None = None
        self._goal: np.ndarray | None = None
        self._next_mark = -math.inf
        self.replans = 0

    # ---- furniture -----------------------------------------------------------------------
    def _objects(self) -> list[SceneObject]:
        try:
            return list(self.scene_source().objects)
        except Exception:  # a scene model that cannot be read adds nothing
            return []

    @staticmethod
    def _footprint_distance(obj: SceneObject, xy: np.ndarray) -> float:
        local = inverse_transform_points(obj.pose, np.asarray(xy, float)[None, :2])[0]
        dx = max(abs(local[0]) - 0.5 * obj.size[0], 0.0)
        dy = max(abs(local[1]) - 0.5 * obj.size[1], 0.0)
        return float(math.hypot(dx, dy))

    def _nearest_to_goal(self, objects: list[SceneObject], goal: np.ndarray) -> str | None:
        best: tuple[float, str] | None = None
        for obj in objects:
            d = self._footprint_distance(obj, goal[:2])
            if d < self.goal_clearance and (best is None or d < best[0]):
                best = (d, obj.object_id)
        return None if best is None else best[1]

    def _rebuild(self, goal: np.ndarray) -> None:
        objects = self._objects()
        self._excluded = self._nearest_to_goal(objects, goal)
        kept = [o for o in objects if o.object_id != self._excluded and np.all(np.isfinite(o.pose))]
        sm = self.static_map
        occ = np.array(sm.occupancy, dtype=bool, copy=True)
        res = float(sm.resolution)
        outline = []
        for obj in kept:
            length, width = float(obj.size[0]), float(obj.size[1])
            corners = rectangle_corners(obj.pose, length, width)
            lo = np.floor((corners.min(axis=0) - np.asarray(sm.origin)) / res).astype(int)
            hi = np.ceil((corners.max(axis=0) - np.asarray(sm.origin)) / res).astype(int)
            c0, r0 = max(lo[0], 0), max(lo[1], 0)
            c1, r1 = min(hi[0], occ.shape[1]), min(hi[1], occ.shape[0])
            if c1 <= c0 or r1 <= r0:
                continue
            cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
            centres = np.column_stack([sm.origin[0] + (cols.ravel() + 0.5) * res,
                                       sm.origin[1] + (rows.ravel() + 0.5) * res])
            local = inverse_transform_points(obj.pose, centres)
            inside = (np.abs(local[:, 0]) <= 0.5 * length) & (np.abs(local[:, 1]) <= 0.5 * width)
            occ[rows.ravel()[inside], cols.ravel()[inside]] = True
            # outline samples every half cell for the local cost map
            for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
                n = max(int(np.ceil(np.hypot(*(b - a)) / (0.5 * res))), 1)
                t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
                outline.append(a + t * (b - a))
        self._points = np.vstack(outline) if outline else np.zeros((0, 2))
        nav = self.inner.navigator
        nav.global_planner = GlobalPlanner(StaticMap(occ, res, (sm.origin[0], sm.origin[1])), self.config.nav,
                                           self.footprint_radius)
        nav.costmap.clear_source("furniture")
        self._next_mark = -math.inf
        self.replans += 1

    def _mark(self, now: float) -> None:
        if now < self._next_mark:
            return
        self._next_mark = now + 1.0 / max(self.config.nav.replan_rate, 1e-6)
        if len(self._points):
            self.inner.navigator.costmap.mark("furniture", self._points, now)

    # ---- the navigator protocol ----------------------------------------------------------
    @property
    def costmap(self) -> LocalCostmap:
        """The wrapped navigator's local cost map."""
        return self.inner.costmap

    @property
    def path(self) -> np.ndarray | None:
        """The wrapped navigator's global path."""
        return self.inner.path

    def start(self, goal: ArrayLike, tolerance: float | None = None,
              yaw_tolerance: float | None = None) -> None:
        """Starts a navigation to ``goal`` ``(x, y, theta)`` around the furniture seen now."""
        target = np.asarray(goal, dtype=float).reshape(-1)
        if target.shape == (3,) and np.all(np.isfinite(target)):
            self._goal = target.copy()
            self._rebuild(target)
        self.inner.start(target, tolerance, yaw_tolerance)

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal; re-plans around the furniture when it is next to another object."""
        target = np.asarray(goal, dtype=float).reshape(-1)
        if target.shape == (3,) and np.all(np.isfinite(target)):
            if self._nearest_to_goal(self._objects(), target) != self._excluded:
                self._rebuild(target)
                self.inner.navigator._needs_plan = True
            self._goal = target.copy()
        self.inner.update_goal(target)

    def cancel(self) -> None:
        """Cancels the navigation."""
        self.inner.cancel()

    def status(self) -> ActionStatus:
        """The navigation's status."""
        return self.inner.status()

    def set_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        """Algorithm 1's virtual person cloud (passed on)."""
        self.inner.set_virtual_obstacles(points, stamp)

    def update(self, dt: float, state: RobotState) -> tuple[float, float, float]:
        """One control step: re-marks the furniture at the replan rate, then steps the navigator."""
        self._mark(float(state.stamp))
        return self.inner.update(dt, state)
