"""Furniture models for the simulated lab: URDFs with primitive collisions and OBJ visual meshes.

Tables and chairs are multi-link URDFs generated at runtime into a cache directory (one file per
size, written atomically so that parallel processes can share it). Collisions are boxes only, so
stepping stays fast; visuals are OBJ meshes made with trimesh (a tabletop slab, round legs, a seat
and a backrest) so the furniture looks like furniture in the external and head cameras.

Frames: a table's base link is its tabletop; the link frame sits at the centre of the tabletop
slab, x along the table's length. A chair's base link is its seat, x pointing the way a seated
person faces, the backrest on the -x side. The tabletop being its own link lets the renderer's
segmentation isolate it from the legs.

:func:`table_mesh` gives perception the same geometry as one trimesh in the *object* frame
(origin on the floor below the table's centre, z up), for ICP.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import trimesh

from anticipate.furniture import CHAIR_SIZE, FURNITURE_MASS, TABLE_SIZE

__all__ = [
    "TABLE_TOP_THICKNESS",
    "TABLE_LEG_WIDTH",
    "TABLE_LEG_INSET",
    "CHAIR_SEAT_HEIGHT",
    "CHAIR_BACKREST_THICKNESS",
    "FURNITURE_FRICTION",
    "CHAIR_FRICTION",
    "FurnitureModel",
    "asset_dir",
    "table_mesh",
    "table_link_meshes",
    "chair_mesh",
    "chair_link_meshes",
    "table_urdf",
    "chair_urdf",
    "furniture_model",
]

TABLE_TOP_THICKNESS = 0.04
"""Thickness of the tabletop slab, m."""
TABLE_LEG_WIDTH = 0.05
"""Side of a table leg's square collision box, m."""
TABLE_LEG_INSET = 0.06
"""Distance from the tabletop's edges to the legs' centres, m."""
CHAIR_SEAT_THICKNESS = 0.04
"""Thickness of the chair's seat, m."""
CHAIR_SEAT_HEIGHT = 0.45
"""Height of the chair seat's top surface, m (the backrest reaches the chair's size height)."""
CHAIR_BACKREST_THICKNESS = 0.04
"""Thickness of the chair's backrest, m."""
CHAIR_LEG_WIDTH = 0.035
"""Side of a chair leg's square collision box, m."""
FURNITURE_FRICTION = 0.5
"""Lateral friction of furniture feet (with the floor's 1.0: mu = 0.5; a 15 kg table needs about
75 N to slide, more than a nudge and less than a determined pull)."""
CHAIR_FRICTION = 0.2
"""Lateral friction of chair feet (glides on a smooth floor: mu = 0.2). Held by the top of its
backrest, 0.9 m up, a chair whose feet grip harder than its footprint over that height allows
tips onto two legs: turned, it rolls over sideways; pulled backwards, it tips onto its rear legs
(the seat's centre lies 0.2 m ahead of them)."""

_TABLE_LEG_MASS_FRACTION = 0.06  # each of 4 legs
_CHAIR_BACK_MASS_FRACTION = 0.25
_CHAIR_LEG_MASS_FRACTION = 0.08  # each of 4 legs


@dataclass(frozen=True)
class FurnitureModel:
    """A generated furniture model.

    Attributes:
        urdf: Path of the URDF.
        base_height: Height of the base link's frame above the floor (spawn z).
        link_names: Link index -> link name (``-1`` is the base link).
    """

    urdf: Path
    base_height: float
    link_names: dict[int, str]


def asset_dir() -> Path:
    """Cache directory of generated URDF/OBJ files (``$ANTICIPATE_ASSET_DIR`` overrides it)."""
    env = os.environ.get("ANTICIPATE_ASSET_DIR")
    base = Path(env) if env else Path(tempfile.gettempdir()) / f"anticipate_assets_{os.getuid()}"
    base.mkdir(parents=True, exist_ok=True)
    return base


def _size_tag(size: Sequence[float]) -> str:
    return "_".join(f"{int(round(v * 1000)):d}" for v in size)


def _leg_positions(length: float, width: float, inset: float) -> np.ndarray:
    hx, hy = 0.5 * length - inset, 0.5 * width - inset
    return np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])


# ---- meshes ----------------------------------------------------------------------------------


def table_link_meshes(size: Sequence[float] = TABLE_SIZE) -> dict[str, trimesh.Trimesh]:
    """Visual meshes per link, each in its own link frame: ``top`` and ``leg`` (one leg)."""
    length, width, height = (float(v) for v in size)
    top = trimesh.creation.box(extents=(length, width, TABLE_TOP_THICKNESS))
    leg_len = height - TABLE_TOP_THICKNESS
    leg = trimesh.creation.cylinder(radius=0.5 * TABLE_LEG_WIDTH * 0.9, height=leg_len, sections=12)
    return {"top": top, "leg": leg}


