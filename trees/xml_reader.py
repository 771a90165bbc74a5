"""Tree files: BehaviorTree.CPP v4 XML read into a py_trees tree, validated before any tick.

::

    <root BTCPP_format="4" main_tree_to_execute="Main">
      <include path="navigation.xml"/>
      <BehaviorTree ID="Main">
        <Sequence name="Go and look">
          <SubTree ID="Drive" name="Drive to the goal" goal="{/task/nav_goal}"/>
          <LookAt name="Look at the goal" key="{/task/nav_goal}" height="0.5"/>
        </Sequence>
      </BehaviorTree>
      <BehaviorTree ID="Drive">
        <NavigateTo name="{name}: drive" goal_key="{goal}" tolerance="{@config.nav.goal_tolerance}"/>
      </BehaviorTree>
    </root>

- Every element under a ``<BehaviorTree>`` is a node, named by its element (``<Wait .../>``) or
  by ``ID=`` of ``<Action>``, ``<Condition>``, ``<Control>``, ``<Decorator>``. Its ``name`` is the
  py_trees node's name (default: the ID); every other attribute is a port of the node's model in
  the palette (:mod:`anticipate.trees.palette`), converted by its type
  (:mod:`anticipate.trees.port_types`).
- The mapping of control nodes and decorators (:mod:`anticipate.trees.control_models`): BT.CPP's
  ``Sequence``, ``ReactiveSequence``, ``Fallback``, ``ReactiveFallback``, ``Inverter``,
  ``ForceSuccess``, ``ForceFailure``, ``KeepRunningUntilFailure``, ``AlwaysSuccess`` and
  ``AlwaysFailure`` are the py_trees nodes of the same semantics; ``Parallel``,
  ``RetryUntilSuccessful`` and ``Timeout`` are :mod:`anticipate.trees.bt_nodes` (py_trees' differ);
  py_trees' own semantics have their own IDs: ``PyRetry``, ``ParallelSuccessOnSelected``,
  ``ParallelSuccessOnAll``, ``ParallelSuccessOnOne``, ``SafetyGuard``, ``SeparationMonitor``.
  (py_trees' ``SuccessIsRunning``, ``FailureIsSuccess``, ``SuccessIsFailure`` are BT.CPP's
  ``KeepRunningUntilFailure``, ``ForceSuccess``, ``ForceFailure``.) BT.CPP IDs without a mapping
  and scripting attributes (``_skipIf``...) are rejected by name.
- ``{key}`` names a blackboard entry. A key starting with ``/`` (the project's keys, e.g.
  ``{/task/pickup_goal}``) or ``@`` names the same entry everywhere (BT.CPP's ``{@key}``); any other
  key is the tree's own: in the main tree ``/key``, in a SubTree what the ``<SubTree>`` maps it to
  (``goal="{/task/nav_goal}"``, ``goal="{=}"`` for the same name, ``_autoremap="true"`` for every
  name), else private to that SubTree instance. A ``<SubTree>`` may also give a literal
  (``wait="2.0"``): inside, ``{wait}`` then stands for it in any port. Ports that are no
  blackboard key take values fixed at load, so their ``{...}`` must lead to such a literal or to
  the config: ``{@config.section.field}`` is that field of the config the tree is loaded with
  (:mod:`anticipate.trees.config_refs`).
- A ``<SubTree>`` is inlined: the root of its BehaviorTree takes its place (renamed to the
  SubTree's ``name`` when it has one). A ``<TreeNodesModel>`` may declare a SubTree's ports with
  defaults (BT.CPP 4.4); the models of other IDs in a file are ignored (the palette rules).
- A node's ``name`` may hold ``{name}``, the name of the SubTree instance it is in (its ``name``,
  else its ID; in the main tree the main tree's ID), and ``{port}``, a literal that SubTree was
  given: ``<Sequence name="{name}: attempt">`` in ``<SubTree ID="Grasp" name="Grasp table"/>`` is
  named ``Grasp table: attempt``. BT.CPP keeps such a name as it is written.
- ``<include path="..."/>`` adds another file's BehaviorTrees
  (:class:`~anticipate.trees.xml_document.TreeDocument`).
- A port naming another node (``ReportCarryFailure carry="Carry compliantly"``) refers to the
  nearest node of that name and class built before it (in file order).

Validation before any tick (:func:`load_tree` always validates): malformed XML, an unknown or
unmapped node ID, an unknown port, a value of the wrong type, a missing required port, a
decorator without exactly one child, a SubTree that does not exist or includes itself, a config
field that does not exist or does not fit its port, and a blackboard key that a node reads but no
node of the tree writes and the runtime does not provide (:data:`RUNTIME_KEYS`). Each is ONE line
``<file>:<line>: <problem>`` (:class:`~anticipate.trees.xml_parse.TreeFileError`, exit status 2
in the CLI). The checks that need nothing built are
:class:`~anticipate.trees.xml_document.TreeDocument`'s. The input is bounded: file size, nesting
depth (also through SubTrees), the files included and :data:`MAX_NODES`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import py_trees

from anticipate.behaviors.common import Keys
from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.scene import Layout
from anticipate.trees.config_refs import config_field, config_reference, config_value, remember
from anticipate.trees.mission import mission_blackboard
from anticipate.trees.node_model import NodeModel, Runtime
from anticipate.trees.palette import PALETTE, Palette
from anticipate.trees.port_types import PortError, PortModel, is_key_port, is_node_port, parse_value, reference
from anticipate.trees.xml_document import IGNORED_ATTRIBUTES, TreeDocument, is_true
from anticipate.trees.xml_parse import MAX_DEPTH, XmlElement, parse_xml, read_text

__all__ = ["RUNTIME_KEYS", "MAX_NODES", "load_tree", "read_tree"]

RUNTIME_KEYS: frozenset[str] = frozenset(mission_blackboard(Layout([]))) | {Keys.NAV_GOAL}
"""Blackboard keys the runtime writes before the first tick: the mission's
(:func:`~anticipate.trees.mission.mission_blackboard`) and the navigation goal of a bare
navigation tree (:attr:`~anticipate.behaviors.common.Keys.NAV_GOAL`)."""

MAX_NODES = 5000
"""Most nodes a tree file may build, SubTrees expanded (the mission tree has fewer than 200)."""


@dataclass(frozen=True)
class _Key:
    """A ``{key}`` resolved to the absolute blackboard key it names."""

    key: str


@dataclass(frozen=True)
class _Literal:
    """A ``{key}`` that stands for a literal a SubTree was given (written at ``element``)."""

    text: str
    element: XmlElement


@dataclass(frozen=True)
class _Config:
    """A ``{key}`` that stands for the config field ``path`` (``section.field``)."""

    path: str


_Target = _Key | _Literal | _Config
_NAME_PART = re.compile(r"\{([A-Za-z_]\w*)\}")


class _Scope:
    """How a BehaviorTree instance resolves ``{key}``: the main tree, or a SubTree's mapping."""

    def __init__(self, name: str, parent: _Scope | None = None, remap: Mapping[str, _Target] | None = None,
                 autoremap: bool = False, private: str = "/") -> None:
        self.name = name
        self.parent = parent
        self.remap = dict(remap or {})
        self.autoremap = autoremap
        self.private = private

    def lookup(self, key: str) -> _Target:
        """What ``{key}`` stands for in this tree (see the module docstring)."""
        path = config_field(key)
        if path is not None:
            return _Config(path)
        if key.startswith("/"):
            return _Key(key)
        if key.startswith("@"):
            return _Key("/" + key[1:].lstrip("/"))
        if self.parent is None:
            return _Key("/" + key)
        if key in self.remap:
            return self.remap[key]
        if self.autoremap:
            return self.parent.lookup(key)
        return _Key(self.private + key)


