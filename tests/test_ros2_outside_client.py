"""An outside program drives ``anticipate sim-bridge`` through Nav2's ``NavigateToPose`` (domain 75).

``tests/outside_nav_client.py`` imports only rclpy and the generated interface types, never the
project: what a user's own node (or ``ros2 action send_goal``) sees of the bridge. It sends a
reachable goal (feedback counting the distance down, SUCCEEDED) and one inside a wall (ABORTED
with the planner's GOAL_OCCUPIED code), each answered over real DDS on loopback.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from _ros_procs import ROOT, subprocess_env
from _ros_scenarios import room

pytestmark = pytest.mark.ros2

DOMAIN_ID = 75
CLIENT = Path(__file__).with_name("outside_nav_client.py")

SCENARIO = room("A 6 x 5 m room, nothing in it (outside client test).", "outside_client_test",
                6.0, 5.0, seed=2) + """\
robot:
  model: tiago
  start: [2.0, 2.5, 0.0]
"""


def test_an_outside_client_sends_a_goal_and_gets_feedback_and_results(tmp_path):
    assert not re.search(r"^\s*(import|from)\s+anticipate", CLIENT.read_text(), re.MULTILINE)
    scenario = tmp_path / "outside.yaml"
    scenario.write_text(SCENARIO)
    log = tmp_path / "bridge.log"
    with log.open("w") as out:
        bridge = subprocess.Popen([sys.executable, "-m", "anticipate.app.cli", "sim-bridge", "--scenario",
                                   str(scenario), "--rtf-limit", "2", "--camera-rate", "0",
                                   "--report-every", "0", "--duration", "600"],
                                  cwd=ROOT, env=subprocess_env(DOMAIN_ID), stdout=out, stderr=subprocess.STDOUT)
    try:
        client = subprocess.run([sys.executable, str(CLIENT), "3.5", "3.0", "1.57", "0.05", "2.5", "0.0"],
                                cwd=tmp_path, env=subprocess_env(DOMAIN_ID), capture_output=True, text=True,
                                timeout=400)
    finally:
        bridge.terminate()
        try:
            bridge.wait(timeout=20)
        except subprocess.TimeoutExpired:
            bridge.kill()
            bridge.wait()
    print(log.read_text()[-1500:])
    assert client.returncode == 0, client.stdout + client.stderr
    reached, walled, frames = (json.loads(line) for line in client.stdout.splitlines()
                               if line.startswith("{"))
    assert not reached["project_loaded"] and not walled["project_loaded"]
    assert reached["status"] == "SUCCEEDED", reached
    assert reached["feedback"] >= 3 and reached["first_distance"] > 1.0 > reached["last_distance"], reached
    assert walled["status"] == "ABORTED" and walled["error_code"] == 206, walled  # GOAL_OCCUPIED
    assert "goal_in_collision" in walled["error_msg"]
    # TF as robot_state_publisher and AMCL serve it, read without the project
    assert ["odom", "base_link"] in frames["tf"] and ["map", "odom"] in frames["tf"], frames
    assert any(child == "head_camera_optical_frame" for _, child in frames["tf_static"]), frames
