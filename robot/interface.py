"""The robot interface: everything a behavior may ask of the robot (``docs/architecture.md``).

One abstract class, two backends (``anticipate.sim.backend.PyBulletRobot`` and
``anticipate.robot.ros2.backend.Ros2Robot``). No backend type leaks through it: arguments and results are
numpy arrays, floats and the dataclasses of this module and of :mod:`anticipate.scene`.

Nothing here blocks a tick. Quick calls return at once; long actions (navigation, arm motions,
grippers, head) return an :class:`ActionHandle` that a behavior polls on later ticks and cancels
from ``terminate``.

Frames: ``map`` for the robot pose and the scene model, ``base_link`` for end-effector poses,
arm Cartesian targets, laser points and the virtual obstacle cloud (REP-103/105).
"""

from __future__ import annotations

import abc
import enum
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from anticipate.robot.model import TIAGO
from anticipate.robot.separation import SeparationStatus
from anticipate.scene import SceneModel, StaticMap

__all__ = [
    "ARMS",
    "ActionState",
    "ActionStatus",
    "ActionHandle",
    "FinishedHandle",
    "NavigationHandle",
    "CameraIntrinsics",
    "RGBDFrame",
    "LaserScan",
    "RobotState",
    "RobotInterface",
    "SeparationStatus",
]

ARMS: tuple[str, str] = ("left", "right")
"""Arm names of the dual-arm robot; a single-arm robot has only ``right``."""


class ActionState(enum.Enum):
    """Lifecycle of a long action."""

    PENDING = "pending"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def done(self) -> bool:
        return self in (ActionState.SUCCEEDED, ActionState.FAILED, ActionState.CANCELLED)


@dataclass
class ActionStatus:
    """What a poll of an action tells.

    Attributes:
        state: Where the action is in its lifecycle.
        progress: 0..1 where it can be told (fraction of a trajectory, of a path).
        message: Human-readable feedback ("12.3 m to go", "IK failed for left arm").
        failure: On FAILED, a short stable name a tree can branch on (``goal_in_collision``,
            ``no_progress``, ``ik_unreachable``, ``grasp_slipped``...).
    """

    state: ActionState
    progress: float = 0.0
    message: str = ""
    failure: str | None = None


class ActionHandle(abc.ABC):
    """A long action started on the robot: poll :meth:`status`, stop it with :meth:`cancel`."""

    @abc.abstractmethod
    def status(self) -> ActionStatus:
        """Current status; never blocks."""

    @abc.abstractmethod
    def cancel(self) -> None:
        """Stops the action (idempotent; no-op when already done)."""

    @property
    def done(self) -> bool:
        return self.status().state.done


class FinishedHandle(ActionHandle):
    """An action that ended as soon as it was asked: a failure found before moving, or nothing to do.

    Args:
        status: The final status every :meth:`status` call returns.
    """

    def __init__(self, status: ActionStatus) -> None:
        self._status = status

    def status(self) -> ActionStatus:
        return self._status

    def cancel(self) -> None:
        """Nothing to stop."""


