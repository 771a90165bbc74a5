"""The Ray executor: each run of a bench a Ray task, on this machine or on a cluster.

Without an address the executor starts a Ray of its own on this machine: bound to 127.0.0.1,
without the dashboard, with usage statistics off and a small object store, its workers seeing
the modules the driver sees (its ``sys.path``); it shuts that Ray down at the end. With an address
(``--ray-address ray://head:10001`` or ``auto``) it joins that cluster, whose nodes must have the
project installed (``pip install -e '.[ray]'`` on each), and leaves the cluster running.

A run's exception comes back as its ``failed`` outcome (the task catches it); a task whose worker
died is submitted once more by the driver and then recorded ``crashed``, as the local executor
does, so both executors give the same records. The files a run writes come back inside its
result. SIGINT or SIGTERM cancels every task (``ray.cancel(force=True)``).

Ray installs as an extra: ``pip install -e '.[ray]'``.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

from anticipate.errors import UserError
from anticipate.experiments.runs import RunOutcome, RunSpec, StopFlag, call_run, outcome_of

__all__ = ["RayExecutor", "LOCAL_OBJECT_STORE_BYTES"]

LOCAL_OBJECT_STORE_BYTES = 128 * 1024 * 1024
"""Object store of a Ray the executor starts itself: runs return records and a few pictures."""


def _ray() -> Any:
    # imported only when the Ray executor is chosen: Ray is an optional extra, slow to import
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError:
        raise UserError("--executor ray: Ray is not installed (pip install -e '.[ray]')") from None
    return ray


def _task(spec: RunSpec) -> tuple[str, Any]:
    return call_run(spec)


class RayExecutor:
    """Runs each spec as a Ray task.

    Args:
        address: A running Ray cluster's address; ``None`` starts a local Ray for the bench.
        workers: CPUs of the local Ray (runs at once); ignored with an address.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        self.address = address
        self.workers = workers

    def _init(self, ray: Any) -> bool:
        if ray.is_initialized():
            return False
        if self.address is not None:
            ray.init(address=self.address, logging_level="WARNING", log_to_driver=False)
        else:
            ray.init(num_cpus=self.workers or 2, include_dashboard=False, _node_ip_address="127.0.0.1",
                     object_store_memory=LOCAL_OBJECT_STORE_BYTES, logging_level="WARNING",
                     log_to_driver=False,
                     runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p),
                                               "RAY_USAGE_STATS_ENABLED": "0"}})
        return True

    def execute(self, specs: Sequence[RunSpec], stop: StopFlag) -> Iterator[RunOutcome]:
        ray = _ray()
        started_here = self._init(ray)
        remote = ray.remote(num_cpus=1, max_retries=0)(_task)
        refs: dict[Any, tuple[RunSpec, int, float]] = {}
        try:
            for spec in specs:
                refs[remote.remote(spec)] = (spec, 1, time.monotonic())
            while refs and not stop:
                ready, _ = ray.wait(list(refs), num_returns=1, timeout=0.5)
                for ref in ready:
                    spec, attempt, started = refs.pop(ref)
                    wall = time.monotonic() - started
                    try:
                        message = ray.get(ref)
                    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                            ray.exceptions.OutOfMemoryError, ray.exceptions.RayTaskError) as exc:
                        if attempt < 2:
                            refs[remote.remote(spec)] = (spec, attempt + 1, time.monotonic())
                            continue
                        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                        yield RunOutcome(spec, "crashed", error=f"{type(exc).__name__}: {reason}, twice",
                                         attempts=attempt, wall_time_s=wall)
                        continue
                    yield outcome_of(spec, message, attempt, wall)
        finally:
            for ref in refs:
                ray.cancel(ref, force=True)
            if started_here:
                ray.shutdown()
