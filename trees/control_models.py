"""The control nodes and decorators a tree file may use, and the BT.CPP IDs it may not.

BT.CPP v4 IDs map to py_trees nodes of the same semantics (``Sequence`` is py_trees'
``Sequence(memory=True)``...) or, where py_trees has none, to the nodes of
:mod:`anticipate.trees.bt_nodes`. py_trees nodes the builders use that have no BT.CPP node of the
same semantics have their own IDs (``PyRetry``, ``ParallelSuccessOnSelected``, ``SafetyGuard``,
``SeparationMonitor``...).
The table of every mapping is in ``docs/trees.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import py_trees
from py_trees.common import ParallelPolicy

from anticipate.behaviors.safety import SafetyGuard
from anticipate.behaviors.separation import SeparationMonitor
from anticipate.trees.bt_nodes import Parallel, Retry, RetryUntilSuccessful, Timeout, parallel_threshold
from anticipate.trees.node_model import NodeModel, Runtime
from anticipate.trees.port_types import NodeNames, PortError, PortModel

__all__ = ["CONTROL_MODELS", "UNSUPPORTED"]

Behaviour = py_trees.behaviour.Behaviour
Children = Sequence[Behaviour]


def _none(node: Behaviour) -> dict[str, Any]:
    return {}


def _is(cls: type, **attrs: Any) -> Callable[[Behaviour], bool]:
    return lambda node: type(node) is cls and all(getattr(node, k) == v for k, v in attrs.items())


def _attrs(*names: str) -> Callable[[Behaviour], dict[str, Any]]:
    """The port values of a built node: its attributes of the ports' names."""
    return lambda node: {name: getattr(node, name) for name in names}


def _policy(node: Behaviour) -> Any:
    assert isinstance(node, py_trees.composites.Parallel)
    return node.policy


def _composite(id_: str, cls: type, memory: bool, description: str) -> NodeModel:
    return NodeModel(id_, "Control", (), description,
                     lambda name, v, ch, rt: cls(name, memory=memory, children=list(ch)),
                     _none, _is(cls, memory=memory),
                     f"``{cls.__name__}(memory={memory})``", builtin=True)


def _decorator(id_: str, cls: type, description: str, py_name: str) -> NodeModel:
    return NodeModel(id_, "Decorator", (), description,
                     lambda name, v, ch, rt: cls(name=name, child=ch[0]),
                     _none, _is(cls), py_name, builtin=True)


def _at_least(port: str, value: int, least: int) -> int:
    if value < least:
        raise PortError(f"port {port}: {value} is less than {least}")
    return value


# ---- Parallel ---------------------------------------------------------------------------------
def _bt_parallel(name: str, v: dict[str, Any], ch: Children, rt: Runtime) -> Behaviour:
    for port in ("success_count", "failure_count"):
        if parallel_threshold(v[port], len(ch)) > len(ch):
            raise PortError(f"port {port}: {v[port]} does not fit {len(ch)} children")
    return Parallel(name, v["success_count"], v["failure_count"], children=ch)


def _selected(node: Behaviour) -> list[Behaviour]:
    return list(_policy(node).children)


def _on_selected(name: str, v: dict[str, Any], ch: Children, rt: Runtime) -> Behaviour:
    chosen = []
    for wanted in v["selected"]:
        found = [c for c in ch if c.name == wanted]
        if len(found) != 1:
            how = "no child" if not found else f"{len(found)} children"
            raise PortError(f"port selected: {how} of {name!r} named {wanted!r}")
        chosen.append(found[0])
    return py_trees.composites.Parallel(
        name, policy=ParallelPolicy.SuccessOnSelected(chosen, synchronise=v["synchronise"]), children=list(ch))


def _on_selected_values(node: Behaviour) -> dict[str, Any]:
    names = [c.name for c in _selected(node)]
    for child in _selected(node):
        if [c.name for c in node.children].count(child.name) != 1:
            raise PortError(f"{node.name!r}: its selected child {child.name!r} shares its name with a sibling")
    return {"selected": names, "synchronise": _policy(node).synchronise}


def _with_policy(cls: type) -> Callable[[Behaviour], bool]:
    return lambda node: type(node) is py_trees.composites.Parallel and type(_policy(node)) is cls


_SYNC = PortModel("synchronise", bool, True,
                  description="A child that succeeded is not ticked again until the node restarts.")

