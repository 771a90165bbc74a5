"""A tree file's structure, checked before anything is built from it.

:class:`TreeDocument` reads the top level of a parsed file (``<root>``, its ``<BehaviorTree>`` s,
a ``<TreeNodesModel>``'s SubTree ports, ``main_tree_to_execute``) and checks every node of every
BehaviorTree against the palette: known IDs, ports, literal values, children counts, SubTrees
that exist and do not include themselves. What needs the tree built (SubTree mappings, node
references, the blackboard keys read) is checked by :mod:`anticipate.trees.xml_reader`, which
documents the format.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable
from typing import NoReturn

from anticipate.trees.control_models import UNSUPPORTED
from anticipate.trees.node_model import NodeModel
from anticipate.trees.palette import Palette
from anticipate.trees.port_types import PortError, parse_value, reference
from anticipate.trees.xml_parse import MAX_DEPTH, TreeFileError, XmlElement

__all__ = ["TreeDocument", "IGNORED_ATTRIBUTES", "is_true"]

_KINDS = ("Action", "Condition", "Control", "Decorator")
_SCRIPTING = ("_skipIf", "_failureIf", "_successIf", "_while", "_onSuccess", "_onFailure", "_onHalted", "_post")
IGNORED_ATTRIBUTES = ("_description",)
"""Attributes a node or SubTree may carry that mean nothing here (an editor's notes)."""
_PORT_NAME = re.compile(r"[A-Za-z]\w*")
_TRUE = ("true", "1", "True", "TRUE")
_BOOLS = (*_TRUE, "false", "0", "False", "FALSE")


def is_true(text: str) -> bool:
    """A BT.CPP bool attribute (``_autoremap``) is true."""
    return text in _TRUE


def _suggest(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class TreeDocument:
    """A parsed tree file, every BehaviorTree checked without building anything.

    Args:
        root: The file's top element.
        source: How messages name the file.
        palette: The node IDs it may use.

    Attributes:
        trees: The BehaviorTrees by ID.
        main: The ID of the one to run.
        subtree_ports: By SubTree ID, the ports its TreeNodesModel declares: ``(name, default or
            None, line)``.

    Raises:
        TreeFileError: The first problem, ``"<source>:<line>: <problem>"``.
    """

    def __init__(self, root: XmlElement, source: str, palette: Palette) -> None:
        self.source = source
        self.palette = palette
        self.trees: dict[str, XmlElement] = {}
        self.main = ""
        self.subtree_ports: dict[str, list[tuple[str, str | None, int]]] = {}
        self._includes: dict[str, list[tuple[str, int]]] = {}
        self._models_seen = False
        self._check_root(root)
        for tree_id, tree in self.trees.items():
            self._includes[tree_id] = []
            self._check_node(tree.children[0], tree_id)
        self._check_cycles()

    def fail(self, line: int, problem: str) -> NoReturn:
        """Raises the :class:`TreeFileError` of ``problem`` at ``line``."""
        raise TreeFileError(f"{self.source}:{line}: {problem}")

    # ---- the file's top level ------------------------------------------------------------------
    def _check_root(self, root: XmlElement) -> None:
        if root.tag != "root":
            self.fail(root.line, f"the top element is <{root.tag}>, not <root>")
        fmt = root.attrib.get("BTCPP_format")
        if fmt != "4":
            self.fail(root.line, 'the tree file format must be BTCPP_format="4"'
                      + (f", not {fmt!r}" if fmt is not None else ""))
        for attr in root.attrib:
            if attr not in ("BTCPP_format", "main_tree_to_execute"):
                self.fail(root.line, f"<root> has no attribute {attr!r}")
        trees = [c for c in root.children if c.tag == "BehaviorTree"]
        for child in root.children:
            if child.tag == "BehaviorTree":
                self._add_tree(child, len(trees))
            elif child.tag == "TreeNodesModel":
                self._read_models(child)
            elif child.tag == "include":
                self.fail(child.line, "<include> is not supported: put every BehaviorTree in one file")
            else:
                self.fail(child.line, f"<{child.tag}> is not allowed in <root> (BehaviorTree, TreeNodesModel)")
        if not self.trees:
            self.fail(root.line, "the file has no <BehaviorTree>")
        main = root.attrib.get("main_tree_to_execute")
        if main is None:
            if len(self.trees) > 1:
                self.fail(root.line, "main_tree_to_execute is required: the file has several BehaviorTrees")
            main = next(iter(self.trees))
        elif main not in self.trees:
            self.fail(root.line, f"main_tree_to_execute={main!r}: no BehaviorTree has that ID"
                      + _suggest(main, self.trees))
        self.main = main

    def _add_tree(self, tree: XmlElement, count: int) -> None:
        tree_id = tree.attrib.get("ID", "")
        if not tree_id and count > 1:
            self.fail(tree.line, "<BehaviorTree> needs an ID when the file has several")
        tree_id = tree_id or "MainTree"
        if tree_id in self.trees:
            self.fail(tree.line, f"a second BehaviorTree with ID {tree_id!r}")
        if tree_id in self.palette:
            self.fail(tree.line, f"BehaviorTree ID {tree_id!r} is the ID of a registered node")
        if len(tree.children) != 1:
            self.fail(tree.line, f"BehaviorTree {tree_id!r} must have exactly 1 child, it has {len(tree.children)}")
        self.trees[tree_id] = tree

    def _read_models(self, models: XmlElement) -> None:
        if self._models_seen:
            self.fail(models.line, "a second <TreeNodesModel>")
        self._models_seen = True
        for model in models.children:
            if "ID" not in model.attrib:
                self.fail(model.line, f"<{model.tag}> in <TreeNodesModel> needs an ID")
            if model.tag != "SubTree":
                continue  # the palette, not the file, defines leaves and controls
            ports = []
            for port in model.children:
                if port.tag not in ("input_port", "output_port", "inout_port") or "name" not in port.attrib:
                    self.fail(port.line, f"<{port.tag}> is not a port of SubTree {model.attrib['ID']!r}")
                ports.append((port.attrib["name"], port.attrib.get("default"), port.line))
            self.subtree_ports[model.attrib["ID"]] = ports

    # ---- nodes ---------------------------------------------------------------------------------
    def node_id(self, element: XmlElement) -> tuple[str | None, str]:
        """``(explicit kind or "SubTree" or None, ID)`` of a node element."""
        if element.tag in (*_KINDS, "SubTree"):
            node_id = element.attrib.get("ID")
            if not node_id:
                self.fail(element.line, f"<{element.tag}> needs an ID")
            return element.tag, node_id
        if "ID" in element.attrib:
            self.fail(element.line, f"<{element.tag}> takes no ID (write <Action ID=\"{element.tag}\"> or "
                                    f"<{element.tag}>)")
        return None, element.tag

    def model(self, element: XmlElement) -> NodeModel:
        """The palette's model of a node element (after the checks of :meth:`_check_node`)."""
        model = self.palette.get(self.node_id(element)[1])
        assert model is not None  # checked
        return model

    def _check_node(self, element: XmlElement, tree_id: str) -> None:
        kind, node_id = self.node_id(element)
        if kind == "SubTree":
            self._check_subtree(element, node_id, tree_id)
            return
        model = self.palette.get(node_id)
        if model is None:
            if node_id in UNSUPPORTED:
                self.fail(element.line, f"BT.CPP node {node_id} {UNSUPPORTED[node_id]}")
            self.fail(element.line, f"unknown node ID {node_id!r}" + _suggest(node_id, self.palette.ids))
        if kind is not None and kind != model.kind and {kind, model.kind} != {"Action", "Condition"}:
            self.fail(element.line, f"{node_id} is a {model.kind} node, written here as <{kind}>")
        least, most = model.children
        count = len(element.children)
        if most == 0 and count:
            self.fail(element.line, f"{node_id} is a leaf: it has no children, the file gives it {count}")
        if most == 1 and count != 1:
            self.fail(element.line, f"decorator {node_id} must have exactly 1 child, it has {count}")
        if count < least:
            self.fail(element.line, f"{node_id} must have at least {least} child")
        self._check_ports(element, model, kind is not None)
        for child in element.children:
            self._check_node(child, tree_id)

    def _check_ports(self, element: XmlElement, model: NodeModel, explicit: bool) -> None:
        if element.attrib.get("name", None) == "":
            self.fail(element.line, f"{model.id}: name is empty")
        for attr, text in element.attrib.items():
            if attr == "name" or (explicit and attr == "ID") or attr in IGNORED_ATTRIBUTES:
                continue
            if attr in _SCRIPTING:
                self.fail(element.line, f"{attr} (BT.CPP scripting) is not supported")
            port = model.port(attr)
            if port is None:
                ports = ", ".join(p.name for p in model.ports) or "none"
                self.fail(element.line, f"{model.id} has no port {attr!r}"
                          + (_suggest(attr, [p.name for p in model.ports]) or f" (its ports: {ports})"))
            try:
                if reference(text) is None:
                    parse_value(port, text)
            except PortError as exc:
                self.fail(element.line, f"{model.id}: {exc}")
        for port in model.ports:
            if port.required and port.name not in element.attrib:
                self.fail(element.line, f"{model.id} is missing its required port {port.name!r}")

    def _check_subtree(self, element: XmlElement, subtree_id: str, tree_id: str) -> None:
        if subtree_id not in self.trees:
            self.fail(element.line, f"SubTree {subtree_id!r}: no BehaviorTree has that ID"
                      + _suggest(subtree_id, self.trees))
        if element.children:
            self.fail(element.line, f"SubTree {subtree_id!r} must have no children")
        for attr, text in element.attrib.items():
            if attr in ("ID", "name", *IGNORED_ATTRIBUTES):
                continue
            if attr == "_autoremap":
                if text not in _BOOLS:
                    self.fail(element.line, f"SubTree {subtree_id!r}: _autoremap={text!r} is not a bool")
                continue
            if attr in _SCRIPTING:
                self.fail(element.line, f"{attr} (BT.CPP scripting) is not supported")
            if not _PORT_NAME.fullmatch(attr):
                self.fail(element.line, f"SubTree {subtree_id!r}: {attr!r} is not a port name")
            try:
                if text != "{=}":
                    reference(text)
            except PortError as exc:
                self.fail(element.line, f"SubTree {subtree_id!r}: port {attr}: {exc}")
        self._includes[tree_id].append((subtree_id, element.line))

    def _check_cycles(self) -> None:
        done: set[str] = set()

        def visit(tree_id: str, path: list[str]) -> None:
            for target, line in self._includes[tree_id]:
                if target in path:
                    cycle = " -> ".join([*path[path.index(target):], target])
                    self.fail(line, f"SubTree {target!r} includes itself ({cycle})")
                if len(path) >= MAX_DEPTH:
                    self.fail(line, f"SubTrees nested more than {MAX_DEPTH} deep")
                if target not in done:
                    visit(target, [*path, target])
            done.add(tree_id)

        for tree_id in self.trees:
            if tree_id not in done:
                visit(tree_id, [tree_id])
