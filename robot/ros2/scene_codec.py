"""The scene model M on ROS 2 topics, with standard messages only.

Encoding (the scene model of paper Eqs. 1-3):

- **Persons**: one ``sensor_msgs/PointCloud2`` in ``map``, one point per observed keypoint, fields
  ``x y z`` (float32), ``track_id`` (uint32), ``keypoint`` (uint16, COCO index), ``vx vy vz``
  (float32, the track's root velocity, repeated on each of its points), ``pos_var`` and
  ``vel_var`` (float32, mean of the diagonal of the root position / velocity covariance; Alg. 1's
  covariance inflation needs them). Unobserved (NaN) keypoints have no point. RViz shows the cloud
  as is; any PointCloud2 tool can read it.
- **Objects**: ``geometry_msgs/PoseArray`` (RViz-visible poses on the ground plane) plus a
  ``std_msgs/String`` JSON sidecar, same header stamp, with one entry per pose in the same order:
  ``{"stamp": {"sec", "nanosec"}, "frame_id": f, "objects": [{"id", "class", "size",
  "confidence", "mesh", "stamp", "covariance"}]}``, read with the bounds of every input
  (:mod:`anticipate.validation`: a malformed sidecar names its first bad key). Standard messages
  have no typed object list (vision_msgs is not available); JSON keeps ids and classes explicit
  and is trivially read from any language.
- **Robot**: ``geometry_msgs/PoseWithCovarianceStamped`` in ``map`` on a topic of its own
  (``/sensor_network/robot_pose``; AMCL is re-seeded from it only through
  :mod:`~anticipate.robot.ros2.initial_pose_relay`).
- **Goal**: the anticipated goal as ``geometry_msgs/PoseStamped``; **virtual cloud**: Alg. 1's
  points as a float32 x/y/z ``sensor_msgs/PointCloud2``.

Every function here is pure (message classes, no node); :class:`SceneAssembler` turns the latest
messages back into a :class:`~anticipate.scene.SceneModel`. RViz markers of the scene model are
in :mod:`~anticipate.robot.ros2.markers`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from anticipate.errors import ValidationError
from anticipate.robot.model import TIAGO
from anticipate.robot.ros2.messages import (
    MalformedMessage,
    check_frame,
    make_header,
    make_pose_stamped,
    make_pose_with_covariance,
    parse_pose_with_covariance,
    pose2d_to_pose,
    pose_to_pose2d,
    stamp_to_sec,
)
from anticipate.robot.ros2.sensor_messages import pack_cloud, unpack_cloud, xyz_to_cloud
from anticipate.scene import NUM_KEYPOINTS, ObjectClass, Person, RobotModelState, SceneModel, SceneObject
from anticipate.validation import (
    REQUIRED,
    Rule,
    bounded,
    choice,
    describe,
    from_mapping,
    renamed,
    ruled,
    sequence,
    vector,
)

__all__ = [
    "PERSON_CLOUD_DTYPE",
    "encode_persons",
    "decode_persons",
    "encode_objects",
    "decode_objects",
    "encode_robot_estimate",
    "decode_robot_estimate",
    "encode_goal",
    "encode_virtual_cloud",
    "SceneAssembler",
    "MAX_SIDECAR_OBJECTS",
]

PERSON_CLOUD_DTYPE = np.dtype({
    "names": ["x", "y", "z", "track_id", "vx", "vy", "vz", "pos_var", "vel_var", "keypoint"],
    "formats": [np.float32, np.float32, np.float32, np.uint32, np.float32, np.float32, np.float32,
                np.float32, np.float32, np.uint16],
    "offsets": [0, 4, 8, 12, 16, 20, 24, 28, 32, 36],
    "itemsize": 40,
})
"""Point layout of the persons cloud: 38 bytes of fields, padded to 40."""

MAX_SIDECAR_OBJECTS = 10_000
"""Most objects of one objects message (a sidecar with more is refused)."""


def _mean_var(cov: np.ndarray) -> float:
    cov = np.asarray(cov, dtype=float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        return 0.0
    return float(max(np.trace(cov) / 3.0, 0.0))


# ---- persons --------------------------------------------------------------------------------
def encode_persons(persons: Sequence[Person], stamp: float, frame_id: str = "map") -> PointCloud2:
    """Persons as one cloud, one point per finite keypoint (see the module docstring)."""
    chunks = []
    for person in persons:
        kp = np.asarray(person.keypoints, dtype=float).reshape(-1, 3)
        ok = np.flatnonzero(np.all(np.isfinite(kp), axis=1))
        vel = np.asarray(person.velocity, dtype=float).reshape(3)
        if not np.all(np.isfinite(vel)):
            vel = np.zeros(3)
        arr = np.zeros(len(ok), dtype=PERSON_CLOUD_DTYPE)
        arr["x"], arr["y"], arr["z"] = kp[ok, 0], kp[ok, 1], kp[ok, 2]
        arr["track_id"] = int(person.track_id)
        arr["keypoint"] = ok
        arr["vx"], arr["vy"], arr["vz"] = vel
        arr["pos_var"] = _mean_var(person.position_cov)
        arr["vel_var"] = _mean_var(person.velocity_cov)
        chunks.append(arr)
    points = np.concatenate(chunks) if chunks else np.zeros(0, dtype=PERSON_CLOUD_DTYPE)
    return pack_cloud(points, frame_id, stamp)


def _whole(values: np.ndarray, field: str) -> np.ndarray:
    """The integer values of a cloud field (any datatype) as int64; a fraction is cut off.

    Raises:
        MalformedMessage: A value that is no finite number within +-2**53.
    """
    if values.dtype.kind == "f" and not np.all(np.isfinite(values) & (np.abs(values) <= 2.0**53)):
        raise MalformedMessage(f"persons cloud: {field} is not a finite whole number")
    return values.astype(np.int64)


def decode_persons(msg: PointCloud2, num_keypoints: int = NUM_KEYPOINTS,
                   frame_id: str | None = "map") -> list[Person]:
    """Persons of a cloud made by :func:`encode_persons`, by ascending track id.

    Missing keypoints are NaN rows. Raises :class:`MalformedMessage` on a wrong frame, a cloud
    :func:`~anticipate.robot.ros2.sensor_messages.unpack_cloud` refuses (missing fields among
    them), a track id or keypoint index that is no finite whole number, or a keypoint index
    ``>= num_keypoints``; points with NaN coordinates are skipped.
    """
    if frame_id is not None:
        check_frame(msg.header, frame_id, "persons cloud")
    arr = unpack_cloud(msg, ("x", "y", "z", "track_id", "keypoint", "vx", "vy", "vz"))
    stamp = stamp_to_sec(msg.header.stamp)
    if len(arr) == 0:
        return []
    kidx = _whole(arr["keypoint"], "keypoint")
    if np.any(kidx < 0) or np.any(kidx >= num_keypoints):
        raise MalformedMessage(f"persons cloud: keypoint index out of 0..{num_keypoints - 1}")
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(float)
    vel = np.stack([arr["vx"], arr["vy"], arr["vz"]], axis=1).astype(float)
    names = arr.dtype.names or ()
    has_var = all(n in names and arr[n].ndim == 1 for n in ("pos_var", "vel_var"))  # else not used
    persons = []
    tids = _whole(arr["track_id"], "track_id")
    for tid in np.unique(tids):
        rows = np.flatnonzero((tids == tid) & np.all(np.isfinite(xyz), axis=1))
        if len(rows) == 0:
            continue
        kp = np.full((num_keypoints, 3), np.nan)
        kp[kidx[rows]] = xyz[rows]
        v = vel[rows[0]] if np.all(np.isfinite(vel[rows[0]])) else np.zeros(3)
        pos_cov = vel_cov = np.zeros((3, 3))
        if has_var:
            pv, vv = float(arr["pos_var"][rows[0]]), float(arr["vel_var"][rows[0]])
            pos_cov = np.eye(3) * (pv if math.isfinite(pv) and pv > 0 else 0.0)
            vel_cov = np.eye(3) * (vv if math.isfinite(vv) and vv > 0 else 0.0)
        persons.append(Person(track_id=int(tid), keypoints=kp, velocity=v.copy(), stamp=stamp,
                              velocity_cov=vel_cov, position_cov=pos_cov))
    return persons


# ---- objects --------------------------------------------------------------------------------
def encode_objects(objects: Sequence[SceneObject], stamp: float, frame_id: str = "map"
                   ) -> tuple[PoseArray, String]:
    """Objects as a ``PoseArray`` and its JSON sidecar (see the module docstring)."""
    header = make_header(frame_id, stamp)
    poses = PoseArray(header=header)
    entries = []
    for obj in objects:
        poses.poses.append(pose2d_to_pose(obj.pose))
        cov = np.asarray(obj.covariance, dtype=float)
        entries.append({
            "id": obj.object_id, "class": ObjectClass(obj.cls).value,
            "size": [float(v) for v in obj.size], "confidence": float(obj.confidence),
            "mesh": obj.mesh, "stamp": float(obj.stamp),
            "covariance": cov.tolist() if cov.shape == (3, 3) and np.all(np.isfinite(cov))
            else None,
        })
    meta = {"stamp": {"sec": header.stamp.sec, "nanosec": header.stamp.nanosec},
            "frame_id": frame_id, "objects": entries}
    return poses, String(data=json.dumps(meta, separators=(",", ":")))


class _SidecarError(ValidationError):
    """A sidecar the validator rejected; :func:`_read_sidecar` raises it as :class:`MalformedMessage`."""


@dataclass(frozen=True)
class _SidecarStamp:
    sec: int = bounded(REQUIRED, -(2**31), 2**31 - 1, unit="s")
    nanosec: int = bounded(REQUIRED, 0, 2**32 - 1, unit="ns")


_COVARIANCE = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class _SidecarObject:
    """One entry of the sidecar's ``objects`` (the module docstring)."""

    object_id: str = renamed(REQUIRED, "id")
    cls: str = choice(REQUIRED, [c.value for c in ObjectClass], key="class")
    size: tuple[float, float, float] = vector(REQUIRED, 1e-6, 1e3, what="numbers [length, width, height]",
                                              unit="m")
    confidence: float = bounded(1.0, 0.0, 1.0)
    mesh: Any = ""
    """The mesh's name (text, possibly empty: checked by :func:`_read_sidecar`)."""
    stamp: float | None = bounded(None, 0.0, 2.0**32, unit="s")
    """The estimate's time (None or 0: the header's)."""
    covariance: _COVARIANCE | None = ruled(None, Rule(what="rows of 3 numbers"))


