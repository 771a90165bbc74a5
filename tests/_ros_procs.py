"""The ROS 2 test modules' subprocesses: ``anticipate sim-bridge`` and ``anticipate run --backend
ros2``, each on a loopback domain of its own, their output in files."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

__all__ = ["PYTHON", "ROOT", "start_bridge", "start_run", "stop_bridge", "subprocess_env"]

ROOT = Path(__file__).resolve().parents[1]
"""The repository: the subprocesses' working directory."""
PYTHON = sys.executable


def subprocess_env(domain: int) -> dict:
    """This process's environment with loopback-only discovery on ``domain`` and unbuffered output."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain),
               PYTHONUNBUFFERED="1")
    return env


def start_bridge(scenario: Path, domain: int, *options: str) -> SimpleNamespace:
    """``anticipate sim-bridge --scenario scenario OPTIONS`` in a subprocess (simulated /clock, a
    real-time-factor line every 5 wall s, at most 600 simulated s), its output in
    ``scenario.parent / bridge_DOMAIN.log``. Returns ``proc``, ``log``, ``scenario``, ``domain``."""
    log = scenario.parent / f"bridge_{domain}.log"
    with log.open("w") as out:
        proc = subprocess.Popen([PYTHON, "-m", "anticipate.app.cli", "sim-bridge", "--scenario",
                                 str(scenario), *options, "--report-every", "5", "--duration", "600"],
                                cwd=ROOT, env=subprocess_env(domain), stdout=out, stderr=subprocess.STDOUT)
    return SimpleNamespace(proc=proc, log=log, scenario=scenario, domain=domain)


def stop_bridge(bridge: SimpleNamespace) -> None:
    """Stops a :func:`start_bridge` bridge (SIGTERM, then SIGKILL after 10 s) and prints its log's end."""
    bridge.proc.terminate()
    try:
        bridge.proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        bridge.proc.kill()
        bridge.proc.wait()
    print(bridge.log.read_text()[-2000:])


def start_run(bridge: SimpleNamespace, out: Path, max_time: float, *options: str) -> SimpleNamespace:
    """Starts ``anticipate run --backend ros2 --ros-config sim --use-sim-time OPTIONS`` through
    ``bridge`` (its scenario and domain), up to ``max_time`` s of the robot's clock, its report in
    ``out``. Returns ``proc``, ``out``, ``bridge`` and ``logs`` (its stdout and stderr files)."""
    assert bridge.proc.poll() is None, bridge.log.read_text()
    out.mkdir(parents=True, exist_ok=True)
    # files, not pipes: nobody reads a pipe while the mission runs in the background; the
    # simulated clock asked for, not detected: a /clock publisher discovered after the state
    # topics would leave run on the wall clock
    logs = (out / "run.stdout", out / "run.stderr")
    with logs[0].open("w") as stdout, logs[1].open("w") as stderr:
        proc = subprocess.Popen([PYTHON, "-m", "anticipate.app.cli", "run", "--backend", "ros2",
                                 "--scenario", str(bridge.scenario), "--ros-config", "sim", "--out",
                                 str(out), "--max-time", str(max_time), "--state-timeout", "40",
                                 "--use-sim-time", *options],
                                cwd=ROOT, env=subprocess_env(bridge.domain), stdout=stdout, stderr=stderr)
    return SimpleNamespace(proc=proc, out=out, bridge=bridge, logs=logs)
