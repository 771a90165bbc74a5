"""Errors a user can fix: they print as one line (file, key, what is wrong) and exit with status 2."""

from __future__ import annotations

__all__ = ["UserError", "ValidationError"]


class UserError(Exception):
    """Bad input from the user (a file, a flag, a value). The CLI prints ``str(err)`` and exits 2."""


class ValidationError(UserError, ValueError):
    """An input that :mod:`anticipate.validation` rejected: ONE line
    ``"<file>: <dotted.key>: <problem>"`` (config, scenario, co-carrier and ROS 2 files each raise
    their own subclass)."""
