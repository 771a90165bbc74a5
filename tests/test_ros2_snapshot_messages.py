"""py_trees trees as py_trees_ros snapshots (robot/ros2/snapshot_messages.py), without DDS: the
mission tree, ticked against the scripted world, rebuilt from its messages tick by tick."""

from __future__ import annotations

import uuid

import py_trees
import pytest
from py_trees.common import Access, ParallelPolicy, Status
from py_trees_ros_interfaces.msg import Behaviour

from _snapshot_tree import live_tree, rebuilt_tree, scripted_mission
from anticipate.robot.ros2 import snapshot_messages as sm
from anticipate.robot.ros2.messages import MalformedMessage, stamp_to_sec
from anticipate.trees.ids import tree_structure


@pytest.fixture
def mission():
    with scripted_mission() as runner:
        yield runner


def test_the_mission_is_rebuilt_from_its_snapshots_tick_by_tick(mission):
    root, seen_statuses, changes = mission.root, set(), 0
    ids = {node["id"] for node in tree_structure(root)["nodes"]}  # the tick recording's ids
    for _ in range(120):
        mission.step()
        msg = sm.tree_message(root, mission.snapshot.visited, mission.snapshot.changed)
        snapshot = sm.parse_behaviour_tree(msg)
        assert rebuilt_tree(snapshot) == live_tree(root)
        assert snapshot.root == root.id and {str(i) for i in snapshot.nodes} == ids
        assert [n.id for n in snapshot.nodes.values() if n.active] == \
            [i for i in snapshot.nodes if i in mission.snapshot.visited]
        assert snapshot.changed == mission.snapshot.changed
        changes += snapshot.changed
        seen_statuses |= {(n.id, n.status) for n in snapshot.nodes.values()}
    # the ticks moved the mission on: a failure, a retry, nodes through several statuses
    per_node = {node_id: {s for i, s in seen_statuses if i == node_id} for node_id in snapshot.nodes}
    assert changes >= 5 and any(Status.FAILURE in s for s in per_node.values())
    assert sum(len(s) >= 2 for s in per_node.values()) >= 8


def test_types_details_and_tips_as_py_trees_ros_sends_them():
    a, b, c = (py_trees.behaviours.Running(name="a"), py_trees.behaviours.Success(name="b"),
               py_trees.behaviours.Success(name="c"))
    par = py_trees.composites.Parallel("par", policy=ParallelPolicy.SuccessOnSelected([a, c]), children=[a, b, c])
    seq = py_trees.composites.Sequence("seq", memory=True, children=[py_trees.decorators.Inverter("inv", child=par)])
    sel = py_trees.composites.Selector("sel", memory=False, children=[seq])
    tree = py_trees.trees.BehaviourTree(sel)
    tree.tick()
    msgs = {m.name: m for m in sm.behaviour_messages(sel, set())}
    assert [m.name for m in sm.behaviour_messages(sel, set())] == ["sel", "seq", "inv", "par", "a", "b", "c"]
    assert (msgs["sel"].type, msgs["seq"].type, msgs["inv"].type, msgs["par"].type, msgs["a"].type) == (
        Behaviour.SELECTOR, Behaviour.SEQUENCE, Behaviour.DECORATOR, Behaviour.PARALLEL, Behaviour.BEHAVIOUR)
    assert (msgs["seq"].additional_detail, msgs["sel"].additional_detail, msgs["par"].additional_detail) == (
        "WithMemory", "", "OnSelected(0, 2)")
    assert msgs["a"].class_name == "py_trees.behaviours.Running"
    assert sm.msg_to_uuid(msgs["sel"].tip_id) == sel.tip().id != sel.id
    assert sm.msg_to_uuid(msgs["a"].tip_id) is None         # a leaf is its own tip: zero-filled
    assert sm.msg_to_uuid(msgs["sel"].parent_id) is None
    assert sm.msg_to_uuid(msgs["sel"].current_child_id) == seq.id
    assert [sm.msg_to_uuid(u) for u in msgs["par"].child_ids] == [a.id, b.id, c.id]
    assert msgs["a"].status == Behaviour.RUNNING and msgs["b"].status == Behaviour.SUCCESS
    assert msgs["a"].blackbox_level == Behaviour.BLACKBOX_LEVEL_NOT_A_BLACKBOX


def test_uuid_round_trip_and_zero():
    u = uuid.uuid5(uuid.NAMESPACE_URL, "x")
    assert sm.msg_to_uuid(sm.uuid_to_msg(u)) == u and u.version == 5  # sent as it is
    assert sm.msg_to_uuid(sm.uuid_to_msg(None)) is None


