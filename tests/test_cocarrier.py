"""The co-carrier's policy: parameters, decisions (seeded), and a kinematic carry with fakes."""

import math

import numpy as np
import pytest

from anticipate.cocarrier_params import SUBJECTS, CoCarrierParams, cocarrier_params
from anticipate.errors import UserError
from anticipate.furniture import FURNITURE_MASS
from anticipate.scene import Area, ObjectClass, Slot
from anticipate.sim.cocarrier import POLICY_RATE, CoCarrier
from anticipate.sim.walk_planning import plan_walk, segment_hits_polygon

AREA = Area("table_pickup", ((1.0, 2.0), (4.0, 2.0), (4.0, 5.0), (1.0, 5.0)))
SLOTS = [Slot("slot_t1", ObjectClass.TABLE, 7.8, 3.5, 0.0),
         Slot("slot_t2", ObjectClass.TABLE, 7.8, 1.5, math.pi / 2)]


class FakePerson:
    """A kinematic person with the SimPerson API; gripping drags the table rigidly (translation)."""

    def __init__(self, world, xy, yaw=0.0):
        self.world = world
        self.xy = np.array(xy, float)
        self.yaw = yaw
        self.goal = None
        self.speed = 0.0
        self.face = None
        self.cmd = np.zeros(3)
        self.arrived = False
        self.gripping = None
        self.v = np.zeros(2)

    def walk_to(self, xy, speed, face_yaw=None):
        self.goal, self.speed, self.face, self.arrived = np.array(xy, float), speed, face_yaw, False
        self.cmd = np.zeros(3)

    def stop(self):
        self.goal = None
        self.cmd = np.zeros(3)

    def turn_to(self, yaw):
        self.yaw = yaw

    def grip(self, body_id, local_points, max_force, frame_yaw=None):
        self.gripping = body_id
        self.goal = None

    def lift(self, dz):
        self.lifted = getattr(self, "lifted", 0.0) + dz

    def release(self):
        self.gripping = None
        self.cmd = np.zeros(3)

    def set_velocity_command(self, vx, vy, omega):
        self.goal = None
        self.cmd = np.array([vx, vy, omega])

    def pose(self):
        return np.array([self.xy[0], self.xy[1], self.yaw])

    def root(self):
        return np.array([self.xy[0], self.xy[1], 0.9])

    def velocity(self):
        return np.array([self.v[0], self.v[1], 0.0])

    def update(self, dt):
        old = self.xy.copy()
        if self.goal is not None:
            d = self.goal - self.xy
            n = np.hypot(*d)
            if n <= self.speed * dt + 1e-9:
                self.xy = self.goal.copy()
                self.arrived = True
                if self.face is not None:
                    self.yaw = self.face
            else:
                self.xy = self.xy + d / n * self.speed * dt
        else:
            v = self.cmd[:2]
            sp = np.hypot(*v)
            if sp > 1.0:  # force-limited: it cannot drag the table faster
                v = v / sp
            self.xy = self.xy + v * dt
            self.yaw += self.cmd[2] * dt
        self.v = (self.xy - old) / dt
        if self.gripping is not None and not self.world.robot_drives:
            tid = {b: k for k, b in self.world.object_bodies.items()}[self.gripping]
            self.world.poses[tid][:2] += self.xy - old


class FakeWorld:
    def __init__(self, tables):
        self.time = 0.0
        self.poses = {k: np.array(v, float) for k, v in tables.items()}
        self.object_bodies = {k: i for i, k in enumerate(tables)}
        self.hooks = []
        self.person = None
        self.robot_drives = False  # True: the robot moves the table, the person's hands follow
        self.robot = None

    def robot_pose(self):
        return None if self.robot is None else self.robot.copy()

    def object_pose(self, oid):
        return self.poses[oid].copy()

    def add_step_hook(self, fn):
        self.hooks.append(fn)

    def step(self, dt=0.02):
        self.time += dt
        for h in self.hooks:
            h(dt)
        self.person.update(dt)


def make(params, seed=0, tables=None, start=(1.0, 3.5), holding=lambda tid: True):
    world = FakeWorld(tables or {"table_1": [2.5, 3.5, 0.0], "table_2": [2.5, 2.6, 0.0]})
    person = FakePerson(world, start)
    world.person = person
    cc = CoCarrier(person, world, cocarrier_params(params), np.random.default_rng(seed),
                   tables=list(world.poses), pickup_area=AREA, slots=SLOTS, robot_holding=holding)
    return world, person, cc


