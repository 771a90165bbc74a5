"""The one validator: every numeric field bounded, and each kind of bad input gives its one line."""

from __future__ import annotations

import dataclasses
import math
import os
import typing
from dataclasses import dataclass
from pathlib import Path
from types import UnionType
from typing import Any, Union, get_args, get_origin

import pytest
import yaml

from anticipate.cocarrier_params import CoCarrierParams
from anticipate.config import Config, apply_overrides, load_config
from anticipate.errors import UserError, ValidationError
from anticipate.robot.ros2.config import Ros2Config, load_ros2_config
from anticipate.scenario import LayoutFile, ScenarioError, ScenarioFile, builtin_scenario_path, load_scenario
from anticipate.testing.tree_script import TreeScript
from anticipate.validation import Rule, bounded, check_number, field_types, from_mapping, rule_of, vector
from anticipate.yaml_reader import MAX_DEPTH, MAX_FILE_BYTES, load_yaml_mapping

VALIDATED = [Config, Ros2Config, CoCarrierParams, ScenarioFile, LayoutFile, TreeScript]
"""Every dataclass the validator builds from a file (nested ones are walked from these)."""


# ---- every numeric field has finite bounds that hold its default -------------------------------


def _strip_optional(hint: Any) -> Any:
    if get_origin(hint) in (Union, UnionType):
        (inner,) = [a for a in get_args(hint) if a is not type(None)]
        return inner
    return hint


