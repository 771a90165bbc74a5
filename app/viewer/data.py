"""A run directory as the viewer's timeline: one JSON-ready dict, pure Python.

::

    timeline = build_timeline("out/demo")        # out/demo/ticks.jsonl and, when there, run.mcap

The tree, every node's status and feedback, the blackboard and the events come from the tick
recording, replayed by :func:`anticipate.app.replay.replay`; the slider's clock is a grid of
:data:`GRID_STEP` seconds and the tick each grid time shows is :func:`anticipate.app.replay.tick_at`'s,
the lookup of ``anticipate replay --at``, so the page shows at a time what ``replay --at`` prints.
The scene comes from ``run.mcap`` (:func:`anticipate.app.viewer.scene.read_scene`); without it
the page shows the scenario's walls, furniture, slots and cameras at the start when the recording's
provenance names a scenario that still loads with the same hash.

The timeline (lists are per tick, in the recording's order, unless said otherwise)::

    {"run": name, "provenance": {...} | None, "note": str, "robot_radius": m,
     "symbols": {kind or status: py_trees' unicode symbol},
     "grid": {"t0": s, "step": s, "tick": [tick index or -1 per grid time]},
     "ticks": {"tick": [...], "time": [...], "status": [status code]},
     "statuses": ["INVALID", "RUNNING", "SUCCESS", "FAILURE"], "strings": [feedback texts],
     "trees": [{"start": tick index, "nodes": [[id, name, kind, depth, parent index, memory]],
                "changes": [[tick index, status code, string index, ...] per node]}],
     "ran": [[node index, ...]], "blackboard": {key: [[tick index, value], ...]},
     "events": [{"i": tick index, "t": s, "text": str, "kind": str}],
     "scene": read_scene(...) | {"markers": {...}} | None}
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from anticipate.app.provenance import canonical_sha256
from anticipate.app.replay import Recording, load_recording, replay, tick_at
from anticipate.app.viewer.scene import read_scene
from anticipate.behaviors.common import Keys
from anticipate.errors import UserError
from anticipate.furniture import FURNITURE_SIZE
from anticipate.geometry import rectangle_corners
from anticipate.robot.model import TIAGO

__all__ = ["GRID_STEP", "STATUSES", "build_timeline", "events", "static_scene", "tree_timeline"]

GRID_STEP = 0.05
"""The slider's resolution, s of the robot's clock."""

STATUSES = ("INVALID", "RUNNING", "SUCCESS", "FAILURE")
"""The node statuses in the order of their codes."""

_CODE = {s: i for i, s in enumerate(STATUSES)}
_KIND_SYMBOLS = ("sequence_with_memory", "sequence_without_memory", "selector_with_memory",
                 "selector_without_memory", "parallel", "decorator", "behaviour")


def build_timeline(run_dir: str | Path) -> dict:
    """The timeline of a run directory (see the module's docstring).

    Raises:
        UserError: Not a run directory, a recording that cannot be read or has no tree, an
            unreadable ``run.mcap`` (one line each).
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir}: not a run directory (no such directory)")
    if not (run_dir / "ticks.jsonl").is_file():
        raise UserError(f"{run_dir}: not a run directory (it has no ticks.jsonl)")
    rec = load_recording(run_dir)
    rec.require_tree("the viewer")
    symbols = py_trees.display.unicode_symbols  # as anticipate replay draws them
    timeline: dict[str, Any] = {"run": str(run_dir), "provenance": rec.provenance, "statuses": list(STATUSES),
                                "symbols": {**{k: symbols[k] for k in _KIND_SYMBOLS},
                                            **{s.value: symbols[s] for s in Status}}}
    timeline.update(tree_timeline(rec))
    timeline["events"] = events(rec)
    scenario = _scenario(rec.provenance)
    timeline["robot_radius"] = scenario.robot.radius if scenario is not None else TIAGO.footprint_radius
    mcap = run_dir / "run.mcap"
    if mcap.is_file():
        timeline["scene"] = read_scene(mcap)
        timeline["note"] = ""
    else:
        timeline["scene"] = static_scene(scenario, rec.ticks[0]["time"]) if scenario is not None else None
        timeline["note"] = ("no run.mcap: " + ("the scene is the scenario's at the start" if scenario is not None
                                               else "no scene"))
    start, end = rec.ticks[0]["time"], rec.ticks[-1]["time"]
    scene = timeline["scene"] or {}
    if scene.get("start") is not None:
        start, end = min(start, scene["start"]), max(end, scene["end"])
    timeline["grid"] = _grid(rec, start, end)
    return timeline


def _grid(rec: Recording, start: float, end: float) -> dict:
    """The slider's times (multiples of :data:`GRID_STEP` from ``start`` to ``end``) and the tick
    (its index in the recording, -1 before the first) each shows."""
    first, last = math.floor(start / GRID_STEP + 1e-9), math.ceil(end / GRID_STEP - 1e-9)
    index = {line["tick"]: i for i, line in enumerate(rec.ticks)}
    shown = []
    for k in range(first, last + 1):
        tick = tick_at(rec, round(k * GRID_STEP, 6))
        shown.append(-1 if tick is None else index[tick])
    return {"t0": round(first * GRID_STEP, 6), "step": GRID_STEP, "tick": shown}


