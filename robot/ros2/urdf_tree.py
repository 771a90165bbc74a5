"""A robot's URDF as a tree of frames: what ``robot_state_publisher`` turns into TF.

Every link is a frame; every joint is the edge from its parent link to its child link, the
transform :math:`T = T_{origin}\\,M(q)` with :math:`T_{origin}` the joint's ``<origin xyz rpy>``
and :math:`M(q)` its motion at position :math:`q` (a rotation by :math:`q` about ``<axis>`` for
``revolute`` and ``continuous``, a translation by :math:`q` along it for ``prismatic``, the
identity for ``fixed``). A ``<mimic joint m multiplier k offset c>`` joint is at
:math:`k\\,q_m + c`. ``floating`` and ``planar`` joints (whose position is not one number) are
never published, as ``robot_state_publisher`` does. Pure Python (the standard XML parser) and
numpy: no rclpy.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from anticipate.se3 import Matrix, axis_angle_matrix, rpy_matrix

__all__ = ["UrdfError", "UrdfJoint", "UrdfTree", "MAX_URDF_CHARS"]

MAX_URDF_CHARS = 8_000_000
"""The longest URDF text read (a robot description arrives over the network)."""

_MOVING = ("revolute", "continuous", "prismatic")
_KNOWN = (*_MOVING, "fixed", "floating", "planar")


class UrdfError(ValueError):
    """A URDF that cannot be read, or a frame or joint position a computation needs is missing."""


@dataclass(frozen=True)
class UrdfJoint:
    """One joint: the edge from ``parent`` to ``child``.

    Attributes:
        name: The joint's name.
        type: ``revolute``, ``continuous``, ``prismatic``, ``fixed``, ``floating`` or ``planar``.
        parent: Its parent link.
        child: Its child link.
        origin: ``(4, 4)`` pose of the joint frame in the parent link.
        axis: Unit axis of the motion in the joint frame.
        mimic: ``(joint, multiplier, offset)`` of a mimic joint, None otherwise.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: Matrix
    axis: Matrix
    mimic: tuple[str, float, float] | None = None

    @property
    def moving(self) -> bool:
        """A revolute, continuous or prismatic joint (its transform depends on its position)."""
        return self.type in _MOVING

    def transform(self, q: float = 0.0) -> Matrix:
        """``(4, 4)`` pose of the child link in the parent link at position ``q`` (rad or m)."""
        if self.type in ("revolute", "continuous"):
            motion = np.eye(4)
            motion[:3, :3] = axis_angle_matrix(self.axis, q)
            return self.origin @ motion
        if self.type == "prismatic":
            motion = np.eye(4)
            motion[:3, 3] = self.axis * q
            return self.origin @ motion
        return self.origin.copy()


def _numbers(text: str | None, default: tuple[float, float, float], what: str) -> Matrix:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        raise UrdfError(f"{what}: {text!r} is not three numbers") from None
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise UrdfError(f"{what}: {text!r} is not three finite numbers")
    return values


def _parse_joint(element: ET.Element) -> UrdfJoint:
    name = element.get("name") or ""
    kind = element.get("type") or ""
    parent, child = element.find("parent"), element.find("child")
    if not name or kind not in _KNOWN or parent is None or child is None:
        raise UrdfError(f"joint {name!r}: needs a name, a type of {', '.join(_KNOWN)}, a parent "
                        "and a child")
    parent_link, child_link = parent.get("link") or "", child.get("link") or ""
    if not parent_link or not child_link:
        raise UrdfError(f"joint {name!r}: parent or child without a link name")
    origin_el = element.find("origin")
    xyz = _numbers(None if origin_el is None else origin_el.get("xyz"), (0.0, 0.0, 0.0),
                   f"joint {name!r} origin xyz")
    rpy = _numbers(None if origin_el is None else origin_el.get("rpy"), (0.0, 0.0, 0.0),
                   f"joint {name!r} origin rpy")
    origin = np.eye(4)
    origin[:3, :3] = rpy_matrix(rpy)
    origin[:3, 3] = xyz
    axis_el = element.find("axis")
    axis = _numbers(None if axis_el is None else axis_el.get("xyz"), (1.0, 0.0, 0.0),
                    f"joint {name!r} axis")
    norm = float(np.linalg.norm(axis))
    if kind in _MOVING and not norm > 0.0:
        raise UrdfError(f"joint {name!r}: zero axis")
    mimic = None
    mimic_el = element.find("mimic")
    if mimic_el is not None:
        try:
            mimic = (mimic_el.get("joint") or "", float(mimic_el.get("multiplier", "1")),
                     float(mimic_el.get("offset", "0")))
        except ValueError:
            raise UrdfError(f"joint {name!r}: mimic multiplier or offset is not a number") from None
        if not mimic[0] or not all(math.isfinite(v) for v in mimic[1:]):
            raise UrdfError(f"joint {name!r}: mimic needs a joint and finite numbers")
    return UrdfJoint(name, kind, parent_link, child_link, origin,
                     axis / norm if norm > 0.0 else axis, mimic)


