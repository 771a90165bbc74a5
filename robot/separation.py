r"""Speed and separation monitoring (ISO/TS 15066): the guard on every base velocity.

Both backends hold one :class:`SeparationGuard` and pass every base velocity they command
through :meth:`SeparationGuard.limit`; the persons are the robot's own belief (the sensor
network's tracks of its scene model, people hidden from the laser included), the pose its
localization. The maths is here, pure (numpy, the ground floor), because ``sim/`` and
``robot/ros2/`` both use it (``docs/architecture.md``, "The speed-and-separation guard").

For a person at separation :math:`d` (from the robot's footprint circle to the person's nearest
ground-projected keypoint) approaching at :math:`v_h` while the robot drives toward them at
:math:`v_r`, the protective separation is

.. math:: S_p(v_r) = v_h (T_r + T_s) + v_r T_r + B(v_r) + C + Z_d + Z_r,
          \qquad T_s = \frac{\lVert v \rVert}{a}, \qquad B(v_r) = \frac{v_r^2}{2 a}

with :math:`T_r` the command latency, :math:`a` the base's deceleration limit, :math:`C` the
intrusion distance and :math:`Z_d`, :math:`Z_r` the track's and the localization's position
uncertainty (``z`` standard deviations each). :math:`v_r` is the commanded velocity's component
toward the person in ``map`` (a circular footprint that turns approaches nobody), :math:`v_h` the
track's velocity component toward the robot (:attr:`SeparationParams.unknown_person_speed` when
the track has no finite velocity). The stopping time :math:`T_s` is that of the base's planar
speed :math:`\lVert v \rVert \ge v_r` whatever its direction (:math:`v_r / a` when it drives
straight at the person): a base passing a person sideways also needs :math:`T_s` to stand, while
that person keeps walking. Driving straight at the person, the largest speed with
:math:`S_p(v_r) \le d` is the positive root of the quadratic

.. math:: \frac{v_r^2}{2a} + v_r \Big(T_r + \frac{v_h}{a}\Big) + (v_h T_r + C + Z_d + Z_r - d) = 0,

and there is none when :math:`S_p(0) > d`. A track stamped before ``now`` is taken to have walked
:math:`v_h` times its age closer. The twist is scaled as a whole (all three components by one
factor, the direction kept as :func:`anticipate.geometry.clip_planar_velocity` keeps it) by the
largest factor that satisfies every person (the same quadratic in the factor), and is zero when
one person has :math:`S_p(0) > d`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from anticipate.config import Config
from anticipate.scene import Person

__all__ = [
    "SEPARATION_STATES",
    "SeparationParams",
    "PersonSeparation",
    "LimitResult",
    "SeparationStatus",
    "protective_separation",
    "allowed_speed",
    "position_sigma",
    "person_separations",
    "limit_twist",
    "SeparationGuard",
]

SEPARATION_STATES = ("clear", "limiting", "stopped")
"""The guard's states: nobody constrains the command; the command is scaled down; the base stands."""

MAX_INTERVAL = 0.25
"""Longest interval between two guard calls that counts toward :attr:`SeparationStatus.limited_time`
(a longer gap means the robot was not commanding the base meanwhile), s."""


@dataclass(frozen=True)
class SeparationParams:
    """The constants of :math:`S_p` (see the module docstring).

    Attributes:
        latency: :math:`T_r`, s.
        deceleration: :math:`a`, m/s^2.
        intrusion: :math:`C`, m.
        unknown_person_speed: :math:`v_h` of a track without a finite velocity, m/s.
        track_sigma_z: :math:`Z_d` in standard deviations of the track's position.
        localization_sigma_z: :math:`Z_r` in standard deviations of the robot's position.
        footprint_radius: Radius of the robot's footprint circle, m.
        resume_margin: After a stop, every person must be this much beyond :math:`S_p(0)`, m.
    """

    latency: float
    deceleration: float
    intrusion: float
    unknown_person_speed: float = 1.6
    track_sigma_z: float = 2.0
    localization_sigma_z: float = 2.0
    footprint_radius: float = 0.27
    resume_margin: float = 0.0

    @classmethod
    def from_config(cls, config: Config, footprint_radius: float | None = None) -> SeparationParams:
        """From ``config.separation``: latency one tick (``1 / tree.tick_rate``) plus
        ``separation.backend_delay``, deceleration ``robot.max_lin_acc``, footprint
        ``footprint_radius`` (default ``robot.radius``). A config built in code skips the
        validator: a tick rate of zero adds no tick, a deceleration of zero is 1e-6."""
        sep = config.separation
        rate = config.tree.tick_rate
        return cls(latency=(1.0 / rate if rate > 0 else 0.0) + sep.backend_delay,
                   deceleration=max(config.robot.max_lin_acc, 1e-6), intrusion=sep.intrusion_distance,
                   unknown_person_speed=sep.unknown_person_speed, track_sigma_z=sep.track_sigma_z,
                   localization_sigma_z=sep.localization_sigma_z,
                   footprint_radius=config.robot.radius if footprint_radius is None else float(footprint_radius),
                   resume_margin=sep.resume_margin)