def run(world, cc, until, t_max=120.0):
    while world.time < t_max and not until(cc):
        world.step()


def test_presets_validate_and_differ():
    s1, s2 = cocarrier_params("subject_1"), cocarrier_params("subject_2")
    assert s1 == SUBJECTS["subject_1"] and s1.subject == "subject_1"
    assert s1.walk_speed > s2.walk_speed and s1.sigma_pos < s2.sigma_pos
    for name in SUBJECTS:
        params = cocarrier_params({"subject": name, "mode": "baseline"})
        assert params.mode == "baseline" and params.walk_speed == SUBJECTS[name].walk_speed
    # keyword overrides apply on top of a preset, of a mapping and of validated parameters
    assert cocarrier_params("subject_2", mode="baseline").carry_speed == SUBJECTS["subject_2"].carry_speed
    assert cocarrier_params({"walk_speed": 1.0}, walk_speed=1.5).walk_speed == 1.5
    assert cocarrier_params(s1, mode="baseline") == CoCarrierParams(**{**vars(s1), "mode": "baseline"})
    assert cocarrier_params(None) == CoCarrierParams()


@pytest.mark.parametrize("bad, msg", [
    ({"walk_speed": 3.0}, "walk_speed: must be between 0.8 and 1.6 m/s, got 3"),
    ({"walk_speed": "fast"}, "walk_speed: expected a number, got the string 'fast'"),
    ({"sigma_pos": float("nan")}, "sigma_pos: must be a finite number, got nan"),
    ({"mode": "magic"}, "mode: expected one of anticipation, baseline, got 'magic'"),
    ({"subject": "subject_9"}, "subject: expected one of subject_1, subject_2, got 'subject_9'"),
    ({"repeat": 1}, "repeat: expected true or false, got 1 (int)"),
    ({"let_go_at": -1.0}, "let_go_at: must be between 0 and 86400 s, got -1"),
    ({"switch_min_dist": 4.0, "switch_max_dist": 2.0}, "switch_min_dist: must be <= switch_max_dist (4 > 2)"),
])
def test_bad_params_give_one_line_user_error(bad, msg):
    with pytest.raises(UserError) as exc:
        cocarrier_params(bad, "carry.yaml: people[0].params")
    assert str(exc.value) == f"carry.yaml: people[0].params: {msg}"


def test_unknown_param_lists_the_known_keys():
    with pytest.raises(UserError) as exc:
        cocarrier_params({"colour": 1}, "bench carry")
    msg = str(exc.value)
    assert msg.startswith("bench carry: colour: unknown key (known: ") and "walk_speed" in msg
    assert "\n" not in msg


def test_approach_nearest_table_near_side_and_wait_for_robot():
    holding = {"v": False}
    world, person, cc = make({"p_switch": 0.0, "side_choice": "near"},
                             holding=lambda tid: holding["v"])
    assert cc.state == "approach" and cc.table_id == "table_1" and cc.side == -1
    assert cc.robot_side == 1
    run(world, cc, lambda c: c.state == "wait")
    np.testing.assert_allclose(person.xy, [2.5 - 0.8 - cc.params.stand_off, 3.5])
    for _ in range(200):
        world.step()
    assert cc.state == "wait" and person.gripping is None  # never lifts before the robot holds
    holding["v"] = True
    t0 = world.time
    run(world, cc, lambda c: c.state == "lift")
    assert world.time - t0 == pytest.approx(cc.params.reaction_time, abs=0.05)
    assert person.gripping == world.object_bodies["table_1"]


def test_decisions_deterministic_for_a_seed_and_switches_happen():
    def trace(seed):
        world, _, cc = make({"subject": "subject_2", "p_switch": 1.0, "mode": "baseline"}, seed=seed)
        run(world, cc, lambda c: c.state in ("done", "let_go"), t_max=90)
        return [(round(e.time, 3), e.name) for e in cc.events], cc
    a, cc_a = trace(3)
    b, _ = trace(3)
    assert a == b
    assert any(name in ("switch_side", "switch_table") for _, name in a)
    traces = {tuple(trace(s)[0]) for s in range(4)}
    assert len(traces) > 1  # the seed matters


