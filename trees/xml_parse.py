"""Reading a tree file's XML within bounds, with the line of every element.

ElementTree keeps no line numbers, so the file is parsed with :mod:`xml.parsers.expat` (the parser
under ElementTree) into :class:`XmlElement` s that do. The input is bounded before anything is
built from it: its size (:data:`~anticipate.yaml_reader.MAX_FILE_BYTES`, the bound of every input
file) and its nesting depth (:data:`MAX_DEPTH`). A document type declaration is refused, so no
entity is ever declared or expanded (external ones included). Every problem is a
:class:`TreeFileError`: ONE line ``"<file>:<line>: <problem>"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

from anticipate.errors import ValidationError
from anticipate.yaml_reader import MAX_FILE_BYTES, read_input_text

__all__ = ["TreeFileError", "XmlElement", "MAX_DEPTH", "parse_xml", "read_text"]

MAX_DEPTH = 64
"""Deepest element nesting of a tree file (the mission tree, exported flat, nests fewer than 20)."""


class TreeFileError(ValidationError):
    """A tree file that cannot be loaded: ONE line ``"<file>:<line>: <problem>"``."""


@dataclass
class XmlElement:
    """One element of a tree file.

    Attributes:
        tag: Element name.
        attrib: Attributes in file order.
        line: Line of its start tag (1-based).
        children: Child elements.
        text: Its text, stripped (a port's description in a TreeNodesModel).
        source: How messages name the file it is in.
    """

    tag: str
    attrib: dict[str, str]
    line: int
    children: list[XmlElement] = field(default_factory=list)
    text: str = ""
    source: str = "<tree>"


class _Refused(Exception):
    def __init__(self, line: int, problem: str) -> None:
        super().__init__(problem)
        self.line = line
        self.problem = problem


def read_text(path: str | Path, source: str | None = None) -> str:
    """The UTF-8 text of the tree file ``path`` within the input bounds
    (:func:`anticipate.yaml_reader.read_input_text`).

    Raises:
        TreeFileError: ``"<source>: cannot read: ..."`` or ``"<source>: too large: ..."``.
    """
    return read_input_text(path, error=TreeFileError, source=source)


def parse_xml(text: str, source: str) -> XmlElement:
    """The root element of the XML document ``text``.

    Raises:
        TreeFileError: ``"<source>:<line>: not well-formed XML: ..."``, a document type
            declaration, nesting deeper than :data:`MAX_DEPTH`, or text too large.
    """
    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        raise TreeFileError(f"{source}: too large: more than {MAX_FILE_BYTES} bytes")
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.ordered_attributes = True
    stack: list[XmlElement] = []
    roots: list[XmlElement] = []

    def start(tag: str, attributes: list[str]) -> None:
        if len(stack) >= MAX_DEPTH:
            raise _Refused(parser.CurrentLineNumber, f"nested more than {MAX_DEPTH} levels deep")
        element = XmlElement(tag, dict(zip(attributes[::2], attributes[1::2], strict=True)),
                             parser.CurrentLineNumber, source=source)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(tag: str) -> None:
        element = stack.pop()
        element.text = element.text.strip()

    def characters(data: str) -> None:
        if stack:
            stack[-1].text += data

    def doctype(*args: object) -> None:
        raise _Refused(parser.CurrentLineNumber, "a document type declaration (<!DOCTYPE ...>) is not allowed")

    def entity(*args: object) -> None:
        raise _Refused(parser.CurrentLineNumber, "entity declarations are not allowed")

    def external(*args: object) -> int:
        raise _Refused(parser.CurrentLineNumber, "external entities are not allowed")

    handlers = {"StartElementHandler": start, "EndElementHandler": end, "CharacterDataHandler": characters,
                "StartDoctypeDeclHandler": doctype, "EntityDeclHandler": entity, "ExternalEntityRefHandler": external}
    for handler, function in handlers.items():
        setattr(parser, handler, function)
    try:
        parser.Parse(text, True)
    except _Refused as exc:
        raise TreeFileError(f"{source}:{exc.line}: {exc.problem}") from None
    except expat.ExpatError as exc:
        problem = expat.errors.messages[exc.code] if exc.code in expat.errors.messages else str(exc)
        raise TreeFileError(f"{source}:{exc.lineno}: not well-formed XML: {problem}") from None
    return roots[0]
