"""``anticipate replay RUN [--tick N | --at T | --node NAME | --failures] [--ascii]``.

Reads a tick recording (``RUN/ticks.jsonl`` of a run directory, or the file itself) and prints,
without a simulator:

* ``--tick N`` / ``--at T`` (default: the last tick): the tree as ``anticipate tree show`` draws
  it with every node's status and feedback at the end of tick N (or of the last tick at or
  before T seconds of the robot's clock), ``*`` before the nodes that ran in that tick, then the
  blackboard as it was;
* ``--node NAME``: the status changes of every node named NAME (else whose name contains it),
  each under its path from the root;
* ``--failures``: every tick where a node went FAILURE, with the path from the root down to the
  node where the failure started, and every value ``/mission/failure`` was set to.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parser", "run"]


def add_parser(sub, name: str) -> None:
    p = sub.add_parser(name, help="replay a tick recording (tree state, node timelines, failures)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a run directory (its ticks.jsonl) or a tick recording")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--tick", type=int, default=None, help="the tree after tick N (from 1)")
    what.add_argument("--at", type=float, default=None, metavar="T",
                      help="the tree after the last tick at or before T s of the robot's clock")
    what.add_argument("--node", default=None, metavar="NAME", help="the timeline of the node(s) named NAME")
    what.add_argument("--failures", action="store_true", help="every failure with its path from the root")
    p.add_argument("--ascii", action="store_true", help="ASCII symbols instead of unicode")
    p.set_defaults(func=run)


def run(args) -> int:
    # Local imports: the CLI imports every command module to build its parser.
    import py_trees

    from anticipate.app.replay import failures_text, load_recording, node_timelines, render_state, state_at

    rec = load_recording(args.run)
    if args.node is not None:
        text = node_timelines(rec, args.node)
    elif args.failures:
        text = failures_text(rec)
    else:
        rec.require_tree("--tick/--at")
        state = state_at(rec, tick=args.tick, at=args.at)
        symbols = py_trees.display.ascii_symbols if args.ascii else None
        text = render_state(rec, state, symbols)
        try:
            sys.stdout.write(text + "\n")
        except UnicodeEncodeError:
            sys.stdout.write(render_state(rec, state, py_trees.display.ascii_symbols) + "\n")
        return 0
    sys.stdout.write(text + "\n")
    return 0
