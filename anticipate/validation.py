"""One validator for every input file: plain dataclasses described by their fields' metadata.

The config, the ROS 2 config, the scenario specs and the co-carrier's parameters are plain
dataclasses. Each field that needs more than its type says carries a :class:`Rule` in
``dataclasses.field(metadata=...)``, written with the helpers :func:`bounded`, :func:`choice`,
:func:`vector`, :func:`sequence`, :func:`mapping_of`, :func:`renamed`, :func:`nested` (or
:func:`ruled` with any :class:`Rule`)::

    @dataclass
    class Limits:
        max_lin: float = bounded(1.0, 0.0, 5.0, unit="m/s")
        wheels: int = bounded(4, 3, 8)

(an attribute docstring after each field documents it, as on any dataclass).

:func:`from_mapping` builds such a dataclass from a parsed mapping, or overrides an existing
instance with one (:func:`anticipate.yaml_reader.load_yaml_mapping` reads the mapping from a YAML
file within the size and depth bounds). Every problem raises the caller's
:class:`~anticipate.errors.ValidationError` subclass with ONE line
``"<file>: <dotted.key>: <problem>"``, e.g.
``lab.yaml: furniture[2].pose: expected 3 numbers [x, y, theta], got 2``.

What the validator checks, in this order per mapping: unknown keys, missing required keys, then
each value in field order (type; numbers finite and within the rule's inclusive bounds; strings
non-empty and one of the rule's options; sequences of the rule's length or count; ids unique),
then the dataclass's own ``validate()`` method if it has one, which raises :class:`Invalid` for
checks across fields. Only the schema's own types are walked, so the depth of the work is that of
the schema whatever the data holds.

The dataclasses stay plain: ``dataclasses.replace`` and ``dataclasses.asdict`` work on them as
before, and nothing is checked when code builds one directly.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Union, get_args, get_origin

from anticipate.errors import ValidationError

__all__ = [
    "REQUIRED",
    "Rule",
    "Invalid",
    "bounded",
    "choice",
    "vector",
    "sequence",
    "mapping_of",
    "renamed",
    "nested",
    "ruled",
    "rule_of",
    "field_types",
    "from_mapping",
    "check_number",
    "describe",
]

REQUIRED: Any = dataclasses.MISSING
"""The ``default`` of a field helper for a field without a default (a required key)."""

_RULE = "anticipate.validation"


@dataclass(frozen=True)
class Rule:
    """What a field's value must be beyond its type (every part optional).

    Attributes:
        low: Smallest number allowed (inclusive); for a sequence or mapping of numbers, of each number.
        high: Largest number allowed (inclusive).
        unit: Unit of the bounds, for messages.
        options: The strings allowed.
        length: Exact number of items of a sequence.
        min_items: Fewest items of a sequence.
        max_items: Most items of a sequence or mapping.
        what: The items, for messages (``"numbers [x, y, theta]"``).
        item: The rule of each item (a sequence's items, a mapping's values) when it is not the
            bounds above.
        key: The key in the file when it is not the field's name.
        unique: Name of an attribute of the items that must differ between them (ids).
        base: ``base(mapping) -> instance`` that a nested mapping overrides (presets).
        shorthand: A value that is not a mapping stands for ``{shorthand: value}``.
        fallback: ``fallback(values) -> value`` of a key the file leaves out, from the values of
            the fields before it.
    """

    low: float | None = None
    high: float | None = None
    unit: str = ""
    options: tuple[str, ...] | None = None
    length: int | None = None
    min_items: int = 0
    max_items: int | None = None
    what: str = "items"
    item: Rule | None = None
    key: str | None = None
    unique: str | None = None
    base: Callable[[Mapping[str, Any]], Any] | None = None
    shorthand: str | None = None
    fallback: Callable[[dict[str, Any]], Any] | None = None


class Invalid(Exception):
    """Raised by a dataclass's ``validate()``: ``key`` (relative to the object, "" for itself) and
    the problem; :func:`from_mapping` turns it into the one-line error."""

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(key, problem)
        self.key = key
        self.problem = problem


# ---- field helpers ------------------------------------------------------------------------------


def ruled(default: Any, rule: Rule) -> Any:
    """A dataclass field (``default`` or :data:`REQUIRED`; a list or dict default is copied for
    each instance) that carries ``rule``; the helpers below build the usual rules."""
    metadata = {_RULE: rule}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=metadata)
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=functools.partial(copy.deepcopy, default),
                                 metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def bounded[T](default: T, low: float, high: float, *, unit: str = "", key: str | None = None) -> T:
    """A number (``int`` or ``float``, optionally ``None``) within ``[low, high]``."""
    return ruled(default, Rule(low=low, high=high, unit=unit, key=key))


def choice(default: Any, options: typing.Iterable[str], *, key: str | None = None) -> Any:
    """A string that is one of ``options``."""
    return ruled(default, Rule(options=tuple(options), key=key))


def vector(default: Any, low: float, high: float, *, what: str, unit: str = "",
           length: int | None = None, key: str | None = None) -> Any:
    """A fixed-size sequence of numbers within ``[low, high]`` (``length`` for a ``list`` field;
    a ``tuple[float, float]`` field has the length of its type)."""
    return ruled(default, Rule(low=low, high=high, unit=unit, what=what, length=length, key=key))


def sequence(default: Any, *, max_items: int | None = None, min_items: int = 0,
             length: int | None = None, what: str = "items", item: Rule | None = None,
             unique: str | None = None, key: str | None = None) -> Any:
    """A sequence of at most ``max_items`` (or exactly ``length``) items, each by ``item``."""
    return ruled(default, Rule(max_items=max_items, min_items=min_items, length=length, what=what,
                                item=item, unique=unique, key=key))


def mapping_of(default: Any, *, max_items: int, item: Rule | None = None, key: str | None = None) -> Any:
    """A mapping of at most ``max_items`` string keys to values, each by ``item``."""
    return ruled(default, Rule(max_items=max_items, item=item, key=key))


def renamed(default: Any, key: str) -> Any:
    """A field whose key in a file is ``key`` (its type says the rest)."""
    return ruled(default, Rule(key=key))


def nested(default: Any, *, base: Callable[[Mapping[str, Any]], Any] | None = None,
           key: str | None = None) -> Any:
    """A nested dataclass whose mapping overrides ``base(mapping)`` (a preset) instead of the
    class's defaults."""
    return ruled(default, Rule(base=base, key=key))


