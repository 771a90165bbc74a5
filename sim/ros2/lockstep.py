"""The bridge waiting for the robot's ticks, as the in-process world does (evaluation only).

In process the world waits for every tick; a real robot does not, so a tick that takes a second
of wall time leaves the robot uncommanded for a second of simulated time. In lockstep the bridge
never runs more than :attr:`Lockstep.lead` simulated seconds ahead of the last tick the robot
published (the ``time`` field of a ``std_msgs/String`` JSON, reliable, inbound: ``anticipate run``
publishes ``/anticipate_robot/tree_snapshot`` every tick). It waits for the first tick too (the
hold starts one lead after the start), and runs free again :attr:`Lockstep.release` wall seconds
after the last tick (the mission ended or the runner died).
"""

from __future__ import annotations

import json
import math
import time

from std_msgs.msg import String

__all__ = ["Lockstep"]


class Lockstep:
    """How far the simulation may run ahead of the robot's last tick.

    Args:
        start: Simulated time of the start (the first hold is one ``lead`` after it).
        lead: Simulated seconds the world may run ahead of the last tick.
        release: Wall seconds without a tick after which the simulation runs free again.
        keepalive: Wall seconds between re-publications of the held state (for late joiners).
    """

    def __init__(self, start: float, lead: float, release: float, keepalive: float) -> None:
        self.lead = float(lead)
        self.release = float(release)
        self.keepalive = float(keepalive)
        self.tick_time = start
        """Simulated time of the robot's last tick (the start before the first)."""
        self.tick_wall = time.perf_counter()
        """Wall time (``perf_counter``) that tick arrived."""

    def on_tick(self, msg: String) -> None:
        """Takes the tick time of a snapshot message (ignores anything else)."""
        try:
            t = float(json.loads(msg.data)["time"])
        except (ValueError, KeyError, TypeError):
            return
        if math.isfinite(t) and t > 0:  # 0: a node that has not received /clock yet
            self.tick_time = max(self.tick_time, t)
            self.tick_wall = time.perf_counter()

    def steps_allowed(self, sim_time: float, dt: float) -> int | None:
        """Physics steps of ``dt`` the simulation may still take before it is :attr:`lead` ahead
        of the last tick (0: held); None once released."""
        if time.perf_counter() - self.tick_wall > self.release:
            return None
        ahead = self.tick_time + self.lead - sim_time
        return max(int(math.floor(ahead / dt + 1e-6)), 0)
