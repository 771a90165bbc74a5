"""The scene of a run over time, read from its ``run.mcap``: what the viewer draws at each instant.

Topics read (log time: the simulated clock, ns), and what the page draws of each:

- ``/tf``, ``/tf_static`` (``tf2_msgs/msg/TFMessage``): the robot's pose (``map`` -> ``odom`` ->
  ``base_link``) and the frames of the other topics;
- ``/map`` (``nav_msgs/msg/OccupancyGrid``): the static map, in grey;
- ``/local_costmap/costmap`` (``nav_msgs/msg/OccupancyGrid``): the anticipatory cost map, as a heat map;
- ``/anticipate/virtual_obstacles`` (``sensor_msgs/msg/PointCloud2``): Alg. 1's virtual cloud;
- ``/persons/keypoints`` (``sensor_msgs/msg/PointCloud2``, fields ``x``, ``y``, ``track_id``): the
  persons' keypoints, by track;
- ``/plan`` (``nav_msgs/msg/Path``): the global plan;
- ``/scene/markers`` (``visualization_msgs/msg/MarkerArray``): walls, furniture, slots, predicted
  persons, camera frusta (every namespace, each a layer).

Each is sampled onto a clock of its own: the robot's pose, the persons, the plan and the markers
at :data:`SCENE_HZ`, the virtual cloud and the predicted persons at :data:`PREDICTION_HZ`, the cost
map and the map at :data:`COSTMAP_HZ`; a sample
at time ``b`` is the latest message logged at or before ``b`` (a transform is the latest of each
edge, composed up to ``map``), or None when that message is more than :data:`STALE_AFTER` old;
a message is decoded only when a sample takes it, and a sample equal to the one before it is left
out. :func:`read_scene` returns every stream as
``{"t": [s, ...], "v": [value, ...]}`` (:mod:`anticipate.app.viewer.shapes` for the values).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from anticipate.app.viewer.shapes import grid_image, marker_shapes, points_b64, transform_xy
from anticipate.errors import UserError
from anticipate.geometry import se2_from_matrix_3d
from anticipate.robot.ros2.messages import MalformedMessage
from anticipate.robot.ros2.sensor_messages import unpack_cloud
from anticipate.robot.ros2.tf_messages import transform_to_matrix
from anticipate.se3 import Matrix

__all__ = ["COSTMAP_HZ", "PREDICTION_HZ", "SCENE_HZ", "TOPICS", "read_scene"]

SCENE_HZ = 5.0
"""Samples per second of the robot's pose, the persons, the virtual cloud, the plan and the markers."""

COSTMAP_HZ = 1.0
"""Samples per second of the cost map and the map."""

PREDICTION_HZ = 2.0
"""Samples per second of the virtual cloud and of the predicted persons' markers."""

PREDICTION_LAYERS = ("predicted_persons",)
"""The marker namespaces sampled at :data:`PREDICTION_HZ`."""

VIRTUAL_CELL = 0.1
"""The virtual cloud keeps one point per cell of this size, m."""

STALE_AFTER = 2.0
"""A topic's last message is drawn until it is this old, s (the map's for ever)."""

TOPICS = ("/tf", "/tf_static", "/map", "/local_costmap/costmap", "/anticipate/virtual_obstacles",
          "/persons/keypoints", "/plan", "/scene/markers")
"""The topics the viewer draws."""

_LATEST = ("/map", "/local_costmap/costmap", "/anticipate/virtual_obstacles", "/persons/keypoints", "/plan")
_DELETE, _DELETEALL = 2, 3


class _Frames:
    """The latest transform of every edge ``parent -> child`` of ``/tf`` and ``/tf_static``."""

    def __init__(self) -> None:
        self.edges: dict[str, tuple[str, Matrix]] = {}

    def apply(self, msg: Any) -> None:
        for ts in msg.transforms:
            parent, child = ts.header.frame_id.lstrip("/"), ts.child_frame_id.lstrip("/")
            try:
                self.edges[child] = (parent, transform_to_matrix(ts.transform))
            except MalformedMessage:
                continue

    def in_map(self, frame: str) -> Matrix | None:
        """The pose of ``frame`` in map (None when no chain of edges joins them)."""
        matrix, current, seen = np.eye(4), frame.lstrip("/") or "map", set()
        while current != "map":
            if current in seen or current not in self.edges:
                return None
            seen.add(current)
            parent, edge = self.edges[current]
            matrix, current = edge @ matrix, parent
        return matrix


