"""The ROS 2 test modules' environment: loopback-only discovery on a domain of their own."""

from __future__ import annotations

import os
import threading
from contextlib import contextmanager
from typing import Iterator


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
