"""Replay of a tick recording: the tree's state at any tick, a node's timeline, every failure.

::

    rec = load_recording("out/demo")                 # out/demo/ticks.jsonl
    state = state_at(rec, tick=120)                   # or at=6.0 (seconds of the robot's clock)
    print(render_state(rec, state))                   # the tree with statuses, then the blackboard
    print(node_timelines(rec, "Grasp table"))
    print(failures_text(rec))

A tick line lists only the nodes that ran (by name) and the blackboard keys that changed. With
the tree of the recording's header (:func:`anticipate.trees.ids.tree_structure`) each tick is
replayed on a copy of the tree (:mod:`anticipate.app.replay_tree`): the names become nodes, and
the nodes that did not run keep their last status unless their parent stopped or reset them
(INVALID), as in the live tree. Their feedback stays the last one recorded (what a node's
``terminate()`` wrote when it was stopped is not in the recording). The blackboard at a tick is
every change recorded up to it. A recording without a tree (made before recordings held one)
gives only timelines by name. A tree replaced while the run went on (``anticipate run --tree FILE
--reload``) is in the first tick line of the new tree (``"reload": {"source", "tree"}``): from that
tick on the replay, the drawn tree, the timelines and the failure paths are the new tree's (it
starts with every node INVALID, as the live one does); nodes at unchanged paths keep their ids.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import json
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from anticipate.app.replay_tree import NameMatcher, Script, build_tree, restore, snapshot
from anticipate.app.runner import read_recording_file
from anticipate.behaviors.common import Keys
from anticipate.errors import UserError

__all__ = ["Recording", "TickState", "failures_text", "load_recording", "node_timelines", "render_state",
           "replay", "state_at", "tick_at", "tick_names"]


@dataclass
class Recording:
    """A tick recording read back.

    Attributes:
        path: The recording file.
        ticks: The tick lines (:func:`anticipate.app.runner.read_recording`).
        provenance: The run's provenance record, or None.
        nodes: The header's nodes by id, parents before children (``{}`` without a tree).
        root: The root's id (None without a tree).
        reloads: The trees that replaced it, by the tick they first ran in: ``(nodes, root)``.
    """

    path: Path
    ticks: list[dict]
    provenance: dict | None = None
    nodes: dict[str, dict] = field(default_factory=dict)
    root: str | None = None
    reloads: dict[int, tuple[dict[str, dict], str]] = field(default_factory=dict)

    def require_tree(self, what: str) -> None:
        """Raises a one-line UserError when the recording has no tree for ``what``."""
        if self.root is None:
            raise UserError(f"{self.path}: the recording has no tree in its first line (it was made before "
                            f"recordings held the tree): {what} needs the tree's structure; --node NAME "
                            "works by name")

    def trees(self) -> list[tuple[dict[str, dict], str]]:
        """The header's tree, then every tree that replaced it, in order."""
        assert self.root is not None
        return [(self.nodes, self.root), *(self.reloads[t] for t in sorted(self.reloads))]

    def path_of(self, node_id: str, nodes: dict[str, dict] | None = None) -> list[str]:
        """The names from the root down to the node (in ``nodes``, default the header's tree)."""
        nodes = self.nodes if nodes is None else nodes
        names = []
        current: str | None = node_id
        while current is not None:
            names.append(nodes[current]["name"])
            current = nodes[current]["parent"]
        return names[::-1]

    @functools.cached_property
    def _latest_times(self) -> list[float]:
        """For each tick line, the earliest time of it and of every line after it (non-decreasing,
        whatever the clock did): :func:`tick_at` bisects it."""
        out = [t["time"] for t in self.ticks]
        for i in range(len(out) - 2, -1, -1):
            out[i] = min(out[i], out[i + 1])
        return out

    def depth_first(self, tree: tuple[dict[str, dict], str] | None = None) -> Iterator[tuple[str, int]]:
        """Every node's id with its depth, in the order the tree is drawn (``tree``: ``(nodes,
        root)``, default the header's)."""
        assert self.root is not None
        nodes, root = tree or (self.nodes, self.root)
        stack = [(root, 0)]
        while stack:
            node_id, depth = stack.pop()
            yield node_id, depth
            stack.extend((child, depth + 1) for child in reversed(nodes[node_id]["children"]))


