"""Test doubles for tick-level behavior-tree tests (not a backend): the scripted world
(:class:`ScriptedRobot`, its actions, :func:`lab_world`) and scripted people."""

from anticipate.testing.people import standing_person
from anticipate.testing.scripted import ScriptedRobot, lab_world
from anticipate.testing.scripted_actions import ScriptedAction, ScriptedNavigation

__all__ = ["ScriptedAction", "ScriptedNavigation", "ScriptedRobot", "lab_world", "standing_person"]
