"""Writing tree files: a py_trees tree back to BT.CPP v4 XML, and the palette as a TreeNodesModel.

:func:`tree_to_xml` writes one ``<BehaviorTree>`` holding the whole tree (no SubTrees): each
node under the ID of its model in the palette (:meth:`~anticipate.trees.palette.Palette.model_of`),
its name, and every port whose value differs from the default (required ports always). A leaf's
values are the ones it was constructed with (:func:`anticipate.behaviors.ports.port_values`); a
port that a tree file took from the config is written as that reference again
(``{@config.section.field}``, :mod:`anticipate.trees.config_refs`), so the file holds no value of
one config. :func:`~anticipate.trees.xml_reader.read_tree` builds the same tree again and writing
that gives the same text. A node no tree file can hold is a :class:`TreeWriteError`.

:func:`palette_to_xml` writes the palette's own IDs (not BT.CPP's built-ins, which an editor
knows) as a ``<TreeNodesModel>`` for an editor such as Groot2.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from enum import Enum

import py_trees

from anticipate.errors import UserError
from anticipate.trees.config_refs import config_ports, config_reference
from anticipate.trees.palette import PALETTE, Palette
from anticipate.trees.port_types import PortError, PortModel, format_value, is_node_port, type_name

__all__ = ["TreeWriteError", "tree_to_xml", "palette_to_xml"]

_DECLARATION = '<?xml version="1.0" encoding="UTF-8"?>\n'


class TreeWriteError(UserError):
    """A tree that no tree file can hold (a node without an ID, a reference that would not resolve)."""


def _document(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return _DECLARATION + ET.tostring(root, encoding="unicode") + "\n"


class _Writer:
    def __init__(self, palette: Palette) -> None:
        self.palette = palette
        self.written: list[py_trees.behaviour.Behaviour] = []

    def element(self, node: py_trees.behaviour.Behaviour) -> ET.Element:
        model = self.palette.model_of(node)
        if model is None:
            raise TreeWriteError(f"cannot write {node.name!r}: {type(node).__module__}.{type(node).__qualname__} "
                                 "has no node ID in the palette")
        # Children first: the reader builds them before their parent, which matters for references.
        children = [self.element(child) for child in node.children]
        try:
            values = model.values(node)
        except PortError as exc:
            raise TreeWriteError(f"cannot write {node.name!r}: {exc}") from None
        attrib = {"name": node.name}
        from_config = config_ports(node)
        for port in model.ports:
            value = values[port.name]
            if port.name in from_config:
                attrib[port.name] = config_reference(from_config[port.name])
                continue
            if is_node_port(port):
                self._check_reference(node, port, value)
            if not port.required and self._same(port, value, port.default):
                continue
            if value is None:
                raise TreeWriteError(f"cannot write {node.name!r}: port {port.name} is None, its default is not")
            attrib[port.name] = format_value(port, value)
        self.written.append(node)
        element = ET.Element(model.id, attrib)
        element.extend(children)
        return element

    @staticmethod
    def _same(port: PortModel, value: object, default: object) -> bool:
        if value is None or default is None:
            return value is default
        return format_value(port, value) == format_value(port, default)

    def _check_reference(self, node: py_trees.behaviour.Behaviour, port: PortModel, target: object) -> None:
        name = getattr(target, "name", None)
        nearest = next((n for n in reversed(self.written) if n.name == name and isinstance(n, port.type)), None)
        if nearest is not target:
            raise TreeWriteError(f"cannot write {node.name!r}: port {port.name} refers to {name!r}, which is not "
                                 f"the nearest {port.type.__name__} of that name before it")


def tree_to_xml(root: py_trees.behaviour.Behaviour, tree_id: str = "MainTree", palette: Palette = PALETTE) -> str:
    """The tree file text of the tree ``root``: one BehaviorTree ``tree_id``, the main tree.

    Raises:
        TreeWriteError: A node has no ID in the palette, a port value cannot be written, or a
            reference to another node would resolve to a different node when read.
    """
    document = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": tree_id})
    tree = ET.SubElement(document, "BehaviorTree", {"ID": tree_id})
    tree.append(_Writer(palette).element(root))
    return _document(document)


def _port_element(port: PortModel) -> ET.Element:
    attrib = {"name": port.name, "type": type_name(port)}
    if not port.required and port.default is not None:
        attrib["default"] = format_value(port, port.default)
    if port.unit:
        attrib["unit"] = port.unit  # not read by BT.CPP; an editor shows the description
    element = ET.Element(f"{port.direction}_port", attrib)
    element.text = port.description
    if isinstance(port.type, type) and issubclass(port.type, Enum):
        element.text += " One of: " + ", ".join(str(m.value) for m in port.type) + "."
    return element


def palette_to_xml(palette: Palette = PALETTE) -> str:
    """The palette's own node IDs as a BT.CPP v4 ``<TreeNodesModel>`` (Groot2 reads it)."""
    document = ET.Element("root", {"BTCPP_format": "4"})
    models = ET.SubElement(document, "TreeNodesModel")
    for model in palette:
        if model.builtin:
            continue
        element = ET.SubElement(models, model.kind, {"ID": model.id})
        element.extend(_port_element(port) for port in model.ports)
    return _document(document)
