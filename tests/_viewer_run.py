"""A run directory for the viewer's tests: the mission on the scripted world (``ticks.jsonl``) and a
``run.mcap`` of the same run written here with ``mcap_ros2``'s writer on the topics a run's
recording has (``app/viewer/scene.py`` lists them): the robot's pose on ``/tf`` (``map -> odom``
at 1 Hz, ``odom -> base_link`` every tick), the persons and the virtual cloud, a local cost map in
``odom``, the plan, and the markers (walls, furniture, slots, predicted persons, camera frusta)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer

from anticipate.app.mcap_recording.schemas import schema_text
from anticipate.app.runner import MissionRunner
from anticipate.behaviors.perception import scene_model_perception
from anticipate.config import Config
from anticipate.geometry import se2_compose, se2_inverse, transform_points
from anticipate.testing.scripted import lab_world
from anticipate.trees import load_builtin

MAP_TO_ODOM = (0.4, -0.3, 0.15)
"""The fixture's ``map -> odom`` (x, y, yaw): the robot's pose in map is not its odometry."""

CAMERA = (6.5, 5.5, -2.4)
"""The one external camera's planar pose in map."""


@dataclass
class Sample:
    time: float
    pose: np.ndarray
    persons: dict[int, np.ndarray]
    virtual: np.ndarray
    objects: dict[str, tuple[np.ndarray, tuple[float, float]]]
    goal: np.ndarray | None


def scripted_run(out: Path, ticks: int = 400) -> list[Sample]:
    """Runs the mission on the scripted lab for ``ticks`` ticks into ``out/ticks.jsonl`` and writes
    ``out/run.mcap``; returns the states written to the MCAP."""
    cfg = Config()
    robot, bb = lab_world(cfg)
    root = load_builtin("mission", cfg, perceive=scene_model_perception)
    samples: list[Sample] = []

    def sample() -> None:
        scene = robot.scene_model()
        nav = robot.active_navigation
        samples.append(Sample(robot.now(), robot.pose.copy(), {p.track_id: p.keypoints.copy() for p in scene.persons},
                              np.asarray(robot.virtual_obstacles, dtype=float).reshape(-1, 3)
                              if getattr(robot, "virtual_obstacles", None) is not None else np.zeros((0, 3)),
                              {o.object_id: (o.pose.copy(), (o.size[0], o.size[1])) for o in scene.objects},
                              None if nav is None else np.asarray(nav.goal, dtype=float)))

    out.mkdir(parents=True, exist_ok=True)
    sample()
    with MissionRunner(root, robot, cfg, bb, record_path=out / "ticks.jsonl") as runner:
        for _ in range(ticks):
            runner.step()
            sample()
    write_mcap(out / "run.mcap", samples)
    return samples


# ---- messages as dicts --------------------------------------------------------------------------
def _stamp(t: float) -> dict:
    sec = int(math.floor(t))
    return {"sec": sec, "nanosec": int(round((t - sec) * 1e9)) % 1_000_000_000}


def _header(t: float, frame: str) -> dict:
    return {"stamp": _stamp(t), "frame_id": frame}


