"""The run's data as ROS 2 messages for ``run.mcap``: plain dicts that ``mcap_ros2`` serialises
with the schemas of :mod:`anticipate.app.mcap_recording.schemas` (pure: no node, no rclpy).

The messages the ROS 2 backend also sends are built by its builders
(:mod:`anticipate.robot.ros2.messages`, ``sensor_messages``, ``scene_codec``, ``tf_messages``,
``snapshot_messages``) and turned into dicts by :func:`to_plain`; the others (the cost map, the
plan) are built here. The scene's markers are :mod:`anticipate.app.mcap_recording.markers`.

- :func:`base_transforms`: ``map -> odom`` and ``odom -> base_link`` (REP-105) from the robot's
  pose in ``map`` and its odometry;
- :func:`costmap_message`: a :class:`~anticipate.control.costmap.LocalCostmap`'s cost (0 free
  .. 1 lethal) as an ``OccupancyGrid`` in ``map``: cell value ``round(100 * cost)``, so lethal
  cells are 100 and the inflation decays from :data:`~anticipate.control.costmap.MAX_INFLATED_COST`
  (90) to 0;
- :func:`behaviour_tree_message`: the tree's snapshot, the fields of
  :func:`~anticipate.robot.ros2.snapshot_messages.behaviour_fields` for every behaviour.
"""

from __future__ import annotations

import functools
import math
import uuid
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import py_trees

from anticipate.geometry import se2_compose, se2_inverse, se2_matrix_3d
from anticipate.robot.ros2.messages import make_header, make_joint_state, make_odometry, sec_to_stamp
from anticipate.robot.ros2.scene_codec import encode_persons, encode_virtual_cloud
from anticipate.robot.ros2.sensor_messages import static_map_to_grid
from anticipate.robot.ros2.snapshot_messages import behaviour_fields, blackboard_on_visited_path, walk
from anticipate.robot.ros2.tf_messages import make_tf_message
from anticipate.scene import Person, StaticMap
from anticipate.se3 import Matrix

__all__ = [
    "to_plain",
    "stamp",
    "header",
    "clock_message",
    "base_transforms",
    "tf_message",
    "odometry_message",
    "joint_state_message",
    "map_message",
    "costmap_values",
    "costmap_message",
    "persons_message",
    "virtual_cloud_message",
    "path_message",
    "behaviour_tree_message",
]


def to_plain(msg: Any) -> Any:
    """A ``rosidl`` message (or a list of them) as nested dicts and lists: fixed ``uint8`` arrays
    as bytes, other numpy arrays as lists; ``array.array`` values (``rosidl``'s sequences) are
    kept, ``mcap_ros2`` writes them as they are."""
    fields = getattr(type(msg), "_fields_and_field_types", None)
    if fields is None:
        if type(msg) is list:
            return [to_plain(v) for v in msg]
        if isinstance(msg, np.ndarray):
            return msg.tobytes() if msg.dtype == np.uint8 else msg.tolist()
        return msg
    # the slots behind the properties: reading them skips the properties' own code
    return {name: to_plain(getattr(msg, "_" + name)) for name in fields}


def stamp(t: float) -> dict:
    """``builtin_interfaces/Time`` of ``t`` s."""
    return to_plain(sec_to_stamp(t))


def header(frame_id: str, t: float) -> dict:
    """``std_msgs/Header``."""
    return to_plain(make_header(frame_id, t))


def clock_message(t: float) -> dict:
    """``rosgraph_msgs/Clock`` at ``t`` s."""
    return {"clock": stamp(t)}


def base_transforms(map_pose: Sequence[float] | np.ndarray, odom_pose: Sequence[float] | np.ndarray | None,
                    t: float, map_frame: str = "map", odom_frame: str = "odom",
                    base_frame: str = "base_link") -> list[tuple[str, str, float, Matrix]]:
    """``map -> odom`` and ``odom -> base_link`` at ``t`` so that ``base_link`` is at ``map_pose``
    ``(x, y, theta)`` in ``map`` and at ``odom_pose`` in ``odom`` (None: no odometry, ``odom`` is
    ``map``), as ``(parent, child, t, (4, 4))`` for :func:`tf_message`."""
    pose = np.asarray(map_pose, dtype=float)[:3]
    odom = pose if odom_pose is None else np.asarray(odom_pose, dtype=float)[:3]
    map_odom = se2_compose(pose, se2_inverse(odom))
    return [(map_frame, odom_frame, t, se2_matrix_3d(map_odom)), (odom_frame, base_frame, t, se2_matrix_3d(odom))]


def tf_message(transforms: Iterable[tuple[str, str, float, Matrix]]) -> dict:
    """``tf2_msgs/TFMessage`` of ``(parent, child, t, (4, 4))`` tuples."""
    return to_plain(make_tf_message(transforms))


def odometry_message(odom_pose: Sequence[float] | np.ndarray, velocity: Sequence[float] | np.ndarray, t: float,
                     odom_frame: str = "odom", base_frame: str = "base_link") -> dict:
    """``nav_msgs/Odometry``: the pose in ``odom``, the velocity ``(v_x, v_y, omega)`` in ``base_link``."""
    return to_plain(make_odometry(odom_pose, velocity, t, odom_frame, base_frame))


