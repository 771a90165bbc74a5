"""The table task: anticipate the pickup, grasp with the person, carry compliantly, place."""

from __future__ import annotations

import py_trees
from py_trees.common import ParallelPolicy
from py_trees.composites import Parallel, Selector, Sequence

from anticipate.behaviors.anticipation import AnticipatePickupPose, TouchscreenInput
from anticipate.behaviors.carry import CarryCompliant, ReportCarryFailure
from anticipate.behaviors.common import ClearTask, Keys
from anticipate.behaviors.head import LookAtObject
from anticipate.behaviors.layout import UpdateLayout
from anticipate.behaviors.manipulation import (
    ArmsStowed,
    DisableCompliance,
    EnableCompliance,
    GraspDetected,
    MoveArmsHome,
    MoveArmsToPregrasp,
    ReachGrasp,
    RetractFromGrasp,
    SetGrippers,
)
from anticipate.behaviors.navigation import StopBase
from anticipate.behaviors.perception import AlignAndPerceive, Perceiver
from anticipate.behaviors.person import WaitForPerson
from anticipate.config import Config
from anticipate.scene import ObjectClass
from anticipate.trees.navigation import create_navigation_subtree

__all__ = ["create_grasp_subtree", "create_release_subtree", "create_open_grippers", "create_arms_home",
           "create_ready_to_drive", "create_table_task"]


