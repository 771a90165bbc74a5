"""A buffer of the robot's coordinate frames as ``/tf`` and ``/tf_static`` publish them.

tf2_ros is not on PyPI, so the backend keeps a tree of frames of its own: every frame but a root
has one parent and, on the edge to it, either one static transform (valid at all times) or a
history of stamped dynamic transforms (the last ``cache_time`` seconds of them). A lookup walks
from both frames up to their common ancestor and composes the edges, each dynamic one
interpolated at the asked time (linear in translation, slerp in rotation:
:func:`anticipate.se3.interpolate`). Times outside an edge's history are refused, never
extrapolated. Pure Python and numpy, no rclpy: the messages are
:mod:`~anticipate.robot.ros2.tf_messages`'.

A transform on the edge ``parent -> child`` is the pose of ``child`` in ``parent`` (it maps the
child's coordinates into the parent's), as in ``geometry_msgs/TransformStamped``.
"""

from __future__ import annotations

import bisect
import threading
from dataclasses import dataclass, field

import numpy as np

from anticipate.se3 import Matrix, interpolate, inverse

__all__ = [
    "TfError",
    "UnknownFrameError",
    "ConnectivityError",
    "ExtrapolationError",
    "CycleError",
    "FrameConflictError",
    "TfBuffer",
]

DEFAULT_CACHE_TIME = 10.0
"""How long dynamic transforms are kept per frame, s (tf2's default)."""


class TfError(LookupError):
    """A transform that the buffer cannot give or refuses to take; the text says which and why."""


class UnknownFrameError(TfError):
    """A frame that no transform has named."""


class ConnectivityError(TfError):
    """Two frames in different trees: no chain of transforms joins them."""


class ExtrapolationError(TfError):
    """A time outside the interval an edge's transforms cover (the message gives the interval)."""


class CycleError(TfError):
    """A transform that would make a frame its own ancestor."""


class FrameConflictError(TfError):
    """A transform that contradicts the tree: a second parent for a frame, or a dynamic transform
    on a static edge."""


@dataclass
class _Edge:
    """The edge from a frame to its parent: a static transform or a history sorted by stamp."""

    parent: str
    static: Matrix | None = None
    stamps: list[float] = field(default_factory=list)
    transforms: list[Matrix] = field(default_factory=list)

    def interval(self) -> tuple[float, float]:
        return self.stamps[0], self.stamps[-1]

    def at(self, time: float) -> Matrix:
        """The transform at ``time``, which lies in :meth:`interval` (exact at a stamp)."""
        i = bisect.bisect_left(self.stamps, time)
        if self.stamps[i] == time:
            return self.transforms[i]
        t0, t1 = self.stamps[i - 1], self.stamps[i]
        return interpolate(self.transforms[i - 1], self.transforms[i], (time - t0) / (t1 - t0))


