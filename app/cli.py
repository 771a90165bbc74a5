"""The ``anticipate`` console script.

Each subcommand lives in :mod:`anticipate.app.commands` as a module with ``add_parser(subparsers)``
and ``run(args) -> int``; they are imported only when used so that ``anticipate tree show`` does
not pay for PyBullet or rclpy. Every command reads and validates all its input files (config,
scenario, layout, ROS 2 config) and options before anything runs. Errors the user can fix
(:class:`anticipate.errors.UserError`, among them every
:class:`~anticipate.errors.ValidationError`) print one line and exit with status 2, without a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from anticipate.errors import UserError

__all__ = ["main", "COMMANDS"]

#: Subcommand name -> module under ``anticipate.app.commands``.
COMMANDS: dict[str, str] = {
    "demo": "demo",
    "bench": "bench",
    "tree": "tree",
    "run": "run",
    "sim-bridge": "sim_bridge",
    "snapshot": "snapshot",
    "replay": "replay",
    "scenario": "scenario",
    "view": "view",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="anticipate",
        description="Behavior-tree furniture arrangement with a person, anticipating human behavior.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module in COMMANDS.items():
        try:
            mod = importlib.import_module(f"anticipate.app.commands.{module}")
        except ModuleNotFoundError as exc:
            if exc.name == f"anticipate.app.commands.{module}":
                continue
            raise
        mod.add_parser(sub, name)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        message = " ".join(str(err).split())  # one line, whatever the message holds
        print(f"anticipate {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`anticipate ... | head`): stop quietly, as a filter does;
        # stdout is pointed at devnull so the interpreter's final flush does not fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
