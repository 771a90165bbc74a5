"""The mission runner: ticks a tree on a robot at a fixed rate of the robot's clock.

::

    runner = MissionRunner(load_builtin("mission", cfg), robot, cfg,
                           mission_blackboard(layout, table_area, chair_area),
                           record_path="run.jsonl", on_event=print)
    result = runner.run(max_time=600.0)      # RunResult(status="success", ...)

Between ticks the runner lets the backend run (``robot.spin(1 / tree.tick_rate)``). A stall guard
stops the base when the robot's clock advanced more than ``safety.tick_stall_timeout`` between two
ticks (on the robot the clock is wall time; in simulation a stall is simulated time that passed
without a tick). With ``record_path`` every tick is written as one JSON line: the nodes that ran
with their status and feedback, and the blackboard keys that changed; read it back with
:func:`read_recording`. The recording's first line holds the tree's structure (every node's id,
parent, type and name: :func:`anticipate.trees.ids.tree_structure`, :func:`read_recording_tree`)
and the run's provenance (:func:`read_recording_header`), so a recording stands alone
(``anticipate replay``, :mod:`anticipate.app.replay`).

The runner gives every node its stable id (:func:`anticipate.trees.ids.assign_ids`, derived from
the node's path) before the tree is set up: the same tree has the same ids in every run.
:meth:`MissionRunner.replace_tree` swaps the tree between two ticks (a tree file reloaded,
:mod:`anticipate.app.tree_reload`): the first tick line of the new tree carries its structure
(``"reload": {"source", "tree"}``), and its nodes at the paths of the old tree keep their ids.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees
from py_trees.common import Status

from anticipate.behaviors.common import Keys
from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.robot.interface import RobotInterface
from anticipate.scene import Layout, Slot
from anticipate.trees.ids import assign_ids, tree_structure

__all__ = ["RunResult", "MissionRunner", "read_recording", "read_recording_file", "read_recording_header",
           "read_recording_tree", "to_jsonable"]

_OWNED_PREFIXES = ("/mission/", "/task/")
_log = logging.getLogger("anticipate.app.runner")


@dataclass
class RunResult:
    """How a run ended.

    Attributes:
        status: ``success``, the named failure (``co_carrier_released``...), ``failure`` (a
            failure without a name) or ``timeout``.
        failure: The failure's sentence for the user (None on success).
        ticks: Ticks run.
        sim_time: Robot clock from start to end, s.
        wall_time: Wall time from start to end, s.
        placements: The placement records of ``/mission/placements``.
        stalls: Times the stall guard stopped the base.
        separation_limited_s: Time the speed-and-separation guard limited or stopped the base, s
            (:meth:`~anticipate.robot.interface.RobotInterface.separation_status`).
        separation_stops: Times that guard stopped a base that was asked to move.
    """

    status: str
    failure: str | None
    ticks: int
    sim_time: float
    wall_time: float
    placements: list[dict] = field(default_factory=list)
    stalls: int = 0
    separation_limited_s: float = 0.0
    separation_stops: int = 0


def to_jsonable(value: Any, depth: int = 0) -> Any:
    """A compact JSON-friendly view of a blackboard value (arrays rounded to 4 decimals)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return round(value, 4) if math.isfinite(value) else str(value)
    if isinstance(value, np.generic):
        return to_jsonable(value.item(), depth)
    if isinstance(value, np.ndarray):
        return np.round(value.astype(float), 4).tolist() if value.size <= 64 else f"array{value.shape}"
    if isinstance(value, Slot):
        return {"slot": value.slot_id, "class": value.cls.value,
                "pose": [round(value.x, 4), round(value.y, 4), round(value.theta, 4)]}
    if isinstance(value, Layout):
        return {"slots": [s.slot_id for s in value.slots]}
    if depth > 3:
        return str(value)
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, depth + 1) for v in value[:50]]
    if dataclasses.is_dataclass(value):
        return {f.name: to_jsonable(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)}
    return str(value)


def read_recording(path: str | Path) -> list[dict]:
    """The ticks of a recording, one dict per tick: ``tick``, ``time``, ``status``, ``nodes``
    (``[name, status, feedback]`` of every node that ran, in the order of the tree's
    ``iterate()``: children before their parent), ``blackboard`` (``{key: value}`` of the keys
    that changed during the tick) and, when there were any, ``events`` (the tick's progress
    lines, without their time stamp) and ``reload`` (:meth:`MissionRunner.replace_tree`). The
    header line (:func:`read_recording_header`) is not among them."""
    return read_recording_file(path)[1]


