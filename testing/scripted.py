"""A scripted kinematic world: a TEST DOUBLE of the robot interface for tick-level tree tests.

This is not a backend and not a simulator: there is no physics, no rendering, no sensing. It
implements :class:`~anticipate.robot.interface.RobotInterface` with the least behaviour that lets a
test tick a tree step by step and assert what the tree asks of the robot:

- the clock advances only in :meth:`ScriptedRobot.spin` (fixed sub-steps of ``step`` seconds);
- the base integrates the commanded velocity (clipped to the limits; zero on stale state; through
  the speed-and-separation guard, :class:`~anticipate.robot.separation.SeparationGuard`, against
  the scripted persons, as a backend's);
  navigation drives straight toward its goal at ``nav_speed`` and turns at ``nav_turn_rate``
  (and holds still while the state is stale); it can be scripted to fail;
- arm, gripper and head actions succeed after a scripted duration, or fail with a scripted name;
- ``grasp_detected`` is true while a gripper is closed on an object, unless a slip is scripted;
- the scene model holds scripted persons and objects that the test moves; a grasped object
  follows the base rigidly; the test displaces the hands (the co-carrier's pull) with
  :meth:`ScriptedRobot.displace_hands` or lets a scripted co-carrier pull the table toward a
  point (:meth:`ScriptedRobot.script_guidance`), and lets go with
  :meth:`ScriptedRobot.person_lets_go`.

Typical use::

    robot = ScriptedRobot(config, pose=(0, 0, 0))
    robot.add_object(SceneObject("table_1", "table", (3, 0, 0), (1.6, 0.8, 0.75)))
    robot.add_person(standing_person(1, (4.5, 0.0)))
    robot.script_failure("navigate", "no_progress", after=1.0)
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from anticipate.behaviors.common import Keys
from anticipate.config import Config
from anticipate.furniture import CHAIR_SIZE, TABLE_SIZE
from anticipate.geometry import se2_compose, se2_inverse, wrap_angle
from anticipate.robot.interface import (
    ActionState,
    LaserScan,
    RGBDFrame,
    RobotInterface,
    RobotState,
)
from anticipate.robot.model import HOME_JOINTS, arm_targets
from anticipate.robot.separation import SeparationGuard, SeparationStatus
from anticipate.scene import (
    Area,
    Layout,
    ObjectClass,
    Person,
    RobotModelState,
    SceneModel,
    SceneObject,
    Slot,
    StaticMap,
)
from anticipate.testing.people import standing_person
from anticipate.testing.scripted_actions import ScriptedAction, ScriptedNavigation

__all__ = ["ScriptedRobot", "lab_world"]

@dataclass
class _Scripted:
    failure: str
    count: int
    after: float


class ScriptedRobot(RobotInterface):
    """The scripted kinematic world (a test double; see the module docstring).

    Args:
        config: Limits (``robot``) and navigation tolerances (``nav``) come from here.
        pose: Start pose ``(x, y, theta)`` in ``map``.
        step: Integration sub-step of :meth:`spin`, s.
        nav_speed: Straight-line navigation speed, m/s.
        action_duration: Default duration of arm, gripper and head actions, s.
    """

    def __init__(self, config: Config | None = None, pose: Sequence[float] = (0.0, 0.0, 0.0),
                 step: float = 0.05, nav_speed: float = 1.0, action_duration: float = 0.2):
        self.config = config or Config()
        self.pose = np.asarray(pose, dtype=float).copy()
        self.step = step
        self.nav_speed = nav_speed
        self.nav_turn_rate = self.config.robot.max_rot
        self.action_duration = action_duration
        self.time = 0.0
        self.commanded_velocity = np.zeros(3)
        self.measured_velocity = np.zeros(3)
        self.separation = SeparationGuard.from_config(self.config, self.footprint_radius)
        """The speed-and-separation guard of :meth:`set_base_velocity`."""
        self.velocity_commands: list[np.ndarray] = []
        self.objects: dict[str, SceneObject] = {}
        self.persons: dict[int, Person] = {}
        self.navigations: list[ScriptedNavigation] = []
        self.actions: list[ScriptedAction] = []
        self.virtual_obstacles = np.zeros((0, 3))
        self.virtual_obstacle_updates = 0
        self.looked_at: list[np.ndarray] = []
        self.compliant = False
        self.payload = 0.0
        self.grippers_closed = {arm: False for arm in self.arms}
        self.rest_ee = {arm: self._default_ee(arm) for arm in self.arms}
        self.ee_poses = {arm: T.copy() for arm, T in self.rest_ee.items()}
        self._ee_base_store = {arm: T[:2, 3].copy() for arm, T in self.ee_poses.items()}
        self.hand_offset = np.zeros(2)
        # The arms start stowed, as a robot starts a mission.
        home = arm_targets(self.arms, HOME_JOINTS)
        self.joint_positions: dict[str, float] = {}
        for arm in self.arms:
            names = self.arm_joint_names(arm)
            values = home[arm] if len(names) == len(HOME_JOINTS) else [0.0] * len(names)
            self.joint_positions.update(zip(names, (float(v) for v in values), strict=False))
        self.held: tuple[str, np.ndarray] | None = None
        self.frozen_state = False
        self._pose_stamp = 0.0
        self._failures: dict[str, collections.deque[_Scripted]] = collections.defaultdict(collections.deque)
        self._slips = 0
        self._touchscreen: tuple[float, dict] | None = None
        self._guidance: tuple[np.ndarray, float, float] | None = None
        self._map = StaticMap(np.zeros((200, 200), dtype=bool), 0.1, (-10.0, -10.0))

    @staticmethod
    def _default_ee(arm: str) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = [0.3, 0.25 if arm == "left" else -0.25, 0.8]
        return T

    # ---- scripting (tests) ---------------------------------------------------------------
    def add_object(self, obj: SceneObject) -> None:
        self.objects[obj.object_id] = obj

    def add_person(self, person: Person) -> None:
        self.persons[person.track_id] = person

    def move_person(self, track_id: int, xy: Sequence[float], velocity: Sequence[float] = (0.0, 0.0)) -> None:
        """Puts person ``track_id`` at ``xy`` (standing keypoints), stamped now."""
        self.persons[track_id] = standing_person(track_id, xy, velocity, self.time)

    def remove_person(self, track_id: int) -> None:
        self.persons.pop(track_id, None)

    def script_failure(self, kind: str, failure: str, count: int = 1, after: float = 0.0) -> None:
        """The next ``count`` actions of ``kind`` fail with ``failure`` ``after`` seconds in.

        ``kind`` is one of ``navigate``, ``arm`` (joint motions), ``cartesian``, ``gripper``, ``head``.
        """
        self._failures[kind].append(_Scripted(failure, count, after))

    def script_grasp_slip(self, times: int = 1) -> None:
        """The next ``times`` gripper closures hold nothing (``grasp_detected`` stays False)."""
        self._slips += times

    def script_touchscreen(self, entry: dict, at: float) -> None:
        """The person enters ``entry`` (``{"table": id, "side": +1|-1}``) at time ``at``."""
        self._touchscreen = (at, dict(entry))

    def displace_hands(self, dx: float, dy: float) -> None:
        """Displaces both grasp frames by ``(dx, dy)`` in ``base_link`` (the co-carrier's pull)."""
        self.hand_offset = np.array([dx, dy], dtype=float)
        self._apply_hand_offset()

    def script_guidance(self, target_xy: Sequence[float] | None, pull: float = 0.06,
                        stop_radius: float = 0.3) -> None:
        """The co-carrier guides the held table toward ``target_xy`` (``map``): while the arms are
        compliant and hold an object farther than ``stop_radius`` from it, the hands are displaced
        ``pull`` metres toward it (in ``base_link``), then left at rest. None stops guiding."""
        self._guidance = None if target_xy is None else (np.asarray(target_xy, float)[:2].copy(),
                                                          float(pull), float(stop_radius))

    def person_lets_go(self) -> None:
        """The co-carrier lets go: the table drops out of the grippers."""
        self.held = None

    def freeze_state(self, frozen: bool = True) -> None:
        """While frozen, the pose is no longer refreshed (stale state)."""
        self.frozen_state = frozen

    def _take_failure(self, kind: str) -> _Scripted | None:
        queue = self._failures.get(kind)
        if not queue:
            return None
        entry = queue[0]
        entry.count -= 1
        if entry.count <= 0:
            queue.popleft()
        return entry

    def _apply_hand_offset(self) -> None:
        for arm in self.arms:
            self.ee_poses[arm][:2, 3] = self._ee_base[arm] + self.hand_offset

    @property
    def _ee_base(self) -> dict[str, np.ndarray]:
        return self._ee_base_store

    def _set_ee(self, arm: str, T: np.ndarray) -> None:
        self.ee_poses[arm] = np.asarray(T, dtype=float).copy()
        self._ee_base[arm] = self.ee_poses[arm][:2, 3].copy()
        self.ee_poses[arm][:2, 3] += self.hand_offset

    # ---- clock --------------------------------------------------------------------------
    def now(self) -> float:
        return self.time

    def spin(self, duration: float) -> None:
        remaining = float(duration)
        while remaining > 1e-12:
            dt = min(self.step, remaining)
            self._step(dt)
            remaining -= dt

    def _step(self, dt: float) -> None:
        self.time += dt
        pose_before = self.pose.copy()
        carriers = self._co_carriers()
        active = [n for n in self.navigations if n.state is ActionState.RUNNING]
        stale = self.time - self._pose_stamp > self.config.safety.stale_state_timeout
        if active and stale:  # as a backend must: no motion on stale state
            self.measured_velocity = np.zeros(3)
        elif active:
            active[-1].step(dt)
        else:
            v = self.commanded_velocity
            c, s = np.cos(self.pose[2]), np.sin(self.pose[2])
            self.pose[0] += (c * v[0] - s * v[1]) * dt
            self.pose[1] += (s * v[0] + c * v[1]) * dt
            self.pose[2] = wrap_angle(self.pose[2] + v[2] * dt)
            self.measured_velocity = v.copy()
        if not self.frozen_state:
            self._pose_stamp = self.time
        if self.held is not None:
            obj_id, rel = self.held
            obj = self.objects[obj_id]
            obj.pose = se2_compose(self.pose, rel)
            if obj.cls.yaw_symmetry == 2:
                obj.pose[2] = obj.pose[2] % np.pi
            obj.stamp = self.time
        self._guide()
        if carriers:
            # A co-carrier holding the far end walks with the table the robot moves.
            move = se2_compose(self.pose, se2_inverse(pose_before))
            c, s = np.cos(move[2]), np.sin(move[2])
            for tid in carriers:
                kp = self.persons[tid].keypoints
                xy = kp[:, :2].copy()
                kp[:, 0] = c * xy[:, 0] - s * xy[:, 1] + move[0]
                kp[:, 1] = s * xy[:, 0] + c * xy[:, 1] + move[1]
        for person in self.persons.values():
            person.keypoints[:, :2] += person.velocity[:2] * dt
            person.stamp = self.time

    def _co_carriers(self, max_dist: float = 0.6) -> list[int]:
        """Persons whose wrists are at the far end of the held object (they carry it)."""
        if self.held is None:
            return []
        obj = self.objects[self.held[0]]
        axis = np.array([np.cos(obj.pose[2]), np.sin(obj.pose[2])])
        ends = [obj.pose[:2] + 0.5 * obj.size[0] * axis, obj.pose[:2] - 0.5 * obj.size[0] * axis]
        far = max(ends, key=lambda e: float(np.hypot(*(e - self.pose[:2]))))
        out = []
        for tid, person in self.persons.items():
            wrists = person.keypoints[[9, 10], :2]
            if np.all(np.isfinite(wrists)) and float(np.min(np.hypot(*(wrists - far).T))) <= max_dist:
                out.append(tid)
        return out

    def _guide(self) -> None:
        if self._guidance is None:
            return
        target, pull, radius = self._guidance
        if not (self.compliant and self.held is not None):
            if np.any(self.hand_offset):
                self.displace_hands(0.0, 0.0)
            return
        d = target - self.objects[self.held[0]].pose[:2]
        dist = float(np.hypot(*d))
        if dist <= radius:
            self.displace_hands(0.0, 0.0)
            return
        c, s = np.cos(self.pose[2]), np.sin(self.pose[2])
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]) / dist
        self.displace_hands(*(pull * local))

    # ---- state --------------------------------------------------------------------------
    def state(self) -> RobotState:
        return RobotState(pose=self.pose.copy(), velocity=self.measured_velocity.copy(),
                          joint_positions=dict(self.joint_positions),
                          ee_poses={a: T.copy() for a, T in self.ee_poses.items()},
                          stamp=self._pose_stamp, pose_stamp=self._pose_stamp)

    def scene_model(self) -> SceneModel:
        robot = RobotModelState(self.pose.copy(), self.measured_velocity.copy(), self.time)
        persons = [Person(p.track_id, p.keypoints.copy(), p.velocity.copy(), p.stamp)
                   for p in self.persons.values()]
        objects = [SceneObject(o.object_id, o.cls, o.pose.copy(), o.size, o.stamp)
                   for o in self.objects.values()]
        return SceneModel(stamp=self.time, persons=persons, robot=robot, objects=objects)

    def static_map(self) -> StaticMap:
        return self._map

    # ---- base ---------------------------------------------------------------------------
    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        lim = self.config.robot
        v = np.array([vx, vy, omega], dtype=float)
        if not np.all(np.isfinite(v)) or self.time - self._pose_stamp > self.config.safety.stale_state_timeout:
            v = np.zeros(3)
        speed = float(np.hypot(v[0], v[1]))
        if speed > lim.max_lin:
            v[:2] *= lim.max_lin / speed
        v[2] = float(np.clip(v[2], -lim.max_rot, lim.max_rot))
        v = self.separation.limit(v, self.time, self.pose, None, list(self.persons.values()))
        self.commanded_velocity = v
        self.velocity_commands.append(v.copy())
        return v.copy()

    def separation_status(self) -> SeparationStatus:
        return self.separation.status()

    def set_separation_exempt(self, track_ids: Iterable[int]) -> None:
        self.separation.set_exempt(track_ids)

    def navigate_to(self, goal: ArrayLike, *, tolerance: float | None = None,
                    yaw_tolerance: float | None = None) -> ScriptedNavigation:
        for nav in self.navigations:
            nav.cancel()
        scripted = self._take_failure("navigate")
        nav = ScriptedNavigation(
            self, goal,
            self.config.nav.goal_tolerance if tolerance is None else tolerance,
            self.config.nav.goal_yaw_tolerance if yaw_tolerance is None else yaw_tolerance,
            scripted.failure if scripted else None, scripted.after if scripted else 0.0)
        self.navigations.append(nav)
        return nav

    def publish_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        self.virtual_obstacles = np.asarray(points, dtype=float).reshape(-1, 3).copy()
        self.virtual_obstacle_updates += 1

    # ---- arms and grippers ------------------------------------------------------------
    def _action(self, kind: str, on_success: Callable[[], None] | None = None,
                duration: float | None = None) -> ScriptedAction:
        scripted = self._take_failure(kind)
        dur = self.action_duration if duration is None else duration
        if scripted is not None:
            dur = scripted.after
        action = ScriptedAction(self, dur, scripted.failure if scripted else None, on_success, kind)
        self.actions.append(action)
        return action

    def move_arm_joints(self, targets: Mapping[str, Sequence[float]],
                        duration: float | None = None) -> ScriptedAction:
        def apply() -> None:
            for arm, q in targets.items():
                for name, value in zip(self.arm_joint_names(arm), q, strict=False):
                    self.joint_positions[name] = float(value)
        return self._action("arm", apply, duration)

    def move_arm_cartesian(self, paths: Mapping[str, Sequence[np.ndarray]],
                           speed: float | None = None) -> ScriptedAction:
        def apply() -> None:
            for arm, path in paths.items():
                if len(path):
                    self._set_ee(arm, path[-1])
        return self._action("cartesian", apply)

    def arm_joint_names(self, arm: str) -> list[str]:
        return [f"arm_{arm}_{i}_joint" for i in range(1, 8)]

    def set_grippers(self, arms: Sequence[str], closed: bool) -> ScriptedAction:
        arms = list(arms)

        def apply() -> None:
            for arm in arms:
                self.grippers_closed[arm] = closed
            if not closed:
                self.held = None
                return
            if self._slips > 0:
                self._slips -= 1
                return
            obj = self._object_between_hands()
            if obj is not None:
                self.held = (obj.object_id, se2_compose(se2_inverse(self.pose), obj.pose))
        return self._action("gripper", apply)

    def _object_between_hands(self) -> SceneObject | None:
        """The object nearest to the grippers' midpoint, within 1.2 m of it."""
        mid_base = np.mean([T[:2, 3] for T in self.ee_poses.values()], axis=0)
        c, s = np.cos(self.pose[2]), np.sin(self.pose[2])
        mid = self.pose[:2] + np.array([c * mid_base[0] - s * mid_base[1], s * mid_base[0] + c * mid_base[1]])
        best, best_d = None, 1.2
        for obj in self.objects.values():
            d = float(np.hypot(*(obj.pose[:2] - mid))) - 0.5 * min(obj.size[0], obj.size[1])
            if d < best_d:
                best, best_d = obj, d
        return best

    def grasp_detected(self, arm: str) -> bool:
        return bool(self.grippers_closed.get(arm, False) and self.held is not None)

    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        self.compliant = bool(enabled)
        self.payload = float(payload_kg) if enabled else 0.0

    def compliance_enabled(self) -> bool:
        return self.compliant

    # ---- head and sensors --------------------------------------------------------------
    def look_at(self, point: ArrayLike, frame: str = "map") -> ScriptedAction:
        self.looked_at.append(np.asarray(point, dtype=float).copy())
        return self._action("head", None, 0.1)

    def rgbd(self) -> RGBDFrame | None:
        return None

    def laser_scan(self) -> LaserScan | None:
        return None

    def touchscreen_input(self) -> dict | None:
        if self._touchscreen is not None and self.time >= self._touchscreen[0]:
            return dict(self._touchscreen[1])
        return None

    # ---- inspection (tests) -------------------------------------------------------------
    @property
    def active_navigation(self) -> ScriptedNavigation | None:
        running = [n for n in self.navigations if n.state is ActionState.RUNNING]
        return running[-1] if running else None


