"""``anticipate bench nav|carry|perception|faults|perf [--runs N] [--out F.json]``: the experiments
(navigation past a person, carrying with a co-carrier, perception, injected faults) and the
performance figures; each prints a table and writes JSON with a flat ``metrics`` object.

The ``--config`` and ``--scenario`` files and the options are validated before any experiment
starts (an experiment reads them again with its own defaults).

Each experiment is a module ``anticipate.experiments.<name>`` with ``run(args) -> dict`` returning the
document that :func:`anticipate.experiments.common.write_bench_json` wrote. ``nav``, ``carry``,
``perception`` and ``faults`` run their runs with the experiment runner
(:mod:`anticipate.experiments.runner`): every finished run is appended to ``<out>.runs.jsonl`` (``bench_nav.json`` ->
``bench_nav.runs.jsonl``), ``--resume`` skips the runs already there, ``--runs-subset K/N`` runs
every N-th, ``--executor ray`` runs each as a Ray task. SIGINT or SIGTERM stops the workers and
keeps the finished runs; the exit status is then 128 + the signal's number. ``perf`` times each
part alone in this process and takes none of these options (``--seconds S`` or ``--quick``
shortens its lab runs). ``faults --list-faults`` prints the
fault table (each kind, its expected outcome and scenarios) and runs nothing; ``--runs`` of
``faults`` is the bench's total, spread over the kinds in turn.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from anticipate.errors import UserError
from anticipate.experiments.runner import BenchInterrupted, add_runner_arguments
from anticipate.experiments.runs import parse_subset

__all__ = ["KINDS", "MAX_RUNS", "add_parser", "run"]

KINDS = ("nav", "carry", "perception", "faults", "perf")


def add_parser(sub, name: str) -> None:
    p = sub.add_parser(name, help="run an experiment or the performance benchmarks",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=KINDS, help="which experiment")
    p.add_argument("--runs", type=int, default=None,
                   help="runs per condition, for faults in all (default: the experiment's own)")
    p.add_argument("--out", default=None, help="write the JSON here (default: bench_<kind>.json)")
    p.add_argument("--scenario", default=None, help="scenario name or YAML file (default: the experiment's own)")
    p.add_argument("--config", default=None, help="YAML file overriding parameters")
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--list-faults", action="store_true",
                   help="faults: print the fault table (kinds, expected outcomes, scenarios) and exit")
    p.add_argument("--seconds", type=float, default=None,
                   help="perf: simulated seconds of the mission and idle runs (default: 120)")
    p.add_argument("--quick", action="store_true", help="perf: shorter runs (20 simulated s)")
    add_runner_arguments(p)
    p.set_defaults(func=run)


MAX_RUNS = 1000
"""Most runs per condition of one bench."""


def run(args) -> int:
    from anticipate.config import load_config
    from anticipate.scenario import MAX_SEED, load_scenario
    from anticipate.validation import check_number

    if args.runs is not None:
        check_number(args.runs, 1, MAX_RUNS, where="--runs")
    check_number(args.seed, 0, MAX_SEED, where="--seed")
    load_config(args.config)
    if args.scenario is not None:
        load_scenario(args.scenario)
    parse_subset(args.runs_subset)
    if args.workers is not None:
        check_number(args.workers, 1, 1024, where="--workers")
    if args.kind == "perf" and (args.resume or args.runs_subset or args.executor != "local" or args.workers):
        raise UserError("bench perf: times each part alone in this process; --resume, --runs-subset, "
                        "--executor and --workers do not apply")
    if args.list_faults and args.kind != "faults":
        raise UserError("--list-faults: goes with bench faults")
    if (args.seconds is not None or args.quick) and args.kind != "perf":
        raise UserError("--seconds, --quick: go with bench perf")
    if args.seconds is not None:
        check_number(args.seconds, 1.0, 3600.0, where="--seconds", unit="s")
    if args.out is None:
        args.out = f"bench_{args.kind}.json"
    try:
        module = importlib.import_module(f"anticipate.experiments.{args.kind}")
    except ModuleNotFoundError as exc:
        if exc.name == f"anticipate.experiments.{args.kind}":
            raise UserError(f"bench {args.kind}: not available in this build") from None
        raise
    try:
        module.run(args)
    except BenchInterrupted as exc:
        print(f"anticipate bench: {exc}", file=sys.stderr)
        return exc.exit_status
    if args.list_faults:
        return 0
    print(f"wrote {args.out}")
    return 0
