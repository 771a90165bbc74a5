"""``anticipate tree show|nodes|validate``: the mission trees and tree files.

- ``tree show NAME | --tree FILE [--format ascii|unicode|dot|svg|png|xml] [--out FILE]``: a
  built-in tree of :data:`anticipate.trees.TREES` (``mission``, ``table_task``, ``chair_task``,
  ``navigation``, ``corner_run``, ``carry_experiment``: the files of ``trees/xml/``; ``--baseline``
  for the one without anticipation) or a tree file: text in the terminal, DOT/SVG/PNG/XML to a
  file. SVG and PNG use Graphviz's ``dot`` when installed, else a matplotlib drawing of the
  indented tree. ``xml`` is the tree file format (BT.CPP v4, ``docs/trees.md``).
- ``tree nodes [--format xml|md] [--out FILE]``: the leaf palette, as a BT.CPP TreeNodesModel
  for an editor (Groot2) or as the Markdown of ``docs/trees.md``.
- ``tree validate FILE``: checks a tree file as every loader does; a problem prints as
  ``FILE:LINE: problem`` and exits with status 2.
- ``tree test [FILE] --script S.yaml``: ticks a tree (the file, or the script's built-in
  ``tree``) whose scripted leaves return the script's statuses and blackboard writes, without a
  simulator, and checks the script's expectations (:mod:`anticipate.testing.tree_script`); exit
  status 1 when one is not met, 2 for a bad file or script.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from anticipate.app.provenance import provenance, stamp_picture
from anticipate.errors import UserError

__all__ = ["add_parser", "run_show", "run_nodes", "run_validate", "run_test"]

_SHOW_FORMATS = ("ascii", "unicode", "dot", "svg", "png", "xml")


def add_parser(sub, name: str) -> None:
    p = sub.add_parser(name, help="show mission trees, export the leaf palette, validate tree files",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    show = actions.add_parser("show", help="render a tree (text, dot, svg, png, xml)")
    show.add_argument("name", nargs="?", default=None,
                      help="a built-in tree: mission, table_task, chair_task, navigation, corner_run, carry_experiment")
    show.add_argument("--tree", default=None, metavar="FILE", help="a tree file instead of a built-in tree")
    show.add_argument("--format", choices=_SHOW_FORMATS, default=None,
                      help="output format (default: unicode in the terminal, else from --out's suffix)")
    show.add_argument("--out", default=None, help="write to this file instead of the terminal")
    show.add_argument("--baseline", action="store_true",
                      help="the baseline without anticipation (touchscreen, no Alg. 1)")
    show.add_argument("--config", default=None, help="YAML file overriding parameters")
    show.set_defaults(func=run_show)
    nodes = actions.add_parser("nodes", help="the leaf palette as a TreeNodesModel (or Markdown)")
    nodes.add_argument("--format", choices=("xml", "md"), default="xml", help="xml (default) or md")
    nodes.add_argument("--out", default=None, help="write to this file instead of the terminal")
    nodes.set_defaults(func=run_nodes)
    validate = actions.add_parser("validate", help="check a tree file before anything ticks")
    validate.add_argument("file", help="the tree file (BT.CPP v4 XML)")
    validate.add_argument("--config", default=None, help="YAML file overriding parameters")
    validate.set_defaults(func=run_validate)
    test = actions.add_parser("test", help="tick a tree with scripted leaves and check expectations")
    test.add_argument("file", nargs="?", default=None, help="a tree file (default: the script's built-in tree)")
    test.add_argument("--script", required=True, help="the YAML script: scripted leaves and expectations")
    test.add_argument("--config", default=None, help="YAML file overriding parameters")
    test.set_defaults(func=run_test)


def _write(text: str, out: str | None) -> None:
    if out is None:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        return
    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text)
    except OSError as exc:
        raise UserError(f"{out}: cannot write: {exc.strerror}") from None
    print(f"wrote {out}")


def run_show(args) -> int:
    # Local imports: the CLI imports every command to build its parser; trees load py_trees and the leaves.
    from anticipate.config import load_config
    from anticipate.trees import load_builtin
    from anticipate.trees.render import tree_dot, tree_text, write_tree
    from anticipate.trees.xml_reader import load_tree
    from anticipate.trees.xml_writer import tree_to_xml

    if (args.name is None) == (args.tree is None):
        raise UserError("give a tree NAME or --tree FILE (one of them)")
    if args.tree is not None and args.baseline:
        raise UserError("--baseline chooses a built-in tree; a tree file is shown as it is")
    config = load_config(args.config)
    if args.tree is not None:
        root = load_tree(args.tree, config=config)
        tree_id = re.sub(r"\W", "_", Path(args.tree).stem) or "MainTree"
    else:
        root = load_builtin(args.name, config, anticipation=not args.baseline)
        tree_id = args.name
    fmt = args.format
    if fmt is None and args.out is not None and Path(args.out).suffix.lower() == ".xml":
        fmt = "xml"
    if fmt == "xml":
        _write(tree_to_xml(root, tree_id), args.out)
        return 0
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
                                       extra={"tree": args.name or args.tree, "baseline": args.baseline}))
    print(f"wrote {args.out}" + (f" (drawn with {how})" if how != "text" else ""))
    return 0


def run_nodes(args) -> int:
    # Local imports: the CLI imports every command to build its parser; trees load py_trees and the leaves.
    from anticipate.trees.palette_doc import palette_markdown
    from anticipate.trees.xml_writer import palette_to_xml

    _write(palette_to_xml() if args.format == "xml" else palette_markdown(), args.out)
    return 0


def run_validate(args) -> int:
    # Local imports: the CLI imports every command to build its parser; trees load py_trees and the leaves.
    from anticipate.config import load_config
    from anticipate.trees.xml_reader import load_tree

    root = load_tree(args.file, config=load_config(args.config))
    count = sum(1 for _ in root.iterate())
    print(f"{args.file}: valid ({count} nodes, root {root.name!r})")
    return 0


def run_test(args) -> int:
    # Local imports: the CLI imports every command to build its parser; trees load py_trees and the leaves.
    from anticipate.config import load_config
    from anticipate.testing.tree_script import load_tree_script, run_tree_script
    from anticipate.trees.xml_reader import load_tree

    config = load_config(args.config)
    script = load_tree_script(args.script)
    root = load_tree(args.file, config=config) if args.file is not None else None
    result = run_tree_script(script, root, config, source=args.script)
    where = args.file or f"tree {script.tree}"
    if result.failures:
        for line in result.failures:
            print(f"{args.script}: {line}", file=sys.stderr)
        print(f"{where}: {len(result.failures)} expectation(s) not met in {result.ticks} ticks", file=sys.stderr)
        return 1
    print(f"{where}: {len(script.expect)} expectation(s) met in {result.ticks} ticks (root {result.root_status})")
    return 0
