"""Property: a malformed scenario, config or tree file never raises anything but the project's error.

Every input a user gives is read by one of the loaders below, and whatever it holds the loader
returns a usable value or raises the project's own error (a :class:`~anticipate.errors.UserError`
subclass) with ONE line that starts with the file: ``<file>: <dotted.key>: <problem>`` for a
scenario (:class:`~anticipate.scenario.ScenarioError`) or a config
(:class:`~anticipate.config.ConfigError`), ``<file>:<line>: <problem>`` for a tree file
(:class:`~anticipate.trees.xml_parse.TreeFileError`). Never a KeyError, TypeError, ValueError,
AttributeError, IndexError, RecursionError, ZeroDivisionError or any other exception.

The documents start from the built-in scenarios, the default config and the built-in tree files
and are mutated at random depths (keys deleted or added, values of the wrong type, NaN, infinities,
huge and negative numbers, lists emptied, cut short or grown, items duplicated (ids twice), unicode
and control characters, deep nesting, degenerate and self-crossing polygons, poses moved anywhere
in or out of the room), plus random YAML and XML text.

Budget: ``max_examples`` below keep this module near 20 s on a loaded 2-core machine (a scenario
check costs ~2 ms, a file ~3 ms, a tree file ~15 ms); derandomized, so every run tries the same
documents.
"""

from __future__ import annotations

import copy
import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from anticipate.config import Config, ConfigError, apply_overrides, config_to_dict, load_config
from anticipate.errors import UserError
from anticipate.scenario import (
    BUILTIN_SCENARIOS,
    ScenarioError,
    builtin_scenario_path,
    load_layout_file,
    load_scenario,
    scenario_from_dict,
)
from anticipate.scenario_specs import Scenario
from anticipate.trees.builtin import TREE_DIR, mission_tree
from anticipate.trees.palette import PALETTE
from anticipate.trees.xml_parse import TreeFileError

SCENARIOS = {name: yaml.safe_load(builtin_scenario_path(name).read_text()) for name in BUILTIN_SCENARIOS}
TREE_TEXTS = {path.name: path.read_text() for path in sorted(TREE_DIR.glob("*.xml"))}

def _examples(n: int) -> settings:
    """The settings of every test here, with ``n`` examples (derandomized, no deadline: a loaded
    machine is slow, not wrong; large generated documents are what these tests are for)."""
    return settings(derandomize=True, deadline=None, database=None, max_examples=n,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# ---- values and mutations of a parsed document --------------------------------------------------

_ODD_TEXT = ["", " ", "a\nb", "\n", "\x00", "\u202e", "\U0001f642", "table", "chair", "co-carrier", "scripted",
             "hsr", "tiago", "subject_1", "fill_order", "nan", ".inf", "1e999"]
_ODD_NUMBERS = [0, -1, 1, 2**64, -(2**70), 10**400, 1e308, -1e308, 5e-324, math.nan, math.inf, -math.inf, 0.5, 1e-9]
_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), st.sampled_from(_ODD_NUMBERS),
                     st.sampled_from(_ODD_TEXT), st.text(max_size=6))
_POLYGONS = st.lists(st.tuples(st.integers(-3, 12), st.integers(-3, 12)).map(list), max_size=6)
"""0-6 vertices on a small grid: fewer than 3, collinear, repeated and self-crossing ones too."""
_VALUES = st.one_of(
    _SCALARS, _POLYGONS, st.just([]), st.just({}),
    st.recursive(_SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                   st.dictionaries(st.one_of(st.text(max_size=4), st.integers()),
                                                                   inner, max_size=3)), max_leaves=8))
_KEYS = ["pose", "size", "params", "waypoints", "subject", "segment", "class", "id", "name", "start", "xy", "speed",
         "loop", "role", "thickness", "walls", "table_pickup", "fov", "width", "look_at", "a\nb", "", 3, None]
_KINDS = ["delete", "replace", "number", "number", "polygon", "add_key", "duplicate", "truncate", "append",
          "wrap", "nest"]
_MUTATION = st.tuples(st.integers(0, 2**20), st.sampled_from(_KINDS), _VALUES, st.integers(0, 2**20))
"""``(which node, what to do, a value, a second choice)``: one mutation of a document."""


