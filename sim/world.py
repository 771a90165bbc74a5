"""The simulated lab: a PyBullet world built from a :class:`~anticipate.scenario.Scenario`.

:class:`SimWorld` owns one PyBullet client (DIRECT unless ``gui``): the floor, the walls and
occluders as static boxes, the furniture (multi-link URDFs from :mod:`anticipate.sim.assets`), the
people (:class:`~anticipate.sim.people.SimPerson`; scripted ones start walking on their own, and
:class:`~anticipate.sim.crowd.Crowd` routes and steers every walk round walls, furniture, the robot
and each other) and the external cameras (:class:`~anticipate.sim.cameras.ExternalCamera`). Furniture at rest
sleeps (PyBullet deactivation: its resting contacts cost no solver time) until a contact or a grip
constraint wakes it (:meth:`SimWorld.wake_object` before pushing it with an external force).
Other parts of the simulator (the robot, the co-carrier's policy) plug in through
:meth:`SimWorld.add_step_hook`, which runs before every physics step or at a slower rate of its own.

Ground truth (:meth:`SimWorld.object_pose`, :meth:`SimWorld.ground_truth`) exists for metrics
and tests only; perception must work from rendered images.

Segmentation: every (body, link) the world knows maps to a label ``(class, object_id)`` with
class ``table`` (tabletop link only), ``table_leg``, ``chair``, ``person``, ``robot``,
``wall`` or ``obstacle`` (a box put in at run time), and each label has a stable compact id
(:meth:`SimWorld.segmentation_labels`); the floor and the sky are 0.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.errors import UserError
from anticipate.geometry import fold_pi
from anticipate.robot.interface import RGBDFrame
from anticipate.robot.model import ROBOT_MODELS
from anticipate.scenario_specs import FurnitureSpec, Scenario, WallSpec
from anticipate.scene import (
    ObjectClass,
    Person,
    RobotModelState,
    SceneModel,
    SceneObject,
    StaticMap,
)
from anticipate.sim.assets import CHAIR_FRICTION, FURNITURE_FRICTION, furniture_model
from anticipate.sim.cameras import ExternalCamera, register_labeler
from anticipate.sim.crowd import Crowd
from anticipate.sim.people import SimPerson
from anticipate.sim.physics_rate import physics_dt, step_fraction

__all__ = ["SimWorld", "GRAVITY", "SOLVER_ITERATIONS", "CONSTRAINT_ERP", "CONTACT_ERP",
           "FRICTION_ERP", "SETTLE_TIME"]

GRAVITY = -9.81
"""Gravity along the world's z, m/s^2."""
SOLVER_ITERATIONS = 20
"""Solver iterations per physics step: enough for stacked contacts of furniture legs and the grip
constraints at 240 and at 120 Hz (the iterations converge each step's impulses; their number
does not depend on the step)."""

CONSTRAINT_ERP = 0.2
"""Share of a constraint's position error (grips, grasps, the people's drive, joint limits)
corrected per 1/240 s (PyBullet's default per step at 240 Hz); converted per step by
:func:`~anticipate.sim.physics_rate.step_fraction` so the correction per second is the same at
any physics rate."""
CONTACT_ERP = 0.08
"""The same for contact penetration (PyBullet's default at 240 Hz)."""
FRICTION_ERP = 0.2
"""The same for friction drift (PyBullet's default at 240 Hz)."""
SETTLE_TIME = 10.0 / 240.0
"""Simulated time the furniture settles on the floor before anything runs, s."""

_WALL_RGBA = (0.86, 0.84, 0.80, 1.0)
_FLOOR_RGBA = (0.55, 0.56, 0.58, 1.0)
_BOX_RGBA = (0.62, 0.45, 0.25, 1.0)
_PERSON_COLORS = [(0.15, 0.35, 0.75, 1.0), (0.70, 0.20, 0.20, 1.0), (0.20, 0.60, 0.30, 1.0),
                  (0.60, 0.45, 0.15, 1.0), (0.50, 0.25, 0.60, 1.0)]


