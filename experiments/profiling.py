"""Tick cost of the mission tree itself, without leaf work (budget: 0.5 ms median)."""

from __future__ import annotations

import statistics
import time

import py_trees
from py_trees.common import Status

from anticipate.config import Config
from anticipate.trees.builtin import load_builtin

__all__ = ["bench_tick"]


def _hollow_leaves(root: py_trees.behaviour.Behaviour, running: tuple[str, ...]) -> int:
    """Replaces every leaf's lifecycle by a no-op that returns a fixed status at once.

    Leaves named in ``running`` stay RUNNING, ``Layout empty?`` answers FAILURE (slots are left),
    every other leaf SUCCESS, so the steady state is the mission mid-carry: the longest active path.
    """
    count = 0
    for node in root.iterate():
        if node.children:
            continue
        if node.name in running:
            status = Status.RUNNING
        elif node.name == "Layout empty?":
            status = Status.FAILURE
        else:
            status = Status.SUCCESS
        # hollowed in place (instance attributes shadow the methods): the node stays where the
        # tree holds it, its work replaced
        vars(node).update(initialise=lambda: None, update=lambda status=status: status,
                          terminate=lambda new_status: None)
        count += 1
    return count


def bench_tick(ticks: int = 2000, config: Config | None = None, anticipation: bool = True) -> float:
    """Median wall time of one tick of the mission tree without leaf work, ms.

    The mission tree is the built-in ``mission`` (:func:`anticipate.trees.builtin.load_builtin`), its leaves
    hollowed (each returns its status at once, see :func:`_hollow_leaves`) and held mid-carry, so a
    tick is the framework's traversal of the active path: the Parallel with Alg. 1's leaf, the
    guard, the layout selector, the next-slot selector, the table task's sequence down to the
    carry leaf, plus py_trees' tick bookkeeping (visitors, handlers).

    Args:
        ticks: Ticks to time (after 20 warm-up ticks).
        config: Config the tree is loaded with.
        anticipation: Which mission variant.
    """
    root = load_builtin("mission", config or Config(), anticipation=anticipation)
    _hollow_leaves(root, ("Project predicted persons", "Carry compliantly"))
    guard = next(n for n in root.iterate() if n.name == "Safety guard")
    # the guard's own check reads the robot: not leaf work, and there is no robot here
    vars(guard)["_stale_for"] = lambda: 0.0
    tree = py_trees.trees.BehaviourTree(root)
    for _ in range(20):
        tree.tick()
    times = []
    for _ in range(max(1, int(ticks))):
        t0 = time.perf_counter()
        tree.tick()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


if __name__ == "__main__":  # pragma: no cover
    print(f"mission tick without leaf work: {bench_tick():.3f} ms median")
