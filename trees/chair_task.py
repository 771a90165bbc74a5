"""The chair task: the robot alone grasps the backrest and pushes the chair to its slot."""

from __future__ import annotations

import py_trees
from py_trees.composites import Selector, Sequence

from anticipate.behaviors.chair import PushChairToSlot, SelectChair
from anticipate.behaviors.chair_release import BackAway, VerifyChairOnSlot
from anticipate.behaviors.common import ClearTask, Fail, Keys
from anticipate.behaviors.layout import UpdateLayout
from anticipate.behaviors.manipulation import DisableCompliance, MoveArmsHome, RetractFromGrasp
from anticipate.behaviors.navigation import StopBase
from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.scene import ObjectClass
from anticipate.trees.navigation import create_navigation_subtree
from anticipate.trees.table_task import (
    create_arms_home,
    create_grasp_subtree,
    create_open_grippers,
    create_ready_to_drive,
)

__all__ = ["create_chair_task", "create_chair_release_subtree", "create_chair_check_subtree"]


def create_chair_task(config: Config | None = None,
                      perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """One chair: clear the task keys -> ready to drive (arms stowed) -> select it and its slot
    -> drive behind the backrest -> grasp (retry with re-perception) -> push to the slot ->
    release -> check it where it rests, grasp again when it is off
    (:func:`create_chair_check_subtree`) -> update layout -> arms home. No compliance.

    Args:
        config: Config.
        perceive: Perceiver for the grasp (default: onboard perception).
    """
    cfg = config or Config()
    return Sequence("Chair task", memory=True, children=[
        ClearTask("Start chair task", cfg),
        create_ready_to_drive("Ready to drive", cfg),
        SelectChair("Select chair and slot", cfg),
        create_navigation_subtree("Drive behind the chair", Keys.PICKUP_GOAL, cfg),
        create_grasp_subtree("Grasp backrest", ObjectClass.CHAIR, cfg, perceive),
        _push_or_release("Push or release", cfg),
        create_chair_release_subtree("Release chair", cfg, arms_home=False),
        create_chair_check_subtree("Chair on its slot", cfg, perceive),
        UpdateLayout("Update layout", cfg),
        create_arms_home("Arms home", cfg),
    ])


def _push_or_release(name: str, cfg: Config) -> py_trees.behaviour.Behaviour:
    """The push; when it fails, let go of the backrest and report the push's failure."""
    return Selector(name, memory=True, children=[
        PushChairToSlot("Push chair to slot", cfg),
        Sequence("Release the chair", memory=True, children=[
            create_chair_release_subtree("Let go of the chair", cfg),
            Fail("Report the push failure", None, config=cfg),
        ]),
    ])


def create_chair_check_subtree(name: str, config: Config | None = None,
                               perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """The released chair checked where it rests, and grasped again when it is off its slot::

        Selector[ chair on its slot? (VerifyChairOnSlot),
                  Retry(chair.max_regrasps)[ arms home -> drive behind the chair where it stands
                      -> grasp -> push -> release -> on its slot now? ],
                  leave it as it stands ]

    Never fails: after the last re-grasp the chair is placed where it stands (the layout update
    records its error).
    """
    cfg = config or Config()
    children: list[py_trees.behaviour.Behaviour] = [VerifyChairOnSlot("Chair on its slot?", cfg)]
    if cfg.chair.max_regrasps > 0:
        again = Sequence("Grasp again and correct", memory=True, children=[
            create_arms_home("Arms home before the re-grasp", cfg),
            create_navigation_subtree("Drive behind the chair again", Keys.PICKUP_GOAL, cfg),
            create_grasp_subtree("Grasp backrest again", ObjectClass.CHAIR, cfg, perceive),
            _push_or_release("Push again or release", cfg),
            create_chair_release_subtree("Release chair again", cfg, arms_home=False),
            VerifyChairOnSlot("Chair on its slot now?", cfg),
        ])
        children.append(py_trees.decorators.Retry("Correct the chair", again,
                                                  num_failures=cfg.chair.max_regrasps))
    children.append(py_trees.behaviours.Success("Leave it as it stands"))
    return Selector(name, memory=True, children=children)


def create_chair_release_subtree(name: str, config: Config | None = None,
                                 arms_home: bool = True) -> py_trees.behaviour.Behaviour:
    """Letting go of the backrest: open, retract up, back the base off (the hands are over the
    backrest, the way home would sweep through it), arms home (unless ``arms_home=False``)."""
    cfg = config or Config()
    seq = Sequence(name, memory=True, children=[
        StopBase("Stop", cfg),
        DisableCompliance("Compliance off", cfg),
        create_open_grippers("Open grippers", cfg),
        RetractFromGrasp("Retract", cfg),
        BackAway("Back away", config=cfg),
    ])
    if arms_home:
        seq.add_child(MoveArmsHome("Arms home", cfg))
    return seq