def create_grasp_subtree(name: str, cls: ObjectClass | str, config: Config | None = None,
                         perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """Grasp of a table or chair, retried with re-perception when it slips.

    ``Retry (grasp.grasp_retries + 1)`` over the Sequence: open grippers -> arms to pre-grasp
    (joint space) -> look at the object -> align the base and perceive again -> two-step Cartesian
    reach -> close -> grasp detected? (``grasp_slipped``).
    """
    cfg = config or Config()
    cls = ObjectClass(cls)
    attempt = Sequence(f"{name}: attempt", memory=True, children=[
        SetGrippers("Open grippers", closed=False, config=cfg),
        MoveArmsToPregrasp("Arms to pre-grasp", cls, cfg),
        LookAtObject("Look at the object", cfg),
        AlignAndPerceive("Align and perceive", cfg, perceive),
        ReachGrasp("Reach grasp poses", cfg),
        SetGrippers("Close grippers", closed=True, config=cfg),
        GraspDetected("Grasp detected?", cfg),
    ])
    return py_trees.decorators.Retry(name, attempt, num_failures=cfg.grasp.grasp_retries + 1)


def create_release_subtree(name: str, config: Config | None = None,
                           lower: bool = False, arms_home: bool = True) -> py_trees.behaviour.Behaviour:
    """Placing is the grasp in reverse: stiff arms, open, retract along the approach, arms home.

    ``lower``: the opened hands move down before retracting (a table's edge rests on them).
    ``arms_home=False`` leaves the last step to the caller (see :func:`create_arms_home`)."""
    cfg = config or Config()
    children = [
        StopBase("Stop", cfg),
        DisableCompliance("Compliance off", cfg),
        create_open_grippers("Open grippers", cfg),
        RetractFromGrasp("Retract", cfg, lower=lower),
    ]
    if arms_home:
        children.append(MoveArmsHome("Arms home", cfg))
    return Sequence(name, memory=True, children=children)


def create_open_grippers(name: str = "Open grippers",
                         config: Config | None = None) -> py_trees.behaviour.Behaviour:
    """Opening to let go, tried three times: the object is free at the first command, but the
    fingers may still jitter on its faces when the first open times out; failing there would end
    the task with the object let go and the arms not yet retracted."""
    cfg = config or Config()
    return py_trees.decorators.Retry(name, SetGrippers(f"{name}: open", closed=False, config=cfg),
                                     num_failures=3)


def create_ready_to_drive(name: str = "Ready to drive",
                          config: Config | None = None) -> py_trees.behaviour.Behaviour:
    """Arms stowed and nothing held before a task drives off::

        Selector[ arms stowed? (ArmsStowed),
                  stop -> stiff arms -> open -> retract (if it can) -> arms home ]

    A task that failed half way (a release that timed out) leaves the arms out over furniture;
    the next task would otherwise sweep it along.
    """
    cfg = config or Config()
    stow = Sequence("Stow the arms", memory=True, children=[
        StopBase("Stop", cfg),
        DisableCompliance("Compliance off", cfg),
        create_open_grippers("Let go of anything held", cfg),
        py_trees.decorators.FailureIsSuccess("Retract if it can", RetractFromGrasp("Retract", cfg)),
        create_arms_home("Arms home", cfg),
    ])
    return Selector(name, memory=True, children=[ArmsStowed("Arms stowed?", config=cfg), stow])


def create_arms_home(name: str = "Arms home", config: Config | None = None) -> py_trees.behaviour.Behaviour:
    """Arms home, tried twice: after a placement the layout is updated first, so an arm that does
    not converge once (a finger caught on the edge it let go) does not undo a placed object."""
    cfg = config or Config()
    return py_trees.decorators.Retry(name, MoveArmsHome(f"{name}: move", cfg), num_failures=2)


def create_table_task(config: Config | None = None, anticipation: bool = True,
                      perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """One table, from the pickup area to its slot, with the person.

    With anticipation (the paper)::

        ClearTask -> ready to drive (arms stowed) -> WaitForPerson
        -> Parallel[AnticipatePickupPose (Alg. 2, SUCCESS when done),
                    navigation to /task/pickup_goal (follows the goal)]
        -> grasp (retry with re-perception) -> compliance on -> carry (Alg. 3) -> place
        -> update layout -> arms home

    Baseline: TouchscreenInput -> navigation -> the same, with Alg. 3 without the goal term.
    A person who lets go mid-carry: the arms release the table safely and the task fails with
    ``co_carrier_released``.

    Args:
        config: Config.
        anticipation: The paper's anticipation (True) or the touchscreen baseline (False).
        perceive: Perceiver for the grasp (default: onboard perception).
    """
    cfg = config or Config()
    steps: list[py_trees.behaviour.Behaviour] = [ClearTask("Start table task", cfg),
                                                 create_ready_to_drive("Ready to drive", cfg)]
    if anticipation:
        steps.append(WaitForPerson("Wait for the person", Keys.TABLE_AREA, cfg))
        anticipate = AnticipatePickupPose("Anticipate pickup pose", cfg)
        follow = create_navigation_subtree("Drive to the pickup pose", Keys.PICKUP_GOAL, cfg, hold=True)
        steps.append(Parallel("Approach while anticipating",
                              policy=ParallelPolicy.SuccessOnSelected([anticipate], synchronise=False),
                              children=[anticipate, follow]))
    else:
        steps.append(Sequence("Approach (touchscreen)", memory=True, children=[
            TouchscreenInput("Touchscreen input", cfg),
            create_navigation_subtree("Drive to the pickup pose", Keys.PICKUP_GOAL, cfg),
        ]))
    carry_leaf = CarryCompliant("Carry compliantly", cfg, anticipation=anticipation, cls=ObjectClass.TABLE)
    carry = Selector("Carry or release", memory=True, children=[
        carry_leaf,
        Sequence("Release safely", memory=True, children=[
            py_trees.decorators.FailureIsSuccess(
                "Let go (even if a step fails)", create_release_subtree("Let go of the table", cfg, lower=True)),
            ReportCarryFailure("Report the release", carry_leaf, cfg),
        ]),
    ])
    steps += [
        create_grasp_subtree("Grasp table", ObjectClass.TABLE, cfg, perceive),
        EnableCompliance("Compliance on", None, cfg),
        carry,
        create_release_subtree("Place table", cfg, lower=True, arms_home=False),
        UpdateLayout("Update layout", cfg),
        create_arms_home("Arms home", cfg),
    ]
    name = "Table task" if anticipation else "Table task (baseline)"
    return Sequence(name, memory=True, children=steps)
