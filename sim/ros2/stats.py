"""What :class:`~anticipate.sim.ros2.bridge.SimBridge` measured while it ran."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["BridgeStats"]


@dataclass
class BridgeStats:
    """What the bridge measured.

    Attributes:
        sim_time: Simulated seconds stepped.
        wall_time: Wall seconds of :meth:`SimBridge.run <anticipate.sim.ros2.bridge.SimBridge.run>`
            so far.
        steps: Physics steps.
        commands: Base commands received.
        goals: Navigation goals received.
        trajectories: Joint trajectories executed (by kind: arm, head, gripper).
        rejected: Commands ignored (unknown joints, stale cmd_vel after a newer goal...).
        cmd_latency: Base-command header stamp to its callback in the bridge, s (wall-clock mode
            only: both clocks are the same host's).
        renders: Head-camera frames published.
        rtf_windows: Real-time factors of the periodic reports.
    """

    sim_time: float = 0.0
    wall_time: float = 0.0
    steps: int = 0
    commands: int = 0
    goals: int = 0
    trajectories: dict[str, int] = field(default_factory=lambda: {"arm": 0, "head": 0, "gripper": 0})
    rejected: int = 0
    cmd_latency: list[float] = field(default_factory=list)
    renders: int = 0
    rtf_windows: list[float] = field(default_factory=list)

    @property
    def rtf(self) -> float:
        """Simulated over wall seconds (NaN before any wall time)."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else float("nan")
