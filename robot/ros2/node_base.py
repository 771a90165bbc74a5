"""A ROS 2 node that runs alone (its own context and executor) or inside a host's context.

The robot-side node and the sensor-network node are each useful alone (a test's stand-in robot,
a sensor network process) and inside the sim bridge, which owns one context and one executor for
all its nodes. :class:`HostedNode` holds that life cycle once: pass ``context=`` to join a host
(then add :attr:`HostedNode.node` to the host's executor), or leave it out to own a context on
``domain_id`` and :meth:`HostedNode.spin` it.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

__all__ = ["HostedNode"]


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
            context = Context()
            rclpy.init(context=context, domain_id=domain_id)
        self.context = context
        self.node = rclpy.create_node(node_name, context=context)
        self.executor: SingleThreadedExecutor | None = None
        if self._owns_context:
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(self.node)
        self._closed = False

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
        self.node.destroy_node()
        if self._owns_context:
            self.context.try_shutdown()