def test_switch_to_other_side_moves_the_walk_goal():
    world, person, cc = make({"p_switch": 1.0, "p_switch_table": 0.0, "switch_min_dist": 5.0,
                              "switch_max_dist": 5.0, "side_choice": "near"})
    first_side = cc.side
    world.step()
    assert cc.side == -first_side
    assert any(e.name == "switch_side" for e in cc.events)
    run(world, cc, lambda c: c.state == "wait")
    assert person.xy[0] > 2.5  # the +x end now


def test_lead_side_walks_around_the_table_to_the_end_toward_its_slot():
    world, person, cc = make({"p_switch": 0.0, "side_choice": "lead"})
    assert cc.side == 1 and cc.slot.slot_id == "slot_t1"  # the slot lies at +x of table_1
    path = []
    while world.time < 20 and cc.state != "wait":
        world.step()
        path.append(person.xy.copy())
    assert cc.state == "wait" and person.xy[0] > 2.5 + 0.8
    path = np.array(path)
    # it never walks through the table (0.8 x 1.6 m centred at (2.5, 3.5)), even with its radius
    inside = (np.abs(path[:, 0] - 2.5) < 0.8 + 0.2) & (np.abs(path[:, 1] - 3.5) < 0.4 + 0.2)
    assert not inside.any()


def test_baseline_carry_sets_down_at_its_noisy_target():
    world, person, cc = make({"subject": "subject_1", "mode": "baseline", "hesitation_rate": 0.0,
                              "p_switch": 0.0, "repeat": False})
    run(world, cc, lambda c: c.state == "done")
    assert cc.state == "done" and person.gripping is None
    pose = world.poses["table_1"]
    assert np.hypot(*(pose[:2] - cc.target[:2])) < cc.params.arrive_tol + 0.01
    assert cc.slot.slot_id == "slot_t1"
    # its target is not the slot: human imprecision
    assert np.hypot(*(cc.target[:2] - [7.8, 3.5])) > 1e-3


def test_anticipation_hands_over_within_distance_and_follows_passively():
    world, person, cc = make({"mode": "anticipation", "hesitation_rate": 0.0, "repeat": False})
    run(world, cc, lambda c: c.state == "handover")
    assert cc.state == "handover"
    err = np.hypot(*(world.poses["table_1"][:2] - cc.target[:2]))
    assert err == pytest.approx(cc.params.handover_distance, abs=0.05)
    # the robot now drives the table: the person's hands follow without pulling
    world.robot_drives = True
    world.robot = cc._end_point(world.poses["table_1"], -cc.side, 0.45).tolist() + [0.0]
    world.robot = np.array(world.robot)
    for _ in range(100):
        world.poses["table_1"][:2] += [0.005, 0.0]
        world.robot[:2] += [0.005, 0.0]
        world.step()
    assert cc.state == "handover"
    end = cc._end_point(world.poses["table_1"], cc.side, cc.params.stand_off)
    assert np.hypot(*(person.xy - end)) < 0.05
    run(world, cc, lambda c: c.state == "done", t_max=world.time + 10)
    assert cc.state == "done" and any(e.detail.get("reason") == "the robot stopped" for e in cc.events)


def test_let_go_mid_carry():
    world, person, cc = make({"let_go_at": 12.0, "hesitation_rate": 0.0})
    run(world, cc, lambda c: c.state == "let_go", t_max=30)
    assert cc.state == "let_go" and person.gripping is None
    assert world.time == pytest.approx(12.0, abs=0.03)


def test_no_table_in_area_stays_idle_without_crash():
    world, person, cc = make({}, tables={"table_1": [9.0, 3.5, 0.0]})
    assert cc.state == "idle" and cc.table_id is None
    for _ in range(50):
        world.step()
    assert cc.state == "idle"


# ---- in the PyBullet world ------------------------------------------------------------------

def _sim_world(seed=0):
    from anticipate.scenario import load_scenario
    from anticipate.sim.world import SimWorld

    scenario = load_scenario("carry")
    return scenario, SimWorld(scenario, seed=seed)


def _sim_cocarrier(scenario, world, params, holding, seed=0):
    return CoCarrier(world.people["operator"], world, cocarrier_params(params), np.random.default_rng(seed),
                     tables=["table_1"], pickup_area=scenario.areas()["table_pickup"],
                     slots=[s.to_slot() for s in scenario.slots], robot_holding=holding)