class _Builder:
    """Builds the main tree of a checked :class:`TreeDocument`."""

    def __init__(self, doc: TreeDocument, runtime: Runtime) -> None:
        self.doc = doc
        self.runtime = runtime
        self.built: list[py_trees.behaviour.Behaviour] = []
        self.elements: dict[Any, XmlElement] = {}
        self.instances = 0

    def build(self, element: XmlElement, scope: _Scope, depth: int,
              name: str | None = None) -> py_trees.behaviour.Behaviour:
        if depth > MAX_DEPTH:
            self.doc.fail(element, f"nested more than {MAX_DEPTH} levels deep (with its SubTrees)")
        kind, node_id = self.doc.node_id(element)
        if kind == "SubTree":
            return self._subtree(element, scope, depth)
        model = self.doc.model(element)
        children = [self.build(child, scope, depth + 1) for child in element.children]
        refs: dict[str, str] = {}
        values = self._values(element, model, scope, refs)
        node_name = name if name is not None else self._name(element, element.attrib.get("name", node_id), scope)
        try:
            node = model.build(node_name, values, children, self.runtime)
        except PortError as exc:
            self.doc.fail(element, f"{model.id} {node_name!r}: {exc}")
        remember(node, refs)
        self.built.append(node)
        if len(self.built) > MAX_NODES:
            self.doc.fail(element, f"the tree has more than {MAX_NODES} nodes (SubTrees expanded)")
        self.elements[node.id] = element
        return node

    def _name(self, element: XmlElement, text: str, scope: _Scope) -> str:
        """``text`` with ``{name}`` and ``{port}`` of its SubTree instance filled in."""
        def part(match: re.Match[str]) -> str:
            word = match.group(1)
            if word == "name":
                return scope.name
            target = scope.remap.get(word)
            if not isinstance(target, _Literal):
                where = "the SubTree this node is in" if scope.parent is not None else "the main tree"
                given = "is no literal given to" if target is not None else "is not a port of"
                self.doc.fail(element, f"name {text!r}: {{{word}}} {given} {where} (a name may hold "
                                       "{name} and the literal ports of its SubTree)")
            return target.text

        return _NAME_PART.sub(part, text)

    def _subtree(self, element: XmlElement, scope: _Scope, depth: int) -> py_trees.behaviour.Behaviour:
        subtree_id = element.attrib["ID"]
        autoremap = is_true(element.attrib.get("_autoremap", "false"))
        remap: dict[str, _Target] = {}
        for attr, text in element.attrib.items():
            if attr in ("ID", "name", "_autoremap", *IGNORED_ATTRIBUTES):
                continue
            text = "{" + attr + "}" if text == "{=}" else text
            ref = reference(text)
            remap[attr] = scope.lookup(ref) if ref is not None else _Literal(text, element)
        for port, default, port_element in self.doc.subtree_ports.get(subtree_id, []):
            if port in remap or autoremap:
                continue
            if default is None:
                self.doc.fail(element, f"SubTree {subtree_id!r} is missing its port {port!r} "
                                       "(its TreeNodesModel gives no default)")
            try:
                ref = reference(default)
            except PortError as exc:
                self.doc.fail(port_element, f"SubTree {subtree_id!r}: port {port}: {exc}")
            remap[port] = scope.lookup(ref) if ref is not None else _Literal(default, port_element)
        self.instances += 1
        name = element.attrib.get("name")
        inner = _Scope(name or subtree_id, scope, remap, autoremap, f"/subtrees/{subtree_id}/{self.instances}/")
        return self.build(self.doc.trees[subtree_id].children[0], inner, depth + 1, name)

    def _values(self, element: XmlElement, model: NodeModel, scope: _Scope, refs: dict[str, str]) -> dict[str, Any]:
        """The port values of a node; ``refs`` receives the ports that came from the config."""
        values: dict[str, Any] = {}
        for port in model.ports:
            text = element.attrib.get(port.name)
            if text is not None:
                values[port.name] = self._value(element, model, port, text, scope, refs)
            elif not port.required:
                values[port.name] = port.default
        return values

    def _value(self, element: XmlElement, model: NodeModel, port: PortModel, text: str, scope: _Scope,
               refs: dict[str, str]) -> Any:
        ref = reference(text)
        at = element
        if ref is not None:
            target = scope.lookup(ref)
            if is_key_port(port):
                if isinstance(target, _Literal):
                    self.doc.fail(at, f"{model.id}: port {port.name}: {{{ref}}} is the value {target.text!r} "
                                      "given to its SubTree, not a blackboard entry")
                if isinstance(target, _Config):
                    self.doc.fail(at, f"{model.id}: port {port.name} takes a blackboard entry; "
                                      f"{config_reference(target.path)} is a value of the config")
                return target.key
            if isinstance(target, _Key):
                self.doc.fail(at, f"{model.id}: port {port.name} takes a value fixed when the tree is loaded; "
                                  f"{{{ref}}} is the blackboard entry {target.key} (a SubTree may pass a value, "
                                  "{@config.section.field} a value of the config)")
            if isinstance(target, _Config):
                try:
                    value = config_value(self.runtime.config or Config(), target.path, port)
                except PortError as exc:
                    self.doc.fail(at, f"{model.id}: {exc}")
                refs[port.name] = target.path
                return value
            text, at = target.text, target.element
        try:
            value = parse_value(port, text)
        except PortError as exc:
            self.doc.fail(at, f"{model.id}: {exc}")
        if is_node_port(port):
            found = next((n for n in reversed(self.built) if n.name == value and isinstance(n, port.type)), None)
            if found is None:
                self.doc.fail(at, f"{model.id}: port {port.name}: no {port.type.__name__} named {value!r} "
                                  "comes before it in the tree")
            return found
        return value

    def check_keys(self, root: py_trees.behaviour.Behaviour, provided: Iterable[str]) -> None:
        """Every blackboard key a node reads is written by a node or provided by the runtime."""
        given = set(provided)
        readers: dict[str, py_trees.behaviour.Behaviour] = {}
        for node in root.iterate():
            for client in node.blackboards:
                given |= client.write | client.exclusive
                for key in sorted(client.read):
                    readers.setdefault(key, node)
        for key, node in readers.items():
            if key not in given:
                self.doc.fail(self.elements[node.id], f"blackboard key {key} is read by {node.name!r} but "
                                                      "nothing in the tree writes it (nor does the runtime)")


