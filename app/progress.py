"""How a long run tells the user where it is and when it ends: one status line.

::

    with Progress("bench carry", total_runs=40, runs_skipped=12) as progress:
        for n, record in enumerate(records, 1):
            sim += record["sim_time_s"]
            progress.update(runs_done=n, sim_time=sim, force=True)
    # bench carry: 15/40 runs (12 resumed), sim 152 s, wall 61 s, RTF 2.5, ~12 min left

    with Progress("demo lab", sim_limit=600.0) as progress:
        runner.run(600.0, on_tick=lambda t: progress.update(sim_time=t))
    # demo lab: sim 152 s, wall 61 s, RTF 2.5, <= 5.7 min left

The line shows the runs done of the total (the resumed ones counted among them), the simulated
time, the wall time since the :class:`Progress` was made, the real-time factor (simulated over
wall time) and an estimate of the wall time left. For runs that estimate is ``wall * left / done``
over the runs done since the :class:`Progress` was made; for one mission with a simulated time
limit it is ``(limit - sim) / RTF``, an upper bound (``<=``) because a mission usually ends before
its limit.

In simulation the mission's placement lines also show the truth:
:func:`with_true_placement` wraps the line handler so that ``placed table_1 in slot slot_t3
(estimate 0.018 m, 0.0 deg, ...)`` ends with ``; true 0.020 m, 0.1 deg`` (the object's true
pose against its slot).

On a terminal the line stays at the bottom and updates in place (:mod:`rich`), while the lines
written with :meth:`Progress.print` scroll above it; elsewhere (a log file, a pipe) the line is
written as plain text, at most once every ``min_interval`` seconds of wall time. It goes to stderr
by default: stdout carries the result tables.
"""

from __future__ import annotations

import math
import re
import sys
import time
from collections.abc import Callable, Sequence
from typing import TextIO

from numpy.typing import ArrayLike
from rich.console import Console
from rich.live import Live
from rich.text import Text

from anticipate.behaviors.layout import placement_errors
from anticipate.scene import Layout, Slot

__all__ = ["Progress", "format_duration", "with_true_placement"]

REFRESH_PER_SECOND = 2.0
"""How often the line on a terminal is redrawn (its wall time advances between updates), 1/s."""


def format_duration(seconds: float) -> str:
    """A duration for people: seconds below 3 min (``152 s``), minutes below 1.5 h (``3.5 min``),
    else hours (``2.1 h``); negative durations read as 0."""
    seconds = max(seconds, 0.0)
    if seconds < 179.5:
        return f"{seconds:.0f} s"
    if seconds < 5400.0:
        return f"{seconds / 60.0:.1f} min"
    return f"{seconds / 3600.0:.1f} h"


_PLACED = re.compile(r"placed (?P<object>\S+) in slot (?P<slot>\S+) \(estimate ")
"""A placement line of the mission (:class:`~anticipate.behaviors.layout.UpdateLayout`)."""


def with_true_placement(on_event: Callable[[str], None], true_pose: Callable[[str], ArrayLike],
                        slots: Layout | Sequence[Slot]) -> Callable[[str], None]:
    """``on_event`` whose placement lines end with the object's true error against its slot,
    ``; true 0.020 m, 0.1 deg`` (other lines unchanged; an object or slot it does not know:
    unchanged).

    Args:
        on_event: The line handler.
        true_pose: The true ``(x, y, theta)`` of an object by id (the simulator's); KeyError or
            ValueError for an object it does not know.
        slots: The mission's layout (its slots by id).
    """
    by_id = {s.slot_id: s for s in (slots.slots if isinstance(slots, Layout) else slots)}

    def handle(line: str) -> None:
        match = _PLACED.search(line)
        slot = by_id.get(match["slot"]) if match else None
        if match and slot is not None:
            try:
                pose = true_pose(match["object"])
            except (KeyError, ValueError):
                pose = None
            if pose is not None:
                trans, yaw = placement_errors(pose, slot, slot.cls)
                line = f"{line}; true {trans:.3f} m, {yaw:.1f} deg"
        on_event(line)

    return handle


def _is_terminal(stream: TextIO) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if isatty is not None else False
    except ValueError:  # a closed file
        return False


