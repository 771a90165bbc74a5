"""The ROS 2 test modules' environment: loopback-only discovery on a domain of their own."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

EVENT_TIMEOUT = 30.0
"""Longest wait for an event over DDS (a message, a service, a state), s. A wait ends at its event;
this bound only turns a lost event into a failure, so it is generous: a loaded machine delays
delivery by seconds, never by this much."""


@contextmanager
def loopback_domain(domain_id: int) -> Iterator[None]:
    """Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ``ROS_DOMAIN_ID`` (before any
    rclpy.init), restores them afterwards and asserts that no spin thread was left behind."""
    saved = {k: os.environ.get(k) for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")}
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    threads_before = threading.active_count()
    yield
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    # every robot and peer is closed: no spin threads left behind
    assert threading.active_count() <= threads_before


def spin_until(nodes: Iterable[Any], until: Callable[[], bool],
               every: Callable[[], None] | None = None) -> bool:
    """Spins each of ``nodes`` (anything with ``spin(duration)``) in turn until ``until()``, at
    most :data:`EVENT_TIMEOUT`; ``every()`` runs each round (a driver's loop, so that volatile
    topics reach subscriptions that discovery connects late). Returns ``until()``."""
    nodes = list(nodes)
    end = time.monotonic() + EVENT_TIMEOUT
    while time.monotonic() < end:
        if every is not None:
            every()
        for node in nodes:
            node.spin(0.005)
        if until():
            return True
    return until()
