"""The leaf palette: every node ID a tree file may name, with its typed ports.

Leaves are found, not listed: every class of :mod:`anticipate.behaviors` that declares its ports
with :func:`anticipate.behaviors.ports.ports` is registered under its class name. A leaf's port
has the declared type, unit and direction; its default (or that it is required) is the
constructor's, and its description is the constructor parameter's entry in the class docstring
(``Args:``). Constructor parameters that are no port are what the runtime provides
(:data:`RUNTIME_PARAMETERS`: the config, the perceiver); the robot comes at setup. Registration
fails when a constructor parameter is neither (a leaf changed without its declaration).

:data:`PALETTE` holds the leaves and the control nodes of
:mod:`anticipate.trees.control_models`; :meth:`Palette.extended` adds models (a test's own leaves).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import py_trees

import anticipate.behaviors
from anticipate.behaviors.ports import declared_ports, is_condition, port_values
from anticipate.trees.control_models import CONTROL_MODELS
from anticipate.trees.node_model import NodeModel, Runtime
from anticipate.trees.port_types import REQUIRED, PortModel

__all__ = ["Palette", "PALETTE", "RUNTIME_PARAMETERS", "leaf_models", "leaf_model", "plain_text"]

RUNTIME_PARAMETERS = ("config", "perceive")
"""Constructor parameters of leaves that the runtime provides when a tree file is loaded."""

_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")


def plain_text(text: str) -> str:
    """Docstring text without its markup (``:class:`~a.B``` -> ``B``, double backquotes dropped)."""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    return " ".join(text.replace("``", "").split())


def _summary(doc: str | None) -> str:
    """The first paragraph of a docstring, as plain text."""
    return plain_text(inspect.cleandoc(doc or "").split("\n\n", 1)[0])


def _arg_descriptions(doc: str | None) -> dict[str, str]:
    """``{parameter: description}`` of the ``Args:`` section of a Google-style docstring."""
    out: dict[str, str] = {}
    in_args, indent, current = False, None, None
    for line in inspect.cleandoc(doc or "").splitlines():
        if line.strip() == "Args:":
            in_args, indent, current = True, None, None
            continue
        if not in_args or not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        if indent is None:
            indent = depth
        if depth < indent or depth == 0:
            in_args = False
            continue
        match = re.match(r"\*{0,2}(\w+)(?: \([^)]*\))?:\s*(.*)", line.strip())
        if depth == indent and match:
            current = match.group(1)
            out[current] = match.group(2)
        elif current is not None:
            out[current] += " " + line.strip()
    return {name: plain_text(text) for name, text in out.items()}


def leaf_model(cls: type) -> NodeModel:
    """The model of the leaf class ``cls`` (its declared ports, see the module docstring).

    Raises:
        TypeError: A constructor parameter is neither a port nor provided by the runtime, or a
            port has no description in the class docstring.
    """
    declared = declared_ports(cls)
    if declared is None:
        raise TypeError(f"{cls.__name__} declares no ports (anticipate.behaviors.ports.ports)")
    parameters = inspect.signature(cls).parameters
    names = {p.name for p in declared}
    runtime = [name for name in RUNTIME_PARAMETERS if name in parameters]
    stray = [name for name in parameters if name not in {"name", *names, *runtime}]
    if stray:
        raise TypeError(f"{cls.__name__}: constructor parameters {stray} are neither ports nor runtime")
    described = _arg_descriptions(cls.__doc__)
    models = []
    for port in declared:
        if port.name not in described:
            raise TypeError(f"{cls.__name__}: port {port.name} has no entry in the docstring's Args")
        default = parameters[port.name].default
        models.append(PortModel(port.name, port.type, REQUIRED if default is inspect.Parameter.empty else default,
                                port.unit, described[port.name], port.direction))

    def build(name: str, values: dict[str, Any], children: Sequence[py_trees.behaviour.Behaviour],
              rt: Runtime) -> py_trees.behaviour.Behaviour:
        given: dict[str, Any] = {"config": rt.config, "perceive": rt.perceive}
        return cls(name, **values, **{k: given[k] for k in runtime})

    return NodeModel(cls.__name__, "Condition" if is_condition(cls) else "Action", tuple(models),
                     _summary(cls.__doc__), build, port_values, lambda node: type(node) is cls,
                     f"``{cls.__module__.removeprefix('anticipate.')}.{cls.__name__}``")


def leaf_models() -> tuple[NodeModel, ...]:
    """Every leaf of :mod:`anticipate.behaviors` that declares its ports, by module and class."""
    models = []
    for info in sorted(pkgutil.iter_modules(anticipate.behaviors.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"anticipate.behaviors.{info.name}")
        for _, cls in sorted(inspect.getmembers(module, inspect.isclass), key=lambda m: m[0]):
            if cls.__module__ == module.__name__ and declared_ports(cls) is not None:
                models.append(leaf_model(cls))
    return tuple(models)


class Palette:
    """Node models by ID.

    Args:
        models: The models (IDs must be unique).
    """

    def __init__(self, models: Iterable[NodeModel]) -> None:
        self._models: dict[str, NodeModel] = {}
        for model in models:
            if model.id in self._models:
                raise ValueError(f"node ID {model.id!r} is registered twice")
            self._models[model.id] = model

    def get(self, node_id: str) -> NodeModel | None:
        """The model of ``node_id``, or None."""
        return self._models.get(node_id)

    def __iter__(self) -> Iterator[NodeModel]:
        return iter(self._models.values())

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._models

    @property
    def ids(self) -> list[str]:
        """Every registered ID."""
        return list(self._models)

    def model_of(self, node: py_trees.behaviour.Behaviour) -> NodeModel | None:
        """The model a built node is an instance of (None: no tree file can hold it)."""
        return next((m for m in self._models.values() if m.matches(node)), None)

    def extended(self, models: Iterable[NodeModel]) -> Palette:
        """This palette with ``models`` added."""
        return Palette([*self._models.values(), *models])


PALETTE = Palette([*CONTROL_MODELS, *leaf_models()])
"""The control nodes, decorators and every leaf of :mod:`anticipate.behaviors`."""
