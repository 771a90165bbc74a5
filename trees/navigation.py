"""The navigation subtree: drive to a goal on the blackboard, recover, give up with a name."""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence

from anticipate.behaviors.common import Fail, Wait
from anticipate.behaviors.navigation import NavigateTo, StopBase
from anticipate.config import Config

__all__ = ["create_navigation_subtree"]


def create_navigation_subtree(name: str, goal_key: str, config: Config | None = None,
                              hold: bool = False) -> py_trees.behaviour.Behaviour:
    """Navigation to the pose in ``goal_key`` with recovery.

    Structure::

        Retry name (nav.max_recoveries + 1 attempts)
          Selector (memory) attempt
            NavigateTo goal_key          goal re-read every tick; replanning is the navigator's
            Sequence (memory) recover
              StopBase
              Wait tree.nav_recovery_wait   the cost map's marks expire ("clear")
              Fail (keeps the navigator's failure name)

    The goal may move while it runs (``NavigateTo`` passes it on). Preempting the subtree cancels
    the navigation. After the last attempt it fails with the navigator's failure name
    (``no_progress``, ``goal_in_collision``...) in ``/mission/failure``.

    Args:
        name: Name of the subtree's root.
        goal_key: Blackboard key of the goal ``(x, y, theta)`` in ``map``.
        config: Config (defaults when None).
        hold: Pass to :class:`NavigateTo`: stay RUNNING at the goal and follow it.
    """
    cfg = config or Config()
    drive = NavigateTo(f"Drive to {goal_key.rsplit('/', 1)[-1]}", goal_key, cfg, hold=hold)
    recover = Sequence("Recover", memory=True, children=[
        StopBase("Stop the base", cfg),
        Wait("Let the cost map clear", cfg.tree.nav_recovery_wait, cfg),
        Fail("Retry navigation", None, config=cfg),
    ])
    attempt = Selector(f"{name}: attempt", memory=True, children=[drive, recover])
    return py_trees.decorators.Retry(name, attempt, num_failures=cfg.nav.max_recoveries + 1)
