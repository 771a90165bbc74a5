"""One robot body in a PyBullet client: its joint and link tables, encoder reads and link poses.

The URDF is loaded with a fixed base; the base moves through three planar joints
(:data:`BASE_JOINTS`: x, y and yaw in the world), so the body's true pose is read from their
encoders (:meth:`BulletBody.ground_truth_pose`) and link poses in ``base_link`` are the links'
world poses composed with the inverse of that pose.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pybullet as p

from anticipate.geometry import se2_inverse_matrix_3d, se2_matrix_3d, wrap_angle
from anticipate.se3 import pose_matrix

__all__ = ["BASE_JOINTS", "BulletBody"]

BASE_JOINTS: tuple[str, str, str] = ("base_x_joint", "base_y_joint", "base_yaw_joint")
"""The planar joints that carry the base: x and y in the world, m, and yaw, rad."""


class BulletBody:
    """A robot's URDF loaded into a PyBullet client, with its joints and links by name.

    Args:
        client: PyBullet physics client id.
        urdf: The robot's URDF.

    Attributes:
        client: The physics client id.
        cid: ``{"physicsClientId": client}``, the keyword every PyBullet call takes.
        body: The PyBullet body id.
        joint_index: Movable joint name -> PyBullet joint index.
        link_index: Link name -> PyBullet link index (a link's index is its parent joint's).
        joint_limits: Movable joint name -> ``(lower, upper)`` from the URDF.
        joint_effort: Movable joint name -> effort limit from the URDF, N or N m.
        joint_damping: Movable joint name -> the URDF's joint damping, N m s/rad (PyBullet applies
            it explicitly every step).
        movable: Movable joint names in PyBullet's joint order (the base joints first).
        movable_idx: Their PyBullet indices.
        base_idx: PyBullet indices of :data:`BASE_JOINTS`.
    """

    def __init__(self, client: int, urdf: Path) -> None:
        self.client = client
        cid = {"physicsClientId": client}
        self.cid = cid
        self.body: int = p.loadURDF(str(urdf), [0, 0, 0], [0, 0, 0, 1], useFixedBase=True, **cid)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        self.joint_limits: dict[str, tuple[float, float]] = {}
        self.joint_effort: dict[str, float] = {}
        self.joint_damping: dict[str, float] = {}
        for j in range(p.getNumJoints(self.body, **cid)):
            info = p.getJointInfo(self.body, j, **cid)
            name, jtype = info[1].decode(), info[2]
            self.link_index[info[12].decode()] = j
            if jtype != p.JOINT_FIXED:
                self.joint_index[name] = j
                self.joint_limits[name] = (info[8], info[9])
                self.joint_effort[name] = info[10]
                self.joint_damping[name] = info[6]
        self.movable = list(self.joint_index)
        self.movable_idx = [self.joint_index[n] for n in self.movable]
        self.base_idx = [self.joint_index[n] for n in BASE_JOINTS]

    def float_links(self) -> None:
        """No linear or angular damping on any link: the base floats and is driven by its joints."""
        for j in range(-1, p.getNumJoints(self.body, **self.cid)):
            p.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0, **self.cid)

    def reset_joints(self, positions: Iterable[tuple[str, float]]) -> None:
        """Teleports joints ``(name, position)`` at rest (no motor command)."""
        for name, value in positions:
            p.resetJointState(self.body, self.joint_index[name], float(value), 0.0, **self.cid)

    # ---- encoders ---------------------------------------------------------------------------
    def joint_positions(self) -> dict[str, float]:
        """Positions of all movable joints (base joints included), by name."""
        states = p.getJointStates(self.body, self.movable_idx, **self.cid)
        return {n: s[0] for n, s in zip(self.movable, states, strict=False)}

    def joint_velocities(self) -> dict[str, float]:
        """Velocities of all movable joints (base joints included), by name."""
        states = p.getJointStates(self.body, self.movable_idx, **self.cid)
        return {n: s[1] for n, s in zip(self.movable, states, strict=False)}

    def joint_position(self, name: str) -> float:
        """Position of the joint ``name``."""
        return p.getJointState(self.body, self.joint_index[name], **self.cid)[0]

    def positions_of(self, names: Sequence[str]) -> list[float]:
        """Positions of the joints ``names``, in that order (one PyBullet call)."""
        idx = [self.joint_index[n] for n in names]
        return [s[0] for s in p.getJointStates(self.body, idx, **self.cid)]

    def ground_truth_pose(self) -> np.ndarray:
        """True ``(x, y, theta)`` of ``base_link`` in the world, from the planar joints."""
        states = p.getJointStates(self.body, self.base_idx, **self.cid)
        return np.array([states[0][0], states[1][0], wrap_angle(states[2][0])])

    # ---- link poses -------------------------------------------------------------------------
    def base_pose_matrix(self) -> np.ndarray:
        """``(4, 4)`` true pose of ``base_link`` in the world."""
        return se2_matrix_3d(self.ground_truth_pose())

    def link_poses_in_base(self, links: Sequence[int]) -> list[np.ndarray]:
        """``(4, 4)`` poses of several links' frames in ``base_link`` (one PyBullet call for all)."""
        links = [int(j) for j in links]
        if not links:
            return []
        states = p.getLinkStates(self.body, links, computeForwardKinematics=True, **self.cid)
        base_inv = se2_inverse_matrix_3d(self.ground_truth_pose())
        return [base_inv @ pose_matrix(st[4], st[5]) for st in states]

    def link_frame_world(self, link: int) -> np.ndarray:
        """``(4, 4)`` pose of link ``link``'s frame in the world."""
        st = p.getLinkState(self.body, link, computeForwardKinematics=True, **self.cid)
        return pose_matrix(st[4], st[5])

    def link_inertial_world(self, link: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """World position and quaternion of link ``link``'s inertial frame (constraint frames are
        relative to it)."""
        st = p.getLinkState(self.body, link, computeForwardKinematics=True, **self.cid)
        return st[0], st[1]

    # ---- contacts and lifetime --------------------------------------------------------------
    def ignore_collisions_with(self, body: int) -> None:
        """No contacts between any link of the robot and ``body``."""
        for link in range(-1, p.getNumJoints(self.body, **self.cid)):
            p.setCollisionFilterPair(self.body, body, link, -1, 0, **self.cid)

    def remove(self) -> None:
        """Removes the body from the client."""
        p.removeBody(self.body, **self.cid)
