"""Test doubles for tick-level behavior-tree tests (not a backend)."""

from anticipate.testing.scripted import (
    ScriptedAction, ScriptedNavigation, ScriptedRobot, lab_world, standing_person)

__all__ = ["ScriptedAction", "ScriptedNavigation", "ScriptedRobot", "lab_world", "standing_person"]
