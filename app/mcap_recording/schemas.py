"""The schema text of a ROS 2 message type, as rosbag2 writes it into an MCAP file (``ros2msg``).

A schema is the type's ``.msg`` definition followed by the definition of every type it uses,
recursively, each once: the top-level text first, then for each dependency a line of 80 ``=``,
a line ``MSG: pkg/Type`` and that type's ``.msg`` text. The dependencies of a definition are
taken in sorted order and expanded depth first, exactly as rosbag2's
``LocalMessageDefinitionSource`` does, and every ``.msg`` text is the file's as it is (comments
included), so a file written here carries the same schema text as ``ros2 bag record -s mcap``.

The ``.msg`` files are the installed ones: ``<prefix>/share/<pkg>/msg/<Type>.msg`` of the
interpreter's prefix (the ``ros-jazzy-*`` wheels, and the packages the project generates into the
venv, docs/ros2.md) and of every entry of ``AMENT_PREFIX_PATH``; then the project's own interface
files (``robot/ros2/interfaces/<pkg>/msg/``). Each text is read once per process.
"""

from __future__ import annotations

import os
import re
import sys
from functools import cache
from pathlib import Path

from anticipate.errors import UserError

__all__ = ["SEPARATOR", "MessageDefinitionError", "message_file", "message_text", "dependencies",
           "schema_text", "split_schema"]

SEPARATOR = "=" * 80
"""The line between two definitions of a schema."""

_PROJECT_INTERFACES = Path(__file__).resolve().parent.parent.parent / "robot" / "ros2" / "interfaces"
# rosbag2's pattern of a field's type at the start of a line ("pkg/Type" in "pkg/Type[] name")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string"})
_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


class MessageDefinitionError(UserError):
    """A message type whose ``.msg`` file is not installed (or a malformed type name)."""


def _split_name(type_name: str) -> tuple[str, str]:
    match = _NAME.match(type_name)
    if match is None:
        raise MessageDefinitionError(f"{type_name!r} is not a message type name (pkg/msg/Type)")
    return match.group(1), match.group(2)


def _search_roots() -> list[Path]:
    prefixes = [Path(sys.prefix)] + [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [prefix / "share" for prefix in prefixes] + [_PROJECT_INTERFACES]


@cache
def message_file(type_name: str) -> Path:
    """The installed ``.msg`` file of ``type_name`` (``pkg/msg/Type`` or ``pkg/Type``).

    Raises:
        MessageDefinitionError: No such file under any search root (see the module).
    """
    package, name = _split_name(type_name)
    roots = _search_roots()
    for root in roots:
        path = root / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    raise MessageDefinitionError(f"no definition of {package}/msg/{name}: {package}/msg/{name}.msg is "
                                 f"in none of {', '.join(str(r) for r in roots)}")


@cache
def message_text(type_name: str) -> str:
    """The ``.msg`` text of ``type_name``, as the file has it."""
    return message_file(type_name).read_text()


def dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types of a ``.msg`` text as ``pkg/Type``, sorted (a type without a
    package is ``package``'s)."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        found.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(found)


@cache
def schema_text(type_name: str) -> str:
    """The ``ros2msg`` schema of ``type_name`` (see the module), e.g. ``nav_msgs/msg/Odometry``.

    Raises:
        MessageDefinitionError: A definition it needs is not installed.
    """
    seen: set[str] = set()

    def expand(name: str, depth: int) -> str:
        if depth > 50:
            raise MessageDefinitionError(f"the definition of {type_name} nests deeper than 50 types")
        text = message_text(name)
        for dep in dependencies(text, _split_name(name)[0]):
            if dep not in seen:
                seen.add(dep)
                text += f"\n{SEPARATOR}\nMSG: {dep}\n" + expand(dep, depth + 1)
        return text

    return expand(type_name, 0)


def split_schema(text: str) -> tuple[str, dict[str, str]]:
    """A schema's top-level definition and its dependencies' (``{"pkg/Type": text}``), the
    inverse of :func:`schema_text`."""
    parts = text.split(f"\n{SEPARATOR}\n")
    deps = {}
    for part in parts[1:]:
        header, _, body = part.partition("\n")
        deps[header.removeprefix("MSG: ").strip()] = body
    return parts[0], deps
