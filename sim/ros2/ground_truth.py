"""The simulator's ground truth on ROS 2, for evaluation only.

Topic :data:`GROUND_TRUTH_TOPIC` (``std_msgs/String``, JSON, reliable, published by
:class:`~anticipate.sim.ros2.bridge.SimBridge`): the true robot pose, object poses and person
keypoints, which ``anticipate run`` uses for the report's metrics (true placement errors,
clearance to people) and nothing else. A real robot has no such topic.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the lab's module loads pybullet: only its type is needed here
    from anticipate.sim.lab import SimLab

__all__ = ["GROUND_TRUTH_TOPIC", "ground_truth_message", "parse_ground_truth"]

GROUND_TRUTH_TOPIC = "/sim/ground_truth"
"""Default topic of the evaluation-only ground truth (JSON in ``std_msgs/String``)."""


def ground_truth_message(lab: SimLab, clearance_robot_radius: float | None = None) -> dict:
    """The lab's ground truth as the JSON of :data:`GROUND_TRUTH_TOPIC`.

    ``{"stamp": simulated s, "robot": {"pose": [x, y, theta], "radius": m},
    "objects": [{"id", "class", "pose": [x, y, theta]}], "persons": [{"id", "keypoints":
    [[x, y, z], ...]}]}`` in ``map``, poses rounded to 0.1 mm / 0.1 mrad, keypoints to 1 mm.
    """
    truth = lab.world.ground_truth()
    radius = lab.robot.footprint_radius if clearance_robot_radius is None else clearance_robot_radius
    pose = np.asarray(lab.robot.ground_truth_pose(), dtype=float)
    return {
        "stamp": round(float(lab.world.time), 4),
        "robot": {"pose": np.round(pose[:3], 4).tolist(), "radius": float(radius)},
        "objects": [{"id": o.object_id, "class": o.cls.value,
                     "pose": np.round(np.asarray(o.pose, dtype=float), 4).tolist()}
                    for o in truth.objects],
        "persons": [{"id": int(p.track_id), "keypoints": _finite_rows(p.keypoints)}
                    for p in truth.persons],
    }


def _finite_rows(points: np.ndarray) -> list:
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return np.round(pts[np.all(np.isfinite(pts), axis=1)], 3).tolist()


def parse_ground_truth(text: str) -> dict | None:
    """The decoded :data:`GROUND_TRUTH_TOPIC` JSON, or None when it is not one (wrong keys,
    NaN...)."""
    try:
        data = json.loads(text)
        pose = np.asarray(data["robot"]["pose"], dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            return None
        float(data["stamp"])
        for obj in data["objects"]:
            if np.asarray(obj["pose"], dtype=float).shape != (3,):
                return None
            str(obj["id"]), str(obj["class"])
        for person in data["persons"]:
            kp = np.asarray(person["keypoints"], dtype=float)
            if kp.size and (kp.ndim != 2 or kp.shape[1] != 3):
                return None
    except (ValueError, KeyError, TypeError):
        return None
    return data
