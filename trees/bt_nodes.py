"""Control nodes with BehaviorTree.CPP's semantics where py_trees has none of the same.

Tree files (:mod:`anticipate.trees.xml_reader`) use these for three BT.CPP v4 IDs, and for the
project's ``PyRetry``:

- :class:`Parallel` (``Parallel``): success and failure thresholds; a child that finished is not
  ticked again until the node restarts, and the thresholds are checked after each child, so the
  children after the deciding one are not ticked in that tick. py_trees' ``Parallel`` ticks
  every child first and fails on any failure.
- :class:`RetryUntilSuccessful` (``RetryUntilSuccessful``): a failed child is ticked again *in
  the same tick*, up to ``num_attempts`` times. py_trees' ``Retry`` returns RUNNING after a
  failure and starts the child again on the next tick.
- :class:`Timeout` (``Timeout``): fails and stops its child when it has run ``msec`` on the
  robot's clock (simulated time in simulation). py_trees' ``Timeout`` measures wall time.
- :class:`Retry` (``PyRetry``): py_trees' ``Retry`` (RUNNING after a failure, the child starts
  again on the next tick), whose count may be 0 (it fails at once) or given as retries after the
  first attempt (``num_retries``), the form of the config's counts of retries.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, Protocol

import py_trees
from py_trees.common import Status

__all__ = ["Parallel", "RetryUntilSuccessful", "Retry", "Timeout", "parallel_threshold"]


def parallel_threshold(count: int, children: int) -> int:
    """A threshold of :class:`Parallel` as a number of children: a negative ``count`` counts
    from the number of children (-1: all of them), as in BT.CPP."""
    return max(children + count + 1, 0) if count < 0 else count


class Parallel(py_trees.composites.Composite):
    """Ticks its children in order until ``success_count`` succeeded or ``failure_count`` failed.

    Status:
        * SUCCESS: ``success_count`` children succeeded (the running ones are stopped).
        * FAILURE: ``failure_count`` children failed, or too few are left to succeed.
        * RUNNING: otherwise.

    Args:
        name: Node name.
        success_count: Children that must succeed (-1: all).
        failure_count: Children whose failure fails the node (-1: all).
        children: The children.
    """

    def __init__(self, name: str, success_count: int = -1, failure_count: int = 1,
                 children: Sequence[py_trees.behaviour.Behaviour] | None = None) -> None:
        super().__init__(name, list(children) if children is not None else None)
        self.success_count = int(success_count)
        self.failure_count = int(failure_count)
        self._completed: set[int] = set()
        self._successes = 0
        self._failures = 0

    def _clear(self) -> None:
        self._completed = set()
        self._successes = 0
        self._failures = 0

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self._clear()
            self.initialise()
        n = len(self.children)
        need_success = parallel_threshold(self.success_count, n)
        need_failure = parallel_threshold(self.failure_count, n)
        new_status = Status.RUNNING
        for i, child in enumerate(self.children):
            if i not in self._completed:
                self.current_child = child
                yield from child.tick()
                if child.status == Status.SUCCESS:
                    self._completed.add(i)
                    self._successes += 1
                elif child.status == Status.FAILURE:
                    self._completed.add(i)
                    self._failures += 1
            if self._successes >= need_success:
                new_status = Status.SUCCESS
                break
            if n - self._failures < need_success or self._failures == need_failure:
                new_status = Status.FAILURE
                break
        self.feedback_message = f"{self._successes} succeeded, {self._failures} failed of {n}"
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def stop(self, new_status: Status = Status.INVALID) -> None:
        for child in self.children:
            if child.status == Status.RUNNING:
                child.stop(Status.INVALID)
        self._clear()
        super().stop(new_status)


class RetryUntilSuccessful(py_trees.decorators.Decorator):
    """Ticks a failed child again in the same tick, up to ``num_attempts`` attempts.

    Status:
        * SUCCESS: the child succeeded.
        * RUNNING: the child is running.
        * FAILURE: the child failed ``num_attempts`` times in a row (at once for 0 attempts).

    Args:
        name: Node name.
        child: The decorated child.
        num_attempts: Attempts before it fails.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, num_attempts: int) -> None:
        super().__init__(name=name, child=child)
        self.num_attempts = int(num_attempts)
        self.attempts = 0

    def initialise(self) -> None:
        self.attempts = 0

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        new_status = Status.FAILURE
        while self.attempts < self.num_attempts:
            yield from self.decorated.tick()
            child = self.decorated.status
            if child == Status.SUCCESS:
                self.attempts = 0
                new_status = Status.SUCCESS
                break
            if child == Status.RUNNING:
                new_status = Status.RUNNING
                break
            self.attempts += 1
        self.feedback_message = f"{new_status.value} after {self.attempts} failed attempt(s) of {self.num_attempts}"
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        return self.status