class UrdfTree:
    """The links and joints of a URDF (:meth:`from_xml`, :meth:`from_file`).

    Attributes:
        name: The robot's name.
        xml: The URDF text it was read from.
        joints: Every joint by name.
        links: Every link name.
        root: The link that is no joint's child.
    """

    def __init__(self, name: str, xml: str, joints: list[UrdfJoint], links: list[str]) -> None:
        self.name = name
        self.xml = xml
        self.joints: dict[str, UrdfJoint] = {j.name: j for j in joints}
        self.links = list(links)
        self._parent_joint: dict[str, UrdfJoint] = {}
        for joint in joints:
            if joint.child in self._parent_joint:
                raise UrdfError(f"link {joint.child!r} is the child of two joints "
                                f"({self._parent_joint[joint.child].name!r}, {joint.name!r})")
            self._parent_joint[joint.child] = joint
        for joint in joints:
            for link in (joint.parent, joint.child):
                if link not in self.links:
                    raise UrdfError(f"joint {joint.name!r}: unknown link {link!r}")
            if joint.mimic is not None and joint.mimic[0] not in self.joints:
                raise UrdfError(f"joint {joint.name!r} mimics the unknown joint {joint.mimic[0]!r}")
        roots = [link for link in self.links if link not in self._parent_joint]
        if len(roots) != 1:
            raise UrdfError(f"a URDF needs exactly one root link, this one has {len(roots)}"
                            + (f" ({', '.join(roots[:5])})" if roots else " (a cycle)"))
        self.root = roots[0]
        for link in self.links:  # every link reaches the root: no cycle hangs below it
            up, steps = link, 0
            while up in self._parent_joint:
                up, steps = self._parent_joint[up].parent, steps + 1
                if steps > len(self.links):
                    raise UrdfError(f"the joints above link {link!r} form a cycle")

    @classmethod
    def from_xml(cls, text: str) -> UrdfTree:
        """Reads a URDF text.

        Raises:
            UrdfError: Not XML, not a ``<robot>``, too long, a joint without parent, child or a
                known type, bad numbers, a link with two parents, not one root.
        """
        if len(text) > MAX_URDF_CHARS:
            raise UrdfError(f"URDF of {len(text)} characters (at most {MAX_URDF_CHARS})")
        if "<!ENTITY" in text:
            raise UrdfError("URDF with entity declarations refused")
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise UrdfError(f"URDF is not XML: {exc}") from None
        if root.tag != "robot":
            raise UrdfError(f"URDF root element is <{root.tag}>, not <robot>")
        links = [link.get("name") or "" for link in root.findall("link")]
        if any(not name for name in links):
            raise UrdfError("a link without a name")
        return cls(root.get("name") or "", text, [_parse_joint(j) for j in root.findall("joint")],
                   links)

    @classmethod
    def from_file(cls, path: str | Path) -> UrdfTree:
        """Reads the URDF file at ``path`` (:meth:`from_xml`; ``OSError`` if unreadable)."""
        return cls.from_xml(Path(path).read_text())

    # ---- joints ---------------------------------------------------------------------------
    def fixed_joints(self) -> list[UrdfJoint]:
        """The fixed joints (their transforms never change: ``/tf_static``)."""
        return [j for j in self.joints.values() if j.type == "fixed"]

    def moving_joints(self) -> list[UrdfJoint]:
        """The revolute, continuous and prismatic joints (``/tf`` from the joint positions)."""
        return [j for j in self.joints.values() if j.moving]

    def position(self, joint: UrdfJoint, positions: Mapping[str, float]) -> float | None:
        """The position of ``joint`` (through its mimic), None when ``positions`` lacks it."""
        if joint.mimic is not None:
            source, multiplier, offset = joint.mimic
            q = positions.get(source)
            return None if q is None else multiplier * float(q) + offset
        q = positions.get(joint.name)
        return None if q is None else float(q)

    def joint_transforms(self, positions: Mapping[str, float]) -> list[tuple[str, str, Matrix]]:
        """``(parent, child, (4, 4))`` of every moving joint whose position ``positions`` has
        (the others are left out, as ``robot_state_publisher`` does)."""
        out = []
        for joint in self.moving_joints():
            q = self.position(joint, positions)
            if q is not None and math.isfinite(q):
                out.append((joint.parent, joint.child, joint.transform(q)))
        return out

    def static_transforms(self) -> list[tuple[str, str, Matrix]]:
        """``(parent, child, (4, 4))`` of every fixed joint."""
        return [(j.parent, j.child, j.transform()) for j in self.fixed_joints()]

    # ---- forward kinematics ---------------------------------------------------------------
    def pose(self, target: str, source: str, positions: Mapping[str, float]) -> Matrix:
        """``(4, 4)`` pose of the link ``source`` in its ancestor link ``target`` at the joint
        ``positions`` (forward kinematics down the chain).

        Raises:
            UrdfError: A link not in the URDF, ``target`` not an ancestor of ``source``, or a
                moving joint of the chain without a (finite) position in ``positions``.
        """
        for link in (target, source):
            if link not in self.links:
                raise UrdfError(f"no link {link!r} in the URDF {self.name!r}")
        out = np.eye(4)
        link = source
        while link != target:
            joint = self._parent_joint.get(link)
            if joint is None:
                raise UrdfError(f"{target!r} is not an ancestor of {source!r} in the URDF {self.name!r}")
            if joint.type in ("floating", "planar"):
                raise UrdfError(f"the chain from {target!r} to {source!r} has the {joint.type} "
                                f"joint {joint.name!r}")
            q = self.position(joint, positions) if joint.moving else 0.0
            if q is None or not math.isfinite(q):
                raise UrdfError(f"no position of the joint {joint.name!r} (chain {target!r} -> {source!r})")
            out = joint.transform(q) @ out
            link = joint.parent
        return out
