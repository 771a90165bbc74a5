"""What every node of the package shares: its rclpy context, its life cycle, throttled warnings.

The sensor-network node and the simulator's robot-side node are each useful alone (a sensor
network process, a test's stand-in robot) and inside the sim bridge, which owns one context and
one executor for all its nodes. :class:`HostedNode` holds that life cycle once: pass ``context=``
to join a host (then add :attr:`HostedNode.node` to the host's executor), or leave it out to own a
context on ``domain_id`` and :meth:`HostedNode.spin` it. :func:`init_context` is the one place a
context is created (after :func:`~anticipate.robot.ros2.environment.prepare_environment`), and
:func:`destroy_node` the one way a node is destroyed.
"""

from __future__ import annotations

import collections
import math
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from anticipate.robot.ros2.environment import prepare_environment

__all__ = ["init_context", "destroy_node", "HostedNode", "ThrottledWarnings"]


def init_context(domain_id: int | None = None) -> Context:
    """A new, initialised rclpy context on ``domain_id`` (None: ``ROS_DOMAIN_ID`` or 0), with the
    project's DDS environment defaults applied first."""
    prepare_environment()
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    return context


def destroy_node(node: Node) -> None:
    """Destroys ``node`` with its action clients and servers.

    ``Node.destroy_node`` leaves the node's waitables (rclpy's action clients and servers) alone,
    and their handles keep the node's handle alive: the node is then destroyed whenever the
    garbage collector reaches the cycle, later and in another test or thread, where Fast DDS's
    participant teardown was seen to spin forever. Destroying them first ends the node here.
    """
    for waitable in list(node.waitables):
        destroy = getattr(waitable, "destroy", None)
        if destroy is not None:
            destroy()
    node.destroy_node()


class ThrottledWarnings:
    """Warnings kept in memory and sent to a node's logger at most once per ``throttle`` seconds
    of wall time for each key.

    Args:
        node: Whose logger prints them.
        throttle: Seconds between two printed warnings of one key.
        keep: How many of the most recent warnings :attr:`recent` keeps.
    """

    def __init__(self, node: Node, throttle: float, keep: int = 200) -> None:
        self.node = node
        self.throttle = throttle
        self.recent: collections.deque[str] = collections.deque(maxlen=keep)
        """The most recent warnings, printed or not."""
        self._last: dict[str, float] = {}

    def __call__(self, key: str, text: str) -> None:
        """Records ``text`` and prints it unless a warning of ``key`` was printed lately."""
        self.recent.append(text)
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self.throttle:
            self._last[key] = now
            self.node.get_logger().warning(text)


class HostedNode:
    """An rclpy node with an optional context and executor of its own.

    Args:
        node_name: The node's name.
        context: A host's context; ``None`` creates and initialises one on ``domain_id``.
        domain_id: ``ROS_DOMAIN_ID`` of the context created here (``None``: the environment's).
    """

    def __init__(self, node_name: str, context: Context | None = None,
                 domain_id: int | None = None) -> None:
        self._owns_context = context is None
        if context is None:
            context = init_context(domain_id)
        self.context = context
        self.node = rclpy.create_node(node_name, context=context)
        self.executor: SingleThreadedExecutor | None = None
        if self._owns_context:
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(self.node)
        self._closed = False

    def now(self) -> float:
        """The node clock, s."""
        return float(self.node.get_clock().now().nanoseconds * 1e-9)

    def spin(self, duration: float) -> None:
        """Processes callbacks and timers for ``duration`` s (only when the node owns its context).

        Raises:
            RuntimeError: The node joined a host's context: spin the host's executor instead.
        """
        if self.executor is None:
            raise RuntimeError(f"{type(self).__name__}: spin the executor of the context you passed")
        end = time.monotonic() + max(duration, 0.0)
        while not self._closed:
            remaining = end - time.monotonic()
            self.executor.spin_once(timeout_sec=max(remaining, 0.0))
            if remaining <= 0:
                return

    def close(self) -> None:
        """Destroys the node, and the executor and context when they are its own (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=1.0)
        destroy_node(self.node)
        if self._owns_context:
            self.context.try_shutdown()
