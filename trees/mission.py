"""The mission tree: fill the layout, tables first, then chairs; Alg. 1 beside it; a safety guard."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import py_trees
from py_trees.common import ParallelPolicy
from py_trees.composites import Parallel, Selector, Sequence

from anticipate.behaviors.anticipation import ProjectPredictedPersons
from anticipate.behaviors.common import Fail, Keys
from anticipate.behaviors.layout import LayoutEmpty, SlotAndObjectAvailable
from anticipate.behaviors.perception import Perceiver
from anticipate.behaviors.safety import SafetyGuard
from anticipate.config import Config
from anticipate.scene import Area, Layout, ObjectClass
from anticipate.trees.chair_task import create_chair_task
from anticipate.trees.navigation import create_navigation_subtree
from anticipate.trees.table_task import create_table_task

__all__ = ["create_mission", "mission_blackboard", "beside_person_prediction", "TREES"]


def create_mission(config: Config | None = None, anticipation: bool = True,
                   perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """The whole furniture arrangement.

    Structure::

        Parallel Mission (succeeds with the guarded arrangement)
          ProjectPredictedPersons            Alg. 1, every tick (anticipation only)
          SafetyGuard                        holds on stale state, fails with stale_state
            Selector Arrange layout          (no memory: re-checks the layout every tick)
              LayoutEmpty?                   SUCCESS ends the mission
              SuccessIsRunning
                Selector (memory) Next slot
                  Sequence: table slot and a table in A_pick^table? -> table task
                  Sequence: chair slot and a chair in A_pick^chair? -> chair task
                  (each task retried up to tree.task_attempts times, from the arms stowed)
                  Fail no_object_for_slot        (or the failed task's own reason)

    Blackboard inputs: :func:`mission_blackboard`.
    """
    cfg = config or Config()
    tables = Sequence("Tables first", memory=True, children=[
        SlotAndObjectAvailable("Table slot and table?", ObjectClass.TABLE, Keys.TABLE_AREA, cfg),
        py_trees.decorators.Retry("Table task attempts", create_table_task(cfg, anticipation, perceive),
                                  num_failures=max(1, cfg.tree.task_attempts)),
    ])
    chairs = Sequence("Then chairs", memory=True, children=[
        SlotAndObjectAvailable("Chair slot and chair?", ObjectClass.CHAIR, Keys.CHAIR_AREA, cfg),
        py_trees.decorators.Retry("Chair task attempts", create_chair_task(cfg, perceive),
                                  num_failures=max(1, cfg.tree.task_attempts)),
    ])
    next_slot = Selector("Next slot", memory=True, children=[
        tables, chairs,
        Fail("Nothing to place", "no_object_for_slot",
             "slots are left but no matching object is in a pickup area", cfg,
             defer_to_earlier=True),
    ])
    arrange = Selector("Arrange layout", memory=False, children=[
        LayoutEmpty("Layout empty?", cfg),
        py_trees.decorators.SuccessIsRunning("Until the layout is empty", next_slot),
    ])
    guarded = SafetyGuard("Safety guard", arrange, cfg)
    return beside_person_prediction("Mission" if anticipation else "Mission (baseline)", guarded, cfg,
                                    anticipation)


def beside_person_prediction(name: str, main: py_trees.behaviour.Behaviour, config: Config,
                             anticipation: bool = True) -> Parallel:
    """``main`` in a Parallel named ``name`` with Algorithm 1's leaf beside it.

    The Parallel's status is ``main``'s (``SuccessOnSelected([main])``); with ``anticipation``
    :class:`~anticipate.behaviors.anticipation.ProjectPredictedPersons` ticks first on every tick
    and keeps the predicted persons in the cost map while ``main`` runs; without it ``main`` is
    the only child (the baseline).
    """
    children: list[py_trees.behaviour.Behaviour] = []
    if anticipation:
        children.append(ProjectPredictedPersons("Project predicted persons", config))
    children.append(main)
    return Parallel(name, policy=ParallelPolicy.SuccessOnSelected([main], synchronise=False),
                    children=children)


def mission_blackboard(layout: Layout, table_area: Area | None = None,
                       chair_area: Area | None = None) -> dict[str, Any]:
    """The blackboard a mission starts from (``MissionRunner(blackboard_init=...)``).

    Args:
        layout: :class:`~anticipate.scene.Layout` (copied: the mission removes filled slots).
        table_area: :class:`~anticipate.scene.Area` A_pick^table.
        chair_area: :class:`~anticipate.scene.Area` A_pick^chair.
    """
    return {Keys.LAYOUT: layout.copy(), Keys.TABLE_AREA: table_area, Keys.CHAIR_AREA: chair_area,
            Keys.PLACEMENTS: [], Keys.FAILURE: None, Keys.FAILURE_MESSAGE: None, Keys.EVENTS: []}


def _navigation(config: Config | None = None, anticipation: bool = True,
                perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    return create_navigation_subtree("Navigate", Keys.NAV_GOAL, config)


def _chair(config: Config | None = None, anticipation: bool = True,
           perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    return create_chair_task(config, perceive)


TREES: dict[str, Callable[..., py_trees.behaviour.Behaviour]] = {
    "mission": create_mission,
    "table_task": create_table_task,
    "chair_task": _chair,
    "navigation": _navigation,
}
"""Tree builders by name, each ``(config=None, anticipation=True, perceive=None) -> root``."""
