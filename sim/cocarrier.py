"""The simulated co-carrier's mind: the person who lifts and carries a table with the robot.

A :class:`CoCarrier` is a state machine ticked by a world step hook. It drives a
:class:`~anticipate.sim.people.SimPerson` (walk, turn, grip, hand velocity) and reads the world's
ground truth (the simulated person *is* the world: it may know where the tables are)::

    approach --arrived--> wait --robot holds the other end + reaction time--> lift --> guide
    guide (baseline)      --its own noisy target reached--> settle --settle_time--> lower
    guide (anticipation)  --within handover_distance--> handover (passive, compliant hands)
                          --robot still for handover_patience or robot let go--> lower
    guide (either)        --no 5 cm of progress for stall_time--> settle (it gives up)
    lower --hands back at grip height--> release: done
    any carrying state    --world.time >= let_go_at or let_go()--> let_go (released mid-carry, walks off)
    done --repeat and tables left in the pickup area--> approach (the next table); a retreat that
         a wall stops (not 5 cm nearer for STALL_TIME) ends where the person stands

Its walks (to its end of a table, stepping back) are legs round the furniture
(:func:`anticipate.sim.walk_planning.plan_walk`: round its own table to the end it wants), each
walked like any person's walk, on a route round walls and furniture and avoiding the robot and
the other people (:mod:`anticipate.sim.crowd`); while it carries, the carry alone moves it.

The person's choices are seeded (``rng``): which table and which end in the pickup area, whether
and where it changes its mind on the way (probability ``p_switch``: the other end or another
table), which free slot it intends (``slot_choice``), the imprecision of its target (``sigma_pos``,
``sigma_yaw``, drawn once per carry), and hesitation pauses while carrying. Its parameters are
:class:`anticipate.cocarrier_params.CoCarrierParams` (the presets S1 and S2 in
:data:`~anticipate.cocarrier_params.SUBJECTS`), validated where a scenario or a bench names them.

Conventions: the person's ``side`` ``p`` is the end of the table it holds (+1: the table's +x end,
-1: its -x end); the robot takes the other end, ``s = -p`` of Algorithm 2. By default
(``side_choice: lead``) it takes the end toward the slot it intends, so it walks ahead and the
robot follows forward as in the paper's Fig. 4; when the robot has to lead backwards (the person
pushes), the turn rule of Algorithm 3 (lines 13-15) aligns the robot with the table like a
reversing trailer, which drifts without the goal term: the baseline may then give up.

While handing over (anticipation) the person follows the robot's ground-truth base motion and
brings its end back to where the robot held the table at the grasp, so the robot's compliant
hands return to rest (the paper's operator "moves the end-effectors back", Alg. 3 line 20).

The module is one state machine and stays whole: its decisions and state handlers share the
person's state (its table, end, target and clocks). Its parameters live in
:mod:`anticipate.cocarrier_params`, its walks in :mod:`anticipate.sim.walk_planning`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from anticipate.cocarrier_params import CoCarrierParams
from anticipate.control.placement import fillable_slots
from anticipate.furniture import TABLE_SIZE
from anticipate.geometry import angle_diff, fold_pi, se2_between, se2_compose, transform_points, wrap_angle
from anticipate.scene import Area, ObjectClass, Slot
from anticipate.sim.walk_planning import plan_walk

__all__ = ["POLICY_RATE", "CoCarrierEvent", "CoCarrier"]

POLICY_RATE = 60.0
"""Ticks per simulated second of the person's policy while no table is in its hands (walking,
waiting, resting: decisions need no physics rate); while it carries (lift, guide, handover,
settle, lower) it ticks every physics step, as its hands are in a force loop with the robot's
compliant arms. The body's own controller (:meth:`SimPerson.update`) runs every step anyway."""

_CARRYING = ("lift", "guide", "handover", "settle", "lower")

STALL_TIME = 2.0
"""A walk that came no 5 cm nearer its end for this long is over (a wall or furniture stopped the
person where it stands), s."""


