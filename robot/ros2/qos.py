"""The three QoS profiles the package's publishers and subscriptions use.

- :func:`reliable`: commands, the scene model, everything that must not be lost (keep last
  ``depth``, reliable, volatile);
- :func:`sensor`: joint states, odometry, laser, images (keep last ``depth``, best effort by
  default, which matches reliable and best-effort publishers alike);
- :func:`latched`: the static map, the touchscreen entry, ``/amcl_pose``, ``/robot_description``
  (keep last 1, reliable, transient local: a late subscriber gets the last message);
- :func:`tf` and :func:`tf_static`: ``/tf`` (keep last 100, reliable, volatile) and ``/tf_static``
  (reliable, transient local; keep last 1 to publish, 100 to subscribe), tf2's own profiles.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["reliable", "sensor", "latched", "tf", "tf_static", "TF_DEPTH"]

TF_DEPTH = 100
"""History depth of tf2's ``/tf`` publishers and of its listeners' subscriptions."""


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


def tf() -> QoSProfile:
    """``/tf``: keep last :data:`TF_DEPTH`, reliable, volatile (tf2's broadcasters and listeners)."""
    return reliable(TF_DEPTH)


def tf_static(subscribe: bool = False) -> QoSProfile:
    """``/tf_static``: reliable, transient local, keep last 1 to publish (the broadcaster resends
    every static transform it has in one message) or :data:`TF_DEPTH` to subscribe (one message
    from each of several broadcasters)."""
    return QoSProfile(depth=TF_DEPTH if subscribe else 1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
