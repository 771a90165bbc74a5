"""What the palette knows of one node ID: its kind, ports, how to build it and read it back."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import py_trees

from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.trees.port_types import PortModel

__all__ = ["Runtime", "NodeModel", "KINDS", "Build"]

KINDS = ("Action", "Condition", "Control", "Decorator")
"""Node kinds of a TreeNodesModel: leaves (Action, Condition: never RUNNING), Control (one or more
children), Decorator (exactly one child)."""


@dataclass(frozen=True)
class Runtime:
    """What the runtime hands every node when a tree file is loaded: never a port.

    Attributes:
        config: The typed config (defaults when None).
        perceive: The perceiver of :class:`~anticipate.behaviors.perception.AlignAndPerceive`
            (its default, onboard perception, when None).
    """

    config: Config | None = None
    perceive: Perceiver | None = None


Build = Callable[[str, dict[str, Any], Sequence[py_trees.behaviour.Behaviour], Runtime],
                 py_trees.behaviour.Behaviour]
"""``(name, port values, children, runtime) -> node``; raises
:class:`~anticipate.trees.port_types.PortError` when the values do not fit the node."""


@dataclass(frozen=True)
class NodeModel:
    """One registered node ID.

    Attributes:
        id: The ID a tree file names it by (the element name, or ``ID=`` of ``<Action>``...).
        kind: One of :data:`KINDS`.
        ports: Its ports, in the order a file lists them.
        description: One sentence for people and editors.
        build: Makes the py_trees node from a file's values (see :data:`Build`).
        values: The port values of a built node (what a file must hold to build it again).
        matches: Whether a built node is one of this ID (the writer's lookup).
        py_trees: What the node is in py_trees (for the mapping table).
        builtin: A BT.CPP built-in ID (an editor knows it; not exported as a model).
    """

    id: str
    kind: str
    ports: tuple[PortModel, ...]
    description: str
    build: Build
    values: Callable[[py_trees.behaviour.Behaviour], dict[str, Any]]
    matches: Callable[[py_trees.behaviour.Behaviour], bool]
    py_trees: str = ""
    builtin: bool = False

    def port(self, name: str) -> PortModel | None:
        """The port called ``name``, or None."""
        return next((p for p in self.ports if p.name == name), None)

    @property
    def children(self) -> tuple[int, int | None]:
        """Least and most children (None: no bound)."""
        if self.kind == "Control":
            return (1, None)
        if self.kind == "Decorator":
            return (1, 1)
        return (0, 0)
