r"""The simulated head: pan/tilt position control, look-at, and the RGB-D camera it carries.

Look-at: the pan joint turns the camera's plane towards the target; the tilt :math:`t` (positive
looks down) puts the optical axis through the target. With the target at horizontal distance
:math:`d` from the tilt axis and :math:`h` below it, and the camera :math:`c_z` above the tilt
axis in the tilt frame, the camera is on a ray through the target when
:math:`d \sin t - h \cos t = c_z`:

.. math:: t = \operatorname{atan2}(h, d) + \arcsin(c_z / \sqrt{d^2 + h^2})

The camera renders on demand (:func:`anticipate.sim.cameras.render_rgbd`, TinyRenderer) with the
intrinsics of ``config.robot.head_camera_*``; segmentation ids and labels come from the world's
label function.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.sim.cameras import render_rgbd
from anticipate.sim.robot_arms import JointControl
from anticipate.sim.robot_body import BulletBody

__all__ = ["HEAD_JOINTS", "CAMERA_FRAME", "Head"]

HEAD_JOINTS: tuple[str, str] = ("head_1_joint", "head_2_joint")
"""The pan and the tilt joint."""
CAMERA_FRAME = "head_camera_optical_frame"
"""The camera's optical frame: the URDF link its images are taken in (z forward, x right, y down)."""


class Head:
    """The head's joints and camera.

    Args:
        body: The robot's body.
        joints: Position control of the robot's joints (the head's targets).
        config: The typed config (``robot.head_camera_*``).
        label_fn: ``(body, link) -> (class, object id) | None`` for segmentation; None gives an
            all-zero mask.
        label_id: Stable compact id of a label.

    Attributes:
        intrinsics: The camera's pinhole model.
    """

    def __init__(self, body: BulletBody, joints: JointControl, config: Config,
                 label_fn: Callable[[int, int], tuple[str, str] | None] | None,
                 label_id: Callable[[tuple[str, str]], int] | None) -> None:
        self._body = body
        self._joints = joints
        self._config = config
        self._label_fn = label_fn
        self._label_id = label_id
        self._camera_link = body.link_index[CAMERA_FRAME]
        lim = config.robot
        self.intrinsics = CameraIntrinsics.from_fov(lim.head_camera_width, lim.head_camera_height,
                                                    lim.head_camera_vfov_deg)

    def set(self, pan: float, tilt: float) -> tuple[float, float]:
        """Head joint targets, clipped to the joint limits (0 for a non-finite value); returns them."""
        out = []
        for name, value in zip(HEAD_JOINTS, (pan, tilt), strict=True):
            lo, hi = self._body.joint_limits[name]
            out.append(float(np.clip(value, lo, hi)) if np.isfinite(value) else 0.0)
        self._joints.hold(HEAD_JOINTS, out)
        return out[0], out[1]

    def look_at_base(self, point: ArrayLike) -> tuple[float, float]:
        """Pan/tilt targets so the optical axis passes through ``point`` in ``base_link`` (module
        docstring); returns them."""
        body = self._body
        target = np.asarray(point, dtype=float)
        pan_origin = body.link_poses_in_base([body.link_index["head_1_link"]])[0][:3, 3]
        tilt_frame = body.link_poses_in_base([body.link_index["head_2_link"]])[0]
        camera = body.link_poses_in_base([self._camera_link])[0]
        offset = np.linalg.inv(tilt_frame) @ camera  # camera in the tilt frame: constant
        dx, dy = target[0] - pan_origin[0], target[1] - pan_origin[1]
        pan = math.atan2(dy, dx)
        tilt_origin = tilt_frame[:3, 3]
        d = math.hypot(target[0] - tilt_origin[0], target[1] - tilt_origin[1])
        h = tilt_origin[2] - target[2]  # positive when the target is below
        cz = offset[2, 3]
        r = math.hypot(d, h)
        tilt = math.atan2(h, d) + math.asin(float(np.clip(cz / r, -1.0, 1.0))) if r > 1e-6 else 0.0
        return self.set(pan, tilt)

    def error(self) -> float:
        """Largest distance of the head joints from their targets, rad."""
        now = self._body.joint_positions()
        return max(abs(now[n] - self._joints.target(n)) for n in HEAD_JOINTS)

    def camera_pose_base(self) -> np.ndarray:
        """``(4, 4)`` camera optical frame in ``base_link``."""
        return self._body.link_poses_in_base([self._camera_link])[0]

    def camera_pose_world(self) -> np.ndarray:
        """``(4, 4)`` camera optical frame in the world."""
        return self._body.link_frame_world(self._camera_link)

    def render(self, stamp: float) -> RGBDFrame:
        """Renders the RGB-D image now, stamped ``stamp``; its ``camera_pose`` is the optical
        frame in ``base_link``."""
        lim = self._config.robot
        return render_rgbd(self._body.client, self.camera_pose_world(), self.intrinsics, lim.head_camera_near,
                           lim.head_camera_far, self._label_fn, label_id=self._label_id, frame_id="base_link",
                           stamp=stamp, camera="head", camera_pose_out=self.camera_pose_base())