def _quat(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def _pose(x: float, y: float, yaw: float) -> dict:
    return {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": _quat(float(yaw))}


def _tf(t: float, parent: str, child: str, pose) -> dict:
    x, y, yaw = (float(v) for v in pose)
    return {"header": _header(t, parent), "child_frame_id": child,
            "transform": {"translation": {"x": x, "y": y, "z": 0.0}, "rotation": _quat(yaw)}}


def _cloud(t: float, frame: str, points: np.ndarray, track_ids: np.ndarray | None = None) -> dict:
    names = ["x", "y", "z"] + (["track_id"] if track_ids is not None else [])
    dtype = np.dtype([(n, "<f4") for n in names[:3]] + ([("track_id", "<u4")] if track_ids is not None else []))
    arr = np.zeros(len(points), dtype=dtype)
    for i, n in enumerate(("x", "y", "z")):
        arr[n] = points[:, i]
    if track_ids is not None:
        arr["track_id"] = track_ids
    fields = [{"name": n, "offset": dtype.fields[n][1], "datatype": 7 if n != "track_id" else 6, "count": 1}
              for n in names]
    return {"header": _header(t, frame), "height": 1, "width": len(arr), "fields": fields, "is_bigendian": False,
            "point_step": dtype.itemsize, "row_step": dtype.itemsize * len(arr), "data": arr.tobytes(),
            "is_dense": True}


def _grid(t: float, frame: str, origin: tuple[float, float], res: float, cells: np.ndarray) -> dict:
    h, w = cells.shape
    return {"header": _header(t, frame),
            "info": {"map_load_time": _stamp(t), "resolution": res, "width": w, "height": h,
                     "origin": _pose(origin[0], origin[1], 0.0)},
            "data": cells.astype(np.int8).reshape(-1).tolist()}


def _marker(t: float, ns: int | str, mid: int, mtype: int, rgba, pose=(0.0, 0.0, 0.0), scale=(0.05, 0.05, 0.05),
            points=()) -> dict:
    return {"header": _header(t, "map"), "ns": ns, "id": mid, "type": mtype, "action": 0, "pose": _pose(*pose),
            "scale": dict(zip("xyz", scale, strict=True)), "color": dict(zip("rgba", rgba, strict=True)),
            "points": [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in points]}


def _markers(t: float, s: Sample) -> dict:
    walls = [((1.5, 6.5, 0.0), (11.0, 0.1)), ((1.5, -6.5, 0.0), (11.0, 0.1)), ((-4.0, 0.0, 0.0), (0.1, 13.0)),
             ((7.0, 0.0, 0.0), (0.1, 13.0))]
    out = [{"action": 3, "ns": "", "header": _header(t, "map")}]
    out += [_marker(t, "walls", i, 1, (0.3, 0.3, 0.3, 1.0), pose, (size[0], size[1], 2.0))
            for i, (pose, size) in enumerate(walls)]
    for i, (_, (pose, size)) in enumerate(sorted(s.objects.items())):
        out.append(_marker(t, "furniture", i, 1, (0.6, 0.4, 0.2, 0.9), tuple(pose), (size[0], size[1], 0.7)))
        out.append(_marker(t, "furniture_truth", i, 1, (0.1, 0.1, 0.1, 0.3), tuple(pose), (size[0], size[1], 0.7)))
    for i, (x, y) in enumerate(((4.0, 4.0), (2.0, 4.5))):
        square = [(x - 0.4, y - 0.4), (x + 0.4, y - 0.4), (x + 0.4, y + 0.4), (x - 0.4, y + 0.4), (x - 0.4, y - 0.4)]
        out.append(_marker(t, "slots", i, 4, (0.2, 0.7, 0.2, 1.0), points=square))
    for pid, kp in sorted(s.persons.items()):
        ahead = kp[np.all(np.isfinite(kp), axis=1), :2] + np.array([-0.5, 0.0])
        out.append(_marker(t, "predicted_persons", pid, 7, (1.0, 0.5, 0.0, 0.6), points=ahead))
    cx, cy, cyaw = CAMERA
    rays = [(cx + 3 * math.cos(cyaw + a), cy + 3 * math.sin(cyaw + a)) for a in (-0.5, 0.5)]
    frustum = [(cx, cy), rays[0], (cx, cy), rays[1], rays[0], rays[1]]
    out.append(_marker(t, "cameras", 0, 5, (0.0, 0.0, 0.8, 1.0), points=frustum))
    return {"markers": out}


def write_mcap(path: Path, samples: list[Sample]) -> None:
    """``run.mcap`` of the samples (log time: the samples' clock)."""
    with path.open("wb") as f, Writer(f) as writer:
        schemas = {name: writer.register_msgdef(name, schema_text(name)) for name in (
            "tf2_msgs/msg/TFMessage", "nav_msgs/msg/OccupancyGrid", "sensor_msgs/msg/PointCloud2", "nav_msgs/msg/Path",
            "visualization_msgs/msg/MarkerArray", "nav_msgs/msg/Odometry", "sensor_msgs/msg/JointState",
            "rosgraph_msgs/msg/Clock")}

        def put(topic: str, type_name: str, t: float, msg: dict) -> None:
            writer.write_message(topic, schemas[type_name], msg, log_time=int(round(t * 1e9)))

        t0 = samples[0].time
        put("/tf_static", "tf2_msgs/msg/TFMessage", t0, {"transforms": [_tf(t0, "map", "camera_1", CAMERA)]})
        free = np.zeros((130, 110))
        free[[0, -1], :] = 100
        free[:, [0, -1]] = 100
        put("/map", "nav_msgs/msg/OccupancyGrid", t0, _grid(t0, "map", (-4.0, -6.5), 0.1, free))
        odom_in_map = np.array(MAP_TO_ODOM)
        for k, s in enumerate(samples):
            t = s.time
            transforms = [_tf(t, "odom", "base_link", se2_compose(se2_inverse(odom_in_map), s.pose))]
            if k % 20 == 0:
                transforms.insert(0, _tf(t, "map", "odom", odom_in_map))
            put("/tf", "tf2_msgs/msg/TFMessage", t, {"transforms": transforms})
            put("/clock", "rosgraph_msgs/msg/Clock", t, {"clock": _stamp(t)})
            put("/odom", "nav_msgs/msg/Odometry", t, {"header": _header(t, "odom"), "child_frame_id": "base_link",
                                                      "pose": {"pose": _pose(*s.pose)}})
            put("/joint_states", "sensor_msgs/msg/JointState", t, {"header": _header(t, ""), "name": ["torso_lift"],
                                                                   "position": [0.1]})
            if k % 4 == 0:
                ids = [np.full(len(kp), pid) for pid, kp in sorted(s.persons.items())]
                kps = np.vstack([kp for _, kp in sorted(s.persons.items())]) if ids else np.zeros((0, 3))
                ok = np.all(np.isfinite(kps), axis=1)
                tracks = np.concatenate(ids)[ok] if ids else np.zeros(0)
                put("/persons/keypoints", "sensor_msgs/msg/PointCloud2", t, _cloud(t, "map", kps[ok], tracks))
                put("/anticipate/virtual_obstacles", "sensor_msgs/msg/PointCloud2", t,
                    _cloud(t, "base_link", s.virtual))
            if k % 10 == 0:
                put("/local_costmap/costmap", "nav_msgs/msg/OccupancyGrid", t, _costmap(t, s, odom_in_map))
            if k % 20 == 0:
                plan = [] if s.goal is None else np.linspace(s.pose[:2], s.goal[:2], 10)
                put("/plan", "nav_msgs/msg/Path", t, {"header": _header(t, "map"),
                                                      "poses": [{"header": _header(t, "map"), "pose": _pose(x, y, 0.0)}
                                                                for x, y in plan]})
                put("/scene/markers", "visualization_msgs/msg/MarkerArray", t, _markers(t, s))


def _costmap(t: float, s: Sample, odom_in_map: np.ndarray) -> dict:
    """A 4 m x 4 m cost map in odom around the robot: the virtual cloud's cells cost 100."""
    res, n = 0.05, 80
    robot_odom = se2_compose(se2_inverse(odom_in_map), s.pose)
    origin = (round(robot_odom[0] - 2.0, 2), round(robot_odom[1] - 2.0, 2))
    cells = np.zeros((n, n))
    if len(s.virtual):
        in_odom = transform_points(robot_odom, s.virtual[:, :2])
        ij = np.floor((in_odom - np.array(origin)) / res).astype(int)
        ok = np.all((ij >= 0) & (ij < n), axis=1)
        cells[ij[ok, 1], ij[ok, 0]] = 100
    cells[n // 2 - 2:n // 2 + 2, n // 2 - 2:n // 2 + 2] = 60
    return _grid(t, "odom", origin, res, cells)
