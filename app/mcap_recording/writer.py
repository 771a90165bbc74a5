"""``run.mcap``: a mission's run as ROS 2 messages in an MCAP file (:class:`McapRecorder`).

The recorder hangs on a :class:`~anticipate.app.runner.MissionRunner`'s tree
(:meth:`McapRecorder.attach`): after every tick it converts the tree's snapshot and each topic
whose period has come (:mod:`~anticipate.app.mcap_recording.topics`, on a grid of the robot's
clock from the first tick) into message dicts (:mod:`~anticipate.app.mcap_recording.convert`,
``markers``) from its sources (:mod:`~anticipate.app.mcap_recording.sources`), and hands the
tick's batch to the file (:mod:`~anticipate.app.mcap_recording.mcap_file`): by default a process
of its own serialises and writes them, so the run pays for the conversion only. Log and publish
times are the robot's clock (the simulated time in simulation), ns. A snapshot's ``statistics``
count the ticks before it; its ``stamp`` is the tick's instant on the robot's clock, its
durations and intervals wall time (as py_trees_ros measures them: a tick's computing time).

A topic whose data fails to convert is skipped for that instant and counted in
:attr:`McapRecorder.errors` (logged once per topic): a recording never ends a run.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import py_trees

from anticipate.app.mcap_recording import convert
from anticipate.app.mcap_recording.markers import scene_markers
from anticipate.app.mcap_recording.mcap_file import FileProcess, McapFile
from anticipate.app.mcap_recording.sources import RecordingSources
from anticipate.app.mcap_recording.topics import EVERY_TICK, TOPICS, Topic
from anticipate.robot.ros2.messages import sec_to_stamp
from anticipate.robot.ros2.snapshot_messages import TickStatistics
from anticipate.se3 import pose_matrix

__all__ = ["McapRecorder"]

_EPS = 1e-6
_log = logging.getLogger("anticipate.app.mcap_recording")


class McapRecorder:
    """Writes ``path`` while a mission runs (see the module).

    Args:
        path: The file (its folder is made).
        sources: Where the data comes from (:mod:`~anticipate.app.mcap_recording.sources`).
        provenance: The provenance record (metadata ``provenance``).
        tick_rate: The tree's tick rate, Hz (the rate of a topic written every tick).
        topics: The topics to write (default: all of :data:`~anticipate.app.mcap_recording.topics.TOPICS`).
        process: Serialise and write in a process of its own
            (:class:`~anticipate.app.mcap_recording.mcap_file.FileProcess`); False, or no process
            can be started: in this one.

    Attributes:
        counts: Messages per topic (handed over; once closed: in the file).
        errors: Instants skipped per topic because its data failed to convert; after
            :meth:`close` also ``"<topic> (serialisation)"``: messages the file could not encode,
            ``"<topic> (lost)"``: messages handed over that are not in the file (the writing
            process ended early).
        write_seconds: Wall time the run spent converting and handing over, s.
        topic_seconds: The same per topic, s.
    """

    def __init__(self, path: str | Path, sources: RecordingSources, *, provenance: dict | None = None,
                 tick_rate: float = 20.0, topics: tuple[Topic, ...] = TOPICS, process: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.sources = sources
        self.tick_rate = float(tick_rate)
        self.topics = topics
        self.counts: dict[str, int] = {t.name: 0 for t in topics}
        self.errors: dict[str, int] = {}
        self.write_seconds = 0.0
        self.topic_seconds: dict[str, float] = {}
        self._process: FileProcess | None = None
        self._file: McapFile | None = None
        if process:
            try:
                self._process = FileProcess(self.path, provenance)
            except OSError as exc:
                _log.warning("run.mcap: no writing process (%s): the run writes the file itself", exc)
        if self._process is None:
            self._file = McapFile(self.path, provenance)
        self._batch: list[tuple[str, int, dict]] = []
        self._next: dict[str, float] = {}
        self._statistics = TickStatistics()
        self._runner: Any = None
        self._closed = False

    # ---- the file -------------------------------------------------------------------------
    def write(self, topic: Topic, t: float, message: dict) -> None:
        """Hands one message of ``topic`` logged at ``t`` (robot clock, s) to the file (with the
        rest of the instant's batch, :meth:`flush`)."""
        self._batch.append((topic.name, max(int(round(t * 1e9)), 0), message))
        self.counts[topic.name] += 1

    def flush(self) -> None:
        """Hands the messages of the last instant to the file."""
        batch, self._batch = self._batch, []
        if not batch:
            return
        if self._file is not None:
            for item in batch:
                self._file.write(*item)
        elif self._process is not None and not self._process.broken and not self._process.send(batch):
            _log.warning("run.mcap: the writing process ended early; the rest of the run is not recorded")

    def close(self) -> dict[str, int]:
        """Finishes the file (summary, indexes); returns the messages written per topic."""
        if not self._closed:
            self._closed = True
            self.detach()
            self.flush()
            if self._file is not None:
                self._file.finish()
                written = dict(self._file.counts), dict(self._file.errors)
            else:
                assert self._process is not None
                result = self._process.close()
                written = dict(result.get("counts", {})), dict(result.get("errors", {}))
            for name, n in written[1].items():
                self.errors[f"{name} (serialisation)"] = n
            for name, n in self.counts.items():
                if written[0].get(name, 0) != n and f"{name} (serialisation)" not in self.errors:
                    self.errors[f"{name} (lost)"] = n - written[0].get(name, 0)
            self.counts = {name: written[0].get(name, 0) for name in self.counts}
        return dict(self.counts)

    def summary(self) -> dict[str, Any]:
        """The file's name and size (once closed), messages per topic, conversion errors per
        topic and the wall time spent recording, s."""
        size = self.path.stat().st_size if self._closed and self.path.exists() else None
        return {"file": self.path.name, "size_bytes": size, "messages": dict(self.counts),
                "errors": dict(self.errors), "write_s": round(self.write_seconds, 3),
                "topic_write_s": {k: round(v, 3) for k, v in self.topic_seconds.items()}}

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- the runner -----------------------------------------------------------------------
    def attach(self, runner: Any) -> None:
        """Records after every tick of ``runner``
        (:class:`~anticipate.app.runner.MissionRunner`): its tree's snapshot and the topics due."""
        self._runner = runner
        runner.tree.add_pre_tick_handler(self._pre_tick)
        runner.tree.add_post_tick_handler(self._post_tick)

    def detach(self) -> None:
        """Stops recording the runner's ticks."""
        runner, self._runner = self._runner, None
        if runner is None:
            return
        if self._pre_tick in runner.tree.pre_tick_handlers:
            runner.tree.pre_tick_handlers.remove(self._pre_tick)
        if self._post_tick in runner.tree.post_tick_handlers:
            runner.tree.post_tick_handlers.remove(self._post_tick)

    def _pre_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        self._statistics.start(tree.count, time.time())

    def _post_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        self.record(self.sources.robot.now(), tree)

    # ---- what is due ----------------------------------------------------------------------
    def _due(self, topic: Topic, t: float) -> bool:
        if topic.rate == EVERY_TICK:
            return True
        period = topic.period(self.tick_rate)
        due = self._next.get(topic.name)
        if period is None:
            return due is None
        if due is None:
            due = t
        if t + _EPS < due:
            return False
        while due <= t + _EPS:  # the next instant of the grid after t
            due += period
        self._next[topic.name] = due
        return True

    def record(self, t: float, tree: py_trees.trees.BehaviourTree | None = None) -> None:
        """Writes every topic due at ``t`` (robot clock, s); with ``tree`` (the runner's, just
        ticked) also its snapshot."""
        wall = time.perf_counter()
        state = None
        for topic in self.topics:
            if topic.name == "/tree/snapshots" and tree is None:
                continue
            if not self._due(topic, t):
                continue
            start = time.perf_counter()
            try:
                if topic.name in _NEEDS_STATE and state is None:
                    state = self.sources.robot.state()
                message = self._message(topic.name, t, state, tree)
            except Exception as exc:  # a recording must not end the run
                self.errors[topic.name] = self.errors.get(topic.name, 0) + 1
                if self.errors[topic.name] == 1:
                    _log.warning("run.mcap: %s not recorded at %.2f s: %s", topic.name, t, exc)
                if topic.period(self.tick_rate) is None:
                    self._next.pop(topic.name, None)  # a topic written once: try again later
                continue
            if message is None:
                if topic.period(self.tick_rate) is None:
                    self._next.pop(topic.name, None)
                continue
            self.write(topic, t, message)
            if topic.period(self.tick_rate) is None:
                self._next[topic.name] = t
            self.topic_seconds[topic.name] = self.topic_seconds.get(topic.name, 0.0) + time.perf_counter() - start
        self.flush()
        self.write_seconds += time.perf_counter() - wall

    def _message(self, name: str, t: float, state: Any, tree: Any) -> dict | None:
        """The message of topic ``name`` at ``t``, None when there is nothing to write."""
        s = self.sources
        if name == "/clock":
            return convert.clock_message(t)
        if name in ("/tf", "/odom"):
            odom = s.odom_pose() if s.odom_pose is not None else None
            if name == "/odom":
                return convert.odometry_message(state.pose if odom is None else odom, state.velocity, t,
                                                s.odom_frame, s.base_frame)
            transforms = convert.base_transforms(state.pose, odom, t, s.map_frame, s.odom_frame, s.base_frame)
            camera = s.camera_pose(state.joint_positions) if s.camera_pose is not None else None
            if camera is not None:
                transforms.append((s.base_frame, s.camera_frame, t, camera))
            return convert.tf_message(transforms)
        if name == "/joint_states":
            return convert.joint_state_message(state.joint_positions, t)
        if name == "/tf_static":
            return convert.tf_message(self._static_transforms(t))
        if name == "/map":
            return convert.map_message(s.robot.static_map(), t, s.map_frame)
        if name == "/local_costmap/costmap":
            costmap = s.costmap() if s.costmap is not None else None
            if costmap is None:
                return None
            return convert.costmap_message(costmap.cost, costmap.origin, costmap.resolution, t, s.map_frame)
        if name == "/anticipate/virtual_obstacles":
            if s.virtual_cloud is None:
                return None
            points, stamp = s.virtual_cloud()
            return convert.virtual_cloud_message(points, stamp if stamp > 0 else t, s.base_frame)
        if name == "/persons/keypoints":
            return convert.persons_message(self._scene().persons, t, s.map_frame)
        if name == "/plan":
            path = s.plan() if s.plan is not None else None
            return None if path is None or not len(path) else convert.path_message(path, t, s.map_frame)
        if name == "/scene/markers":
            scene = self._scene()
            return scene_markers(t, walls=s.walls, objects=scene.objects,
                                 truth=s.truth() if s.truth is not None else None, slots=s.slots,
                                 persons=scene.persons, steps=s.steps, cameras=s.cameras)
        if name == "/tree/snapshots":
            return self._snapshot(t, tree)
        raise KeyError(f"no message for topic {name!r}")

    def _scene(self) -> Any:
        return self.sources.scene() if self.sources.scene is not None else self.sources.robot.scene_model()

    def _static_transforms(self, t: float) -> list:
        s = self.sources
        out = []
        if s.laser_origin is not None:
            out.append((s.base_frame, s.laser_frame, t, pose_matrix(s.laser_origin, (0.0, 0.0, 0.0, 1.0))))
        out += [(s.map_frame, f"camera_{c.name}", t, c.pose) for c in s.cameras]
        return out

    def _snapshot(self, t: float, tree: py_trees.trees.BehaviourTree) -> dict | None:
        visitor = getattr(self._runner, "snapshot", None)
        if visitor is None or self._statistics.current is None:
            return None
        statistics = self._statistics.finish(time.time())
        statistics.stamp = sec_to_stamp(t)  # the tick's instant on the robot's clock
        return convert.behaviour_tree_message(tree.root, visitor.visited, visitor.changed, statistics,
                                              visitor.visited_blackboard_client_ids)


_NEEDS_STATE = frozenset({"/tf", "/odom", "/joint_states"})
