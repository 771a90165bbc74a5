"""The simulated smart edge sensor network: external cameras -> perception -> scene model M.

:class:`SensorNetwork` runs three pipelines at their configured rates (``config.perception``):

* persons (``person_rate``): the simulated keypoint detector
  (:mod:`anticipate.sim.keypoint_detector`: each person's 17 ground-truth joints projected into
  every external camera with pixel noise, dropped outside the image or when occluded), then
  :class:`anticipate.perception.persons.PersonTracker` (triangulation, tracks, constant-velocity
  Kalman filter);
* the robot (``robot_rate``): keypoints on the robot (fixed ones on the base, articulated ones -
  torso, head, shoulders - placed by the joint configuration the robot reports) detected the
  same way, fused to an SE(2) pose (:mod:`anticipate.perception.robot_pose`);
* objects (``object_rate``): the views the render-scheduling policy
  (:mod:`anticipate.sim.render_scheduling`) asks for are rendered (whole images or windows of
  them, :func:`anticipate.sim.cameras.render_rgbd`) and go through the object pipeline
  (:mod:`anticipate.sim.object_pipeline`: instance masks -> per-view table and chair poses ->
  cross-view fusion -> Kalman tracks).

The movers the policy watches are the tracked persons (``person_<track id>``) and the robot
(``robot``: its external estimate or, before it has one, its own localization), as perceived.

A camera can be made to fail (:meth:`SensorNetwork.set_camera_fault`: dead, or NaN keypoints) for
the fault bench (:mod:`anticipate.sim.faults`).

Ground truth is read only to simulate the detectors (joint positions, the robot's link
positions); the scene model is built from the detections and rendered images alone.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from anticipate.config import Config
from anticipate.perception.detector import Detector
from anticipate.perception.fusion import ObjectObservation, ObjectTracker
from anticipate.perception.keypoint_views import KeypointView
from anticipate.perception.persons import PersonTracker
from anticipate.perception.robot_pose import robot_pose_from_views
from anticipate.perception.robot_pose_tracker import RobotPoseTracker
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.robot.model import TIAGO
from anticipate.scene import SceneModel
from anticipate.sim.cameras import ExternalCamera, crop_intrinsics, render_rgbd
from anticipate.sim.keypoint_detector import ROBOT_BASE_KEYPOINTS, ROBOT_LINK_KEYPOINTS, KeypointDetector
from anticipate.sim.object_pipeline import ObjectPipeline
from anticipate.sim.render_scheduling import RenderJob, RenderScheduler
from anticipate.sim.robot import SimRobot
from anticipate.sim.view_geometry import Window, scaled_image
from anticipate.sim.world import SimWorld

__all__ = ["CAMERA_FAULTS", "SensorNetwork", "SensorNetworkStats"]

CAMERA_FAULTS = ("dead", "nan_keypoints")
"""The faults :meth:`SensorNetwork.set_camera_fault` injects into a camera."""


@dataclass
class SensorNetworkStats:
    """Counters and timings of a sensor network run (for benchmarks and reports)."""

    renders: int = 0
    object_updates: int = 0
    person_updates: int = 0
    robot_updates: int = 0
    table_ms: list[float] = field(default_factory=list)
    """Per table estimate, per view: table pipeline wall time, ms (rendering excluded)."""
    render_s: float = 0.0
    pixels: int = 0
    """Pixels rendered."""
    window_renders: int = 0
    """Renders of an image window (see :mod:`anticipate.sim.render_scheduling`)."""
    keypoint_views: dict[str, int] = field(default_factory=dict)
    """Per camera, the keypoint views (of a person or the robot) it gave."""
    nan_views: int = 0
    """Keypoint views made NaN by a ``nan_keypoints`` camera fault (:meth:`SensorNetwork.set_camera_fault`)."""


class SensorNetwork:
    """External cameras of a :class:`~anticipate.sim.world.SimWorld` -> scene model.

    Args:
        world: The simulated lab (its ``cameras``, ``people``, ``render_camera``).
        config: System config (``perception`` section); defaults to the world's.
        robot: The :class:`~anticipate.sim.robot.SimRobot`, when the robot should be localised
            from outside (and counted as a moving thing near objects).
        detector: Instance detector of the object pipeline (default: the renderer's segmentation).
        seed: Seed of the detector noise (default: the world's seed).
        object_sizes: Furniture model size per class (default: the scenario's first of each
            class, else the config's).

    Attributes:
        person_tracker: The person tracks.
        robot_tracker: The robot's external pose track.
        object_tracker: The object tracks.
        keypoint_detector: The simulated keypoint detector.
        render_scheduler: The render-scheduling policy.
        object_pipeline: Rendered views -> object tracks.
        stats: Counters and timings.
    """

    def __init__(self, world: SimWorld, config: Config | None = None, robot: SimRobot | None = None,
                 detector: Detector | None = None, seed: int | None = None,
                 object_sizes: dict[str, tuple[float, float, float]] | None = None) -> None:
        self.world = world
        self.config = config or getattr(world, "config", None) or Config()
        self.cfg = self.config.perception
        self.robot = robot
        rng = np.random.default_rng(world.seed if seed is None else seed)
        self.keypoint_detector = KeypointDetector(world.client, self.cfg, rng)
        self.object_tracker = ObjectTracker(self.cfg)
        self.person_tracker = PersonTracker(self.cfg)
        radius = robot.footprint_radius if robot is not None else TIAGO.footprint_radius
        self.robot_tracker = RobotPoseTracker(self.cfg, footprint_radius=radius)
        self.stats = SensorNetworkStats()
        sizes: dict[str, tuple[float, float, float]] = {}
        for spec in world.scenario.furniture:
            sizes.setdefault(spec.cls, (float(spec.size[0]), float(spec.size[1]), float(spec.size[2])))
        sizes.setdefault("table", (self.cfg.table_length, self.cfg.table_width, self.cfg.table_height))
        self.object_sizes = dict(object_sizes or sizes)
        self.render_scheduler = RenderScheduler(self.cfg)
        self.object_pipeline = ObjectPipeline(self.cfg, self.object_tracker, detector, self.object_sizes)
        self._next_person = -math.inf
        self._next_object = -math.inf
        self._next_robot = -math.inf
        self._movers_cache: tuple[float, dict[str, np.ndarray]] | None = None
        self._stamp = float(world.time)
        self._robot_links: list[int] = []
        self._camera_faults: dict[str, str] = {}
        if robot is not None:
            self._robot_links = [robot.link_index[n] for n in ROBOT_LINK_KEYPOINTS
                                 if n in robot.link_index]

    # ---- scheduling --------------------------------------------------------------------------
    def update(self, now: float | None = None) -> None:
        """Runs every pipeline that is due at ``now`` (default: the world's time); a rate <= 0
        disables its pipeline."""
        now = float(self.world.time if now is None else now)
        self._stamp = now
        c = self.cfg
        if c.person_rate > 0 and now >= self._next_person:
            self._next_person = now + 1.0 / c.person_rate
            self.update_persons(now)
        if self.robot is not None and c.robot_rate > 0 and now >= self._next_robot:
            self._next_robot = now + 1.0 / c.robot_rate
            self.update_robot(now)
        if c.object_rate > 0 and now >= self._next_object:
            self._next_object = now + 1.0 / c.object_rate
            self.update_objects(now)

    def step_hook(self, dt: float) -> None:
        """For ``SimWorld.add_step_hook``: runs :meth:`update` at the world's time."""
        self.update(self.world.time)

    def _cameras(self) -> list[ExternalCamera]:
        """The cameras that work (not ``dead``)."""
        return [c for n, c in self.world.cameras.items() if self._camera_faults.get(n) != "dead"]

    # ---- fault injection -----------------------------------------------------------------------
    def set_camera_fault(self, name: str, fault: str | None) -> None:
        """Fault injection: camera ``name`` is ``dead`` (it gives no keypoints and no images),
        gives ``nan_keypoints`` (every keypoint of its detections NaN, depth too) or works again
        (None).

        Raises:
            ValueError: No camera ``name``, or an unknown fault.
        """
        if name not in self.world.cameras:
            raise ValueError(f"no camera {name!r}")
        if fault is None:
            self._camera_faults.pop(name, None)
        elif fault in CAMERA_FAULTS:
            self._camera_faults[name] = fault
        else:
            raise ValueError(f"camera fault must be one of {CAMERA_FAULTS}, got {fault!r}")

    def camera_fault(self, name: str) -> str | None:
        """The fault of camera ``name`` (:meth:`set_camera_fault`), None when it works."""
        return self._camera_faults.get(name)

    def _detect(self, bodies: list[tuple[int, np.ndarray, str]], now: float) -> dict[str, list[KeypointView]]:
        """The keypoint detector's views of ``bodies`` in the working cameras, with the camera
        faults applied and the views counted per camera."""
        out = self.keypoint_detector.detect(self._cameras(), bodies, now)
        counts = self.stats.keypoint_views
        for views in out.values():
            for k, view in enumerate(views):
                counts[view.camera] = counts.get(view.camera, 0) + 1
                if self._camera_faults.get(view.camera) == "nan_keypoints":
                    views[k] = replace(view, keypoints_px=np.full_like(view.keypoints_px, np.nan),
                                       depth=np.full_like(view.depth, np.nan))
                    self.stats.nan_views += 1
        return out

    # ---- persons -------------------------------------------------------------------------------
    def update_persons(self, now: float) -> None:
        """Simulated keypoint detections of every person -> person tracks."""
        bodies = [(person.body_id, np.asarray(person.keypoints(), float), pid)
                  for pid, person in self.world.people.items()]
        views_by_person = self._detect(bodies, now) if bodies else {}
        views = [v for vs in views_by_person.values() for v in vs]
        self.person_tracker.update(views, now)
        self.stats.person_updates += 1

    # ---- the robot -----------------------------------------------------------------------------
    def robot_reference_keypoints(self) -> np.ndarray:
        """``(K, 3)`` the robot's keypoints in ``base_link`` at its reported joint configuration."""
        ref = [ROBOT_BASE_KEYPOINTS]
        if self._robot_links:
            ref.append(np.array([T[:3, 3] for T in self._robot().link_poses_in_base(self._robot_links)]))
        return np.vstack(ref)

    def robot_keypoints(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot's reference keypoints (``base_link``) and where they truly are in ``map``
        (the simulated detector sees the true robot).

        Raises:
            ValueError: The sensor network has no robot.
        """
        ref = self.robot_reference_keypoints()
        T = self._robot().base_pose_matrix()
        return ref, ref @ T[:3, :3].T + T[:3, 3]

    def _robot(self) -> SimRobot:
        if self.robot is None:
            raise ValueError("the sensor network has no robot")
        return self.robot

    def update_robot(self, now: float) -> None:
        """Simulated detections of the robot's keypoints -> SE(2) pose -> robot track."""
        ref, world_pts = self.robot_keypoints()
        body = self._robot().body
        views = self._detect([(body, world_pts, "robot")], now).get("robot", [])
        fit = robot_pose_from_views(views, ref, outlier_px=self.cfg.robot_fit_outlier_px)
        self.robot_tracker.update(fit, now)
        self.stats.robot_updates += 1

    # ---- objects -------------------------------------------------------------------------------
    def _keyed_movers(self, now: float) -> dict[str, np.ndarray]:
        """Poses ``(x, y, yaw)`` of the movers by key (``person_<track id>`` with yaw NaN,
        ``robot``), as perceived (person tracks, the robot's external estimate or, before it has
        one, the robot's own localization); computed once per instant."""
        cached = self._movers_cache
        if cached is not None and cached[0] == now:
            return cached[1]
        pts = {f"person_{pp.track_id}": np.array([pp.root[0], pp.root[1], math.nan])
               for pp in self.person_tracker.persons(now) if np.all(np.isfinite(pp.root[:2]))}
        st = self.robot_tracker.state(now)
        if st is not None:
            pts["robot"] = np.asarray(st.pose[:3], dtype=float)
        elif self.robot is not None:
            pts["robot"] = np.asarray(self.robot.estimated_pose()[:3], dtype=float)
        self._movers_cache = (now, pts)
        return pts

    def _render(self, name: str, image: CameraIntrinsics, window: Window | None = None,
                movers: frozenset[str] | None = None) -> RGBDFrame:
        """Renders view ``name`` as an image of intrinsics ``image`` (see
        :func:`~anticipate.sim.view_geometry.scaled_image`), the whole of it or its pixel
        ``window``; the motion of ``movers`` (default: all) counts from now for that view."""
        cam = self.world.cameras[name]
        t0 = time.perf_counter()
        if image is cam.intrinsics and window is None:
            frame = self.world.render_camera(name)
        else:
            intr = image
            if window is not None:
                intr = crop_intrinsics(image, window)
                self.stats.window_renders += 1
            frame = render_rgbd(self.world.client, cam.pose, intr, cam.near, cam.far,
                                self.world.label_link, label_id=self.world.label_id,
                                frame_id="map", stamp=self.world.time, camera=name)
        self.stats.render_s += time.perf_counter() - t0
        self.stats.renders += 1
        self.stats.pixels += frame.intrinsics.width * frame.intrinsics.height
        self.render_scheduler.rendered(name, self.world.time, self._keyed_movers(self.world.time), movers)
        return frame

    def update_objects(self, now: float, cameras: list[str] | None = None) -> None:
        """Renders the due views, estimates tables and chairs per view, fuses and tracks.

        Args:
            now: Time.
            cameras: Render exactly these (full resolution, whole images) instead of the due ones.
        """
        working = {c.name: c for c in self._cameras()}
        if cameras is None:
            jobs = self.object_pipeline.plan(self.render_scheduler, now, self._keyed_movers(now), working)
        else:
            jobs = [RenderJob(n, 1.0, None, None) for n in cameras if n in working]
        observations: list[ObjectObservation] = []
        rendered: list[tuple[ExternalCamera, float, Window | None]] = []
        for job in jobs:
            cam = self.world.cameras[job.camera]
            image, win = scaled_image(cam, job.scale, job.window)
            frame = self._render(job.camera, image, win, None if win is None else job.movers)
            rendered.append((cam, job.scale, job.window))
            obs, table_ms = self.object_pipeline.observe(frame, image, win, job.scale, now)
            self.stats.table_ms.extend(table_ms)
            observations += obs
        if not rendered:
            return
        movers = [m[:2] for m in self._keyed_movers(now).values()]
        self.object_pipeline.finish(self.render_scheduler, observations, now, rendered, movers)
        self.stats.object_updates += 1

    # ---- output --------------------------------------------------------------------------------
    def scene_model(self, now: float | None = None) -> SceneModel:
        """The current scene model M: confirmed person tracks (predicted to ``now``), the robot's
        external pose estimate (None if unseen) and the confirmed object tracks."""
        now = float(self._stamp if now is None else now)
        return SceneModel(stamp=now, persons=self.person_tracker.persons(now),
                          robot=self.robot_tracker.state(now),
                          objects=self.object_pipeline.scene_objects())
