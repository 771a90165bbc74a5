"""When to inject a fault: the phases of a run, seen from the simulator, and triggers on them.

:class:`PhaseWatch` samples the simulated lab (a world step hook at :data:`PHASE_RATE`) and keeps,
for each phase of :data:`PHASES`, when it was first entered; :meth:`PhaseWatch.at` calls a function
once, at the first sample when the phase holds at least ``delay`` seconds after its first entry
(the seed picks ``delay``: the instant within the phase). The phases come from what the robot's
body does (its true base speed, its grippers, its compliance) and what the co-carrier does, never
from the tree:

- ``driving``: the base moves (true speed above :data:`MOVING_SPEED`) with nothing held and the arms
  stiff: navigating on its own;
- ``moving``: the base moves, whatever it holds;
- ``holding_moving``: a gripper holds something and the base moves (a table carried, a chair
  pushed);
- ``pushing``: a gripper holds something, the arms are stiff and the base moves (a chair pushed
  alone);
- ``guide``: the co-carrier guides the carried table (its ``guide`` state);
- ``near_person``: driving with someone other than the co-carrier within :data:`NEAR_PERSON` of
  the robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["PHASES", "PHASE_RATE", "MOVING_SPEED", "NEAR_PERSON", "PhaseWatch"]

PHASES = ("driving", "moving", "holding_moving", "pushing", "guide", "near_person")
"""The phases a fault can be injected in (module docstring)."""
PHASE_RATE = 30.0
"""Samples per simulated second."""
MOVING_SPEED = 0.1
"""The base moves above this true speed, m/s."""
NEAR_PERSON = 3.0
"""``near_person``: someone within this of the robot's centre (their hip), m."""


@dataclass
class _Trigger:
    phase: str
    delay: float
    fn: Callable[[float], None]
    fired: bool = False


class PhaseWatch:
    """The phases of a run (module docstring) and the triggers waiting on them.

    Args:
        lab: The simulated lab (:class:`~anticipate.sim.lab.SimLab`).

    Attributes:
        entered: Phase -> simulated time it was first entered.
        current: The phases that held at the last sample.
    """

    def __init__(self, lab) -> None:
        self.lab = lab
        self.entered: dict[str, float] = {}
        self.current: frozenset[str] = frozenset()
        self._triggers: list[_Trigger] = []
        lab.world.add_step_hook(self.step, rate=PHASE_RATE)

    def at(self, phase: str, delay: float, fn: Callable[[float], None]) -> None:
        """Calls ``fn(now)`` once: at the first sample in ``phase`` at least ``delay`` s after the
        phase was first entered.

        Raises:
            ValueError: Not a phase of :data:`PHASES`.
        """
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        self._triggers.append(_Trigger(phase, float(delay), fn))

    def phases(self) -> frozenset[str]:
        """The phases that hold now."""
        lab = self.lab
        robot = lab.robot
        speed = float(np.hypot(*robot.robot.measured_velocity()[:2]))
        holding = any(robot.grasp_detected(a) for a in robot.arms)
        compliant = robot.compliance_enabled()
        out = set()
        if speed > MOVING_SPEED:
            out.add("moving")
            if holding:
                out.add("holding_moving")
                if not compliant:
                    out.add("pushing")
            elif not compliant:
                out.add("driving")
        carrier = lab.cocarrier
        if carrier is not None and carrier.state == "guide":
            out.add("guide")
        if "driving" in out:
            xy = robot.ground_truth_pose()[:2]
            skip = carrier.person.person_id if carrier is not None else None
            for pid, person in lab.world.people.items():
                if pid != skip and math.dist(person.root()[:2], xy) < NEAR_PERSON:
                    out.add("near_person")
                    break
        return frozenset(out)

    def step(self, dt: float) -> None:
        """The world step hook: samples the phases and fires the triggers that are due."""
        now = float(self.lab.world.time)
        self.current = self.phases()
        for phase in self.current:
            self.entered.setdefault(phase, now)
        for trigger in list(self._triggers):  # (a trigger may add one: it waits for the next sample)
            if trigger.fired or trigger.phase not in self.current:
                continue
            if now + 1e-9 >= self.entered[trigger.phase] + trigger.delay:
                trigger.fired = True
                trigger.fn(now)

    def close(self) -> None:
        """Stops sampling."""
        self.lab.world.remove_step_hook(self.step)