def rule_of(f: dataclasses.Field) -> Rule | None:
    """The :class:`Rule` of a dataclass field (None: its type says all)."""
    rule = f.metadata.get(_RULE)
    return rule if isinstance(rule, Rule) else None


@functools.cache
def field_types(cls: type) -> dict[str, Any]:
    """The resolved type of each field of the dataclass ``cls``."""
    return typing.get_type_hints(cls)


# ---- building -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Context:
    source: str
    error: type[ValidationError]

    def fail(self, where: str, problem: str) -> typing.NoReturn:
        raise self.error(f"{self.source}: {where or 'top level'}: {problem}")


def from_mapping[T](cls: type[T], data: Any, *, source: str, error: type[ValidationError],
                 base: T | None = None) -> T:
    """The dataclass ``cls`` built from the nested mapping ``data``, validated by its rules.

    Args:
        cls: A dataclass whose fields have types (and :class:`Rule` metadata).
        data: The parsed mapping (e.g. :func:`load_yaml_mapping`'s).
        source: The file (or other origin) that error messages name first.
        error: The :class:`~anticipate.errors.ValidationError` subclass to raise.
        base: An instance the mapping overrides (keys it leaves out keep the base's values;
            nested dataclasses are overridden key by key); None builds from the defaults.

    Raises:
        ValidationError: ``error("<source>: <dotted.key>: <problem>")`` at the first problem.
    """
    return _build(cls, data, "", _Context(source, error), base)


def _join(prefix: str, key: str) -> str:
    if not key:
        return prefix
    if not prefix:
        return key
    return f"{prefix}{key}" if key.startswith("[") else f"{prefix}.{key}"


