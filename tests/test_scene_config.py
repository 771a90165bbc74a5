"""Scene model types and the typed config with YAML overrides."""

import math

import numpy as np
import pytest

from anticipate.config import Config, ConfigError, apply_overrides, config_to_dict, load_config
from anticipate.scene import (
    NUM_KEYPOINTS,
    Area,
    Layout,
    ObjectClass,
    Person,
    SceneModel,
    SceneObject,
    Slot,
    StaticMap,
)


def test_table_yaw_folded_chair_not():
    t = SceneObject("table_1", "table", [1.0, 2.0, math.pi + 0.2], (1.6, 0.8, 0.75))
    c = SceneObject("chair_1", ObjectClass.CHAIR, [1.0, 2.0, math.pi + 0.2], (0.5, 0.5, 0.9))
    assert t.pose[2] == pytest.approx(0.2)
    assert c.pose[2] == pytest.approx(math.pi + 0.2)
    assert ObjectClass.TABLE.yaw_symmetry == 2 and ObjectClass.CHAIR.yaw_symmetry == 1


def test_person_root_and_valid_count():
    kp = np.zeros((NUM_KEYPOINTS, 3))
    kp[11] = [1.0, 0.0, 1.0]
    kp[12] = [1.0, 0.4, 1.0]
    kp[0] = np.nan
    p = Person(3, kp, np.zeros(3), 0.0)
    assert np.allclose(p.root, [1.0, 0.2, 1.0])
    assert p.num_valid_keypoints == NUM_KEYPOINTS - 1
    kp[11] = np.nan
    assert np.all(np.isfinite(Person(3, kp, np.zeros(3), 0.0).root))


def test_layout_remove_and_class_filter():
    layout = Layout([Slot("T1", ObjectClass.TABLE, 0, 0, 0), Slot("C1", ObjectClass.CHAIR, 1, 0, 0)])
    assert [s.slot_id for s in layout.of_class("table")] == ["T1"]
    copy = layout.copy()
    assert layout.remove("T1").slot_id == "T1"
    assert len(layout) == 1 and len(copy) == 2
    with pytest.raises(KeyError):
        layout.remove("T1")


def test_area_contains_and_centre():
    a = Area("table_pickup", ((0, 0), (4, 0), (4, 2), (0, 2)))
    assert a.contains((1, 1)) and not a.contains((5, 1))
    assert np.allclose(a.centre, [2, 1])


def test_static_map_cells():
    occ = np.zeros((20, 40), dtype=bool)
    occ[5, 10] = True
    m = StaticMap(occ, 0.1, (-1.0, -1.0))
    assert m.is_occupied(m.cell_to_world((5, 10)))
    assert not m.is_occupied((0.5, 0.5))
    assert m.is_occupied((100.0, 0.0))
    assert m.extent == pytest.approx((-1.0, 3.0, -1.0, 1.0))


def test_scene_model_queries():
    objs = [SceneObject("table_1", "table", [0, 0, 0], (1.6, 0.8, 0.75)),
            SceneObject("chair_1", "chair", [1, 0, 0], (0.5, 0.5, 0.9))]
    m = SceneModel(stamp=1.0, objects=objs)
    assert m.object("chair_1").cls is ObjectClass.CHAIR
    assert m.object("nope") is None
    assert len(m.objects_of_class("table")) == 1


def test_config_paper_defaults():
    cfg = Config()
    assert cfg.alg1.t_pred == 2.0 and cfg.alg1.t_step == 0.25
    assert cfg.alg1.max_range == 6.0 and cfg.alg1.safety_margin == 0.3
    assert cfg.carry.tau_direct == 1.0
    assert cfg.robot.radius == 0.27 and cfg.robot.max_lin == 1.0 and cfg.robot.max_rot == 1.0
    assert cfg.safety.stale_state_timeout == 0.5


def test_config_yaml_override(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("alg1:\n  t_pred: 3\n  covariance_inflation: true\ncarry:\n  k_a_lin: 0.5\n")
    cfg = load_config(f)
    assert cfg.alg1.t_pred == 3.0 and isinstance(cfg.alg1.t_pred, float)
    assert cfg.alg1.covariance_inflation is True
    assert cfg.carry.k_a_lin == 0.5
    assert Config().alg1.t_pred == 2.0
    assert config_to_dict(cfg)["alg1"]["t_pred"] == 3.0


@pytest.mark.parametrize("text, problem", [
    ("alg1:\n  t_prd: 3\n", "alg1.t_prd: unknown key (known: "),
    ("nav2:\n  x: 1\n", "nav2: unknown key (known: alg1, baseline, carry, "),
    ("alg1:\n  t_pred: fast\n", "alg1.t_pred: expected a number, got the string 'fast'"),
    ("alg1:\n  t_pred: .nan\n", "alg1.t_pred: must be a finite number, got nan"),
    ("alg1:\n  t_pred: 100\n", "alg1.t_pred: must be between 0.1 and 10 s, got 100"),
    ("alg1:\n  inflation_samples: 2.5\n", "alg1.inflation_samples: expected an integer, got 2.5 (float)"),
    ("alg1:\n  covariance_inflation: 1\n", "alg1.covariance_inflation: expected true or false, got 1 (int)"),
    ("alg1: 3\n", "alg1: expected a mapping, got 3 (int)"),
    ("alg1: [\n", "line 2, column 1: not valid YAML: expected the node content, but found '<stream end>'"),
    ("- 1\n", "top level: expected a mapping, got a list of 1"),
    ("nav:\n  costmap_resolution: 0\n", "nav.costmap_resolution: must be between 0.01 and 1 m, got 0"),
])
def test_config_errors_name_file_and_key(tmp_path, text, problem):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(f)
    assert str(err.value).startswith(f"{f}: {problem}"), str(err.value)
    assert "\n" not in str(err.value)


def test_empty_config_file_is_the_defaults(tmp_path):
    f = tmp_path / "empty.yaml"
    f.write_text("# nothing\n")
    assert load_config(f) == Config()


def test_table_facts_come_from_the_furniture():
    from anticipate.furniture import TABLE_SIZE

    cfg = Config()
    assert cfg.carry.table_length == TABLE_SIZE[0]
    assert (cfg.perception.table_length, cfg.perception.table_width, cfg.perception.table_height) == TABLE_SIZE
    assert not hasattr(cfg.carry, "table_mass")


def test_config_missing_file(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_config(tmp_path / "missing.yaml")
    assert str(err.value) == f"{tmp_path / 'missing.yaml'}: cannot read: no such file"


def test_apply_overrides_rejects_unknown():
    with pytest.raises(ConfigError, match="overrides: pickup.delta: unknown key"):
        apply_overrides(Config(), {"pickup": {"delta": 1}})
    base = apply_overrides(Config(), {"pickup": {"tau_p": 2.0}})
    assert apply_overrides(base, {"alg1": {"t_pred": 3.0}}).pickup.tau_p == 2.0  # a base is overridden


def test_area_centre_is_cached_and_a_copy():
    a = Area("x", ((0, 0), (2, 0), (2, 1), (0, 1)))
    c = a.centre
    c[:] = 99.0                                   # the caller's copy: the area is unchanged
    assert np.allclose(a.centre, [1.0, 0.5])
    assert a == Area("x", ((0, 0), (2, 0), (2, 1), (0, 1)))   # equality and hash: fields only
    assert hash(a) == hash(Area("x", ((0, 0), (2, 0), (2, 1), (0, 1))))
