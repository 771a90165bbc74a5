"""Port values as tree files write them: the text of an attribute <-> the typed value.

One rule per port type (``bool``, ``int``, ``float`` with an optional unit, ``str``, an enum's
choices, a blackboard reference ``{key}``, the name of another node, a list of child names).
Conversion errors are :class:`PortError` with a sentence naming the port; the reader adds the
file and line.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import py_trees

from anticipate.behaviors.ports import BlackboardKey

__all__ = ["PortError", "PortModel", "REQUIRED", "NodeNames", "parse_value", "format_value", "type_name",
           "reference", "is_key_port", "is_node_port", "did_you_mean"]


class PortError(ValueError):
    """A port value that does not convert, or a node whose ports do not fit together."""


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""The default of a port that has none: a tree file must give it."""


class NodeNames:
    """Marker type of a port listing children of the node by name, separated by ``;``."""


@dataclass(frozen=True)
class PortModel:
    """A port as the palette knows it.

    Attributes:
        name: Attribute name in a tree file.
        type: ``bool``, ``int``, ``float``, ``str``, an enum, :class:`BlackboardKey`,
            :class:`NodeNames` or a behaviour class (the port names such a node).
        default: The value when a file omits it (:data:`REQUIRED`: it must be given; None: the
            port is optional and None when omitted).
        unit: Unit of a number, empty when it has none.
        description: What the port sets, for people and editors.
        direction: ``input``, ``output`` or ``inout`` (blackboard keys); other ports are inputs.
    """

    name: str
    type: type
    default: Any = REQUIRED
    unit: str = ""
    description: str = ""
    direction: str = "input"

    @property
    def required(self) -> bool:
        """Whether a tree file must give the port."""
        return self.default is REQUIRED


_TRUE = {"1", "true", "True", "TRUE"}
_FALSE = {"0", "false", "False", "FALSE"}
_INT = re.compile(r"[+-]?\d+")
_NUMBER = re.compile(r"([+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?))\s*(\S*)")
_KEY = re.compile(r"@?/?[A-Za-z0-9_.\-]+(?:/[A-Za-z0-9_.\-]+)*")


def did_you_mean(word: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` naming the option closest to ``word``, or empty text."""
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def is_key_port(port: PortModel) -> bool:
    """Whether the port names a blackboard entry."""
    return port.type is BlackboardKey


def is_node_port(port: PortModel) -> bool:
    """Whether the port names another node of the tree."""
    return isinstance(port.type, type) and issubclass(port.type, py_trees.behaviour.Behaviour)


def reference(text: str) -> str | None:
    """The key of a blackboard reference ``{key}``, None for a literal.

    Raises:
        PortError: Braces around something that is no key.
    """
    if not (text.startswith("{") and text.endswith("}")):
        return None
    key = text[1:-1]
    if not _KEY.fullmatch(key):
        raise PortError(f"{text!r} is not a blackboard reference {{key}} (letters, digits, _ . - and /)")
    return key


def type_name(port: PortModel) -> str:
    """The port's type as a TreeNodesModel writes it."""
    if is_key_port(port):
        return "key"
    if port.type is NodeNames:
        return "node names"
    if is_node_port(port):
        return f"node name ({port.type.__name__})"
    return port.type.__name__


def parse_value(port: PortModel, text: str) -> Any:
    """The value of ``port`` written ``text`` (not a blackboard reference).

    Raises:
        PortError: The text does not convert (the message names the port and the expected type).
    """
    kind = port.type
    if kind is bool:
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        raise PortError(f"port {port.name}: {text!r} is not a bool (true or false)")
    if kind is int:
        if not _INT.fullmatch(text.strip()):
            raise PortError(f"port {port.name}: {text!r} is not an integer")
        return int(text)
    if kind is float:
        match = _NUMBER.fullmatch(text.strip())
        if match is None:
            raise PortError(f"port {port.name}: {text!r} is not a number")
        if match.group(2) and match.group(2) != port.unit:
            expected = f"in {port.unit}" if port.unit else "without a unit"
            raise PortError(f"port {port.name}: {text!r} has the unit {match.group(2)!r}; the port is {expected}")
        value = float(match.group(1))
        if not math.isfinite(value):
            raise PortError(f"port {port.name}: {text!r} is not a finite number")
        return value
    if isinstance(kind, type) and issubclass(kind, Enum):
        choices = [str(m.value) for m in kind]
        if text not in choices:
            raise PortError(f"port {port.name}: {text!r} is not one of {', '.join(choices)}")
        return kind(text)
    if kind is NodeNames:
        names = [part.strip() for part in text.split(";")]
        if not all(names):
            raise PortError(f"port {port.name}: {text!r} is not a ;-separated list of node names")
        return names
    if kind is BlackboardKey:
        raise PortError(f"port {port.name} takes a blackboard entry, written {{key}}; got {text!r}")
    if is_node_port(port) and not text.strip():
        raise PortError(f"port {port.name}: the name of a {kind.__name__} node is empty")
    return text


def format_value(port: PortModel, value: Any) -> str:
    """The text a tree file holds for ``value`` of ``port`` (the inverse of :func:`parse_value`)."""
    kind = port.type
    if kind is bool:
        return "true" if value else "false"
    if kind is int:
        return str(int(value))
    if kind is float:
        return repr(float(value))
    if isinstance(kind, type) and issubclass(kind, Enum):
        return str(kind(value).value)
    if kind is NodeNames:
        return ";".join(value)
    if kind is BlackboardKey:
        return "{" + str(value) + "}"
    if is_node_port(port):
        return str(value.name)
    return str(value)
