"""The experiment runner: resumable runs files, the local and the Ray executor, failures kept to
their run, and a bench that stops cleanly on SIGTERM."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _tiny_bench import spec
from anticipate.errors import UserError
from anticipate.experiments.local_executor import LocalExecutor
from anticipate.experiments.runner import execute_runs
from anticipate.experiments.runs import parse_subset, read_runs, runs_path, select_subset

TESTS = Path(__file__).resolve().parent


def _records(outcomes):
    """The outcomes without what depends on the machine (wall time) or the bench's file name."""
    out = []
    for o in outcomes:
        d = o.to_json()
        d.pop("wall_time_s")
        d["files"] = [Path(f).name for f in d["files"]]
        out.append(json.dumps(d, sort_keys=True))
    return out


def test_runs_file_holds_every_run_and_its_files(tmp_path):
    specs = [spec(s) for s in range(4)]
    outcomes = execute_runs("tiny", specs, LocalExecutor(2), tmp_path / "bench.json")
    assert [o.spec.seed for o in outcomes] == [0, 1, 2, 3]  # the list's order, not finishing order
    assert all(o.status == "done" for o in outcomes)
    path = runs_path(tmp_path / "bench.json")
    assert path.name == "bench.runs.jsonl"
    lines = path.read_text().splitlines()
    assert "provenance" in json.loads(lines[0]) and len(lines) == 5
    on_disk = read_runs(path)
    assert _records(sorted(on_disk, key=lambda o: o.spec.seed)) == _records(outcomes)
    assert math.isnan(on_disk[0].record["nan"])  # non-finite numbers survive the file
    for o in outcomes:
        (name,) = o.files
        assert (tmp_path / name).read_text() == f"seed {o.spec.seed}\n"


def test_resume_skips_finished_runs_and_gives_the_same_summary(tmp_path):
    specs = [spec(s) for s in range(5)]
    whole = execute_runs("tiny", specs, LocalExecutor(2), tmp_path / "whole.json")
    # an interrupted bench: only some of its runs reached the file
    out = tmp_path / "part.json"
    execute_runs("tiny", select_subset(specs, (1, 2)), LocalExecutor(2), out)
    assert sorted(o.spec.seed for o in read_runs(runs_path(out))) == [0, 2, 4]
    started = []
    resumed = execute_runs("tiny", specs, LocalExecutor(2), out, resume=True,
                           on_outcome=lambda o: started.append(o.spec.seed))
    assert sorted(started) == [1, 3]
    assert _records(resumed) == _records(whole)
    # without --resume the file starts afresh
    execute_runs("tiny", specs[:1], LocalExecutor(1), out)
    assert [o.spec.seed for o in read_runs(runs_path(out))] == [0]


def test_failures_stay_in_their_run_and_dead_workers_are_retried_once(tmp_path):
    specs = [spec(0), spec(1, mode="raise"), spec(2, mode="die", dir=str(tmp_path)),
             spec(3, mode="die_once", dir=str(tmp_path))]
    by_seed = {o.spec.seed: o for o in execute_runs("tiny", specs, LocalExecutor(2), tmp_path / "b.json")}
    assert by_seed[0].status == "done" and by_seed[0].attempts == 1
    assert by_seed[1].status == "failed" and "fails on purpose" in by_seed[1].error
    assert by_seed[2].status == "crashed" and by_seed[2].attempts == 2
    assert "SIGKILL" in by_seed[2].error
    assert by_seed[3].status == "done" and by_seed[3].attempts == 2


def test_subset_option():
    assert parse_subset("2/4") == (2, 4)
    assert [s.seed for s in select_subset([spec(i) for i in range(9)], (2, 4))] == [1, 5]
    for bad in ("0/4", "5/4", "a/b", "3"):
        with pytest.raises(UserError, match="--runs-subset"):
            parse_subset(bad)


_DRIVER = """
import sys
sys.path.insert(0, {tests!r})
from _tiny_bench import spec
from anticipate.experiments.local_executor import LocalExecutor
from anticipate.experiments.runner import BenchInterrupted, execute_runs
specs = [spec(0), spec(1, mode="block", dir={dir!r}), spec(2, mode="block", dir={dir!r}), spec(3)]
try:
    execute_runs("tiny", specs, LocalExecutor(2), {out!r})
except BenchInterrupted as exc:
    print(exc, file=sys.stderr)
    sys.exit(exc.exit_status)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for every purpose but its exit status
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split()[2] != "Z"


def test_sigterm_stops_every_worker_and_keeps_finished_runs(tmp_path):
    out = tmp_path / "bench.json"
    code = _DRIVER.format(tests=str(TESTS), dir=str(tmp_path), out=str(out))
    driver = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    try:
        pid_files = [tmp_path / "1.pid", tmp_path / "2.pid"]
        deadline = time.monotonic() + 120
        # wait for the events: the first run finished, the two blocking runs started
        while not (all(p.exists() for p in pid_files) and len(read_runs(runs_path(out))) >= 1):
            assert driver.poll() is None, driver.stderr.read() if driver.stderr else ""
            assert time.monotonic() < deadline, "the bench did not start its runs"
            time.sleep(0.05)
        workers = [int(p.read_text()) for p in pid_files]
        driver.send_signal(signal.SIGTERM)
        assert driver.wait(timeout=10) == 128 + signal.SIGTERM
        stopped_by = time.monotonic() + 10
        while any(_alive(pid) for pid in workers) and time.monotonic() < stopped_by:
            time.sleep(0.05)
        assert not any(_alive(pid) for pid in workers)
        assert "--resume" in (driver.stderr.read() if driver.stderr else "")
        finished = read_runs(runs_path(out))
        assert [o.spec.seed for o in finished] == [0] and finished[0].status == "done"
    finally:
        if driver.poll() is None:
            driver.kill()


@pytest.mark.slow
def test_ray_executor_gives_the_local_records(tmp_path):
    import ray  # a test extra; imported here because starting to import it is slow

    from anticipate.experiments.ray_executor import RayExecutor

    specs = [spec(s) for s in range(4)] + [spec(4, mode="raise")]
    local = execute_runs("tiny", specs, LocalExecutor(2), tmp_path / "local.json")
    try:
        remote = execute_runs("tiny", specs, RayExecutor(workers=2), tmp_path / "ray.json")
    finally:
        if ray.is_initialized():
            ray.shutdown()
    assert _records(remote) == _records(local)
    assert remote[4].status == "failed" and "fails on purpose" in remote[4].error
    for o in remote[:4]:
        assert (tmp_path / o.files[0]).read_text() == f"seed {o.spec.seed}\n"


@pytest.mark.parametrize(("argv", "message"), [
    (["bench", "nav", "--runs-subset", "5/4"], "--runs-subset: K must be between 1 and N"),
    (["bench", "nav", "--workers", "0"], "--workers: must be between 1 and 1024"),
    (["bench", "perf", "--resume"], "bench perf: times each part alone"),
    (["bench", "carry", "--ray-address", "auto", "--runs", "1"], "--ray-address: goes with --executor ray"),
])
def test_bench_options_are_checked_before_any_run(argv, message, tmp_path, capsys):
    from anticipate.app.cli import main

    assert main([*argv, "--out", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "b.runs.jsonl").exists()
