"""Rendering of mission trees: ascii/unicode text, Graphviz DOT, and SVG/PNG figures.

SVG/PNG use Graphviz's ``dot`` program when it is installed; without it they are drawn with
matplotlib as an indented tree (the same reading order as the text view), so a figure can always
be written.
"""

from __future__ import annotations

import shutil
import subprocess
import uuid
from pathlib import Path

import py_trees

from anticipate.errors import UserError

__all__ = ["FORMATS", "tree_text", "tree_dot", "write_tree", "node_kind"]

FORMATS = ("ascii", "unicode", "dot", "svg", "png")

_KIND_STYLE = {
    "Sequence": ("box", "orange", "->"),
    "Selector": ("octagon", "cyan", "?"),
    "Parallel": ("parallelogram", "gold", "=>"),
    "Decorator": ("ellipse", "ghostwhite", "@"),
    "Behaviour": ("ellipse", "lightgray", ""),
}


def node_kind(node: py_trees.behaviour.Behaviour) -> str:
    """``Sequence``, ``Selector``, ``Parallel``, ``Decorator`` or ``Behaviour`` (a leaf)."""
    for cls, kind in ((py_trees.composites.Sequence, "Sequence"),
                      (py_trees.composites.Selector, "Selector"),
                      (py_trees.composites.Parallel, "Parallel"),
                      (py_trees.decorators.Decorator, "Decorator")):
        if isinstance(node, cls):
            return kind
    return "Behaviour"


def tree_text(root: py_trees.behaviour.Behaviour, fmt: str = "ascii") -> str:
    """The tree as text (``ascii`` or ``unicode``)."""
    if fmt == "unicode":
        return py_trees.display.unicode_tree(root)
    return py_trees.display.ascii_tree(root)


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def tree_dot(root: py_trees.behaviour.Behaviour) -> str:
    """Graphviz DOT text of the tree (py_trees' own through pydot when available)."""
    try:
        return py_trees.display.dot_tree(root).to_string()
    except ImportError:
        pass
    lines = [f"digraph {_quote(root.name)} {{", "  graph [ordering=out];",
             '  node [fontname="times-roman", style=filled];']
    ids: dict[uuid.UUID, str] = {}
    for i, node in enumerate(root.iterate(direct_descendants=False)):
        ids[node.id] = f"n{i}"
    for node in root.iterate():
        shape, colour, _ = _KIND_STYLE[node_kind(node)]
        lines.append(f"  {ids[node.id]} [label={_quote(node.name)}, shape={shape}, fillcolor={colour}];")
        for child in node.children:
            lines.append(f"  {ids[node.id]} -> {ids[child.id]};")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _draw_with_matplotlib(root: py_trees.behaviour.Behaviour, path: Path, fmt: str) -> None:
    # Local import: matplotlib is heavy and only this fallback needs it.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows: list[tuple[int, py_trees.behaviour.Behaviour]] = []

    def walk(node: py_trees.behaviour.Behaviour, depth: int) -> None:
        rows.append((depth, node))
        for child in node.children:
            walk(child, depth + 1)

    walk(root, 0)
    depth_max = max(d for d, _ in rows)
    fig_h = max(2.0, 0.24 * len(rows) + 0.4)
    fig_w = max(4.0, 1.9 + 0.45 * depth_max + 0.09 * max(len(n.name) for _, n in rows))
    fig, ax = plt.subplots(figsize=(fig_w, fig_h))
    ax.set_xlim(0, fig_w)
    ax.set_ylim(-len(rows), 1)
    ax.axis("off")
    ypos: dict[uuid.UUID, tuple[float, float]] = {}
    for i, (depth, node) in enumerate(rows):
        y = -i
        x = 0.2 + 0.45 * depth
        ypos[node.id] = (x, y)
        _, colour, mark = _KIND_STYLE[node_kind(node)]
        label = f"{mark} {node.name}" if mark else node.name
        ax.text(x, y, label, va="center", ha="left", fontsize=8, family="monospace",
                bbox=dict(boxstyle="round,pad=0.2", fc=colour, ec="0.4", lw=0.5))
        if node.parent is not None and node.parent.id in ypos:
            px, py = ypos[node.parent.id]
            ax.plot([px + 0.1, px + 0.1, x], [py - 0.3, y, y], color="0.5", lw=0.6, zorder=0)
    fig.tight_layout()
    fig.savefig(path, format=fmt, dpi=110)
    plt.close(fig)


def write_tree(root: py_trees.behaviour.Behaviour, path: str | Path, fmt: str | None = None) -> str:
    """Writes the tree to ``path`` in ``fmt`` (default: from the file's suffix).

    Returns:
        How it was rendered (``graphviz``, ``matplotlib``, ``text``), for the user.
    """
    path = Path(path)
    fmt = fmt or path.suffix.lstrip(".").lower() or "ascii"
    if fmt == "txt":
        fmt = "unicode"
    if fmt not in FORMATS:
        raise UserError(f"--format: unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if fmt in ("ascii", "unicode"):
            path.write_text(tree_text(root, fmt) + "\n")
            return "text"
        dot_text = tree_dot(root)
        if fmt == "dot":
            path.write_text(dot_text)
            return "text"
        dot = shutil.which("dot")
        if dot is not None:
            proc = subprocess.run([dot, f"-T{fmt}", "-o", str(path)], input=dot_text.encode(),
                                  capture_output=True, timeout=60)
            if proc.returncode == 0:
                return "graphviz"
        _draw_with_matplotlib(root, path, fmt)
        return "matplotlib"
    except OSError as exc:
        raise UserError(f"{path}: cannot write: {exc.strerror}") from None