def _shown(key: Any) -> str:
    """A key of the data as the dotted key of a message shows it: as written when it is plain
    printable text, else quoted (a newline or control character in a key would break the one line)."""
    if isinstance(key, str):
        return key if key and key.isprintable() and key.strip() == key else repr(key)
    return str(key)


def _file_key(f: dataclasses.Field) -> str:
    rule = rule_of(f)
    return rule.key if rule is not None and rule.key else f.name


def _has_default(f: dataclasses.Field) -> bool:
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


def _build(cls: Any, data: Any, where: str, ctx: _Context, base: Any,
           shorthand: str | None = None) -> Any:
    fields = [f for f in dataclasses.fields(cls) if f.init]
    paths: dict[str, str] = {}
    if shorthand is not None and not isinstance(data, Mapping):
        data, paths = {shorthand: data}, {shorthand: where}
    if not isinstance(data, Mapping):
        ctx.fail(where, f"expected a mapping, got {describe(data)}")
    by_key = {_file_key(f): f for f in fields}
    for key in data:
        if not isinstance(key, str) or key not in by_key:
            ctx.fail(_join(where, _shown(key)), f"unknown key (known: {', '.join(sorted(by_key))})")
    if base is None:
        for key, f in by_key.items():
            rule = rule_of(f)
            if key not in data and not _has_default(f) and (rule is None or rule.fallback is None):
                ctx.fail(_join(where, key), "missing required key")
    hints = field_types(cls)
    values: dict[str, Any] = {}
    for key, f in by_key.items():
        rule = rule_of(f) or Rule()
        if key in data:
            current = None if base is None else getattr(base, f.name)
            values[f.name] = _convert(data[key], hints[f.name], rule, paths.get(key, _join(where, key)),
                                      ctx, current)
        elif base is None and rule.fallback is not None:
            values[f.name] = rule.fallback(values)
    obj = dataclasses.replace(base, **values) if base is not None else cls(**values)
    check = getattr(obj, "validate", None)
    if callable(check):
        try:
            check()
        except Invalid as bad:
            ctx.fail(paths.get(bad.key, _join(where, bad.key)), bad.problem)
    return obj


def _convert(value: Any, hint: Any, rule: Rule, where: str, ctx: _Context, current: Any = None) -> Any:
    if hint is Any:  # a value the schema leaves to its reader (e.g. a blackboard value)
        return value
    origin, args = get_origin(hint), get_args(hint)
    if origin is Union or origin is types.UnionType:
        inner = [a for a in args if a is not type(None)]
        if len(inner) != 1:
            raise TypeError(f"{where}: only `X | None` unions are supported, not {hint!r}")
        if value is None:
            return None
        return _convert(value, inner[0], rule, where, ctx, current)
    if hint is bool:
        if not isinstance(value, bool):
            ctx.fail(where, f"expected true or false, got {describe(value)}")
        return value
    if hint is int or hint is float:
        return _number(value, hint is int, rule, where, ctx)
    if hint is str:
        if not isinstance(value, str) or not value.strip():
            ctx.fail(where, f"expected a non-empty string, got {describe(value)}")
        if rule.options is not None and value not in rule.options:
            ctx.fail(where, f"expected one of {', '.join(rule.options)}, got {value!r}")
        return value
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if value is None and current is not None:
            return current
        base = current if dataclasses.is_dataclass(current) else None
        if base is None and rule.base is not None and isinstance(value, Mapping):
            base = rule.base(value)
        return _build(hint, value, where, ctx, base, rule.shorthand)
    if origin is tuple or origin is list:
        return _items(value, origin, args, rule, where, ctx)
    if origin is dict:
        return _entries(value, args[1], rule, where, ctx)
    raise TypeError(f"{where}: unsupported field type {hint!r}")


def _number(value: Any, integer: bool, rule: Rule, where: str, ctx: _Context) -> int | float:
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
        ctx.fail(where, f"expected {kind}, got {describe(value)}")
    out: int | float
    if integer:
        out = int(value)
    else:
        try:
            out = float(value)
        except OverflowError:
            out = math.inf
        if not math.isfinite(out):
            ctx.fail(where, f"must be a finite number, got {value!r}")
    problem = _out_of_bounds(out, rule.low, rule.high, rule.unit)
    if problem:
        ctx.fail(where, problem)
    return out


