"""Where a recording's data comes from: :class:`RecordingSources`, for the simulated lab
(:func:`lab_sources`) and for the ROS 2 backend (:func:`ros2_sources`).

Everything is read through what the run already has: the robot interface (state, scene model,
static map), the navigator's cost map and plan (:attr:`~anticipate.control.navigator.Navigator.costmap`,
``path``), the backend's last virtual cloud (``virtual_obstacles()``, where the backend has one),
and in simulation the ground truth of the furniture. Nothing is recomputed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from anticipate.app.mcap_recording.markers import CameraView
from anticipate.control.anticipation import prediction_steps
from anticipate.control.costmap import LocalCostmap
from anticipate.robot.interface import ActionState, CameraIntrinsics, RobotInterface
from anticipate.scenario_specs import Scenario, WallSpec
from anticipate.scene import SceneModel, SceneObject, Slot
from anticipate.se3 import Matrix

__all__ = ["RecordingSources", "scenario_cameras", "lab_sources", "ros2_sources"]


@dataclass
class RecordingSources:
    """What a :class:`~anticipate.app.mcap_recording.writer.McapRecorder` reads at each instant.

    Attributes:
        robot: The robot (``now``, ``state``, ``static_map``).
        scene: The scene model to record (None: ``robot.scene_model()``).
        map_frame, odom_frame, base_frame: The REP-105 frames.
        odom_pose: The odometry pose ``(x, y, theta)`` in ``odom`` (None: ``odom`` is ``map``).
        costmap: The local cost map (None: no ``/local_costmap/costmap``).
        virtual_cloud: Alg. 1's last cloud ``((N, 3)`` in ``base_link``, stamp) (None: no
            ``/anticipate/virtual_obstacles``).
        plan: The global plan ``(N, 2)`` while navigating, else None (None: no ``/plan``).
        truth: The furniture where the simulator has it (None: no ``furniture_truth``).
        walls, slots, cameras: The scene's fixed parts (markers, the cameras' TF).
        laser_frame, laser_origin: The laser's frame and position in ``base_link`` (None: none).
        camera_frame, camera_pose: The head camera's optical frame and its ``(4, 4)`` pose in
            ``base_link`` (None: not on TF).
        steps: Alg. 1's prediction offsets, s (the predicted persons' markers).
        simulated: The data comes from a simulator (recorded in the provenance).
    """

    robot: RobotInterface
    scene: Callable[[], SceneModel] | None = None
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    odom_pose: Callable[[], np.ndarray | None] | None = None
    costmap: Callable[[], LocalCostmap | None] | None = None
    virtual_cloud: Callable[[], tuple[np.ndarray, float]] | None = None
    plan: Callable[[], np.ndarray | None] | None = None
    truth: Callable[[], list[SceneObject]] | None = None
    walls: Sequence[WallSpec] = ()
    slots: Sequence[Slot] = ()
    cameras: Sequence[CameraView] = ()
    laser_frame: str = "base_laser_link"
    laser_origin: Sequence[float] | None = None
    camera_frame: str = "head_camera_optical_frame"
    camera_pose: Callable[[dict[str, float]], Matrix | None] | None = None
    steps: np.ndarray = field(default_factory=lambda: np.zeros(1))
    simulated: bool = False


def scenario_cameras(scenario: Scenario | None) -> list[CameraView]:
    """The scenario's external cameras (their optical frames as the simulated sensor network
    renders them)."""
    if scenario is None:
        return []
    from anticipate.sim.view_geometry import look_at_pose  # the sensor network's camera geometry

    return [CameraView(c.name, look_at_pose(c.position, c.look_at),
                       CameraIntrinsics.from_fov(c.width, c.height, c.fov)) for c in scenario.cameras]


def _navigating_plan(navigator: Any) -> Callable[[], np.ndarray | None]:
    def plan() -> np.ndarray | None:
        path = getattr(navigator, "path", None)
        if path is None or navigator.status().state is not ActionState.RUNNING:
            return None
        return np.asarray(path, dtype=float)
    return plan


def lab_sources(lab: Any) -> RecordingSources:
    """The sources of a :class:`~anticipate.sim.lab.SimLab` run (``demo``, benches). The robot's
    ``scene_source`` is wrapped to see the scene models the run asks for (see the code)."""
    scenario = lab.scenario
    world, robot = lab.world, lab.robot
    specs = {f.object_id: f for f in scenario.furniture}

    # The lab's scene model predicts the sensor network's tracks to the instant it is asked for
    # (once per instant): asking at an instant the run did not would change the run. The
    # recording takes the newest one the run asked for.
    seen: dict[str, SceneModel] = {}
    source = robot.scene_source

    def observed() -> SceneModel:
        model = source() if source is not None else SceneModel(stamp=robot.now())
        seen["last"] = model
        return model

    robot.scene_source = observed

    def truth() -> list[SceneObject]:
        return [SceneObject(oid, specs[oid].cls, world.object_pose(oid), specs[oid].size)
                for oid in world.object_bodies if oid in specs]

    return RecordingSources(
        robot=robot, scene=lambda: seen.get("last") or SceneModel(stamp=robot.now()),
        odom_pose=robot.robot.odometry_pose,
        costmap=lambda: getattr(lab.navigator, "costmap", None),
        virtual_cloud=robot.virtual_obstacles, plan=_navigating_plan(lab.navigator), truth=truth,
        walls=scenario.walls, slots=scenario.layout().slots, cameras=scenario_cameras(scenario),
        laser_origin=tuple(float(v) for v in robot.robot.laser_origin_base()),
        camera_pose=lambda joints: robot.robot.camera_pose_base(),
        steps=prediction_steps(lab.config.alg1), simulated=True)


def ros2_sources(robot: Any, ros: Any, config: Any, *, scenario: Scenario | None = None,
                 slots: Sequence[Slot] = (), urdf: str | Path | None = None) -> RecordingSources:
    """The sources of ``run --backend ros2`` on a
    :class:`~anticipate.robot.ros2.backend.Ros2Robot` (no ground truth; the cost map is Nav2's
    and not recorded; the virtual cloud where the backend exposes ``virtual_obstacles()``).

    Args:
        robot: The backend.
        ros: Its :class:`~anticipate.robot.ros2.config.Ros2Config` (frames, laser origin).
        config: The run's config (Alg. 1's prediction offsets).
        scenario: The scenario the layout came from (walls, cameras), if any.
        slots: The layout's slots.
        urdf: The robot's URDF (the head camera's pose from the joint states); None: none.
    """
    from anticipate.robot.ros2.urdf_tree import UrdfError, UrdfTree

    camera_pose = None
    if urdf is not None:
        try:
            tree = UrdfTree.from_file(urdf)
        except (OSError, UrdfError):
            tree = None
        if tree is not None and ros.frames.camera in tree.links and ros.frames.base in tree.links:
            def camera_pose(joints: dict[str, float]) -> Matrix | None:
                try:
                    return tree.pose(ros.frames.base, ros.frames.camera, joints)
                except UrdfError:
                    return None

    def odom_pose() -> np.ndarray | None:
        odom = robot.subscriptions.odom
        return None if odom is None else np.asarray(odom[0], dtype=float)

    f = ros.frames
    return RecordingSources(
        robot=robot, map_frame=f.map, odom_frame=f.odom, base_frame=f.base, odom_pose=odom_pose,
        virtual_cloud=getattr(robot, "virtual_obstacles", None),
        walls=() if scenario is None else scenario.walls, slots=slots, cameras=scenario_cameras(scenario),
        laser_origin=tuple(ros.laser_origin), camera_frame=f.camera, camera_pose=camera_pose,
        steps=prediction_steps(config.alg1))