class Retry(py_trees.decorators.Retry):
    """py_trees' ``Retry``: a failed child is started again on the next tick, up to
    ``num_failures`` failures.

    Beyond py_trees' own: ``num_failures = 0`` fails at once without ticking the child (no attempt
    at all, as a config's ``chair.max_regrasps: 0`` asks), and the count may be given as
    ``num_retries``, the retries after the first attempt (``num_failures = num_retries + 1``).

    Status:
        * RUNNING: the child runs, or failed fewer than ``num_failures`` times.
        * SUCCESS: the child succeeded.
        * FAILURE: the child failed ``num_failures`` times (at once for 0).

    Args:
        name: Node name.
        child: The decorated child.
        num_failures: Failures before it fails (None: given as ``num_retries``).
        num_retries: Retries after the first attempt (None: given as ``num_failures``).

    Raises:
        ValueError: Both or neither count given, or a negative one.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, num_failures: int | None = None,
                 num_retries: int | None = None) -> None:
        if (num_failures is None) == (num_retries is None):
            raise ValueError("give num_failures or num_retries (one of them)")
        failures = int(num_retries) + 1 if num_retries is not None else int(num_failures or 0)
        if failures < 0 or (num_retries is not None and num_retries < 0):
            raise ValueError(f"{name!r}: a negative count of failures or retries")
        super().__init__(name, child, failures)
        self.num_retries = None if num_retries is None else int(num_retries)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.num_failures > 0:
            yield from super().tick()
            return
        self.feedback_message = "no attempt allowed (num_failures 0)"
        self.stop(Status.FAILURE)
        yield self


class Clock(Protocol):
    """What :class:`Timeout` needs of the robot: its clock."""

    def now(self) -> float: ...


class Timeout(py_trees.decorators.Decorator):
    """Fails, stopping its child, when the child has run ``msec`` milliseconds on the robot's clock.

    The time starts at the node's first tick; a tick at or after ``msec`` finds the child still
    running, stops it and fails without ticking it. ``msec = 0`` never times out.

    Status:
        * the child's status before the time is up;
        * FAILURE: the time is up.

    Args:
        name: Node name.
        child: The decorated child.
        msec: The time limit, ms.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, msec: int) -> None:
        super().__init__(name=name, child=child)
        self.msec = int(msec)
        self._clock: Clock | None = None
        self._start = 0.0

    def setup(self, **kwargs: Any) -> None:
        """Takes ``robot`` (its clock, required to tick) from the tree's setup."""
        if kwargs.get("robot") is not None:
            self._clock = kwargs["robot"]

    def _now(self) -> float:
        if self._clock is None:
            raise RuntimeError(f"{self.name!r} has no clock: call py_trees.trees.setup(root, robot=...) "
                               "before ticking")
        return self._clock.now()

    def initialise(self) -> None:
        self._start = self._now()

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status == Status.RUNNING and self.msec > 0 and self._now() - self._start >= self.msec / 1000.0:
            self.feedback_message = f"timed out after {self.msec} ms"
            self.stop(Status.FAILURE)
            yield self
            return
        yield from super().tick()  # initialise (the start) when not running, then the child

    def update(self) -> Status:
        return self.decorated.status
