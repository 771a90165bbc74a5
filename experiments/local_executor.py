"""The local executor: a bench's runs in worker processes on this machine.

One fresh (spawned) process per run, ``workers`` at once: runs stay apart (a crash, leaked state
or memory of one run never reaches the next) at the cost of an interpreter start per run, small
beside a simulated run. A worker that ends without a result (killed, out of memory) has its run
started once more, then it is recorded ``crashed`` with the reason; when the runner is stopped
every worker gets SIGTERM and, :data:`STOP_GRACE` seconds later, SIGKILL.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from anticipate.errors import UserError
from anticipate.experiments.runs import RunOutcome, RunSpec, StopFlag, call_run, outcome_of

__all__ = ["LocalExecutor", "STOP_GRACE", "default_workers"]

STOP_GRACE = 3.0
"""Seconds a worker has to end after SIGTERM before it is killed."""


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

    def execute(self, specs: Sequence[RunSpec], stop: StopFlag) -> Iterator[RunOutcome]:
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
                    yield outcome_of(r.spec, message, r.attempt, wall)
        finally:
            _stop_processes([r.process for r in running])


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