@dataclass(frozen=True)
class CoCarrierEvent:
    """A decision or transition of the co-carrier, for logs and tests."""

    time: float
    name: str
    detail: dict


class CoCarrier:
    """The co-carrier's policy, ticked by a world step hook.

    Args:
        person: The simulated person to drive (``walk_to``, ``stop``, ``grip``, ``release``,
            ``set_velocity_command``, ``pose``, ``root``, ``arrived``, ``gripping``).
        world: The simulated world (``time``, ``object_pose(id)``, ``object_bodies``,
            ``add_step_hook``).
        params: Parameters (None: the defaults).
        rng: Seeded generator: all the person's choices come from it.
        tables: Ids of the tables it may carry.
        pickup_area: The table pickup area.
        slots: Table slots of the layout (the person's own knowledge of the target layout).
        robot_holding: ``robot_holding(table_id) -> bool``: the robot's grippers hold the table.
        table_length: Length of a table along its x-axis, m.
        table_width: Width, m (the two hands grip its end edge this far apart, less a margin).
        grip_z: Height of the grip points in the table body's frame, m.
        attach: Register :meth:`tick` as a world step hook.
        rate: Ticks per simulated second while not carrying (None: every physics step; see
            :data:`POLICY_RATE`).
    """

    def __init__(self, person: Any, world: Any, params: CoCarrierParams | None,
                 rng: np.random.Generator, *, tables: Sequence[str], pickup_area: Area,
                 slots: Sequence[Slot], robot_holding: Callable[[str], bool],
                 table_length: float = TABLE_SIZE[0], table_width: float = TABLE_SIZE[1], grip_z: float = 0.0,
                 attach: bool = True, rate: float | None = POLICY_RATE) -> None:
        self.person = person
        self.world = world
        self.params = params if params is not None else CoCarrierParams()
        self.rng = rng
        self.tables = list(tables)
        self.pickup_area = pickup_area
        self.slots = [s for s in slots if ObjectClass(s.cls) is ObjectClass.TABLE]
        self.robot_holding = robot_holding
        self.table_length = float(table_length)
        self.table_width = float(table_width)
        self.grip_z = float(grip_z)
        self.events: list[CoCarrierEvent] = []
        self.state = "idle"
        self.table_id: str | None = None
        self._table_yaw: float | None = None
        self.side: int | None = None
        self.slot: Slot | None = None
        self.target: np.ndarray | None = None
        self.carried: list[str] = []
        self._t_state = 0.0
        self._walk_goal: np.ndarray | None = None
        self._first_goal: np.ndarray | None = None
        self._switch_pending = False
        self._switch_dist = 0.0
        self._pause_until = -1.0
        self._near_since: float | None = None
        self._still_since: float | None = None
        self._prev_table_pose: np.ndarray | None = None
        self._let_go_done = False
        self._let_go_requested = False
        self._lifted = 0.0
        self._prev_robot_pose: np.ndarray | None = None
        self._hold_offset: np.ndarray | None = None
        self._rest_in_robot: np.ndarray | None = None
        self._detours: list[np.ndarray] = []
        self._walking_detour = False
        self._best_dist: float | None = None
        self._best_time = 0.0
        self._last_tick_time: float | None = None
        self._walk_progress: tuple[np.ndarray, float, float] | None = None  # (goal, best distance, since)
        self._retreat_over = False
        self.rate = rate
        self._begin_approach()
        if attach:
            world.add_step_hook(self.tick)

    # ---- helpers ------------------------------------------------------------------------
    @property
    def now(self) -> float:
        return float(self.world.time)

    @property
    def mode(self) -> str:
        return self.params.mode

    @property
    def _table(self) -> str:
        """The table it goes for or holds (set from the approach on)."""
        if self.table_id is None:
            raise RuntimeError("the co-carrier has no table")
        return self.table_id

    @property
    def _side(self) -> int:
        """The end of :attr:`_table` it holds (set with the table)."""
        if self.side is None:
            raise RuntimeError("the co-carrier has no end of a table")
        return self.side

    @property
    def _target(self) -> np.ndarray:
        """Its noisy target pose of the table (set when it lifts at the latest)."""
        if self.target is None:
            raise RuntimeError("the co-carrier has no target")
        return self.target

    @property
    def robot_side(self) -> int | None:
        """The end the robot should take (``s`` of Algorithm 2)."""
        return None if self.side is None else -self.side

    def in_pickup_area(self) -> bool:
        """The person's root is inside the pickup area (the touchscreen baseline's trigger)."""
        return bool(self.pickup_area.contains(self._my_xy()))

    def intent(self) -> dict:
        """What the person has in mind now: ``table``, ``side`` (its end), ``robot_side``, ``slot``
        (its intended slot id once chosen), ``target`` (its noisy table target) and ``state``."""
        return {"state": self.state, "table": self.table_id, "side": self.side,
                "robot_side": self.robot_side,
                "slot": None if self.slot is None else self.slot.slot_id,
                "target": None if self.target is None else self.target.tolist()}

    def _log(self, name: str, **detail: Any) -> None:
        self.events.append(CoCarrierEvent(self.now, name, detail))

    def _set_state(self, state: str, **detail: Any) -> None:
        self.state = state
        self._t_state = self.now
        self._log(state, **detail)

    def table_pose(self, table_id: str) -> np.ndarray:
        """Ground-truth pose; for the person's table the yaw is kept continuous (not folded into
        [0, pi)), so its ends (and the person's ``side``) keep their meaning while it turns."""
        pose = np.asarray(self.world.object_pose(table_id), dtype=float).copy()
        if table_id != self.table_id or not np.all(np.isfinite(pose)):
            return pose
        if self._table_yaw is not None:
            alt = wrap_angle(pose[2] + math.pi)
            if abs(angle_diff(alt, self._table_yaw)) < abs(angle_diff(pose[2], self._table_yaw)):
                pose[2] = alt
        self._table_yaw = float(pose[2])
        return pose

    def tables_in_area(self) -> list[str]:
        """Tables (not yet carried) whose centre is in the pickup area, by ground truth."""
        out = []
        for tid in self.tables:
            if tid in self.carried:
                continue
            pose = self.table_pose(tid)
            if np.all(np.isfinite(pose)) and self.pickup_area.contains(pose[:2]):
                out.append(tid)
        return out

    def _my_xy(self) -> np.ndarray:
        return np.asarray(self.person.root(), dtype=float)[:2]

    def _end_point(self, table_pose, side: int, extra: float) -> np.ndarray:
        """Point on the table's long axis ``L/2 + extra`` beyond its centre on the ``side`` end."""
        x, y, th = table_pose
        r = 0.5 * self.table_length + extra
        return np.array([x + side * r * math.cos(th), y + side * r * math.sin(th)])

    @staticmethod
    def _facing_yaw(table_pose, side: int) -> float:
        """Yaw of a person at the ``side`` end looking at the table centre."""
        return wrap_angle(table_pose[2] + (math.pi if side > 0 else 0.0))

    def grip_points(self) -> np.ndarray:
        """The two hand points ``(2, 3)`` on its ``side`` end edge, relative to the table's origin
        in the frame of the table as the person sees it (:meth:`table_pose`, continuous yaw: the
        body's own frame may be turned by pi from it; ``SimPerson.grip(frame_yaw=...)``)."""
        hx = self._side * (0.5 * self.table_length - 0.05)
        hy = 0.5 * self.table_width - 0.15
        return np.array([[hx, hy, self.grip_z], [hx, -hy, self.grip_z]])

    # ---- decisions ----------------------------------------------------------------------
    def _choose_table(self, exclude: str | None = None) -> str | None:
        options = [t for t in self.tables_in_area() if t != exclude]
        if not options:
            return None
        if self.params.table_choice == "random":
            return options[int(self.rng.integers(len(options)))]
        me = self._my_xy()
        d = [float(np.hypot(*(self.table_pose(t)[:2] - me))) for t in options]
        return options[int(np.argmin(d))]

    def _choose_side(self, table_id: str) -> int:
        if self.params.side_choice == "random":
            return 1 if self.rng.random() < 0.5 else -1
        pose = self.table_pose(table_id)
        if self.params.side_choice == "lead" and self.target is not None:
            axis = np.array([math.cos(pose[2]), math.sin(pose[2])])
            return 1 if float((self.target[:2] - pose[:2]) @ axis) >= 0.0 else -1
        me = self._my_xy()
        d_plus = np.hypot(*(self._end_point(pose, 1, 0.0) - me))
        d_minus = np.hypot(*(self._end_point(pose, -1, 0.0) - me))
        return 1 if d_plus <= d_minus else -1

    def free_slots(self) -> list[Slot]:
        """Table slots no other table stands on (within 0.4 m), by ground truth."""
        others = [self.table_pose(t) for t in self.tables if t != self.table_id]
        return [s for s in self.slots
                if all(np.hypot(s.x - o[0], s.y - o[1]) > 0.4 for o in others)]

    def _choose_target(self) -> None:
        free = self.free_slots()
        if not free:
            self.slot, self.target = None, None
            return
        if self.slot is not None and self.target is not None and self.slot in free:
            return  # it keeps the slot it had in mind
        pose = self.table_pose(self._table)
        if self.params.slot_choice == "random":
            slot = free[int(self.rng.integers(len(free)))]
        else:
            if self.params.slot_choice == "fill_order":
                free = fillable_slots(free, self.pickup_area.centre, self.params.approach_half_width)
            slot = free[int(np.argmin([np.hypot(s.x - pose[0], s.y - pose[1]) for s in free]))]
        err = self.rng.normal(0.0, 1.0, 3) * [self.params.sigma_pos, self.params.sigma_pos,
                                              self.params.sigma_yaw]
        self.slot = slot
        self.target = np.array([slot.x + err[0], slot.y + err[1], fold_pi(slot.theta + err[2])])

    def _go_to_end(self) -> None:
        """Walks to its end of the table, around the table (up to two detour points) if it stands at the
        other end."""
        pose = self.table_pose(self._table)
        goal = self._end_point(pose, self._side, self.params.stand_off)
        self._walk_goal = goal
        me = self._my_xy()
        axis = np.array([math.cos(pose[2]), math.sin(pose[2])])
        normal = np.array([-axis[1], axis[0]])
        rel = me - pose[:2]
        along = float(rel @ axis) * self._side
        lateral = float(rel @ normal)
        half_w = 0.5 * self.table_width + 0.6
        self._detours = []
        if along < 0.5 * self.table_length and abs(lateral) < half_w:
            # the straight line would cross the table: pass beside its long side, by the corner
            # of its own end first when it stands at the other end
            side_n = 1.0 if lateral >= 0.0 else -1.0
            beside = pose[:2] + side_n * half_w * normal
            reach = (0.5 * self.table_length + 0.3) * axis
            if along < -0.5 * self.table_length:
                self._detours.append(beside - self._side * reach)
            self._detours.append(beside + self._side * reach)
        # each leg round the other furniture (people here do not push it out of their way)
        legs, here = [], me
        for point in [*self._detours, goal]:
            legs += plan_walk(here, point, self._footprints(exclude=self.table_id))
            here = point
        self._detours = legs[:-1]
        self._walking_detour = bool(self._detours)
        if self._detours:
            self.person.walk_to(self._detours.pop(0), self.params.walk_speed)
        else:
            self.person.walk_to(goal, self.params.walk_speed, self._facing_yaw(pose, self._side))

    def _footprints(self, exclude: str | None = None) -> list[np.ndarray]:
        """Ground-truth footprints ``[x, y, theta, length, width]`` of the furniture but
        ``exclude`` (the person is the world: it sees where everything stands)."""
        specs = getattr(self.world, "object_specs", {}) or {}
        out = []
        for oid in getattr(self.world, "object_bodies", {}):
            if oid == exclude:
                continue
            pose = np.asarray(self.world.object_pose(oid), dtype=float)
            if not np.all(np.isfinite(pose)):
                continue
            spec = specs.get(oid)
            size = getattr(spec, "size", None)
            length, width = ((float(size[0]), float(size[1])) if size is not None
                             else (self.table_length, self.table_width))
            out.append(np.array([pose[0], pose[1], pose[2], length, width]))
        return out

    def _begin_approach(self) -> None:
        self.table_id = self._choose_table()
        self._table_yaw = None
        self.slot, self.target = None, None
        if self.table_id is None:
            self.side = None
            self._set_state("idle", reason="no table in the pickup area")
            return
        if self.params.side_choice == "lead":
            self._choose_target()
        self.side = self._choose_side(self.table_id)
        self._switch_pending = bool(self.rng.random() < self.params.p_switch)
        self._switch_dist = float(self.rng.uniform(self.params.switch_min_dist,
                                                   self.params.switch_max_dist))
        self._set_state("approach", table=self.table_id, side=self.side,
                        will_switch=self._switch_pending)
        self._go_to_end()
        first_goal = self._walk_goal
        assert first_goal is not None  # set by _go_to_end
        self._first_goal = first_goal.copy()

    def _maybe_switch(self) -> None:
        if not self._switch_pending:
            return
        if float(np.hypot(*(self._first_goal - self._my_xy()))) > self._switch_dist:
            return
        self._switch_pending = False
        other = None
        if self.rng.random() < self.params.p_switch_table:
            other = self._choose_table(exclude=self.table_id)
        if other is not None:
            self.table_id = other
            self._table_yaw = None
            self.side = self._choose_side(other)
            self._log("switch_table", table=other, side=self.side)
        else:
            self.side = -self._side
            self._log("switch_side", table=self.table_id, side=self.side)
        self._go_to_end()

    def let_go(self) -> None:
        """Fault injection: the person lets go at its next tick while carrying (as ``let_go_at``),
        or when it next carries."""
        self._let_go_requested = True

    # ---- the tick -----------------------------------------------------------------------
    def tick(self, dt: float) -> None:
        """Advances the policy by one world step of ``dt`` seconds.

        Idempotent per world step: a second call at the same world time (the hook registered
        twice) does nothing, so the person's clocks and random draws do not run double. While
        not carrying it acts at :attr:`rate` only (other calls return at once), and then with
        ``dt`` the time since it last acted.
        """
        now = self.now
        last = self._last_tick_time
        if last is not None and now == last:
            return
        carrying = self.state in _CARRYING
        if (not carrying and last is not None and self.rate
                and now - last < 1.0 / self.rate - 1e-9):
            return
        if last is not None and not carrying:
            dt = now - last
        self._last_tick_time = now
        let_go_at = self.params.let_go_at
        due = self._let_go_requested or (let_go_at is not None and now >= let_go_at)
        if carrying and due and not self._let_go_done:
            self._let_go_done = True
            self.person.release()
            self._hold_offset = None
            pose = self.table_pose(self._table)
            away = self._end_point(pose, self._side, self.params.stand_off
                                   + self.params.retreat_distance + 0.5)
            self.person.walk_to(away, self.params.walk_speed)  # lets go and walks off
            self._set_state("let_go", table=self.table_id)
            return
        handler = getattr(self, f"_tick_{self.state}", None)
        if handler is not None:
            handler(dt)

    def _tick_idle(self, dt: float) -> None:
        if self.params.repeat and self.now - self._t_state >= self.params.rest_time:
            if self.tables_in_area():
                self._begin_approach()
            else:
                self._t_state = self.now

    def _tick_approach(self, dt: float) -> None:
        if self.table_id not in self.tables_in_area():
            self._begin_approach()  # someone else took it: choose again
            return
        self._maybe_switch()
        pose = self.table_pose(self._table)
        goal = self._end_point(pose, self._side, self.params.stand_off)
        if np.hypot(*(goal - self._walk_goal)) > 0.1:
            self._go_to_end()
        if self._walking_detour and self.person.arrived:
            if self._detours:
                self.person.walk_to(self._detours.pop(0), self.params.walk_speed)
            else:
                self._walking_detour = False
                self.person.walk_to(goal, self.params.walk_speed, self._facing_yaw(pose, self._side))
            return
        if self.person.arrived:
            self.person.stop()
            self.person.turn_to(self._facing_yaw(pose, self._side))
            self._set_state("wait", table=self.table_id, side=self.side)

    def _tick_wait(self, dt: float) -> None:
        if self.table_id not in self.tables_in_area():
            self._begin_approach()
            return
        if not self.robot_holding(self._table):
            self._t_state = self.now
            self._grasp_rest = None
            return
        if getattr(self, "_grasp_rest", None) is None:
            # The table relative to the robot the moment the robot's hands close: the rest of its
            # compliant hands (the robot may already move during the reaction time).
            getter = getattr(self.world, "robot_pose", None)
            rpose = getter() if callable(getter) else None
            self._grasp_rest = None if rpose is None else se2_between(
                np.asarray(rpose, float), self.table_pose(self._table))
        if self.now - self._t_state >= self.params.reaction_time:
            body = self.world.object_bodies[self.table_id]
            # The points are in the person's frame of the table: given in the body's frame they
            # gripped the robot's end whenever the folded yaw put that frame at pi from the body's.
            self.person.grip(body, self.grip_points(), self.params.grip_force,
                             frame_yaw=float(self.table_pose(self._table)[2]))
            # Where the body stands relative to the table when the hands close: kept while carrying.
            tpose = self.table_pose(self._table)
            me = np.asarray(self.person.pose(), dtype=float)
            c, sn = math.cos(tpose[2]), math.sin(tpose[2])
            d = me[:2] - tpose[:2]
            self._hold_offset = np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1],
                                          float(angle_diff(me[2], tpose[2]))])
            # Where the table sits relative to the robot at rest (hands where they grasped).
            getter = getattr(self.world, "robot_pose", None)
            rpose = getter() if callable(getter) else None
            self._rest_in_robot = getattr(self, "_grasp_rest", None)
            if self._rest_in_robot is None and rpose is not None:
                self._rest_in_robot = se2_between(np.asarray(rpose, float), tpose)
            self._prev_table_pose = self.table_pose(self._table)
            self._lifted = 0.0
            self._set_state("lift", table=self.table_id)

    def _raise_hands(self, dt: float, up: bool) -> None:
        """Moves the hands toward ``lift_height`` (up) or back to the grip height (down)."""
        p = self.params
        rate = p.lift_height / p.lift_time if p.lift_time > 0 else float("inf")
        goal = p.lift_height if up else 0.0
        dz = float(np.clip(goal - self._lifted, -rate * dt, rate * dt))
        if dz != 0.0:
            self.person.lift(dz)
            self._lifted += dz

    def _tick_lift(self, dt: float) -> None:
        self._follow(dt)  # the robot lifts at the same time: hold the table where it is
        self._raise_hands(dt, up=True)
        if self.now - self._t_state >= self.params.lift_time:
            self._choose_target()
            if self.target is None or self.slot is None:  # set together
                self._set_state("handover", reason="no free slot")
            else:
                self._best_dist, self._best_time = None, self.now
                self._set_state("guide", slot=self.slot.slot_id, target=self.target.tolist())

    def _target_errors(self, pose: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Position error, its norm and the symmetric yaw error of the table to the target."""
        target = self._target
        err = target[:2] - pose[:2]
        yaw_a = angle_diff(target[2], pose[2])
        yaw_b = angle_diff(target[2] + math.pi, pose[2])
        dyaw = yaw_a if abs(yaw_a) <= abs(yaw_b) else yaw_b
        return err, float(np.hypot(*err)), float(dyaw)

    def _command_table_motion(self, pose: np.ndarray, v_table: np.ndarray, w_table: float) -> None:
        """Moves the person's body so its end of the table moves at ``(v_table, w_table)``."""
        end = self._end_point(pose, self._side, 0.0)
        r = end - pose[:2]
        v_end = v_table + w_table * np.array([-r[1], r[0]])
        if self._hold_offset is not None:
            body_goal = transform_points(pose, self._hold_offset[:2])
            face = wrap_angle(pose[2] + self._hold_offset[2])
        else:
            body_goal = self._end_point(pose, self._side, self.params.stand_off)
            face = self._facing_yaw(pose, self._side)
        me = self._my_xy()
        v_cmd = v_end + self.params.k_body * (body_goal - me)
        yaw_err = angle_diff(face, float(self.person.pose()[2]))
        omega = w_table + self.params.k_body * yaw_err
        self.person.set_velocity_command(float(v_cmd[0]), float(v_cmd[1]), float(omega))

    def _robot_motion(self, dt: float) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The robot's ground-truth position and map velocity ``(xy, v, w)``; None without a robot."""
        getter = getattr(self.world, "robot_pose", None)
        pose = getter() if callable(getter) else None
        if pose is None:
            self._prev_robot_pose = None
            return None
        pose = np.asarray(pose, dtype=float)
        prev = self._prev_robot_pose if self._prev_robot_pose is not None else pose
        self._prev_robot_pose = pose
        h = max(dt, 1e-6)
        return pose[:2], (pose[:2] - prev[:2]) / h, float(angle_diff(pose[2], prev[2])) / h

    def _follow(self, dt: float, relax: bool = False) -> np.ndarray:
        """Passive, compliant hands: walk along with the table as the robot moves it.

        The person moves its end as the robot's base motion carries the (rigidly held) table, and
        keeps its body at its end. Its own motion is not fed back (the table's measured velocity
        would include the person's own push and run away); without a robot it stands. With
        ``relax`` it also moves its end so the table returns to where the robot held it at rest
        (the robot's compliant hands back at their initial position, Algorithm 3 line 20).

        Returns:
            The table motion ``(vx, vy, w)`` it follows (map frame).
        """
        pose = self.table_pose(self._table)
        self._prev_table_pose = pose
        motion = self._robot_motion(dt)
        if motion is None:
            v_table, w_table = np.zeros(2), 0.0
        else:
            robot_xy, v_robot, w_table = motion
            r = pose[:2] - robot_xy
            v_table = v_robot + w_table * np.array([-r[1], r[0]])
        v_cmd, w_cmd = v_table.copy(), w_table
        if relax and self._rest_in_robot is not None and self._prev_robot_pose is not None:
            rest = se2_compose(self._prev_robot_pose, self._rest_in_robot)
            err = self._end_point(rest, self._side, 0.0) - self._end_point(pose, self._side, 0.0)
            v_cmd = v_cmd + self.params.k_rest * err
        self._command_table_motion(pose, v_cmd, w_cmd)
        return np.array([v_table[0], v_table[1], w_table])

    def _paused(self, dt: float) -> bool:
        now = self.now
        if now < self._pause_until:
            return True
        if self.rng.random() < self.params.hesitation_rate * dt:
            length = self.params.hesitation_duration * float(self.rng.uniform(0.5, 1.5))
            self._pause_until = now + length
            self._log("hesitate", duration=length)
            return True
        return False

    def _tick_guide(self, dt: float) -> None:
        pose = self.table_pose(self._table)
        self._prev_table_pose = pose
        err, dist, dyaw = self._target_errors(pose)
        p = self.params
        if self.mode == "anticipation" and dist < p.handover_distance:
            self._still_since = None
            self._set_state("handover", dist=dist)
            return
        if self._best_dist is None or dist < self._best_dist - 0.05:
            self._best_dist, self._best_time = dist, self.now
        elif self.now - self._best_time >= p.stall_time:
            self._command_table_motion(pose, np.zeros(2), 0.0)
            self._set_state("settle", dist=dist, yaw_err=dyaw, reason="no progress: gave up")
            return
        if self.mode == "baseline":
            near = dist < p.arrive_tol
            if not near:
                self._near_since = None
            elif self._near_since is None:
                self._near_since = self.now
            patient = (near and self._near_since is not None
                       and self.now - self._near_since >= p.arrive_patience)
            if near and (abs(dyaw) < p.arrive_yaw_tol or patient):
                self._command_table_motion(pose, np.zeros(2), 0.0)
                self._set_state("settle", dist=dist, yaw_err=dyaw)
                return
        if self._paused(dt):
            self._command_table_motion(pose, np.zeros(2), 0.0)
            return
        frac = float(np.clip(dist / p.slow_distance, p.min_speed_fraction, 1.0))
        speed = min(p.carry_speed * frac, dist / max(dt, 1e-3))
        v_table = err / dist * speed if dist > 1e-9 else np.zeros(2)
        w_table = float(np.clip(p.k_yaw * dyaw, -p.max_yaw_rate, p.max_yaw_rate))
        self._command_table_motion(pose, v_table, w_table)

    def _tick_settle(self, dt: float) -> None:
        pose = self.table_pose(self._table)
        self._command_table_motion(pose, np.zeros(2), 0.0)
        if self.now - self._t_state >= self.params.settle_time:
            settled = [e for e in self.events if e.name == "settle"]
            reason = settled[-1].detail.get("reason") if settled else None
            self._set_state("lower", reason=reason or "set down at its own target")

    def _tick_handover(self, dt: float) -> None:
        vel = self._follow(dt, relax=True)
        if not self.robot_holding(self._table):
            self._set_state("lower", reason="the robot let go")
            return
        still = float(np.hypot(vel[0], vel[1])) < 0.01 and abs(vel[2]) < 0.01
        if not still:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = self.now
        if self.now - self._still_since >= self.params.handover_patience:
            self._set_state("lower", reason="the robot stopped")

    def _tick_lower(self, dt: float) -> None:
        self._follow(dt)
        self._raise_hands(dt, up=False)
        if self._lifted <= 1e-9 or self.now - self._t_state >= self.params.lift_time + 0.5:
            reason = self.events[-1].detail.get("reason", "") if self.events else ""
            self._set_down(reason)

    def _set_down(self, reason: str) -> None:
        self.person.release()
        self._hold_offset = None
        pose = self.table_pose(self._table)
        self.carried.append(self._table)
        self._log("release", table=self.table_id, reason=reason, table_pose=pose.tolist())
        retreat = self._end_point(pose, self._side,
                                  self.params.stand_off + self.params.retreat_distance)
        path = plan_walk(self._my_xy(), retreat, self._footprints())
        self._detours = path[:-1]
        self._walking_detour = False
        self._retreat_leg(path[0])
        self._retreat_over = False
        self._set_state("done", table=self.table_id)

    def _retreat_leg(self, xy: np.ndarray) -> None:
        """Walks one leg of the retreat; its progress is measured toward the leg's end."""
        self.person.walk_to(xy, self.params.walk_speed)
        self._walk_progress = (np.asarray(xy, dtype=float), math.inf, self.now)

    def _tick_done(self, dt: float) -> None:
        if not self.person.arrived and not self._retreat_over:
            # Stepping back: a wall behind it (a slot by the wall) stops it where it stands, also
            # when its walk slides along the wall (no 5 cm nearer to where it steps back to).
            me = self._my_xy()
            goal, best, since = self._walk_progress or (me, math.inf, self.now)
            dist = float(np.hypot(*(me - goal)))
            if dist < best - 0.05:
                self._walk_progress = (goal, dist, self.now)
                return
            if self.now - since < STALL_TIME:
                return
            self._detours = []
            self.person.stop()
            self._retreat_over = True
            self._log("retreat_blocked", at=me.tolist())
            self._t_state = self.now
            return
        if self._detours:
            self._retreat_leg(self._detours.pop(0))
            return
        if self.params.repeat and self.now - self._t_state >= self.params.rest_time:
            if self.tables_in_area():
                self._begin_approach()