class Progress:
    """The status line of a bench (``total_runs``) or of one mission (``sim_limit``).

    Args:
        label: What runs (``bench carry``, ``demo lab``): the line's start.
        total_runs: The runs of the bench, the resumed ones included (None: no run count).
        runs_skipped: Runs already done before (on disk, resumed): counted as done, shown as
            ``(12 resumed)``, and left out of the estimate of the time left.
        sim_limit: Simulated time limit of one mission, s: the time left is estimated from it as
            an upper bound (ignored with ``total_runs``).
        stream: Where the line goes (default: ``sys.stderr``).
        interactive: Keep one line updating in place (default: when ``stream`` is a terminal).
        min_interval: Plain lines (not interactive): at most one per this many wall seconds,
            besides forced ones and the last.
        clock: Wall clock, s (tests pass their own).
    """

    def __init__(self, label: str, *, total_runs: int | None = None, runs_skipped: int = 0,
                 sim_limit: float | None = None, stream: TextIO | None = None,
                 interactive: bool | None = None, min_interval: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label = label
        self.total_runs = total_runs
        self.runs_skipped = runs_skipped
        self.sim_limit = sim_limit
        self.min_interval = min_interval
        self.stream: TextIO = stream if stream is not None else sys.stderr
        self.interactive = _is_terminal(self.stream) if interactive is None else interactive
        self._clock = clock
        self._start = clock()
        self._last_written = self._start
        self._last_text = ""
        self._runs_done = 0
        self._sim_time: float | None = None
        self._note = ""
        self._closed = False
        self._live: Live | None = None
        if self.interactive:
            console = Console(file=self.stream, force_terminal=True, highlight=False)
            self._live = Live(console=console, get_renderable=self._renderable,
                              refresh_per_second=REFRESH_PER_SECOND, transient=False,
                              redirect_stdout=False, redirect_stderr=False)
            self._live.start(refresh=True)

    # ---- state ----------------------------------------------------------------------------
    def update(self, *, runs_done: int | None = None, sim_time: float | None = None,
               note: str = "", force: bool = False) -> None:
        """New numbers; a value left None keeps the previous one.

        Args:
            runs_done: Runs finished since this :class:`Progress` was made (not the resumed).
            sim_time: Simulated time, s: of the mission so far, or the sum over the runs finished
                since this :class:`Progress` was made.
            note: A short text after the numbers, until the next update.
            force: Show the line now (e.g. when a run finished), whatever ``min_interval`` says.
        """
        if self._closed:
            return
        if runs_done is not None:
            self._runs_done = runs_done
        if sim_time is not None:
            self._sim_time = sim_time
        self._note = note
        if self._live is not None:
            if force:
                self._live.refresh()
            return
        now = self._clock()
        if force or now - self._last_written >= self.min_interval:
            self._write(now)

    def line(self) -> str:
        """The current status line (without a newline)."""
        return self._line(self._clock())

    def _line(self, now: float) -> str:
        wall = now - self._start
        parts = []
        if self.total_runs is not None:
            runs = f"{self.runs_skipped + self._runs_done}/{self.total_runs} runs"
            parts.append(runs + (f" ({self.runs_skipped} resumed)" if self.runs_skipped else ""))
        sim = self._sim_time
        if sim is not None:
            parts.append(f"sim {format_duration(sim)}")
        parts.append(f"wall {format_duration(wall)}")
        rtf = sim / wall if sim is not None and wall > 0 else None
        if rtf is not None:
            parts.append(f"RTF {rtf:.1f}" if rtf >= 1.0 else f"RTF {rtf:.2f}")
        left = self._left(wall, sim, rtf)
        if left is not None:
            parts.append(left)
        text = f"{self.label}: " + ", ".join(parts)
        return text + (f"; {self._note}" if self._note else "")

    def _left(self, wall: float, sim: float | None, rtf: float | None) -> str | None:
        """The estimate of the wall time left (None when nothing allows one)."""
        if self.total_runs is not None:
            done = self._runs_done
            remaining = self.total_runs - self.runs_skipped - done
            if done <= 0 or remaining <= 0:
                return None
            return f"~{format_duration(wall * remaining / done)} left"
        if self.sim_limit is not None and sim is not None and rtf is not None and rtf > 0:
            bound = (self.sim_limit - sim) / rtf
            return f"<= {format_duration(bound)} left" if math.isfinite(bound) else None
        return None

    # ---- output ---------------------------------------------------------------------------
    def print(self, text: str, *, file: TextIO | None = None) -> None:
        """Writes one line of the caller's output so that it scrolls above the status line.

        Args:
            text: The line.
            file: Where it goes (default: ``sys.stdout``). While the status line is live and
                ``file`` is a terminal too (or the status line's own stream), the text goes
                through the status line's console: on the terminal it lands above the line.
        """
        target = file if file is not None else sys.stdout
        if self._live is not None and not self._closed and (target is self.stream or _is_terminal(target)):
            self._live.console.print(Text(text))
        else:
            print(text, file=target, flush=True)

    def _renderable(self) -> Text:
        return Text(self.line(), no_wrap=True, overflow="ellipsis")

    def _write(self, now: float) -> None:
        text = self._line(now)
        self.stream.write(text + "\n")
        self.stream.flush()
        self._last_written = now
        self._last_text = text

    def close(self) -> None:
        """Shows the final line and ends the live display; a second call does nothing."""
        if self._closed:
            return
        self._closed = True
        if self._live is not None:
            self._live.stop()  # draws the line a last time and leaves it on the terminal
        elif self._line(self._clock()) != self._last_text:  # the last line written is not the final one
            self._write(self._clock())

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