def load_recording(path: str | Path) -> Recording:
    """Reads a recording: a run directory (its ``ticks.jsonl``) or the file itself.

    Raises:
        UserError: No such file, not a recording, no ticks or a malformed tree (one line each).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "ticks.jsonl"
    if not path.exists():
        raise UserError(f"{path}: no such file")
    header, ticks = read_recording_file(path)
    if not ticks or any(not isinstance(t, dict) or "tick" not in t or "nodes" not in t for t in ticks):
        raise UserError(f"{path}: not a tick recording (no tick lines)" if not ticks
                        else f"{path}: not a tick recording (a line without 'tick' and 'nodes')")
    rec = Recording(path, ticks, header.get("provenance"))
    tree = header.get("tree")
    if tree is not None:
        rec.nodes, rec.root = _read_tree(tree, f"{path}: the tree in the first line")
        for line in ticks:
            if "reload" in line:
                where = f"{path}: the tree reloaded at tick {line['tick']}"
                if not isinstance(line["reload"], dict):
                    raise UserError(f"{where} is malformed (not a mapping)")
                rec.reloads[line["tick"]] = _read_tree(line["reload"].get("tree"), where)
    return rec


def _read_tree(tree: Any, where: str) -> tuple[dict[str, dict], str]:
    """A recorded tree structure as ``(nodes by id, root id)``, checked to be one tree."""
    try:
        nodes = {node["id"]: node for node in tree["nodes"]}
        root = tree["root"]
        for node in nodes.values():
            uuid.UUID(node["id"])
            if not all(isinstance(node[k], t) for k, t in (("name", str), ("kind", str), ("children", list))):
                raise TypeError(node["id"])
            for child in node["children"]:
                if nodes[child]["parent"] != node["id"]:
                    raise KeyError(child)
        if root not in nodes or nodes[root]["parent"] is not None:
            raise KeyError(root)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise UserError(f"{where} is malformed ({exc!r})") from None
    return nodes, root


def tick_names(line: dict) -> list[str]:
    """The names of the nodes that ran in a tick line, in its order."""
    return [entry[0] for entry in line["nodes"]]


@dataclass
class TickState:
    """The tree at the end of one tick.

    Attributes:
        tick: The tick's number (from 1).
        time: The robot's clock, s.
        status: The root's status.
        nodes: ``(status, feedback)`` of every node by id.
        ran: Ids of the nodes that ran in this tick.
        blackboard: Every recorded key with its value as of this tick.
        agreed: Whether the rebuilt tree ran the recorded nodes and ended them with their recorded
            statuses (the states of the nodes that did not run are inferred from it).
        tree: The structure the tick ran on, ``(nodes by id, root id)``: the header's, or the
            tree reloaded last before it.
    """

    tick: int
    time: float
    status: str
    nodes: dict[str, tuple[str, str]]
    ran: frozenset[str]
    blackboard: dict[str, Any]
    agreed: bool = True
    tree: tuple[dict[str, dict], str] = ({}, "")


def replay(rec: Recording) -> Iterator[TickState]:
    """The state after every tick of the recording, in order.

    Raises:
        UserError: The recording has no tree, or a tick's names do not fit it.
    """
    rec.require_tree("replaying the tree")
    assert rec.root is not None
    script = Script()
    tree = (rec.nodes, rec.root)
    root = build_tree(*tree, script)
    matcher = NameMatcher(root)
    ids = [str(node.id) for node in matcher.order]
    blackboard: dict[str, Any] = {}
    for line in rec.ticks:
        if line["tick"] in rec.reloads:  # a new tree from this tick on, every node INVALID
            tree = rec.reloads[line["tick"]]
            root = build_tree(*tree, script)
            matcher = NameMatcher(root)
            ids = [str(node.id) for node in matcher.order]
        entries = line["nodes"]
        options = matcher.match(tuple(tick_names(line)))
        if not options:
            raise UserError(f"{rec.path}: tick {line['tick']}: the nodes that ran do not fit the tree in the "
                            "first line")
        saved = snapshot(matcher.order) if len(options) > 1 else None
        chosen, agreed = None, True
        for indices in options:  # the first the rebuilt tree agrees with
            if _tick(root, script, [matcher.order[i] for i in indices], entries):
                chosen = indices
                break
            if saved is not None:
                restore(saved)
        if chosen is None:  # none agrees: the first (already ticked when it is the only one)
            chosen, agreed = options[0], False
            if saved is not None:
                _tick(root, script, [matcher.order[i] for i in chosen], entries)
        ran = [matcher.order[i] for i in chosen]
        for node, entry in zip(ran, entries, strict=True):  # the recording is the truth for what ran
            node.status = Status(entry[1])
            node.feedback_message = entry[2]
        blackboard.update(line.get("blackboard", {}))
        nodes = {i: (node.status.value, node.feedback_message) for i, node in zip(ids, matcher.order, strict=True)}
        yield TickState(line["tick"], line["time"], line["status"], nodes, frozenset(ids[i] for i in chosen),
                        dict(blackboard), agreed, tree)


def _tick(root: py_trees.behaviour.Behaviour, script: Script, ran: list[py_trees.behaviour.Behaviour],
          entries: list[list]) -> bool:
    """Ticks the rebuilt tree with ``ran`` as what ran; whether it ran those nodes and ended
    them with their recorded statuses."""
    script.ran = {node.id for node in ran}
    script.status = {node.id: Status(entry[1]) for node, entry in zip(ran, entries, strict=True)}
    visited = {node.id for node in root.tick()}
    return visited == script.ran and all(script.status[node.id] is node.status for node in ran)


def state_at(rec: Recording, tick: int | None = None, at: float | None = None) -> TickState:
    """The state after tick ``tick`` (from 1), or after the last tick at or before ``at`` seconds
    of the robot's clock; the last tick when neither is given.

    Raises:
        UserError: A tick or time outside the recording (one line).
    """
    first, last = rec.ticks[0], rec.ticks[-1]
    if tick is not None:
        if not first["tick"] <= tick <= last["tick"]:
            raise UserError(f"{rec.path}: no tick {tick}: the recording has ticks {first['tick']} to "
                            f"{last['tick']}")
        wanted = tick
    elif at is not None:
        if at < first["time"]:
            raise UserError(f"{rec.path}: {at:g} s is before the first tick (at {first['time']:g} s)")
        if at > last["time"]:
            raise UserError(f"{rec.path}: {at:g} s is beyond the end of the recording (its last tick is at "
                            f"{last['time']:g} s)")
        found = tick_at(rec, at)
        assert found is not None  # at is not before the first tick
        wanted = found
    else:
        wanted = last["tick"]
    for state in itertools.takewhile(lambda s: s.tick <= wanted, replay(rec)):
        if state.tick == wanted:
            return state
    raise UserError(f"{rec.path}: no tick {wanted} in the recording")


def tick_at(rec: Recording, at: float) -> int | None:
    """The number of the last tick at or before ``at`` s of the robot's clock (the tick whose state
    ``state_at(rec, at=...)``, ``anticipate replay --at`` and ``anticipate view`` show); the last
    tick beyond the end, None before the first tick."""
    # the last line whose time is <= at: the last index whose suffix minimum is <= at
    i = bisect.bisect_right(rec._latest_times, at) - 1
    return None if i < 0 else rec.ticks[i]["tick"]


# ---- text -----------------------------------------------------------------------------------
def _symbol(info: dict, symbols: dict) -> str:
    kind = info["kind"]
    if kind in ("Sequence", "Selector"):
        memory = "with" if info.get("params", {}).get("memory") else "without"
        return symbols[f"{kind.lower()}_{memory}_memory"]
    return symbols[{"Parallel": "parallel", "Decorator": "decorator"}.get(kind, "behaviour")]


def render_state(rec: Recording, state: TickState, symbols: dict | None = None) -> str:
    """The tree as ``anticipate tree show`` draws it, every node with its status and feedback
    (``*`` before the nodes that ran in the tick), then the blackboard.

    Args:
        rec: The recording.
        state: The tick's state (:func:`state_at`).
        symbols: ``py_trees.display.unicode_symbols`` (default) or ``ascii_symbols``.
    """
    symbols = symbols or py_trees.display.unicode_symbols
    lines = [f"{rec.path}: tick {state.tick} of {rec.ticks[-1]['tick']} at {state.time:.2f} s, "
             f"{state.status} (* ran in this tick)"]
    for node_id, depth in rec.depth_first(state.tree):
        info = state.tree[0][node_id]
        status, feedback = state.nodes[node_id]
        mark = "* " if node_id in state.ran else "  "
        lines.append(f"{mark}{'    ' * depth}{_symbol(info, symbols)} {info['name'].replace(chr(10), ' ')} "
                     f"[{symbols[Status(status)]}]" + (f" -- {feedback}" if feedback else ""))
    lines.append("blackboard (the keys written up to this tick):")
    lines.extend(f"  {key}: {json.dumps(state.blackboard[key], ensure_ascii=False)}"
                 for key in sorted(state.blackboard))
    return "\n".join(lines)


def _matching(names: list[str], wanted: str) -> list[str]:
    exact = [n for n in names if n.lower() == wanted.lower()]
    return exact or [n for n in names if wanted.lower() in n.lower()]


def node_timelines(rec: Recording, name: str) -> str:
    """The status changes of every node named ``name`` (ignoring case; else of every node whose
    name contains it), each under its path: tick, time, status and feedback.

    A recording without a tree: the changes of each name as it appears in the ticks, without
    paths (nodes of the same name are not told apart).

    Raises:
        UserError: No node of that name.
    """
    if rec.root is None:
        return _timelines_by_name(rec, name)
    home: dict[str, dict[str, dict]] = {}  # each node id's first tree: the path it is listed under
    for nodes, _ in rec.trees():
        for i in nodes:
            home.setdefault(i, nodes)
    names = set(_matching(sorted({home[i][i]["name"] for i in home}), name))
    ids = [i for i in home if home[i][i]["name"] in names]
    if not ids:
        raise UserError(f"{rec.path}: no node named {name!r} in the tree")
    changes: dict[str, list[str]] = {i: [] for i in ids}
    ran_ticks = dict.fromkeys(ids, 0)
    last: dict[str, str] = dict.fromkeys(ids, Status.INVALID.value)
    for state in replay(rec):
        for i in ids:
            if i not in state.nodes:  # not in the tree of this tick (reloaded without it)
                continue
            status, feedback = state.nodes[i]
            ran = i in state.ran
            ran_ticks[i] += ran
            if status != last[i]:
                note = ((f" -- {feedback}" if ran and feedback else "")
                        + (" (stopped by its parent)" if status == Status.INVALID.value else ""))
                changes[i].append(f"  tick {state.tick:6d} {state.time:9.2f} s  {status:<8}{note}")
                last[i] = status
    out = []
    for i in ids:
        out.append(f"{' / '.join(rec.path_of(i, home[i]))} (ran in {ran_ticks[i]} ticks)")
        out.extend(changes[i] or ["  never ran"])
    return "\n".join(out)


def _timelines_by_name(rec: Recording, name: str) -> str:
    seen = sorted({n for line in rec.ticks for n in tick_names(line)})
    names = _matching(seen, name)
    if not names:
        raise UserError(f"{rec.path}: no node named {name!r} ran in the recording")
    out = [f"{rec.path}: no tree in the recording: nodes of the same name are not told apart"]
    for wanted in names:
        out.append(f"{wanted}")
        last = None
        for line in rec.ticks:
            for entry in line["nodes"]:
                if entry[0] == wanted and entry[1] != last:
                    note = f" -- {entry[2]}" if entry[2] else ""
                    out.append(f"  tick {line['tick']:6d} {line['time']:9.2f} s  {entry[1]:<8}{note}")
                    last = entry[1]
    return "\n".join(out)


def failures_text(rec: Recording) -> str:
    """Every failure of the run, in order: each tick where a node went FAILURE, with the path from
    the root down to the node where the failure started (a node that failed with no child failing
    in that tick) and how far up it went, and each value ``/mission/failure`` was set to (with
    ``/mission/failure_message``).

    Raises:
        UserError: The recording has no tree.
    """
    rec.require_tree("--failures")
    out: list[str] = []
    previous: dict[str, str] = {}
    for line, state in zip(rec.ticks, replay(rec), strict=True):
        failed = {i for i in state.ran if state.nodes[i][0] == Status.FAILURE.value}
        went = {i for i in failed if previous.get(i) != Status.FAILURE.value}
        nodes = state.tree[0]
        if line["tick"] in rec.reloads:
            previous = {}
        starts = {i for i in failed if not any(c in failed for c in nodes[i]["children"])}
        for i in sorted(starts, key=list(nodes).index):
            chain = [i]
            while nodes[chain[-1]]["parent"] in failed:
                chain.append(nodes[chain[-1]]["parent"])
            if not went.intersection(chain):
                continue  # failing again as it did in the tick before
            feedback = state.nodes[i][1]
            up = f" (failed up to {nodes[chain[-1]]['name']!r})" if len(chain) > 1 else ""
            out.append(f"  tick {state.tick:6d} {state.time:9.2f} s  {' / '.join(rec.path_of(i, nodes))}"
                       + (f" -- {feedback}" if feedback else "") + up)
        value = line.get("blackboard", {}).get(Keys.FAILURE)
        if value is not None:
            message = state.blackboard.get(Keys.FAILURE_MESSAGE)
            out.append(f"  tick {state.tick:6d} {state.time:9.2f} s  {Keys.FAILURE} = {json.dumps(value)}"
                       + (f": {message}" if message else ""))
        previous = {i: status for i, (status, _) in state.nodes.items()}
    head = f"{rec.path}: {len(out)} failure(s)" if out else f"{rec.path}: no failures"
    return "\n".join([head, *out])