class SimWorld:
    """The simulated lab (see the module docstring).

    Args:
        scenario: The scenario to build.
        gui: Open PyBullet's GUI instead of DIRECT.
        seed: Seed of :attr:`rng` (defaults to the scenario's seed).
        config: The system config (kept for the parts plugged into the world).
        dt: Physics time step, s; None takes ``1 / config.robot.physics_rate``.

    Raises:
        ConfigError: ``config.robot.physics_rate`` is not a positive finite rate (``dt`` None).
        ValueError: An explicit ``dt`` is not positive and finite.
    """

    def __init__(self, scenario: Scenario, *, gui: bool = False, seed: int | None = None,
                 config: Config | None = None, dt: float | None = None) -> None:
        self.scenario = scenario
        self.config = config or Config()
        if dt is None:
            dt = physics_dt(self.config)
        elif not (math.isfinite(float(dt)) and float(dt) > 0.0):
            raise ValueError(f"physics time step must be positive and finite, got {dt!r}")
        self.dt = float(dt)
        self.time = 0.0
        self.seed = scenario.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        if gui and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise UserError("--gui needs a display (DISPLAY is not set); run headless without --gui")
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise UserError("cannot connect to PyBullet (is a GUI already open?)")
        self._closed = False
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=cid)
        p.setTimeStep(self.dt, physicsClientId=cid)
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS,
                                    deterministicOverlappingPairs=1,
                                    erp=step_fraction(CONSTRAINT_ERP, self.dt),
                                    contactERP=step_fraction(CONTACT_ERP, self.dt),
                                    frictionERP=step_fraction(FRICTION_ERP, self.dt),
                                    physicsClientId=cid)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        self._hooks: list[Callable[[float], None]] = []
        # per hook: [fn, period, next due time, time of the previous call] (see add_step_hook)
        self._hook_rates: list[list] = []
        self._labels: dict[tuple[int, int], tuple[str, str]] = {}   # (body, link) or (body, -2)
        self._label_ids: dict[tuple[str, str], int] = {}
        self.floor_id = self._make_floor()
        self.wall_bodies: list[int] = []
        for i, wall in enumerate(scenario.walls):
            body = self._make_wall(wall)
            self.wall_bodies.append(body)
            self.register_body(body, "wall", f"{'occluder' if wall.occluder else 'wall'}_{i}")
        self.object_bodies: dict[str, int] = {}
        self.object_specs: dict[str, FurnitureSpec] = {}
        self._object_base_height: dict[str, float] = {}
        for spec in scenario.furniture:
            self._make_furniture(spec)
        # Settle the furniture on the floor before anything runs (people are not there yet: their
        # weight support runs in their own update).
        for _ in range(max(1, int(round(SETTLE_TIME / self.dt)))):
            p.stepSimulation(physicsClientId=cid)
        self.people: dict[str, SimPerson] = {}
        self._person_track_ids: dict[str, int] = {}
        for who in scenario.people:
            person = self.add_person(who.person_id, who.start)
            if who.role == "scripted":
                person.follow_waypoints(who.waypoints, who.start_time, loop=who.loop,
                                        turn_back=who.turn_back)
        self.extra_bodies: dict[str, int] = {}
        self.cameras: dict[str, ExternalCamera] = {
            c.name: ExternalCamera(c.name, c.position, c.look_at, c.fov, c.width, c.height)
            for c in scenario.cameras}
        self._robot_body: int | None = None
        self._robot_radius = ROBOT_MODELS[scenario.robot.model].footprint_radius
        self._robot_pose_fn: Callable[[], np.ndarray] | None = None
        self._robot_velocity_fn: Callable[[], np.ndarray] | None = None
        register_labeler(cid, self.label_link, self.label_id)
        self.crowd = Crowd(self)

    # ---- building ------------------------------------------------------------------------------
    def _make_floor(self) -> int:
        x0, x1, y0, y1 = self.scenario.bounds(margin=1.0)
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        half = [0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.05]
        col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_FLOOR_RGBA,
                                  visualFramePosition=[cx, cy, -0.05], physicsClientId=self.client)
        body = p.createMultiBody(0.0, col, vis, [0, 0, 0], physicsClientId=self.client)
        p.changeDynamics(body, -1, lateralFriction=1.0, physicsClientId=self.client)
        return body

    def _make_wall(self, wall: WallSpec) -> int:
        x, y, th = wall.pose
        half = [0.5 * (wall.length + wall.thickness), 0.5 * wall.thickness, 0.5 * wall.height]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_WALL_RGBA,
                                  physicsClientId=self.client)
        return p.createMultiBody(0.0, col, vis, [x, y, 0.5 * wall.height],
                                 p.getQuaternionFromEuler([0, 0, th]), physicsClientId=self.client)

    def _make_furniture(self, spec: FurnitureSpec) -> None:
        model = furniture_model(spec.cls, spec.size)
        x, y, th = spec.pose
        body = p.loadURDF(str(model.urdf), [x, y, model.base_height + 0.001],
                          p.getQuaternionFromEuler([0, 0, th]), physicsClientId=self.client)
        for link in [-1] + list(range(p.getNumJoints(body, physicsClientId=self.client))):
            # Furniture at rest sleeps (its floor contacts leave the solver) until something
            # touches it or a grip constraint joins it to a moving body.
            # Two calls: PyBullet drops every other argument of a link's changeDynamics that
            # also sets activationState (the legs kept the URDF's friction of 0.5).
            p.changeDynamics(body, link, lateralFriction=CHAIR_FRICTION if spec.cls == "chair"
                             else FURNITURE_FRICTION, spinningFriction=0.001,
                             rollingFriction=0.0, physicsClientId=self.client)
            p.changeDynamics(body, link, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                             physicsClientId=self.client)
            if spec.cls == "table":
                cls = "table" if link == -1 else "table_leg"
            else:
                cls = "chair"
            self._register_label((body, link), (cls, spec.object_id))
        self.object_bodies[spec.object_id] = body
        self.object_specs[spec.object_id] = spec
        self._object_base_height[spec.object_id] = model.base_height

    # ---- labels --------------------------------------------------------------------------------
    def _register_label(self, key: tuple[int, int], label: tuple[str, str]) -> None:
        self._labels[key] = label
        if label not in self._label_ids:
            self._label_ids[label] = len(self._label_ids) + 1

    def add_person(self, person_id: str, start) -> SimPerson:
        """Puts a person (standing, idle) at ``start`` ``(x, y, theta)``: it walks with the others
        from the next step on, the sensor network's keypoint detector sees it (it detects every
        person of :attr:`people`) and it is part of :meth:`ground_truth`.

        Raises:
            ValueError: ``person_id`` is taken.
        """
        if person_id in self.people:
            raise ValueError(f"a person {person_id!r} is already in the world")
        k = len(self.people)
        person = SimPerson(self.client, person_id, start, no_collision_with=[self.floor_id],
                           color=_PERSON_COLORS[k % len(_PERSON_COLORS)])
        self.people[person_id] = person
        self._person_track_ids[person_id] = k + 1
        self.register_body(person.body_id, "person", person_id)
        return person

    def add_static_box(self, name: str, center_xy, size, yaw: float = 0.0) -> int:
        """Puts a static box on the floor (an obstacle that was not there when the map was made:
        it is not in :meth:`static_map`, the laser and the cameras see it, segmentation labels it
        ``obstacle``); returns its body.

        Args:
            name: Its name (its label's id).
            center_xy: ``(x, y)`` of its centre on the floor, m.
            size: ``(length, width, height)``, m.
            yaw: Its yaw, rad.

        Raises:
            ValueError: ``name`` is taken.
        """
        if name in self.extra_bodies:
            raise ValueError(f"a body {name!r} is already in the world")
        half = [0.5 * float(v) for v in size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_BOX_RGBA,
                                  physicsClientId=self.client)
        body = p.createMultiBody(0.0, col, vis, [float(center_xy[0]), float(center_xy[1]), half[2]],
                                 p.getQuaternionFromEuler([0, 0, float(yaw)]), physicsClientId=self.client)
        self.extra_bodies[name] = body
        self.register_body(body, "obstacle", name)
        return body

    def register_body(self, body_id: int, cls: str, object_id: str) -> None:
        """Labels every link of ``body_id`` as ``(cls, object_id)`` for segmentation."""
        self._register_label((body_id, -2), (cls, object_id))

    def attach_robot(self, body_id: int, footprint_radius: float | None = None, object_id: str = "robot",
                     pose_fn: Callable[[], np.ndarray] | None = None,
                     velocity_fn: Callable[[], np.ndarray] | None = None) -> None:
        """Declares the robot's body: it is labelled ``robot`` and appears in :meth:`ground_truth`.

        Args:
            body_id: The robot's body.
            footprint_radius: Base radius, m (None: the scenario's robot model's).
            object_id: Label of the robot in segmentation.
            pose_fn: Ground-truth ``(x, y, theta)`` of ``base_link`` (needed when the base moves
                through joints rather than as the body's base); defaults to the body's base pose.
            velocity_fn: Ground-truth ``(vx, vy, omega)`` in ``base_link``; defaults to the body's
                base velocity.
        """
        self._robot_body = int(body_id)
        if footprint_radius is not None:
            self._robot_radius = float(footprint_radius)
        self._robot_pose_fn = pose_fn
        self._robot_velocity_fn = velocity_fn
        self.register_body(body_id, "robot", object_id)

    def robot_pose(self) -> np.ndarray | None:
        """GROUND TRUTH pose of the attached robot, or None without one."""
        if self._robot_body is None:
            return None
        return self._attached_robot_pose(self._robot_body)

    def _attached_robot_pose(self, body: int) -> np.ndarray:
        if self._robot_pose_fn is not None:
            return np.asarray(self._robot_pose_fn(), dtype=float)[:3].copy()
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return np.array([pos[0], pos[1], p.getEulerFromQuaternion(orn)[2]])

    def label_link(self, body_id: int, link_index: int) -> tuple[str, str] | None:
        """``(class, object_id)`` of a body's link, or None for the floor. Unknown bodies are taken
        for the robot (it is the only body the world did not build)."""
        label = self._labels.get((body_id, link_index)) or self._labels.get((body_id, -2))
        if label is not None:
            return label
        if body_id == self.floor_id:
            return None
        self._register_label((body_id, -2), ("robot", "robot"))
        return ("robot", "robot")

    def label_id(self, label: tuple[str, str]) -> int:
        """Stable compact segmentation id of a label (registered on first use)."""
        if label not in self._label_ids:
            self._label_ids[label] = len(self._label_ids) + 1
        return self._label_ids[label]

    def segmentation_labels(self) -> dict[int, tuple[str, str]]:
        """Compact id -> ``(class, object_id)`` of everything the world labels (0 = background)."""
        return {idx: label for label, idx in self._label_ids.items()}

    # ---- stepping ------------------------------------------------------------------------------
    def add_step_hook(self, fn: Callable[[float], None], rate: float | None = None) -> None:
        """Calls ``fn(dt)`` before physics steps (after the people's own update).

        Args:
            fn: The hook, called with ``dt``: the simulated time since its previous call (one
                physics step at its first call).
            rate: Calls per simulated second; None (or at least the physics rate) calls it before
                every physics step. A slower hook (work that needs no physics rate: a person's policy)
                runs before the first step and then before the first step at or after each
                period; the steps are the same for the same rate and ``dt`` (deterministic).
        """
        period = 0.0 if rate is None or rate <= 0 else 1.0 / float(rate)
        if period <= self.dt * (1.0 + 1e-9):
            period = 0.0
        self._hooks.append(fn)
        # [fn, period, next due time, time of the previous call]
        self._hook_rates.append([fn, period, -math.inf, None])

    def remove_step_hook(self, fn: Callable[[float], None]) -> None:
        """Removes a hook added with :meth:`add_step_hook` (no-op if absent)."""
        if fn in self._hooks:
            k = self._hooks.index(fn)
            del self._hooks[k]
            del self._hook_rates[k]

    def step(self, n: int = 1) -> None:
        """Runs ``n`` physics steps: people, hooks (each at its rate), ``stepSimulation``;
        advances :attr:`time`."""
        cid = self.client
        people = list(self.people.values())
        dt = self.dt
        step_sim = p.stepSimulation
        for _ in range(int(n)):
            for person in people:
                person.update(dt)
            now = self.time
            for entry in list(self._hook_rates):
                fn, period = entry[0], entry[1]
                if not period:
                    fn(dt)
                    continue
                if now + 1e-9 < entry[2]:
                    continue
                last = entry[3]
                entry[3] = now
                # due times on a fixed grid from the first call: no drift from step rounding
                entry[2] = now + period if last is None else max(entry[2] + period, now + 0.5 * dt)
                fn(dt if last is None else now - last)
            step_sim(physicsClientId=cid)
            self.time += dt

    def run(self, seconds: float) -> None:
        """Steps for ``seconds`` of simulated time."""
        self.step(max(0, int(round(seconds / self.dt))))

    # ---- maps and ground truth -----------------------------------------------------------------
    def static_map(self, resolution: float = 0.05) -> StaticMap:
        """Occupancy grid of the walls and occluders (not furniture, people or the robot):
        :meth:`~anticipate.scenario_specs.Scenario.static_map`."""
        return self.scenario.static_map(resolution)

    def object_pose(self, object_id: str) -> np.ndarray:
        """GROUND TRUTH ``(x, y, theta)`` of a piece of furniture (metrics and tests only).

        Tables keep theta in [0, pi) (their 180 degree symmetry).
        """
        body = self.object_bodies[object_id]
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        yaw = p.getEulerFromQuaternion(orn)[2]
        if self.object_specs[object_id].cls == "table":
            yaw = fold_pi(yaw)
        return np.array([pos[0], pos[1], yaw])

    def wake_object(self, object_id: str) -> None:
        """Wakes a sleeping piece of furniture (furniture at rest sleeps; contacts and
        constraints wake it, but ``applyExternalForce`` on a sleeping body does nothing)."""
        body = self.object_bodies[object_id]
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=self.client)

    def object_height(self, object_id: str) -> float:
        """GROUND TRUTH lift of a piece of furniture above its resting height, m."""
        pos, _ = p.getBasePositionAndOrientation(self.object_bodies[object_id],
                                                 physicsClientId=self.client)
        return float(pos[2] - self._object_base_height[object_id])

    def ground_truth(self) -> SceneModel:
        """GROUND TRUTH scene model: every person, the robot (if attached), every object."""
        persons = [Person(track_id=self._person_track_ids[pid], keypoints=person.keypoints(),
                          velocity=person.velocity(), stamp=self.time)
                   for pid, person in self.people.items()]
        objects = []
        for oid, spec in self.object_specs.items():
            objects.append(SceneObject(object_id=oid, cls=ObjectClass(spec.cls),
                                       pose=self.object_pose(oid), size=spec.size, stamp=self.time,
                                       covariance=np.zeros((3, 3)), confidence=1.0, mesh=spec.cls))
        robot = None
        if self._robot_body is not None:
            pose = self._attached_robot_pose(self._robot_body)
            if self._robot_velocity_fn is not None:
                vel = np.asarray(self._robot_velocity_fn(), dtype=float)[:3].copy()
            else:
                lin, ang = p.getBaseVelocity(self._robot_body, physicsClientId=self.client)
                c, s = math.cos(pose[2]), math.sin(pose[2])
                vel = np.array([c * lin[0] + s * lin[1], -s * lin[0] + c * lin[1], ang[2]])
            robot = RobotModelState(pose=pose, velocity=vel,
                                    stamp=self.time, covariance=np.zeros((3, 3)),
                                    footprint_radius=self._robot_radius)
        return SceneModel(stamp=self.time, persons=persons, robot=robot, objects=objects)

    # ---- cameras -------------------------------------------------------------------------------
    def render_camera(self, name: str) -> RGBDFrame:
        """One frame of the external camera ``name`` (``frame_id`` ``map``, stable seg ids)."""
        cam = self.cameras[name]
        return cam.render(self.client, self.label_link, label_id=self.label_id, stamp=self.time)

    # ---- lifetime ------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnects the PyBullet client (idempotent)."""
        if not self._closed:
            self._closed = True
            register_labeler(self.client, None)
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