def protective_separation(v_r: float, v_h: float, params: SeparationParams, z_d: float = 0.0,
                          z_r: float = 0.0, speed: float | None = None) -> float:
    """:math:`S_p(v_r)`, m; ``speed``: the base's planar speed for :math:`T_s` (default ``v_r``,
    never less). ``v_r`` and ``v_h`` below zero count as zero (moving away)."""
    v_r = max(float(v_r), 0.0)
    v_h = max(float(v_h), 0.0)
    t_s = max(v_r, 0.0 if speed is None else float(speed)) / params.deceleration
    return v_h * (params.latency + t_s) + v_r * params.latency + v_r * v_r / (2.0 * params.deceleration) \
        + params.intrusion + z_d + z_r


def _largest_root(slack: float, quadratic: float, linear: float) -> float:
    """The largest ``x >= 0`` with ``quadratic x^2 + linear x <= slack`` (``slack > 0``; inf when
    nothing grows), in the cancellation-free form ``2 slack / (linear + sqrt(linear^2 + 4
    quadratic slack))``."""
    if quadratic <= 0.0 and linear <= 0.0:
        return math.inf
    if math.isinf(slack):
        return math.inf
    return 2.0 * slack / (linear + math.sqrt(linear * linear + 4.0 * quadratic * slack))


def allowed_speed(d: float, v_h: float, params: SeparationParams, z_d: float = 0.0,
                  z_r: float = 0.0) -> float:
    """The largest :math:`v_r \\ge 0` straight at the person with :math:`S_p(v_r) \\le d` (0 when
    :math:`S_p(0) > d`; a NaN ``d`` allows nothing), m/s: the quadratic's positive root."""
    slack = float(d) - protective_separation(0.0, v_h, params, z_d, z_r)
    if not slack > 0.0:
        return 0.0
    a = params.deceleration
    return _largest_root(slack, 0.5 / a, params.latency + max(float(v_h), 0.0) / a)


def position_sigma(cov: ArrayLike | None) -> float:
    """Standard deviation of a position on the ground along its worst axis: the square root of
    the largest eigenvalue of the covariance's ``x, y`` block, m (0 without a covariance;
    infinite when it is not finite)."""
    if cov is None:
        return 0.0
    c = np.asarray(cov, dtype=float)
    if c.ndim != 2 or c.shape[0] < 2 or c.shape[1] < 2:
        return 0.0
    block = c[:2, :2]
    if not np.all(np.isfinite(block)):
        return math.inf
    block = 0.5 * (block + block.T)
    return math.sqrt(max(float(np.linalg.eigvalsh(block)[-1]), 0.0))


@dataclass(frozen=True)
class PersonSeparation:
    """One person seen from the robot.

    Attributes:
        track_id: The track.
        distance: :math:`d`, m (negative: a keypoint inside the footprint).
        direction: Unit vector ``(2,)`` in ``map`` from the robot's centre toward the nearest keypoint.
        v_h: The person's speed toward the robot, m/s (0 when walking away).
        z_d: The track's position uncertainty, m.
    """

    track_id: int
    distance: float
    direction: np.ndarray
    v_h: float
    z_d: float


