"""The experiment runner: a bench is a list of independent runs; this executes them.

A bench describes its runs as :class:`RunSpec` s (scenario, config, seed, arm and its own
parameters) and names a module-level function ``run(spec) -> RunResult`` that performs one. The
runner

- executes the runs with an :class:`Executor`: :class:`LocalExecutor` (worker processes on this
  machine, one fresh process per run) or :class:`~anticipate.experiments.ray_executor.RayExecutor`
  (each run a Ray task, on a local Ray or a cluster);
- appends every finished run to the bench's runs file (``<out>.runs.jsonl``, one JSON line per
  run, flushed as it finishes) together with the files the run wrote, so that ``--resume`` skips
  the runs already there (same bench, scenario, config and seed) and the bench's summary is
  computed from every line that belongs to its runs;
- keeps one run's trouble to itself: an exception inside a run is that run's ``failed`` record; a
  worker that dies (killed, out of memory) has its run retried once and is then recorded
  ``crashed`` with the reason;
- stops on SIGINT or SIGTERM: the workers are stopped (or the Ray tasks cancelled) within a few
  seconds, the finished runs stay on disk, and the bench ends with :class:`BenchInterrupted`;
- reports progress (:class:`anticipate.app.progress.Progress`): runs done / total, simulated time,
  wall time, the real-time factor and the time left.

Results do not depend on the executor: a run's record comes from its spec alone (its seed fixes
every random draw), and the records are summarised in the order of the bench's run list,
whichever finished first.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from anticipate.app.progress import Progress
from anticipate.app.provenance import provenance
from anticipate.errors import UserError
from anticipate.experiments.common import json_default

__all__ = [
    "RunSpec",
    "RunResult",
    "RunOutcome",
    "Executor",
    "LocalExecutor",
    "BenchInterrupted",
    "execute_runs",
    "runs_path",
    "read_runs",
    "parse_subset",
    "select_subset",
    "call_run",
    "default_workers",
    "add_runner_arguments",
    "executor_from_args",
]

RUNS_FORMAT = "anticipate.bench.runs"
"""The ``format`` of a runs file's header line."""

STOP_GRACE = 3.0
"""Seconds a worker has to end after SIGTERM before it is killed."""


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


class BenchInterrupted(UserError):
    """The bench was stopped by a signal; its finished runs are on disk."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum

    @property
    def exit_status(self) -> int:
        """128 + the signal's number, as a shell reports a process a signal ended."""
        return 128 + self.signum