def tree_timeline(rec: Recording) -> dict:
    """The replayed tree over the ticks: the ``ticks``, ``strings``, ``trees``, ``ran`` and
    ``blackboard`` entries of the timeline (see the module's docstring)."""
    strings: dict[str, int] = {"": 0}
    trees: list[dict] = []
    ran: list[list[int]] = []
    blackboard: dict[str, list] = {}
    ticks: dict[str, list] = {"tick": [], "time": [], "status": []}
    order: list[str] = []
    place: dict[str, int] = {}
    last: dict[str, tuple[str, str]] = {}
    for i, state in enumerate(replay(rec)):
        line = rec.ticks[i]
        if i == 0 or state.tick in rec.reloads:
            nodes = state.tree[0]
            walk = list(rec.depth_first(state.tree))
            order = [node_id for node_id, _ in walk]
            place = {node_id: k for k, node_id in enumerate(order)}
            trees.append({"start": i, "changes": [[] for _ in order], "nodes": [
                [node_id, nodes[node_id]["name"], nodes[node_id]["kind"], depth,
                 -1 if nodes[node_id]["parent"] is None else place[nodes[node_id]["parent"]],
                 bool(nodes[node_id].get("params", {}).get("memory"))] for node_id, depth in walk]})
            last = {node_id: ("INVALID", "") for node_id in order}
        changes = trees[-1]["changes"]
        for k, node_id in enumerate(order):
            status, feedback = state.nodes[node_id]
            if last[node_id] != (status, feedback):
                last[node_id] = (status, feedback)
                changes[k].extend((i, _CODE[status], strings.setdefault(feedback, len(strings))))
        ran.append(sorted(place[node_id] for node_id in state.ran))
        for key, value in line.get("blackboard", {}).items():
            blackboard.setdefault(key, []).append([i, value])
        ticks["tick"].append(state.tick)
        ticks["time"].append(state.time)
        ticks["status"].append(_CODE[state.status])
    return {"ticks": ticks, "strings": list(strings), "trees": trees, "ran": ran, "blackboard": blackboard}


def events(rec: Recording) -> list[dict]:
    """The run's events by tick: the progress lines the tick lines hold (``"events"``), each tree
    reloaded, each placement added to ``/mission/placements``, each value ``/mission/failure``
    was set to, and how the mission ended."""
    out: list[dict] = []
    placed = 0

    def add(i: int, text: str, kind: str) -> None:
        out.append({"i": i, "t": rec.ticks[i]["time"], "text": text, "kind": kind})

    for i, line in enumerate(rec.ticks):
        if "reload" in line:
            add(i, f"tree replaced from {line['reload'].get('source') or 'a tree'}", "reload")
        for text in line.get("events", []):
            add(i, str(text), "event")
        board = line.get("blackboard", {})
        placements = board.get(Keys.PLACEMENTS)
        if isinstance(placements, list):
            for record in placements[placed:]:
                if isinstance(record, dict):
                    add(i, f"placed {record.get('object')} in slot {record.get('id')} "
                           f"({record.get('trans_error_m')} m, {record.get('yaw_error_deg')} deg)", "placement")
            placed = len(placements)
        if board.get(Keys.FAILURE) is not None:
            message = board.get(Keys.FAILURE_MESSAGE)
            add(i, f"{Keys.FAILURE} = {board[Keys.FAILURE]}" + (f": {message}" if message else ""), "failure")
    final = rec.ticks[-1]["status"]
    if final in ("SUCCESS", "FAILURE"):
        add(len(rec.ticks) - 1, f"mission ended: {final}", "end")
    return out


def _scenario(provenance: dict | None) -> Any:
    """The scenario the provenance names, when it loads and has the recorded hash (else None)."""
    named = (provenance or {}).get("scenario") or {}
    name, digest = named.get("name"), named.get("sha256")
    if not name or not digest:
        return None
    # Local import: the scenario reader is needed only for runs whose provenance names one.
    from anticipate.scenario import load_scenario

    try:
        scenario = load_scenario(name)
    except UserError:
        return None
    return scenario if canonical_sha256(scenario) == digest else None


def static_scene(scenario: Any, t: float) -> dict:
    """The scenario's walls, furniture (where it starts), slots and camera frusta as marker
    streams of one sample at ``t`` (the ``scene`` of a run without ``run.mcap``)."""
    def poly(corners: Any, colour: list) -> dict:
        return {"k": "poly", "c": colour, "p": [round(float(v), 3) for v in np.asarray(corners).reshape(-1)]}

    layers: dict[str, list[dict]] = {
        "walls": [poly(w.corners(), [160, 64, 64, 1.0] if w.occluder else [85, 85, 85, 1.0]) for w in scenario.walls],
        "furniture": [poly(rectangle_corners(f.pose, f.size[0], f.size[1]), [200, 150, 79, 0.9]
                           if f.cls == "table" else [79, 111, 168, 0.9]) for f in scenario.furniture],
        "slots": [{**poly(rectangle_corners(s.pose, *FURNITURE_SIZE[s.cls][:2]), [45, 122, 45, 1.0]), "k": "line",
                   "w": 0.03} for s in scenario.slots],
        "cameras": [],
    }
    for cam in scenario.cameras:
        x, y = cam.position[:2]
        yaw = math.atan2(cam.look_at[1] - y, cam.look_at[0] - x)
        half = math.radians(cam.fov * cam.width / cam.height) / 2.0
        ends = [(x + 3.0 * math.cos(yaw + a), y + 3.0 * math.sin(yaw + a)) for a in (-half, half)]
        layers["cameras"].append({"k": "segs", "c": [34, 34, 34, 1.0], "w": 0.02, "p": [
            round(float(v), 3) for v in np.array([(x, y), ends[0], (x, y), ends[1], ends[0], ends[1]]).reshape(-1)]})
    for layer in layers["slots"]:
        layer["p"] += layer["p"][:2]
    return {"start": None, "end": None, "streams": {}, "counts": {}, "metadata": {},
            "markers": {name: {"t": [t], "v": [shapes]} for name, shapes in layers.items()}}