def _out_of_bounds(value: float, low: float | None, high: float | None, unit: str) -> str:
    """The problem of a number outside ``[low, high]`` ("" within)."""
    suffix = f" {unit}" if unit else ""
    if low is not None and high is not None and not low <= value <= high:
        return f"must be between {_fmt(low)} and {_fmt(high)}{suffix}, got {_fmt(value)}"
    if low is not None and value < low:
        return f"must be >= {_fmt(low)}{suffix}, got {_fmt(value)}"
    if high is not None and value > high:
        return f"must be <= {_fmt(high)}{suffix}, got {_fmt(value)}"
    return ""


def _scalar_rule(rule: Rule) -> Rule:
    return rule.item or Rule(low=rule.low, high=rule.high, unit=rule.unit, options=rule.options)


def _count(n: int, rule: Rule, where: str, ctx: _Context, length: int | None) -> None:
    if length is not None and n != length:
        ctx.fail(where, f"expected {length} {rule.what}, got {n}")
    if n < rule.min_items:
        ctx.fail(where, f"expected {rule.min_items} or more {rule.what}, got {n}")
    if rule.max_items is not None and n > rule.max_items:
        ctx.fail(where, f"expected at most {rule.max_items} {rule.what}, got {n}")


def _items(value: Any, origin: Any, args: tuple, rule: Rule, where: str, ctx: _Context) -> Any:
    fixed = origin is tuple and not (len(args) == 2 and args[1] is Ellipsis)
    length = len(args) if fixed else rule.length
    if value is None and length is None and rule.min_items == 0:
        value = []
    if not isinstance(value, (list, tuple)):
        expected = f"{length} {rule.what}" if length is not None else "a list"
        ctx.fail(where, f"expected {expected}, got {describe(value)}")
    _count(len(value), rule, where, ctx, length)
    item_rule = _scalar_rule(rule)
    hints = args if fixed else (args[0],) * len(value)
    out = [_convert(v, h, item_rule, f"{where}[{i}]", ctx) for i, (v, h) in enumerate(zip(value, hints, strict=True))]
    if rule.unique is not None:
        _unique(out, rule.unique, where, ctx)
    return tuple(out) if origin is tuple else out


def _unique(items: list[Any], attr: str, where: str, ctx: _Context) -> None:
    seen: dict[Any, int] = {}
    for i, item in enumerate(items):
        value = getattr(item, attr)
        if value in seen:
            key = next((_file_key(f) for f in dataclasses.fields(item) if f.name == attr), attr)
            ctx.fail(f"{where}[{i}].{key}", f"duplicate id {value!r} (also {where}[{seen[value]}])")
        seen[value] = i


def _entries(value: Any, hint: Any, rule: Rule, where: str, ctx: _Context) -> dict[str, Any]:
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        ctx.fail(where, f"expected a mapping, got {describe(value)}")
    _count(len(value), rule, where, ctx, None)
    item_rule = _scalar_rule(rule)
    out = {}
    for k, v in value.items():
        if not isinstance(k, str):
            ctx.fail(_join(where, _shown(k)), f"expected a string key, got {describe(k)}")
        out[k] = _convert(v, hint, item_rule, _join(where, _shown(k)), ctx)
    return out


def _fmt(x: float) -> str:
    if isinstance(x, int) and abs(x) >= 10**15:  # beyond a float's range too: its order of magnitude
        return f"~1e{int(abs(x).bit_length() * math.log10(2))}"
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f"{x:g}"


def describe(value: Any) -> str:
    """A short description of a parsed value for error messages (``the string 'two'``)."""
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{value!r} ({type(value).__name__})"


def check_number(value: float, low: float, high: float, *, where: str, unit: str = "",
                 error: type[ValidationError] = ValidationError) -> float:
    """``value`` if it is a finite number within ``[low, high]``; else ``error("<where>: ...")``
    (for command-line options, which name themselves: ``--max-time``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise error(f"{where}: must be a finite number, got {value!r}")
    problem = _out_of_bounds(value, low, high, unit)
    if problem:
        raise error(f"{where}: {problem}")
    return value