def lab_world(config: Config | None = None, with_chair: bool = True, person: bool = True):
    """A small scripted lab for tree tests: the robot, one table in the table pickup area, one
    chair in the chair pickup area, a table slot and a chair slot, a person at the table.

    Returns:
        ``(robot, blackboard)``: the :class:`ScriptedRobot` and the mission's initial blackboard
        (as :func:`anticipate.trees.mission.mission_blackboard` builds it).
    """
    robot = ScriptedRobot(config, pose=(0.0, 0.0, 0.0))
    robot.add_object(SceneObject("table_1", ObjectClass.TABLE, np.array([4.0, 0.0, 0.0]), TABLE_SIZE))
    slots = [Slot("T1", ObjectClass.TABLE, 4.0, 4.0, np.pi / 2)]
    if with_chair:
        robot.add_object(SceneObject("chair_1", ObjectClass.CHAIR, np.array([0.0, -4.0, 0.0]), CHAIR_SIZE))
        slots.append(Slot("C1", ObjectClass.CHAIR, 2.0, 4.5, 0.0))
    if person:
        robot.add_person(standing_person(1, (5.3, 0.0), stamp=0.0))
    table_area = Area("table pickup area", ((2.5, -1.5), (5.5, -1.5), (5.5, 1.5), (2.5, 1.5)))
    chair_area = Area("chair pickup area", ((-1.0, -5.0), (1.0, -5.0), (1.0, -3.0), (-1.0, -3.0)))
    blackboard = {Keys.LAYOUT: Layout(slots), Keys.TABLE_AREA: table_area,
                  Keys.CHAIR_AREA: chair_area, Keys.PLACEMENTS: []}
    return robot, blackboard
