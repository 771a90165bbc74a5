"""The chair task: the robot alone grasps the backrest and pushes the chair to its slot."""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence

from anticipate.behaviors.chair import PushChairToSlot, SelectChair
from anticipate.behaviors.common import ClearTask, Fail, Keys
from anticipate.behaviors.layout import UpdateLayout
from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.scene import ObjectClass

from anticipate.trees.navigation import create_navigation_subtree
from anticipate.trees.table_task import create_grasp_subtree, create_release_subtree

__all__ = ["create_chair_task"]


def create_chair_task(config: Config | None = None,
                      perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """One chair: clear the task keys -> select it and its slot -> drive behind the backrest -> grasp (retry with
    re-perception) -> push to the slot -> release -> update layout. No compliance.

    Args:
        config: Config.
        perceive: Perceiver for the grasp (default: onboard perception).
    """
    cfg = config or Config()
    push = Selector("Push or release", memory=True, children=[
        PushChairToSlot("Push chair to slot", cfg),
        Sequence("Release the chair", memory=True, children=[
            create_release_subtree("Let go of the chair", cfg),
            Fail("Report the push failure", None, config=cfg),
        ]),
    ])
    return Sequence("Chair task", memory=True, children=[
        ClearTask("Start chair task", cfg),
        SelectChair("Select chair and slot", cfg),
        create_navigation_subtree("Drive behind the chair", Keys.PICKUP_GOAL, cfg),
        create_grasp_subtree("Grasp backrest", ObjectClass.CHAIR, cfg, perceive),
        push,
        create_release_subtree("Release chair", cfg),
        UpdateLayout("Update layout", cfg),
    ])