@dataclass(frozen=True)
class _Sidecar:
    stamp: _SidecarStamp
    frame_id: str
    objects: tuple[_SidecarObject, ...] = sequence((), max_items=MAX_SIDECAR_OBJECTS, what="objects")


def _read_sidecar(meta: String) -> _Sidecar:
    """The sidecar's JSON, validated by :mod:`anticipate.validation` against the schema above.

    Raises:
        MalformedMessage: Not JSON (or nested too deep to parse), or not the schema.
    """
    try:
        data = json.loads(meta.data)
    except (ValueError, RecursionError) as exc:
        raise MalformedMessage(f"objects sidecar: not JSON ({type(exc).__name__}: {exc})") from None
    try:
        sidecar = from_mapping(_Sidecar, data, source="objects sidecar", error=_SidecarError)
    except _SidecarError as exc:
        raise MalformedMessage(str(exc)) from None
    for i, entry in enumerate(sidecar.objects):
        if not isinstance(entry.mesh, str):
            raise MalformedMessage(f"objects sidecar: objects[{i}].mesh: expected text, got {describe(entry.mesh)}")
    return sidecar


def _same_stamp(sidecar: _Sidecar, poses: PoseArray) -> bool:
    return (sidecar.stamp.sec, sidecar.stamp.nanosec) == (poses.header.stamp.sec, poses.header.stamp.nanosec)