class _StopFlag:
    """Set by SIGINT or SIGTERM while the runner executes."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None


class Executor(Protocol):
    """Executes runs; yields ``(spec, outcome)`` as they finish, in any order."""

    name: str

    def execute(self, specs: Sequence[RunSpec], stop: _StopFlag) -> Iterator[RunOutcome]:
        """Runs ``specs``; ends early (after stopping its workers) once ``stop`` is set."""
        ...


# ---- running one spec (in whichever process) -----------------------------------------------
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


def _child_main(spec: RunSpec, conn: multiprocessing.connection.Connection) -> None:
    # the driver stops its workers itself: a Ctrl-C at the terminal reaches the whole process
    # group, and a worker that died of it would be taken for a crash
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    status, payload = call_run(spec)
    conn.send((status, payload))
    conn.close()


def _describe_exit(exitcode: int | None) -> str:
    if exitcode is None:
        return "the worker did not end"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = " (out of memory?)" if exitcode == -signal.SIGKILL else ""
        return f"the worker was killed by {name}{hint}"
    return f"the worker exited with status {exitcode} without a result"


def default_workers() -> int:
    """Worker processes: ``ANTICIPATE_BENCH_JOBS`` if set, else up to 2 of the machine's CPUs."""
    env = os.environ.get("ANTICIPATE_BENCH_JOBS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise UserError(f"ANTICIPATE_BENCH_JOBS: expected a whole number, got {env!r}") from None
    return max(1, min(2, os.cpu_count() or 1))


@dataclass
class _Running:
    spec: RunSpec
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    attempt: int
    started: float


class LocalExecutor:
    """Worker processes on this machine, one fresh (spawned) process per run, ``workers`` at once.

    A fresh process per run keeps runs apart (a crash, leaked state or memory of one run never
    reaches the next) at the cost of an interpreter start per run, small beside a simulated run.

    Args:
        workers: Runs at once.
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, int(workers or default_workers()))
        self._ctx = multiprocessing.get_context("spawn")

    def _start(self, spec: RunSpec, attempt: int) -> _Running:
        parent, child = self._ctx.Pipe(duplex=False)
        process = self._ctx.Process(target=_child_main, args=(spec, child), daemon=True,
                                    name=f"anticipate-run-{spec.run_id}")
        process.start()
        child.close()
        return _Running(spec, process, parent, attempt, time.monotonic())

    def execute(self, specs: Sequence[RunSpec], stop: _StopFlag) -> Iterator[RunOutcome]:
        pending = list(reversed(specs))
        retries: list[tuple[RunSpec, int]] = []
        running: list[_Running] = []
        try:
            while (pending or retries or running) and not stop:
                while len(running) < self.workers and (retries or pending) and not stop:
                    spec, attempt = retries.pop() if retries else (pending.pop(), 1)
                    running.append(self._start(spec, attempt))
                ready = multiprocessing.connection.wait(
                    [r.conn for r in running] + [r.process.sentinel for r in running], timeout=0.5)
                for r in list(running):
                    # a worker may have ended after wait() returned: its result is in the pipe
                    if r.conn not in ready and r.process.sentinel not in ready and r.process.is_alive():
                        continue
                    message = None
                    try:
                        if r.conn.poll():
                            message = r.conn.recv()
                    except (EOFError, OSError):
                        message = None
                    if message is None and r.process.is_alive():
                        continue  # the pipe closed before the process ended: wait for its end
                    r.process.join(timeout=STOP_GRACE)
                    running.remove(r)
                    r.conn.close()
                    wall = time.monotonic() - r.started
                    if message is None:
                        reason = _describe_exit(r.process.exitcode)
                        if r.attempt < 2:
                            retries.append((r.spec, r.attempt + 1))
                            continue
                        yield RunOutcome(r.spec, "crashed", error=f"{reason}, twice", attempts=r.attempt,
                                         wall_time_s=wall)
                        continue
                    yield _outcome(r.spec, message, r.attempt, wall)
        finally:
            _stop_processes([r.process for r in running])


def _outcome(spec: RunSpec, message: tuple[str, Any], attempts: int, wall: float) -> RunOutcome:
    status, payload = message
    if status == "done":
        result: RunResult = payload
        return RunOutcome(spec, "done", record=result.record, attempts=attempts, wall_time_s=wall,
                          sim_time_s=float(result.sim_time_s), line=result.line,
                          file_data=dict(result.files))
    return RunOutcome(spec, "failed", error=str(payload), attempts=attempts, wall_time_s=wall)


def _stop_processes(processes: Iterable[multiprocessing.process.BaseProcess]) -> None:
    alive = [p for p in processes if p.is_alive()]
    for p in alive:
        p.terminate()
    deadline = time.monotonic() + STOP_GRACE
    for p in alive:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
    for p in alive:
        if p.is_alive():
            p.kill()
            p.join(timeout=STOP_GRACE)


def add_runner_arguments(parser: Any) -> None:
    """The runner's options of ``anticipate bench`` (an ``argparse`` parser)."""
    parser.add_argument("--resume", action="store_true",
                        help="keep the runs file (<out>.runs.jsonl) and skip the runs already in it")
    parser.add_argument("--runs-subset", default=None, metavar="K/N",
                        help="run every N-th run of the bench, starting with the K-th (a quick stratified check)")
    parser.add_argument("--executor", choices=("local", "ray"), default="local",
                        help="local worker processes (default) or Ray tasks")
    parser.add_argument("--workers", type=int, default=None,
                        help="runs at once (default: ANTICIPATE_BENCH_JOBS, else up to 2 CPUs)")
    parser.add_argument("--ray-address", default=None,
                        help="a Ray cluster to run on (default: a local Ray for the bench)")


def executor_from_args(args: Any) -> Executor:
    """The executor the options ask for (``--executor``, ``--workers``, ``--ray-address``)."""
    workers = getattr(args, "workers", None)
    if workers is not None and not 1 <= int(workers) <= 1024:
        raise UserError(f"--workers: must be between 1 and 1024, got {workers}")
    name = getattr(args, "executor", "local") or "local"
    if name == "ray":
        from anticipate.experiments.ray_executor import RayExecutor  # Ray only when asked for

        return RayExecutor(getattr(args, "ray_address", None), workers or default_workers())
    if getattr(args, "ray_address", None):
        raise UserError("--ray-address: goes with --executor ray")
    return LocalExecutor(workers)


# ---- the runs file ---------------------------------------------------------------------------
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


def _write_files(base: Path, spec: RunSpec, files: Mapping[str, bytes]) -> list[str]:
    written = []
    folder = base.with_name(base.name + ".files") / spec.run_id
    for name, data in files.items():
        target = (folder / name).resolve()
        if folder.resolve() not in target.parents:
            raise UserError(f"{spec.target}: a run's file {name!r} leaves its folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
        written.append(str(target.relative_to(base.parent.resolve())))
    return written


# ---- the driver ------------------------------------------------------------------------------
def execute_runs(label: str, specs: Sequence[RunSpec], executor: Executor, out: str | Path, *,
                 resume: bool = False, header: Mapping[str, Any] | None = None,
                 on_outcome: Callable[[RunOutcome], None] | None = None) -> list[RunOutcome]:
    """Runs ``specs`` (those not already in the runs file when ``resume``) and returns the
    outcome of every spec, in the order of ``specs``.

    Args:
        label: The bench's name for progress lines.
        specs: The runs, in the order the summary reads them.
        executor: Where they run.
        out: The bench's JSON path; the runs file is :func:`runs_path` of it.
        resume: Keep the runs file and skip the runs in it; otherwise it starts afresh.
        header: Provenance of the runs file (its first line, when it is started).
        on_outcome: Called with each outcome as it finishes.

    Raises:
        BenchInterrupted: SIGINT or SIGTERM stopped it (the finished runs are on disk).
    """
    path = runs_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    wanted = {s.run_id: s for s in specs}
    if len(wanted) != len(specs):
        raise UserError(f"bench {label}: two runs of the list are the same run")
    done: dict[str, RunOutcome] = {}
    if resume:
        for outcome in read_runs(path):
            if outcome.spec.run_id in wanted and outcome.status != "crashed":
                done[outcome.spec.run_id] = outcome
    else:
        path.write_text("")
    todo = [s for s in specs if s.run_id not in done]
    with path.open("a") as runs_file:
        if path.stat().st_size == 0:
            record = dict(header or provenance("anticipate.bench"))
            runs_file.write(json.dumps({"provenance": {**record, "runs_format": RUNS_FORMAT}}) + "\n")
            runs_file.flush()
        stop = _StopFlag()
        previous = _install_stop_handlers(stop)
        progress = Progress(f"bench {label}", total_runs=len(specs), runs_skipped=len(done))
        sim_total = 0.0
        finished = 0
        try:
            progress.update(runs_done=0, sim_time=0.0, force=True,
                            note=f"{executor.name} executor" + (f", {len(done)} runs resumed" if done else ""))
            for outcome in executor.execute(todo, stop):
                if outcome.file_data:
                    outcome.files = _write_files(path, outcome.spec, outcome.file_data)
                    outcome.file_data = {}
                runs_file.write(json.dumps(outcome.to_json(), default=json_default) + "\n")
                runs_file.flush()
                os.fsync(runs_file.fileno())
                done[outcome.spec.run_id] = outcome
                finished += 1
                sim_total += outcome.sim_time_s
                text = outcome.line or outcome.spec.label
                if outcome.status != "done":
                    first = (outcome.error or "").strip().splitlines()
                    text += f": {outcome.status} ({first[-1] if first else 'no reason'})"
                progress.print(f"[{finished}/{len(todo)}] {text} [wall {outcome.wall_time_s:.0f} s]")
                progress.update(runs_done=finished, sim_time=sim_total, force=True)
                if on_outcome is not None:
                    on_outcome(outcome)
        finally:
            _restore_stop_handlers(previous)
            progress.close()
        if stop:
            assert stop.signum is not None
            name = signal.Signals(stop.signum).name
            raise BenchInterrupted(
                f"bench {label}: stopped by {name} after {finished} of {len(todo)} runs; the finished "
                f"runs are in {path} (run again with --resume to go on)", stop.signum)
    return [done[s.run_id] for s in specs if s.run_id in done]


_Handler = Callable[[int, FrameType | None], Any] | int | None


def _install_stop_handlers(stop: _StopFlag) -> dict[int, _Handler]:
    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.signum = signum

    previous: dict[int, _Handler] = {}
    if threading.current_thread() is threading.main_thread():  # only there can handlers be set
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, on_signal)
    return previous


def _restore_stop_handlers(previous: Mapping[int, _Handler]) -> None:
    for signum, handler in previous.items():
        signal.signal(signum, handler if handler is not None else signal.SIG_DFL)

