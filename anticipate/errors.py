"""Errors a user can fix: they print as one line (file, key, what is wrong) and exit with status 2."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """Bad input from the user (a file, a flag, a value). The CLI prints ``str(err)`` and exits 2."""
