"""The robot models' facts: one home for what the code knows of each robot's body.

Every number here is read off the robot's URDF, which :mod:`anticipate.robot.models.generate`
writes from the same constants (``robot/models/tiago.urdf``, ``robot/models/hsr.urdf``); the
simulator, the ROS 2 backend, scenarios, perception and the mission tree take them from here.

Arm joint configurations are predefined (paper Sec. III-E: "predefined joint space commands"):
:data:`HOME_JOINTS` and :data:`PREGRASP_JOINTS` are for the right arm of the TIAGo++-class robot
(``arm_right_1`` .. ``arm_right_7``: yaw, pitch, roll, pitch, roll, pitch, roll); the left arm
mirrors them about the sagittal plane (:func:`mirror_for_left`: the yaw and roll joints change
sign, :data:`ARM_JOINT_MIRRORED`). The pre-grasp configurations were solved by inverse kinematics
on that model for a grasp frame that approaches along ``base_link`` x (z = approach, y = up):
tables at (0.38, -0.25, 0.85) m, chairs at (0.40, -0.20, 0.90) m.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "MODELS_DIR",
    "RobotModel",
    "ROBOT_MODELS",
    "TIAGO",
    "HSR",
    "ARM_JOINT_MIRRORED",
    "HOME_JOINTS",
    "PREGRASP_JOINTS",
    "mirror_for_left",
    "arm_targets",
]

MODELS_DIR = Path(__file__).resolve().parent / "models"
"""Where the URDFs live (written by :mod:`anticipate.robot.models.generate`)."""

ARM_JOINT_MIRRORED: tuple[bool, ...] = (True, False, True, False, True, False, True)
"""Per joint of a 7-DoF arm, shoulder to wrist: does the left arm's joint change sign when it
mirrors the right arm's (rotations about z or x do, about y do not)?"""

HOME_JOINTS: tuple[float, ...] = (-0.1, 1.3, 0.0, -2.2, 0.0, 0.9, 0.0)
"""TIAGo++ right arm folded beside the torso, gripper at about (0.41, -0.19, 0.79) m in
``base_link``, rad."""

PREGRASP_JOINTS: dict[str, tuple[float, ...]] = {
    "table": (-0.036, 1.106, 0.382, -2.273, 0.399, 1.231, 1.251),
    "chair": (0.116, 0.906, 0.325, -2.241, 0.148, 1.339, 1.337),
}
"""TIAGo++ right arm forward, gripper level and pointing ahead, by object class, rad."""


def mirror_for_left(q: Sequence[float]) -> tuple[float, ...]:
    """The left arm's configuration that mirrors the right arm's ``q`` about the sagittal plane."""
    return tuple(-v if flip else v for v, flip in zip(q, ARM_JOINT_MIRRORED, strict=False))


def arm_targets(arms: Sequence[str], q_right: Sequence[float]) -> dict[str, list[float]]:
    """``{arm: joints}`` for ``arms`` from the right arm's configuration ``q_right``."""
    return {arm: list(mirror_for_left(q_right) if arm == "left" else q_right) for arm in arms}


@dataclass(frozen=True)
class RobotModel:
    """One robot model's body.

    Attributes:
        name: The model's name in scenario files (``robot.model``).
        urdf: Its URDF file.
        arms: Its arm names (a single-arm robot has only ``right``).
        footprint_radius: Radius of the base's collision cylinder in the URDF, m.
        home: Home joint positions of each arm, shoulder to wrist, rad.
    """

    name: str
    urdf: Path
    arms: tuple[str, ...]
    footprint_radius: float
    home: Mapping[str, tuple[float, ...]]


TIAGO = RobotModel(
    name="tiago",
    urdf=MODELS_DIR / "tiago.urdf",
    arms=("left", "right"),
    footprint_radius=0.27,
    home={"left": (0.1, 1.3, 0.0, -2.2, 0.0, 0.9, 0.0), "right": HOME_JOINTS},
)
"""The TIAGo++-class dual-arm robot: omnidirectional base, torso lift, two 7-DoF arms."""

HSR = RobotModel(
    name="hsr",
    urdf=MODELS_DIR / "hsr.urdf",
    arms=("right",),
    footprint_radius=0.22,
    home={"right": (1.0, 0.0, -1.0, 0.0, 0.0)},
)
"""The HSR-class robot: base, torso lift, one 5-DoF arm ``right``, head, laser."""

ROBOT_MODELS: dict[str, RobotModel] = {m.name: m for m in (TIAGO, HSR)}
"""Every robot model by name."""
