"""The room generator behind ``anticipate scenario generate``: scenario files nobody tuned.

:func:`generate` makes a scenario (the schema of ``docs/scenarios.md``) from a seed and
:class:`GeneratorOptions`: a rectangular or L-shaped room (:mod:`.room`) with occluding walls, a
layout of table and chair slots in an arrangement (:mod:`.layouts`) with the floor the robot and
the co-carrier need round them (:mod:`.furniture`), the pickup areas and their furniture, the
robot, the co-carrier and scripted walkers (:mod:`.people`), and external cameras placed so that
two of them see every point of the areas and the floor between them (:mod:`.coverage`,
:mod:`.cameras`). It checks what it made (the scenario loader, reachability on the static map:
:mod:`.reach`) and writes it as text (:mod:`.emit`).
"""

from anticipate.app.scenario_generator.generate import MAX_ATTEMPTS, GeneratedScenario, generate
from anticipate.app.scenario_generator.options import GeneratorError, GeneratorOptions

__all__ = ["MAX_ATTEMPTS", "GeneratedScenario", "GeneratorError", "GeneratorOptions", "generate"]