def read_tree(text: str, source: str = "<tree>", *, path: str | Path | None = None, main: str | None = None,
              config: Config | None = None, perceive: Perceiver | None = None, palette: Palette = PALETTE,
              provided: Iterable[str] = RUNTIME_KEYS) -> py_trees.behaviour.Behaviour:
    """The main tree of the tree file text ``text``, validated (see the module docstring).

    Args:
        text: The XML.
        source: How messages name the file.
        path: The file the text was read from: its includes start at its directory (default: the
            current directory).
        main: The BehaviorTree to run (default: the file's ``main_tree_to_execute``).
        config: The config every node gets, and the one ``{@config...}`` refers to (defaults
            when None).
        perceive: The perceiver of ``AlignAndPerceive`` (onboard perception when None).
        palette: The node IDs it may use.
        provided: Blackboard keys the runtime writes before the first tick.

    Raises:
        TreeFileError: ``"<file>:<line>: <problem>"``.
    """
    doc = TreeDocument(parse_xml(text, source), palette, path=path, main=main)
    builder = _Builder(doc, Runtime(config, perceive))
    root = builder.build(doc.trees[doc.main].children[0], _Scope(doc.main), 3)
    builder.check_keys(root, provided)
    return root


def load_tree(path: str | Path, *, main: str | None = None, config: Config | None = None,
              perceive: Perceiver | None = None, palette: Palette = PALETTE,
              provided: Iterable[str] = RUNTIME_KEYS) -> py_trees.behaviour.Behaviour:
    """The main tree (or ``main``) of the tree file ``path``, validated: :func:`read_tree` of its
    text.

    Raises:
        TreeFileError: ``"<path>:<line>: <problem>"`` (or ``"<path>: cannot read: ..."``).
    """
    return read_tree(read_text(path), str(path), path=path, main=main, config=config, perceive=perceive,
                     palette=palette, provided=provided)