def _paths(doc: Any, path: tuple = ()) -> list[tuple]:
    """The path of every node of a parsed document, the top first."""
    out = [path]
    if isinstance(doc, dict):
        for key, value in doc.items():
            out += _paths(value, (*path, key))
    elif isinstance(doc, list):
        for i, value in enumerate(doc):
            out += _paths(value, (*path, i))
    return out


def _moved(number: float, pick: int) -> Any:
    """Another number instead of ``number``: anywhere within +-60 m of the origin (in or out of
    the room), a little off, negated, a million times larger, or an odd one."""
    shift = pick % 12001 / 100.0 - 60.0
    try:
        return [shift, number + shift / 100.0, -number, number * 10**6, number + 1e-9,
                _ODD_NUMBERS[pick // 6 % len(_ODD_NUMBERS)]][pick % 6]
    except OverflowError:  # an integer beyond a float's range
        return shift


def _mutated(doc: Any, mutations: list[tuple]) -> Any:
    """A copy of ``doc`` with the mutations applied in turn."""
    doc = copy.deepcopy(doc)
    for which, kind, value, pick in mutations:
        value = copy.deepcopy(value)
        paths = _paths(doc)
        path = paths[which % len(paths)]
        if not path:  # the top level: replaced, or a key added
            if kind == "replace":
                doc = value
            elif kind == "add_key" and isinstance(doc, dict):
                doc[_KEYS[pick % len(_KEYS)]] = value
            continue
        parent = doc
        for part in path[:-1]:
            parent = parent[part]
        key = path[-1]
        node = parent[key]
        number = isinstance(node, (int, float)) and not isinstance(node, bool)
        if kind == "delete":
            del parent[key]
        elif kind == "replace":
            parent[key] = value
        elif kind == "number" and number:
            parent[key] = _moved(node, pick)
        elif kind == "polygon":
            parent[key] = [[pick % 7 - 1.0, pick // 7 % 5 - 1.0] for _ in range(pick % 4)] \
                if pick % 2 else [[0, 0], [4, 4], [4, 0], [0, 4]]  # a line, a point, nothing, a bow tie
        elif kind == "add_key" and isinstance(node, dict):
            node[_KEYS[pick % len(_KEYS)]] = value
        elif kind == "duplicate" and isinstance(parent, list):
            parent.append(copy.deepcopy(node))
        elif kind == "truncate" and isinstance(node, list):
            parent[key] = node[: pick % (len(node) + 1)]
        elif kind == "append" and isinstance(node, list):
            node.append(value)
        elif kind == "wrap":
            parent[key] = [node] if pick % 2 else {"value": node}
        elif kind == "nest":
            for _ in range(pick % 40):
                node = [node]
            parent[key] = node
    return doc


def _one_line(err: UserError, start: str) -> str:
    """The error's text, checked: one line that starts with ``start`` (the file)."""
    text = str(err)
    assert "\n" not in text and "\r" not in text, f"more than one line: {text!r}"
    assert text.startswith(start), f"does not start with {start!r}: {text!r}"
    return text


def _usable(scenario: Scenario) -> None:
    """What the commands call on a loaded scenario works."""
    scenario.layout()
    scenario.areas()
    bounds = scenario.bounds(1.0)
    assert all(math.isfinite(v) for v in bounds)


def _write_yaml(path: Path, doc: Any) -> None:
    text = yaml.safe_dump(doc, allow_unicode=True)
    path.write_bytes(text.encode("utf-8", "surrogatepass"))  # a lone surrogate: not UTF-8, the reader says so


# ---- scenarios ------------------------------------------------------------------------------------


@_examples(500)
@given(st.sampled_from(BUILTIN_SCENARIOS), st.lists(_MUTATION, min_size=1, max_size=4))
@example("carry", [(0, "add_key", 1, _KEYS.index("a\nb"))])  # an unknown key with a newline: one line still
@example("carry", [(_paths(SCENARIOS["carry"]).index(("seed",)), "number", None,  # seed: 10**400
                    6 * _ODD_NUMBERS.index(10**400) + 5)])
def test_mutated_scenario_mappings_load_or_raise_a_scenario_error(name, mutations):
    doc = _mutated(SCENARIOS[name], mutations)
    try:
        scenario = scenario_from_dict(doc, source="mutated.yaml")
    except ScenarioError as err:
        assert _one_line(err, "mutated.yaml: ").count(": ") >= 2  # file: key: problem
    else:
        _usable(scenario)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    """A directory for the files the properties write (module-wide: hypothesis runs a test many
    times within one call of a function-scoped fixture)."""
    return tmp_path_factory.mktemp("properties")


@_examples(100)
@given(st.sampled_from(BUILTIN_SCENARIOS), st.lists(_MUTATION, min_size=1, max_size=3))
def test_mutated_scenario_files_load_or_raise_a_scenario_error(scratch, name, mutations):
    path = scratch / "mutated_scenario.yaml"
    _write_yaml(path, _mutated(SCENARIOS[name], mutations))
    try:
        scenario = load_scenario(path)
    except ScenarioError as err:
        _one_line(err, f"{path}: ")
    else:
        _usable(scenario)


_YAML_TOKENS = st.sampled_from([
    "room:", "walls:", "robot:", "start:", "furniture:", "slots:", "people:", "params:", "alg1:", "nav:", "t_pred:",
    "- ", "  ", "\n", "\t", "[", "]", "{", "}", ",", ": ", "'", '"', "&a ", "*a", "<<: *a", "? ",
    "!!python/object:os.system", "!!binary ", "!!float ", "!!bool ", "!!timestamp ", "!!set ", ".nan", ".inf", "-.inf",
    "1e999", "1.0e+999", "0x1F", "~", "null", "true", "2001-12-14", "%YAML 1.2\n", "---\n", "...\n", "#", "|", ">",
    "@", "`", "\x00", "\x1f", "\ufeff", "\U0001f642", "[[0, 0], [1, 1]]", "[1, 2, 3]", "1" * 5000,
])


@_examples(200)
@given(st.one_of(st.lists(_YAML_TOKENS, max_size=40).map("".join), st.text(max_size=60),
                 st.integers(1, 40).map(lambda n: "a: " + "[" * n * 3 + "]" * n * 3),
                 st.integers(1, 40).map(lambda n: "".join(f"{'  ' * i}k{i}:\n" for i in range(n)))))
def test_random_yaml_text_loads_or_raises_the_loaders_error(scratch, text):
    path = scratch / "random.yaml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    for load, error in ((load_scenario, ScenarioError), (load_layout_file, ScenarioError), (load_config, ConfigError)):
        try:
            load(path)
        except error as err:
            _one_line(err, f"{path}: ")


# ---- config fragments -------------------------------------------------------------------------

CONFIG = config_to_dict(Config())


@_examples(300)
@given(st.lists(st.sampled_from(sorted(CONFIG)), min_size=1, max_size=2, unique=True),
       st.lists(_MUTATION, min_size=1, max_size=4), st.booleans())
def test_mutated_config_fragments_apply_or_raise_a_config_error(scratch, sections, mutations, from_file):
    """A fragment (one or two sections of the config, as a ``--config`` file or a scenario's
    overrides hold) mutated."""
    doc = _mutated({section: CONFIG[section] for section in sections}, mutations)
    if from_file:
        path = scratch / "mutated_config.yaml"
        _write_yaml(path, doc)
        source, load = str(path), lambda: load_config(path)
    else:
        source, load = "overrides", lambda: apply_overrides(Config(), doc, "overrides")
    try:
        config = load()
    except ConfigError as err:
        _one_line(err, f"{source}: ")
    else:
        config_to_dict(config)


# ---- tree files -----------------------------------------------------------------------------------

_PORT_TEXT = ["", "{", "}", "{}", "{=}", "{name}", "{goal}", "{/task/x}", "{@config.nav.goal_tolerance}",
              "{@config.nav.nope}", "{@config.nope.x}", "{@config.tree.tick_rate}", "{@config.robot.max_lin}",
              "{@config.nav.laser_beams}", "{@config.tree.task_attempts}", "{@config.}", "{@config}",
              "nan", "inf", "-1", "1e999", "0", "true", "2.5 s", "2.5 m", "99999999999999999999999", "table",
              "\U0001f642", "a\nb", "a;;b"]
_ATTRIBUTES = ["name", "ID", "num_retries", "duration", "goal_key", "tolerance", "hold", "path", "main_tree_to_execute",
               "BTCPP_format", "_autoremap", "_skipIf", "goal", "target", "cls", "arm", "key", "x"]
_TAGS = sorted(PALETTE.ids) + ["SubTree", "BehaviorTree", "Foo", "include", "root", "TreeNodesModel", "input_port",
                               "Action", "Decorator", "Control"]
_XML_KINDS = ["delete", "duplicate", "rename", "attribute", "attribute", "drop_attribute", "move", "include", "wrap",
              "main"]
_XML_MUTATION = st.tuples(st.sampled_from(_XML_KINDS), st.integers(0, 2**20), st.sampled_from(_PORT_TEXT),
                          st.sampled_from(_ATTRIBUTES), st.sampled_from(_TAGS))
_RAW = ["", "cut", "doctype", "entity", "deep", "junk"]


def _mutated_tree(text: str, mutations: list[tuple], raw: str) -> str:
    """The tree file ``text`` with its elements mutated (unknown nodes, bad ports and config
    references, missing or extra children, includes of missing or including files), then its
    text broken as ``raw`` says."""
    root = ET.fromstring(text)
    for kind, which, value, attribute, tag in mutations:
        elements = list(root.iter())
        element = elements[which % len(elements)]
        parent = next((p for p in root.iter() if element in list(p)), None)
        if kind == "delete" and parent is not None:
            parent.remove(element)
        elif kind == "duplicate" and parent is not None:
            parent.append(copy.deepcopy(element))
        elif kind == "rename":
            element.tag = tag
        elif kind == "attribute":
            element.set(attribute, value)
        elif kind == "drop_attribute" and element.attrib:
            element.attrib.pop(sorted(element.attrib)[which % len(element.attrib)])
        elif kind == "move" and parent is not None:
            parent.remove(element)
            others = list(root.iter())
            others[which // 7 % len(others)].append(element)
        elif kind == "include":
            targets = [*TREE_TEXTS, "missing.xml", "/", ".", "../outside.xml", "", "empty.xml"]
            root.insert(0, ET.Element("include", {"path": targets[which % len(targets)]}))
        elif kind == "wrap" and parent is not None:
            wrapper = ET.Element(tag)
            index = list(parent).index(element)
            parent.remove(element)
            wrapper.append(element)
            parent.insert(index, wrapper)
        elif kind == "main":
            root.set("main_tree_to_execute", ["Navigate", "Mission", "Foo", "", value][which % 5])
    out = ET.tostring(root, encoding="unicode")
    if raw == "cut":
        return out[: len(out) // 2]
    if raw == "doctype":
        return "<!DOCTYPE root [<!ENTITY a 'b'>]>" + out
    if raw == "entity":
        return out.replace(">", ">&a;", 2)
    if raw == "deep":
        return out.replace("<BehaviorTree", "<x>" * 70 + "<BehaviorTree", 1)
    if raw == "junk":
        return out.replace(">", "><<", 1)
    return out


@_examples(200)
@given(st.sampled_from(sorted(TREE_TEXTS)), st.lists(_XML_MUTATION, min_size=1, max_size=4),
       st.lists(st.tuples(st.sampled_from(sorted(TREE_TEXTS)), st.lists(_XML_MUTATION, min_size=1, max_size=2)),
                max_size=2),
       st.sampled_from(_RAW))
def test_mutated_tree_files_load_or_raise_a_tree_file_error(scratch, name, mutations, included, raw):
    """As ``--tree FILE`` loads them (:func:`~anticipate.trees.builtin.mission_tree`), with the
    files it includes (mutated too) beside it."""
    folder = scratch / "trees"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    for file, text in TREE_TEXTS.items():
        (folder / file).write_text(text)
    (folder / "empty.xml").write_text("")
    for file, more in included:
        if file != name:
            (folder / file).write_text(_mutated_tree(TREE_TEXTS[file], more, ""))
    (folder / name).write_text(_mutated_tree(TREE_TEXTS[name], mutations, raw))
    try:
        root = mission_tree(Config(), tree=folder / name)
    except TreeFileError as err:
        _one_line(err, str(folder))  # the file, or a file it includes, and the problem's line
    else:
        assert list(root.iterate())