def decode_objects(poses: PoseArray, meta: String, frame_id: str | None = "map"
                   ) -> list[SceneObject]:
    """Objects from a ``PoseArray`` and its sidecar; they must carry the same stamp and count.

    Raises:
        MalformedMessage: A wrong frame, a sidecar that is not the module docstring's JSON (the
            dotted key of the first problem), another stamp or count than the poses', a bad pose.
    """
    if frame_id is not None:
        check_frame(poses.header, frame_id, "objects PoseArray")
    sidecar = _read_sidecar(meta)
    if not _same_stamp(sidecar, poses):
        raise MalformedMessage("objects sidecar: stamp differs from the PoseArray's")
    if len(sidecar.objects) != len(poses.poses):
        raise MalformedMessage(f"objects sidecar: {len(sidecar.objects)} entries for {len(poses.poses)} poses")
    stamp = stamp_to_sec(poses.header.stamp)
    return [SceneObject(object_id=entry.object_id, cls=ObjectClass(entry.cls),
                        pose=pose_to_pose2d(pose, f"object {i}"), size=entry.size, stamp=entry.stamp or stamp,
                        covariance=np.eye(3) * 1e-4 if entry.covariance is None else np.array(entry.covariance),
                        confidence=entry.confidence, mesh=entry.mesh)
            for i, (pose, entry) in enumerate(zip(poses.poses, sidecar.objects, strict=True))]


