"""A generated scenario as YAML text, laid out as the built-in scenarios are.

Plain mappings and lists in, text out, the same bytes for the same data: keys in the order
given, one line per wall, camera, piece of furniture, slot and waypoint (flow mappings), numbers
with at most four decimals, strings quoted only where YAML would read them as something else.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["number", "flow", "dump"]

_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
_YAML_WORDS = {"yes", "no", "on", "off", "true", "false", "null", "y", "n", "~"}
_BLOCK_MAPPINGS = {"generator", "room", "areas"}
"""Mappings written one key a line (others: on one line)."""


def number(x: float) -> str:
    """A number with at most four decimals, no trailing zeros, no ``-0``."""
    if isinstance(x, bool):
        raise TypeError("a boolean is not a number")
    if isinstance(x, int):
        return str(x)
    text = f"{x:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return number(value)
    if isinstance(value, str):
        plain = _PLAIN.fullmatch(value) and value.lower() not in _YAML_WORDS
        return value if plain else json.dumps(value)
    raise TypeError(f"cannot write {type(value).__name__}")


def flow(value: Any) -> str:
    """``value`` in YAML flow style on one line."""
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(flow(v) for v in value) + "]"
    return _scalar(value)


def _entry(lines: list[str], key: str, value: Any, indent: int) -> None:
    pad = " " * indent
    if isinstance(value, Mapping) and key in _BLOCK_MAPPINGS:
        lines.append(f"{pad}{key}:")
        for k, v in value.items():
            _entry(lines, k, v, indent + 2)
    elif isinstance(value, (list, tuple)) and value and all(isinstance(v, (Mapping, list, tuple)) for v in value):
        lines.append(f"{pad}{key}:")
        for item in value:
            _item(lines, item, indent + 2)
    else:
        lines.append(f"{pad}{key}: {flow(value)}")


def _item(lines: list[str], item: Any, indent: int) -> None:
    """A list item: a mapping with a list inside (a walker) one key a line, others on one line."""
    pad = " " * indent
    if isinstance(item, Mapping) and any(isinstance(v, (list, tuple)) and v and isinstance(v[0], Mapping)
                                         for v in item.values()):
        for k, (key, value) in enumerate(item.items()):
            sub: list[str] = []
            _entry(sub, key, value, indent + 2)
            sub[0] = (f"{pad}- " if k == 0 else f"{pad}  ") + sub[0].lstrip()
            lines += sub
    else:
        lines.append(f"{pad}- {flow(item)}")


def dump(data: Mapping[str, Any], header: Sequence[str] = ()) -> str:
    """The YAML text of ``data``, after ``header`` as comment lines."""
    lines = [f"# {h}".rstrip() for h in header]
    for key, value in data.items():
        _entry(lines, key, value, 0)
    return "\n".join(lines) + "\n"
