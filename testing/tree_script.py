"""Tree tests without a simulator: leaves that return scripted statuses, and expectations per tick.

A tree test ticks a real tree (the composites, decorators and the leaves left as they are run
their own logic against the scripted world, :class:`~anticipate.testing.scripted.ScriptedRobot`)
whose scripted leaves, chosen by name or by class name (their ID in tree files), return given
statuses and write given blackboard values, tick by tick, and checks what the test expects: the
statuses of nodes, blackboard values and the order in which nodes ran, at given ticks. A script is
a YAML file (``anticipate tree test``) or the same mapping in Python (:func:`run_tree_script`)::

    tree: mission            # a built-in tree (or the file given to `anticipate tree test`)
    ticks: 40
    leaves:
      Navigate to the pickup pose: [RUNNING, RUNNING, FAILURE]   # the last status repeats
      MoveArmsHome:
        statuses: [SUCCESS]
        writes: [{tick: 1, key: /mission/failure, value: null}]
    expect:
      - tick: 3
        status: {Table task attempts: RUNNING}
        blackboard: {/mission/failure: no_progress}
      - tick: 5
        ran: [Mission, Safety guard, Arrange layout]              # these ran, in this order
        not_ran: [Then chairs]

Tick ``n`` is the n-th tick (1-based); expectations are checked right after it. A node's status
is the one it had after that tick (py_trees keeps the last status of a node that did not run).
``ran`` lists nodes that ran in that tick, in the order they ran (others may run between them).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from anticipate.app.runner import MissionRunner, to_jsonable
from anticipate.config import Config
from anticipate.errors import ValidationError
from anticipate.testing.scripted import ScriptedRobot, lab_world
from anticipate.trees import TREES, load_builtin
from anticipate.validation import REQUIRED, Invalid, Rule, bounded, choice, from_mapping, mapping_of, ruled, sequence
from anticipate.yaml_reader import load_yaml_mapping

__all__ = [
    "TreeScriptError",
    "LeafScript",
    "BlackboardWrite",
    "Expectation",
    "TreeScript",
    "TreeTestFailure",
    "TreeTestResult",
    "load_tree_script",
    "tree_script_from_mapping",
    "run_tree_script",
]

STATUSES: tuple[str, ...] = ("SUCCESS", "FAILURE", "RUNNING")
MAX_TICKS = 100_000
"""Most ticks of one tree test."""


class TreeScriptError(ValidationError):
    """A bad tree-test script: ``file: dotted.key: problem``."""


class TreeTestFailure(AssertionError):
    """What a tree test expected did not happen (each line one unmet expectation)."""


@dataclass
class BlackboardWrite:
    """A value a scripted leaf writes when it is ticked in a given tick."""

    tick: int = bounded(REQUIRED, 1, MAX_TICKS)
    """The tick (1-based)."""
    key: str = ruled(REQUIRED, Rule())
    """The blackboard key (absolute, e.g. ``/task/object_id``)."""
    value: Any = None
    """The value written."""


@dataclass
class LeafScript:
    """What a scripted leaf does: its status each time it is ticked, and the values it writes."""

    statuses: list[str] = sequence(["SUCCESS"], min_items=1, max_items=MAX_TICKS, item=Rule(options=STATUSES))
    """The status of its 1st, 2nd... tick; the last one repeats."""
    writes: list[BlackboardWrite] = sequence([], max_items=1000)
    """Blackboard values it writes, by tick of the tree."""


@dataclass
class Expectation:
    """What must hold right after a tick."""

    tick: int = bounded(1, 1, MAX_TICKS)
    """The tick (1-based)."""
    status: dict[str, str] = mapping_of({}, max_items=500, item=Rule(options=(*STATUSES, "INVALID")))
    """Node name -> its status after the tick."""
    blackboard: dict[str, Any] = mapping_of({}, max_items=500)
    """Key -> its value after the tick (compared as JSON-like values)."""
    ran: list[str] = sequence([], max_items=500)
    """Node names that ran in the tick, in this order (others may run between them)."""
    not_ran: list[str] = sequence([], max_items=500)
    """Node names that did not run in the tick."""


@dataclass
class TreeScript:
    """A tree test."""

    tree: str | None = choice(None, tuple(TREES))
    """A built-in tree by name (``anticipate tree test FILE`` gives a file instead)."""
    anticipation: bool = True
    """The tree with anticipation (False: the baseline)."""
    ticks: int = bounded(20, 1, MAX_TICKS)
    """Ticks to run (fewer when the root ends first)."""
    world: str = choice("lab", ("lab", "empty"))
    """The scripted world the unscripted parts act in: ``lab`` (a table, a chair, their slots and
    pickup areas, a person; the mission's blackboard) or ``empty`` (the robot alone)."""
    blackboard: dict[str, Any] = mapping_of({}, max_items=500)
    """Initial blackboard values by absolute key (on top of the world's)."""
    leaves: dict[str, LeafScript] = mapping_of({}, max_items=500)
    """Scripted leaves by name or by class name (their ID in tree files)."""
    unscripted: str = choice("real", ("real", "SUCCESS", "FAILURE", "RUNNING"))
    """What the other leaves do: their own logic against the scripted world (``real``) or
    return this status every tick."""
    real: list[str] = sequence([], max_items=500)
    """Leaves (by name or class name) that keep their own logic whatever ``unscripted`` says."""
    stale_state: list[int] = sequence([], max_items=2, item=Rule(low=1, high=MAX_TICKS))
    """``[first, last]`` ticks during which the robot's state stops updating (stale), as when
    its localization or the network drops out (empty: never)."""
    expect: list[Expectation] = sequence([], max_items=10_000)
    """The expectations, by tick."""

    def validate(self) -> None:
        if len(self.stale_state) not in (0, 2) or (self.stale_state and self.stale_state[0] > self.stale_state[1]):
            raise Invalid("stale_state", f"expected [first, last] ticks, got {self.stale_state}")


def tree_script_from_mapping(data: Mapping[str, Any], source: str = "<tree script>") -> TreeScript:
    """A :class:`TreeScript` from a mapping; a leaf given as a list is its ``statuses``.

    Raises:
        TreeScriptError: One line naming ``source``, the dotted key and the problem.
    """
    data = dict(data)
    leaves = data.get("leaves")
    if isinstance(leaves, Mapping):
        data["leaves"] = {k: ({"statuses": v} if isinstance(v, list) else v) for k, v in leaves.items()}
    return from_mapping(TreeScript, data, source=source, error=TreeScriptError)


def load_tree_script(path: str | Path) -> TreeScript:
    """Reads and validates a tree-test script file."""
    return tree_script_from_mapping(load_yaml_mapping(path, error=TreeScriptError), str(path))


@dataclass
class TreeTestResult:
    """What a tree test saw.

    Attributes:
        ticks: Ticks run.
        root_status: The root's status at the end.
        failures: Unmet expectations, one line each (empty: the test passed).
        ran: Per tick, the names of the nodes that ran, in order.
    """

    ticks: int
    root_status: str
    failures: list[str] = field(default_factory=list)
    ran: list[list[str]] = field(default_factory=list)

    def check(self) -> None:
        """Raises :class:`TreeTestFailure` listing the unmet expectations."""
        if self.failures:
            raise TreeTestFailure("\n".join(self.failures))


def _script_leaf(node: py_trees.behaviour.Behaviour, script: LeafScript, tick: Callable[[], int]) -> None:
    calls = {"n": 0}
    client = py_trees.blackboard.Client(name=f"{node.name} (scripted)")
    for w in script.writes:
        client.register_key(w.key, access=py_trees.common.Access.WRITE)

    def update() -> Status:
        calls["n"] += 1
        now = tick()
        for w in script.writes:
            if w.tick == now:
                client.set(w.key, w.value, overwrite=True)
        return Status[script.statuses[min(calls["n"], len(script.statuses)) - 1]]

    # scripted in place (instance attributes shadow the methods): the tree keeps its node
    vars(node).update(setup=lambda **kwargs: None, initialise=lambda: None, update=update,
                      terminate=lambda new_status: None)


def _fixed_leaf(node: py_trees.behaviour.Behaviour, status: Status) -> None:
    vars(node).update(setup=lambda **kwargs: None, initialise=lambda: None, update=lambda: status,
                      terminate=lambda new_status: None)


def run_tree_script(script: TreeScript, root: py_trees.behaviour.Behaviour | None = None,
                    config: Config | None = None, source: str = "<tree script>") -> TreeTestResult:
    """Ticks ``root`` (default: the script's built-in tree) with its scripted leaves and checks
    the expectations.

    Args:
        script: The test.
        root: The tree (e.g. read from a file); None builds ``script.tree``.
        config: The config the tree and the scripted world use.
        source: How messages name the script.

    Raises:
        TreeScriptError: The script names a leaf the tree does not have, or no tree.
    """
    config = config or Config()
    if root is None:
        if script.tree is None:
            raise TreeScriptError(f"{source}: tree: no tree given (a built-in name, or a file on the command line)")
        root = load_builtin(script.tree, config, anticipation=script.anticipation)
    nodes = _preorder(root)
    leaves = [n for n in nodes if not n.children and not isinstance(n, py_trees.decorators.Decorator)]
    chosen: dict[int, LeafScript] = {}
    for key, leaf_script in script.leaves.items():
        matched = [n for n in leaves if key in (n.name, type(n).__name__)]
        if not matched:
            raise TreeScriptError(f"{source}: leaves.{key}: no leaf of that name or class in the tree")
        for n in matched:
            chosen[id(n)] = leaf_script
    for key in script.real:
        if not any(key in (n.name, type(n).__name__) for n in leaves):
            raise TreeScriptError(f"{source}: real: no leaf {key!r} in the tree")
    state = {"tick": 0}
    for n in leaves:
        if n.name in script.real or type(n).__name__ in script.real:
            continue
        if id(n) in chosen:
            _script_leaf(n, chosen[id(n)], lambda: state["tick"])
        elif script.unscripted != "real":
            _fixed_leaf(n, Status[script.unscripted])
    if script.world == "lab":
        robot, blackboard = lab_world(config)
    else:
        robot, blackboard = ScriptedRobot(config), {}
    blackboard = {**blackboard, **script.blackboard}
    expectations: dict[int, list[Expectation]] = {}
    for e in script.expect:
        expectations.setdefault(e.tick, []).append(e)
    result = TreeTestResult(0, Status.INVALID.value)
    with MissionRunner(root, robot, config, blackboard, on_event=lambda line: None) as runner:
        for tick in range(1, script.ticks + 1):
            state["tick"] = tick
            if script.stale_state:
                robot.freeze_state(script.stale_state[0] <= tick <= script.stale_state[1])
            status = runner.tick_once()
            ran = [n.name for n in nodes if n.id in runner.snapshot.visited]
            result.ran.append(ran)
            result.ticks, result.root_status = tick, status.value
            for e in expectations.get(tick, []):
                result.failures += _unmet(e, nodes, ran)
            if status in (Status.SUCCESS, Status.FAILURE):
                break
            robot.spin(1.0 / config.tree.tick_rate)
    for tick in sorted(t for t in expectations if t > result.ticks):
        result.failures.append(f"tick {tick}: never reached (the tree ended {result.root_status} "
                               f"at tick {result.ticks})")
    return result


def _preorder(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """The nodes in the order a tick reaches them: each parent before its children (py_trees'
    ``iterate`` gives children first)."""
    out, stack = [], [root]
    while stack:
        node = stack.pop()
        out.append(node)
        stack.extend(reversed(node.children))
    return out


def _unmet(e: Expectation, nodes: Sequence[py_trees.behaviour.Behaviour], ran: list[str]) -> list[str]:
    out = []
    for name, expected in e.status.items():
        found = [n for n in nodes if n.name == name]
        if not found:
            out.append(f"tick {e.tick}: status.{name}: no node of that name")
        elif all(n.status.value != expected for n in found):
            out.append(f"tick {e.tick}: status.{name}: expected {expected}, got "
                       f"{', '.join(n.status.value for n in found)}")
    storage = py_trees.blackboard.Blackboard.storage
    for key, expected in e.blackboard.items():
        if key not in storage:
            out.append(f"tick {e.tick}: blackboard.{key}: not set (expected {expected!r})")
        elif (actual := to_jsonable(storage[key])) != expected:  # as the tick recording shows it
            out.append(f"tick {e.tick}: blackboard.{key}: expected {expected!r}, got {actual!r}")
    for name in e.not_ran:
        if name in ran:
            out.append(f"tick {e.tick}: not_ran: {name!r} ran")
    position = 0
    for name in e.ran:
        try:
            position = ran.index(name, position) + 1
        except ValueError:
            out.append(f"tick {e.tick}: ran: {name!r} did not run after {e.ran[:e.ran.index(name)]!r} "
                       f"(ran: {', '.join(ran)})")
            break
    return out
