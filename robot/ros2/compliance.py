"""The arms' compliance switch over ROS 2: a payload topic and a ``std_srvs/SetBool`` service.

Out (reliable QoS): ``topics.compliance_payload`` (``std_msgs/Float64``, the payload held while
compliant, kg; published before every request) and the service ``topics.compliance_service``
(``std_srvs/SetBool``, called: true = gravity compensation with low stiffness, false = position
control holding the current configuration). The two are different DDS entities, so their order
of arrival is not guaranteed: the robot side applies the newest payload whenever it arrives while
compliant.

:attr:`ComplianceSwitch.request` is the handle of the last request: a
:class:`~anticipate.robot.ros2.service_call.ServiceCallHandle` (``service_refused``,
``service_timeout`` after 5 s), or a :class:`~anticipate.robot.interface.FinishedHandle`
``FAILED`` ``service_unavailable`` when the service was not there when asked.
:meth:`ComplianceSwitch.enabled` turns true once the robot answered success.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus, FinishedHandle
from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.node_base import ThrottledWarnings
from anticipate.robot.ros2.service_call import ServiceCallHandle

__all__ = ["ComplianceSwitch"]


class ComplianceSwitch:
    """Switches the arms' compliance through the robot's service.

    Args:
        node: The node that publishes and calls.
        ros: Topic and service names, QoS.
        lock: The backend's lock.
        warn: The backend's throttled warnings.
        now: The node clock, s.
    """

    def __init__(self, node: Node, ros: Ros2Config, lock: threading.RLock, warn: ThrottledWarnings,
                 now: Callable[[], float]) -> None:
        self.service = ros.topics.compliance_service
        self.client = node.create_client(SetBool, self.service)
        """The service client (``client.service_is_ready()`` tells whether the robot serves it)."""
        self.request: ActionHandle | None = None
        """The handle of the last :meth:`set` call (None before the first)."""
        self._payload_pub = node.create_publisher(Float64, ros.topics.compliance_payload,
                                                  qos.reliable(ros.qos.depth))
        self._lock = lock
        self._warn = warn
        self._now = now
        self._pending: tuple[Future, bool] | None = None
        self._enabled = False

    def set(self, enabled: bool, payload_kg: float = 0.0) -> None:
        """Publishes the payload, then calls the service asynchronously."""
        self._payload_pub.publish(Float64(data=float(payload_kg) if math.isfinite(payload_kg)
                                          else 0.0))
        name = self.service
        if not self.client.service_is_ready():
            self._warn("compliance", f"compliance service {name} is not available")
            self.request = FinishedHandle(ActionStatus(
                ActionState.FAILED, 0.0, f"service {name} not available",
                failure="service_unavailable"))
            return
        future = self.client.call_async(SetBool.Request(data=bool(enabled)))

        def done(fut: Future) -> None:
            if not self._apply(fut, enabled):
                self._warn("compliance", f"compliance {'on' if enabled else 'off'} refused by {name}")

        with self._lock:
            self._pending = (future, bool(enabled))
        future.add_done_callback(done)
        self.request = ServiceCallHandle(future, f"compliance {'on' if enabled else 'off'}", 5.0,
                                         self._now)

    def _apply(self, fut: Future, enabled: bool) -> bool:
        res = fut.result() if fut.done() and not fut.cancelled() and fut.exception() is None else None
        if res is None or not res.success:
            return False
        with self._lock:
            self._enabled = bool(enabled)
        return True

    def enabled(self) -> bool:
        """Whether the robot confirmed compliance on (the last successful request)."""
        # rclpy runs a future's done callbacks on a later executor pass: a caller that saw the
        # request's handle succeed must already see the new mode
        with self._lock:
            pending = self._pending
        if pending is not None and pending[0].done():
            self._apply(*pending)
        with self._lock:
            return self._enabled
