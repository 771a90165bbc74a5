"""Subcommands of the ``anticipate`` console script: one module each, see :mod:`anticipate.app.cli`.

Each module defines ``add_parser(subparsers, name)`` which adds its parser and sets
``func=run`` on it, and ``run(args) -> int``. Command modules import heavy dependencies
(pybullet, rclpy) inside ``run`` only.
"""