def person_separations(robot_pose: ArrayLike, persons: Iterable[Person], params: SeparationParams,
                       *, now: float | None = None, exempt: Iterable[int] = ()) -> list[PersonSeparation]:
    """Every person's :class:`PersonSeparation` but the exempt ones' and those without a finite
    keypoint (nothing to keep away from). ``now``: a track stamped earlier counts ``v_h`` times
    its age closer."""
    pose = np.asarray(robot_pose, dtype=float).reshape(-1)[:2]
    skip = {int(t) for t in exempt}
    out = []
    for person in persons:
        if int(person.track_id) in skip:
            continue
        kp = np.asarray(person.keypoints, dtype=float).reshape(-1, 3)[:, :2]
        kp = kp[np.all(np.isfinite(kp), axis=1)]
        if len(kp) == 0:
            continue
        offsets = kp - pose
        dist = np.hypot(offsets[:, 0], offsets[:, 1])
        i = int(np.argmin(dist))
        centre = float(dist[i])
        u = offsets[i] / centre if centre > 1e-9 else np.array([1.0, 0.0])
        vel = np.asarray(person.velocity, dtype=float).reshape(-1)
        if vel.size >= 2 and np.all(np.isfinite(vel[:2])):
            v_h = max(-float(vel[0] * u[0] + vel[1] * u[1]), 0.0)
        else:
            v_h = params.unknown_person_speed
        d = centre - params.footprint_radius
        if now is not None and math.isfinite(float(person.stamp)):
            d -= v_h * max(float(now) - float(person.stamp), 0.0)
        z_d = params.track_sigma_z * position_sigma(getattr(person, "position_cov", None))
        out.append(PersonSeparation(int(person.track_id), d, u, v_h, z_d))
    return out


@dataclass(frozen=True)
class LimitResult:
    """What :func:`limit_twist` decided.

    Attributes:
        cmd: The twist to send ``(v_x, v_y, omega)`` in ``base_link``.
        scale: The factor applied, 0..1.
        stopped: Some person has :math:`S_p(0)` (plus the stop margin) beyond its separation.
        track_id: The person who binds (the stop's, the smallest factor's), else the nearest; None
            with nobody.
        distance: That person's separation, m (inf with nobody).
        required: Their protective separation at the command as given (stopped: the separation
            at which the base resumes), m.
    """

    cmd: np.ndarray
    scale: float
    stopped: bool
    track_id: int | None = None
    distance: float = math.inf
    required: float = 0.0


def limit_twist(cmd: ArrayLike, robot_pose: ArrayLike, persons: Iterable[Person],
                params: SeparationParams, *, now: float | None = None, pose_cov: ArrayLike | None = None,
                exempt: Iterable[int] = (), stop_margin: float = 0.0) -> LimitResult:
    """The twist ``cmd`` (``base_link``) scaled so that every person keeps :math:`S_p(v_r) \\le d`.

    Args:
        cmd: ``(v_x, v_y, omega)`` in ``base_link``; a non-finite twist is zero.
        robot_pose: ``(x, y, theta)`` in ``map``; a non-finite pose stops the base.
        persons: The tracks.
        params: The constants.
        now: The time of the command (tracks stamped earlier are aged, see the module docstring).
        pose_cov: The robot's pose covariance (``x, y`` first), for :math:`Z_r`.
        exempt: Track ids left out (the co-carrier).
        stop_margin: Added to :math:`S_p(0)` in the stop test (the resume hysteresis).
    """
    twist = np.array(cmd, dtype=float).reshape(-1)[:3]
    if twist.size != 3 or not np.all(np.isfinite(twist)):
        twist = np.zeros(3)
    pose = np.asarray(robot_pose, dtype=float).reshape(-1)
    if pose.size < 3 or not np.all(np.isfinite(pose[:3])):
        return LimitResult(np.zeros(3), 0.0, True)
    z_r = params.localization_sigma_z * position_sigma(pose_cov)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    v_map = np.array([c * twist[0] - s * twist[1], s * twist[0] + c * twist[1]])
    speed = float(np.hypot(v_map[0], v_map[1]))
    seps = person_separations(pose, persons, params, now=now, exempt=exempt)
    if not seps:
        return LimitResult(twist, 1.0, False)
    scale, binding, required = 1.0, None, 0.0
    stop: tuple[float, PersonSeparation] | None = None
    for sep in seps:
        rest = protective_separation(0.0, sep.v_h, params, sep.z_d, z_r) + stop_margin
        if not rest <= sep.distance:
            if stop is None or sep.distance - rest < stop[0]:
                stop = (sep.distance - rest, sep)  # the deepest inside its S_p(0)
            continue
        toward = max(float(v_map @ sep.direction), 0.0)
        a = params.deceleration
        # S_p(f toward, f speed) <= d: (toward^2 / 2a) f^2 + (v_h speed / a + toward T_r) f <= slack
        slack = sep.distance - (rest - stop_margin)
        factor = min(_largest_root(slack, toward * toward / (2.0 * a),
                                   sep.v_h * speed / a + toward * params.latency), 1.0)
        if factor < scale:
            scale, binding = factor, sep
            required = protective_separation(toward, sep.v_h, params, sep.z_d, z_r, speed)
    if stop is not None:
        sep = stop[1]
        resume = protective_separation(0.0, sep.v_h, params, sep.z_d, z_r) + params.resume_margin
        return LimitResult(np.zeros(3), 0.0, True, sep.track_id, sep.distance, resume)
    if binding is None:
        nearest = min(seps, key=lambda p: p.distance)
        toward = max(float(v_map @ nearest.direction), 0.0)
        return LimitResult(twist, 1.0, False, nearest.track_id, nearest.distance,
                           protective_separation(toward, nearest.v_h, params, nearest.z_d, z_r, speed))
    return LimitResult(twist * scale, scale, False, binding.track_id, binding.distance, required)