class NavigationHandle(ActionHandle):
    """A running navigation whose goal can move while it runs (what :meth:`RobotInterface.navigate_to`
    returns)."""

    @abc.abstractmethod
    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal ``(x, y, theta)`` in ``map`` of this navigation; ignored once it is done
        or when ``goal`` is not three finite numbers."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels (OpenCV convention)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_fov(cls, width: int, height: int, vertical_fov_deg: float) -> CameraIntrinsics:
        f = 0.5 * height / np.tan(np.radians(vertical_fov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)


@dataclass
class RGBDFrame:
    """One RGB-D image with what is needed to back-project it.

    Attributes:
        rgb: ``(H, W, 3)`` uint8.
        depth: ``(H, W)`` float32 metres along the optical axis; NaN where invalid (REP-118;
            readers treat 0 as invalid too, as some drivers still write it).
        intrinsics: Pinhole model.
        camera_pose: ``(4, 4)`` pose of the optical frame (z forward, x right, y down) in
            ``frame_id``.
        frame_id: ``map`` for an external sensor, ``base_link`` for the head camera.
        stamp: Capture time.
        camera: Name of the camera.
        segmentation: ``(H, W)`` int32 instance ids where the source provides them (the
            simulator); a real camera leaves it None and a detector provides masks instead.
        instance_labels: Map from segmentation id to ``(class, object id)`` for the simulator.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    camera_pose: np.ndarray
    frame_id: str
    stamp: float
    camera: str = ""
    segmentation: np.ndarray | None = None
    instance_labels: dict[int, tuple[str, str]] = field(default_factory=dict)


@dataclass
class LaserScan:
    """A planar laser scan in ``base_link`` (sensor_msgs/LaserScan semantics).

    ``ranges[i]`` is along ``angle_min + i * angle_increment``; ``inf`` means no return within
    ``range_max``. ``origin`` is the scanner position ``(x, y, z)`` in ``base_link``.
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    stamp: float
    origin: tuple[float, float, float] = (0.2, 0.0, 0.1)

    def points(self) -> np.ndarray:
        """``(N, 2)`` returns in ``base_link`` (finite ranges only)."""
        r = np.asarray(self.ranges, dtype=float)
        ang = self.angle_min + self.angle_increment * np.arange(len(r))
        ok = np.isfinite(r) & (r >= self.range_min) & (r < self.range_max)
        x = self.origin[0] + r[ok] * np.cos(ang[ok])
        y = self.origin[1] + r[ok] * np.sin(ang[ok])
        return np.stack([x, y], axis=1)


@dataclass
class RobotState:
    """The robot's own view of itself.

    Attributes:
        pose: ``(x, y, theta)`` in ``map`` (localization: odometry corrected by the sensor network).
        velocity: ``(v_x, v_y, omega)`` in ``base_link`` (measured).
        joint_positions: By joint name, rad or m.
        ee_poses: By arm, ``(4, 4)`` pose of the gripper's grasp frame in ``base_link``.
        stamp: Time of the newest of these values.
        pose_stamp: Time of the pose alone (staleness checks use it).
    """

    pose: np.ndarray
    velocity: np.ndarray
    joint_positions: dict[str, float]
    ee_poses: dict[str, np.ndarray]
    stamp: float
    pose_stamp: float

    def ee_position(self, arm: str) -> np.ndarray:
        return np.asarray(self.ee_poses[arm])[:3, 3].copy()


class RobotInterface(abc.ABC):
    """What leaves may call. Every method returns promptly."""

    #: Arms this robot has.
    arms: tuple[str, ...] = ARMS
    #: Base footprint radius, m (the TIAGo++-class robot's unless a backend knows its robot).
    footprint_radius: float = TIAGO.footprint_radius

    # ---- clock and time ----------------------------------------------------------------
    @abc.abstractmethod
    def now(self) -> float:
        """Backend clock, seconds (simulated time in PyBullet, ROS time on the robot)."""

    @abc.abstractmethod
    def spin(self, duration: float) -> None:
        """Lets the backend run for ``duration`` seconds of its own clock.

        The simulator steps physics, people and sensors; the ROS 2 backend processes callbacks
        and sleeps. Runners call this between ticks; leaves never do.
        """

    # ---- state --------------------------------------------------------------------------
    @abc.abstractmethod
    def state(self) -> RobotState:
        """Latest robot state."""

    @abc.abstractmethod
    def scene_model(self) -> SceneModel:
        """Latest scene model M from the sensor network (persons, robot, objects)."""

    @abc.abstractmethod
    def static_map(self) -> StaticMap:
        """Occupancy of walls and fixed obstacles."""

    # ---- base -----------------------------------------------------------------------------
    @abc.abstractmethod
    def set_base_velocity(self, vx: float, vy: float, omega: float) -> np.ndarray:
        """Commands the omnidirectional base in ``base_link``; returns the command after clipping
        to the robot's limits and the separation guard (see :meth:`separation_status`). Stale
        state (no fresh pose) makes the backend send zero."""

    def stop_base(self) -> None:
        """Zero base velocity."""
        self.set_base_velocity(0.0, 0.0, 0.0)

    @abc.abstractmethod
    def navigate_to(self, goal: ArrayLike, *, tolerance: float | None = None,
                    yaw_tolerance: float | None = None) -> ActionHandle:
        """Starts navigation to ``goal`` ``(x, y, theta)`` in ``map`` through the cost map
        (laser plus the virtual obstacle cloud). A backend whose navigation can move a running
        goal returns a :class:`NavigationHandle`; one that cannot (a plain action server) returns
        an :class:`ActionHandle` and the caller restarts the navigation instead."""

    @abc.abstractmethod
    def separation_status(self) -> SeparationStatus:
        """The speed-and-separation guard (:mod:`anticipate.robot.separation`) that every base
        velocity this backend commands passes through, its own navigation's too: its state
        (``clear``, ``limiting``, ``stopped``), the person it acts for and its counts."""

    @abc.abstractmethod
    def set_separation_exempt(self, track_ids: Iterable[int]) -> None:
        """Leaves the persons of ``track_ids`` out of the guard (the co-carrier while co-carrying;
        an empty iterable: nobody). Ignored when ``separation.exempt_co_carrier`` is off."""

    @abc.abstractmethod
    def publish_virtual_obstacles(self, points: np.ndarray, stamp: float) -> None:
        """Hands Alg. 1's point cloud ``(N, 3)`` in ``base_link`` to the local cost map as one
        more obstacle source (an empty array clears it)."""

    # ---- arms and grippers -------------------------------------------------------------
    @abc.abstractmethod
    def move_arm_joints(self, targets: Mapping[str, Sequence[float]],
                        duration: float | None = None) -> ActionHandle:
        """Joint-space motion of one or both arms: ``{arm: 7 joint positions}``, jerk-limited,
        all arms finishing together (``duration`` given or the fastest feasible)."""

    @abc.abstractmethod
    def move_arm_cartesian(self, paths: Mapping[str, Sequence[np.ndarray]],
                           speed: float | None = None) -> ActionHandle:
        """Cartesian path per arm: ``{arm: [T_1, T_2, ...]}``, each a ``(4, 4)`` grasp-frame pose
        in ``base_link``, followed in order by IK within joint limits. Fails with
        ``ik_unreachable`` before moving if any waypoint has no IK solution."""

    @abc.abstractmethod
    def arm_joint_names(self, arm: str) -> list[str]:
        """The 7 joint names of ``arm``, shoulder to wrist."""

    @abc.abstractmethod
    def set_grippers(self, arms: Sequence[str], closed: bool) -> ActionHandle:
        """Opens or closes the grippers of ``arms``."""

    @abc.abstractmethod
    def grasp_detected(self, arm: str) -> bool:
        """True while the gripper of ``arm`` holds something (closed on an object, not empty)."""

    @abc.abstractmethod
    def set_compliance(self, enabled: bool, payload_kg: float = 0.0) -> None:
        """Arms to gravity compensation with low stiffness, holding ``payload_kg`` (shared between
        the arms), or back to position control holding the current configuration."""

    @abc.abstractmethod
    def compliance_enabled(self) -> bool:
        """Whether the arms are compliant."""

    # ---- head and sensors --------------------------------------------------------------
    @abc.abstractmethod
    def look_at(self, point: ArrayLike, frame: str = "map") -> ActionHandle:
        """Points the head camera at ``point`` ``(x, y, z)``."""

    @abc.abstractmethod
    def rgbd(self) -> RGBDFrame | None:
        """The newest head-camera RGB-D frame (captured on demand or at the backend's rate)."""

    @abc.abstractmethod
    def laser_scan(self) -> LaserScan | None:
        """The newest 2D laser scan."""

    # ---- user interaction ----------------------------------------------------------------
    def touchscreen_input(self) -> dict | None:
        """The baseline's touchscreen: what the person entered (``{"table": id, "side": +1|-1}``)
        or None while nothing was entered. Backends without a touchscreen return None."""
        return None

    def close(self) -> None:
        """Releases the backend's resources (a backend that holds none keeps this default)."""
        return None
