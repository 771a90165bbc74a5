"""The robot models' facts (robot/model.py) agree with the URDFs they describe."""

import xml.etree.ElementTree as ET

import pytest

from anticipate.robot.model import (
    ARM_JOINT_MIRRORED,
    HOME_JOINTS,
    PREGRASP_JOINTS,
    ROBOT_MODELS,
    arm_targets,
    mirror_for_left,
)


@pytest.mark.parametrize("name", sorted(ROBOT_MODELS))
def test_footprint_radius_and_arms_are_the_urdfs(name):
    model = ROBOT_MODELS[name]
    root = ET.parse(model.urdf).getroot()
    base = root.find("link[@name='base_link']")
    radii = {float(c.get("radius")) for c in base.iterfind("collision/geometry/cylinder")}
    assert radii == {model.footprint_radius}
    joints = {j.get("name"): j for j in root.iter("joint")}
    for arm in model.arms:
        arm_joints = [n for n in joints if n.startswith(f"arm_{arm}_") and joints[n].get("type") == "revolute"]
        assert len(arm_joints) == len(model.home[arm])
        for n, q in zip(sorted(arm_joints), model.home[arm], strict=True):
            limit = joints[n].find("limit")
            assert float(limit.get("lower")) <= q <= float(limit.get("upper")), n


def test_left_arm_mirrors_the_right_about_the_sagittal_plane():
    q = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
    left = mirror_for_left(q)
    assert left == tuple(-v if flip else v for v, flip in zip(q, ARM_JOINT_MIRRORED, strict=True))
    assert mirror_for_left(left) == q
    targets = arm_targets(("left", "right"), HOME_JOINTS)
    assert targets["right"] == list(HOME_JOINTS)
    assert targets["left"] == list(mirror_for_left(HOME_JOINTS))
    assert set(PREGRASP_JOINTS) == {"table", "chair"}
    # the TIAGo++'s stored left home is the mirror of its right home
    tiago = ROBOT_MODELS["tiago"]
    assert tiago.home["left"] == pytest.approx(mirror_for_left(tiago.home["right"]))
