"""The application: the command line, the mission runner, reports and ground-truth metrics.

This is the roof of the project (see ``docs/architecture.md``): it may import every layer below
it; nothing below imports it.
"""
