"""A bench of tiny runs for the experiment runner's tests: deterministic records from the seed,
a file per run, and runs that fail, die or block on purpose (by their ``mode`` parameter)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np

from anticipate.experiments.runs import RunResult, RunSpec

TARGET = "_tiny_bench:run"


def spec(seed: int, arm: str = "a", **params: object) -> RunSpec:
    """A run of the tiny bench."""
    return RunSpec("tiny", TARGET, "none", seed, arm, "0" * 64, {"mode": "ok", **params})


def run(spec: RunSpec) -> RunResult:
    """``ok``: a record from the seed; ``raise``: an exception; ``die``: SIGKILL every time;
    ``die_once``: SIGKILL on the first attempt only (a marker file remembers it); ``block``:
    write the pid to ``<dir>/<seed>.pid`` and wait to be stopped."""
    mode = spec.params["mode"]
    marker_dir = Path(str(spec.params.get("dir", ".")))
    if mode == "raise":
        raise RuntimeError(f"run {spec.seed} fails on purpose")
    if mode == "die" or (mode == "die_once" and not (marker_dir / f"{spec.seed}.died").exists()):
        (marker_dir / f"{spec.seed}.died").touch()
        os.kill(os.getpid(), signal.SIGKILL)
    if mode == "block":
        (marker_dir / f"{spec.seed}.pid").write_text(str(os.getpid()))
        while True:  # until the runner stops this worker
            time.sleep(0.05)
    rng = np.random.default_rng(spec.seed)
    values = rng.normal(size=5)
    record = {"seed": spec.seed, "arm": spec.arm, "sum": float(values.sum()), "values": values.tolist(),
              "nan": float("nan")}
    return RunResult(record, sim_time_s=10.0 + spec.seed,
                     files={f"picture_{spec.seed}.txt": f"seed {spec.seed}\n".encode()},
                     line=f"tiny seed {spec.seed}")
