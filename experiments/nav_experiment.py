"""The tree of the occluded-corner navigation experiment (paper Sec. IV-A, Table I)."""

from __future__ import annotations

import py_trees

from anticipate.behaviors.common import Keys
from anticipate.config import Config
from anticipate.trees.mission import beside_person_prediction
from anticipate.trees.navigation import create_navigation_subtree

__all__ = ["create_nav_experiment"]


def create_nav_experiment(config: Config | None = None, anticipation: bool = True,
                          goal_key: str = Keys.NAV_GOAL) -> py_trees.behaviour.Behaviour:
    """Drive to the goal in ``goal_key``, with or without Algorithm 1.

    Structure::

        Parallel Corner run (succeeds with the navigation)
          ProjectPredictedPersons        Alg. 1 every tick (anticipation only)
          Navigate to goal               the navigation subtree (recovery, named failures)

    Without anticipation the robot's local cost map holds only its own laser: the very same
    navigator, without the virtual cloud of predicted persons.

    Args:
        config: Config (defaults when None).
        anticipation: Include :class:`ProjectPredictedPersons`.
        goal_key: Blackboard key of the goal ``(x, y, theta)`` in ``map``.
    """
    cfg = config or Config()
    navigate = create_navigation_subtree("Navigate to goal", goal_key, cfg)
    return beside_person_prediction("Corner run" if anticipation else "Corner run (baseline)", navigate,
                                    cfg, anticipation)
