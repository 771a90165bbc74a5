"""The furniture's facts: one home for the nominal size and mass of each object class.

Scenario files may give an object its own size; everything that has no measured size (a layout
slot's footprint, a table seen before its size is estimated, the simulator's default models)
uses these.
"""

from __future__ import annotations

__all__ = ["FURNITURE_SIZE", "FURNITURE_MASS", "TABLE_SIZE", "CHAIR_SIZE"]

TABLE_SIZE: tuple[float, float, float] = (1.6, 0.8, 0.75)
"""A table's ``(length, width, height)``, m: the height is the table top's."""

CHAIR_SIZE: tuple[float, float, float] = (0.5, 0.5, 0.9)
"""A chair's ``(length, width, height)``, m: the height is the backrest top's."""

FURNITURE_SIZE: dict[str, tuple[float, float, float]] = {"table": TABLE_SIZE, "chair": CHAIR_SIZE}
"""``(length, width, height)`` per object class (the values of ``ObjectClass``), m."""

FURNITURE_MASS: dict[str, float] = {"table": 15.0, "chair": 5.0}
"""Mass per object class, kg."""
