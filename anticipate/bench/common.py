"""Shared plumbing of the benchmarks: progress lines, tables, and the JSON of SPEC section 10."""

from __future__ import annotations

import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Iterable, Sequence

__all__ = ["progress", "format_table", "write_bench_json"]


def progress(message: str) -> None:
    """One progress line on stderr (stdout keeps the result table)."""
    print(message, file=sys.stderr, flush=True)


def format_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """A plain-text table with right-aligned numeric columns."""
    rows = [[_fmt(c) for c in r] for r in rows]
    header = [str(h) for h in header]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    return "\n".join([line, sep, *body])


def _fmt(value: object) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.3f}" if abs(value) < 100 else f"{value:.1f}"
    return str(value)


def write_bench_json(path: str | Path | None, bench: str, metrics: dict[str, float], **extra) -> dict:
    """Writes ``{"bench", "metrics": {name: number}, ...extra}``; returns the document.

    Non-finite numbers are written as null (JSON has no NaN).
    """
    clean = {k: (float(v) if v is not None and math.isfinite(float(v)) else None) for k, v in metrics.items()}
    doc = {
        "bench": bench,
        "metrics": clean,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "python": platform.python_version(),
        **extra,
    }
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
    return doc


def _json_default(obj):
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
