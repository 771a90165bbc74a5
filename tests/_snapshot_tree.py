"""The snapshot tests' mission and their view of a tree: what a py_trees_ros snapshot must show
of the live tree, and the same read from a snapshot (tests/test_ros2_snapshot_messages.py,
tests/test_ros2_snapshots.py)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import py_trees
from py_trees.common import Status
from py_trees_ros_interfaces.msg import Behaviour

from anticipate.app.runner import MissionRunner
from anticipate.config import Config
from anticipate.robot.ros2.snapshot_messages import TreeSnapshot
from anticipate.testing.scripted import lab_world
from anticipate.trees.builtin import load_builtin

_COMPOSITES = {"Sequence": Behaviour.SEQUENCE, "Selector": Behaviour.SELECTOR, "Parallel": Behaviour.PARALLEL}


def _expected_type(node: py_trees.behaviour.Behaviour) -> int:
    for cls in type(node).__mro__:
        if cls.__module__ == "py_trees.composites" and cls.__name__ in _COMPOSITES:
            return _COMPOSITES[cls.__name__]
    return Behaviour.DECORATOR if isinstance(node, py_trees.decorators.Decorator) else Behaviour.BEHAVIOUR


def live_tree(root: py_trees.behaviour.Behaviour) -> dict[uuid.UUID, tuple]:
    """Each node of the live tree by id: name, ``module.Class``, type constant, parent id,
    children's ids in order, status, feedback message, tip's id (its own when it has none)."""
    out = {}
    for node in root.iterate():
        tip = node.tip()
        out[node.id] = (node.name, f"{type(node).__module__}.{type(node).__name__}", _expected_type(node),
                        None if node.parent is None else node.parent.id, [c.id for c in node.children],
                        node.status, node.feedback_message, node.id if tip is None else tip.id)
    return out


def rebuilt_tree(snapshot: TreeSnapshot) -> dict[uuid.UUID, tuple]:
    """:func:`live_tree` read from a snapshot."""
    return {n.id: (n.name, n.class_name, n.type, n.parent, n.children, n.status, n.message, n.tip)
            for n in snapshot.nodes.values()}


def script_leaf(root: py_trees.behaviour.Behaviour, name: str, statuses: list[Status]) -> None:
    """The leaf ``name`` returns ``statuses`` tick by tick, the last one repeating."""
    (leaf,) = [n for n in root.iterate() if n.name == name and not n.children]
    calls = iter(statuses)
    vars(leaf).update(setup=lambda **kwargs: None, initialise=lambda: None, terminate=lambda new_status: None,
                      update=lambda: next(calls, statuses[-1]))


@contextmanager
def scripted_mission(record_path: Path | None = None) -> Iterator[MissionRunner]:
    """The mission tree in the scripted lab (testing/scripted.py): its first wait for the person
    fails (the table task is tried again), the rest runs its own logic; with ``record_path`` the
    runner writes its tick recording there."""
    config = Config()
    robot, blackboard = lab_world(config)
    root = load_builtin("mission", config)
    script_leaf(root, "Wait for the person", [Status.FAILURE, Status.SUCCESS])
    with MissionRunner(root, robot, config, blackboard, record_path=record_path,
                       on_event=lambda line: None) as runner:
        yield runner
