"""``anticipate tree show NAME [--format ascii|unicode|dot|svg|png] [--out FILE]``.

Shows a mission tree of :data:`anticipate.trees.TREES` (``mission``, ``table_task``,
``chair_task``, ``navigation``): text in the terminal, DOT/SVG/PNG to a file. SVG and PNG use
Graphviz's ``dot`` when installed, else a matplotlib drawing of the indented tree.
"""

from __future__ import annotations

import argparse
import sys

from anticipate.app.provenance import provenance, stamp_picture
from anticipate.errors import UserError

__all__ = ["add_parser", "run"]


def add_parser(sub, name: str) -> None:
    p = sub.add_parser(name, help="show a mission tree", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    show = actions.add_parser("show", help="render a tree (text, dot, svg, png)")
    show.add_argument("name", help="mission, table_task, chair_task or navigation")
    show.add_argument("--format", choices=("ascii", "unicode", "dot", "svg", "png"), default=None,
                      help="output format (default: unicode in the terminal, else from --out's suffix)")
    show.add_argument("--out", default=None, help="write to this file instead of the terminal")
    show.add_argument("--baseline", action="store_true",
                      help="the baseline without anticipation (touchscreen, no Alg. 1)")
    show.add_argument("--config", default=None, help="YAML file overriding parameters")
    p.set_defaults(func=run)
    show.set_defaults(func=run)


def run(args) -> int:
    from anticipate.config import load_config
    from anticipate.trees import TREES
    from anticipate.trees.render import tree_dot, tree_text, write_tree

    if args.name not in TREES:
        raise UserError(f"unknown tree {args.name!r} (known: {', '.join(TREES)})")
    config = load_config(args.config)
    root = TREES[args.name](config, anticipation=not args.baseline)
    fmt = args.format
    if args.out is None:
        fmt = fmt or "unicode"
        if fmt in ("svg", "png"):
            raise UserError(f"--format {fmt} needs --out FILE")
        text = tree_dot(root) if fmt == "dot" else tree_text(root, fmt)
        try:
            sys.stdout.write(text if text.endswith("\n") else text + "\n")
        except UnicodeEncodeError:
            sys.stdout.write(tree_text(root, "ascii") + "\n")
        return 0
    how = write_tree(root, args.out, fmt)
    stamp_picture(args.out, provenance("anticipate.picture", config=config,
                                       extra={"tree": args.name, "baseline": args.baseline}))
    print(f"wrote {args.out}" + (f" (drawn with {how})" if how != "text" else ""))
    return 0
