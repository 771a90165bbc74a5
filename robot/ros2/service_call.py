"""The handle of an asynchronous ROS 2 service call whose response has ``success`` and
``message`` (``std_srvs/SetBool``, ``std_srvs/Trigger``).

:class:`~anticipate.robot.ros2.backend.Ros2Robot` calls ``topics.compliance_service``
(``std_srvs/SetBool``, out) this way. Statuses of :class:`ServiceCallHandle`:

- ``RUNNING``: no response yet;
- ``SUCCEEDED``: the response said ``success`` (its ``message`` in the status message);
- ``FAILED`` ``service_refused``: the response said not ``success``, or the call raised;
- ``FAILED`` ``service_timeout``: no response within ``timeout`` s of the node clock (the call is
  then cancelled);
- ``CANCELLED``: :meth:`ServiceCallHandle.cancel` (the future is cancelled; the server may still
  act on the request).

A handle for a service that was not available when asked is a
:class:`~anticipate.robot.interface.FinishedHandle` (``service_unavailable``) instead.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.task import Future

from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus

__all__ = ["ServiceCallHandle"]


class ServiceCallHandle(ActionHandle):
    """An asynchronous service call; :meth:`status` polls the future.

    Args:
        future: What ``client.call_async`` returned.
        what: What was asked, for the messages.
        timeout: Seconds of ``now`` to wait for the response.
        now: The clock of the node that called, s.
    """

    def __init__(self, future: Future, what: str, timeout: float, now: Callable[[], float]) -> None:
        self._future = future
        self._what = what
        self._now = now
        self._deadline = now() + timeout
        self._final: ActionStatus | None = None

    def status(self) -> ActionStatus:
        if self._final is not None:
            return self._final
        if self._future.done():
            exc = self._future.exception()
            res = None if exc is not None else self._future.result()
            if res is not None and res.success:
                self._final = ActionStatus(ActionState.SUCCEEDED, 1.0, f"{self._what}: {res.message}")
            else:
                why = str(exc) if exc is not None else (res.message if res is not None else "")
                self._final = ActionStatus(ActionState.FAILED, 0.0, f"{self._what} refused: {why}",
                                           failure="service_refused")
        elif self._now() > self._deadline:
            self._future.cancel()
            self._final = ActionStatus(ActionState.FAILED, 0.0, f"{self._what}: no answer",
                                       failure="service_timeout")
        else:
            return ActionStatus(ActionState.RUNNING, 0.0, f"{self._what} pending")
        return self._final

    def cancel(self) -> None:
        if self._final is None:
            self._future.cancel()
            self._final = ActionStatus(ActionState.CANCELLED, 0.0, f"{self._what} cancelled")
