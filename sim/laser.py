r"""The simulated planar laser scanner of the base (``rayTestBatch`` in the laser plane).

Beams ``config.nav.laser_beams`` spread evenly over ``laser_fov`` from the ``base_laser_link``.
Each ray starts where it leaves the base's cylinder (radius: the footprint plus 1 cm), so the
robot does not see its own base: for a beam of direction :math:`u` from the origin :math:`o`
(both in the laser plane, ``base_link``) the exit distance is

.. math:: t = -o \cdot u + \sqrt{\max\big((o \cdot u)^2 - (o \cdot o - r^2), 0\big)}

An arm hanging into the laser plane is seen past: a ray that hits the robot is cast again from
2 cm beyond the hit.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.robot.interface import LaserScan
from anticipate.sim.robot_body import BulletBody

__all__ = ["Laser"]

_SELF_CLEARANCE = 0.01
"""Rays start this far outside the base's footprint, m."""

_SEE_PAST = 0.02
"""A ray that hits the robot itself is cast again from this far beyond the hit, m."""


class Laser:
    """The base's laser scanner.

    Args:
        body: The robot's body (with a ``base_laser_link``).
        footprint_radius: Radius of the base's cylinder, m.
        config: The typed config (``nav.laser_range``, ``laser_fov``, ``laser_beams``).
    """

    def __init__(self, body: BulletBody, footprint_radius: float, config: Config) -> None:
        self._body = body
        self._radius = footprint_radius
        self._config = config
        self._laser_link = body.link_index["base_laser_link"]

    def origin_base(self) -> np.ndarray:
        """The scanner's position ``(x, y, z)`` in ``base_link``."""
        return self._body.link_poses_in_base([self._laser_link])[0][:3, 3]

    def scan(self, stamp: float) -> LaserScan:
        """A scan now, stamped ``stamp``, in ``base_link``."""
        nav = self._config.nav
        body = self._body
        n = max(int(nav.laser_beams), 2)
        angle_min = -nav.laser_fov / 2.0
        inc = nav.laser_fov / (n - 1)
        angles = angle_min + inc * np.arange(n)
        origin = self.origin_base()
        dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        radius = self._radius + _SELF_CLEARANCE
        o = origin[:2]
        od = dirs @ o
        t_exit = -od + np.sqrt(np.maximum(od ** 2 - (o @ o - radius ** 2), 0.0))
        t_exit = np.maximum(t_exit, 0.0)
        base = body.base_pose_matrix()

        def to_world(pts2d: np.ndarray) -> np.ndarray:
            pts = np.column_stack([pts2d, np.full(len(pts2d), origin[2]), np.ones(len(pts2d))])
            return (base @ pts.T).T[:, :3]

        starts = to_world(o + dirs * t_exit[:, None])
        ends = to_world(o + dirs * nav.laser_range)
        hits = p.rayTestBatch(starts.tolist(), ends.tolist(), **body.cid)
        ranges = np.full(n, np.inf)
        span = nav.laser_range - t_exit
        for i, h in enumerate(hits):
            if h[0] < 0:
                continue
            if h[0] == body.body:  # an arm hanging into the laser plane: see past it
                again = p.rayTest(np.asarray(h[3]) + (ends[i] - starts[i]) / nav.laser_range * _SEE_PAST,
                                  ends[i].tolist(), **body.cid)[0]
                if again[0] < 0 or again[0] == body.body:
                    continue
                ranges[i] = float(np.linalg.norm(np.asarray(again[3]) - to_world(o[None])[0]))
                continue
            ranges[i] = t_exit[i] + h[2] * span[i]
        return LaserScan(ranges=ranges, angle_min=angle_min, angle_increment=inc, range_min=0.05,
                         range_max=nav.laser_range, stamp=stamp,
                         origin=(float(origin[0]), float(origin[1]), float(origin[2])))
