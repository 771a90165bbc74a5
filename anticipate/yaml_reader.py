"""Reading an input file's YAML within bounds: one reader for the config, scenario and ROS 2 files.

:func:`load_yaml_mapping` bounds what a file could exhaust before anything is built from it: its
size (:data:`MAX_FILE_BYTES`) and its nesting depth (:data:`MAX_DEPTH`). The depth is checked
while PyYAML composes the document: its composer recurses once per level, so a file nested
thousands of levels deep would exhaust the interpreter's recursion limit; here it stops at the
first level too many. Every problem raises the caller's
:class:`~anticipate.errors.ValidationError` subclass with ONE line naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from anticipate.errors import UserError, ValidationError
from anticipate.validation import describe

__all__ = ["MAX_FILE_BYTES", "MAX_DEPTH", "load_yaml_mapping"]

MAX_FILE_BYTES = 1_048_576
"""Largest input file read, bytes (1 MiB; the largest built-in scenario is a few kB)."""

MAX_DEPTH = 16
"""Deepest nesting of mappings and lists in an input file (a scenario needs 6 levels)."""


class _TooDeep(yaml.YAMLError):
    def __init__(self, mark: Any) -> None:
        super().__init__(mark)
        self.mark = mark


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader that stops composing at :data:`MAX_DEPTH` levels (its composer
    recurses once per level and would exhaust the interpreter's stack on a deep file) and turns
    a constructor's error on a value (``!!float ''``, ``!!bool maybe``, an integer of more digits
    than Python converts) into a YAML error at that value."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
            if self._depth >= MAX_DEPTH:
                raise _TooDeep(self.peek_event().start_mark)
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_object(self, node: Any, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep)
        except yaml.YAMLError:
            raise
        except Exception as exc:  # PyYAML's constructors raise IndexError, KeyError... on what passes its patterns
            text = str(node.value)
            what = repr(text if len(text) <= 40 else text[:37] + "...") if isinstance(node, yaml.ScalarNode) \
                else f"this {node.id}"
            tag = str(node.tag).rsplit(":", 1)[-1]
            raise yaml.constructor.ConstructorError(
                None, None, f"{what} is no valid {tag} ({type(exc).__name__})", node.start_mark) from None


def _where(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "top level"


def read_input_text(path: str | Path, *, error: type[UserError], source: str | None = None) -> str:
    """The UTF-8 text of an input file (YAML, a tree file...), at most :data:`MAX_FILE_BYTES` long.

    Raises:
        UserError: ``error("<source>: cannot read: ...")`` or ``error("<source>: too large: ...")``.
    """
    name = str(path) if source is None else source
    try:
        # a FIFO or a device (an include of /dev/stdin) would block the read or never end
        if Path(path).exists() and not Path(path).is_dir() and not Path(path).is_file():
            raise error(f"{name}: cannot read: not a regular file")
        with Path(path).open("rb") as stream:
            raw = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{name}: cannot read: no such file") from None
    except IsADirectoryError:
        raise error(f"{name}: cannot read: is a directory") from None
    except OSError as exc:
        raise error(f"{name}: cannot read: {(exc.strerror or str(exc)).lower()}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise error(f"{name}: too large: more than {MAX_FILE_BYTES} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{name}: cannot read: not UTF-8 text (byte {exc.start})") from None


def load_yaml_mapping(path: str | Path, *, error: type[ValidationError], source: str | None = None,
                      allow_empty: bool = True) -> dict[str, Any]:
    """The mapping at the top of the YAML file ``path``, read within the resource bounds.

    Args:
        path: The file.
        error: The :class:`~anticipate.errors.ValidationError` subclass to raise.
        source: How messages name the file (default: ``str(path)``).
        allow_empty: An empty file is ``{}`` (else an error).

    Raises:
        ValidationError: ``"<source>: cannot read: ..."``, ``"<source>: too large: ..."``,
            ``"<source>: line L, column C: not valid YAML: ..."``,
            ``"<source>: line L, column C: nested more than 16 levels deep"`` or
            ``"<source>: top level: expected a mapping, ..."``.
    """
    name = str(path) if source is None else source
    text = read_input_text(path, error=error, source=name)
    try:
        loader = _BoundedLoader(text)  # checks the text's characters first
    except yaml.reader.ReaderError as exc:
        line, column = text.count("\n", 0, exc.position) + 1, exc.position - text.rfind("\n", 0, exc.position)
        raise error(f"{name}: line {line}, column {column}: not valid YAML: character "
                    f"#x{exc.character:04x}: {exc.reason}") from None
    try:
        data = loader.get_single_data()
    except _TooDeep as exc:
        raise error(f"{name}: {_where(exc.mark)}: nested more than {MAX_DEPTH} levels deep") from None
    except yaml.YAMLError as exc:
        problem = " ".join(str(getattr(exc, "problem", None) or "invalid syntax").split())
        raise error(f"{name}: {_where(getattr(exc, 'problem_mark', None))}: not valid YAML: {problem}") from None
    finally:
        loader.dispose()
    if data is None:
        if not allow_empty:
            raise error(f"{name}: top level: the file is empty")
        return {}
    if not isinstance(data, dict):
        raise error(f"{name}: top level: expected a mapping, got {describe(data)}")
    return data
