"""Shared plumbing of the benchmarks: progress lines, tables, and the bench JSON with its flat
``metrics`` object and its provenance."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from anticipate.app.provenance import provenance

__all__ = ["progress", "format_table", "write_bench_json", "json_default"]


def progress(message: str) -> None:
    """One progress line on stderr (stdout keeps the result table)."""
    print(message, file=sys.stderr, flush=True)


def format_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """A plain-text table with right-aligned numeric columns."""
    cells = [[_fmt(c) for c in r] for r in rows]
    names = [str(h) for h in header]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(names)]
    line = "  ".join(h.ljust(w) for h, w in zip(names, widths, strict=False))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=False)))
            for r in cells]
    return "\n".join([line, sep, *body])


def _fmt(value: object) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.3f}" if abs(value) < 100 else f"{value:.1f}"
    return str(value)


def write_bench_json(path: str | Path | None, bench: str, metrics: dict[str, float], *,
                     config: Any = None, seed: int | None = None, scenario: Any = None,
                     scenario_data: Any = None, **extra: Any) -> dict:
    """Writes ``{"bench", "metrics": {name: number}, "provenance", "config", ...extra}``; returns
    the document.

    Args:
        path: Where to write it (``None``: only return it).
        bench: The bench's name.
        metrics: The flat metrics object.
        config: The config the bench ran (recorded whole and hashed in the provenance).
        seed: The first seed.
        scenario: The scenario's name (recorded as ``scenario``).
        scenario_data: What the scenario was read from, hashed in the provenance.
        extra: More top-level fields.

    Non-finite numbers are written as null (JSON has no NaN).
    """
    clean = {k: (float(v) if v is not None and math.isfinite(float(v)) else None) for k, v in metrics.items()}
    doc: dict[str, Any] = {
        "bench": bench,
        "metrics": clean,
        "provenance": provenance("anticipate.bench", scenario=scenario_data,
                                 scenario_name=None if scenario is None else str(scenario),
                                 config=config, seed=seed),
        "scenario": scenario,
        **extra,
    }
    if config is not None:
        is_instance = dataclasses.is_dataclass(config) and not isinstance(config, type)
        doc["config"] = dataclasses.asdict(config) if is_instance else config
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(doc, indent=2, default=json_default) + "\n")
    return doc


def json_default(obj: Any) -> Any:
    """JSON for what ``json`` cannot write itself: numpy numbers and arrays, dataclasses as dicts."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
