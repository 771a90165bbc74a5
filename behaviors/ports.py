"""Port declarations of the leaves: what a tree author chooses for a leaf in a tree file.

A leaf declares its ports with the :func:`ports` class decorator, next to the class::

    @ports(Port("goal_key", BlackboardKey), Port("hold", bool), Port("tolerance", float, unit="m"))
    class NavigateTo(RobotBehaviour): ...

Each port is a constructor parameter of the same name. Its default (or that it is required) is the
constructor's default; its description is the parameter's entry in the class docstring's ``Args``
(the palette, :mod:`anticipate.trees.palette`, reads both, so neither is written twice). What the
runtime provides (the robot, the config, the perceiver) is no port: it is injected at construction
or setup. The decorator also records, on every instance, the value each port was constructed with
(:func:`port_values`), so a built tree can be written back to a file exactly.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

__all__ = ["BlackboardKey", "Port", "ports", "port_values", "declared_ports", "is_condition"]

T = TypeVar("T")

Direction = Literal["input", "output", "inout"]


class BlackboardKey:
    """Marker type of a port whose value names a blackboard entry (written ``{key}`` in a tree
    file); the leaf reads (``input``), writes (``output``) or does both (``inout``) with it."""


@dataclass(frozen=True)
class Port:
    """One port of a leaf.

    Attributes:
        name: The constructor parameter it sets.
        type: ``bool``, ``int``, ``float``, ``str``, an :class:`enum.Enum` subclass (its values are
            the choices), :class:`BlackboardKey`, or a behaviour class: then the port names
            another node of the tree, of that class, by its name.
        unit: Unit of a number (``m``, ``s``, ``rad``...), empty when it has none.
        direction: For a :class:`BlackboardKey`: whether the leaf reads the entry (``input``),
            writes it (``output``) or both (``inout``). Other ports are inputs.
    """

    name: str
    type: type
    unit: str = ""
    direction: Direction = "input"


_PORTS_ATTR = "PORTS"
_CONDITION_ATTR = "IS_CONDITION"
_VALUES_ATTR = "_port_values"


def ports(*declared: Port, condition: bool = False) -> Callable[[type[T]], type[T]]:
    """Class decorator declaring a leaf's ports (see the module docstring).

    Args:
        *declared: The ports, in the order a file lists them.
        condition: The leaf is a condition (it never returns RUNNING), not an action.

    Returns:
        The decorator: it sets the class's ``PORTS`` and ``IS_CONDITION`` and wraps its
        ``__init__`` so that every instance records its port values (the constructor itself runs
        unchanged).
    """

    def decorate(cls: type[T]) -> type[T]:
        init = cls.__init__
        signature = inspect.signature(init)
        names = tuple(port.name for port in declared)
        missing = [name for name in names if name not in signature.parameters]
        if missing:
            raise TypeError(f"{cls.__name__}: ports {missing} are no parameters of its constructor")

        @functools.wraps(init)
        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            init(self, *args, **kwargs)
            bound = signature.bind(self, *args, **kwargs)
            bound.apply_defaults()
            # The most derived declared class records last: its ports are the instance's.
            setattr(self, _VALUES_ATTR, {name: bound.arguments[name] for name in names})

        type.__setattr__(cls, "__init__", __init__)  # mypy rejects `cls.__init__ = ...`
        setattr(cls, _PORTS_ATTR, tuple(declared))
        setattr(cls, _CONDITION_ATTR, condition)
        return cls

    return decorate


def declared_ports(cls: type) -> tuple[Port, ...] | None:
    """The ports ``cls`` itself declares with :func:`ports` (None: it declares none; a class that
    only inherits a declaration declares none)."""
    value = cls.__dict__.get(_PORTS_ATTR)
    return tuple(value) if value is not None else None


def is_condition(cls: type) -> bool:
    """Whether ``cls`` was declared a condition (``ports(..., condition=True)``)."""
    return bool(cls.__dict__.get(_CONDITION_ATTR, False))


def port_values(node: object) -> dict[str, Any]:
    """The value each port of ``node`` was constructed with (empty for a node without ports)."""
    return dict(getattr(node, _VALUES_ATTR, {}))
