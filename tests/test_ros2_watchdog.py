"""``anticipate run --backend ros2`` stopped mid-drive: the robot side's ``cmd_vel`` watchdog stops
the base (domain 87).

A bridge paced at real time (``--rtf-limit 1``, not in lockstep: the simulation goes on while
``run`` is stopped, as a robot does) serves an empty room; ``run`` follows its ``/clock`` and
backs the base off 3 m on direct velocity commands (``tests/data/back_off.xml``: the chair
release's ``BackAway`` leaf at ``chair.max_lin``: the built-in mission drives on ``cmd_vel`` only
once it has navigated to an object and perceived it). Once ``run`` streams its commands and the base
follows them, the test stops ``run`` (SIGSTOP). On the simulated clock (the odometry's stamps)
the base must come to rest within the window of :func:`_rest_window`: not before
``controllers.cmd_vel_timeout`` after the last command plus the braking at ``robot.max_lin_acc``
(it drove on until the watchdog acted), not later than that plus the bridge's sampling; and stay
at rest while ``run`` stays stopped.

The bridge's lab has a guard of its own that stops an uncommanded base
(``safety.tick_stall_timeout`` of the PyBullet backend); the bridge here runs with it far beyond
the test's window, so the robot side's watchdog is the only thing that can stop the base.
"""

from __future__ import annotations

import math
import os
import signal
import statistics
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from _ros_env import loopback_domain, spin_until
from _ros_procs import start_bridge, start_run, stop_bridge
from _ros_scenarios import room

pytestmark = pytest.mark.ros2

DOMAIN_ID = 87
TREE = Path(__file__).with_name("data") / "back_off.xml"

SCENARIO = room("An empty 9 x 6 m room; the robot backs off toward its middle (watchdog test).",
                "watchdog_test", 9.0, 6.0) + """\
robot:
  model: tiago
  start: [2.0, 3.0, 3.14159265]
"""

BRIDGE_CONFIG = "safety:\n  tick_stall_timeout: 60.0\n"
"""The bridge's algorithm overrides: its lab's own stall guard out of the way (see the module)."""

STARTUP_ROUNDS = 6
"""Waits of ``EVENT_TIMEOUT`` for ``run`` to start driving (imports, discovery, preflight and the
state on a loaded machine); each ends early when it drives or exits."""

REST = 0.01
"""At rest: planar speed below this, m/s, and turn rate below this, rad/s (the bridge's own
standing-still threshold)."""

STREAM = 10
"""Commands in a row that must stream at ``behaviour.command_rate`` before ``run`` is stopped:
stopped then, it is stopped mid-drive, not in a pause of its own."""

HOLD = 2.0
"""How long past the window of :func:`_rest_window` the base must stay at rest while ``run``
stays stopped, simulated s."""


@pytest.fixture(scope="module", autouse=True)
def ros_env():
    """Loopback-only discovery on a domain of this module's own, set before any rclpy.init."""
    with loopback_domain(DOMAIN_ID):
        yield


class Command(NamedTuple):
    """A base command as the test saw it."""

    stamp: float
    """Its stamp: ``run``'s clock when it was sent, simulated s."""
    velocity: np.ndarray
    """``(v_x, v_y, omega)`` in ``base_link``."""
    seen: float
    """The bridge's simulated time here when it arrived (the newest odometry stamp), s."""
    index: int
    """How many odometry samples had arrived before it."""

    @property
    def speed(self) -> float:
        return float(np.hypot(*self.velocity[:2]))


class Watcher:
    """The test's node: the base commands ``run`` sends and the odometry the bridge publishes
    (``(stamp, (v_x, v_y, omega))``), each in arrival order (one reliable publisher each: the
    order they were sent in)."""

    def __init__(self, ros) -> None:
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry

        from anticipate.robot.ros2 import qos
        from anticipate.robot.ros2.messages import parse_odometry, parse_twist, stamp_to_sec
        from anticipate.robot.ros2.node_base import HostedNode

        self.commands: list[Command] = []
        self.odometry: list[tuple[float, np.ndarray]] = []
        self.host = HostedNode("watchdog_test_watcher", domain_id=DOMAIN_ID)
        depth = 500  # every sample kept while the test is busy
        assert ros.topics.cmd_vel_stamped  # the stamps put the commands on the simulated clock

        def on_command(msg: TwistStamped) -> None:
            self.commands.append(Command(stamp_to_sec(msg.header.stamp), parse_twist(msg), self.now(),
                                         len(self.odometry)))

        def on_odometry(msg: Odometry) -> None:
            _, velocity, stamp = parse_odometry(msg)
            self.odometry.append((stamp, velocity))

        self.host.node.create_subscription(TwistStamped, ros.topics.cmd_vel, on_command,
                                           qos.reliable(depth))
        self.host.node.create_subscription(Odometry, ros.topics.odom, on_odometry, qos.reliable(depth))

    def spin(self, duration: float) -> None:
        self.host.spin(duration)

    def now(self) -> float:
        """The newest odometry stamp: the bridge's simulated time as seen here (-inf before any)."""
        return self.odometry[-1][0] if self.odometry else -math.inf

    def period(self) -> float:
        """The bridge's state period: the median spacing of the odometry stamps, simulated s."""
        return float(statistics.median(np.diff([t for t, _ in self.odometry])))

    def taken(self, command: Command) -> float:
        """The stamp of the first odometry sample that arrived after ``command`` (inf before one):
        the bridge takes commands between two state publications, so it had taken this one by
        then."""
        return self.odometry[command.index][0] if len(self.odometry) > command.index else math.inf

    def driving(self, rate: float) -> bool:
        """``run`` streams motion commands (the last :data:`STREAM` arrived at ``rate`` or faster,
        the newest within two of its periods) and the base follows them at 90 % of their speed."""
        recent = self.commands[-STREAM:]
        if len(recent) < STREAM or not all(np.any(c.velocity != 0.0) for c in recent):
            return False
        now, velocity = self.odometry[-1]
        streaming = recent[-1].seen - recent[0].seen <= (STREAM - 1) / rate and now - recent[-1].seen <= 2.0 / rate
        return streaming and float(np.hypot(*velocity[:2])) >= 0.9 * recent[-1].speed

    def close(self) -> None:
        self.host.close()


