"""Stable node ids and the tree's structure by id.

py_trees gives every node a random ``uuid.uuid4()``; :func:`assign_ids` replaces it with an id
derived from the node's path from the root, so the same tree gets the same ids in every process
and every run::

    assign_ids(root)              # node.id = uuid5(NAMESPACE, [[0, "Mission"], [1, "Safety guard"], ...])
    tree_structure(root)          # {"root": id, "nodes": [{"id", "parent", "name", "type", ...}]}

A path is the list of ``[index among its siblings, name]`` from the root down to the node (the
root's index is 0): names alone are not unique among siblings, the index is. Nothing in py_trees
keeps a node's id beyond a tick (composites, visitors and blackboard clients hold the nodes
themselves or their own ids), so ids are assigned before the tree is set up and ticked.

:func:`tree_structure` is the tree as data: every node's id, parent id, class, the module of its
class, its kind (:func:`anticipate.trees.render.node_kind`), its name, the ids of its children in
order, and for composites and decorators the parameters that decide how they tick (``memory``,
the Parallel's policy, ``num_failures``...).
"""

from __future__ import annotations

import enum
import inspect
import json
import uuid
from collections.abc import Iterator

import py_trees
from py_trees.common import ParallelPolicy, Status

from anticipate.trees.render import node_kind

__all__ = ["NAMESPACE", "assign_ids", "node_params", "node_path", "path_id", "tree_structure",
           "walk"]

#: The namespace of every node id (``uuid5(NAMESPACE, path)``).
NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "anticipate:behaviour-tree-node")

_Scalar = bool | int | float | str | None
_NOT_PARAMS = frozenset({"self", "name", "child", "children"})


def walk(root: py_trees.behaviour.Behaviour) -> Iterator[tuple[py_trees.behaviour.Behaviour, list[list]]]:
    """Every node of the tree, parents before children, with its path (``[[index, name], ...]``)."""
    stack: list[tuple[py_trees.behaviour.Behaviour, list[list]]] = [(root, [[0, root.name]])]
    while stack:
        node, path = stack.pop()
        yield node, path
        for index in reversed(range(len(node.children))):
            child = node.children[index]
            stack.append((child, [*path, [index, child.name]]))


def node_path(node: py_trees.behaviour.Behaviour) -> list[list]:
    """The node's path from its root: ``[[index among its siblings, name], ...]``."""
    path: list[list] = []
    while node.parent is not None:
        path.append([node.parent.children.index(node), node.name])
        node = node.parent
    path.append([0, node.name])
    return path[::-1]


def path_id(path: list[list]) -> uuid.UUID:
    """The id of the node at ``path`` (:func:`node_path`)."""
    return uuid.uuid5(NAMESPACE, json.dumps(path, ensure_ascii=False, separators=(",", ":")))


def assign_ids(root: py_trees.behaviour.Behaviour) -> dict[uuid.UUID, py_trees.behaviour.Behaviour]:
    """Gives every node of the tree under ``root`` its path's id (:func:`path_id`).

    Returns:
        The nodes by their new id.
    """
    nodes = {}
    for node, path in walk(root):
        node.id = path_id(path)
        nodes[node.id] = node
    return nodes


def _jsonable(value: object) -> _Scalar | list | None:
    if isinstance(value, Status):
        return value.value
    if isinstance(value, enum.Enum):
        return value.name
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)) and all(isinstance(v, (bool, int, float, str)) for v in value):
        return list(value)
    return None


def node_params(node: py_trees.behaviour.Behaviour) -> dict:
    """The parameters that decide how a composite or decorator ticks (``{}`` for a leaf).

    Sequences and selectors: ``memory``; parallels: ``policy`` (the policy's class name),
    ``synchronise`` and for ``SuccessOnSelected`` the ``selected`` children's ids; decorators: the
    arguments of their class's constructor kept as attributes of the same name with a plain value
    (``num_failures``, ``duration``, ``policy``...).
    """
    if isinstance(node, py_trees.composites.Parallel):
        policy = node.policy
        params: dict = {"policy": type(policy).__name__, "synchronise": bool(policy.synchronise)}
        if isinstance(policy, ParallelPolicy.SuccessOnSelected):
            params["selected"] = [str(child.id) for child in policy.children]
        return params
    if isinstance(node, (py_trees.composites.Sequence, py_trees.composites.Selector)):
        return {"memory": bool(node.memory)}
    if not isinstance(node, (py_trees.composites.Composite, py_trees.decorators.Decorator)):
        return {}
    params = {}
    if isinstance(node, py_trees.decorators.Condition):
        params["status"] = node.succeed_status.value
    for name, parameter in inspect.signature(type(node).__init__).parameters.items():
        if name in _NOT_PARAMS or name in params or parameter.kind in (parameter.VAR_POSITIONAL,
                                                                        parameter.VAR_KEYWORD):
            continue
        value = _jsonable(getattr(node, name, None))
        if value is not None:
            params[name] = value
    return params


def tree_structure(root: py_trees.behaviour.Behaviour) -> dict:
    """The tree as data, parents before children (ids as :func:`assign_ids` left them).

    ::

        {"root": "6f1c...", "nodes": [
            {"id": "6f1c...", "parent": None, "name": "Mission", "type": "Parallel",
             "module": "py_trees.composites", "kind": "Parallel",
             "params": {"policy": "SuccessOnSelected", "synchronise": False, "selected": ["9a0e..."]},
             "children": ["2b7d...", "9a0e..."]},
            ...]}
    """
    nodes = []
    for node, _ in walk(root):
        nodes.append({"id": str(node.id), "parent": None if node.parent is None else str(node.parent.id),
                      "name": node.name, "type": type(node).__name__, "module": type(node).__module__,
                      "kind": node_kind(node), "params": node_params(node),
                      "children": [str(child.id) for child in node.children]})
    return {"root": str(root.id), "nodes": nodes}