def joint_state_message(positions: Mapping[str, float], t: float) -> dict:
    """``sensor_msgs/JointState`` of the joints' positions."""
    return to_plain(make_joint_state(positions, t))


def map_message(static_map: StaticMap, t: float, frame_id: str = "map") -> dict:
    """``nav_msgs/OccupancyGrid`` of the static map (occupied 100, free 0)."""
    return to_plain(static_map_to_grid(static_map, frame_id, t))


def costmap_values(cost: np.ndarray) -> np.ndarray:
    """The ``OccupancyGrid`` cells ``(rows, cols)`` int8 of a cost array (0 .. 1): ``round(100 *
    cost)``, clipped to 0 .. 100 (non-finite: 100)."""
    c = np.asarray(cost, dtype=float)
    c = np.where(np.isfinite(c), c, 1.0)
    return np.clip(np.rint(100.0 * c), 0, 100).astype(np.int8)


def costmap_message(cost: np.ndarray, origin: Sequence[float] | np.ndarray, resolution: float, t: float,
                    frame_id: str = "map") -> dict:
    """``nav_msgs/OccupancyGrid`` of a local cost map (see the module): ``cost`` ``(rows, cols)``
    with row ``y`` and column ``x``, ``origin`` the corner of cell (0, 0) in ``frame_id``."""
    cells = costmap_values(cost)
    rows, cols = cells.shape
    return {"header": header(frame_id, t),
            "info": {"map_load_time": stamp(t), "resolution": float(resolution), "width": int(cols),
                     "height": int(rows),
                     "origin": {"position": {"x": float(origin[0]), "y": float(origin[1]), "z": 0.0},
                                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
            "data": cells.reshape(-1).tolist()}


def persons_message(persons: Sequence[Person], t: float, frame_id: str = "map") -> dict:
    """``sensor_msgs/PointCloud2``: every finite keypoint of every person, with its ``track_id``
    (:func:`~anticipate.robot.ros2.scene_codec.encode_persons`)."""
    return to_plain(encode_persons(persons, t, frame_id))


def virtual_cloud_message(points: np.ndarray, t: float, frame_id: str = "base_link") -> dict:
    """``sensor_msgs/PointCloud2`` float32 x/y/z of Alg. 1's cloud."""
    return to_plain(encode_virtual_cloud(points, t, frame_id))


def path_message(path: np.ndarray, t: float, frame_id: str = "map") -> dict:
    """``nav_msgs/Path`` of ``(N, 2)`` waypoints, each facing the next (the last the one before)."""
    xy = np.asarray(path, dtype=float).reshape(-1, 2)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    step = np.diff(xy, axis=0)
    yaw = np.arctan2(step[:, 1], step[:, 0]) if len(step) else np.zeros(0)
    yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)
    head = header(frame_id, t)
    poses = [{"header": head,
              "pose": {"position": {"x": float(x), "y": float(y), "z": 0.0},
                       "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * a), "w": math.cos(0.5 * a)}}}
             for (x, y), a in zip(xy, yaw, strict=True)]
    return {"header": head, "poses": poses}


@functools.lru_cache(maxsize=4096)
def _uuid(value: uuid.UUID | None) -> dict:
    """``unique_identifier_msgs/UUID`` (None: zero-filled); one dict per id, shared (only read)."""
    return {"uuid": bytes(16) if value is None else value.bytes}


def _behaviour(fields: dict) -> dict:
    out = dict(fields)
    for name in ("own_id", "parent_id", "tip_id", "current_child_id"):
        out[name] = _uuid(fields[name])
    out["child_ids"] = [_uuid(child) for child in fields["child_ids"]]
    out["blackboard_access"] = [{"key": key, "value": code} for key, code in fields["blackboard_access"]]
    return out


def behaviour_tree_message(root: py_trees.behaviour.Behaviour, visited: Collection[uuid.UUID], changed: bool,
                           statistics: Any = None, blackboard_clients: Collection[uuid.UUID] | None = None) -> dict:
    """``py_trees_ros_interfaces/BehaviourTree`` of the tree under ``root`` after a tick, as
    :func:`~anticipate.robot.ros2.snapshot_messages.tree_message` builds it.

    Args:
        root: The tree's root.
        visited: Ids of the behaviours that ran in the tick.
        changed: The ``changed`` flag (the visited path or a status on it changed).
        statistics: The tick's ``Statistics`` message
            (:class:`~anticipate.robot.ros2.snapshot_messages.TickStatistics`); None: zeros.
        blackboard_clients: Ids of the blackboard clients of the behaviours that ran: their keys
            and values become ``blackboard_on_visited_path``; None leaves it empty.
    """
    return {"behaviours": [_behaviour(behaviour_fields(node, node.id in visited)) for node in walk(root)],
            "changed": bool(changed),
            "blackboard_on_visited_path": ([] if blackboard_clients is None
                                           else to_plain(blackboard_on_visited_path(blackboard_clients))),
            "blackboard_activity": [],
            "statistics": {} if statistics is None else to_plain(statistics)}