def read_recording_header(path: str | Path) -> dict | None:
    """The provenance record of a recording's first line (:mod:`anticipate.app.provenance`);
    ``None`` for a recording written without one."""
    return read_recording_file(path)[0].get("provenance")


def read_recording_tree(path: str | Path) -> dict | None:
    """The tree's structure in a recording's first line (:func:`anticipate.trees.ids.tree_structure`);
    ``None`` for a recording written without it."""
    return read_recording_file(path)[0].get("tree")


def read_recording_file(path: str | Path) -> tuple[dict, list[dict]]:
    """A recording's header line (``{"provenance": ..., "tree": ...}``, ``{}`` when it has none)
    and its ticks (:func:`read_recording`), from one read of the file."""
    lines = _recording_lines(path)
    if lines and _is_header(lines[0]):
        return lines[0], lines[1:]
    return {}, lines


def _is_header(line: dict) -> bool:
    return "tick" not in line and ("provenance" in line or "tree" in line)


def _recording_lines(path: str | Path) -> list[dict]:
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise UserError(f"{path}: cannot read the recording: {exc.strerror}") from None
    out = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise UserError(f"{path}:{i}: not a recording line: {exc.msg}") from None
    return out


class _Tree(py_trees.trees.BehaviourTree):
    """py_trees' tree without its walk over every node after each tick for ``full`` visitors
    when it has none: the runner's snapshot visitor sees only the nodes ticked, and the walk
    through every node of the mission would be paid on every tick."""

    def tick(self, pre_tick_handler=None, post_tick_handler=None) -> None:
        if any(visitor.full for visitor in self.visitors):
            super().tick(pre_tick_handler, post_tick_handler)
            return
        if pre_tick_handler is not None:
            pre_tick_handler(self)
        for handler in self.pre_tick_handlers:
            handler(self)
        for visitor in self.visitors:
            visitor.initialise()
        for node in self.root.tick():
            for visitor in self.visitors:
                node.visit(visitor)
        for visitor in self.visitors:
            visitor.finalise()
        for handler in self.post_tick_handlers:
            handler(self)
        if post_tick_handler is not None:
            post_tick_handler(self)
        self.count += 1