# ---- retries and timeouts ---------------------------------------------------------------------
_ATTEMPTS = PortModel("num_attempts", int, description="Attempts before it fails (0: fails at once).")
_FAILURES = PortModel("num_failures", int, None,
                      description="Failures before it fails (0: fails at once); or give num_retries.")
_RETRIES = PortModel("num_retries", int, None,
                     description="Retries after the first attempt (num_failures = num_retries + 1).")


def _py_retry(name: str, v: dict[str, Any], ch: Children, rt: Runtime) -> Behaviour:
    failures, retries = v["num_failures"], v["num_retries"]
    if (failures is None) == (retries is None):
        raise PortError("give num_failures or num_retries (one of them)")
    if failures is not None:
        return Retry(name, ch[0], num_failures=_at_least("num_failures", failures, 0))
    return Retry(name, ch[0], num_retries=_at_least("num_retries", retries, 0))


def _py_retry_values(node: Behaviour) -> dict[str, Any]:
    assert isinstance(node, Retry)
    if node.num_retries is not None:
        return {"num_failures": None, "num_retries": node.num_retries}
    return {"num_failures": node.num_failures, "num_retries": None}

_MSEC = PortModel("msec", int, unit="ms", description="Time limit on the robot's clock (0: none).")

CONTROL_MODELS: tuple[NodeModel, ...] = (
    _composite("Sequence", py_trees.composites.Sequence, True,
               "Children in order; a running child is resumed on the next tick."),
    _composite("ReactiveSequence", py_trees.composites.Sequence, False,
               "Children in order from the first on every tick."),
    _composite("Fallback", py_trees.composites.Selector, True,
               "Children in order until one does not fail; a running child is resumed."),
    _composite("ReactiveFallback", py_trees.composites.Selector, False,
               "Children in order from the first on every tick (a higher one preempts)."),
    NodeModel("Parallel", "Control",
              (PortModel("success_count", int, -1, description="Children that must succeed (-1: all)."),
               PortModel("failure_count", int, 1, description="Failures that fail the node (-1: all).")),
              "Every child every tick until the success or failure threshold is met.",
              _bt_parallel, _attrs("success_count", "failure_count"),
              _is(Parallel), "``anticipate.trees.bt_nodes.Parallel``", builtin=True),
    NodeModel("ParallelSuccessOnSelected", "Control",
              (PortModel("selected", NodeNames, description="Names of the children whose success ends it."),
               _SYNC),
              "py_trees' Parallel: succeeds when the selected children succeeded, fails when any fails.",
              _on_selected, _on_selected_values, _with_policy(ParallelPolicy.SuccessOnSelected),
              "``Parallel(policy=SuccessOnSelected)``"),
    NodeModel("ParallelSuccessOnAll", "Control", (_SYNC,),
              "py_trees' Parallel: succeeds when all children succeeded, fails when any fails.",
              lambda name, v, ch, rt: py_trees.composites.Parallel(
                  name, policy=ParallelPolicy.SuccessOnAll(synchronise=v["synchronise"]), children=list(ch)),
              lambda n: {"synchronise": _policy(n).synchronise}, _with_policy(ParallelPolicy.SuccessOnAll),
              "``Parallel(policy=SuccessOnAll)``"),
    NodeModel("ParallelSuccessOnOne", "Control", (),
              "py_trees' Parallel: succeeds when one child succeeded, fails when any fails.",
              lambda name, v, ch, rt: py_trees.composites.Parallel(
                  name, policy=ParallelPolicy.SuccessOnOne(), children=list(ch)),
              _none, _with_policy(ParallelPolicy.SuccessOnOne), "``Parallel(policy=SuccessOnOne)``"),
    NodeModel("RetryUntilSuccessful", "Decorator", (_ATTEMPTS,),
              "A failed child is ticked again in the same tick, up to num_attempts times.",
              lambda name, v, ch, rt: RetryUntilSuccessful(
                  name, ch[0], _at_least("num_attempts", v["num_attempts"], 0)),
              _attrs("num_attempts"), _is(RetryUntilSuccessful),
              "``anticipate.trees.bt_nodes.RetryUntilSuccessful``", builtin=True),
    NodeModel("PyRetry", "Decorator", (_FAILURES, _RETRIES),
              "py_trees' Retry: RUNNING after a failure, the child starts again on the next tick.",
              _py_retry, _py_retry_values, _is(Retry), "``anticipate.trees.bt_nodes.Retry``"),
    _decorator("Inverter", py_trees.decorators.Inverter, "SUCCESS and FAILURE swapped.",
               "``decorators.Inverter``"),
    _decorator("ForceSuccess", py_trees.decorators.FailureIsSuccess, "SUCCESS when the child finished.",
               "``decorators.FailureIsSuccess``"),
    _decorator("ForceFailure", py_trees.decorators.SuccessIsFailure, "FAILURE when the child finished.",
               "``decorators.SuccessIsFailure``"),
    _decorator("KeepRunningUntilFailure", py_trees.decorators.SuccessIsRunning,
               "RUNNING when the child succeeds (it starts again on the next tick).",
               "``decorators.SuccessIsRunning``"),
    NodeModel("Timeout", "Decorator", (_MSEC,),
              "Fails, stopping the child, when it has run msec on the robot's clock.",
              lambda name, v, ch, rt: Timeout(name, ch[0], _at_least("msec", v["msec"], 0)),
              _attrs("msec"), _is(Timeout), "``anticipate.trees.bt_nodes.Timeout``", builtin=True),
    NodeModel("SafetyGuard", "Decorator", (),
              "Holds the child while the robot's pose is stale; fails with stale_state after tree.stale_state_abort.",
              lambda name, v, ch, rt: SafetyGuard(name, ch[0], rt.config),
              _none, _is(SafetyGuard), "``anticipate.behaviors.safety.SafetyGuard``"),
    NodeModel("SeparationMonitor", "Decorator", (),
              "The child's status; the robot's speed-and-separation guard (clear, limiting, stopped) as feedback.",
              lambda name, v, ch, rt: SeparationMonitor(name, ch[0]),
              _none, _is(SeparationMonitor), "``anticipate.behaviors.separation.SeparationMonitor``"),
    NodeModel("AlwaysSuccess", "Action", (), "SUCCESS at once.",
              lambda name, v, ch, rt: py_trees.behaviours.Success(name), _none,
              _is(py_trees.behaviours.Success), "``behaviours.Success``", builtin=True),
    NodeModel("AlwaysFailure", "Action", (), "FAILURE at once.",
              lambda name, v, ch, rt: py_trees.behaviours.Failure(name), _none,
              _is(py_trees.behaviours.Failure), "``behaviours.Failure``", builtin=True),
)
"""Every control node, decorator and BT.CPP built-in leaf a tree file may use."""

