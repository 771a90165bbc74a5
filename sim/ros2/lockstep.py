"""The bridge waiting for the robot's ticks, as the in-process world does (evaluation only).

In process the world waits for every tick; a real robot does not, so a tick that takes a second
of wall time leaves the robot uncommanded for a second of simulated time. In lockstep the bridge
never runs more than :attr:`Lockstep.lead` simulated seconds ahead of the last tick the robot
published (the ``time`` field of a ``std_msgs/String`` JSON, reliable, inbound: ``anticipate run``
publishes ``/anticipate_robot/tree_snapshot`` every tick, and snapshots of ``status``
``WAITING`` while it waits before the first tick and after the last). It waits for the first tick
too: held one lead after the start (a waiting robot's snapshots advance it), or with ``start_at``
at that instant until the first snapshot that is not ``WAITING``, so that a mission starts at the
same simulated instant however long the robot's process takes to come up (the bridge publishes
nothing of the robot before that instant, :meth:`Lockstep.warming_up`, so the robot cannot start
earlier). It runs free again
:attr:`Lockstep.release` wall seconds after the last snapshot (the mission ended or the runner
died), never before the first tick with ``start_at``.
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
        start_at: Simulated instant the world runs to on its own and holds at until the first
            tick (None: see ``start``).
    """

    def __init__(self, start: float, lead: float, release: float, keepalive: float,
                 start_at: float | None = None) -> None:
        self.start_at = start_at
        self.started = False
        """A tick (a snapshot not ``WAITING``) arrived."""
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
            data = json.loads(msg.data)
            t = float(data["time"])
        except (ValueError, KeyError, TypeError):
            return
        if math.isfinite(t) and t > 0:  # 0: a node that has not received /clock yet
            self.started = self.started or data.get("status") != "WAITING"
            self.tick_time = max(self.tick_time, t)
            self.tick_wall = time.perf_counter()

    def warming_up(self, sim_time: float) -> bool:
        """With ``start_at``: the world has not reached it yet (the robot is not on)."""
        return self.start_at is not None and not self.started and sim_time < self.start_at - 1e-9

    def steps_allowed(self, sim_time: float, dt: float) -> int | None:
        """Physics steps of ``dt`` the simulation may still take before it is :attr:`lead` ahead
        of the last tick (0: held); None once released."""
        waiting = self.start_at is not None and not self.started
        if not waiting and time.perf_counter() - self.tick_wall > self.release:
            return None
        limit = self.start_at if waiting else self.tick_time + self.lead
        assert limit is not None  # start_at while waiting
        ahead = limit - sim_time
        return max(int(math.floor(ahead / dt + 1e-6)), 0)