def test_sim_waits_for_the_robot_then_lifts_its_end_and_lets_go():
    scenario, world = _sim_world()
    try:
        holding = {"v": False}
        cc = _sim_cocarrier(scenario, world, {"let_go_at": 12.0, "hesitation_rate": 0.0},
                            lambda tid: holding["v"])
        while world.time < 15.0 and cc.state != "wait":
            world.run(0.1)
        assert cc.state == "wait"
        assert not world.people["operator"].gripping
        assert abs(world.object_height("table_1")) < 0.005
        holding["v"] = True
        world.run(3.0)
        assert world.people["operator"].gripping
        assert world.object_height("table_1") > 0.01  # its end is up (the centre by about half)
        assert world.time < 12.0
        from anticipate.control.carried_object import partner_holds_table
        robot_xy = cc._end_point(cc.table_pose("table_1"), -cc.side, 2.0)
        assert partner_holds_table(world.ground_truth().persons, world.object_pose("table_1"), 1.6,
                                   robot_xy)
        world.run(12.5 - world.time)
        assert cc.state == "let_go" and not world.people["operator"].gripping
        world.run(2.0)
        assert abs(world.object_height("table_1")) < 0.005  # dropped back on its legs
        # it walked off: the robot's scene model no longer shows a person holding the far end
        persons = world.ground_truth().persons
        far_from_robot = cc._end_point(cc.table_pose("table_1"), -cc.side, 2.0)
        assert not partner_holds_table(persons, world.object_pose("table_1"), 1.6, far_from_robot)
    finally:
        world.close()


def test_sim_baseline_pushes_the_table_to_its_own_target_deterministically():
    def run_once():
        scenario, world = _sim_world()
        try:
            cc = _sim_cocarrier(scenario, world, {"subject": "subject_1", "mode": "baseline",
                                                  "hesitation_rate": 0.0, "repeat": False},
                                lambda tid: True)
            while world.time < 40.0 and cc.state != "done":
                world.run(0.1)
            return cc, world.object_pose("table_1")
        finally:
            world.close()

    cc, pose = run_once()
    assert cc.state == "done"
    assert np.hypot(*(pose[:2] - cc.target[:2])) < cc.params.arrive_tol + 0.03
    cc2, pose2 = run_once()
    np.testing.assert_allclose(pose, pose2, atol=1e-9)
    assert [e.name for e in cc.events] == [e.name for e in cc2.events]


def _robot_carry(mode: str, seed: int = 0):
    """Robot in the loop: the co-carrier of ``mode`` and Alg. 3 (``use_goal`` for anticipation).

    The grasp behaviour is stood in for by joining the grippers to the table where they are.
    Returns ``(last CarryStep, branches seen, table pose, slot pose, co-carrier)``.
    """
    from anticipate.control.carry import CarryController
    from anticipate.control.pickup import pickup_goal_pose
    from anticipate.control.placement import object_in_base, update_goal
    from anticipate.sim.robot import SimRobot

    scenario, world = _sim_world(seed)
    try:
        cfg = world.config
        robot_ref = {}
        cc = _sim_cocarrier(scenario, world, {"subject": "subject_1", "mode": mode,
                                              "repeat": False},
                            lambda tid: "r" in robot_ref and all(
                                robot_ref["r"].grasp_detected(a) for a in robot_ref["r"].arms),
                            seed=seed)
        while world.time < 20.0 and cc.state != "wait":  # it may change its mind on the way
            world.run(0.1)
        assert cc.state == "wait"
        # The robot arrives at the Alg. 2 goal for the end the person left it.
        # cc.robot_side is in the person's frame of the table (its continuous yaw), not in the
        # folded yaw of object_pose (which flips by pi when the table settles at a yaw of -1e-7)
        start = pickup_goal_pose(cc.table_pose("table_1"), cc.robot_side, cfg.pickup.delta_grasp)
        robot = robot_ref["r"] = SimRobot(world.client, "tiago", start_pose=start, config=cfg,
                                          dt=world.dt)
        world.attach_robot(robot.body, pose_fn=robot.ground_truth_pose)
        world.add_step_hook(robot.step)
        world.run(0.5)
        for arm in robot.arms:
            robot.attach_grasp(arm, world.object_bodies["table_1"])
        robot.set_compliance(True, FURNITURE_MASS["table"] / 2)
        offset = object_in_base(robot.ground_truth_pose(), world.object_pose("table_1"))
        ctl = CarryController(cfg.carry, use_goal=(mode == "anticipation"))
        layout = scenario.layout()

        def ee():
            return {a: robot.ee_pose(a)[:3, 3] for a in robot.arms}

        branches, step = set(), None
        while world.time < 90.0:
            world.run(0.05)  # 20 Hz
            if ctl.ee_init is None:
                if cc.state == "guide":
                    ctl.start(ee(), world.time)
                continue
            pose = robot.ground_truth_pose()
            slot, goal = update_goal(layout, pose, offset, "table")
            step = ctl.step(world.time, ee(), pose, goal if mode == "anticipation" else None,
                            partner_done=(cc.state == "done"))
            branches.add(step.command.branch if step.command else step.state)
            robot.set_base_velocity(*step.velocity)
            if step.state not in ("carrying", "waiting"):
                break
        return step, branches, world.object_pose("table_1"), scenario.slots[0].pose, cc
    finally:
        world.close()