_NO_EQUIVALENT = "has no py_trees node of the same semantics"

UNSUPPORTED: dict[str, str] = {
    "SequenceWithMemory": f"{_NO_EQUIVALENT} (it resumes after a failure): use Sequence",
    "AsyncSequence": f"{_NO_EQUIVALENT} (it yields after every child): use Sequence",
    "AsyncFallback": f"{_NO_EQUIVALENT} (it yields after every child): use Fallback",
    "ParallelAll": f"{_NO_EQUIVALENT}: use Parallel with success_count and failure_count",
    "IfThenElse": _NO_EQUIVALENT,
    "WhileDoElse": _NO_EQUIVALENT,
    "TryCatch": _NO_EQUIVALENT,
    "ManualSelector": _NO_EQUIVALENT,
    **{f"Switch{n}": _NO_EQUIVALENT for n in range(2, 7)},
    "Repeat": f"{_NO_EQUIVALENT} (it repeats in the same tick)",
    "RunOnce": _NO_EQUIVALENT,
    "Delay": f"{_NO_EQUIVALENT}: use Wait before the child",
    "Sleep": "is not mapped: use Wait (duration in s, on the robot's clock)",
    "Precondition": "needs BT.CPP scripting, which tree files here do not have",
    "Script": "needs BT.CPP scripting, which tree files here do not have",
    "ScriptCondition": "needs BT.CPP scripting, which tree files here do not have",
    "SetBlackboard": "is not mapped: blackboard entries are written by leaves",
    "UnsetBlackboard": "is not mapped: blackboard entries are written by leaves",
    **{f"Loop{t}": _NO_EQUIVALENT for t in ("Int", "Double", "String", "Bool")},
    "ConsumeQueue": _NO_EQUIVALENT,
    "SkipUnlessUpdated": _NO_EQUIVALENT,
    "WaitValueUpdate": _NO_EQUIVALENT,
    "WasEntryUpdated": _NO_EQUIVALENT,
    "SubTreePlus": "is BT.CPP v3: use SubTree (with _autoremap=\"true\")",
}
"""BT.CPP IDs a tree file may not use, with the reason (the reader's error names it)."""