class MissionRunner:
    """Runs a behavior tree on a robot.

    Args:
        tree_root: Root of the tree (e.g. :func:`anticipate.trees.load_builtin` ``("mission")``).
        robot: The robot (any backend, or the scripted test world).
        config: Config; ``tree.tick_rate`` and ``safety.tick_stall_timeout`` are used here, and it
            is handed to every leaf.
        blackboard_init: Initial blackboard values by absolute key
            (:func:`anticipate.trees.mission_blackboard`). Earlier ``/mission/`` and ``/task/``
            values are cleared first.
        record_path: Write a JSON-lines recording of every tick here.
        record_header: The provenance record (:func:`anticipate.app.provenance.provenance`) the
            recording's first line holds as ``{"provenance": ..., "tree": ...}`` (without it the
            first line holds only the tree).
        on_event: Called with each progress line (``placed table_2 in slot T1 ...``).
    """

    def __init__(self, tree_root: py_trees.behaviour.Behaviour, robot: RobotInterface,
                 config: Config | None = None, blackboard_init: dict | None = None,
                 record_path: str | Path | None = None,
                 on_event: Callable[[str], None] | None = None,
                 record_header: dict | None = None):
        self.config = config or Config()
        self.robot = robot
        self.root = tree_root
        assign_ids(tree_root)
        self.on_event = on_event
        self.events: list[str] = []
        self._tick_events: list[str] = []  # the progress lines of the tick being recorded
        self.ticks = 0
        self.stalls = 0
        self._last_tick_time: float | None = None
        self._bb = py_trees.blackboard.Client(name="MissionRunner")
        for key in list(py_trees.blackboard.Blackboard.storage):
            if key.startswith(_OWNED_PREFIXES):
                py_trees.blackboard.Blackboard.unset(key)
        init: dict[str, Any] = {Keys.FAILURE: None, Keys.FAILURE_MESSAGE: None, Keys.EVENTS: [], Keys.PLACEMENTS: []}
        init.update(blackboard_init or {})
        for key, value in init.items():
            self._bb.register_key(key, access=py_trees.common.Access.WRITE)
            self._bb.set(key, value)
        for key in (Keys.FAILURE, Keys.FAILURE_MESSAGE, Keys.EVENTS, Keys.PLACEMENTS):
            self._bb.register_key(key, access=py_trees.common.Access.WRITE)
        self.tree = _Tree(tree_root)
        self.snapshot = py_trees.visitors.SnapshotVisitor()
        self.tree.add_visitor(self.snapshot)
        self.tree.add_pre_tick_handler(self._pre_tick)
        self.tree.add_post_tick_handler(self._post_tick)
        self.tree.setup(robot=robot, config=self.config)
        self._nodes = {node.id: node for node in tree_root.iterate()}
        self._record = None
        self._recorded: dict[str, str] = {}
        self._reload: dict | None = None
        if record_path is not None:
            path = Path(record_path)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._record = path.open("w")
            header: dict[str, Any] = {} if record_header is None else {"provenance": record_header}
            header["tree"] = tree_structure(tree_root)
            self._record.write(json.dumps(header) + "\n")
            py_trees.blackboard.Blackboard.enable_activity_stream(maximum_size=100000)

    # ---- tick handlers ------------------------------------------------------------------
    def _pre_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        now = self.robot.now()
        if self._last_tick_time is not None:
            gap = now - self._last_tick_time
            if gap > self.config.safety.tick_stall_timeout:
                self.robot.stop_base()
                self.stalls += 1
                self._event(f"tick stalled for {gap:.2f} s: base stopped")
        self._last_tick_time = now
        if self._record is not None and py_trees.blackboard.Blackboard.activity_stream is not None:
            py_trees.blackboard.Blackboard.activity_stream.clear()

    def _post_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        self.ticks += 1
        if _log.isEnabledFor(logging.DEBUG):
            tip = self.root.tip()
            _log.debug("tick %d t=%.2f %s: %s [%s]", self.ticks, self.robot.now(), self.root.status.value,
                       tip.name if tip else "-", tip.feedback_message if tip else "")
        events = self._get(Keys.EVENTS) or []
        if events:
            self._bb.set(Keys.EVENTS, [])
            for text in events:
                self._event(text)
        if self._record is not None:
            self._write_tick()

    def _get(self, key: str) -> Any:
        try:
            return self._bb.get(key)
        except KeyError:
            return None

    def _event(self, text: str) -> None:
        line = f"[{self.robot.now():7.1f} s] {text}"
        self.events.append(line)
        if self._record is not None:
            self._tick_events.append(text)
        if self.on_event is not None:
            self.on_event(line)

    def _write_tick(self) -> None:
        visited = self.snapshot.visited
        if any(node_id not in self._nodes for node_id in visited):  # the tree was changed
            self._nodes = {node.id: node for node in self.root.iterate()}
        # in the tree's order, by a flat walk (py_trees' nested iterate() per tick is dearer)
        nodes = [[node.name, node.status.value, node.feedback_message]
                 for node_id, node in self._nodes.items() if node_id in visited]
        changed = {}
        stream = py_trees.blackboard.Blackboard.activity_stream
        if stream is not None:
            writes = (py_trees.blackboard.ActivityType.WRITE.value,
                      py_trees.blackboard.ActivityType.INITIALISED.value)
            for item in stream.data:
                if item.activity_type in writes:
                    changed[item.key] = item.current_value
            stream.clear()
        diff = {}
        for key, value in changed.items():
            js = to_jsonable(value)
            text = json.dumps(js)
            if self._recorded.get(key) != text:
                self._recorded[key] = text
                diff[key] = js
        line: dict[str, Any] = {"tick": self.ticks, "time": round(self.robot.now(), 4),
                                "status": self.root.status.value, "nodes": nodes, "blackboard": diff}
        if self._reload is not None:
            line["reload"], self._reload = self._reload, None
        if self._tick_events:
            line["events"], self._tick_events = self._tick_events, []
        assert self._record is not None
        self._record.write(json.dumps(line) + "\n")

    def replace_tree(self, root: py_trees.behaviour.Behaviour, *, source: str | None = None) -> None:
        """Ticks ``root`` instead of the running tree from the next tick on (call it between ticks).

        The running tree is stopped (its actions cancelled) and shut down; ``root`` gets its ids
        (a node at an old node's path gets its id) and is set up. The blackboard stays (the layout
        left to fill, the placements); an event reports the swap, and the next tick line carries
        ``"reload": {"source": source, "tree": <its structure>}``. ``source``: the tree file.
        """
        self.root.stop(Status.INVALID)
        self.tree.shutdown()
        assign_ids(root)
        self.tree.root = root
        self.root = root
        self.tree.setup(robot=self.robot, config=self.config)
        self._nodes = {node.id: node for node in root.iterate()}
        if self._record is not None:
            self._reload = {"source": source, "tree": tree_structure(root)}
        if self.tree.tree_update_handler is not None:  # py_trees' hook for "the tree changed"
            self.tree.tree_update_handler()
        self._event(f"tree replaced by {root.name!r}" + (f" from {source}" if source else ""))

    # ---- running ------------------------------------------------------------------------
    def tick_once(self) -> Status:
        """One tick of the tree (no spin); returns the root's status."""
        self.tree.tick()
        return self.root.status

    def step(self, ticks: int = 1) -> Status:
        """``ticks`` times: one tick, then ``robot.spin`` one tick period (for tick-level tests)."""
        status = self.root.status
        for _ in range(ticks):
            status = self.tick_once()
            self.robot.spin(1.0 / self.config.tree.tick_rate)
        return status

    def tick_until(self, predicate: Callable[[], bool], max_ticks: int = 10000) -> int:
        """Steps until ``predicate()`` is true or the root is done; returns the ticks taken."""
        for n in range(1, max_ticks + 1):
            self.step()
            if predicate() or self.root.status in (Status.SUCCESS, Status.FAILURE):
                return n
        return max_ticks

    def result(self, sim_time: float = 0.0, wall_time: float = 0.0, timed_out: bool = False) -> RunResult:
        """The result for the tree's current status."""
        placements = list(self._get(Keys.PLACEMENTS) or [])
        guard = self.robot.separation_status()
        limited, stops = float(guard.limited_time), int(guard.stops)
        if self.root.status is Status.SUCCESS:
            return RunResult("success", None, self.ticks, sim_time, wall_time, placements, self.stalls,
                             separation_limited_s=limited, separation_stops=stops)
        if timed_out:
            return RunResult("timeout", f"the mission did not finish within {sim_time:.0f} s",
                             self.ticks, sim_time, wall_time, placements, self.stalls,
                             separation_limited_s=limited, separation_stops=stops)
        name = self._get(Keys.FAILURE) or "failure"
        message = self._get(Keys.FAILURE_MESSAGE) or f"{self.root.name} failed"
        return RunResult(str(name), str(message), self.ticks, sim_time, wall_time, placements, self.stalls,
                         separation_limited_s=limited, separation_stops=stops)

    def run(self, max_time: float, *, on_tick: Callable[[float], None] | None = None) -> RunResult:
        """Ticks until the root succeeds or fails, or ``max_time`` seconds of the robot's clock.

        The base is stopped at the end; a tree still running at the timeout is stopped (its
        actions cancelled).

        Args:
            max_time: Limit on the robot's clock since the start of the run, s.
            on_tick: Called after each tick with the robot's clock since the start of the run, s
                (e.g. :meth:`anticipate.app.progress.Progress.update`).
        """
        rate = self.config.tree.tick_rate
        if not (rate > 0 and math.isfinite(rate)):
            raise UserError(f"tree.tick_rate must be a positive number, got {rate!r}")
        period = 1.0 / rate
        t0, w0 = self.robot.now(), time.perf_counter()
        timed_out = False
        try:
            while True:
                status = self.tick_once()
                if on_tick is not None:
                    on_tick(self.robot.now() - t0)
                if status in (Status.SUCCESS, Status.FAILURE):
                    break
                if self.robot.now() - t0 >= max_time:
                    timed_out = True
                    self.root.stop(Status.INVALID)
                    break
                self.robot.spin(period)
        finally:
            self.robot.stop_base()
        result = self.result(self.robot.now() - t0, time.perf_counter() - w0, timed_out)
        self._event(f"mission ended: {result.status}" + (f" ({result.failure})" if result.failure else ""))
        return result

    def close(self) -> None:
        """Closes the recording."""
        if self._record is not None:
            self._record.close()
            self._record = None
            py_trees.blackboard.Blackboard.disable_activity_stream()

    def __enter__(self) -> MissionRunner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