def _at_rest(v: np.ndarray) -> bool:
    return float(np.hypot(*v[:2])) < REST and abs(float(v[2])) < REST


def _rest_window(ros, config, command: Command, taken: float, period: float) -> tuple[float, float]:
    """When the base may come to rest after ``command``, the last one, simulated s.

    Not before ``controllers.cmd_vel_timeout`` after its stamp (``run``'s clock, never ahead of
    the bridge's) plus the braking from its speed down to :data:`REST` at ``robot.max_lin_acc``,
    less a physics step. Not after the timeout from ``taken`` (by when the bridge had it, see
    :meth:`Watcher.taken`) plus the full braking (``robot.max_lin_acc`` / ``max_rot_acc``) plus
    two of the bridge's state periods (``period``): the watchdog looks once per state publication,
    and the rest shows in the next odometry sample."""
    timeout, lim = ros.controllers.cmd_vel_timeout, config.robot
    braking = max(command.speed / lim.max_lin_acc, abs(float(command.velocity[2])) / lim.max_rot_acc)
    earliest = command.stamp + timeout + (command.speed - REST) / lim.max_lin_acc - 1.0 / lim.physics_rate
    return earliest, taken + timeout + braking + 2.0 * period


def _kill(proc) -> None:
    """Ends a process that may be stopped (SIGCONT first, then SIGKILL) and reaps it."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGCONT)
        proc.kill()
    proc.wait()


def test_the_base_stops_when_run_is_stopped_mid_drive(tmp_path):
    from anticipate.app.commands.run import resolve_ros_config
    from anticipate.config import load_config
    from anticipate.robot.ros2.config import load_ros2_config

    scenario = tmp_path / "watchdog_test.yaml"
    scenario.write_text(SCENARIO)
    bridge_config = tmp_path / "bridge_config.yaml"
    bridge_config.write_text(BRIDGE_CONFIG)
    # the bridge's configs (the watchdog's timeout, the base's limits) and run's command rate
    ros, config = load_ros2_config(None), load_config(bridge_config)
    rate = resolve_ros_config("sim").behaviour.command_rate
    bridge = start_bridge(scenario, DOMAIN_ID, "--rtf-limit", "1", "--camera-rate", "0",
                          "--config", str(bridge_config))
    run = None
    watcher = None
    try:
        watcher = Watcher(ros)
        assert spin_until([watcher], lambda: len(watcher.odometry) >= 10 or bridge.proc.poll() is not None)
        assert bridge.proc.poll() is None, bridge.log.read_text()
        run = start_run(bridge, tmp_path / "out", 120.0, "--tree", str(TREE))
        for _ in range(STARTUP_ROUNDS):
            if spin_until([watcher], lambda: watcher.driving(rate) or run.proc.poll() is not None):
                break
        assert run.proc.poll() is None, [p.read_text()[-1500:] for p in run.logs]
        assert watcher.driving(rate), (watcher.commands[-STREAM:], watcher.odometry[-3:])

        os.kill(run.proc.pid, signal.SIGSTOP)  # mid-drive: no more commands, no zero either
        stopped_at = watcher.now()

        def observed() -> bool:  # past the window of the last command (which may still arrive)
            last = watcher.commands[-1]
            return watcher.now() >= _rest_window(ros, config, last, watcher.taken(last), watcher.period())[1] + HOLD

        assert spin_until([watcher], lambda: observed() or bridge.proc.poll() is not None)
        assert bridge.proc.poll() is None and observed(), bridge.log.read_text()[-1500:]
        assert run.proc.poll() is None  # there, stopped, all along

        last, period = watcher.commands[-1], watcher.period()
        taken = watcher.taken(last)
        earliest, latest = _rest_window(ros, config, last, taken, period)
        after = [(t, v) for t, v in watcher.odometry if t > last.stamp]
        rest = next((t for t, v in after if _at_rest(v)), None)
        speeds = [(round(t - last.stamp, 3), round(float(np.hypot(*v[:2])), 3)) for t, v in after]
        print("last commands (stamp, seen):",
              [(round(c.stamp, 3), round(c.seen, 3)) for c in watcher.commands[-STREAM:]])
        print(f"last command {last.velocity.tolist()} stamped {last.stamp:.3f} s, seen at "
              f"{last.seen:.3f} s, taken by {taken:.3f} s; SIGSTOP at {stopped_at:.3f} s; at rest at "
              f"{rest} s, window [{earliest:.3f}, {latest:.3f}] s (odometry every {period:.4f} s); "
              f"(s after the stamp, speed): {speeds[:60]}")
        assert rest is not None, speeds
        assert earliest <= rest <= latest, speeds  # driven on until the watchdog, then braked
        assert all(_at_rest(v) for t, v in after if t >= rest), speeds  # and stays at rest
    finally:
        if run is not None:
            _kill(run.proc)
            print("".join(p.read_text()[-1500:] for p in run.logs))
        if watcher is not None:
            watcher.close()
        stop_bridge(bridge)
    assert "no cmd_vel for" in bridge.log.read_text()  # the robot side's watchdog said so
