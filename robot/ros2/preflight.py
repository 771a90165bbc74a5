"""Preflight: before a real robot moves, check that everything the mission talks to is there.

The requirements are read from the backend's own node, so they are exactly what the mission
uses and have no second list to keep in step: every subscription needs a publisher of the same
type with a compatible QoS, every command publisher needs a subscriber (the controller that
carries it out), every service client and every action client needs its server, the frames
the mission looks up must be in TF, and with simulated time ``/clock`` must tick. Nothing is
published, called or sent: a preflight moves nothing.

What a stack may lack without harm is listed as optional (``required=False``): a topic that only
a simulator serves (ground truth, segmentation), the baseline's touchscreen in an anticipation
run, visualisation outputs nobody subscribes to.

Statuses of a :class:`Finding`:

- ``ok``: present (and, for a topic, of the same type with a compatible QoS);
- ``missing``: no publisher / subscriber / server / frame within the discovery wait;
- ``wrong_type``: present with another message type (a remap is needed);
- ``incompatible_qos``: present, but DDS will not connect the two ends (e.g. a transient-local
  subscription and a volatile publisher); the reason is in ``detail``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible

from anticipate.errors import UserError

__all__ = ["Finding", "PreflightError", "check_graph", "format_findings", "raise_if_missing",
           "type_name"]

#: Statuses that stop a mission when the requirement is required.
FAILING = ("missing", "wrong_type", "incompatible_qos")


class PreflightError(UserError):
    """Something the mission needs is not served; the message lists each missing requirement."""


@dataclass(frozen=True)
class Finding:
    """One requirement and what the graph had for it.

    Attributes:
        kind: ``topic`` (the mission reads it), ``command`` (the mission publishes it for the
            robot to carry out), ``service``, ``action``, ``frame`` or ``clock``.
        name: Topic, service or action name, or frame id.
        type: ROS type name (``pkg/msg/Name``), or "" for frames.
        required: The mission cannot run without it.
        status: ``ok``, ``missing``, ``wrong_type`` or ``incompatible_qos``.
        detail: What was found instead, or why the QoS does not match.
    """

    kind: str
    name: str
    type: str
    required: bool
    status: str
    detail: str = ""

    @property
    def failing(self) -> bool:
        """A required requirement that is not met."""
        return self.required and self.status in FAILING


def type_name(msg_type: Any) -> str:
    """``pkg/msg/Name`` (or ``pkg/srv/``, ``pkg/action/``) of a generated rclpy type."""
    package, kind = msg_type.__module__.split(".")[:2]
    return f"{package}/{kind}/{msg_type.__name__}"


def _endpoints(node: Node, name: str, publishers: bool) -> list:
    if publishers:
        return node.get_publishers_info_by_topic(name)
    return node.get_subscriptions_info_by_topic(name)


def _is_own(node: Node, endpoint) -> bool:
    return endpoint.node_name == node.get_name() and endpoint.node_namespace == node.get_namespace()


def _topic_finding(node: Node, kind: str, name: str, msg_type: Any, qos: QoSProfile,
                   required: bool) -> Finding:
    expected = type_name(msg_type)
    reads = kind == "topic"
    peers = [p for p in _endpoints(node, name, publishers=reads) if not _is_own(node, p)]
    if not peers:
        return Finding(kind, name, expected, required, "missing")
    typed = [p for p in peers if p.topic_type == expected]
    if not typed:
        found = sorted({p.topic_type for p in peers})
        return Finding(kind, name, expected, required, "wrong_type", ", ".join(found))
    # both ends as the graph reports them: a profile object leaves some policies at "default",
    # which the compatibility check reads differently from the resolved values
    own = [p for p in _endpoints(node, name, publishers=not reads) if _is_own(node, p)]
    own_qos = own[0].qos_profile if own else qos
    reasons = []
    for peer in typed:
        pub, sub = (peer.qos_profile, own_qos) if reads else (own_qos, peer.qos_profile)
        compatibility, reason = qos_check_compatible(pub, sub)
        if compatibility != QoSCompatibility.ERROR:
            return Finding(kind, name, expected, required, "ok", f"{peer.node_name}")
        reasons.append(f"{peer.node_name}: {reason.strip().rstrip(';')}")
    return Finding(kind, name, expected, required, "incompatible_qos", "; ".join(reasons))


def check_graph(node: Node, *, actions: Mapping[str, tuple[Any, ActionClient]] | None = None,
                optional: Iterable[str] = (), commands: Iterable[str] = (),
                frames: Iterable[str] = (), known_frames: Callable[[], Iterable[str]] | None = None,
                sim_time: bool = False, spin: Callable[[float], None] | None = None,
                timeout: float = 5.0) -> list[Finding]:
    """Checks the ROS graph against what ``node`` subscribes, publishes and calls.

    Discovery is not instant: the graph is re-read (spinning ``spin`` between reads so that TF
    and ``/clock`` arrive) until every required item is there or ``timeout`` wall seconds
    passed, whichever is first.

    Args:
        node: The mission's node (the backend's), with all its subscriptions, publishers and
            clients created.
        actions: The node's action clients with their action types, by action name (a node
            does not list its action clients).
        optional: Names (topics, services, actions) the mission can do without.
        commands: Topic names the node publishes that must have a subscriber (the base
            velocity, the controllers' inputs, the virtual cloud for the cost map); the node's
            other publishers are outputs nobody must read.
        frames: Frame ids that must be in TF.
        known_frames: The frames the node's TF buffer knows now (None: frames are not checked).
        sim_time: The mission follows ``/clock``: a ``rosgraph_msgs/Clock`` publisher is needed.
        spin: Processes callbacks for the given seconds (None: sleeps).
        timeout: Longest wait for discovery, wall seconds.

    Returns:
        One finding per requirement: topics, commands, services, actions, frames, clock.
    """
    optional = set(optional)
    commands = set(commands)
    frames = list(frames)
    wait = spin or time.sleep
    deadline = time.monotonic() + timeout
    while True:
        findings = _findings(node, actions or {}, optional, commands, frames, known_frames, sim_time)
        if not any(f.failing for f in findings) or time.monotonic() >= deadline:
            return findings
        wait(0.1)


def _findings(node: Node, actions: Mapping[str, tuple[Any, ActionClient]], optional: set[str],
              commands: set[str], frames: list[str],
              known_frames: Callable[[], Iterable[str]] | None, sim_time: bool) -> list[Finding]:
    out: list[Finding] = []
    for sub in node.subscriptions:
        if sub.topic_name == "/clock" or sub.topic_name.startswith(("/tf", "/parameter_events")):
            continue  # the clock and TF have findings of their own
        out.append(_topic_finding(node, "topic", sub.topic_name, sub.msg_type, sub.qos_profile,
                                  sub.topic_name not in optional))
    for pub in node.publishers:
        if pub.topic_name in commands:
            out.append(_topic_finding(node, "command", pub.topic_name, pub.msg_type, pub.qos_profile,
                                      pub.topic_name not in optional))
    for client in node.clients:
        name = client.srv_name
        if "/_action/" in name or name.startswith(f"/{node.get_name()}/"):
            continue  # an action's own services, the node's parameter services
        ok = client.service_is_ready()
        out.append(Finding("service", name, type_name(client.srv_type), name not in optional,
                           "ok" if ok else "missing"))
    for name, (action_type, action) in actions.items():
        out.append(Finding("action", name, type_name(action_type), name not in optional,
                           "ok" if action.server_is_ready() else "missing"))
    if known_frames is not None:
        have = set(known_frames())
        out.extend(Finding("frame", frame, "", True, "ok" if frame in have else "missing")
                   for frame in frames)
    if sim_time:
        clock = [p for p in node.get_publishers_info_by_topic("/clock")
                 if p.topic_type == "rosgraph_msgs/msg/Clock"]
        out.append(Finding("clock", "/clock", "rosgraph_msgs/msg/Clock", True,
                           "ok" if clock else "missing",
                           ", ".join(p.node_name for p in clock)))
    return out


def format_findings(findings: Iterable[Finding]) -> str:
    """One table: kind, name, type, required or optional, status, detail."""
    rows = [("kind", "name", "type", "need", "status", "detail")]
    rows += [(f.kind, f.name, f.type, "required" if f.required else "optional", f.status, f.detail)
             for f in findings]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r[:5], widths, strict=True)) + "  " + r[5]
             for r in rows]
    return "\n".join(line.rstrip() for line in lines)


def raise_if_missing(findings: Iterable[Finding]) -> None:
    """Raises :class:`PreflightError` naming every failing required requirement."""
    failing = [f for f in findings if f.failing]
    if failing:
        items = "; ".join(f"{f.kind} {f.name} {f.status}" + (f" ({f.detail})" if f.detail else "")
                          for f in failing)
        raise PreflightError(f"preflight: {len(failing)} of what the mission needs is not served: "
                             f"{items}. The robot was not moved.")
