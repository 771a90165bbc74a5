"""The experiment runner: a bench is a list of independent runs; this executes them.

A bench describes its runs as :class:`RunSpec` s (scenario, config, seed, arm and its own
parameters) and names a module-level function ``run(spec) -> RunResult`` that performs one. The
runner

- executes the runs (:mod:`anticipate.experiments.runs`) with an :class:`Executor`:
  :class:`~anticipate.experiments.local_executor.LocalExecutor` (worker processes on this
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

import json
import os
import signal
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from anticipate.app.progress import Progress
from anticipate.app.provenance import provenance
from anticipate.errors import UserError
from anticipate.experiments.common import json_default
from anticipate.experiments.local_executor import LocalExecutor, default_workers
from anticipate.experiments.runs import RUNS_FORMAT, RunOutcome, RunSpec, StopFlag, read_runs, runs_path

__all__ = [
    "Executor",
    "BenchInterrupted",
    "execute_runs",
    "add_runner_arguments",
    "executor_from_args",
]

class BenchInterrupted(UserError):
    """The bench was stopped by a signal; its finished runs are on disk."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.signum = signum

    @property
    def exit_status(self) -> int:
        """128 + the signal's number, as a shell reports a process a signal ended."""
        return 128 + self.signum


class Executor(Protocol):
    """Executes runs; yields ``(spec, outcome)`` as they finish, in any order."""

    name: str

    def execute(self, specs: Sequence[RunSpec], stop: StopFlag) -> Iterator[RunOutcome]:
        """Runs ``specs``; ends early (after stopping its workers) once ``stop`` is set."""
        ...


# ---- the runs file ---------------------------------------------------------------------------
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
        stop = StopFlag()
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


def _install_stop_handlers(stop: StopFlag) -> dict[int, _Handler]:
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