def table_mesh(size: Sequence[float] = TABLE_SIZE) -> trimesh.Trimesh:
    """The table (tabletop + 4 legs) as one mesh in the object frame.

    The origin is on the floor below the tabletop's centre, x along the table's length, z up: the
    frame of a :class:`~anticipate.scene.SceneObject` pose lifted to 3D. Perception uses it for
    ICP against a table's instance point cloud.

    Args:
        size: ``(length, width, height)`` in metres.
    """
    length, width, height = (float(v) for v in size)
    parts = table_link_meshes(size)
    top = parts["top"].copy()
    top.apply_translation((0.0, 0.0, height - 0.5 * TABLE_TOP_THICKNESS))
    meshes = [top]
    leg_len = height - TABLE_TOP_THICKNESS
    for x, y in _leg_positions(length, width, TABLE_LEG_INSET):
        leg = parts["leg"].copy()
        leg.apply_translation((x, y, 0.5 * leg_len))
        meshes.append(leg)
    return cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))


def chair_link_meshes(size: Sequence[float] = CHAIR_SIZE) -> dict[str, trimesh.Trimesh]:
    """Visual meshes per link in their link frames: ``seat``, ``leg`` and ``back``."""
    length, width, height = (float(v) for v in size)
    seat = trimesh.creation.box(extents=(length, width, CHAIR_SEAT_THICKNESS))
    leg_len = CHAIR_SEAT_HEIGHT - CHAIR_SEAT_THICKNESS
    leg = trimesh.creation.cylinder(radius=0.5 * CHAIR_LEG_WIDTH, height=leg_len, sections=10)
    back_h = height - CHAIR_SEAT_HEIGHT
    panel = trimesh.creation.box(extents=(CHAIR_BACKREST_THICKNESS, width, 0.55 * back_h))
    panel.apply_translation((0.0, 0.0, 0.225 * back_h))
    posts = []
    for y in (0.5 * width - 0.025, -0.5 * width + 0.025):
        post = trimesh.creation.box(extents=(CHAIR_BACKREST_THICKNESS, 0.035, back_h))
        post.apply_translation((0.0, y, 0.0))
        posts.append(post)
    back = trimesh.util.concatenate([panel] + posts)
    return {"seat": seat, "leg": leg, "back": back}


def chair_mesh(size: Sequence[float] = CHAIR_SIZE) -> trimesh.Trimesh:
    """The chair as one mesh in the object frame (origin on the floor below the seat's centre)."""
    length, width, height = (float(v) for v in size)
    parts = chair_link_meshes(size)
    seat = parts["seat"].copy()
    seat.apply_translation((0.0, 0.0, CHAIR_SEAT_HEIGHT - 0.5 * CHAIR_SEAT_THICKNESS))
    meshes = [seat]
    leg_len = CHAIR_SEAT_HEIGHT - CHAIR_SEAT_THICKNESS
    for x, y in _leg_positions(length, width, 0.04):
        leg = parts["leg"].copy()
        leg.apply_translation((x, y, 0.5 * leg_len))
        meshes.append(leg)
    back = parts["back"].copy()
    back_h = height - CHAIR_SEAT_HEIGHT
    back.apply_translation((-0.5 * length + 0.5 * CHAIR_BACKREST_THICKNESS, 0.0,
                            CHAIR_SEAT_HEIGHT + 0.5 * back_h))
    meshes.append(back)
    return cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))


# ---- URDF ------------------------------------------------------------------------------------


def _write_atomic(path: Path, text: str) -> None:
    if path.exists():
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _export_obj(mesh: trimesh.Trimesh, path: Path) -> None:
    if not path.exists():
        _write_atomic(path, trimesh.exchange.obj.export_obj(mesh, include_normals=True,
                                                            include_texture=False))


def _box_inertia(mass: float, ext: Sequence[float]) -> str:
    x, y, z = ext
    ixx = mass * (y * y + z * z) / 12.0
    iyy = mass * (x * x + z * z) / 12.0
    izz = mass * (x * x + y * y) / 12.0
    return f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'


def _link(name: str, mass: float, box: Sequence[float], mesh: str, rgba: str, visual_xyz: str = "0 0 0",
          collision_xyz: str = "0 0 0") -> str:
    ext = " ".join(f"{v:.5f}" for v in box)
    return f"""  <link name="{name}">
    <inertial><origin xyz="{collision_xyz}"/><mass value="{mass:.5g}"/>{_box_inertia(mass, box)}</inertial>
    <visual><origin xyz="{visual_xyz}"/><geometry><mesh filename="{mesh}"/></geometry>
      <material name="{name}_mat"><color rgba="{rgba}"/></material></visual>
    <collision><origin xyz="{collision_xyz}"/><geometry><box size="{ext}"/></geometry></collision>
  </link>
"""


def _fixed(name: str, parent: str, child: str, xyz: Sequence[float]) -> str:
    xyz_s = " ".join(f"{v:.5f}" for v in xyz)
    return (f'  <joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz_s}"/></joint>\n')


