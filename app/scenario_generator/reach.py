"""Which furniture and slots the robot can reach from its start, on the static map.

The robot poses that matter: at each end of a table (its base ``pickup.delta_grasp`` from the
table's centre along its axis: it holds that end) and behind a chair (``chair.standoff`` from its
centre), for the furniture and for the slots alike. A pose is reachable when the global planner
(:class:`~anticipate.control.global_planner.GlobalPlanner`, the navigator's) does not find it
in collision and its inflated map joins it to the robot's start: the planner's A* moves
diagonally only between two free cells, so the cells it can reach are the start's
4-connected component of free cells.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import label

from anticipate.config import Config
from anticipate.control.chair import chair_approach_pose
from anticipate.control.global_planner import GlobalPlanner
from anticipate.control.pickup import pickup_goal_pose
from anticipate.scenario_specs import Scenario

__all__ = ["robot_poses", "unreachable"]


def robot_poses(cls: str, pose: tuple[float, float, float], config: Config) -> list[np.ndarray]:
    """The robot poses ``(x, y, theta)`` that handle an object of class ``cls`` at ``pose``."""
    if cls == "table":
        return [pickup_goal_pose(pose, side, config.pickup.delta_grasp) for side in (1, -1)]
    return [chair_approach_pose(pose, config.chair.standoff)]


def unreachable(scenario: Scenario, config: Config | None = None) -> list[str]:
    """Ids of the furniture and slots (in file order) with a robot pose the robot cannot reach."""
    cfg = config or Config()
    planner = GlobalPlanner(scenario.static_map(), cfg.nav, scenario.robot.radius)
    parts, _ = label(~planner.blocked)

    def part(xy: np.ndarray) -> int:
        col = int(math.floor((xy[0] - planner.origin[0]) / planner.resolution))
        row = int(math.floor((xy[1] - planner.origin[1]) / planner.resolution))
        rows, cols = parts.shape
        return int(parts[row, col]) if 0 <= row < rows and 0 <= col < cols else 0

    home = part(np.asarray(scenario.robot.start[:2]))
    out = []
    items = [(f.object_id, f.cls, f.pose) for f in scenario.furniture]
    items += [(s.slot_id, s.cls, s.pose) for s in scenario.slots]
    for item_id, cls, pose in items:
        for goal in robot_poses(cls, pose, cfg):
            if home == 0 or planner.goal_in_collision(goal[:2]) or part(goal[:2]) != home:
                out.append(item_id)
                break
    return out