# ---- robot, goal, virtual cloud ------------------------------------------------------------
def encode_robot_estimate(robot: RobotModelState, frame_id: str = "map") -> PoseWithCovarianceStamped:
    return make_pose_with_covariance(robot.pose, robot.covariance, frame_id, robot.stamp)


def decode_robot_estimate(msg: PoseWithCovarianceStamped, frame_id: str | None = "map",
                          footprint_radius: float = TIAGO.footprint_radius) -> RobotModelState:
    """The sensor network's robot estimate; velocity is not part of the message (zeros)."""
    pose, cov, stamp = parse_pose_with_covariance(msg, frame_id)
    return RobotModelState(pose=pose, velocity=np.zeros(3), stamp=stamp, covariance=cov,
                           footprint_radius=footprint_radius)


def encode_goal(pose2d: Sequence[float] | np.ndarray, stamp: float, frame_id: str = "map") -> PoseStamped:
    """The anticipated goal (Alg. 2 or 3) as a ``PoseStamped``."""
    return make_pose_stamped(pose2d, frame_id, stamp)


def encode_virtual_cloud(points: np.ndarray, stamp: float, frame_id: str = "base_link"
                         ) -> PointCloud2:
    """Alg. 1's ``(N, 3)`` points as a float32 x/y/z cloud; ``N = 0`` gives an empty cloud."""
    return xyz_to_cloud(points, frame_id, stamp)


# ---- assembling the scene model -------------------------------------------------------------
class SceneAssembler:
    """Keeps the latest persons, objects and robot estimate and builds the scene model.

    Feed it decoded messages (the ``on_*`` methods raise :class:`MalformedMessage` for bad ones,
    leaving the previous value in place). The PoseArray and its sidecar are paired by stamp,
    whichever arrives first.
    """

    def __init__(self, frame_id: str = "map", num_keypoints: int = NUM_KEYPOINTS,
                 footprint_radius: float = TIAGO.footprint_radius) -> None:
        self.frame_id = frame_id
        self.num_keypoints = num_keypoints
        self.footprint_radius = footprint_radius
        self.persons: list[Person] = []
        self.persons_stamp = 0.0
        self.objects: list[SceneObject] = []
        self.objects_stamp = 0.0
        self.robot: RobotModelState | None = None
        self._pending_poses: PoseArray | None = None
        self._pending_meta: String | None = None

    def on_persons(self, msg: PointCloud2) -> None:
        self.persons = decode_persons(msg, self.num_keypoints, self.frame_id)
        self.persons_stamp = stamp_to_sec(msg.header.stamp)

    def on_objects(self, msg: PoseArray) -> None:
        check_frame(msg.header, self.frame_id, "objects PoseArray")
        self._pending_poses = msg
        self._try_pair()

    def on_objects_meta(self, msg: String) -> None:
        self._pending_meta = msg
        self._try_pair()

    def on_robot(self, msg: PoseWithCovarianceStamped) -> None:
        self.robot = decode_robot_estimate(msg, self.frame_id, self.footprint_radius)

    def _try_pair(self) -> None:
        if self._pending_poses is None or self._pending_meta is None:
            return
        try:
            same = _same_stamp(_read_sidecar(self._pending_meta), self._pending_poses)
        except MalformedMessage:
            self._pending_meta = None
            raise
        if not same:
            return  # the partner of the newer one is still on its way
        poses, meta = self._pending_poses, self._pending_meta
        self._pending_poses = self._pending_meta = None
        self.objects = decode_objects(poses, meta, self.frame_id)
        self.objects_stamp = stamp_to_sec(poses.header.stamp)

    def scene_model(self) -> SceneModel:
        stamps = [self.persons_stamp, self.objects_stamp, self.robot.stamp if self.robot else 0.0]
        return SceneModel(stamp=max(stamps), persons=list(self.persons), robot=self.robot,
                          objects=list(self.objects))
