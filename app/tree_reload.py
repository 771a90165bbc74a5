"""Reloading a changed tree file while the mission runs (``anticipate run --tree FILE --reload``).

::

    reloader = TreeReloader(runner, "mission.xml", on_event=print)
    runner.tree.add_pre_tick_handler(reloader.pre_tick)     # checked before every tick

Before each tick :class:`TreeReloader` looks at the tree file and the files it includes (their
size and modification time; a file whose text did not change is no change):

- A changed file is loaded at once, validated as every loader does
  (:func:`anticipate.trees.xml_reader.load_tree`, with the run's config). An invalid one is one
  warning line ``<file>:<line>: <problem> (the running tree is kept)``; the running tree goes on,
  and the file is read again when it changes again.
- A valid new tree replaces the running one (:meth:`anticipate.app.runner.MissionRunner.replace_tree`)
  at the first tick at which no action is in progress (:func:`action_in_progress`): no leaf is
  RUNNING with an open action handle (a navigation, an arm, gripper or head motion), the grippers
  hold nothing, the arms are not compliant (no carry) and the base stands still (the leaves that
  drive the base themselves: backing away, pushing a chair, aligning to an object). Until then the
  running tree goes on; a newer change replaces the pending tree.

A reload stops the running tree and starts the new one from its root on the blackboard as it is:
the mission goes on with the slots still to fill (a task that was under way starts again). The
runner's events report it, and the recording's first tick line of the new tree carries its
structure (``"reload"``); its nodes at the paths of the old tree keep their ids
(:mod:`anticipate.trees.ids`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import py_trees
from py_trees.common import Status

from anticipate.app.runner import MissionRunner
from anticipate.behaviors.perception import Perceiver
from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.robot.interface import ActionHandle, RobotInterface
from anticipate.trees.palette import PALETTE
from anticipate.trees.xml_document import TreeDocument
from anticipate.trees.xml_parse import TreeFileError, parse_xml, read_text
from anticipate.trees.xml_reader import load_tree

__all__ = ["TreeReloader", "action_in_progress", "tree_files", "MOVING_SPEED", "MOVING_TURN_RATE"]

MOVING_SPEED = 0.02
"""Base speed above which the base counts as moving (no reload), m/s."""

MOVING_TURN_RATE = 0.05
"""Base turn rate above which the base counts as moving (no reload), rad/s."""


def action_in_progress(root: py_trees.behaviour.Behaviour, robot: RobotInterface) -> str | None:
    """Why the tree under ``root`` may not be replaced now (see the module docstring), or None."""
    for node in root.iterate():
        handle = getattr(node, "handle", None)
        if node.status is Status.RUNNING and isinstance(handle, ActionHandle) and not handle.done:
            return f"{node.name!r} runs an action"
    if robot.compliance_enabled():
        return "the arms are compliant (a carry)"
    held = [arm for arm in robot.arms if robot.grasp_detected(arm)]
    if held:
        return f"the {' and '.join(held)} gripper holds something"
    try:
        velocity = robot.state().velocity
    except UserError:
        return "the robot's state is not available"
    if math.hypot(velocity[0], velocity[1]) > MOVING_SPEED or abs(velocity[2]) > MOVING_TURN_RATE:
        return "the base moves"
    return None


def tree_files(path: str | Path) -> list[Path]:
    """The tree file ``path`` and every file it includes (resolved paths).

    Raises:
        TreeFileError: The file (or one it includes) is not a valid tree file.
    """
    doc = TreeDocument(parse_xml(read_text(path), str(path)), PALETTE, path=path)
    return [Path(path).resolve(), *doc.files]


def _stamp(path: Path) -> tuple[int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size, st.st_ino)


def _text(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except OSError:
        return None


class TreeReloader:
    """Replaces the runner's tree by the tree file's when the file changed (module docstring).

    Args:
        runner: The runner whose tree the file's replaces.
        path: The tree file (the one the running tree was loaded from).
        config: The config a new tree is loaded with (default: the runner's).
        perceive: The perceiver of a new tree's grasp (onboard perception when None).
        on_event: Called with each line: a change found, a reload waiting, a warning.

    Attributes:
        reloads: Trees replaced so far.
        pending: A valid new tree waiting for no action to be in progress (None: none).
    """

    def __init__(self, runner: MissionRunner, path: str | Path, *, config: Config | None = None,
                 perceive: Perceiver | None = None, on_event: Callable[[str], None] | None = None) -> None:
        self.runner = runner
        self.path = Path(path)
        self.config = config or runner.config
        self.perceive = perceive
        self.on_event = on_event or (lambda line: None)
        self.reloads = 0
        self.pending: py_trees.behaviour.Behaviour | None = None
        self._waiting: str | None = None
        self._watch(tree_files(self.path))
        self._texts = {path: _text(path) for path in self._files}

    def _watch(self, files: list[Path]) -> None:
        self._files = files
        self._stamps = [_stamp(path) for path in files]

    def pre_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        """A pre-tick handler of the runner's tree: :meth:`check`."""
        self.check()

    def check(self) -> bool:
        """Reads a changed file, and replaces the tree when a new one is due and no action is in
        progress; True when it did."""
        if [_stamp(path) for path in self._files] != self._stamps:
            self._changed()
        if self.pending is None:
            return False
        busy = action_in_progress(self.runner.root, self.runner.robot)
        if busy is not None:
            if busy != self._waiting:
                self.on_event(f"{self.path}: the new tree waits until no action is in progress ({busy})")
            self._waiting = busy
            return False
        root, self.pending, self._waiting = self.pending, None, None
        self.runner.replace_tree(root, source=str(self.path))
        self.reloads += 1
        return True

    def _changed(self) -> None:
        self._stamps = [_stamp(path) for path in self._files]
        texts = {path: _text(path) for path in self._files}
        if texts == self._texts:
            return  # touched, not changed
        self._texts = texts
        try:
            root = load_tree(self.path, config=self.config, perceive=self.perceive)
            files = tree_files(self.path)
        except TreeFileError as exc:
            self.pending = None
            self.on_event(f"warning: {exc} (the running tree is kept)")
            return
        self._watch(files)
        self._texts = {path: _text(path) for path in files}
        self.pending = root
        self.on_event(f"{self.path}: changed, the new tree is valid ({sum(1 for _ in root.iterate())} nodes)")