def test_blackboard_on_the_visited_path_and_access():
    py_trees.blackboard.Blackboard.clear()
    leaf, other = py_trees.behaviours.Success(name="leaf"), py_trees.behaviours.Success(name="other")
    reader = leaf.attach_blackboard_client("r")
    reader.register_key("/snap/read", access=Access.READ)
    writer = leaf.attach_blackboard_client("w")
    writer.register_key("/snap/written", access=Access.WRITE)
    writer.register_key("/snap/unset", access=Access.WRITE)
    writer.set("/snap/written", [1, 2])
    not_visited = other.attach_blackboard_client("o")
    not_visited.register_key("/snap/other", access=Access.WRITE)
    not_visited.set("/snap/other", 3)
    py_trees.blackboard.Blackboard.set("/snap/read", "hello")
    kv = {k.key: k.value for k in sm.blackboard_on_visited_path({reader.id(), writer.id()})}
    assert kv == {"/snap/read": "hello", "/snap/written": "[1, 2]", "/snap/unset": "-"}
    access = {k.key: k.value for k in sm.behaviour_message(leaf, True).blackboard_access}
    assert access == {"/snap/read": "r", "/snap/written": "w", "/snap/unset": "w"}
    py_trees.blackboard.Blackboard.clear()


def test_activity_items():
    items = [py_trees.blackboard.ActivityItem("/k", "client", uuid.uuid4(), "WRITE", previous_value=None,
                                              current_value=2)]
    (msg,) = sm.activity_messages(items)
    assert (msg.key, msg.client_name, msg.activity_type, msg.previous_value, msg.current_value) == (
        "/k", "client", "WRITE", "None", "2")


def test_tick_statistics_mean_and_sample_variance_over_the_window():
    stats = sm.TickStatistics()
    starts = [10.0 + 0.1 * i + (0.02 if i % 2 else 0.0) for i in range(15)]
    for count, t in enumerate(starts):
        stats.start(count, t)
        s = stats.finish(t + 0.01 * (count + 1))
    intervals = [b - a for a, b in zip(starts, starts[1:], strict=False)][-sm.STATISTICS_WINDOW:]
    durations = [0.01 * (i + 1) for i in range(15)][-sm.STATISTICS_WINDOW:]
    mean_i = sum(intervals) / len(intervals)
    assert s.count == 14 and abs(stamp_to_sec(s.stamp) - starts[-1]) < 1e-6
    assert s.tick_interval == pytest.approx(intervals[-1], abs=1e-6)
    assert s.tick_interval_average == pytest.approx(mean_i, abs=1e-6)
    assert s.tick_interval_variance == pytest.approx(
        sum((x - mean_i) ** 2 for x in intervals) / (len(intervals) - 1), rel=1e-4)
    assert s.tick_duration == pytest.approx(0.15, abs=1e-6)
    assert s.tick_duration_average == pytest.approx(sum(durations) / len(durations), abs=1e-6)
    first = sm.TickStatistics()
    first.start(0, 5.0)
    s = first.finish(5.5)
    assert (s.tick_interval, s.tick_interval_variance, s.tick_duration_variance) == (0.0, 0.0, 0.0)


def _small_message():
    leaf = py_trees.behaviours.Success(name="leaf")
    root = py_trees.composites.Sequence("root", memory=False, children=[leaf])
    root.tick_once()
    return sm.tree_message(root, {root.id, leaf.id}, True), root, leaf


def test_parse_refuses_a_message_that_is_not_one_tree():
    msg, root, leaf = _small_message()
    assert sm.parse_behaviour_tree(msg).children(root.id)[0].name == "leaf"
    bad, _, _ = _small_message()
    bad.behaviours[1].parent_id = sm.uuid_to_msg(None)
    with pytest.raises(MalformedMessage, match="2 roots"):
        sm.parse_behaviour_tree(bad)
    bad, _, _ = _small_message()
    bad.behaviours[0].child_ids = [sm.uuid_to_msg(uuid.uuid4())]
    with pytest.raises(MalformedMessage, match="not in the message"):
        sm.parse_behaviour_tree(bad)
    bad, _, _ = _small_message()
    bad.behaviours[0].child_ids = []
    with pytest.raises(MalformedMessage, match="does not list it"):
        sm.parse_behaviour_tree(bad)
    bad, _, _ = _small_message()
    bad.behaviours[1].status = 9
    with pytest.raises(MalformedMessage, match="unknown status"):
        sm.parse_behaviour_tree(bad)
    bad, _, _ = _small_message()
    bad.behaviours.append(bad.behaviours[1])
    with pytest.raises(MalformedMessage, match="twice"):
        sm.parse_behaviour_tree(bad)
    assert Status.SUCCESS in {n.status for n in sm.parse_behaviour_tree(msg).nodes.values()}
