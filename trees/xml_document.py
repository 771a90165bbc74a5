"""A tree file's structure, checked before anything is built from it.

:class:`TreeDocument` reads the top level of a parsed file (``<root>``, its ``<BehaviorTree>`` s,
a ``<TreeNodesModel>``'s SubTree ports, ``main_tree_to_execute``, the files it ``<include>`` s)
and checks every node of every BehaviorTree against the palette: known IDs, ports, literal
values, children counts, SubTrees that exist and do not include themselves. What needs the tree
built (SubTree mappings, node references, config references, the blackboard keys read) is
checked by :mod:`anticipate.trees.xml_reader`, which documents the format.

``<include path="other.xml"/>`` adds the BehaviorTrees (and the TreeNodesModel) of another file,
as in BT.CPP v4: a relative path starts at the directory of the file that includes it, and the
``main_tree_to_execute`` of an included file is ignored. A file included twice (two files include
a third) is read once; a file that includes itself, directly or through others, is an error, as is
a BehaviorTree ID that two files define. ``ros_pkg`` (a ROS package's directory) is not supported.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NoReturn

from anticipate.trees.control_models import UNSUPPORTED
from anticipate.trees.node_model import NodeModel
from anticipate.trees.palette import Palette
from anticipate.trees.port_types import PortError, did_you_mean, parse_value, reference
from anticipate.trees.xml_parse import MAX_DEPTH, TreeFileError, XmlElement, parse_xml, read_text

__all__ = ["TreeDocument", "IGNORED_ATTRIBUTES", "MAX_FILES", "is_true"]

_KINDS = ("Action", "Condition", "Control", "Decorator")
_SCRIPTING = ("_skipIf", "_failureIf", "_successIf", "_while", "_onSuccess", "_onFailure", "_onHalted", "_post")
IGNORED_ATTRIBUTES = ("_description",)
"""Attributes a node or SubTree may carry that mean nothing here (an editor's notes)."""
MAX_FILES = 100
"""Most files one tree file may include, directly or through others."""
_PORT_NAME = re.compile(r"[A-Za-z]\w*")
_TRUE = ("true", "1", "True", "TRUE")
_BOOLS = (*_TRUE, "false", "0", "False", "FALSE")


def is_true(text: str) -> bool:
    """A BT.CPP bool attribute (``_autoremap``) is true."""
    return text in _TRUE


class TreeDocument:
    """A parsed tree file and the files it includes, every BehaviorTree checked without building
    anything.

    Args:
        root: The file's top element.
        palette: The node IDs it may use.
        path: The file it was read from (relative includes start at its directory; default: the
            current directory).
        main: The BehaviorTree to run instead of the file's ``main_tree_to_execute``.

    Attributes:
        trees: The BehaviorTrees by ID (those of included files too).
        main: The ID of the one to run.
        subtree_ports: By SubTree ID, the ports its TreeNodesModel declares: ``(name, default or
            None, the port's element)``.
        files: Every file included, directly or through others (resolved paths).

    Raises:
        TreeFileError: The first problem, ``"<file>:<line>: <problem>"``.
    """

    def __init__(self, root: XmlElement, palette: Palette, *, path: str | Path | None = None,
                 main: str | None = None) -> None:
        self.palette = palette
        self.trees: dict[str, XmlElement] = {}
        self.main = ""
        self.subtree_ports: dict[str, list[tuple[str, str | None, XmlElement]]] = {}
        self.files: list[Path] = []
        self._uses: dict[str, list[tuple[str, XmlElement]]] = {}
        here = Path(path).resolve() if path is not None else None
        self._read_file(root, here.parent if here is not None else Path.cwd(), [here] if here else [])
        if not self.trees:
            self.fail(root, "the file has no <BehaviorTree>")
        self.main = self._main(root, main)
        for tree_id, tree in self.trees.items():
            self._uses[tree_id] = []
            self._check_node(tree.children[0], tree_id)
        self._check_cycles()

    @staticmethod
    def fail(element: XmlElement, problem: str) -> NoReturn:
        """Raises the :class:`TreeFileError` of ``problem`` at ``element`` (its file and line)."""
        raise TreeFileError(f"{element.source}:{element.line}: {problem}")

    # ---- the files' top level ------------------------------------------------------------------
    def _read_file(self, root: XmlElement, directory: Path, chain: list[Path]) -> None:
        if root.tag != "root":
            self.fail(root, f"the top element is <{root.tag}>, not <root>")
        fmt = root.attrib.get("BTCPP_format")
        if fmt != "4":
            self.fail(root, 'the tree file format must be BTCPP_format="4"'
                      + (f", not {fmt!r}" if fmt is not None else ""))
        for attr in root.attrib:
            if attr not in ("BTCPP_format", "main_tree_to_execute"):
                self.fail(root, f"<root> has no attribute {attr!r}")
        trees = [c for c in root.children if c.tag == "BehaviorTree"]
        models = [c for c in root.children if c.tag == "TreeNodesModel"]
        if len(models) > 1:
            self.fail(models[1], "a second <TreeNodesModel>")
        for child in root.children:
            if child.tag == "BehaviorTree":
                self._add_tree(child, len(trees))
            elif child.tag == "TreeNodesModel":
                self._read_models(child)
            elif child.tag == "include":
                self._include(child, directory, chain)
            else:
                self.fail(child, f"<{child.tag}> is not allowed in <root> (BehaviorTree, TreeNodesModel, include)")

    def _include(self, element: XmlElement, directory: Path, chain: list[Path]) -> None:
        if "ros_pkg" in element.attrib:
            self.fail(element, "<include ros_pkg=...> is not supported: give a path relative to this file")
        for attr in element.attrib:
            if attr != "path":
                self.fail(element, f"<include> has no attribute {attr!r}")
        text = element.attrib.get("path", "")
        if not text:
            self.fail(element, "<include> needs a path")
        path = Path(text) if Path(text).is_absolute() else directory / text
        resolved = path.resolve()
        if resolved in chain:
            names = " -> ".join(p.name for p in [*chain[chain.index(resolved):], resolved])
            self.fail(element, f"<include path={text!r}> includes itself ({names})")
        if resolved in self.files:
            return  # two files include it: read once
        if len(self.files) >= MAX_FILES:
            self.fail(element, f"more than {MAX_FILES} files included")
        self.files.append(resolved)
        try:
            included = parse_xml(read_text(path, str(path)), str(path))
        except TreeFileError as exc:
            if str(exc).startswith(f"{path}:") and not str(exc).startswith(f"{path}: "):
                raise  # a problem at a line of the included file
            self.fail(element, f"<include path={text!r}>: {exc}")
        self._read_file(included, resolved.parent, [*chain, resolved])

    def _main(self, root: XmlElement, main: str | None) -> str:
        given = main is not None
        if main is None:
            main = root.attrib.get("main_tree_to_execute")
        if main is None:
            if len(self.trees) > 1:
                self.fail(root, "main_tree_to_execute is required: the file has several BehaviorTrees")
            return next(iter(self.trees))
        if main not in self.trees:
            where = "the tree to run" if given else "main_tree_to_execute"
            self.fail(root, f"{where}={main!r}: no BehaviorTree has that ID" + did_you_mean(main, self.trees))
        return main

    def _add_tree(self, tree: XmlElement, count: int) -> None:
        tree_id = tree.attrib.get("ID", "")
        if not tree_id and count > 1:
            self.fail(tree, "<BehaviorTree> needs an ID when the file has several")
        tree_id = tree_id or "MainTree"
        if tree_id in self.trees:
            first = self.trees[tree_id]
            self.fail(tree, f"a second BehaviorTree with ID {tree_id!r} (the first: {first.source}:{first.line})")
        if tree_id in self.palette:
            self.fail(tree, f"BehaviorTree ID {tree_id!r} is the ID of a registered node")
        if len(tree.children) != 1:
            self.fail(tree, f"BehaviorTree {tree_id!r} must have exactly 1 child, it has {len(tree.children)}")
        self.trees[tree_id] = tree

    def _read_models(self, models: XmlElement) -> None:
        for model in models.children:
            if "ID" not in model.attrib:
                self.fail(model, f"<{model.tag}> in <TreeNodesModel> needs an ID")
            if model.tag != "SubTree":
                continue  # the palette, not the file, defines leaves and controls
            ports = []
            for port in model.children:
                if port.tag not in ("input_port", "output_port", "inout_port") or "name" not in port.attrib:
                    self.fail(port, f"<{port.tag}> is not a port of SubTree {model.attrib['ID']!r}")
                ports.append((port.attrib["name"], port.attrib.get("default"), port))
            self.subtree_ports[model.attrib["ID"]] = ports

    # ---- nodes ---------------------------------------------------------------------------------
    def node_id(self, element: XmlElement) -> tuple[str | None, str]:
        """``(explicit kind or "SubTree" or None, ID)`` of a node element."""
        if element.tag in (*_KINDS, "SubTree"):
            node_id = element.attrib.get("ID")
            if not node_id:
                self.fail(element, f"<{element.tag}> needs an ID")
            return element.tag, node_id
        if "ID" in element.attrib:
            self.fail(element, f"<{element.tag}> takes no ID (write <Action ID=\"{element.tag}\"> or "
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
                self.fail(element, f"BT.CPP node {node_id} {UNSUPPORTED[node_id]}")
            self.fail(element, f"unknown node ID {node_id!r}" + did_you_mean(node_id, self.palette.ids))
        if kind is not None and kind != model.kind and {kind, model.kind} != {"Action", "Condition"}:
            self.fail(element, f"{node_id} is a {model.kind} node, written here as <{kind}>")
        least, most = model.children
        count = len(element.children)
        if most == 0 and count:
            self.fail(element, f"{node_id} is a leaf: it has no children, the file gives it {count}")
        if most == 1 and count != 1:
            self.fail(element, f"decorator {node_id} must have exactly 1 child, it has {count}")
        if count < least:
            self.fail(element, f"{node_id} must have at least {least} child")
        self._check_ports(element, model, kind is not None)
        for child in element.children:
            self._check_node(child, tree_id)

    def _check_ports(self, element: XmlElement, model: NodeModel, explicit: bool) -> None:
        if element.attrib.get("name", None) == "":
            self.fail(element, f"{model.id}: name is empty")
        for attr, text in element.attrib.items():
            if attr == "name" or (explicit and attr == "ID") or attr in IGNORED_ATTRIBUTES:
                continue
            if attr in _SCRIPTING:
                self.fail(element, f"{attr} (BT.CPP scripting) is not supported")
            port = model.port(attr)
            if port is None:
                ports = ", ".join(p.name for p in model.ports) or "none"
                self.fail(element, f"{model.id} has no port {attr!r}"
                          + (did_you_mean(attr, [p.name for p in model.ports]) or f" (its ports: {ports})"))
            try:
                if reference(text) is None:
                    parse_value(port, text)
            except PortError as exc:
                self.fail(element, f"{model.id}: {exc}")
        for port in model.ports:
            if port.required and port.name not in element.attrib:
                self.fail(element, f"{model.id} is missing its required port {port.name!r}")

    def _check_subtree(self, element: XmlElement, subtree_id: str, tree_id: str) -> None:
        if subtree_id not in self.trees:
            self.fail(element, f"SubTree {subtree_id!r}: no BehaviorTree has that ID"
                      + did_you_mean(subtree_id, self.trees))
        if element.children:
            self.fail(element, f"SubTree {subtree_id!r} must have no children")
        for attr, text in element.attrib.items():
            if attr in ("ID", "name", *IGNORED_ATTRIBUTES):
                continue
            if attr == "_autoremap":
                if text not in _BOOLS:
                    self.fail(element, f"SubTree {subtree_id!r}: _autoremap={text!r} is not a bool")
                continue
            if attr in _SCRIPTING:
                self.fail(element, f"{attr} (BT.CPP scripting) is not supported")
            if not _PORT_NAME.fullmatch(attr):
                self.fail(element, f"SubTree {subtree_id!r}: {attr!r} is not a port name")
            try:
                if text != "{=}":
                    reference(text)
            except PortError as exc:
                self.fail(element, f"SubTree {subtree_id!r}: port {attr}: {exc}")
        self._uses[tree_id].append((subtree_id, element))

    def _check_cycles(self) -> None:
        done: set[str] = set()

        def visit(tree_id: str, path: list[str]) -> None:
            for target, element in self._uses[tree_id]:
                if target in path:
                    cycle = " -> ".join([*path[path.index(target):], target])
                    self.fail(element, f"SubTree {target!r} includes itself ({cycle})")
                if len(path) >= MAX_DEPTH:
                    self.fail(element, f"SubTrees nested more than {MAX_DEPTH} deep")
                if target not in done:
                    visit(target, [*path, target])
            done.add(tree_id)

        for tree_id in self.trees:
            if tree_id not in done:
                visit(tree_id, [tree_id])
