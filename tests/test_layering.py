"""The import rules of docs/architecture.md, checked on the source: data flows one way.

Every ``import`` and ``from ... import`` of every module (at any depth, local imports too) is
read with :mod:`ast` and resolved to the folder it names; a rule lists what a folder must never
import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# import name of a project module -> its folder (setup.py maps the folders so)
FOLDERS = ("robot", "perception", "control", "behaviors", "trees", "sim", "app", "experiments", "testing")

ABOVE_CONTROL = ("anticipate.behaviors", "anticipate.trees", "anticipate.sim", "anticipate.app",
                 "anticipate.experiments", "anticipate.testing", "anticipate.robot.ros2")
MIDDLEWARE = ("pybullet", "pybullet_data", "rclpy")

FORBIDDEN: dict[str, tuple[str, ...]] = {
    # the ground floor: nothing above it but the robot's facts
    "anticipate": ("anticipate.perception", "anticipate.control", "anticipate.robot.interface",
                   "anticipate.robot.ros2", *ABOVE_CONTROL, *MIDDLEWARE),
    "robot/interface.py": ("anticipate.perception", "anticipate.control", *ABOVE_CONTROL, *MIDDLEWARE),
    "robot/model.py": ("anticipate.perception", "anticipate.control", *ABOVE_CONTROL, *MIDDLEWARE),
    "robot/models": ("anticipate.perception", "anticipate.control", *ABOVE_CONTROL, *MIDDLEWARE),
    "robot/separation.py": ("anticipate.perception", "anticipate.control", *ABOVE_CONTROL, *MIDDLEWARE),
    "robot/ros2": ("anticipate.sim", "anticipate.behaviors", "anticipate.trees", "anticipate.app",
                   "anticipate.experiments", "anticipate.testing", "pybullet"),
    "perception": ("anticipate.control", *ABOVE_CONTROL, *MIDDLEWARE),
    "control": ABOVE_CONTROL + MIDDLEWARE,
    "behaviors": ("anticipate.trees", "anticipate.sim", "anticipate.app", "anticipate.experiments",
                  "anticipate.testing", "anticipate.robot.ros2", *MIDDLEWARE),
    "trees": ("anticipate.sim", "anticipate.app", "anticipate.experiments", "anticipate.testing",
              "anticipate.robot.ros2", *MIDDLEWARE),
    "sim": ("anticipate.app", "anticipate.experiments", "anticipate.testing"),
}


def _modules(where: str) -> list[Path]:
    path = ROOT / where
    if path.is_file():
        return [path]
    files = sorted(path.rglob("*.py"))
    if where == "anticipate":  # the ground floor is the folder's own files, not the mapped ones
        files = [f for f in files if f.parent == path]
    return files


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _violates(name: str, forbidden: tuple[str, ...]) -> bool:
    return any(name == f or name.startswith(f + ".") for f in forbidden)


@pytest.mark.parametrize("where", sorted(FORBIDDEN))
def test_no_module_imports_against_the_flow(where):
    found = []
    for path in _modules(where):
        for name in sorted(_imports(path)):
            if _violates(name, FORBIDDEN[where]):
                found.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not found, "\n".join(found)


def test_the_rules_see_the_imports():
    """The reader finds a forbidden import where there is one (the rules cannot pass vacuously)."""
    names = _imports(ROOT / "sim" / "lab.py")
    assert any(n.startswith("anticipate.control") for n in names)
    assert _violates("anticipate.sim.world", FORBIDDEN["behaviors"])
    assert not _violates("anticipate.simulation", ("anticipate.sim",))
    assert all((ROOT / f).is_dir() for f in FOLDERS)
