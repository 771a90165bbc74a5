"""The three QoS profiles the package's publishers and subscriptions use.

- :func:`reliable`: commands, the scene model, everything that must not be lost (keep last
  ``depth``, reliable, volatile);
- :func:`sensor`: joint states, odometry, laser, images (keep last ``depth``, best effort by
  default, which matches reliable and best-effort publishers alike);
- :func:`latched`: the static map and the touchscreen entry (keep last 1, reliable, transient
  local: a late subscriber gets the last message).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["reliable", "sensor", "latched"]


def reliable(depth: int) -> QoSProfile:
    """Keep last ``depth``, reliable, volatile."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def sensor(depth: int, reliability: str = "best_effort") -> QoSProfile:
    """Keep last ``depth``, best effort (``reliability="best_effort"``) or reliable (any other)."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == "best_effort"
                                   else ReliabilityPolicy.RELIABLE))


def latched(transient_local: bool = True) -> QoSProfile:
    """Keep last 1, reliable, transient local (or volatile with ``transient_local=False``)."""
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                                  else DurabilityPolicy.VOLATILE))
