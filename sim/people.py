"""Simulated people: a physical body that walks, turns, stops, grips and pulls furniture.

A person (:class:`SimPerson`) is one dynamic body (a 70 kg capsule, 1.75 m tall, radius 0.25 m by
default: :class:`~anticipate.sim.person_model.PersonBody`) kept upright and moved by a fixed
constraint to the world whose pivot follows a reference pose; the constraint's ``maxForce`` limits
how hard the person pushes furniture and the robot, so contact is physical and bounded. The body's
weight is carried by a counter-gravity force (the capsule does not touch the floor), so the force
limit applies to the horizontal push only.

The reference pose moves with a commanded velocity that approaches, at a bounded acceleration,
the velocity the person's walking mode asks for (:class:`~anticipate.sim.walking.WalkController`:
idle, goal-directed walking, scripted waypoints, or a velocity command while carrying; walks follow
the route and the avoidance of :mod:`anticipate.sim.crowd`). A leash
keeps the reference within a few centimetres of the body, so a person blocked by a wall does not
accumulate a pull that would make them jump once free.

The 17 COCO keypoints (:meth:`SimPerson.keypoints`) come from the body's pose and a walking gait
whose phase advances with the distance walked (:mod:`anticipate.sim.person_model`); while
gripping, the wrists sit on the gripped points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet as p

from anticipate.scenario_specs import WaypointSpec
from anticipate.sim.person_model import PersonBody, gait_keypoints, keypoints_in_map, place_gripping_hands
from anticipate.sim.walking import WalkController, wrap_yaw

__all__ = ["SimPerson"]

_GRAVITY = 9.81
"""Gravity carried by the counter-gravity force, m/s^2."""

_MAX_YAW_LAG = 0.3
"""Largest yaw of the reference ahead of the body, rad."""


class SimPerson:
    """A person in the simulated lab (see the module docstring).

    Args:
        client: PyBullet client id.
        person_id: Id of the person.
        start: ``(x, y, theta)`` initial pose.
        body: Physical parameters.
        no_collision_with: Bodies the capsule never collides with (the floor).
        color: Shirt colour RGBA.
    """

    def __init__(self, client: int, person_id: str, start: Sequence[float], *,
                 body: PersonBody | None = None, no_collision_with: Sequence[int] = (),
                 color: Sequence[float] = (0.15, 0.35, 0.75, 1.0)) -> None:
        self.client = client
        self.person_id = person_id
        self.params = body or PersonBody()
        bp = self.params
        self._z = bp.clearance + 0.5 * bp.height  # capsule centre height (the body frame)
        col = p.createCollisionShape(p.GEOM_CAPSULE, radius=bp.radius,
                                     height=bp.height - 2.0 * bp.radius, physicsClientId=client)
        vis = self._visual_shape(color)
        x, y, th = (float(v) for v in start)
        self.body_id = p.createMultiBody(
            baseMass=bp.mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
            basePosition=[x, y, self._z], baseOrientation=p.getQuaternionFromEuler([0, 0, th]),
            physicsClientId=client)
        izz = 0.5 * bp.mass * bp.radius ** 2
        # Huge roll/pitch inertia: the constraint's torque limit then cannot be beaten by pushes.
        p.changeDynamics(self.body_id, -1, localInertiaDiagonal=[1e4, 1e4, izz], lateralFriction=0.6,
                         linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        for other in no_collision_with:
            p.setCollisionFilterPair(self.body_id, other, -1, -1, 0, physicsClientId=client)
        self._cid = p.createConstraint(self.body_id, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0],
                                       [0, 0, 0], [x, y, self._z],
                                       childFrameOrientation=p.getQuaternionFromEuler([0, 0, th]),
                                       physicsClientId=client)
        p.changeConstraint(self._cid, maxForce=bp.max_force, physicsClientId=client)
        self._ref = np.array([x, y], dtype=float)
        self._ref_yaw = th
        self._v_cmd = np.zeros(2)
        self._omega_cmd = 0.0
        self._walk = WalkController(bp)
        self._phase = 0.0
        self._grips: list[tuple[int, np.ndarray]] = []  # (constraint id, local point on body)
        self._grip_body: int | None = None
        self._grip_hand_local: list[np.ndarray] = []   # hand pivots in the person frame
        self._grip_hands: list[int] = []               # 0 = left, 1 = right

    # ---- construction ------------------------------------------------------------------------
    def _visual_shape(self, color: Sequence[float]) -> int:
        bp = self.params
        z0 = -self._z  # floor, in the body frame
        skin = [0.85, 0.68, 0.55, 1.0]
        pants = [0.18, 0.18, 0.22, 1.0]
        shapes = [p.GEOM_CAPSULE, p.GEOM_SPHERE, p.GEOM_CYLINDER, p.GEOM_CYLINDER,
                  p.GEOM_CYLINDER, p.GEOM_CYLINDER]
        radii = [0.17, 0.11, 0.075, 0.075, 0.045, 0.045]
        lengths = [0.45, 0.0, 0.88, 0.88, 0.55, 0.55]
        positions = [[0, 0, z0 + 1.22], [0.01, 0, z0 + bp.height - 0.12],
                     [0, 0.1, z0 + 0.46], [0, -0.1, z0 + 0.46],
                     [0, 0.23, z0 + 1.17], [0, -0.23, z0 + 1.17]]
        colors = [list(color), skin, pants, pants, list(color), list(color)]
        return p.createVisualShapeArray(shapeTypes=shapes, radii=radii, lengths=lengths,
                                        visualFramePositions=positions, rgbaColors=colors,
                                        physicsClientId=self.client)

    # ---- state ---------------------------------------------------------------------------------
    def _body_pose(self) -> tuple[np.ndarray, float]:
        pos, orn = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        yaw = p.getEulerFromQuaternion(orn)[2]
        return np.asarray(pos, dtype=float), float(yaw)

    def pose(self) -> np.ndarray:
        """``(x, y, theta)`` of the body on the ground."""
        pos, yaw = self._body_pose()
        return np.array([pos[0], pos[1], yaw])

    def root(self) -> np.ndarray:
        """Hip centre ``(3,)`` in ``map``."""
        pos, _ = self._body_pose()
        return np.array([pos[0], pos[1], self.params.hip_height])

    def velocity(self) -> np.ndarray:
        """Root velocity ``(3,)`` in ``map``."""
        lin, _ = p.getBaseVelocity(self.body_id, physicsClientId=self.client)
        return np.asarray(lin, dtype=float)

    @property
    def arrived(self) -> bool:
        """True when the last walk (goal or scripted path) is finished and the person stands."""
        return self._walk.arrived

    @property
    def walking(self) -> bool:
        """True while moving under a walking mode (goal or waypoints) or a velocity command."""
        return self._walk.walking

    @property
    def gripping(self) -> bool:
        """True while the hands grip a body."""
        return bool(self._grips)

    @property
    def gripped_body(self) -> int | None:
        """Body unique id held by :meth:`grip`, or None."""
        return self._grip_body

    @property
    def mode(self) -> str:
        """``idle``, ``goal``, ``waypoints`` or ``velocity``."""
        return self._walk.mode

    @property
    def walk(self) -> WalkController:
        """The walking controller (the crowd, :mod:`anticipate.sim.crowd`, gives it its route and
        steering)."""
        return self._walk

    # ---- commands ------------------------------------------------------------------------------
    def walk_to(self, xy: Sequence[float], speed: float, face_yaw: float | None = None) -> None:
        """Walks to ``xy`` at ``speed`` m/s, turning toward it; then turns to ``face_yaw`` if given."""
        self._walk.walk_to(xy, speed, face_yaw)

    def follow_waypoints(self, waypoints: Sequence[WaypointSpec], start_time: float,
                         loop: bool = False, turn_back: bool = False) -> None:
        """Walks the waypoints in order from simulated time ``start_time`` (back from the last
        with ``turn_back``, repeating if ``loop``: :meth:`WalkController.follow_waypoints`)."""
        self._walk.follow_waypoints(waypoints, start_time, loop, turn_back)

    def stop(self) -> None:
        """Stands still (decelerating) where it is."""
        self._walk.stop()

    def turn_to(self, yaw: float) -> None:
        """Stops walking and turns on the spot to ``yaw``."""
        self._walk.turn_to(yaw)

    def set_velocity_command(self, vx: float, vy: float, omega: float) -> None:
        """Moves with a map-frame velocity (the force stays limited); replaces other modes."""
        self._walk.set_velocity_command(vx, vy, omega)

    def grip(self, body_id: int, local_points: Sequence[np.ndarray], max_force: float = 150.0,
             frame_yaw: float | None = None) -> None:
        """Grips ``body_id`` at up to two points given in the body's base frame.

        Each hand is a point-to-point constraint limited to ``max_force`` N, pinned where the
        point is now relative to the person, so gripping causes no jump. Collisions between the
        person and the gripped body are disabled while gripping (the hands hold it clear).

        Args:
            body_id: The body to grip.
            local_points: Up to two points relative to the body's origin.
            max_force: Force limit of each hand, N.
            frame_yaw: The map yaw of the frame the points are given in (turned about the body's
                origin, level); None: the body's own frame. A table's ground-truth yaw is folded
                into [0, pi): its body frame may be turned by pi from the yaw the caller knows.
        """
        self.release()
        pts = [np.asarray(q, dtype=float).reshape(3) for q in local_points][:2]
        if not pts:
            return
        bpos, born = p.getBasePositionAndOrientation(body_id, physicsClientId=self.client)
        if frame_yaw is not None and math.isfinite(frame_yaw):
            body_yaw = p.getEulerFromQuaternion(born)[2]
            c, s = math.cos(frame_yaw - body_yaw), math.sin(frame_yaw - body_yaw)
            pts = [np.array([c * q[0] - s * q[1], s * q[0] + c * q[1], q[2]]) for q in pts]
        ppos, porn = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        inv_pos, inv_orn = p.invertTransform(ppos, porn)
        locals_person = []
        for q in pts:
            world, _ = p.multiplyTransforms(bpos, born, q.tolist(), [0, 0, 0, 1])
            local, _ = p.multiplyTransforms(inv_pos, inv_orn, world, [0, 0, 0, 1])
            locals_person.append(np.asarray(local, dtype=float))
        # The hand with the larger lateral (y) coordinate in the person frame is the left one.
        order = np.argsort([-lp[1] for lp in locals_person])
        p.setCollisionFilterPair(self.body_id, body_id, -1, -1, 0, physicsClientId=self.client)
        for n in range(p.getNumJoints(body_id, physicsClientId=self.client)):
            p.setCollisionFilterPair(self.body_id, body_id, -1, n, 0, physicsClientId=self.client)
        self._grip_body = body_id
        for hand, k in enumerate(order):
            cid = p.createConstraint(body_id, -1, self.body_id, -1, p.JOINT_POINT2POINT, [0, 0, 0],
                                     pts[k].tolist(), locals_person[k].tolist(),
                                     physicsClientId=self.client)
            p.changeConstraint(cid, maxForce=float(max_force), physicsClientId=self.client)
            self._grips.append((cid, pts[k]))
            self._grip_hand_local.append(locals_person[k])
            self._grip_hands.append(hand if len(order) == 2 else int(locals_person[k][1] < 0))

    def lift(self, dz: float) -> None:
        """Raises (or lowers, ``dz`` < 0) the gripping hands by ``dz`` m relative to the body."""
        for i, (cid, _) in enumerate(self._grips):
            self._grip_hand_local[i] = self._grip_hand_local[i] + np.array([0.0, 0.0, dz])
            p.changeConstraint(cid, jointChildPivot=self._grip_hand_local[i].tolist(),
                               physicsClientId=self.client)

    def release(self) -> None:
        """Lets go of the gripped body."""
        for cid, _ in self._grips:
            p.removeConstraint(cid, physicsClientId=self.client)
        if self._grip_body is not None:
            body = self._grip_body
            p.setCollisionFilterPair(self.body_id, body, -1, -1, 1, physicsClientId=self.client)
            for n in range(p.getNumJoints(body, physicsClientId=self.client)):
                p.setCollisionFilterPair(self.body_id, body, -1, n, 1, physicsClientId=self.client)
        self._grips = []
        self._grip_hand_local = []
        self._grip_hands = []
        self._grip_body = None

    def grip_points_world(self) -> np.ndarray:
        """``(n, 3)`` map positions of the gripped points (empty when not gripping)."""
        if not self._grips:
            return np.zeros((0, 3))
        bpos, born = p.getBasePositionAndOrientation(self._grip_body, physicsClientId=self.client)
        out = [p.multiplyTransforms(bpos, born, q.tolist(), [0, 0, 0, 1])[0] for _, q in self._grips]
        return np.asarray(out, dtype=float)

    # ---- stepping ------------------------------------------------------------------------------
    def update(self, dt: float) -> None:
        """Advances the person's controller by ``dt`` (called before every physics step).

        Plain floats throughout: this runs every physics step for every person (numpy's
        per-call overhead on 2-vectors cost more than the physics of the body)."""
        walk = self._walk
        walk.advance(dt)
        bp = self.params
        cid = self.client
        pos, orn = p.getBasePositionAndOrientation(self.body_id, physicsClientId=cid)
        px, py = pos[0], pos[1]
        qx, qy, qz, qw = orn
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        vx, vy = float(self._v_cmd[0]), float(self._v_cmd[1])
        vdx, vdy, omega_des = walk.desired_motion(px, py, yaw, math.hypot(vx, vy))
        dvx, dvy = vdx - vx, vdy - vy
        accel = bp.accel * (2.0 if walk.mode == "velocity" else 1.0)
        n = math.hypot(dvx, dvy)
        if n > accel * dt:
            k = accel * dt / n
            dvx, dvy = dvx * k, dvy * k
        vx, vy = vx + dvx, vy + dvy
        self._v_cmd = np.array([vx, vy])
        self._omega_cmd = max(-bp.max_yaw_rate, min(bp.max_yaw_rate, float(omega_des)))
        rx, ry = float(self._ref[0]) + vx * dt, float(self._ref[1]) + vy * dt
        ref_yaw = wrap_yaw(self._ref_yaw + self._omega_cmd * dt)
        lx, ly = rx - px, ry - py
        d = math.hypot(lx, ly)
        if d > bp.leash:
            rx, ry = px + lx * (bp.leash / d), py + ly * (bp.leash / d)
        self._ref = np.array([rx, ry])
        yaw_lag = wrap_yaw(ref_yaw - yaw)
        if abs(yaw_lag) > _MAX_YAW_LAG:
            ref_yaw = wrap_yaw(yaw + math.copysign(_MAX_YAW_LAG, yaw_lag))
        self._ref_yaw = ref_yaw
        half = 0.5 * ref_yaw
        p.changeConstraint(self._cid, jointChildPivot=[rx, ry, self._z],
                           jointChildFrameOrientation=[0.0, 0.0, math.sin(half), math.cos(half)],
                           maxForce=bp.max_force, physicsClientId=cid)
        p.applyExternalForce(self.body_id, -1, [0.0, 0.0, bp.mass * _GRAVITY], pos,
                             p.WORLD_FRAME, physicsClientId=cid)
        speed = math.hypot(vx, vy)
        self._phase = (self._phase + 2.0 * math.pi * speed * dt / bp.stride) % (2.0 * math.pi)

    # ---- keypoints -----------------------------------------------------------------------------
    def keypoints(self) -> np.ndarray:
        """Ground-truth ``(17, 3)`` COCO keypoints in ``map`` (see the module docstring)."""
        pos, yaw = self._body_pose()
        local = gait_keypoints(self.params, self._phase, math.hypot(float(self._v_cmd[0]), float(self._v_cmd[1])))
        if self._grips:
            place_gripping_hands(local, self._grip_hands, self.grip_points_world(), pos, yaw)
        return keypoints_in_map(local, pos, yaw)

    def __repr__(self) -> str:
        x, y, th = self.pose()
        return f"SimPerson({self.person_id!r}, pose=({x:.2f}, {y:.2f}, {th:.2f}), mode={self._walk.mode})"