class _Stream:
    """Samples ``(t, value)``, each left out when equal to the one before it."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.v: list[Any] = []
        self._last: str | None = None

    def add(self, t: float, value: Any) -> None:
        text = json.dumps(value, sort_keys=True)
        if text != self._last:
            self._last = text
            self.t.append(t)
            self.v.append(value)

    def json(self) -> dict:
        return {"t": self.t, "v": self.v}


class _Scene:
    """The state of the scene as the messages come in, and its streams of samples."""

    def __init__(self) -> None:
        self.frames = _Frames()
        self.markers: dict[str, dict[int, tuple[list[dict], int | None]]] = {}
        self.latest: dict[str, tuple[Callable[[], Any], int]] = {}  # topic -> (decode, log time)
        self.cache: dict[str, tuple[int, Any]] = {}
        self.streams: dict[str, _Stream] = {k: _Stream() for k in ("robot", "persons", "virtual", "plan",
                                                                  "costmap", "map")}
        self.marker_streams: dict[str, _Stream] = {}

    def _decoded(self, topic: str, t_ns: int) -> Any:
        """The latest message of ``topic`` at ``t_ns``; None when there is none, or when it is more
        than :data:`STALE_AFTER` old (the topic stopped: the cost map and the plan when the robot
        is not navigating)."""
        if topic not in self.latest:
            return None
        decode, log_time = self.latest[topic]
        if topic != "/map" and t_ns - log_time > STALE_AFTER * 1e9:
            return None
        if self.cache.get(topic, (None, None))[0] != log_time:
            self.cache[topic] = (log_time, decode())
        return self.cache[topic][1]

    def apply_markers(self, msg: Any, log_time: int) -> None:
        for marker in msg.markers:
            ns = str(marker.ns)
            if marker.action == _DELETEALL:
                for name in ([ns] if ns else list(self.markers)):
                    self.markers.get(name, {}).clear()
                continue
            if marker.action == _DELETE:
                self.markers.get(ns, {}).pop(int(marker.id), None)
                continue
            frame = self.frames.in_map(marker.header.frame_id)
            if frame is None:
                continue
            life = marker.lifetime.sec * 1_000_000_000 + marker.lifetime.nanosec
            self.markers.setdefault(ns, {})[int(marker.id)] = (marker_shapes(marker, frame),
                                                               log_time + life if life > 0 else None)

    def sample_scene(self, t_ns: int) -> None:
        t = round(t_ns * 1e-9, 4)
        base = self.frames.in_map("base_link")
        if base is not None:
            self.streams["robot"].add(t, [round(float(v), 4) for v in se2_from_matrix_3d(base)])
        self._sample_cloud(t_ns, "/persons/keypoints", "persons", self._persons)
        plan = self._decoded("/plan", t_ns)
        frame = None if plan is None else self.frames.in_map(plan.header.frame_id)
        if plan is None or frame is None:
            self.streams["plan"].add(t, None)
        else:
            xy = transform_xy(frame, [p.pose.position for p in plan.poses])
            self.streams["plan"].add(t, [round(float(v), 3) for v in xy.reshape(-1)])
        self._sample_markers(t_ns, [ns for ns in self.markers if ns not in PREDICTION_LAYERS])

    def sample_predictions(self, t_ns: int) -> None:
        self._sample_cloud(t_ns, "/anticipate/virtual_obstacles", "virtual",
                           lambda xy, _: points_b64(xy, VIRTUAL_CELL))
        self._sample_markers(t_ns, [ns for ns in self.markers if ns in PREDICTION_LAYERS])

    def _sample_markers(self, t_ns: int, layers: list[str]) -> None:
        t = round(t_ns * 1e-9, 4)
        for ns in layers:
            shapes = [s for _, (drawn, expires) in sorted(self.markers[ns].items()) for s in drawn
                      if expires is None or expires > t_ns]
            self.marker_streams.setdefault(ns, _Stream()).add(t, shapes)

    @staticmethod
    def _persons(xy: np.ndarray, cloud: np.ndarray) -> list:
        ids = cloud["track_id"].astype(np.int64) if "track_id" in (cloud.dtype.names or ()) \
            else np.zeros(len(cloud), dtype=np.int64)
        ok = np.all(np.isfinite(xy), axis=1)
        return [[int(i), points_b64(xy[ok & (ids == i)])] for i in np.unique(ids[ok])]

    def _sample_cloud(self, t_ns: int, topic: str, stream: str,
                      value: Callable[[np.ndarray, np.ndarray], Any]) -> None:
        t = round(t_ns * 1e-9, 4)
        msg = self._decoded(topic, t_ns)
        frame = None if msg is None else self.frames.in_map(msg.header.frame_id)
        try:
            cloud = None if frame is None else unpack_cloud(msg, ("x", "y"))
        except MalformedMessage:
            cloud = None
        if frame is None or cloud is None:
            self.streams[stream].add(t, None)
            return
        local = np.stack([cloud["x"], cloud["y"], np.zeros(len(cloud)), np.ones(len(cloud))], axis=1)
        if "z" in (cloud.dtype.names or ()):
            local[:, 2] = cloud["z"]
        xy = (local.astype(float) @ frame.T)[:, :2]
        self.streams[stream].add(t, value(xy, cloud))

    def sample_grids(self, t_ns: int) -> None:
        t = round(t_ns * 1e-9, 4)
        for topic, stream in (("/local_costmap/costmap", "costmap"), ("/map", "map")):
            grid = self._decoded(topic, t_ns)
            frame = None if grid is None else self.frames.in_map(grid.header.frame_id)
            self.streams[stream].add(t, None if grid is None or frame is None else grid_image(grid, frame))


def read_scene(path: str | Path) -> dict:
    """The scene streams of a ``run.mcap`` (see the module's docstring).

    Returns:
        ``{"start": s, "end": s, "streams": {name: stream}, "markers": {namespace: stream},
        "counts": {topic: messages}, "metadata": {name: {key: value}}}``.

    Raises:
        UserError: The file cannot be read as MCAP (one line).
    """
    path = Path(path)
    scene = _Scene()
    factory = DecoderFactory()
    decoders: dict[int, Callable[[bytes], Any]] = {}
    counts: dict[str, int] = {}
    clocks = [(round(1e9 / hz), sample) for hz, sample in ((SCENE_HZ, scene.sample_scene),
                                                            (PREDICTION_HZ, scene.sample_predictions),
                                                            (COSTMAP_HZ, scene.sample_grids))]
    due = [0] * len(clocks)  # the next sample of each clock, ns
    start: int | None = None
    end: int | None = None
    try:
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[factory])
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            for schema, channel, message in reader.iter_messages(topics=list(TOPICS), log_time_order=True):
                t_ns = message.log_time
                if start is None:
                    start = t_ns
                    due = [-(-t_ns // period) * period for period, _ in clocks]
                while min(due) < t_ns:  # every sample due before this message, in time order
                    k = due.index(min(due))
                    clocks[k][1](due[k])
                    due[k] += clocks[k][0]
                end = t_ns
                topic = channel.topic
                counts[topic] = counts.get(topic, 0) + 1
                if schema is None:
                    continue
                decode = decoders.get(schema.id)
                if decode is None:
                    found = factory.decoder_for(channel.message_encoding, schema)
                    if found is None:
                        continue
                    decode = decoders[schema.id] = found
                if topic in ("/tf", "/tf_static"):
                    scene.frames.apply(decode(message.data))
                elif topic == "/scene/markers":
                    scene.apply_markers(decode(message.data), t_ns)
                elif topic in _LATEST:
                    scene.latest[topic] = (functools.partial(decode, message.data), t_ns)
            if end is not None:
                for _, sample in clocks:
                    sample(end)
    except (OSError, McapError, ValueError, KeyError) as exc:
        raise UserError(f"{path}: cannot read the recording: {exc}") from None
    return {"start": None if start is None else round(start * 1e-9, 4),
            "end": None if end is None else round(end * 1e-9, 4),
            "streams": {k: s.json() for k, s in scene.streams.items()},
            "markers": {k: s.json() for k, s in sorted(scene.marker_streams.items())},
            "counts": counts, "metadata": metadata}
