"""``anticipate bench nav|carry|perception|perf [--runs N] [--out F.json]``: the experiments of SPEC
section 9 and the performance figures; each prints a table and writes JSON with a flat ``metrics``
object (SPEC section 10).

Each experiment is a module ``anticipate.bench.<name>`` with ``run(args) -> dict`` returning the
document that :func:`anticipate.bench.common.write_bench_json` wrote.
"""

from __future__ import annotations

import argparse
import importlib

from anticipate.errors import UserError

KINDS = ("nav", "carry", "perception", "perf")


def add_parser(sub, name: str) -> None:
    p = sub.add_parser(name, help="run an experiment or the performance benchmarks",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("kind", choices=KINDS, help="which experiment")
    p.add_argument("--runs", type=int, default=None, help="runs per condition (default: the experiment's own)")
    p.add_argument("--out", default=None, help="write the JSON here (default: bench_<kind>.json)")
    p.add_argument("--scenario", default=None, help="scenario name or YAML file (default: the experiment's own)")
    p.add_argument("--config", default=None, help="YAML file overriding parameters")
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.runs is not None and args.runs < 1:
        raise UserError(f"--runs: must be at least 1, got {args.runs}")
    if args.out is None:
        args.out = f"bench_{args.kind}.json"
    try:
        module = importlib.import_module(f"anticipate.bench.{args.kind}")
    except ModuleNotFoundError as exc:
        if exc.name == f"anticipate.bench.{args.kind}":
            raise UserError(f"bench {args.kind}: not available in this build") from None
        raise
    module.run(args)
    print(f"wrote {args.out}")
    return 0
