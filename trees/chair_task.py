"""The chair task: the robot alone grasps the backrest and pushes the chair to its slot."""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence

from anticipate.behaviors.chair import BackAway, PushChairToSlot, SelectChair
from anticipate.behaviors.manipulation import (DisableCompliance, MoveArmsHome, RetractFromGrasp,
                                               SetGrippers)
from anticipate.behaviors.navigation import StopBase
from anticipate.behaviors.common import ClearTask, Fail, Keys
from anticipate.behaviors.layout import UpdateLayout
from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.scene import ObjectClass

from anticipate.trees.navigation import create_navigation_subtree
from anticipate.trees.table_task import create_arms_home, create_grasp_subtree

__all__ = ["create_chair_task", "create_chair_release_subtree"]


def create_chair_task(config: Config | None = None,
                      perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """One chair: clear the task keys -> select it and its slot -> drive behind the backrest -> grasp (retry with
    re-perception) -> push to the slot -> release -> update layout -> arms home. No compliance.

    Args:
        config: Config.
        perceive: Perceiver for the grasp (default: onboard perception).
    """
    cfg = config or Config()
    push = Selector("Push or release", memory=True, children=[
        PushChairToSlot("Push chair to slot", cfg),
        Sequence("Release the chair", memory=True, children=[
            create_chair_release_subtree("Let go of the chair", cfg),
            Fail("Report the push failure", None, config=cfg),
        ]),
    ])
    return Sequence("Chair task", memory=True, children=[
        ClearTask("Start chair task", cfg),
        SelectChair("Select chair and slot", cfg),
        create_navigation_subtree("Drive behind the chair", Keys.PICKUP_GOAL, cfg),
        create_grasp_subtree("Grasp backrest", ObjectClass.CHAIR, cfg, perceive),
        push,
        create_chair_release_subtree("Release chair", cfg, arms_home=False),
        UpdateLayout("Update layout", cfg),
        create_arms_home("Arms home", cfg),
    ])


def create_chair_release_subtree(name: str, config: Config | None = None,
                                 arms_home: bool = True) -> py_trees.behaviour.Behaviour:
    """Letting go of the backrest: open, retract up, back the base off (the hands are over the
    backrest, the way home would sweep through it), arms home (unless ``arms_home=False``)."""
    cfg = config or Config()
    seq = Sequence(name, memory=True, children=[
        StopBase("Stop", cfg),
        DisableCompliance("Compliance off", cfg),
        # the fingers may still jitter on the backrest's faces when the first open times out
        py_trees.decorators.Retry("Open grippers", SetGrippers("Open", closed=False, config=cfg),
                                  num_failures=3),
        RetractFromGrasp("Retract", cfg),
        BackAway("Back away", config=cfg),
    ])
    if arms_home:
        seq.add_child(MoveArmsHome("Arms home", cfg))
    return seq
