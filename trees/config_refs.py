"""References to the run's config in tree files: ``{@config.section.field}``.

A port that takes a value fixed when the tree is loaded (a number, a flag, a duration...) may name
a field of the config instead of holding a literal::

    <Wait name="Let the cost map clear" duration="{@config.tree.nav_recovery_wait}"/>
    <PyRetry name="Grasp table" num_retries="{@config.grasp.grasp_retries}">

In BT.CPP's syntax this is an entry of the top-level blackboard (``{@key}``, BT.CPP 4.6), so the
file stays loadable by BT.CPP tools (which would take the value from the top-level entry
``config.tree.nav_recovery_wait``). Here the loader puts in the port the value of the config the
tree is loaded with (the defaults, then ``--config`` and the scenario's overrides), so a file
holds no copy of a default. The field must exist and fit the port: an ``int`` for an integer
port, an ``int`` or ``float`` for a number, a ``bool`` for a flag, text for text or an enum's
choices, and the same unit (a port in ``s`` takes a field in ``s``). A ``<SubTree>`` may pass such
a reference on like any other value.

The reader remembers which ports of a built node came from the config (:func:`remember`), so a
tree written back (:func:`anticipate.trees.xml_writer.tree_to_xml`) keeps the references
(:func:`config_ports`) instead of freezing the values of one config.
"""

from __future__ import annotations

import dataclasses
import types
import typing
import weakref
from enum import Enum
from typing import Any

from anticipate.config import Config
from anticipate.trees.port_types import PortError, PortModel, did_you_mean, type_name
from anticipate.validation import field_types, rule_of

__all__ = ["PREFIX", "config_field", "config_reference", "config_value", "remember", "config_ports"]

PREFIX = "@config."
"""What a reference's key starts with: ``{@config.tree.nav_recovery_wait}``."""

_REMEMBERED: weakref.WeakKeyDictionary[Any, dict[str, str]] = weakref.WeakKeyDictionary()


def config_field(key: str) -> str | None:
    """``section.field`` of the key of a ``{@config.section.field}`` reference; None for any
    other key."""
    return key[len(PREFIX):] if key.startswith(PREFIX) else None


def config_reference(path: str) -> str:
    """The attribute text that refers to the config field ``path`` (``section.field``)."""
    return "{" + PREFIX + path + "}"


def _declared(hint: Any) -> tuple[set[type], bool]:
    """The types a field's annotation allows, and whether None is one of them."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = set(typing.get_args(hint))
        return {a for a in args if a is not type(None)}, type(None) in args
    return {typing.get_origin(hint) or hint}, False


def _fits(port: PortModel, declared: set[type]) -> bool:
    kind = port.type
    if kind is bool:
        return declared == {bool}
    if kind is int:
        return declared == {int}
    if kind is float:
        return bool(declared) and declared <= {int, float}
    if kind is str or (isinstance(kind, type) and issubclass(kind, Enum)):
        return declared == {str} or declared == {kind}
    return False


def config_value(config: Config, path: str, port: PortModel) -> Any:
    """The value the field ``path`` (``section.field``) of ``config`` gives ``port``.

    Raises:
        PortError: No such section or field, or a field of another type or unit than the port's.
    """
    ref = config_reference(path)
    section, _, name = path.partition(".")
    sections = field_types(Config)
    if section not in sections:
        raise PortError(f"port {port.name}: {ref}: the config has no section {section!r}"
                        + did_you_mean(section, sections))
    cls = sections[section]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        raise PortError(f"port {port.name}: {ref}: config section {section} has no field {name!r}"
                        + did_you_mean(name, fields))
    declared, optional = _declared(field_types(cls)[name])
    shown = " | ".join(sorted(t.__name__ for t in declared)) + (" | None" if optional else "")
    if not _fits(port, declared):
        raise PortError(f"port {port.name}: {ref} is of type {shown}; the port's type is {type_name(port)}")
    rule = rule_of(fields[name])
    unit = rule.unit if rule is not None else ""
    if port.type in (int, float) and unit != port.unit:
        raise PortError(f"port {port.name}: {ref} is {f'in {unit}' if unit else 'without a unit'}; "
                        f"the port is {f'in {port.unit}' if port.unit else 'without a unit'}")
    value = getattr(getattr(config, section), name)
    if value is None:
        if port.default is not None:
            raise PortError(f"port {port.name}: {ref} is None in this config; the port needs a value")
        return None
    if port.type is float:
        return float(value)
    if isinstance(port.type, type) and issubclass(port.type, Enum):
        try:
            return port.type(value)
        except ValueError:
            choices = ", ".join(str(m.value) for m in port.type)
            raise PortError(f"port {port.name}: {ref} is {value!r}, not one of {choices}") from None
    return value


def remember(node: Any, ports: dict[str, str]) -> None:
    """Notes that the ports ``{port: "section.field"}`` of ``node`` came from the config."""
    if ports:
        _REMEMBERED[node] = dict(ports)


def config_ports(node: Any) -> dict[str, str]:
    """``{port: "section.field"}`` of the ports of ``node`` that came from the config (empty for
    a node not read from a file, or none of whose ports did)."""
    return dict(_REMEMBERED.get(node, {}))
