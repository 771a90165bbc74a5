"""The copy of a recorded tree that replays its ticks, and which node each recorded name is.

:func:`build_tree` rebuilds the tree of a recording's header. Its py_trees composites
(``Sequence``, ``Selector``, ``Parallel``) and the py_trees decorators whose tick depends only on
their child's status are py_trees' own classes with the recorded parameters, so they stop and
reset their children as the live tree did. Every other node is a puppet: a leaf returns the
status the recording gives it, a decorator or composite of another class runs the children the
recording says ran and takes its recorded status (a finished one stops its running children, as
py_trees' decorators and parallels do).

A tick line names the nodes that ran in the tree's ``iterate()`` order (children before their
parent). :class:`NameMatcher` finds the one set of nodes with those names in that order that
holds the parent of every node in it (a node runs only when its parent does). Where names repeat
among siblings a tick may fit several such sets: the replay tries each on a copy of the state
(:func:`snapshot`, :func:`restore`) and keeps the first the rebuilt composites agree with.
"""

from __future__ import annotations

import itertools
import uuid
from collections.abc import Iterator

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy, Status

__all__ = ["NameMatcher", "Script", "build_tree", "restore", "snapshot"]

#: py_trees decorators whose ticks depend only on their child's status (rebuilt as they are).
_PURE_DECORATORS = ("Inverter", "Retry", "Repeat", "OneShot", "Condition", "PassThrough", "Count",
                    "RunningIsFailure", "RunningIsSuccess", "FailureIsSuccess", "FailureIsRunning",
                    "SuccessIsFailure", "SuccessIsRunning")


class Script:
    """What the recording says about the tick being replayed.

    Attributes:
        ran: Ids of the nodes that ran.
        status: Their statuses at the end of the tick.
    """

    def __init__(self) -> None:
        self.ran: set[uuid.UUID] = set()
        self.status: dict[uuid.UUID, Status] = {}

    def returns(self, node: py_trees.behaviour.Behaviour) -> Status:
        """The status a puppet returns from its tick."""
        # a node recorded INVALID was running and then stopped by its parent in the same tick
        status = self.status.get(node.id, node.status)
        return Status.RUNNING if status is Status.INVALID else status


class _Leaf(py_trees.behaviour.Behaviour):
    def __init__(self, name: str, script: Script) -> None:
        super().__init__(name)
        self.script = script

    def update(self) -> Status:
        return self.script.returns(self)