@dataclass(frozen=True)
class SeparationStatus:
    """What the guard did last (:meth:`SeparationGuard.status`).

    Attributes:
        state: ``clear``, ``limiting`` (the command was scaled down) or ``stopped`` (the base stands
            until the person is clear).
        scale: The factor applied to the last command, 0..1.
        nearest_track: The person who limits or stops the base, else the nearest; None with nobody.
        distance: That person's separation :math:`d`, m (inf with nobody).
        required: Their protective separation (stopped: the separation at which the base
            resumes), m.
        limited_time: Time the guard changed a command the robot was given (scaled or stopped), s.
        stops: Times the guard stopped a base that was asked to move.
        exempt: The exempt track ids.
    """

    state: str = "clear"
    scale: float = 1.0
    nearest_track: int | None = None
    distance: float = math.inf
    required: float = 0.0
    limited_time: float = 0.0
    stops: int = 0
    exempt: tuple[int, ...] = field(default_factory=tuple)


class SeparationGuard:
    """The guard a backend holds: :func:`limit_twist` with the resume hysteresis and the counts.

    Hysteresis: once some person has :math:`S_p(0) > d`, the base stands (state ``stopped``)
    until every person is at least ``resume_margin`` beyond :math:`S_p(0)`; then the command is
    scaled again (``limiting``) and passes unchanged once nobody constrains it (``clear``). The
    state follows every call, a zero command's too; :attr:`SeparationStatus.limited_time` and
    :attr:`SeparationStatus.stops` count only commands that asked the base to move.

    Args:
        params: The constants.
        enabled: False passes every command unchanged (status ``clear``).
        allow_exempt: False ignores :meth:`set_exempt` (nobody is ever exempt).
    """

    def __init__(self, params: SeparationParams, enabled: bool = True, allow_exempt: bool = True) -> None:
        self.params = params
        self.enabled = bool(enabled)
        self.allow_exempt = bool(allow_exempt)
        self._exempt: tuple[int, ...] = ()
        self._status = SeparationStatus()
        self._stopped = False
        self._episode_counted = False  # this stop already withheld a command (counted in stops)
        self._last: tuple[float, bool] | None = None  # (time, the command was changed) of the last call

    @classmethod
    def from_config(cls, config: Config, footprint_radius: float | None = None) -> SeparationGuard:
        """The guard of ``config.separation`` (see :meth:`SeparationParams.from_config`)."""
        sep = config.separation
        return cls(SeparationParams.from_config(config, footprint_radius), sep.enabled, sep.exempt_co_carrier)

    def set_exempt(self, track_ids: Iterable[int]) -> None:
        """Leaves ``track_ids`` out from now on (an empty iterable: nobody is exempt; ignored
        without ``allow_exempt``)."""
        self._exempt = tuple(sorted({int(t) for t in track_ids})) if self.allow_exempt else ()
        self._status = dataclasses.replace(self._status, exempt=self._exempt)

    def status(self) -> SeparationStatus:
        """What the last call decided, and the counts so far."""
        return self._status

    def limit(self, cmd: ArrayLike, now: float, pose: ArrayLike, pose_cov: ArrayLike | None,
              persons: Sequence[Person]) -> np.ndarray:
        """The command to send instead of ``cmd`` (``base_link``) at ``now``."""
        twist = np.array(cmd, dtype=float).reshape(-1)[:3]
        if twist.size != 3 or not np.all(np.isfinite(twist)):
            twist = np.zeros(3)
        if not self.enabled:
            return twist
        margin = self.params.resume_margin if self._stopped else 0.0
        result = limit_twist(twist, pose, persons, self.params, now=now, pose_cov=pose_cov,
                             exempt=self._exempt, stop_margin=margin)
        self._enter(result.stopped)
        moving = bool(np.any(twist != 0.0))
        changed = moving and result.scale < 1.0
        state = "stopped" if result.stopped else ("limiting" if changed else "clear")
        self._record(float(now), state, result.scale if moving else 1.0, result.track_id, result.distance,
                     result.required, changed, moving and result.stopped)
        return result.cmd

    def hold_navigation(self, velocity: ArrayLike, now: float, pose: ArrayLike, pose_cov: ArrayLike | None,
                        persons: Sequence[Person], resume_speed: float) -> bool:
        """For a navigation the guard cannot scale (Nav2 drives the base): True while it must stand.

        It stops when the measured ``velocity`` (``base_link``) toward some person needs more
        than that person's separation (or :math:`S_p(0)` does), and resumes once the base could
        drive at ``resume_speed`` straight at every person with ``resume_margin`` to spare (so a
        resumed navigation does not stop again as soon as it speeds up).
        """
        if not self.enabled:
            return False
        paused = self._stopped
        if paused:
            probe = resume_speed
            margin = self.params.resume_margin
        else:
            probe, margin = 0.0, 0.0
        vel = np.array(velocity, dtype=float).reshape(-1)[:3]
        if vel.size != 3 or not np.all(np.isfinite(vel)):
            vel = np.zeros(3)
        pose_arr = np.asarray(pose, dtype=float).reshape(-1)
        if pose_arr.size < 3 or not np.all(np.isfinite(pose_arr[:3])):
            hold, worst = True, None
        else:
            c, s = math.cos(pose_arr[2]), math.sin(pose_arr[2])
            v_map = np.array([c * vel[0] - s * vel[1], s * vel[0] + c * vel[1]])
            z_r = self.params.localization_sigma_z * position_sigma(pose_cov)
            hold, worst = False, None
            speed = probe if paused else float(np.hypot(v_map[0], v_map[1]))
            for sep in person_separations(pose_arr, persons, self.params, now=now, exempt=self._exempt):
                toward = probe if paused else max(float(v_map @ sep.direction), 0.0)
                need = protective_separation(toward, sep.v_h, self.params, sep.z_d, z_r, speed) + margin
                if worst is None or sep.distance - need < worst[0]:
                    worst = (sep.distance - need, sep, need)
                hold = hold or not need <= sep.distance
        self._enter(hold)
        track, dist, need = (None, math.inf, 0.0) if worst is None else (worst[1].track_id, worst[1].distance,
                                                                        worst[2])
        self._record(float(now), "stopped" if hold else "clear", 0.0 if hold else 1.0, track, dist, need,
                     hold, hold)
        return hold

    def _enter(self, stopped: bool) -> None:
        """The stop state of this call (a new stop is a new episode)."""
        if stopped and not self._stopped:
            self._episode_counted = False
        self._stopped = stopped

    def _record(self, now: float, state: str, scale: float, track: int | None, distance: float,
                required: float, changed: bool, withheld: bool) -> None:
        limited = self._status.limited_time
        if self._last is not None and self._last[1]:
            limited += min(max(now - self._last[0], 0.0), MAX_INTERVAL)
        stops = self._status.stops
        if withheld and not self._episode_counted:
            stops += 1
            self._episode_counted = True
        self._last = (now, changed)
        self._status = SeparationStatus(state, float(scale), track, float(distance), float(required),
                                        limited, stops, self._exempt)

