"""``report.json`` of ``anticipate demo`` and ``anticipate run`` (its keys in ``docs/architecture.md``), one builder
for both so the two reports always have the same keys.

In process (``demo``)::

    clearance = ClearanceMonitor(lab.robot.footprint_radius)   # update it during the run:
    #   clearance.update(lab.robot.ground_truth_pose(), [p.keypoints for p in lab.world.ground_truth().persons])
    result = runner.run(max_time)
    write_report(out / "report.json", build_report(result, lab, clearance=clearance))

Over ROS 2 (``run --backend ros2``) there is no lab: ground truth comes from the bridge's
``/sim/ground_truth`` topic when it runs (:class:`GroundTruthRecorder`), else the metrics that need
it are null::

    write_report(path, build_report(result, None, slots=layout, ground_truth=recorder.objects(),
                                    clearance=recorder.clearance, sim_time=recorder.sim_elapsed()))

Keys: ``status``, ``failure`` (the sentence, null on success), ``tables_placed``,
``chairs_placed``, ``placements`` (per filled slot: ``id``, ``class``, ``object``,
``trans_error_m`` and ``yaw_error_deg`` of the object's TRUE pose against the slot and that pose
``true_pose``, null without ground truth, and ``estimated_trans_error_m`` /
``estimated_yaw_error_deg`` and ``estimated_pose``, what the robot saw when it placed it,
``checked_by`` what saw it there after the release (``sensor network``, ``head camera``, null:
not checked), ``warnings`` the trouble the task got past, e.g. a gripper open that timed out
with nothing held), ``warnings`` (every placement's, ``slot: warning``), ``min_clearance_m``
(null without ground truth or without anybody near), ``collisions``, ``sim_time_s``,
``wall_time_s``, ``rtf``, ``ticks``, ``stalls``, ``separation_limited_s`` (time the robot's
speed-and-separation guard limited or stopped the base) and ``separation_stops`` (times it stopped
a base that was asked to move), ``ground_truth`` (whether the metrics came from ground truth),
plus ``extra`` merged in.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from anticipate.app.metrics import ClearanceMonitor
from anticipate.errors import UserError
from anticipate.geometry import yaw_error_symmetric
from anticipate.robot.model import TIAGO
from anticipate.scene import Layout, ObjectClass, Slot

__all__ = ["build_report", "write_report", "GroundTruthRecorder", "REPORT_KEYS"]

REPORT_KEYS = ("status", "tables_placed", "chairs_placed", "placements", "min_clearance_m",
               "collisions", "sim_time_s", "wall_time_s", "rtf")
"""The keys every report has (most have more)."""


def _number(value: Any, digits: int = 4) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return round(v, digits) if math.isfinite(v) else None


def _pose(value: Any) -> list[float | None] | None:
    """An ``(x, y, theta)`` pose for the report (4 decimals, NaN as null), None without one."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size < 3:
        return None
    return [_number(v) for v in arr[:3]]


def _slots_by_id(slots: Layout | Sequence[Slot] | None) -> dict[str, Slot]:
    if slots is None:
        return {}
    items = slots.slots if isinstance(slots, Layout) else slots
    return {s.slot_id: s for s in items}


def _true_error(pose, slot: Slot, cls: str) -> tuple[float | None, float | None]:
    pose = np.asarray(pose, dtype=float).reshape(-1)
    if pose.size < 3 or not np.all(np.isfinite(pose[:3])):
        return None, None
    trans = float(np.hypot(pose[0] - slot.x, pose[1] - slot.y))
    try:
        symmetry = ObjectClass(cls).yaw_symmetry
    except ValueError:
        symmetry = 1
    yaw = abs(math.degrees(float(yaw_error_symmetric(pose[2], slot.theta, symmetry))))
    return trans, yaw