class _Decorator(py_trees.decorators.Decorator):
    """A decorator of a class replay does not know: runs its child when the recording says so."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, script: Script) -> None:
        super().__init__(name=name, child=child)
        self.script = script

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        if self.decorated.id in self.script.ran:
            yield from self.decorated.tick()
        new_status = self.script.returns(self)
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        return self.script.returns(self)


class _Composite(py_trees.composites.Parallel):
    """A composite of a class replay does not know: runs the children the recording says ran.

    A parallel for its ``stop``: a finished one stops its running children.
    """

    def __init__(self, name: str, children: list[py_trees.behaviour.Behaviour], script: Script) -> None:
        super().__init__(name=name, policy=ParallelPolicy.SuccessOnAll(synchronise=False), children=children)
        self.script = script

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        for child in self.children:
            if child.id in self.script.ran:
                yield from child.tick()
        new_status = self.script.returns(self)
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self


def _rebuilt(info: dict, children: list[py_trees.behaviour.Behaviour], script: Script,
             by_id: dict[str, py_trees.behaviour.Behaviour]) -> py_trees.behaviour.Behaviour:
    name, kind, params = info["name"], info["kind"], info.get("params", {})
    own = info.get("module", "").startswith("py_trees.")
    try:
        if own and info["type"] in ("Sequence", "Selector"):
            cls = getattr(py_trees.composites, info["type"])
            return cls(name, memory=bool(params["memory"]), children=children)
        if own and info["type"] == "Parallel":
            policy: ParallelPolicy.Base
            if params["policy"] == "SuccessOnSelected":
                policy = ParallelPolicy.SuccessOnSelected([by_id[i] for i in params["selected"]],
                                                          synchronise=bool(params["synchronise"]))
            elif params["policy"] == "SuccessOnAll":
                policy = ParallelPolicy.SuccessOnAll(synchronise=bool(params["synchronise"]))
            else:
                policy = ParallelPolicy.SuccessOnOne()
            return py_trees.composites.Parallel(name, policy=policy, children=children)
        if own and info["type"] in _PURE_DECORATORS and len(children) == 1:
            kwargs = {k: v for k, v in params.items() if k in ("num_failures", "num_success")}
            if info["type"] == "OneShot":
                kwargs["policy"] = OneShotPolicy[params["policy"]]
            if info["type"] == "Condition":
                kwargs["status"] = Status(params["status"])
            return getattr(py_trees.decorators, info["type"])(name=name, child=children[0], **kwargs)
    except (KeyError, TypeError, ValueError):
        pass  # parameters replay does not understand: the node becomes a puppet
    if kind == "Decorator" and len(children) == 1:
        return _Decorator(name, children[0], script)
    if children:
        return _Composite(name, children, script)
    return _Leaf(name, script)


def build_tree(nodes: dict[str, dict], root: str, script: Script) -> py_trees.behaviour.Behaviour:
    """The tree of a recording's header (:func:`anticipate.trees.ids.tree_structure`), every node
    with its recorded id, driven by ``script``.

    Args:
        nodes: The header's nodes by id.
        root: The root's id.
        script: What each replayed tick ran (the caller fills it before each tick).
    """
    by_id: dict[str, py_trees.behaviour.Behaviour] = {}

    def build(node_id: str) -> py_trees.behaviour.Behaviour:
        info = nodes[node_id]
        node = _rebuilt(info, [build(c) for c in info["children"]], script, by_id)
        node.id = uuid.UUID(node_id)
        by_id[node_id] = node
        return node

    return build(root)


class NameMatcher:
    """Matches a tick's names to nodes: ``iterate()`` order, every node's parent among them.

    Args:
        root: The tree (:func:`build_tree`).
        limit: At most this many matches of one tick are kept (where names repeat among siblings).
    """

    def __init__(self, root: py_trees.behaviour.Behaviour, limit: int = 16) -> None:
        self.order = list(root.iterate())
        index = {node.id: i for i, node in enumerate(self.order)}
        self.names = [node.name for node in self.order]
        self.children = [[index[c.id] for c in node.children] for node in self.order]
        self.limit = limit
        self._cache: dict[tuple[str, ...], list[list[int]]] = {}

    def match(self, names: tuple[str, ...]) -> list[list[int]]:
        """Every set of nodes (their indices in ``order``, in order) the names can be, the earlier
        sibling first where names repeat; empty when there is none."""
        if names not in self._cache:
            self._cache[names] = self._parse(names)
        return self._cache[names]

    def _parse(self, names: tuple[str, ...]) -> list[list[int]]:
        memo: dict[tuple[int, int], frozenset[int]] = {}

        def starts(node: int, end: int) -> frozenset[int]:
            # where the run of ``node``'s subtree may start when it ends (with ``node``) at ``end``
            key = (node, end)
            if key not in memo:
                positions: set[int] = set()
                if end >= 1 and names[end - 1] == self.names[node]:
                    positions = {end - 1}
                    for child in reversed(self.children[node]):
                        positions = positions | {s for p in positions for s in starts(child, p)}
                memo[key] = frozenset(positions)
            return memo[key]

        def picks(node: int, start: int, end: int) -> Iterator[list[int]]:
            kids = self.children[node]
            # reach[i]: where children i.. may start so that they end exactly at end - 1
            reach = [frozenset({end - 1})]
            for child in reversed(kids):
                reach.append(reach[-1] | {s for p in reach[-1] for s in starts(child, p)})
            reach.reverse()

            def from_child(i: int, pos: int) -> Iterator[list[int]]:
                if i == len(kids):
                    yield []
                    return
                for e in sorted(e for e in reach[i + 1] if e > pos and pos in starts(kids[i], e)):
                    for run in picks(kids[i], pos, e):
                        for rest in from_child(i + 1, e):
                            yield run + rest
                if pos in reach[i + 1]:  # the child did not run
                    yield from from_child(i + 1, pos)

            for run in from_child(0, start):
                yield [*run, node]

        root = len(self.order) - 1
        if not names or 0 not in starts(root, len(names)):
            return []
        return list(itertools.islice(picks(root, 0, len(names)), self.limit))


def snapshot(nodes: list[py_trees.behaviour.Behaviour]) -> list[tuple[py_trees.behaviour.Behaviour, dict]]:
    """The state of every node (its attributes), to try a tick and take it back (:func:`restore`)."""
    return [(node, dict(vars(node))) for node in nodes]


def restore(saved: list[tuple[py_trees.behaviour.Behaviour, dict]]) -> None:
    """Puts the nodes back as :func:`snapshot` found them."""
    for node, state in saved:
        vars(node).clear()
        vars(node).update(state)
