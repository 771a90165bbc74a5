"""Tree files: the BT.CPP v4 mappings tick by tick, validation errors, round trips, the palette."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import xml.etree.ElementTree as ET
from enum import Enum
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

import anticipate.behaviors
from anticipate.app.cli import main
from anticipate.app.runner import MissionRunner
from anticipate.behaviors.carry import CarryCompliant, ReportCarryFailure
from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.manipulation import ActionLeaf
from anticipate.behaviors.ports import port_values
from anticipate.behaviors.safety import SafetyGuard
from anticipate.config import Config, apply_overrides
from anticipate.testing.scripted import ScriptedRobot, lab_world
from anticipate.trees import TREES, load_builtin, load_subtree
from anticipate.trees.bt_nodes import Parallel, Retry, RetryUntilSuccessful, Timeout
from anticipate.trees.builtin import TREE_DIR
from anticipate.trees.node_model import NodeModel
from anticipate.trees.palette import PALETTE, leaf_models
from anticipate.trees.palette_doc import BEGIN, END, palette_markdown
from anticipate.trees.port_types import PortError, PortModel, parse_value
from anticipate.trees.xml_parse import MAX_DEPTH, TreeFileError
from anticipate.trees.xml_reader import MAX_NODES, RUNTIME_KEYS, load_tree, read_tree
from anticipate.trees.xml_writer import TreeWriteError, palette_to_xml, tree_to_xml

DATA = Path(__file__).parent / "data"
DOCS = Path(__file__).parent.parent / "docs" / "trees.md"


@pytest.fixture(autouse=True)
def _fresh_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


# ---- a scripted leaf and a clock for tick-level tests -------------------------------------------
_CODES = {"S": Status.SUCCESS, "F": Status.FAILURE, "R": Status.RUNNING}


class Scripted(py_trees.behaviour.Behaviour):
    """Returns ``statuses`` (``S``, ``F``, ``R`` separated by ``;``) one per tick, the last repeating."""

    def __init__(self, name: str, statuses: str) -> None:
        super().__init__(name)
        self.statuses = statuses
        self.queue = [_CODES[s] for s in statuses.split(";")]
        self.ticks = 0
        self.stops: list[Status] = []

    def update(self) -> Status:
        status = self.queue[min(self.ticks, len(self.queue) - 1)]
        self.ticks += 1
        return status

    def terminate(self, new_status: Status) -> None:
        self.stops.append(new_status)


SCRIPTED = NodeModel("Scripted", "Action", (PortModel("statuses", str),), "Scripted statuses.",
                     lambda name, v, ch, rt: Scripted(name, v["statuses"]),
                     lambda n: {"statuses": n.statuses}, lambda n: type(n) is Scripted)
TEST_PALETTE = PALETTE.extended([SCRIPTED])


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _read(body: str, **kwargs):
    text = f'<root BTCPP_format="4"><BehaviorTree ID="T">{body}</BehaviorTree></root>'
    return read_tree(text, "test.xml", palette=TEST_PALETTE, **kwargs)


def _ticker(body: str):
    root = _read(body)
    tree = py_trees.trees.BehaviourTree(root)
    clock = Clock()
    tree.setup(robot=clock)
    nodes = {n.name: n for n in root.iterate()}

    def tick(at: float | None = None) -> Status:
        if at is not None:
            clock.t = at
        tree.tick()
        return root.status

    return root, nodes, tick


# ---- composites ------------------------------------------------------------------------------------
@pytest.mark.parametrize("tag, cls, memory, first, first_ticks", [
    ("Sequence", py_trees.composites.Sequence, True, "S", 1),
    ("ReactiveSequence", py_trees.composites.Sequence, False, "S", 2),
    ("Fallback", py_trees.composites.Selector, True, "F", 1),
    ("ReactiveFallback", py_trees.composites.Selector, False, "F", 2),
])
def test_composites_resume_a_running_child_or_start_over(tag, cls, memory, first, first_ticks):
    root, n, tick = _ticker(f'<{tag} name="c"><Scripted name="a" statuses="{first}"/>'
                            f'<Scripted name="b" statuses="R;S"/></{tag}>')
    assert type(root) is cls and root.memory is memory
    assert tick() is Status.RUNNING and tick() is Status.SUCCESS
    assert (n["a"].ticks, n["b"].ticks) == (first_ticks, 2)


def test_reactive_sequence_stops_the_running_child_when_an_earlier_one_fails():
    root, n, tick = _ticker('<ReactiveSequence name="s"><Scripted name="a" statuses="S;F"/>'
                            '<Scripted name="b" statuses="R"/></ReactiveSequence>')
    assert tick() is Status.RUNNING and tick() is Status.FAILURE
    assert n["b"].status is Status.INVALID and n["b"].stops == [Status.INVALID]


def test_reactive_fallback_lets_a_higher_child_preempt():
    root, n, tick = _ticker('<ReactiveFallback name="f"><Scripted name="a" statuses="F;S"/>'
                            '<Scripted name="b" statuses="R"/></ReactiveFallback>')
    assert tick() is Status.RUNNING and tick() is Status.SUCCESS
    assert n["b"].status is Status.INVALID and n["b"].stops == [Status.INVALID]


def test_parallel_thresholds_stop_ticking_after_the_deciding_child():
    root, n, tick = _ticker('<Parallel name="p" success_count="2"><Scripted name="a" statuses="R;S"/>'
                            '<Scripted name="b" statuses="S"/><Scripted name="c" statuses="R"/></Parallel>')
    assert type(root) is Parallel
    assert tick() is Status.RUNNING
    assert tick() is Status.SUCCESS
    assert n["b"].ticks == 1, "a finished child is not ticked again"
    assert n["c"].ticks == 1, "the child after the deciding one is not ticked"
    assert n["c"].stops == [Status.INVALID]
    root, n, tick = _ticker('<Parallel name="p"><Scripted name="a" statuses="F"/>'
                            '<Scripted name="b" statuses="S"/></Parallel>')
    assert tick() is Status.FAILURE and n["b"].ticks == 0
    root, n, tick = _ticker('<Parallel name="p" success_count="1" failure_count="2"><Scripted name="a" statuses="F"/>'
                            '<Scripted name="b" statuses="R;F"/></Parallel>')
    assert tick() is Status.RUNNING and tick() is Status.FAILURE


def test_parallel_threshold_beyond_the_children_is_an_error():
    with pytest.raises(TreeFileError, match=r"test.xml:1: Parallel 'p': port success_count: 3 does not fit 2"):
        _read('<Parallel name="p" success_count="3"><AlwaysSuccess/><AlwaysSuccess/></Parallel>')


def test_py_trees_parallels_keep_their_policies():
    root, n, tick = _ticker('<ParallelSuccessOnSelected name="p" selected="b" synchronise="false">'
                            '<Scripted name="a" statuses="R"/><Scripted name="b" statuses="R;S"/>'
                            '</ParallelSuccessOnSelected>')
    assert isinstance(root.policy, py_trees.common.ParallelPolicy.SuccessOnSelected)
    assert root.policy.children == [n["b"]] and not root.policy.synchronise
    assert tick() is Status.RUNNING and tick() is Status.SUCCESS
    assert n["a"].status is Status.INVALID
    root, n, tick = _ticker('<ParallelSuccessOnAll name="p"><Scripted name="a" statuses="S"/>'
                            '<Scripted name="b" statuses="R;S"/></ParallelSuccessOnAll>')
    assert tick() is Status.RUNNING and tick() is Status.SUCCESS and n["a"].ticks == 1
    root, n, tick = _ticker('<ParallelSuccessOnOne name="p"><Scripted name="a" statuses="R"/>'
                            '<Scripted name="b" statuses="R;S"/></ParallelSuccessOnOne>')
    assert tick() is Status.RUNNING and tick() is Status.SUCCESS
    with pytest.raises(TreeFileError, match="port selected: no child of 'p' named 'c'"):
        _read('<ParallelSuccessOnSelected name="p" selected="c"><AlwaysSuccess name="a"/></ParallelSuccessOnSelected>')


# ---- decorators ------------------------------------------------------------------------------------
def test_retry_until_successful_ticks_again_in_the_same_tick():
    root, n, tick = _ticker('<RetryUntilSuccessful name="r" num_attempts="3"><Scripted name="a" statuses="F;F;S"/>'
                            '</RetryUntilSuccessful>')
    assert type(root) is RetryUntilSuccessful
    assert tick() is Status.SUCCESS and n["a"].ticks == 3
    root, n, tick = _ticker('<RetryUntilSuccessful name="r" num_attempts="2"><Scripted name="a" statuses="F;F;S"/>'
                            '</RetryUntilSuccessful>')
    assert tick() is Status.FAILURE and n["a"].ticks == 2
    root, n, tick = _ticker('<RetryUntilSuccessful name="r" num_attempts="2"><Scripted name="a" statuses="R;F;S"/>'
                            '</RetryUntilSuccessful>')
    assert tick() is Status.RUNNING and tick() is Status.SUCCESS and n["a"].ticks == 3


def test_py_retry_is_running_after_a_failure():
    root, n, tick = _ticker('<PyRetry name="r" num_failures="3"><Scripted name="a" statuses="F;F;S"/></PyRetry>')
    assert type(root) is Retry and isinstance(root, py_trees.decorators.Retry) and root.num_failures == 3
    assert [tick(), tick(), tick()] == [Status.RUNNING, Status.RUNNING, Status.SUCCESS]
    root, n, tick = _ticker('<PyRetry name="r" num_failures="2"><Scripted name="a" statuses="F"/></PyRetry>')
    assert [tick(), tick()] == [Status.RUNNING, Status.FAILURE]


def test_py_retry_counts_retries_and_may_allow_none():
    root, n, tick = _ticker('<PyRetry name="r" num_retries="1"><Scripted name="a" statuses="F"/></PyRetry>')
    assert root.num_failures == 2 and root.num_retries == 1
    assert [tick(), tick()] == [Status.RUNNING, Status.FAILURE] and n["a"].ticks == 2
    root, n, tick = _ticker('<PyRetry name="r" num_failures="0"><Scripted name="a" statuses="S"/></PyRetry>')
    assert tick() is Status.FAILURE and n["a"].ticks == 0, "no attempt: the child never ticks"
    for attrs, problem in (('num_failures="1" num_retries="1"', "one of them"), ("", "one of them"),
                           ('num_retries="-1"', "num_retries: -1 is less than 0")):
        with pytest.raises(TreeFileError, match=problem):
            _read(f'<PyRetry name="r" {attrs}><Scripted name="a" statuses="S"/></PyRetry>')


@pytest.mark.parametrize("decorator, cls, statuses, expected", [
    ("Inverter", py_trees.decorators.Inverter, "S;F;R", [Status.FAILURE, Status.SUCCESS, Status.RUNNING]),
    ("ForceSuccess", py_trees.decorators.FailureIsSuccess, "F;S;R", [Status.SUCCESS, Status.SUCCESS, Status.RUNNING]),
    ("ForceFailure", py_trees.decorators.SuccessIsFailure, "S;F;R", [Status.FAILURE, Status.FAILURE, Status.RUNNING]),
    ("KeepRunningUntilFailure", py_trees.decorators.SuccessIsRunning, "S;R;F",
     [Status.RUNNING, Status.RUNNING, Status.FAILURE]),
])
def test_status_decorators(decorator, cls, statuses, expected):
    root, n, tick = _ticker(f'<{decorator} name="d"><Scripted name="a" statuses="{statuses}"/></{decorator}>')
    assert type(root) is cls
    assert [tick() for _ in expected] == expected
    assert n["a"].ticks == 3, "the child is ticked again after it finished"


def test_timeout_uses_the_robots_clock_and_stops_the_child():
    root, n, tick = _ticker('<Timeout name="t" msec="1000"><Scripted name="a" statuses="R"/></Timeout>')
    assert type(root) is Timeout
    assert tick(0.0) is Status.RUNNING and tick(0.99) is Status.RUNNING
    assert tick(1.0) is Status.FAILURE
    assert n["a"].ticks == 2, "not ticked once the time is up"
    assert n["a"].stops == [Status.INVALID]
    assert tick(5.0) is Status.RUNNING, "started again"
    root, n, tick = _ticker('<Timeout name="t" msec="1000"><Scripted name="a" statuses="R;S"/></Timeout>')
    assert tick(0.0) is Status.RUNNING and tick(0.5) is Status.SUCCESS


def test_safety_guard_and_always_leaves():
    cfg = Config()
    root = read_tree('<root BTCPP_format="4"><BehaviorTree><SafetyGuard name="g"><Sequence>'
                     '<AlwaysSuccess name="yes"/><ForceSuccess><AlwaysFailure name="no"/></ForceSuccess>'
                     '</Sequence></SafetyGuard></BehaviorTree></root>', config=cfg)
    assert type(root) is SafetyGuard and root.config is cfg
    kinds = {n.name: type(n) for n in root.iterate()}
    assert kinds["yes"] is py_trees.behaviours.Success and kinds["no"] is py_trees.behaviours.Failure
    assert kinds["Sequence"] is py_trees.composites.Sequence, "the name defaults to the ID"
    robot = ScriptedRobot(cfg)
    assert MissionRunner(root, robot, cfg, {}).tick_once() is Status.SUCCESS


# ---- blackboard references and SubTrees --------------------------------------------------------------
def _tree(text: str, **kwargs):
    return read_tree(f'<root BTCPP_format="4" main_tree_to_execute="Main">{text}</root>', "test.xml", **kwargs)


def test_subtree_ports_remap_keys_and_pass_literals():
    with pytest.raises(TreeFileError, match="port duration takes a value fixed when the tree is loaded"):
        _tree('<BehaviorTree ID="Main"><SubTree ID="Go" goal="{/task/nav_goal}" wait="{=}"/></BehaviorTree>'
              '<BehaviorTree ID="Go"><Sequence><NavigateTo goal_key="{goal}"/>'
              '<Wait duration="{wait}"/></Sequence></BehaviorTree>')
    root = _tree('<BehaviorTree ID="Main"><Sequence>'
                 '<SubTree ID="Go" name="Go there" goal="{/task/pickup_goal}" wait="1.5"/>'
                 '<SubTree ID="Go" goal="{@task/nav_goal}" wait="2"/>'
                 '</Sequence></BehaviorTree>'
                 '<BehaviorTree ID="Go"><Sequence name="go"><NavigateTo name="drive" goal_key="{goal}"/>'
                 '<Wait name="wait" duration="{wait}"/></Sequence></BehaviorTree>',
                 provided=[Keys.PICKUP_GOAL, Keys.NAV_GOAL])
    first, second = root.children
    assert first.name == "Go there" and second.name == "go", "a SubTree's name renames its root"
    assert [port_values(c.children[0])["goal_key"] for c in root.children] == [Keys.PICKUP_GOAL, Keys.NAV_GOAL]
    assert [c.children[1].duration for c in root.children] == [1.5, 2.0]


def test_autoremap_and_private_subtree_keys():
    text = ('<BehaviorTree ID="Main"><SubTree ID="Go" {attrs}/></BehaviorTree>'
            '<BehaviorTree ID="Go"><NavigateTo name="drive" goal_key="{{goal}}"/></BehaviorTree>')
    root = _tree(text.format(attrs='_autoremap="true"'), provided=["/goal"])
    assert root.goal_key == "/goal"
    with pytest.raises(TreeFileError, match=r"blackboard key /subtrees/Go/1/goal is read by 'drive'"):
        _tree(text.format(attrs=""))


def test_subtree_model_defaults_and_mandatory_ports():
    models = ('<TreeNodesModel><SubTree ID="Go"><input_port name="goal" default="{/task/nav_goal}"/>'
              '<input_port name="wait"/></SubTree></TreeNodesModel>')
    body = ('<BehaviorTree ID="Go"><Sequence><NavigateTo name="drive" goal_key="{goal}"/>'
            '<Wait name="w" duration="{wait}"/></Sequence></BehaviorTree>')
    root = _tree(f'<BehaviorTree ID="Main"><SubTree ID="Go" wait="3.0"/></BehaviorTree>{body}{models}')
    assert root.children[0].goal_key == Keys.NAV_GOAL and root.children[1].duration == 3.0
    with pytest.raises(TreeFileError, match=r"test.xml:1: SubTree 'Go' is missing its port 'wait'"):
        _tree(f'<BehaviorTree ID="Main"><SubTree ID="Go"/></BehaviorTree>{body}{models}')


def test_a_key_port_needs_a_reference_and_a_literal_is_no_key():
    with pytest.raises(TreeFileError, match=r"port goal_key takes a blackboard entry, written \{key\}"):
        _read('<NavigateTo goal_key="/task/nav_goal"/>')
    with pytest.raises(TreeFileError, match=r"\{goal\} is the value 'here' given to its SubTree"):
        _tree('<BehaviorTree ID="Main"><SubTree ID="Go" goal="here"/></BehaviorTree>'
              '<BehaviorTree ID="Go"><NavigateTo goal_key="{goal}"/></BehaviorTree>')


def test_a_node_reference_names_an_earlier_node_of_its_class():
    body = ('<Fallback><CarryCompliant name="carry"/><ReportCarryFailure name="report" carry="{name}"/>'
            '</Fallback>')
    provided = RUNTIME_KEYS | {Keys.OBJECT_ID, Keys.PERCEIVED}
    root = _read(body.format(name="carry"), provided=provided)
    carry, report = root.children
    assert isinstance(report, ReportCarryFailure) and report.carry is carry
    with pytest.raises(TreeFileError, match="port carry: no CarryCompliant named 'cary' comes before it"):
        _read(body.format(name="cary"), provided=provided)


# ---- validation errors: one bad file each ------------------------------------------------------------
BAD_FILES = {
    "bad_malformed.xml": "5: not well-formed XML: mismatched tag",
    "bad_unknown_id.xml": "5: unknown node ID 'NavigateToPose' (did you mean 'NavigateTo'?)",
    "bad_unknown_port.xml": "4: Wait has no port 'stop_the_base' (did you mean 'stop_base'?)",
    "bad_port_type.xml": "5: BackAway: port distance: '30 cm' has the unit 'cm'; the port is in m",
    "bad_missing_port.xml": "4: SetGrippers is missing its required port 'closed'",
    "bad_unwritten_key.xml": "5: blackboard key /task/where_to is read by 'Drive' but nothing in the tree "
                             "writes it (nor does the runtime)",
    "bad_missing_subtree.xml": "4: SubTree 'Navigation': no BehaviorTree has that ID (did you mean 'Navigate'?)",
    "bad_recursive_subtree.xml": "13: SubTree 'Outer' includes itself (Outer -> Inner -> Outer)",
    "bad_decorator_children.xml": "4: decorator Inverter must have exactly 1 child, it has 2",
    "bad_config_field.xml": "5: Wait: port duration: {@config.tree.nav_recovery_wai}: config section tree has no "
                            "field 'nav_recovery_wai' (did you mean 'nav_recovery_wait'?)",
    "bad_config_type.xml": "5: PyRetry: port num_failures: {@config.tree.nav_recovery_wait} is of type float; "
                           "the port's type is int",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_tree_validate_reports_file_line_problem_and_exits_2(name, capsys):
    path = DATA / name
    assert main(["tree", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"anticipate tree: error: {path}:{BAD_FILES[name]}\n"
    with pytest.raises(TreeFileError):
        load_tree(path)


def test_tree_validate_accepts_a_good_file(capsys):
    assert main(["tree", "validate", str(DATA / "drive_and_look.xml")]) == 0
    assert "valid (10 nodes" in capsys.readouterr().out


@pytest.mark.parametrize("text, problem", [
    ("<root><BehaviorTree><StopBase/></BehaviorTree></root>", 'format must be BTCPP_format="4"'),
    ('<root BTCPP_format="3"><BehaviorTree><StopBase/></BehaviorTree></root>', "not '3'"),
    ('<root BTCPP_format="4"><BehaviorTree><SequenceWithMemory><StopBase/></SequenceWithMemory>'
     '</BehaviorTree></root>', "BT.CPP node SequenceWithMemory has no py_trees node of the same semantics"),
    ('<root BTCPP_format="4"><BehaviorTree><StopBase _skipIf="x"/></BehaviorTree></root>',
     "_skipIf (BT.CPP scripting) is not supported"),
    ('<root BTCPP_format="4"><include ros_pkg="p" path="x.xml"/><BehaviorTree><StopBase/></BehaviorTree></root>',
     "<include ros_pkg=...> is not supported"),
    ('<root BTCPP_format="4"><include path="no_such_file.xml"/><BehaviorTree><StopBase/></BehaviorTree></root>',
     "<include path='no_such_file.xml'>: "),
    ('<root BTCPP_format="4"><BehaviorTree ID="A"><StopBase/></BehaviorTree>'
     '<BehaviorTree ID="B"><StopBase/></BehaviorTree></root>', "main_tree_to_execute is required"),
    ('<root BTCPP_format="4"><BehaviorTree><Action ID="Sequence"><StopBase/></Action></BehaviorTree></root>',
     "Sequence is a Control node, written here as <Action>"),
    ('<root BTCPP_format="4"><BehaviorTree><StopBase><StopBase/></StopBase></BehaviorTree></root>',
     "StopBase is a leaf"),
    ('<root BTCPP_format="4"><BehaviorTree><Wait duration="{/x}"/></BehaviorTree></root>',
     "takes a value fixed when the tree is loaded"),
    ('<root BTCPP_format="4"><BehaviorTree><RetryUntilSuccessful num_attempts="-1"><StopBase/>'
     '</RetryUntilSuccessful></BehaviorTree></root>', "num_attempts: -1 is less than 0"),
    ('<root BTCPP_format="4"><BehaviorTree><SetGrippers closed="yes"/></BehaviorTree></root>',
     "'yes' is not a bool"),
    ('<root BTCPP_format="4"><BehaviorTree><MoveArmsToPregrasp cls="sofa"/></BehaviorTree></root>',
     "'sofa' is not one of table, chair"),
])
def test_more_problems_are_one_line_errors(text, problem):
    with pytest.raises(TreeFileError) as err:
        read_tree(text, "t.xml")
    assert str(err.value).startswith("t.xml:1: ") and problem in str(err.value)
    assert "\n" not in str(err.value)


def test_entities_are_never_declared_or_expanded():
    text = ('<?xml version="1.0"?>\n<!DOCTYPE root [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
            '<root BTCPP_format="4"><BehaviorTree><Fail message="&x;"/></BehaviorTree></root>')
    with pytest.raises(TreeFileError, match=r"t.xml:2: a document type declaration .* is not allowed"):
        read_tree(text, "t.xml")


def test_input_is_bounded(tmp_path):
    deep = "<Inverter>" * MAX_DEPTH + "<StopBase/>" + "</Inverter>" * MAX_DEPTH
    with pytest.raises(TreeFileError, match=f"nested more than {MAX_DEPTH} levels deep"):
        read_tree(f'<root BTCPP_format="4"><BehaviorTree>{deep}</BehaviorTree></root>', "t.xml")
    big = tmp_path / "big.xml"
    big.write_text("<root>" + " " * 2_000_000 + "</root>")
    with pytest.raises(TreeFileError, match=r"big.xml: too large"):
        load_tree(big)
    # SubTrees that double at every level: bounded by the nodes they build, not the file's size
    trees = "".join(f'<BehaviorTree ID="L{i}"><Sequence><SubTree ID="L{i + 1}"/><SubTree ID="L{i + 1}"/>'
                    f'</Sequence></BehaviorTree>' for i in range(20))
    with pytest.raises(TreeFileError, match=f"more than {MAX_NODES} nodes"):
        read_tree(f'<root BTCPP_format="4" main_tree_to_execute="L0">{trees}'
                  '<BehaviorTree ID="L20"><StopBase/></BehaviorTree></root>', "t.xml")


@pytest.mark.parametrize("port, text, value", [
    (PortModel("b", bool), "TRUE", True), (PortModel("b", bool), "0", False),
    (PortModel("i", int), "-3", -3), (PortModel("x", float, unit="m"), "0.25 m", 0.25),
    (PortModel("x", float, unit="m"), "1e-3", 0.001),
])
def test_port_values_convert(port, text, value):
    assert parse_value(port, text) == value


@pytest.mark.parametrize("port, text", [
    (PortModel("i", int), "2.5"), (PortModel("x", float), "nan"), (PortModel("x", float), "inf"),
    (PortModel("x", float, unit="s"), "3 ms"), (PortModel("x", float), "2 m"),
])
def test_bad_port_values_are_errors(port, text):
    with pytest.raises(PortError):
        parse_value(port, text)


# ---- round trips of the built-in trees -------------------------------------------------------------------
def _normalised(node) -> dict:
    model = PALETTE.model_of(node)
    assert model is not None, node
    values = model.values(node)
    return {p.name: (values[p.name].name if hasattr(values[p.name], "blackboards") else values[p.name])
            for p in model.ports}


def _describe(node) -> tuple:
    """Type, name, port values and every plain attribute of each node, in tree order."""
    plain = {k: v for k, v in vars(node).items()
             if isinstance(v, (bool, int, float, str, Enum, type(None))) and k not in ("feedback_message",)}
    return (type(node), node.name, _normalised(node), plain, tuple(_describe(c) for c in node.children))


@pytest.mark.parametrize("name", sorted(TREES))
@pytest.mark.parametrize("anticipation", [True, False])
def test_built_in_file_to_tree_to_xml_to_tree_is_a_fixed_point(name, anticipation):
    cfg = Config()
    loaded = load_builtin(name, cfg, anticipation=anticipation)
    text = tree_to_xml(loaded, name)
    read = read_tree(text, f"{name}.xml", config=cfg)
    assert tree_to_xml(read, name) == text
    assert _describe(read) == _describe(loaded), "the tree read back is the same tree"
    assert "{@config." in text, "the export refers to the config, it does not freeze its values"
    for node in read.iterate():
        if isinstance(node, (RobotBehaviour, SafetyGuard)):
            assert node.config is cfg
        if isinstance(node, ReportCarryFailure):
            carry = [n for n in read.iterate() if isinstance(n, CarryCompliant)]
            assert node.carry is carry[0] and len(carry) == 1


def _elements(element: ET.Element) -> tuple:
    return (element.tag, dict(element.attrib), tuple(_elements(child) for child in element))


def test_a_flat_hand_written_file_reads_and_writes_back_the_same_elements():
    path = DATA / "chair_only_mission.xml"
    written = tree_to_xml(load_tree(path), "ChairsOnly")
    assert _elements(ET.fromstring(written)) == _elements(ET.parse(path).getroot())


def _named(root, name: str) -> list:
    return [n for n in root.iterate() if n.name == name]


def test_the_run_config_reaches_the_nodes_of_the_built_in_trees():
    cfg = apply_overrides(Config(), {"tree": {"task_attempts": 4, "nav_recovery_wait": 0.7},
                                     "grasp": {"grasp_retries": 0}, "nav": {"max_recoveries": 1},
                                     "chair": {"max_regrasps": 0}})
    root = load_builtin("mission", cfg)
    attempts = _named(root, "Table task attempts") + _named(root, "Chair task attempts")
    assert [n.num_failures for n in attempts] == [4, 4]
    assert {n.duration for n in _named(root, "Let the cost map clear")} == {0.7}
    assert [n.num_failures for n in _named(root, "Grasp table") + _named(root, "Grasp backrest")] == [1, 1]
    assert {n.num_failures for n in _named(root, "Drive to the pickup pose")} == {2}
    assert [n.num_failures for n in _named(root, "Correct the chair")] == [0], "no re-grasp at all"
    defaults = load_builtin("mission", Config())
    assert [n.num_failures for n in _named(defaults, "Correct the chair")] == [Config().chair.max_regrasps]
    text = tree_to_xml(root)
    assert 'num_failures="{@config.tree.task_attempts}"' in text
    assert 'num_retries="{@config.grasp.grasp_retries}"' in text
    assert tree_to_xml(read_tree(text, "m.xml", config=Config())) == text


def test_a_subtree_of_a_built_in_file_loads_alone():
    grasp = load_subtree("table_task", "Grasp", name="Grasp backrest", cls="chair")
    assert grasp.name == "Grasp backrest" and grasp.children[0].name == "Grasp backrest: attempt"
    assert port_values(grasp.children[0].children[1])["cls"].value == "chair"
    assert sorted(p.name for p in TREE_DIR.glob("*.xml")) == sorted(f"{name}.xml" for name in TREES)


# ---- config references, names of SubTree instances, included files ---------------------------------------
@pytest.mark.parametrize("body, problem", [
    ('<Wait duration="{@config.trees.nav_recovery_wait}"/>',
     "the config has no section 'trees' (did you mean 'tree'?)"),
    ('<Wait duration="{@config.tree.nav_recovery_wai}"/>',
     "config section tree has no field 'nav_recovery_wai' (did you mean 'nav_recovery_wait'?)"),
    ('<PyRetry num_failures="{@config.tree.nav_recovery_wait}"><StopBase/></PyRetry>',
     "{@config.tree.nav_recovery_wait} is of type float; the port's type is int"),
    ('<Wait duration="{@config.nav.goal_tolerance}"/>', "{@config.nav.goal_tolerance} is in m; the port is in s"),
    ('<SetGrippers closed="{@config.grasp.grasp_retries}"/>', "is of type int; the port's type is bool"),
    ('<NavigateTo goal_key="{@config.nav.goal_tolerance}"/>',
     "port goal_key takes a blackboard entry; {@config.nav.goal_tolerance} is a value of the config"),
])
def test_config_references_are_checked_with_file_and_line(body, problem):
    with pytest.raises(TreeFileError) as err:
        read_tree(f'<root BTCPP_format="4">\n<BehaviorTree>\n{body}</BehaviorTree></root>', "t.xml")
    assert str(err.value).startswith("t.xml:3: ") and problem in str(err.value), str(err.value)


def test_config_references_pass_through_subtrees_and_follow_the_config():
    text = ('<BehaviorTree ID="Main"><SubTree ID="Pause" wait="{@config.tree.nav_recovery_wait}"/></BehaviorTree>'
            '<BehaviorTree ID="Pause"><Wait name="w" duration="{wait}" '
            'stop_base="{@config.alg1.covariance_inflation}"/></BehaviorTree>')
    cfg = apply_overrides(Config(), {"tree": {"nav_recovery_wait": 4.5}, "alg1": {"covariance_inflation": True}})
    root = _tree(text, config=cfg)
    assert root.duration == 4.5 and root.stop_base is True
    assert _tree(text).duration == Config().tree.nav_recovery_wait
    assert 'duration="{@config.tree.nav_recovery_wait}"' in tree_to_xml(root)


def test_names_hold_the_subtree_instance_name_and_its_literal_ports():
    body = ('<BehaviorTree ID="Go"><Sequence name="{name}: attempt"><NavigateTo name="Drive to {target}" '
            'goal_key="{goal}"/></Sequence></BehaviorTree>')
    root = _tree('<BehaviorTree ID="Main"><Sequence name="s">'
                 '<SubTree ID="Go" name="There" goal="{/task/nav_goal}" target="the goal"/>'
                 f'<SubTree ID="Go" goal="{{/task/nav_goal}}" target="it"/></Sequence></BehaviorTree>{body}')
    first, second = root.children
    assert (first.name, first.children[0].name) == ("There", "Drive to the goal")
    assert (second.name, second.children[0].name) == ("Go: attempt", "Drive to it"), "{name} defaults to the ID"
    with pytest.raises(TreeFileError, match=r"\{goal\} is no literal given to the SubTree this node is in"):
        _tree('<BehaviorTree ID="Main"><SubTree ID="Go" goal="{/task/nav_goal}"/></BehaviorTree>'
              '<BehaviorTree ID="Go"><NavigateTo name="to {goal}" goal_key="{goal}"/></BehaviorTree>')
    with pytest.raises(TreeFileError, match=r"\{where\} is not a port of the main tree"):
        _read('<StopBase name="stop {where}"/>')


def _write(path: Path, body: str, main: str | None = None) -> Path:
    attr = f' main_tree_to_execute="{main}"' if main else ""
    path.write_text(f'<?xml version="1.0"?>\n<root BTCPP_format="4"{attr}>\n{body}\n</root>\n')
    return path


def test_included_files_add_their_trees_relative_to_the_including_file(tmp_path):
    (tmp_path / "lib").mkdir()
    _write(tmp_path / "lib" / "stop.xml", '<BehaviorTree ID="Stop"><StopBase name="stop"/></BehaviorTree>')
    _write(tmp_path / "lib" / "pause.xml", '<include path="stop.xml"/>\n'
           '<BehaviorTree ID="Pause"><Sequence name="pause"><SubTree ID="Stop"/><Wait name="w" duration="1"/>'
           '</Sequence></BehaviorTree>', main="Pause")
    main = _write(tmp_path / "main.xml", '<include path="lib/pause.xml"/>\n<include path="lib/stop.xml"/>\n'
                  '<BehaviorTree ID="Main"><Sequence name="m"><SubTree ID="Pause"/><SubTree ID="Stop"/></Sequence>'
                  '</BehaviorTree>', main="Main")
    root = load_tree(main)
    assert [c.name for c in root.children] == ["pause", "stop"], "a file included twice is read once"
    assert load_tree(main, main="Pause").name == "pause"


@pytest.mark.parametrize("files, problem", [
    ({"a.xml": '<include path="b.xml"/>', "b.xml": '<include path="a.xml"/>'},
     "b.xml:3: <include path='a.xml'> includes itself (a.xml -> b.xml -> a.xml)"),
    ({"a.xml": '<include path="b.xml"/>', "b.xml": '<BehaviorTree ID="Main"><StopBase/></BehaviorTree>'},
     "a.xml:4: a second BehaviorTree with ID 'Main' (the first: "),
    ({"a.xml": '<include path="b.xml"/>', "b.xml": '<BehaviorTree ID="X"><Wiat/></BehaviorTree>'},
     "b.xml:3: unknown node ID 'Wiat' (did you mean 'Wait'?)"),
    ({"a.xml": '<include path="b.xml"/>', "b.xml": "<BehaviorTree ID='X'><StopBase></BehaviorTree>"},
     "b.xml:3: not well-formed XML: mismatched tag"),
])
def test_include_problems_name_the_file_and_line(tmp_path, files, problem):
    for name, body in files.items():
        extra = '\n<BehaviorTree ID="Main"><StopBase/></BehaviorTree>' if name == "a.xml" else ""
        _write(tmp_path / name, body + extra, main="Main" if name == "a.xml" else None)
    with pytest.raises(TreeFileError) as err:
        load_tree(tmp_path / "a.xml")
    assert problem in str(err.value) and str(tmp_path) in str(err.value), str(err.value)


def test_the_writer_rejects_what_no_file_can_hold():
    with pytest.raises(TreeWriteError, match="has no node ID in the palette"):
        tree_to_xml(py_trees.decorators.OneShot("once", py_trees.behaviours.Success("s"),
                                                py_trees.common.OneShotPolicy.ON_COMPLETION))
    carry = CarryCompliant("carry")
    tree = py_trees.composites.Sequence("s", True, children=[
        ReportCarryFailure("report", carry), carry])
    with pytest.raises(TreeWriteError, match="refers to 'carry', which is not the nearest CarryCompliant"):
        tree_to_xml(tree)


def test_tree_show_writes_xml_and_reads_a_file(tmp_path, capsys):
    out = tmp_path / "mission.xml"
    assert main(["tree", "show", "mission", "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n<root BTCPP_format="4" '
                           'main_tree_to_execute="mission">')
    assert main(["tree", "show", "--tree", str(out), "--format", "xml"]) == 0
    assert capsys.readouterr().out.endswith(text)
    assert main(["tree", "show", "--tree", str(DATA / "drive_and_look.xml")]) == 0
    assert "Drive to the goal" in capsys.readouterr().out
    assert main(["tree", "show", "mission", "--tree", str(out)]) == 2
    assert "one of them" in capsys.readouterr().err


# ---- a tree written by hand drives the scripted world -------------------------------------------------------
def test_a_hand_written_tree_drives_to_the_goal_and_recovers():
    cfg = Config()
    robot, bb = lab_world(cfg, person=False)
    goal = np.array([2.0, 1.0, 0.5])
    bb[Keys.NAV_GOAL] = goal
    robot.script_failure("navigate", "no_progress", count=1, after=0.3)
    root = load_tree(DATA / "drive_and_look.xml", config=cfg)
    events: list[str] = []
    result = MissionRunner(root, robot, cfg, bb, on_event=events.append).run(60.0)
    assert result.status == "success", result
    assert np.hypot(*(robot.pose[:2] - goal[:2])) <= cfg.nav.goal_tolerance + 1e-9
    assert len(robot.navigations) == 2, "the failed drive was retried after the recovery"
    assert any("no_progress" in e for e in events)
    np.testing.assert_allclose(robot.looked_at[-1], [2.0, 1.0, 0.4])
    assert result.sim_time >= 0.3 + 0.5 + 0.5, "recovery wait (the SubTree's literal) and the pause ran"


# ---- the palette ------------------------------------------------------------------------------------------
def test_every_leaf_of_behaviors_is_registered_with_its_constructor():
    registered = {m.id for m in leaf_models()}
    for module in _behavior_modules():
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if (cls.__module__ == module.__name__ and issubclass(cls, RobotBehaviour)
                    and cls not in (RobotBehaviour, ActionLeaf)):
                assert cls.__name__ in registered, f"{cls.__name__} declares no ports"
    for model in leaf_models():
        assert all(p.description for p in model.ports), model.id


def _behavior_modules():
    return [importlib.import_module(f"anticipate.behaviors.{i.name}")
            for i in pkgutil.iter_modules(anticipate.behaviors.__path__)]


def test_tree_nodes_exports_a_tree_nodes_model_of_every_leaf(tmp_path):
    out = tmp_path / "nodes.xml"
    assert main(["tree", "nodes", "--out", str(out)]) == 0
    assert out.read_text() == palette_to_xml()
    models = ET.parse(out).getroot().find("TreeNodesModel")
    assert models is not None
    exported = {m.get("ID"): m for m in models}
    for model in PALETTE:
        if model.builtin:
            assert model.id not in exported
            continue
        element = exported[model.id]
        assert element.tag == model.kind
        ports = {p.get("name"): p for p in element}
        assert list(ports) == [p.name for p in model.ports]
        for port in model.ports:
            assert ports[port.name].tag == f"{port.direction}_port"
            assert ports[port.name].text.startswith(port.description)
            assert ("default" in ports[port.name].attrib) == (not port.required and port.default is not None)
    assert exported["NavigateTo"].find("input_port[@name='tolerance']").get("unit") == "m"
    assert exported["Wait"].find("input_port[@name='duration']").get("type") == "float"
    assert {m.id for m in leaf_models()} <= set(exported)


def test_docs_list_the_generated_palette():
    doc = DOCS.read_text()
    assert palette_markdown() in doc, "regenerate with: anticipate tree nodes --format md"
    assert doc.count(BEGIN) == 1 and doc.count(END) == 1
    for model in PALETTE:
        assert f"`{model.id}`" in doc
