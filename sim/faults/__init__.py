"""Fault injection into the simulated lab, for ``anticipate bench faults``
(:mod:`anticipate.experiments.faults`).

One module per family, each injecting through the simulated world or the robot backend's own
ports, never through the tree:

- :mod:`~anticipate.sim.faults.scene`: the scene model the robot reads (person tracks dropped, an
  object estimate off, the whole model late);
- :mod:`~anticipate.sim.faults.sensors`: an external camera with NaN keypoints or dead, odometry
  frozen; probes of the base's commands and of a stale state;
- :mod:`~anticipate.sim.faults.world`: a box in the robot's way, a person walking straight at it,
  a grasp slip, the co-carrier letting go;
- :mod:`~anticipate.sim.faults.phases`: the phases of a run and triggers on them;
- :mod:`~anticipate.sim.faults.plan`: one fault per run, its seeded parameters and whether it
  took effect.
"""

from anticipate.sim.faults.phases import PHASES, PhaseWatch
from anticipate.sim.faults.plan import INJECTORS, FaultContext, Injection, plan_fault
from anticipate.sim.faults.scene import SceneFaults
from anticipate.sim.faults.sensors import BaseCommandProbe, CameraFault, StaleProbe, busiest_camera
from anticipate.sim.faults.world import StraightWalker, free_spot, laser_sees, spot_ahead

__all__ = [
    "PHASES",
    "PhaseWatch",
    "INJECTORS",
    "FaultContext",
    "Injection",
    "plan_fault",
    "SceneFaults",
    "BaseCommandProbe",
    "CameraFault",
    "StaleProbe",
    "busiest_camera",
    "StraightWalker",
    "free_spot",
    "laser_sees",
    "spot_ahead",
]
