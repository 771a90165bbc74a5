"""Mission trees built from the leaves of :mod:`anticipate.behaviors` (one builder per tree)."""

from anticipate.trees.chair_task import create_chair_task
from anticipate.trees.mission import TREES, create_mission, mission_blackboard
from anticipate.trees.navigation import create_navigation_subtree
from anticipate.trees.table_task import create_table_task

__all__ = ["TREES", "create_chair_task", "create_mission", "create_navigation_subtree",
           "create_table_task", "mission_blackboard"]
