"""The built-in trees as BT.CPP v4 XML files (package data): :mod:`anticipate.trees.builtin` loads
them, ``docs/trees.md`` describes the format."""

__all__: list[str] = []
