"""A bench's runs: what one run is (:class:`RunSpec`), what it gives back (:class:`RunResult`), how
it ended (:class:`RunOutcome`, one line of the runs file), performing one wherever it runs
(:func:`call_run`), and the runs file (``<out>.runs.jsonl``): its path, reading it back, and
choosing a stratified subset of a bench's runs.

A runs file starts with a header line ``{"provenance": {...}}`` and holds one JSON object per
finished run (:meth:`RunOutcome.to_json`); non-finite numbers of a record are written as JSON's
``NaN``/``Infinity`` extensions, which Python reads back exactly.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from anticipate.errors import UserError

__all__ = [
    "RUNS_FORMAT",
    "RunSpec",
    "RunResult",
    "RunOutcome",
    "StopFlag",
    "call_run",
    "outcome_of",
    "runs_path",
    "read_runs",
    "parse_subset",
    "select_subset",
]

RUNS_FORMAT = "anticipate.bench.runs"
"""The ``format`` of a runs file's header line."""


@dataclass(frozen=True)
class RunSpec:
    """One independent run of a bench.

    Attributes:
        bench: The bench's name (``nav``, ``carry``...).
        target: ``"module:function"`` that performs the run: ``function(spec) -> RunResult``,
            importable in a worker process.
        scenario: The scenario's name or file, as the user gave it.
        seed: The run's seed.
        arm: The condition (``anticipation``, ``baseline``, a robot model...).
        config_sha256: Hash of the config the run uses (part of its identity).
        params: More JSON-ready parameters the run needs (a subject, a config file path...).
    """

    bench: str
    target: str
    scenario: str
    seed: int
    arm: str
    config_sha256: str
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def identity(self) -> dict[str, Any]:
        """What makes two runs the same run (resuming skips a run whose identity is on disk)."""
        return {"bench": self.bench, "scenario": self.scenario, "seed": self.seed, "arm": self.arm,
                "config_sha256": self.config_sha256, "params": dict(self.params)}

    @property
    def run_id(self) -> str:
        """A short stable name of :attr:`identity` (16 hex digits of its SHA-256)."""
        text = json.dumps(self.identity, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def label(self) -> str:
        extra = " ".join(f"{k}={v}" for k, v in sorted(self.params.items()) if k != "config")
        return f"{self.arm} seed {self.seed}" + (f" {extra}" if extra else "")


@dataclass
class RunResult:
    """What a run gives back.

    Attributes:
        record: JSON-ready results of the run (the bench's own fields).
        sim_time_s: Simulated seconds the run covered (for progress and the real-time factor).
        files: Files the run wrote, ``{relative name: bytes}``: they travel back to the driver
            with the result and are written under ``<runs file>.files/<run_id>/``.
        line: A progress line for the user.
    """

    record: dict[str, Any]
    sim_time_s: float = 0.0
    files: dict[str, bytes] = field(default_factory=dict)
    line: str = ""


@dataclass
class RunOutcome:
    """One finished run: one line of the runs file.

    Attributes:
        spec: The run.
        status: ``done``, ``failed`` (an exception inside the run) or ``crashed`` (its worker
            died twice).
        record: The run's record (``done`` only).
        error: What went wrong (``failed``, ``crashed``).
        attempts: How many times it was started.
        wall_time_s: Wall time of its last attempt.
        sim_time_s: Simulated seconds it covered.
        files: The files it wrote, relative to the runs file's folder.
        line: Its progress line.
        file_data: The files' bytes on their way from the worker to the driver (not in the runs
            file: the driver writes them and lists their names in ``files``).
    """

    spec: RunSpec
    status: str
    record: dict[str, Any] | None = None
    error: str | None = None
    attempts: int = 1
    wall_time_s: float = 0.0
    sim_time_s: float = 0.0
    files: list[str] = field(default_factory=list)
    line: str = ""
    file_data: dict[str, bytes] = field(default_factory=dict, repr=False)

    def to_json(self) -> dict[str, Any]:
        return {"run_id": self.spec.run_id, **self.spec.identity, "target": self.spec.target,
                "status": self.status, "record": self.record, "error": self.error,
                "attempts": self.attempts, "wall_time_s": round(self.wall_time_s, 3),
                "sim_time_s": round(self.sim_time_s, 3), "files": self.files, "line": self.line}

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> RunOutcome:
        spec = RunSpec(bench=data["bench"], target=data["target"], scenario=data["scenario"],
                       seed=int(data["seed"]), arm=data["arm"], config_sha256=data["config_sha256"],
                       params=dict(data.get("params") or {}))
        return RunOutcome(spec, data["status"], data.get("record"), data.get("error"),
                          int(data.get("attempts", 1)), float(data.get("wall_time_s", 0.0)),
                          float(data.get("sim_time_s", 0.0)), list(data.get("files") or []),
                          str(data.get("line", "")))


class StopFlag:
    """Set by SIGINT or SIGTERM while the runner executes."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None


def call_run(spec: RunSpec) -> tuple[str, Any]:
    """Performs ``spec`` here: ``("done", RunResult)`` or ``("failed", traceback text)``."""
    try:
        module_name, _, function_name = spec.target.partition(":")
        function: Callable[[RunSpec], RunResult] = getattr(importlib.import_module(module_name),
                                                           function_name)
        result = function(spec)
        if not isinstance(result, RunResult):
            raise TypeError(f"{spec.target} returned {type(result).__name__}, not a RunResult")
        return "done", result
    except Exception:
        return "failed", traceback.format_exc(limit=20)


def outcome_of(spec: RunSpec, message: tuple[str, Any], attempts: int, wall: float) -> RunOutcome:
    """The outcome of a run that ended with ``message`` (:func:`call_run`'s) after ``attempts``."""
    status, payload = message
    if status == "done":
        result: RunResult = payload
        return RunOutcome(spec, "done", record=result.record, attempts=attempts, wall_time_s=wall,
                          sim_time_s=float(result.sim_time_s), line=result.line,
                          file_data=dict(result.files))
    return RunOutcome(spec, "failed", error=str(payload), attempts=attempts, wall_time_s=wall)


def runs_path(out: str | Path) -> Path:
    """The runs file of a bench writing ``out``: ``bench_nav.json`` -> ``bench_nav.runs.jsonl``."""
    out = Path(out)
    return out.with_name(out.stem + ".runs.jsonl") if out.suffix == ".json" else Path(f"{out}.runs.jsonl")


def read_runs(path: str | Path) -> list[RunOutcome]:
    """The finished runs of a runs file (its header and any torn last line are passed over)."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    lines = path.read_text().splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            data = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                continue  # a line torn by a crash while it was written
            raise UserError(f"{path}:{number}: not a runs-file line") from None
        if "provenance" in data:
            continue
        try:
            out.append(RunOutcome.from_json(data))
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{path}:{number}: not a run record ({exc})") from None
    return out


def parse_subset(text: str | None) -> tuple[int, int] | None:
    """``"K/N"`` (every N-th run, starting with the K-th, 1 <= K <= N) as ``(K, N)``."""
    if text is None:
        return None
    try:
        k_text, n_text = text.split("/")
        k, n = int(k_text), int(n_text)
    except ValueError:
        raise UserError(f"--runs-subset: expected K/N (e.g. 1/4), got {text!r}") from None
    if not 1 <= k <= n:
        raise UserError(f"--runs-subset: K must be between 1 and N, got {text!r}")
    return k, n


def select_subset(specs: Sequence[RunSpec], subset: tuple[int, int] | None) -> list[RunSpec]:
    """Every N-th of ``specs`` starting with the K-th: a stratified sample of the bench."""
    if subset is None:
        return list(specs)
    k, n = subset
    return [s for i, s in enumerate(specs) if i % n == k - 1]
