"""The arm kinematics :class:`~anticipate.robot.ros2.backend.Ros2Robot` needs: end-effector poses
for the state and inverse kinematics for Cartesian paths.

:class:`ArmKinematics` is what the backend asks of any solver; :class:`PerArmKinematics` adapts the
project's pinocchio solvers (:class:`anticipate.control.kinematics.ArmKinematics`, one per arm)
to it and, being recognised by the backend, also enables the dense chained IK of
:class:`anticipate.control.trajectory.CartesianPath`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:  # the solver's module loads pinocchio: only its type is needed here
    from anticipate.control.kinematics import ArmKinematics as ArmSolver

__all__ = ["ArmKinematics", "PerArmKinematics"]


class ArmKinematics(Protocol):
    """What the backend needs for end-effector poses and Cartesian paths (e.g. pinocchio)."""

    def forward(self, arm: str, q: np.ndarray) -> np.ndarray:
        """``(4, 4)`` grasp-frame pose in ``base_link`` for the 7 joint positions ``q``."""

    def inverse(self, arm: str, target: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """7 joint positions reaching ``target`` within joint limits, or None."""


class PerArmKinematics:
    """Adapts one solver per arm (``fk(q, torso=)`` and ``ik(target, seed, torso=)`` returning an
    object with ``q`` and ``ok``, as :class:`anticipate.control.kinematics.ArmKinematics`) to
    :class:`ArmKinematics`.

    Args:
        solvers: By arm name.
        torso: Returns the current torso lift (None: the solver's own value).
    """

    def __init__(self, solvers: Mapping[str, ArmSolver],
                 torso: Callable[[], float | None] | None = None) -> None:
        self.solvers = dict(solvers)
        self.torso = torso

    def torso_lift(self) -> float | None:
        """The current torso lift, m (None: each solver's own value)."""
        return None if self.torso is None else self.torso()

    def forward(self, arm: str, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.solvers[arm].fk(np.asarray(q, dtype=float).tolist(),
                                               torso=self.torso_lift()), dtype=float)

    def inverse(self, arm: str, target: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        result = self.solvers[arm].ik(target, np.asarray(seed, dtype=float).tolist(),
                                      torso=self.torso_lift())
        return np.asarray(result.q, dtype=float) if result.ok else None