def build_report(result, lab=None, *, slots: Layout | Sequence[Slot] | None = None,
                 ground_truth: Mapping[str, Sequence[float]] | None = None,
                 clearance: ClearanceMonitor | None = None, sim_time: float | None = None,
                 wall_time: float | None = None, extra: Mapping[str, Any] | None = None) -> dict:
    """The report of one run, JSON-ready (NaN and inf become null).

    Args:
        result: The :class:`~anticipate.app.runner.RunResult` (status, failure, placements, times).
        lab: The :class:`~anticipate.sim.lab.SimLab` of an in-process run: its scenario's layout
            gives the slots and ``lab.world.object_pose`` the true object poses. None over ROS.
        slots: The layout the mission started from (default: the lab scenario's).
        ground_truth: True ``(x, y, theta)`` by object id (default: from ``lab``); None and no lab:
            the placement errors are null.
        clearance: The clearance monitor fed with ground truth during the run (None: null).
        sim_time: Simulated seconds of the run (default ``result.sim_time``).
        wall_time: Wall seconds of the run (default ``result.wall_time``).
        extra: More keys to merge in (e.g. the bridge's latency figures).
    """
    if slots is None and lab is not None:
        slots = lab.scenario.layout()
    by_id = _slots_by_id(slots)
    truth_known = ground_truth is not None or lab is not None
    placements = []
    counts = {"table": 0, "chair": 0}
    for record in getattr(result, "placements", None) or []:
        slot_id = str(record.get("id"))
        cls = str(record.get("class"))
        counts[cls] = counts.get(cls, 0) + 1
        object_id = record.get("object")
        trans = yaw = None
        pose = None
        slot = by_id.get(slot_id)
        if slot is not None and object_id is not None:
            if ground_truth is not None:
                pose = ground_truth.get(str(object_id))
            elif lab is not None:
                try:
                    pose = lab.world.object_pose(str(object_id))
                except (KeyError, ValueError):
                    pose = None
            if pose is not None:
                trans, yaw = _true_error(pose, slot, cls)
        warnings = [str(w) for w in record.get("warnings") or []]
        placements.append({"id": slot_id, "class": cls, "object": object_id,
                           "trans_error_m": _number(trans), "yaw_error_deg": _number(yaw, 2),
                           "true_pose": _pose(pose),
                           "estimated_trans_error_m": _number(record.get("trans_error_m")),
                           "estimated_yaw_error_deg": _number(record.get("yaw_error_deg"), 2),
                           "estimated_pose": _pose(record.get("estimate")),
                           "checked_by": record.get("checked_by"), "warnings": warnings,
                           "time_s": _number(record.get("time"), 2)})
    sim = float(result.sim_time if sim_time is None else sim_time)
    wall = float(result.wall_time if wall_time is None else wall_time)
    has_clearance = clearance is not None and clearance.samples > 0
    report = {
        "status": str(result.status),
        "failure": result.failure,
        "tables_placed": counts.get("table", 0),
        "chairs_placed": counts.get("chair", 0),
        "placements": placements,
        "warnings": [f"{p['id']}: {w}" for p in placements for w in p["warnings"]],
        "min_clearance_m": _number(clearance.min_clearance) if clearance is not None and has_clearance else None,
        "collisions": int(clearance.collisions) if clearance is not None and has_clearance else None,
        "sim_time_s": _number(sim, 3),
        "wall_time_s": _number(wall, 3),
        "rtf": _number(sim / wall, 3) if wall > 0 else None,
        "ticks": int(getattr(result, "ticks", 0)),
        "stalls": int(getattr(result, "stalls", 0)),
        "separation_limited_s": _number(getattr(result, "separation_limited_s", 0.0), 2),
        "separation_stops": int(getattr(result, "separation_stops", 0)),
        "ground_truth": bool(truth_known),
    }
    if extra:
        report.update(_jsonable(dict(extra)))
    return report


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _number(value, 6)
    return value


def write_report(path: str | Path, report: Mapping[str, Any]) -> Path:
    """Writes ``report`` as indented JSON (creating the folder); a clear error when it cannot."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(_jsonable(dict(report)), indent=2, allow_nan=False) + "\n")
    except OSError as exc:
        raise UserError(f"{path}: cannot write the report: {exc.strerror}") from None
    return path


class GroundTruthRecorder:
    """Collects the bridge's ``/sim/ground_truth`` messages for the report (never for control).

    Feed it the decoded messages (:func:`anticipate.sim.ros2.ground_truth.parse_ground_truth`) with
    :meth:`update`; it keeps the newest object poses, the first and last simulated stamps and a
    :class:`ClearanceMonitor` over all of them.

    Args:
        robot_radius: Footprint radius for the clearance (default: the message's ``radius``).
    """

    def __init__(self, robot_radius: float | None = None) -> None:
        self.robot_radius = robot_radius
        self.clearance: ClearanceMonitor | None = None
        self.first_stamp: float | None = None
        self.last_stamp: float | None = None
        self.messages = 0
        self._objects: dict[str, list[float]] = {}
        self._robot: list[float] | None = None

    def update(self, data: Mapping[str, Any]) -> None:
        stamp = float(data["stamp"])
        robot = data["robot"]
        if self.clearance is None:
            radius = self.robot_radius
            if radius is None:
                radius = float(robot.get("radius", TIAGO.footprint_radius))
            self.clearance = ClearanceMonitor(radius)
        keypoints = [np.asarray(p["keypoints"], dtype=float).reshape(-1, 3) for p in data["persons"]]
        self.clearance.update(np.asarray(robot["pose"], dtype=float)[:2], [k for k in keypoints if k.size])
        self._objects = {str(o["id"]): [float(v) for v in o["pose"]] for o in data["objects"]}
        self._robot = [float(v) for v in robot["pose"]]
        self.first_stamp = stamp if self.first_stamp is None else self.first_stamp
        self.last_stamp = stamp
        self.messages += 1

    def objects(self) -> dict[str, list[float]] | None:
        """True object poses by id from the newest message (None before any)."""
        return dict(self._objects) if self.messages else None

    def robot_pose(self) -> list[float] | None:
        """The robot's true ``(x, y, theta)`` from the newest message (None before any)."""
        return None if self._robot is None else list(self._robot)

    def sim_elapsed(self) -> float | None:
        """Simulated seconds between the first and the newest message (None before two)."""
        if self.first_stamp is None or self.last_stamp is None or self.messages < 2:
            return None
        return self.last_stamp - self.first_stamp
