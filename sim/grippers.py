"""The simulated parallel grippers: finger control, settling, grasp detection, attachment and slip.

Each gripper has two prismatic fingers under force- and speed-limited position control
(``config.robot.gripper_force``, ``gripper_speed``). Once per physics step,
:meth:`Grippers.update`:

* marks a gripper *settled* once its fingers have been still for ``GRIPPER_SETTLE_TIME`` after
  a command; fingers commanded open count as still once they are open (at least
  ``2 * FINGER_OPEN_POSITION - OPEN_TOLERANCE`` apart) whatever their speed: the edge of a
  released table resting on a finger keeps pushing it a little past its open position, and the
  contact makes it jitter there for seconds;
* detects a grasp when a closing gripper's fingers both touch the same body, have been still for
  ``GRASP_STILL_TIME`` and stopped wider than ``2 * grasp_min_opening``; the grasp is a fixed
  constraint, force-limited (``grasp_max_force``), between the grasp frame and the touched link,
  and the fingers stop where they closed and stop colliding with that object;
* detects a slip: the object moved more than ``grasp_slip_distance`` from where the grasp frame
  held it; the grasp is then released and reported until the next command;
* lets fingers collide with a released object again once they opened ``FINGER_CLEARANCE`` wider
  than where they held it (or a second after the open command).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.sim.physics_rate import step_fraction
from anticipate.sim.robot_body import BulletBody

__all__ = [
    "FINGER_OPEN_POSITION",
    "FINGER_CLEARANCE",
    "GRIPPER_STILL_SPEED",
    "GRIPPER_SETTLE_TIME",
    "GRASP_STILL_TIME",
    "OPEN_TOLERANCE",
    "FINGER_POSITION_GAIN",
    "Grasp",
    "Grippers",
]

FINGER_OPEN_POSITION = 0.045
"""Position of each finger of an open gripper (half the opening), m."""

FINGER_CLEARANCE = 0.02
"""Opened this much wider than where they held an object, fingers collide with it again, m."""

GRIPPER_STILL_SPEED = 5e-3
"""Fingers slower than this count as still, m/s: fingers closed on a light chair that the squeeze
pushes over a low-friction floor keep creeping, slower than this."""

GRIPPER_SETTLE_TIME = 12.0 / 240.0
"""Fingers still (see ``GRIPPER_STILL_SPEED``) this long have settled after a command, s."""

GRASP_STILL_TIME = 6.0 / 240.0
"""Fingers closed on the same body and still this long hold it (the grasp is attached), s."""

FINGER_POSITION_GAIN = 0.5
"""POSITION_CONTROL position gain of the finger motors per 1/240 s (converted per step)."""

OPEN_TOLERANCE = 1e-3
"""Fingers commanded open this close to fully open (or wider) are open, m."""

_SETTLE_MIN_DELAY = 0.05
"""A gripper settles no sooner than this after a command, s."""

_COLLISION_RESTORE_DELAY = 1.0
"""After an open command, fingers collide with a released object again at the latest after
this, s."""


@dataclass
class Grasp:
    """A held object: a fixed constraint between a grasp frame and a link of the object.

    Attributes:
        body: The object's body.
        link: Its grasped link (-1: the base link).
        constraint: The PyBullet constraint id.
        rel_pos: The grasp frame's position in the link's inertial frame when grasped.
        rel_orn: Its orientation there, a quaternion ``(x, y, z, w)``.
    """

    body: int
    link: int
    constraint: int
    rel_pos: np.ndarray
    rel_orn: tuple[float, ...]


class Grippers:
    """The grippers of every arm (see the module docstring).

    Args:
        body: The robot's body.
        arms: The arm names.
        grasp_links: Per arm, the link index of its grasp frame.
        config: The typed config (``robot.gripper_*``, ``grasp_*``).
        dt: Physics time step, s.
    """

    def __init__(self, body: BulletBody, arms: Sequence[str], grasp_links: Mapping[str, int],
                 config: Config, dt: float) -> None:
        self._body = body
        self._arms = tuple(arms)
        self._config = config
        self._grasp_link = dict(grasp_links)
        self._finger_gain = step_fraction(FINGER_POSITION_GAIN, dt)
        self._finger_names = {a: (f"gripper_{a}_left_finger_joint", f"gripper_{a}_right_finger_joint")
                              for a in arms}
        self._finger_links = {a: {body.joint_index[n] for n in self._finger_names[a]} for a in arms}
        self._closed = {a: False for a in arms}
        self._change_time = {a: -1.0 for a in arms}
        self._grasp: dict[str, Grasp] = {}
        self._slipped = {a: False for a in arms}
        # per arm, while a grasp keeps fingers and object from colliding: (opening, body, pairs)
        self._uncollided: dict[str, tuple[float, int, list[tuple[int, int]]]] = {}
        self._settled = {a: True for a in arms}
        self._still_time = {a: 0.0 for a in arms}  # how long the fingers have been still, s

    # ---- start-up ---------------------------------------------------------------------------
    def set_finger_friction(self) -> None:
        """High lateral friction on the fingers' links (a grip that a light pull does not slide)."""
        body = self._body
        for a in self._arms:
            for link in self._finger_links[a]:
                p.changeDynamics(body.body, link, lateralFriction=1.5, **body.cid)

    def reset_open(self, arm: str) -> None:
        """Teleports the fingers of ``arm`` open."""
        body = self._body
        for name in self._finger_names[arm]:
            p.resetJointState(body.body, body.joint_index[name], FINGER_OPEN_POSITION, **body.cid)

    # ---- commands ---------------------------------------------------------------------------
    def command(self, arm: str, closed: bool, time: float) -> None:
        """Closes or opens the gripper of ``arm`` at simulated ``time``; opening releases a held
        object.

        Raises:
            ValueError: The robot has no arm ``arm``.
        """
        if arm not in self._arms:
            raise ValueError(f"no arm {arm!r}")
        if not closed:
            self.release(arm)
            self._slipped[arm] = False
        if closed and not self._closed[arm]:
            self._slipped[arm] = False
        self._closed[arm] = bool(closed)
        self._change_time[arm] = time
        self._settled[arm] = False
        self._still_time[arm] = 0.0
        self.apply(arm)

    def apply(self, arm: str) -> None:
        """Sends the finger targets of ``arm``'s last command (none while it holds an object: the
        fingers stay where they closed on it)."""
        if self._closed[arm] and arm in self._grasp:
            return
        lim = self._config.robot
        target = 0.0 if self._closed[arm] else FINGER_OPEN_POSITION
        body = self._body
        for n in self._finger_names[arm]:
            p.setJointMotorControl2(body.body, body.joint_index[n], p.POSITION_CONTROL, targetPosition=target,
                                    force=lim.gripper_force, maxVelocity=lim.gripper_speed,
                                    positionGain=self._finger_gain, **body.cid)

    # ---- state ------------------------------------------------------------------------------
    def opening(self, arm: str) -> float:
        """Distance between the fingers' inner faces, m."""
        return float(sum(self._body.positions_of(self._finger_names[arm])))

    def commanded_closed(self, arm: str) -> bool:
        """The last command to the gripper of ``arm`` was to close."""
        return self._closed[arm]

    def settled(self, arm: str) -> bool:
        """The fingers have stopped after the last open/close command."""
        return self._settled[arm]

    def grasp_detected(self, arm: str) -> bool:
        """True while the gripper of ``arm`` holds an object."""
        return arm in self._grasp

    def grasp(self, arm: str) -> Grasp | None:
        """The object the gripper of ``arm`` holds, or None."""
        return self._grasp.get(arm)

    def slipped(self, arm: str) -> bool:
        """True when the last grasp of ``arm`` was lost by slipping (until the next command)."""
        return self._slipped[arm]

    # ---- per step ---------------------------------------------------------------------------
    def update(self, dt: float, time: float) -> None:
        """One physics step of ``dt`` ending at simulated ``time`` (module docstring)."""
        lim = self._config.robot
        body = self._body
        # Durations compared with half a step of slack: the sum of n steps is n * dt in floats.
        slack = 0.5 * dt
        for arm in self._arms:
            if not self._settled[arm]:
                idx = [body.joint_index[n] for n in self._finger_names[arm]]
                vel = max(abs(s[1]) for s in p.getJointStates(body.body, idx, **body.cid))
                still = vel < GRIPPER_STILL_SPEED or (
                    not self._closed[arm] and self.opening(arm) >= 2 * FINGER_OPEN_POSITION - OPEN_TOLERANCE)
                self._still_time[arm] = self._still_time[arm] + dt if still else 0.0
                if (self._still_time[arm] >= GRIPPER_SETTLE_TIME - slack
                        and time - self._change_time[arm] > _SETTLE_MIN_DELAY):
                    self._settled[arm] = True
            if self._closed[arm] and arm not in self._grasp and not self._slipped[arm]:
                if self.opening(arm) > 2 * lim.grasp_min_opening:
                    left, right = self._finger_contact_bodies(arm)
                    common = {b for b, _ in left} & {b for b, _ in right}
                    if common and self._still_time[arm] >= GRASP_STILL_TIME - slack:
                        obj = min(common)
                        # The link the fingers touch (a chair's backrest is a link of its own).
                        links = sorted(link for b, link in left | right if b == obj)
                        self.attach(arm, obj, links[0], touched=links)
            elif arm in self._grasp:
                self._check_slip(arm)
            if arm in self._uncollided and not self._closed[arm] and (
                    self.opening(arm) > self._uncollided[arm][0] + FINGER_CLEARANCE
                    or time - self._change_time[arm] > _COLLISION_RESTORE_DELAY):
                self._restore_finger_collisions(arm)

    def _finger_contact_bodies(self, arm: str) -> list[set[tuple[int, int]]]:
        """Per finger, the ``(body, link)`` pairs it touches (the robot itself excluded)."""
        body = self._body
        out = []
        for link in sorted(self._finger_links[arm]):
            contacts = p.getContactPoints(bodyA=body.body, linkIndexA=link, **body.cid)
            out.append({(c[2], c[4]) for c in contacts if c[2] != body.body})
        return out

    def _com_pose(self, obj: int, link: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """World pose of the inertial frame of ``(obj, link)`` (constraint frames are relative to it)."""
        cid = self._body.cid
        if link < 0:
            pos, orn = p.getBasePositionAndOrientation(obj, **cid)
            return pos, orn
        st = p.getLinkState(obj, link, computeForwardKinematics=True, **cid)
        return st[0], st[1]

    # ---- grasp ------------------------------------------------------------------------------
    def attach(self, arm: str, obj: int, link: int = -1, touched: Sequence[int] = ()) -> None:
        """Joins link ``link`` of body ``obj`` to the gripper of ``arm`` with a fixed constraint (the
        grasp). The fingers stop where they closed on it and stop colliding with it and with the
        ``touched`` links: the constraint is the grasp, and fingers pressing on the grasped link
        would fight it."""
        body = self._body
        cid = body.cid
        idx = [body.joint_index[n] for n in self._finger_names[arm]]
        held = [st[0] for st in p.getJointStates(body.body, idx, **cid)]
        lim = self._config.robot
        for j, q in zip(idx, held, strict=False):
            p.setJointMotorControl2(body.body, j, p.POSITION_CONTROL, targetPosition=q,
                                    force=lim.gripper_force, maxVelocity=lim.gripper_speed,
                                    positionGain=self._finger_gain, **cid)
        pairs = [(f, t) for f in sorted(self._finger_links[arm]) for t in sorted(set(touched) | {link})]
        for f, t in pairs:
            p.setCollisionFilterPair(body.body, obj, f, t, 0, **cid)
        self._uncollided[arm] = (float(sum(held)), obj, pairs)
        gpos, gorn = body.link_inertial_world(self._grasp_link[arm])
        opos, oorn = self._com_pose(obj, link)
        inv_pos, inv_orn = p.invertTransform(opos, oorn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, gpos, gorn)
        constraint = p.createConstraint(body.body, self._grasp_link[arm], obj, link, p.JOINT_FIXED, [0, 0, 0],
                                        [0, 0, 0], rel_pos, [0, 0, 0, 1], rel_orn, **cid)
        p.changeConstraint(constraint, maxForce=lim.grasp_max_force, **cid)
        self._grasp[arm] = Grasp(obj, link, constraint, np.array(rel_pos), rel_orn)

    def release(self, arm: str) -> None:
        """Removes the grasp constraint of ``arm`` (no-op without one)."""
        g = self._grasp.pop(arm, None)
        if g is not None:
            p.removeConstraint(g.constraint, **self._body.cid)

    def release_all(self) -> None:
        """Releases every grasp."""
        for arm in list(self._grasp):
            self.release(arm)

    def _restore_finger_collisions(self, arm: str) -> None:
        """Fingers collide with a released object again once they opened clear of it."""
        _, obj, pairs = self._uncollided.pop(arm)
        body = self._body
        try:
            for f, t in pairs:
                p.setCollisionFilterPair(body.body, obj, f, t, 1, **body.cid)
        except p.error:  # the object was removed from the world
            pass

    def _check_slip(self, arm: str) -> None:
        g = self._grasp[arm]
        gpos, gorn = self._body.link_inertial_world(self._grasp_link[arm])
        try:
            opos, oorn = self._com_pose(g.body, g.link)
        except p.error:  # the object was removed from the world
            self._grasp.pop(arm, None)
            return
        inv_pos, inv_orn = p.invertTransform(opos, oorn)
        rel_pos, _ = p.multiplyTransforms(inv_pos, inv_orn, gpos, gorn)
        r0 = g.rel_pos
        slip = math.dist(rel_pos, (float(r0[0]), float(r0[1]), float(r0[2])))
        if slip > self._config.robot.grasp_slip_distance:
            self.slip(arm)

    def slip(self, arm: str) -> bool:
        """The grasp of ``arm`` is lost by slipping: released and reported (:meth:`slipped`) until
        the next command. The path a detected slip takes; called directly it injects a slip (the
        fault bench). Returns False when ``arm`` held nothing."""
        if arm not in self._grasp:
            return False
        self.release(arm)
        self._slipped[arm] = True
        return True
