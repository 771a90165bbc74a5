r"""The simulated omnidirectional base: velocity control, a position hold when stopped, encoders.

The base is the URDF's three planar joints (:data:`~anticipate.sim.robot_body.BASE_JOINTS`).
A command ``(v_x, v_y, omega)`` in ``base_link`` is clipped to ``config.robot``'s speed limits
(:func:`anticipate.geometry.clip_planar_velocity`) and approached at the acceleration limits,
one physics step at a time:

.. math:: \Delta v_{xy} \leftarrow \Delta v_{xy} \min\Big(1, \frac{a_{max}\,dt}{\lVert
          \Delta v_{xy} \rVert}\Big), \qquad \Delta\omega \leftarrow
          \operatorname{clip}(\Delta\omega, -\alpha_{max}\,dt, \alpha_{max}\,dt)

then rotated into the world by the measured yaw and sent to the joints' velocity motors, whose
force is limited (``base_max_force``, ``base_max_torque``) so that a hard enough push moves the
base. A base commanded to stand still is held by position motors instead (see
:meth:`BaseDrive.update`).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.geometry import clip_planar_velocity
from anticipate.sim.physics_rate import step_fraction
from anticipate.sim.robot_body import BulletBody

__all__ = ["BASE_HOLD_POSITION_GAIN", "BaseDrive"]

BASE_HOLD_POSITION_GAIN = 0.1
"""POSITION_CONTROL position gain of the held base per 1/240 s (PyBullet's default at 240 Hz)."""


class BaseDrive:
    """Velocity control of the base and the measurement of its motion.

    :meth:`measure` and then :meth:`update` run once per physics step, before ``stepSimulation``.

    Args:
        body: The robot's body.
        config: The typed config (``robot`` limits).
        dt: Physics time step, s.
        start_yaw: Yaw of the base at the start, rad.
    """

    def __init__(self, body: BulletBody, config: Config, dt: float, start_yaw: float) -> None:
        self._body = body
        self._config = config
        self._hold_gain = step_fraction(BASE_HOLD_POSITION_GAIN, dt)
        self._cmd_target = np.zeros(3)  # commanded (vx, vy, w) in base_link
        # Plain floats below: they are read and written every physics step.
        self._cmd = (0.0, 0.0, 0.0)  # acceleration-limited command being sent
        self._q = (0.0, 0.0, 0.0)  # (x, y, yaw) joint positions at the last measurement
        self._hold: tuple[float, float, float] | None = None  # pose held while stopped
        self._yaw = float(start_yaw)
        self._velocity = (0.0, 0.0, 0.0)

    # ---- commands ---------------------------------------------------------------------------
    def clip(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """``(vx, vy, omega)`` within ``config.robot.max_lin`` and ``max_rot``."""
        lim = self._config.robot
        return clip_planar_velocity((vx, vy, omega), lim.max_lin, lim.max_rot)

    def set_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """Sets the velocity target in ``base_link``; returns it after :meth:`clip`."""
        self._cmd_target = self.clip(vx, vy, omega)
        return self._cmd_target.copy()

    @property
    def command(self) -> np.ndarray:
        """The acceleration-limited command currently sent, ``base_link``."""
        return np.array(self._cmd, dtype=float)

    # ---- measurement ------------------------------------------------------------------------
    def measure(self) -> tuple[float, float, float]:
        """Reads the planar joints; returns the measured ``(vx, vy, omega)`` in ``base_link``."""
        body = self._body
        (qx, vxw, *_), (qy, vyw, *_), (yaw, w, *_) = p.getJointStates(body.body, body.base_idx, **body.cid)
        self._yaw = yaw
        self._q = (qx, qy, yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy = c * vxw + s * vyw, -s * vxw + c * vyw
        self._velocity = (vx, vy, w)
        return self._velocity

    def measured_velocity(self) -> np.ndarray:
        """``(vx, vy, omega)`` in ``base_link`` at the last :meth:`measure`."""
        return np.array(self._velocity, dtype=float)

    def teleported(self, yaw: float | None) -> None:
        """The base joints were reset: ``yaw`` is the new yaw (None: unchanged); a stopped base
        holds the new pose, not the old one."""
        if yaw is not None:
            self._yaw = float(yaw)
        self._hold = None

    # ---- control ----------------------------------------------------------------------------
    def update(self, dt: float) -> None:
        """One control step of ``dt``: the command one acceleration step closer to the target,
        sent to the velocity motors; a command of exactly zero holds the base instead."""
        lim = self._config.robot
        tx, ty, tw = self._cmd_target
        cx, cy, cw = self._cmd
        dx: float = tx - cx
        dy: float = ty - cy
        dw: float = tw - cw
        lin = math.hypot(dx, dy)
        max_lin = lim.max_lin_acc * dt
        if lin > max_lin:
            dx, dy = dx * max_lin / lin, dy * max_lin / lin
        max_rot = lim.max_rot_acc * dt
        dw = max(-max_rot, min(max_rot, dw))
        vx, vy, w = cx + dx, cy + dy, cw + dw
        if vx == 0.0 and vy == 0.0 and w == 0.0:
            self._hold_here()
            return
        self._hold = None
        self._cmd = (vx, vy, w)
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        body = self._body
        p.setJointMotorControlArray(
            body.body, body.base_idx, p.VELOCITY_CONTROL,
            targetVelocities=[c * vx - s * vy, s * vx + c * vy, w],
            forces=[lim.base_max_force, lim.base_max_force, lim.base_max_torque], **body.cid)

    def _hold_here(self) -> None:
        """Holds a stopped base where it stands: a velocity loop at zero yields a steady creep
        under a steady load (a chair held against the floor's friction); a position loop does
        not. Pushed beyond ``base_hold_slip`` (or ``base_hold_slip_yaw``) the hold moves to where
        the push left the base."""
        lim = self._config.robot
        q = self._q
        hold = self._hold
        if hold is not None:
            if (math.hypot(q[0] - hold[0], q[1] - hold[1]) <= lim.base_hold_slip
                    and abs(math.remainder(q[2] - hold[2], 2.0 * math.pi)) <= lim.base_hold_slip_yaw):
                return  # the motors already hold it
        self._cmd = (0.0, 0.0, 0.0)
        self._hold = q
        body = self._body
        p.setJointMotorControlArray(
            body.body, body.base_idx, p.POSITION_CONTROL, targetPositions=list(q),
            targetVelocities=[0.0, 0.0, 0.0], positionGains=[self._hold_gain] * 3,
            velocityGains=[1.0] * 3,
            forces=[lim.base_max_force, lim.base_max_force, lim.base_max_torque], **body.cid)