def test_sim_with_robot_alg3_anticipation_places_table_near_slot():
    """Alg. 3 with goal anticipation: the co-carrier hands over at 1 m, the robot finishes."""
    import math

    from anticipate.geometry import yaw_error_symmetric

    step, branches, table, slot_pose, cc = _robot_carry("anticipation")
    assert step is not None and step.state == "reached"
    assert {"guided", "direct"} <= branches
    assert np.hypot(table[0] - slot_pose[0], table[1] - slot_pose[1]) < 0.06
    assert math.degrees(yaw_error_symmetric(table[2], slot_pose[2], 2)) < 3.0


def test_sim_with_robot_alg3_baseline_follows_the_person_until_it_sets_down():
    """Alg. 3 without the goal term: the robot only follows; the person decides where."""
    step, branches, table, slot_pose, cc = _robot_carry("baseline")
    assert step is not None and step.state == "set_down"
    assert "direct" not in branches and "guided" in branches
    # the table ended where the person judged its target to be, not by the robot's precision
    assert np.hypot(*(table[:2] - cc.target[:2])) < 0.15
    assert np.hypot(table[0] - 2.5, table[1] - 3.5) > 4.0  # carried most of the 5.3 m


def test_hook_registered_twice_ticks_once_per_step():
    def trace(double):
        world, _, cc = make({"subject": "subject_2", "mode": "baseline", "p_switch": 1.0}, seed=5)
        if double:
            world.add_step_hook(cc.tick)
        run(world, cc, lambda c: c.state == "done", t_max=90)
        return [(round(e.time, 3), e.name) for e in cc.events]

    assert trace(False) == trace(True)


def _inside_rect(xy, pose, length, width, margin):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(xy, float)[:2] - np.asarray(pose, float)[:2]
    return abs(c * d[0] + s * d[1]) < 0.5 * length + margin and abs(-s * d[0] + c * d[1]) < 0.5 * width + margin


def test_plan_walk_goes_round_furniture_and_straight_when_clear():
    table = np.array([5.0, 0.0, math.pi / 2, 1.6, 0.8])
    assert len(plan_walk([0.0, 3.0], [10.0, 3.0], [table])) == 1  # clear line: straight
    path = plan_walk([0.0, 0.0], [10.0, 0.0], [table])
    assert len(path) >= 2
    np.testing.assert_allclose(path[-1], [10.0, 0.0])
    pts = np.vstack([[0.0, 0.0], *path])
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        for t in np.linspace(0.0, 1.0, 200):
            assert not _inside_rect(a + t * (b - a), table[:3], 1.6, 0.8, 0.3)
    # standing right at a table (it just set it down) it still walks away
    assert len(plan_walk([5.0, -1.1], [5.0, -3.0], [table])) >= 1


def test_segment_hits_polygon_crossing_inside_and_clear():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert segment_hits_polygon(np.array([-1.0, 0.5]), np.array([2.0, 0.5]), square)   # crosses it
    assert segment_hits_polygon(np.array([0.5, 0.5]), np.array([3.0, 3.0]), square)    # starts inside
    assert not segment_hits_polygon(np.array([-1.0, 2.0]), np.array([2.0, 2.0]), square)
    assert not segment_hits_polygon(np.array([2.0, -1.0]), np.array([2.0, 2.0]), square)