def _problems(cls: type, seen: set[type] | None = None, prefix: str = "") -> tuple[list[str], int]:
    """``(problems, numeric fields checked)`` of ``cls`` and the dataclasses it holds."""
    seen = set() if seen is None else seen
    if cls in seen:
        return [], 0
    seen.add(cls)
    problems: list[str] = []
    count = 0
    hints = field_types(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        rule = rule_of(f) or Rule()
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        p, n = _check(hints[f.name], rule, default, f"{prefix}{cls.__name__}.{f.name}", seen)
        problems += p
        count += n
    return problems, count


def _check(hint: Any, rule: Rule, default: Any, where: str, seen: set[type]) -> tuple[list[str], int]:
    hint = _strip_optional(hint)
    origin, args = get_origin(hint), get_args(hint)
    if hint is bool or hint is str:
        return [], 0
    if hint is Any:  # data passed through untouched (a blackboard value): the reader bounds its size
        return [], 0
    if hint is int or hint is float:
        if rule.low is None or rule.high is None or not (math.isfinite(rule.low) and math.isfinite(rule.high)):
            return [f"{where}: no finite bounds"], 1
        if rule.low > rule.high:
            return [f"{where}: low {rule.low} > high {rule.high}"], 1
        if default is not dataclasses.MISSING and default is not None and not rule.low <= default <= rule.high:
            return [f"{where}: default {default} outside [{rule.low}, {rule.high}]"], 1
        return [], 1
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _problems(hint, seen, "")
    if origin in (tuple, list, dict):
        fixed = origin is tuple and not (len(args) == 2 and args[1] is Ellipsis)
        problems: list[str] = []
        if not fixed and rule.length is None and rule.max_items is None:
            problems.append(f"{where}: no bound on the number of items")
        item_hints = args if fixed else (args[-1] if origin is dict else args[0],)
        item_rule = rule.item or Rule(low=rule.low, high=rule.high, unit=rule.unit, options=rule.options)
        defaults: list[Any]
        if default is dataclasses.MISSING or default is None:
            defaults = []
        else:
            defaults = list(default.values()) if isinstance(default, dict) else list(default)
        count = 0
        for k, item_hint in enumerate(item_hints):
            item_defaults = defaults[k:k + 1] if fixed else defaults
            for d in item_defaults or [dataclasses.MISSING]:
                p, n = _check(item_hint, item_rule, d, f"{where}[{k}]", seen)
                problems += p
                count = max(count, n)
        return problems, count
    return [f"{where}: unsupported type {hint!r}"], 0


def test_every_numeric_field_has_finite_bounds_holding_its_default():
    problems, count = [], 0
    for cls in VALIDATED:
        p, n = _problems(cls)
        problems += p
        count += n
    assert not problems, "\n".join(problems)
    assert count > 250  # the walk reached the numbers of every section


@dataclass
class Inner:
    ok: float = bounded(1.0, 0.0, 2.0)
    loose: float = 3.0
    wrong: int = bounded(5, 0, 4)


@dataclass
class Outer:
    inner: Inner = dataclasses.field(default_factory=Inner)
    pose: tuple[float, float] = vector((0.0, 9.0), -1.0, 1.0, what="numbers")
    names: list[str] = dataclasses.field(default_factory=list)


def test_the_walk_finds_a_missing_or_violated_bound():
    problems, count = _problems(Outer)
    assert problems == ["Inner.loose: no finite bounds", "Inner.wrong: default 5 outside [0, 4]",
                        "Outer.pose[1]: default 9.0 outside [-1.0, 1.0]",
                        "Outer.names: no bound on the number of items"]
    assert count == 4


def test_defaults_and_built_in_files_validate():
    for cls in (Config, Ros2Config, CoCarrierParams):
        assert from_mapping(cls, {}, source="x", error=ValidationError) == cls()
    for name in ("lab", "corner", "carry"):
        assert load_scenario(builtin_scenario_path(name)).name == name


# ---- each kind of bad input: the exact one-line message -------------------------------------


def _write(tmp_path: Path, text: str, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _message(fn: typing.Callable[[], object]) -> str:
    with pytest.raises(ValidationError) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_unknown_key(tmp_path):
    path = _write(tmp_path, "tree:\n  tick_rte: 10\n")
    known = ", ".join(sorted(f.name for f in dataclasses.fields(Config().tree)))
    assert _message(lambda: load_config(path)) == f"{path}: tree.tick_rte: unknown key (known: {known})"


def test_wrong_type(tmp_path):
    path = _write(tmp_path, "tree:\n  tick_rate: fast\n")
    assert _message(lambda: load_config(path)) == f"{path}: tree.tick_rate: expected a number, got the string 'fast'"


def test_out_of_bounds(tmp_path):
    path = _write(tmp_path, "nav:\n  costmap_resolution: 0\n")
    assert _message(lambda: load_config(path)) == \
        f"{path}: nav.costmap_resolution: must be between 0.01 and 1 m, got 0"
    assert _message(lambda: apply_overrides(Config(), {"nav": {"costmap_size": 30.0, "costmap_resolution": 0.01}})) \
        == "overrides: nav.costmap_resolution: a 30 m cost map at 0.01 m has 3000 cells per side (at most 1000)"


def test_not_finite(tmp_path):
    path = _write(tmp_path, "alg1:\n  t_pred: .inf\n")
    assert _message(lambda: load_config(path)) == f"{path}: alg1.t_pred: must be a finite number, got inf"


def test_wrong_length(tmp_path):
    text = builtin_scenario_path("lab").read_text()
    data = yaml.safe_load(text)
    data["furniture"][2]["pose"] = data["furniture"][2]["pose"][:2]
    path = _write(tmp_path, yaml.safe_dump(data), "lab.yaml")
    assert _message(lambda: load_scenario(path)) == \
        f"{path}: furniture[2].pose: expected 3 numbers [x, y, theta], got 2"
    ros = _write(tmp_path, "head:\n  pan_origin: [0.1, 0.2]\n", "ros.yaml")
    assert _message(lambda: load_ros2_config(ros)) == f"{ros}: head.pan_origin: expected 3 numbers [x, y, z], got 2"


def test_nesting_depth_stops_before_the_recursion_limit(tmp_path):
    n = 5000
    path = _write(tmp_path, "room: " + "[" * n + "]" * n + "\n", "deep.yaml")
    column = len("room: ") + MAX_DEPTH  # the root mapping is level 1, the 16th "[" level 17
    expected = f"{path}: line 1, column {column}: nested more than {MAX_DEPTH} levels deep"
    assert _message(lambda: load_scenario(path)) == expected
    assert isinstance(pytest.raises(ScenarioError, load_scenario, path).value, UserError)
    block = _write(tmp_path, "".join("  " * i + "k:\n" for i in range(500)), "deep_config.yaml")
    assert _message(lambda: load_config(block)) == f"{block}: line 17, column 33: nested more than 16 levels deep"
    ok = "a: " + "[" * (MAX_DEPTH - 1) + "1" + "]" * (MAX_DEPTH - 1) + "\n"
    assert load_yaml_mapping(_write(tmp_path, ok, "ok.yaml"), error=ValidationError)["a"]


def test_file_size(tmp_path):
    path = _write(tmp_path, "# " + "x" * MAX_FILE_BYTES + "\n", "big.yaml")
    assert _message(lambda: load_scenario(path)) == f"{path}: too large: more than {MAX_FILE_BYTES} bytes"

    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # reading it would block until a writer came: refused before it is opened
    assert _message(lambda: load_scenario(fifo)) == f"{fifo}: cannot read: not a regular file"


def test_camera_image_size(tmp_path):
    data = yaml.safe_load(builtin_scenario_path("carry").read_text())
    data["cameras"][0].update(width=100000, height=100000)
    path = _write(tmp_path, yaml.safe_dump(data), "carry.yaml")
    assert _message(lambda: load_scenario(path)) == \
        f"{path}: cameras[0].width: must be between 16 and 4096 px, got 100000"
    cfg = _write(tmp_path, "robot:\n  head_camera_width: 4096\n  head_camera_height: 4096\n", "cfg.yaml")
    assert _message(lambda: load_config(cfg)) == \
        f"{cfg}: robot.head_camera_width: an image of 4096 x 4096 pixels has more than 8294400 pixels"


def test_unreadable_and_invalid_yaml(tmp_path):
    missing = tmp_path / "missing.yaml"
    assert _message(lambda: load_ros2_config(missing)) == f"{missing}: cannot read: no such file"
    path = _write(tmp_path, "a: [1, 2\n")
    assert _message(lambda: load_config(path)).startswith(f"{path}: line 2, column 1: not valid YAML: ")
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"a: \xff\n")
    assert _message(lambda: load_config(binary)) == f"{binary}: cannot read: not UTF-8 text (byte 3)"


def test_command_line_numbers():
    assert check_number(1.0, 0.1, 10.0, where="--max-time", unit="s") == 1.0
    with pytest.raises(ValidationError, match=r"^--max-time: must be between 0.1 and 10 s, got 0$"):
        check_number(0.0, 0.1, 10.0, where="--max-time", unit="s")
    with pytest.raises(ValidationError, match=r"^--max-time: must be a finite number, got nan$"):
        check_number(float("nan"), 0.1, 10.0, where="--max-time")


# ---- every command validates before it runs, one line and exit status 2 -------------------------


@pytest.mark.parametrize("command", [
    ["demo", "--out", "{out}"],
    ["tree", "show", "mission"],
    ["bench", "carry", "--out", "{out}/b.json"],
    ["sim-bridge"],
    ["run", "--out", "{out}"],
])
def test_every_command_rejects_a_bad_config_file(tmp_path, capsys, command):
    from anticipate.app.cli import main

    bad = _write(tmp_path, "nav:\n  costmap_resolution: 0\n", "cfg.yaml")
    out = tmp_path / "out"
    argv = [a.replace("{out}", str(out)) for a in command] + ["--config", str(bad)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"anticipate {command[0]}: error: {bad}: nav.costmap_resolution: must be between 0.01 and 1 m, "
                   "got 0"]
    assert not out.exists()


@pytest.mark.parametrize("command", [
    ["demo", "--out", "{out}"],
    ["snapshot", "--out", "{out}"],
    ["sim-bridge"],
    ["bench", "carry", "--out", "{out}/b.json"],
    ["run", "--out", "{out}"],
])
def test_every_command_rejects_a_deep_scenario(tmp_path, capsys, command):
    from anticipate.app.cli import main

    deep = _write(tmp_path, "room: " + "[" * 5000 + "]" * 5000 + "\n", "deep.yaml")
    out = tmp_path / "out"
    argv = [a.replace("{out}", str(out)) for a in command] + ["--scenario", str(deep)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"anticipate {command[0]}: error: {deep}: line 1, column 22: nested more than 16 levels deep"]
    assert not out.exists()


def test_demo_rejects_a_bad_time_limit_before_running(tmp_path, capsys):
    from anticipate.app.cli import main

    assert main(["demo", "--scenario", "carry", "--max-time", "0", "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.strip() == \
        "anticipate demo: error: --max-time: must be between 0.1 and 86400 s, got 0"
    assert not (tmp_path / "out").exists()