def table_urdf(size: Sequence[float] = TABLE_SIZE, mass: float = FURNITURE_MASS["table"]) -> FurnitureModel:
    """Writes (once) and returns the URDF of a table of ``size`` and ``mass``.

    Links: ``tabletop`` (base, index -1) and ``leg_0..3`` (indices 0-3).
    """
    length, width, height = (float(v) for v in size)
    d = asset_dir()
    tag = f"table_{_size_tag(size)}_{int(round(mass * 100))}"
    urdf = d / f"{tag}.urdf"
    if not urdf.exists():
        parts = table_link_meshes(size)
        top_obj, leg_obj = d / f"{tag}_top.obj", d / f"{tag}_leg.obj"
        _export_obj(parts["top"], top_obj)
        _export_obj(parts["leg"], leg_obj)
        leg_len = height - TABLE_TOP_THICKNESS
        leg_mass = _TABLE_LEG_MASS_FRACTION * mass
        top_mass = mass - 4 * leg_mass
        text = f'<?xml version="1.0"?>\n<robot name="{tag}">\n'
        text += _link("tabletop", top_mass, (length, width, TABLE_TOP_THICKNESS), top_obj.name,
                      "0.80 0.62 0.40 1")
        for i, (x, y) in enumerate(_leg_positions(length, width, TABLE_LEG_INSET)):
            text += _link(f"leg_{i}", leg_mass, (TABLE_LEG_WIDTH, TABLE_LEG_WIDTH, leg_len),
                          leg_obj.name, "0.25 0.25 0.28 1")
            text += _fixed(f"leg_{i}_joint", "tabletop", f"leg_{i}",
                           (x, y, -0.5 * TABLE_TOP_THICKNESS - 0.5 * leg_len))
        text += "</robot>\n"
        _write_atomic(urdf, text)
    names = {-1: "tabletop"} | {i: f"leg_{i}" for i in range(4)}
    return FurnitureModel(urdf, height - 0.5 * TABLE_TOP_THICKNESS, names)


def chair_urdf(size: Sequence[float] = CHAIR_SIZE, mass: float = FURNITURE_MASS["chair"]) -> FurnitureModel:
    """Writes (once) and returns the URDF of a chair. Links: ``seat`` (-1), ``leg_0..3``, ``backrest`` (4)."""
    length, width, height = (float(v) for v in size)
    d = asset_dir()
    tag = f"chair_{_size_tag(size)}_{int(round(mass * 100))}"
    urdf = d / f"{tag}.urdf"
    if not urdf.exists():
        parts = chair_link_meshes(size)
        objs = {k: d / f"{tag}_{k}.obj" for k in parts}
        for k, m in parts.items():
            _export_obj(m, objs[k])
        leg_len = CHAIR_SEAT_HEIGHT - CHAIR_SEAT_THICKNESS
        back_h = height - CHAIR_SEAT_HEIGHT
        leg_mass = _CHAIR_LEG_MASS_FRACTION * mass
        back_mass = _CHAIR_BACK_MASS_FRACTION * mass
        seat_mass = mass - 4 * leg_mass - back_mass
        text = f'<?xml version="1.0"?>\n<robot name="{tag}">\n'
        text += _link("seat", seat_mass, (length, width, CHAIR_SEAT_THICKNESS), objs["seat"].name,
                      "0.20 0.35 0.60 1")
        for i, (x, y) in enumerate(_leg_positions(length, width, 0.04)):
            text += _link(f"leg_{i}", leg_mass, (CHAIR_LEG_WIDTH, CHAIR_LEG_WIDTH, leg_len),
                          objs["leg"].name, "0.3 0.3 0.3 1")
            text += _fixed(f"leg_{i}_joint", "seat", f"leg_{i}",
                           (x, y, -0.5 * CHAIR_SEAT_THICKNESS - 0.5 * leg_len))
        text += _link("backrest", back_mass, (CHAIR_BACKREST_THICKNESS, width, back_h),
                      objs["back"].name, "0.20 0.35 0.60 1")
        text += _fixed("backrest_joint", "seat", "backrest",
                       (-0.5 * length + 0.5 * CHAIR_BACKREST_THICKNESS, 0.0,
                        0.5 * CHAIR_SEAT_THICKNESS + 0.5 * back_h))
        text += "</robot>\n"
        _write_atomic(urdf, text)
    names = {-1: "seat"} | {i: f"leg_{i}" for i in range(4)} | {4: "backrest"}
    return FurnitureModel(urdf, CHAIR_SEAT_HEIGHT - 0.5 * CHAIR_SEAT_THICKNESS, names)


def furniture_model(cls: str, size: Sequence[float], mass: float | None = None) -> FurnitureModel:
    """The model of a ``table`` or ``chair`` of ``size`` (mass defaults per class)."""
    mass = FURNITURE_MASS[cls] if mass is None else mass
    if cls == "table":
        return table_urdf(size, mass)
    if cls == "chair":
        return chair_urdf(size, mass)
    raise ValueError(f"unknown furniture class {cls!r}")
