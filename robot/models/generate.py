"""Writes the project's robot URDFs: ``tiago.urdf`` (TIAGo++-class) and ``hsr.urdf`` (HSR-class).

Run ``python -m anticipate.robot.models.generate`` to regenerate both files next to this script.
Both files are committed; this script and :mod:`anticipate.robot.model` (the radii and the arm
mirror map it reads) are their source of truth.

Conventions shared by both models (REP-103/105):

* The planar base is a chain of three joints from a fixed root link ``odom_root``:
  ``base_x_joint`` (prismatic along world x) -> ``base_y_joint`` (prismatic along world y) ->
  ``base_yaw_joint`` (revolute about z) -> ``base_link``. Load the URDF with a fixed base placed at
  the world origin; the three joint positions are then the base pose ``(x, y, theta)`` in the world.
  The intermediate links are nearly massless.
* ``base_link`` sits on the ground at the centre of the base cylinder, x forward.
* Each arm ends in a parallel gripper with two prismatic fingers,
  ``gripper_<arm>_left_finger_joint`` and ``gripper_<arm>_right_finger_joint``, 0 (closed) to
  0.045 m (open) each, and a fixed ``gripper_<arm>_grasping_frame`` between the fingertips:
  its **z axis is the approach direction** (from the wrist out between the fingers) and its
  **y axis is the opening direction** (the left finger moves along +y, the right along -y).
* ``head_camera_optical_frame`` follows the OpenCV optical convention (z forward, x right, y down).
* ``base_laser_link`` is the 2D laser, x forward, at 0.1 m height at the front of the base.

Collision and visual geometry are boxes, cylinders and spheres only. Inertias are those of the
solid primitive of each link's mass. TIAGo-like arm dimensions (upper arm and forearm 0.32 m,
wrist to grasp frame 0.14 m, shoulders 0.15 m off the centre line) give a reach of ~0.8 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

from anticipate.robot.model import ARM_JOINT_MIRRORED, HSR, MODELS_DIR, TIAGO

__all__ = ["tiago_urdf", "hsr_urdf", "main", "TIAGO_ARM_LIMITS"]

HALF_PI = math.pi / 2.0

COLOURS = {
    "white": (0.9, 0.9, 0.9, 1.0),
    "grey": (0.55, 0.55, 0.58, 1.0),
    "dark": (0.2, 0.2, 0.22, 1.0),
    "orange": (0.95, 0.5, 0.1, 1.0),
    "blue": (0.2, 0.35, 0.8, 1.0),
    "black": (0.05, 0.05, 0.05, 1.0),
}


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


@dataclass
class Shape:
    """A primitive used for both the visual and the collision of a link."""

    kind: str  # box | cylinder | sphere
    dims: tuple  # box: (x, y, z); cylinder: (radius, length); sphere: (radius,)
    xyz: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    colour: str = "grey"

    def geometry(self) -> str:
        if self.kind == "box":
            return f'<box size="{_fmt(self.dims)}"/>'
        if self.kind == "cylinder":
            return f'<cylinder radius="{self.dims[0]:.6g}" length="{self.dims[1]:.6g}"/>'
        return f'<sphere radius="{self.dims[0]:.6g}"/>'

    def inertia(self, mass: float) -> tuple[float, float, float]:
        """Principal moments of the solid primitive (in its own frame)."""
        if self.kind == "box":
            x, y, z = self.dims
            return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)
        if self.kind == "cylinder":
            r, h = self.dims
            side = mass * (3 * r * r + h * h) / 12
            return (side, side, mass * r * r / 2)
        r = self.dims[0]
        return (2 * mass * r * r / 5,) * 3


@dataclass
class Link:
    name: str
    mass: float = 0.0
    shapes: list[Shape] = field(default_factory=list)
    collide: bool = True

    def xml(self) -> str:
        out = [f"  <link name={quoteattr(self.name)}>"]
        if self.mass <= 0:
            # PyBullet gives a link without <inertial> 1 kg; frames get a negligible mass instead.
            out.append('    <inertial><mass value="0.001"/>'
                       '<inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/></inertial>')
        else:
            if self.shapes:
                main = self.shapes[0]
                ixx, iyy, izz = main.inertia(self.mass)
                # Cylinders along x or y are expressed by rpy; rotate the principal moments.
                rpy = main.rpy
                if abs(abs(rpy[1]) - HALF_PI) < 1e-6:  # cylinder axis along x
                    ixx, izz = izz, ixx
                elif abs(abs(rpy[0]) - HALF_PI) < 1e-6:  # cylinder axis along y
                    iyy, izz = izz, iyy
                com = main.xyz
            else:
                ixx = iyy = izz = max(self.mass * 1e-3, 1e-6)
                com = (0.0, 0.0, 0.0)
            out.append("    <inertial>")
            out.append(f'      <origin xyz="{_fmt(com)}" rpy="0 0 0"/>')
            out.append(f'      <mass value="{self.mass:.6g}"/>')
            out.append(f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>')
            out.append("    </inertial>")
        for s in self.shapes:
            r, g, b, a = COLOURS[s.colour]
            out.append("    <visual>")
            out.append(f'      <origin xyz="{_fmt(s.xyz)}" rpy="{_fmt(s.rpy)}"/>')
            out.append(f"      <geometry>{s.geometry()}</geometry>")
            out.append(f'      <material name="{s.colour}"><color rgba="{_fmt((r, g, b, a))}"/></material>')
            out.append("    </visual>")
            if self.collide:
                out.append("    <collision>")
                out.append(f'      <origin xyz="{_fmt(s.xyz)}" rpy="{_fmt(s.rpy)}"/>')
                out.append(f"      <geometry>{s.geometry()}</geometry>")
                out.append("    </collision>")
        out.append("  </link>")
        return "\n".join(out)


@dataclass
class Joint:
    name: str
    kind: str  # fixed | revolute | prismatic | continuous
    parent: str
    child: str
    xyz: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0
    damping: float = 0.0
    friction: float = 0.0

    def xml(self) -> str:
        out = [f"  <joint name={quoteattr(self.name)} type=\"{self.kind}\">"]
        out.append(f'    <parent link="{self.parent}"/>')
        out.append(f'    <child link="{self.child}"/>')
        out.append(f'    <origin xyz="{_fmt(self.xyz)}" rpy="{_fmt(self.rpy)}"/>')
        if self.kind != "fixed":
            out.append(f'    <axis xyz="{_fmt(self.axis)}"/>')
            out.append(f'    <limit lower="{self.lower:.6g}" upper="{self.upper:.6g}" '
                       f'effort="{self.effort:.6g}" velocity="{self.velocity:.6g}"/>')
            out.append(f'    <dynamics damping="{self.damping:.6g}" friction="{self.friction:.6g}"/>')
        out.append("  </joint>")
        return "\n".join(out)


class Builder:
    """Collects links and joints and writes a URDF document."""

    def __init__(self, name: str):
        self.name = name
        self.links: list[Link] = []
        self.joints: list[Joint] = []

    def link(self, name: str, mass: float = 0.0, *shapes: Shape, collide: bool = True) -> str:
        self.links.append(Link(name, mass, list(shapes), collide))
        return name

    def joint(self, *args, **kwargs) -> Joint:
        j = Joint(*args, **kwargs)
        self.joints.append(j)
        return j

    def xml(self) -> str:
        body = "\n".join([link.xml() for link in self.links] + [j.xml() for j in self.joints])
        return (f'<?xml version="1.0"?>\n<!-- Generated by robot/models/generate.py; do not edit. -->\n'
                f'<robot name="{self.name}">\n{body}\n</robot>\n')


# Limits of the 7 arm joints of the LEFT arm (the right arm mirrors joints about z and x axes).
TIAGO_ARM_LIMITS: tuple[tuple[float, float], ...] = (
    (-1.1, 2.3),    # 1 shoulder yaw (z); positive swings the arm outward (+y for the left arm)
    (-1.5, 1.9),    # 2 shoulder pitch (y); positive lowers the arm (past vertical: backward)
    (-2.6, 2.6),    # 3 upper-arm roll (x)
    (-2.5, 0.1),    # 4 elbow (y); negative bends the forearm up
    (-2.09, 2.09),  # 5 forearm roll (x)
    (-2.0, 2.0),    # 6 wrist pitch (y)
    (-2.09, 2.09),  # 7 wrist roll (x)
)
_ARM_AXES = ((0, 0, 1), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0))
_ARM_EFFORT = (80.0, 80.0, 50.0, 50.0, 20.0, 20.0, 20.0)
_ARM_VELOCITY = (1.9, 1.9, 2.3, 2.3, 1.9, 1.9, 1.9)
_ARM_DAMPING = (0.3, 0.3, 0.2, 0.2, 0.05, 0.05, 0.05)


def _planar_base(b: Builder, radius: float, height: float, mass: float, colour: str) -> None:
    """``odom_root`` -> x -> y -> yaw -> ``base_link`` (see the module docstring)."""
    b.link("odom_root")
    b.link("base_x_link", 0.01)
    b.link("base_y_link", 0.01)
    clearance = 0.02  # the base floats above the ground: it is driven by its joints, not wheels
    b.link("base_link", mass,
           Shape("cylinder", (radius, height), (0.0, 0.0, clearance + height / 2), colour=colour),
           Shape("box", (0.06, 0.12, 0.04), (radius - 0.05, 0.0, clearance + height + 0.02), colour="orange"))
    b.joint("base_x_joint", "prismatic", "odom_root", "base_x_link", axis=(1, 0, 0),
            lower=-100.0, upper=100.0, effort=400.0, velocity=1.5)
    b.joint("base_y_joint", "prismatic", "base_x_link", "base_y_link", axis=(0, 1, 0),
            lower=-100.0, upper=100.0, effort=400.0, velocity=1.5)
    # Revolute with wide limits rather than continuous: one coordinate per joint everywhere.
    b.joint("base_yaw_joint", "revolute", "base_y_link", "base_link", axis=(0, 0, 1),
            lower=-1000.0, upper=1000.0, effort=200.0, velocity=1.5)
    # The laser sits at the front; its frame is x forward (sensor_msgs/LaserScan convention).
    b.link("base_laser_link", 0.0, Shape("cylinder", (0.03, 0.04), colour="black"), collide=False)
    b.joint("base_laser_joint", "fixed", "base_link", "base_laser_link", xyz=(radius - 0.07, 0.0, 0.1))


def _gripper(b: Builder, arm: str, parent: str, offset: float) -> None:
    """Palm, two prismatic fingers (opening along the palm's y) and the grasping frame."""
    palm = f"gripper_{arm}_link"
    b.link(palm, 0.5, Shape("box", (0.05, 0.10, 0.05), (0.025, 0.0, 0.0), colour="dark"))
    b.joint(f"gripper_{arm}_joint", "fixed", parent, palm, xyz=(offset, 0.0, 0.0))
    finger_len, finger_thick, finger_h = 0.08, 0.012, 0.03
    for side, sign in (("left", 1.0), ("right", -1.0)):
        link = f"gripper_{arm}_{side}_finger_link"
        # At q = 0 the inner faces of the fingers touch on the palm's centre plane y = 0.
        b.link(link, 0.08, Shape("box", (finger_len, finger_thick, finger_h),
                                 (finger_len / 2, sign * finger_thick / 2, 0.0), colour="grey"))
        b.joint(f"gripper_{arm}_{side}_finger_joint", "prismatic", palm, link,
                xyz=(0.05, 0.0, 0.0), axis=(0.0, sign, 0.0), lower=0.0, upper=0.045,
                effort=60.0, velocity=0.1, damping=1.0)
    # z = approach (palm x), y = opening (palm y), x = y cross z (= -palm z).
    b.link(f"gripper_{arm}_grasping_frame")
    b.joint(f"gripper_{arm}_grasping_frame_joint", "fixed", palm, f"gripper_{arm}_grasping_frame",
            xyz=(0.05 + finger_len / 2, 0.0, 0.0), rpy=(0.0, HALF_PI, 0.0))


def _arm(b: Builder, arm: str, parent: str, mount_xyz: tuple, limits, upper: float, fore: float,
         wrist_to_palm: float, scale: float = 1.0) -> None:
    """A 7-DoF spherical-shoulder / spherical-wrist arm pointing forward at q = 0."""
    sign = 1.0 if arm == "left" else -1.0
    link_specs = [
        (0.9, [Shape("sphere", (0.065 * scale,), colour="white")]),
        (0.9, [Shape("sphere", (0.06 * scale,), colour="grey")]),
        (1.8, [Shape("cylinder", (0.05 * scale, upper - 0.06), (upper / 2, 0, 0), (0, HALF_PI, 0), "white")]),
        (0.6, [Shape("sphere", (0.055 * scale,), colour="grey")]),
        (1.4, [Shape("cylinder", (0.045 * scale, fore - 0.06), (fore / 2, 0, 0), (0, HALF_PI, 0), "white")]),
        (0.4, [Shape("sphere", (0.045 * scale,), colour="grey")]),
        (0.3, [Shape("cylinder", (0.04 * scale, 0.04), (0.01, 0, 0), (0, HALF_PI, 0), "dark")]),
    ]
    origins = [mount_xyz, (0, 0, 0), (0, 0, 0), (upper, 0, 0), (0, 0, 0), (fore, 0, 0), (0, 0, 0)]
    prev = parent
    for i, ((mass, shapes), xyz) in enumerate(zip(link_specs, origins, strict=False), start=1):
        lo, hi = limits[i - 1]
        if ARM_JOINT_MIRRORED[i - 1] and sign < 0:
            lo, hi = -hi, -lo
        link = f"arm_{arm}_{i}_link"
        b.link(link, mass * scale, *shapes)
        b.joint(f"arm_{arm}_{i}_joint", "revolute", prev, link, xyz=xyz, axis=_ARM_AXES[i - 1],
                lower=lo, upper=hi, effort=_ARM_EFFORT[i - 1] * scale, velocity=_ARM_VELOCITY[i - 1],
                damping=_ARM_DAMPING[i - 1])
        prev = link
    _gripper(b, arm, prev, wrist_to_palm)


def _head(b: Builder, parent: str, xyz: tuple, camera_xyz: tuple) -> None:
    """Pan (``head_1_joint``, z) and tilt (``head_2_joint``, y, positive looks down) with the camera."""
    b.link("head_1_link", 0.6, Shape("cylinder", (0.05, 0.08), (0, 0, 0.04), colour="grey"))
    b.joint("head_1_joint", "revolute", parent, "head_1_link", xyz=xyz, axis=(0, 0, 1),
            lower=-1.24, upper=1.24, effort=10.0, velocity=3.0, damping=0.1)
    b.link("head_2_link", 0.9, Shape("box", (0.16, 0.22, 0.12), (0.03, 0, 0.02), colour="white"))
    b.joint("head_2_joint", "revolute", "head_1_link", "head_2_link", xyz=(0, 0, 0.1), axis=(0, 1, 0),
            lower=-0.98, upper=1.2, effort=10.0, velocity=3.0, damping=0.1)
    b.link("head_camera_link", 0.0, Shape("box", (0.03, 0.12, 0.03), colour="black"), collide=False)
    b.joint("head_camera_joint", "fixed", "head_2_link", "head_camera_link", xyz=camera_xyz)
    b.link("head_camera_optical_frame")
    b.joint("head_camera_optical_joint", "fixed", "head_camera_link", "head_camera_optical_frame",
            rpy=(-HALF_PI, 0.0, -HALF_PI))


def tiago_urdf() -> str:
    """The TIAGo++-class robot: omnidirectional base r = 0.27 m, torso lift, two 7-DoF arms."""
    b = Builder("tiago")
    _planar_base(b, radius=TIAGO.footprint_radius, height=0.30, mass=50.0, colour="white")
    b.link("torso_fixed_link", 8.0, Shape("box", (0.22, 0.28, 0.42), (0.0, 0.0, 0.53), colour="grey"))
    b.joint("torso_fixed_joint", "fixed", "base_link", "torso_fixed_link", xyz=(-0.06, 0.0, 0.0))
    b.link("torso_lift_link", 6.0, Shape("box", (0.2, 0.26, 0.3), (0.0, 0.0, 0.05), colour="white"))
    # torso_lift_link at z = 0.72 (q = 0) .. 1.07 m (q = 0.35); shoulders 0.13 m above it.
    b.joint("torso_lift_joint", "prismatic", "torso_fixed_link", "torso_lift_link", xyz=(0.0, 0.0, 0.72),
            axis=(0, 0, 1), lower=0.0, upper=0.35, effort=1500.0, velocity=0.07, damping=50.0)
    for arm, y in (("left", 0.15), ("right", -0.15)):
        _arm(b, arm, "torso_lift_link", (0.06, y, 0.13), TIAGO_ARM_LIMITS, upper=0.32, fore=0.32,
             wrist_to_palm=0.04)
    # Camera at 0.72 + 0.42 + 0.1 + 0.07 = 1.31 m with the torso down, 1.66 m fully up.
    _head(b, "torso_lift_link", (0.04, 0.0, 0.42), (0.08, 0.0, 0.07))
    return b.xml()


HSR_ARM_LIMITS: tuple[tuple[float, float], ...] = (
    (-2.6, 1.2),    # 1 arm flex (y); negative raises the arm
    (-1.9, 3.6),    # 2 arm roll (x)
    (-1.9, 1.2),    # 3 wrist flex (y)
    (-1.9, 3.6),    # 4 wrist roll (x)
    (-1.2, 1.2),    # 5 wrist yaw (z)
)


def hsr_urdf() -> str:
    """The HSR-class robot: base r = 0.22 m, torso lift, one 5-DoF arm ``right``, head, laser."""
    b = Builder("hsr")
    _planar_base(b, radius=HSR.footprint_radius, height=0.30, mass=35.0, colour="white")
    b.link("torso_fixed_link", 5.0, Shape("box", (0.14, 0.16, 0.45), (0.0, 0.0, 0.545), colour="grey"))
    b.joint("torso_fixed_joint", "fixed", "base_link", "torso_fixed_link", xyz=(-0.05, 0.0, 0.0))
    b.link("torso_lift_link", 3.0, Shape("box", (0.16, 0.18, 0.2), (0.0, 0.0, 0.0), colour="white"))
    b.joint("torso_lift_joint", "prismatic", "torso_fixed_link", "torso_lift_link", xyz=(0.0, 0.0, 0.6),
            axis=(0, 0, 1), lower=0.0, upper=0.69, effort=1000.0, velocity=0.15, damping=30.0)
    axes = ((0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0), (0, 0, 1))
    origins = ((0.1, -0.08, 0.0), (0.0, 0.0, 0.0), (0.35, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    shapes = (
        Shape("sphere", (0.055,), colour="white"),
        Shape("cylinder", (0.04, 0.30), (0.175, 0, 0), (0, HALF_PI, 0), "white"),
        Shape("sphere", (0.04,), colour="grey"),
        Shape("cylinder", (0.035, 0.05), (0.025, 0, 0), (0, HALF_PI, 0), "dark"),
        Shape("sphere", (0.03,), colour="grey"),
    )
    masses = (0.8, 1.2, 0.3, 0.3, 0.2)
    prev = "torso_lift_link"
    for i in range(5):
        link = f"arm_right_{i + 1}_link"
        lo, hi = HSR_ARM_LIMITS[i]
        b.link(link, masses[i], shapes[i])
        b.joint(f"arm_right_{i + 1}_joint", "revolute", prev, link, xyz=origins[i], axis=axes[i],
                lower=lo, upper=hi, effort=(40.0, 20.0, 10.0, 10.0, 10.0)[i], velocity=1.5, damping=0.1)
        prev = link
    _gripper(b, "right", prev, 0.07)
    _head(b, "torso_lift_link", (0.02, 0.0, 0.12), (0.06, 0.0, 0.05))
    return b.xml()


def main() -> int:
    """Writes ``tiago.urdf`` and ``hsr.urdf`` next to this file."""
    for name, text in (("tiago.urdf", tiago_urdf()), ("hsr.urdf", hsr_urdf())):
        (MODELS_DIR / name).write_text(text)
        print(f"wrote {MODELS_DIR / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