def test_fill_order_takes_the_nearest_slot_that_blocks_no_other():
    """Two slots one behind the other as seen from the pickup area: the far one first."""
    world = FakeWorld({"table_1": [2.5, 3.5, 0.0]})
    person = FakePerson(world, (1.0, 3.5))
    world.person = person
    near = Slot("near", ObjectClass.TABLE, 6.0, 3.5, 0.0)
    far = Slot("far", ObjectClass.TABLE, 9.0, 3.5, 0.0)
    params = {"sigma_pos": 0.0, "sigma_yaw": 0.0}
    cc = CoCarrier(person, world, cocarrier_params(params, slot_choice="fill_order"), np.random.default_rng(0),
                   tables=["table_1"], pickup_area=AREA, slots=[near, far],
                   robot_holding=lambda tid: True)
    assert cc.slot.slot_id == "far"
    nearest = CoCarrier(person, world, cocarrier_params(params, slot_choice="nearest"), np.random.default_rng(0),
                        tables=["table_1"], pickup_area=AREA, slots=[near, far],
                        robot_holding=lambda tid: True, attach=False)
    assert nearest.slot.slot_id == "near"
    # a table on the far slot: the near one is free to fill
    world.poses["table_9"] = np.array([far.x, far.y, 0.0])
    world.object_bodies["table_9"] = 9
    cc.tables.append("table_9")
    cc.slot, cc.target = None, None
    cc._choose_target()
    assert cc.slot.slot_id == "near"


def test_approach_walks_round_a_table_in_the_way():
    world = FakeWorld({"table_1": [2.5, 3.5, 0.0], "table_2": [2.5, 2.2, 0.0]})
    person = FakePerson(world, (2.5, 5.0))
    world.person = person
    cc = CoCarrier(person, world, cocarrier_params({"p_switch": 0.0, "side_choice": "near",
                                                    "table_choice": "random"}),
                   np.random.default_rng(3), tables=["table_2"], pickup_area=AREA, slots=SLOTS,
                   robot_holding=lambda tid: False)
    assert cc.table_id == "table_2"
    while world.time < 30.0 and cc.state != "wait":
        world.step()
        assert not _inside_rect(person.xy, world.poses["table_1"], 1.6, 0.8, 0.2), person.xy
    assert cc.state == "wait"


def test_retreat_stopped_by_a_wall_still_goes_for_the_next_table():
    """After setting a table down by a wall, the person cannot step back as far as it wants:
    it stops there and comes back for the next table (it used to wait forever)."""

    class WalledPerson(FakePerson):
        def update(self, dt):
            super().update(dt)
            self.xy[1] = max(self.xy[1], 1.0)  # a wall at y = 1

    world = FakeWorld({"table_1": [7.8, 1.9, math.pi / 2], "table_2": [2.5, 3.5, 0.0]})
    person = WalledPerson(world, (7.8, 1.0))
    world.person = person
    cc = CoCarrier(person, world, cocarrier_params({"rest_time": 1.0}), np.random.default_rng(0),
                   tables=["table_1", "table_2"], pickup_area=AREA, slots=SLOTS,
                   robot_holding=lambda tid: False)
    cc.table_id, cc.side = "table_1", -1
    cc._set_down("test")
    assert cc.state == "done"
    run(world, cc, lambda c: c.state == "approach", t_max=20.0)
    assert cc.state == "approach" and cc.table_id == "table_2"
    assert any(e.name == "retreat_blocked" for e in cc.events)


def test_policy_acts_at_its_rate_while_walking_and_every_step_while_carrying():

    world, _, cc = make({"p_switch": 0.0})
    assert cc.rate == POLICY_RATE and cc.state == "approach"
    calls = []
    cc._tick_approach = lambda dt: calls.append((world.time, dt))  # counts, changes nothing
    for _ in range(240):
        world.step(1.0 / 240.0)
    assert len(calls) == pytest.approx(POLICY_RATE, abs=1)
    assert all(dt == pytest.approx(1.0 / POLICY_RATE, abs=1e-9) for _, dt in calls[1:])
    cc.state = "settle"  # a carrying state: every physics step, with the step's dt
    calls.clear()
    cc._tick_settle = lambda dt: calls.append((world.time, dt))
    for _ in range(24):
        world.step(1.0 / 240.0)
    assert len(calls) == 24 and all(dt == pytest.approx(1.0 / 240.0) for _, dt in calls)
