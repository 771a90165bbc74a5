"""The command line's own behaviour, whatever the command: a reader that goes away."""

from __future__ import annotations

import os
import subprocess
import sys

from _ros_procs import ROOT


def test_a_closed_stdout_ends_the_command_quietly():
    """``anticipate ... | head``: the reader closed its end before the command wrote."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run([sys.executable, "-m", "anticipate.app.cli", "tree", "nodes"], cwd=ROOT,
                              stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 141