class TfBuffer:
    """A tree of frames with static and time-stamped transforms; safe to use from several threads.

    Args:
        cache_time: How long dynamic transforms are kept per frame, s: an edge's transforms older
            than its newest by more than this are dropped.
    """

    def __init__(self, cache_time: float = DEFAULT_CACHE_TIME) -> None:
        if not cache_time > 0.0:
            raise ValueError(f"cache_time must be positive, got {cache_time}")
        self.cache_time = float(cache_time)
        self._edges: dict[str, _Edge] = {}  # by child frame
        self._frames: set[str] = set()
        self._lock = threading.Lock()

    # ---- writing ------------------------------------------------------------------------------
    def set_transform(self, parent: str, child: str, stamp: float, matrix: Matrix, static: bool = False) -> None:
        """Adds the pose ``matrix`` (``(4, 4)``) of ``child`` in ``parent`` at ``stamp`` (s).

        A static transform replaces the edge's transform for all times; a dynamic one joins the
        edge's history (replacing one of the same stamp), and the history keeps ``cache_time``
        seconds behind its newest stamp.

        Raises:
            CycleError: ``child`` is ``parent`` or one of its ancestors.
            FrameConflictError: ``child`` already has another parent, or a static transform and
                this one is dynamic.
            ValueError: ``matrix`` is not a finite ``(4, 4)`` array, a frame name is empty or the
                stamp is not finite.
        """
        m = np.array(matrix, dtype=float)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"transform {parent!r} -> {child!r}: not a finite 4x4 matrix")
        if not parent or not child:
            raise ValueError(f"transform {parent!r} -> {child!r}: empty frame name")
        stamp = float(stamp)
        if not np.isfinite(stamp):
            raise ValueError(f"transform {parent!r} -> {child!r}: stamp {stamp} is not finite")
        with self._lock:
            self._check_edge(parent, child, static)
            edge = self._edges.get(child)
            if edge is None:
                edge = self._edges[child] = _Edge(parent)
                self._frames.update((parent, child))
            if static:
                edge.static = m
                edge.stamps.clear()
                edge.transforms.clear()
                return
            i = bisect.bisect_left(edge.stamps, stamp)
            if i < len(edge.stamps) and edge.stamps[i] == stamp:
                edge.transforms[i] = m
            else:
                edge.stamps.insert(i, stamp)
                edge.transforms.insert(i, m)
            drop = bisect.bisect_left(edge.stamps, edge.stamps[-1] - self.cache_time)
            del edge.stamps[:drop], edge.transforms[:drop]

    def _check_edge(self, parent: str, child: str, static: bool) -> None:
        edge = self._edges.get(child)
        if edge is not None and edge.parent != parent:
            raise FrameConflictError(f"transform {parent!r} -> {child!r}: {child!r} already has the "
                                     f"parent {edge.parent!r}")
        if edge is not None and edge.static is not None and not static:
            raise FrameConflictError(f"transform {parent!r} -> {child!r}: dynamic, but the edge is static")
        if edge is None:
            frame: str | None = parent
            while frame is not None:
                if frame == child:
                    raise CycleError(f"transform {parent!r} -> {child!r}: {child!r} would be its own ancestor")
                up = self._edges.get(frame)
                frame = up.parent if up is not None else None

    def clear(self) -> None:
        """Forgets every frame and transform."""
        with self._lock:
            self._edges.clear()
            self._frames.clear()

    # ---- reading ------------------------------------------------------------------------------
    def frames(self) -> list[str]:
        """Every frame a transform has named, sorted."""
        with self._lock:
            return sorted(self._frames)

    def parent(self, frame: str) -> str | None:
        """The parent of ``frame`` (``None`` for a root).

        Raises:
            UnknownFrameError: No transform has named ``frame``.
        """
        with self._lock:
            self._require(frame)
            edge = self._edges.get(frame)
            return edge.parent if edge is not None else None

    def latest_common_time(self, target: str, source: str) -> float | None:
        """The latest time at which every edge between the two frames is known (``None`` when
        the chain is static only: then every time is).

        Raises:
            UnknownFrameError, ConnectivityError: See :meth:`lookup`.
            ExtrapolationError: The edges' intervals do not overlap.
        """
        with self._lock:
            return self._common_time(target, source, self._chain(target, source))

    def lookup(self, target: str, source: str, time: float | None = None) -> Matrix:
        """``(4, 4)`` pose of ``source`` in ``target`` at ``time`` (s): it maps coordinates in
        ``source`` into ``target``.

        Args:
            target: The frame to express the pose in.
            source: The frame whose pose is wanted.
            time: When; ``None`` for the latest time at which every edge of the chain is known
                (:meth:`latest_common_time`).

        Raises:
            UnknownFrameError: A frame no transform has named.
            ConnectivityError: The frames lie in different trees.
            ExtrapolationError: ``time`` lies outside a dynamic edge's interval (into the past or
                the future), or with ``time=None`` the edges' intervals do not overlap.
        """
        with self._lock:
            up_target, up_source = self._chain(target, source)
            if time is None:
                latest = self._common_time(target, source, (up_target, up_source))
                time = 0.0 if latest is None else latest  # a static chain holds at every time
            what = f"{source!r} in {target!r}"
            ancestor_target = self._compose(up_target, time, what)
            ancestor_source = self._compose(up_source, time, what)
        return inverse(ancestor_target) @ ancestor_source

    def can_transform(self, target: str, source: str, time: float | None = None) -> bool:
        """Whether :meth:`lookup` with the same arguments would succeed."""
        try:
            self.lookup(target, source, time)
        except TfError:
            return False
        return True

    # ---- the chain ----------------------------------------------------------------------------
    def _require(self, frame: str) -> None:
        if frame not in self._frames:
            names = sorted(self._frames)
            known = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
            raise UnknownFrameError(f"unknown frame {frame!r} (known: {known or 'none'})")

    def _ancestors(self, frame: str) -> list[str]:
        """``frame``, its parent, its parent's parent, ... up to the root."""
        out = [frame]
        edge = self._edges.get(frame)
        while edge is not None:
            out.append(edge.parent)
            edge = self._edges.get(edge.parent)
        return out

    def _chain(self, target: str, source: str) -> tuple[list[str], list[str]]:
        """The frames from ``target`` and from ``source`` up to (not including) their common
        ancestor."""
        self._require(target)
        self._require(source)
        up_target = self._ancestors(target)
        up_source = self._ancestors(source)
        if up_target[-1] != up_source[-1]:
            raise ConnectivityError(f"{source!r} (tree of {up_source[-1]!r}) and {target!r} (tree of "
                                    f"{up_target[-1]!r}) are not connected")
        while len(up_target) > 1 and len(up_source) > 1 and up_target[-2] == up_source[-2]:
            up_target.pop()
            up_source.pop()
        return up_target[:-1], up_source[:-1]

    def _common_time(self, target: str, source: str, chain: tuple[list[str], list[str]]) -> float | None:
        dynamic = [(child, self._edges[child]) for child in (*chain[0], *chain[1])
                   if self._edges[child].static is None]
        if not dynamic:
            return None
        start_child, start_edge = max(dynamic, key=lambda ce: ce[1].stamps[0])
        end_child, end_edge = min(dynamic, key=lambda ce: ce[1].stamps[-1])
        if start_edge.stamps[0] > end_edge.stamps[-1]:
            raise ExtrapolationError(
                f"{source!r} in {target!r}: no common time: {end_child!r} in {end_edge.parent!r} is known "
                f"until {end_edge.stamps[-1]:.3f} s, {start_child!r} in {start_edge.parent!r} only from "
                f"{start_edge.stamps[0]:.3f} s")
        return end_edge.stamps[-1]

    def _compose(self, frames: list[str], time: float, what: str) -> Matrix:
        """Pose of ``frames[0]`` in the parent of ``frames[-1]``: the edges' product, top down."""
        out = np.eye(4)
        for child in reversed(frames):
            edge = self._edges[child]
            if edge.static is not None:
                out = out @ edge.static
                continue
            start, end = edge.interval()
            if not start <= time <= end:
                direction = "the future" if time > end else "the past"
                raise ExtrapolationError(
                    f"{what} at {time:.3f} s: extrapolation into {direction}: {child!r} in "
                    f"{edge.parent!r} is known from {start:.3f} to {end:.3f} s")
            out = out @ edge.at(time)
        return out
