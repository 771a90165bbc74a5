"""The built-in trees: BT.CPP v4 files in ``trees/xml/`` (package data), loaded by name.

::

    root = load_builtin("mission", config)                      # trees/xml/mission.xml
    root = load_builtin("mission", config, anticipation=False)  # its BehaviorTree MissionBaseline
    grasp = load_subtree("table_task", "Grasp", name="Grasp table", cls="table")  # a part alone

The files are the one home of these trees: ``anticipate demo``, ``run``, ``tree show``, ``tree
test`` and the benches load them, and what the config decides (retry counts, the recovery wait)
is a reference to the config in the file (``{@config.section.field}``,
:mod:`anticipate.trees.config_refs`), filled in from the config each load is given. The tree
``NAME`` is the main tree of ``trees/xml/NAME.xml``; its baseline (without the paper's
anticipation: the touchscreen, no Algorithm 1, Algorithm 3 without the goal term) is the
BehaviorTree :data:`TREES` names in the same file (None: the tree has no other variant). The files
include each other (``<include>``): ``navigation.xml`` <- ``table_task.xml`` (with the grasp and
stow subtrees the chair shares) <- ``chair_task.xml`` <- ``mission.xml``; ``corner_run.xml`` and
``carry_experiment.xml`` are the benches' trees.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from xml.sax.saxutils import quoteattr

import py_trees

from anticipate.behaviors.common import TASK_KEYS
from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.trees.xml_reader import RUNTIME_KEYS, load_tree, read_tree

__all__ = ["TREE_DIR", "TREES", "tree_file", "load_builtin", "load_subtree", "mission_tree"]

TREE_DIR = Path(__file__).parent / "xml"
"""Where the built-in tree files are."""

TREES: dict[str, str | None] = {
    "mission": "MissionBaseline",
    "table_task": "TableTaskBaseline",
    "chair_task": None,
    "navigation": None,
    "corner_run": "CornerRunBaseline",
    "carry_experiment": "CarryExperimentBaseline",
}
"""The built-in trees by name, each with the BehaviorTree of its baseline variant (None: none)."""


def tree_file(name: str) -> Path:
    """The file of the built-in tree ``name``.

    Raises:
        UserError: No built-in tree has that name.
    """
    if name not in TREES:
        raise UserError(f"unknown tree {name!r} (known: {', '.join(TREES)})")
    return TREE_DIR / f"{name}.xml"


def load_builtin(name: str, config: Config | None = None, *, anticipation: bool = True,
                 perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """The built-in tree ``name`` read from its file, for ``config``.

    Args:
        name: A name of :data:`TREES`.
        config: The config its nodes get and its ``{@config...}`` ports read (defaults when None).
        anticipation: The paper's tree (True) or its baseline variant (False).
        perceive: The perceiver of the grasp's ``AlignAndPerceive`` (onboard perception when None).
    """
    path = tree_file(name)
    main = None if anticipation else TREES[name]
    return load_tree(path, main=main, config=config, perceive=perceive)


def load_subtree(tree: str, subtree_id: str, /, *, config: Config | None = None, perceive: Perceiver | None = None,
                 provided: Iterable[str] = RUNTIME_KEYS | set(TASK_KEYS), **ports: str) -> py_trees.behaviour.Behaviour:
    """One BehaviorTree of the built-in file ``tree`` alone, as a ``<SubTree>`` given ``ports``
    (attribute texts: a literal, a ``{key}``; ``name`` names the instance), e.g. the grasp for a
    test: ``load_subtree("table_task", "Grasp", name="Grasp table", cls="table")``.

    Args:
        tree: A name of :data:`TREES` (the file).
        subtree_id: The BehaviorTree's ID.
        config: As :func:`load_builtin`.
        perceive: As :func:`load_builtin`.
        provided: Blackboard keys the caller writes before the first tick (default: the
            runtime's and the task's, :data:`~anticipate.behaviors.common.TASK_KEYS`, which the
            steps before a part of a task write).
        **ports: The SubTree's attributes.
    """
    attributes = "".join(f" {port}={quoteattr(text)}" for port, text in ports.items())
    text = (f'<root BTCPP_format="4" main_tree_to_execute="Main"><include path={quoteattr(str(tree_file(tree)))}/>'
            f'<BehaviorTree ID="Main"><SubTree ID={quoteattr(subtree_id)}{attributes}/></BehaviorTree></root>')
    return read_tree(text, f"<{subtree_id} of {tree}.xml>", config=config, perceive=perceive, provided=provided)


def mission_tree(config: Config | None = None, *, tree: str | Path | None = None, anticipation: bool = True,
                 perceive: Perceiver | None = None) -> py_trees.behaviour.Behaviour:
    """The tree a run ticks: the main tree of the file ``tree``, else the built-in mission (or its
    baseline without ``anticipation``); validated before anything ticks.

    Raises:
        TreeFileError: ``"<file>:<line>: <problem>"``.
    """
    if tree is not None:
        return load_tree(tree, config=config, perceive=perceive)
    return load_builtin("mission", config, anticipation=anticipation, perceive=perceive)
