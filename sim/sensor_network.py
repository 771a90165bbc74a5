"""The simulated smart edge sensor network: external cameras -> perception -> scene model M.

:class:`SensorNetwork` runs three pipelines at their configured rates (``config.perception``):

* persons (``person_rate``): the simulated keypoint detector - each person's 17 ground-truth
  joints projected into every external camera with pixel noise, dropped outside the image or when
  occluded - then :class:`anticipate.perception.persons.PersonTracker` (triangulation, tracks,
  constant-velocity Kalman filter);
* the robot (``robot_rate``): keypoints on the robot (fixed ones on the base, articulated ones -
  torso, head, shoulders - placed by the joint configuration the robot reports) detected the
  same way, fused to an SE(2) pose (:mod:`anticipate.perception.robot_pose`);
* objects (``object_rate``): rendered RGB-D frames -> :class:`SegmentationDetector` -> per-view
  table and chair poses -> cross-view fusion -> Kalman tracks. Rendering is sparse: a camera is
  re-rendered only while a tracked person or the robot is within ``render_near_distance`` of a
  tracked object it sees (at ``object_motion_render_scale``, at most
  ``object_max_views_per_update`` views per update, least recently rendered first), or at full
  resolution while it has unconfirmed tracks or was never rendered; static
  scenes keep their tracks without rendering. A track is dropped only after
  ``track_lost_after`` seconds in which rendered views that should see it found nothing and no
  person or robot stood at it (they hide it while carrying).

Occlusion test of a keypoint: the depth the camera would read at its pixel, obtained by a ray
cast from the optical centre toward the joint (what a full-resolution depth image reads there,
without rendering one); a hit on something other than the body itself nearer than the joint by
more than ``occlusion_tolerance`` hides the keypoint. That depth is also what the single-view
fallback of the triangulation uses.

Ground truth is read only to simulate the detectors (joint positions, the robot's link
positions); the scene model is built from the detections and rendered images alone.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.geometry import polygon_area, rectangle_corners
from anticipate.perception.chairs import detect_chairs
from anticipate.perception.detector import Detector, SegmentationDetector
from anticipate.perception.fusion import ObjectTrack, ObjectTracker, fuse_object_observations
from anticipate.perception.persons import KeypointView, PersonTracker
from anticipate.perception.pointcloud import project_points
from anticipate.perception.robot_pose import RobotPoseTracker, robot_pose_from_views
from anticipate.perception.tables import detect_tables
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scene import SceneModel
from anticipate.sim.cameras import render_rgbd

__all__ = ["SensorNetwork", "SensorNetworkStats", "ROBOT_BASE_KEYPOINTS", "ROBOT_LINK_KEYPOINTS"]

ROBOT_BASE_KEYPOINTS = np.array([
    [0.25, 0.0, 0.30], [0.10, 0.24, 0.30], [0.10, -0.24, 0.30],
    [-0.20, 0.17, 0.30], [-0.20, -0.17, 0.30],
])
"""Fixed keypoints on the base, in ``base_link`` (markers on the base's rim)."""

ROBOT_LINK_KEYPOINTS = ("torso_lift_link", "head_2_link", "head_camera_link",
                        "arm_left_1_link", "arm_right_1_link", "arm_left_4_link", "arm_right_4_link",
                        "gripper_left_link", "gripper_right_link")
"""Articulated keypoints: origins of these links (those the robot model has), placed by forward
kinematics of the joint configuration the robot reports (shoulders, elbows and grippers spread
the keypoints wider than the base: a better conditioned yaw)."""

_MIN_VISIBLE_KEYPOINTS = 3
_MIN_OBJECT_AREA_PX = 1500.0
"""An object view counts (for re-rendering and for missed detections) when the object's top
covers at least this many pixels at the render's resolution."""
_OCCLUDER_RADIUS = 1.2
"""A tracked object with a person or the robot this close is not counted as missed when a view
that should see it finds nothing (they hide it), m."""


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
    """

    def __init__(self, world, config: Config | None = None, robot=None,
                 detector: Detector | None = None, seed: int | None = None,
                 object_sizes: dict[str, tuple[float, float, float]] | None = None):
        self.world = world
        self.config = config or getattr(world, "config", None) or Config()
        self.cfg = self.config.perception
        self.robot = robot
        self.detector = detector or SegmentationDetector(classes=("table", "chair"))
        self.rng = np.random.default_rng(world.seed if seed is None else seed)
        self.object_tracker = ObjectTracker(self.cfg)
        self.person_tracker = PersonTracker(self.cfg)
        self.robot_tracker = RobotPoseTracker(
            self.cfg, footprint_radius=getattr(robot, "footprint_radius", 0.27))
        self.stats = SensorNetworkStats()
        sizes: dict[str, tuple[float, float, float]] = {}
        for spec in getattr(world.scenario, "furniture", []):
            sizes.setdefault(spec.cls, tuple(float(v) for v in spec.size))
        sizes.setdefault("table", (self.cfg.table_length, self.cfg.table_width, self.cfg.table_height))
        self.object_sizes = dict(object_sizes or sizes)
        self._next_person = -math.inf
        self._next_object = -math.inf
        self._next_robot = -math.inf
        self._rendered: dict[str, float] = {}
        self._movers_at_render: dict[str, list[np.ndarray]] = {}
        self._carrier_until: dict[str, float] = {}
        self._stamp = float(world.time)
        self._object_stamp = -math.inf
        self._robot_links = []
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

    # ---- the simulated keypoint detector -------------------------------------------------------
    def _detect_keypoints(self, points_by_body: list[tuple[int, np.ndarray, str]],
                          now: float) -> dict[str, list[KeypointView]]:
        """Projects each body's 3D keypoints into every camera with noise and occlusion.

        Returns:
            ``{hint: [KeypointView per camera that sees at least 3 keypoints]}``.
        """
        cams = list(self.world.cameras.values())
        out: dict[str, list[KeypointView]] = {hint: [] for _, _, hint in points_by_body}
        ray_from, ray_to, meta = [], [], []
        projected = {}
        for bi, (body, pts, hint) in enumerate(points_by_body):
            for ci, cam in enumerate(cams):
                uv, z = project_points(pts, cam.intrinsics, cam.pose)
                intr = cam.intrinsics
                with np.errstate(invalid="ignore"):
                    inside = (np.all(np.isfinite(uv), axis=1) & (z > cam.near) & (z < cam.far)
                              & (uv[:, 0] >= 0) & (uv[:, 0] <= intr.width - 1)
                              & (uv[:, 1] >= 0) & (uv[:, 1] <= intr.height - 1))
                if inside.sum() < _MIN_VISIBLE_KEYPOINTS:
                    continue
                ks = np.flatnonzero(inside)
                projected[(bi, ci)] = (uv, ks)
                ray_from.append(np.repeat(cam.position[None, :], len(ks), axis=0))
                ray_to.append(pts[ks])
                meta.append((bi, ci, ks))
        if not meta:
            return out
        frm = np.vstack(ray_from)
        to = np.vstack(ray_to)
        hits = []
        batch = 16000
        for s0 in range(0, len(frm), batch):
            hits += p.rayTestBatch(frm[s0:s0 + batch].tolist(), to[s0:s0 + batch].tolist(),
                                   physicsClientId=self.world.client)
        hit_id = np.array([h[0] for h in hits], dtype=int)
        frac = np.array([h[2] for h in hits], dtype=float)
        hit_pos = np.array([h[3] for h in hits], dtype=float)
        owner = np.concatenate([np.full(len(ks), points_by_body[bi][0]) for bi, _, ks in meta])
        length = np.linalg.norm(to - frm, axis=1)
        tol = self.cfg.occlusion_tolerance
        no_hit = hit_id < 0
        visible = no_hit | (hit_id == owner) | ((1.0 - frac) * length <= tol)
        seen_at = np.where(no_hit[:, None], to, hit_pos)  # what the depth image reads
        sigma = self.cfg.keypoint_pixel_noise
        start = 0
        for bi, ci, ks in meta:
            n = len(ks)
            vis_k = visible[start:start + n]
            at = seen_at[start:start + n]
            start += n
            if vis_k.sum() < _MIN_VISIBLE_KEYPOINTS:
                continue
            cam = cams[ci]
            uv = projected[(bi, ci)][0]
            K = len(uv)
            noisy = np.full((K, 2), np.nan)
            depth = np.full(K, np.nan)
            kv = ks[vis_k]
            noisy[kv] = uv[kv] + self.rng.normal(0.0, sigma, (len(kv), 2))
            depth[kv] = (at[vis_k] - cam.position) @ cam.pose[:3, 2]
            hint = points_by_body[bi][2]
            out[hint].append(KeypointView(cam.name, cam.intrinsics, cam.pose, noisy, depth, now,
                                          hint=hint))
        return out

    # ---- persons -------------------------------------------------------------------------------
    def update_persons(self, now: float) -> None:
        """Simulated keypoint detections of every person -> person tracks."""
        bodies = [(person.body_id, np.asarray(person.keypoints(), float), pid)
                  for pid, person in self.world.people.items()]
        views_by_person = self._detect_keypoints(bodies, now) if bodies else {}
        views = [v for vs in views_by_person.values() for v in vs]
        self.person_tracker.update(views, now)
        self.stats.person_updates += 1

    # ---- the robot -----------------------------------------------------------------------------
    def robot_reference_keypoints(self) -> np.ndarray:
        """``(K, 3)`` the robot's keypoints in ``base_link`` at its reported joint configuration."""
        ref = [ROBOT_BASE_KEYPOINTS]
        if self._robot_links:
            ref.append(np.array([self.robot.link_pose_in_base(j)[:3, 3] for j in self._robot_links]))
        return np.vstack(ref)

    def update_robot(self, now: float) -> None:
        """Simulated detections of the robot's keypoints -> SE(2) pose -> robot track."""
        ref = self.robot_reference_keypoints()
        T = self.robot.base_pose_matrix()  # the simulated detector sees the true robot
        world_pts = ref @ T[:3, :3].T + T[:3, 3]
        views = self._detect_keypoints([(self.robot.body, world_pts, "robot")], now).get("robot", [])
        fit = robot_pose_from_views(views, ref)
        self.robot_tracker.update(fit, now)
        self.stats.robot_updates += 1

    # ---- objects -------------------------------------------------------------------------------
    def _sees(self, cam, track: ObjectTrack) -> bool:
        x, y = track.pose[:2]
        z = track.size[2] if len(track.size) > 2 else 0.5
        uv, d = project_points(np.array([[x, y, z]]), cam.intrinsics, cam.pose)
        u, v = uv[0]
        return bool(np.isfinite(u) and cam.near < d[0] < cam.far
                    and 0 <= u < cam.intrinsics.width and 0 <= v < cam.intrinsics.height)

    def _expected_area(self, cam, track: ObjectTrack, scale: float = 1.0) -> float:
        """Pixels the object's top would cover in ``cam`` rendered at ``scale`` (0 if unseen)."""
        if not self._sees(cam, track):
            return 0.0
        L, W = track.size[0], track.size[1]
        H = track.size[2] if len(track.size) > 2 else 0.5
        corners = rectangle_corners(track.pose, L, W)
        uv, d = project_points(np.column_stack([corners, np.full(4, H)]), cam.intrinsics, cam.pose)
        if not np.all(np.isfinite(uv)) or np.any(d <= cam.near):
            return 0.0
        return polygon_area(uv) * scale * scale

    def _movers(self, now: float) -> list[np.ndarray]:
        """Ground positions of what can move furniture: tracked persons and the robot."""
        return list(self._keyed_movers(now).values())

    def _keyed_movers(self, now: float) -> dict[str, np.ndarray]:
        """:meth:`_movers` by key (``person_<track id>``, ``robot``)."""
        pts = {f"person_{pp.track_id}": np.asarray(pp.root[:2])
               for pp in self.person_tracker.persons(now) if np.all(np.isfinite(pp.root))}
        st = self.robot_tracker.state(now)
        if st is not None:
            pts["robot"] = np.asarray(st.pose[:2])
        elif self.robot is not None:
            pts["robot"] = np.asarray(self.robot.estimated_pose()[:2])
        return pts

    def _carriers(self, now: float) -> list[np.ndarray]:
        """Movers that were within ``render_near_distance`` of a tracked object during the last
        ``carrier_memory`` seconds: those may be carrying or pushing it, even where its track
        has been left behind."""
        near = self.cfg.render_near_distance
        out = []
        for key, m in self._keyed_movers(now).items():
            if any(np.hypot(*(t.pose[:2] - m)) < near for t in self.object_tracker.tracks):
                self._carrier_until[key] = now + self.cfg.carrier_memory
            if self._carrier_until.get(key, -math.inf) >= now:
                out.append(m)
        return out

    def cameras_due(self, now: float) -> tuple[list[str], list[str]]:
        """Cameras whose object view must be rendered now (see the module docstring).

        Returns:
            ``(start_up, motion)``: cameras never rendered or seeing unconfirmed tracks (rendered
            at full resolution), and cameras seeing a tracked object with a person or the robot
            within ``render_near_distance`` or seeing a carrier that moved since the camera's last
            render (least recently rendered first).
        """
        movers = self._movers(now)
        carriers = self._carriers(now)
        start_up, motion = [], []
        near = self.cfg.render_near_distance
        scale = self.cfg.object_motion_render_scale
        quality = {}
        for name, cam in self.world.cameras.items():
            if name not in self._rendered:
                start_up.append(name)
                continue
            seen = [t for t in self.object_tracker.tracks if self._sees(cam, t)]
            if any(not t.confirmed for t in seen):
                start_up.append(name)
                continue
            moving = [t for t in seen if any(np.hypot(*(t.pose[:2] - m)) < near for m in movers)]
            if moving:
                area = max(self._expected_area(cam, t, scale) for t in moving)
                if area >= _MIN_OBJECT_AREA_PX:
                    motion.append(name)
                    quality[name] = area
                    continue
            if self._mover_moved_in_view(name, cam, carriers):
                # Something that can carry furniture moved through this view since it was last
                # rendered: an object may have left or arrived where no track expects one (a
                # table set down on its slot, a chair pushed away from its old track).
                motion.append(name)
                quality[name] = 0.0
        # least recently rendered first among the views that show the moving objects well
        motion.sort(key=lambda n: (self._rendered.get(n, -math.inf), -quality[n]))
        return start_up, motion

    def _mover_moved_in_view(self, name: str, cam, movers: list[np.ndarray]) -> bool:
        """True if a carrier (see :meth:`_carriers`) in ``cam``'s view is farther than
        ``render_moved_distance`` from every mover position recorded at its last render."""
        before = self._movers_at_render.get(name, [])
        moved = self.cfg.render_moved_distance
        for m in movers:
            uv, d = project_points(np.array([[m[0], m[1], 0.8]]), cam.intrinsics, cam.pose)
            u, v = uv[0]
            if not (np.isfinite(u) and cam.near < d[0] < cam.far
                    and 0 <= u < cam.intrinsics.width and 0 <= v < cam.intrinsics.height):
                continue
            if all(np.hypot(*(m - b)) > moved for b in before):
                return True
        return False

    def _render(self, name: str, scale: float):
        cam = self.world.cameras[name]
        t0 = time.perf_counter()
        if scale >= 0.999:
            frame = self.world.render_camera(name)
        else:
            i = cam.intrinsics
            intr = CameraIntrinsics.from_fov(max(16, int(round(i.width * scale))),
                                             max(12, int(round(i.height * scale))), cam.fov)
            frame = render_rgbd(self.world.client, cam.pose, intr, cam.near, cam.far,
                                self.world.label_link, label_id=self.world.label_id,
                                frame_id="map", stamp=self.world.time, camera=name)
        self.stats.render_s += time.perf_counter() - t0
        self.stats.renders += 1
        self._rendered[name] = self.world.time
        self._movers_at_render[name] = self._movers(self.world.time)
        return frame

    def update_objects(self, now: float, cameras: list[str] | None = None) -> None:
        """Renders the due cameras, estimates tables and chairs per view, fuses and tracks.

        Args:
            now: Time.
            cameras: Render exactly these (full resolution) instead of the due ones.
        """
        if cameras is None:
            start_up, motion = self.cameras_due(now)
            limit = self.cfg.object_max_views_per_update
            if limit > 0:
                motion = motion[:limit]
            jobs = [(n, 1.0) for n in start_up] + [(n, self.cfg.object_motion_render_scale)
                                                   for n in motion if n not in start_up]
        else:
            jobs = [(n, 1.0) for n in cameras if n in self.world.cameras]
        observations = []
        rendered = []
        for name, scale in jobs:
            frame = self._render(name, scale)
            rendered.append((self.world.cameras[name], scale))
            dets = self.detector.detect(frame)
            table_dets = [d for d in dets if d.cls == "table"]
            t0 = time.perf_counter()
            tables = detect_tables(frame, table_dets, self.cfg, sizes=self.object_sizes)
            if table_dets and scale >= 0.999:
                per = (time.perf_counter() - t0) * 1e3 / len(table_dets)
                self.stats.table_ms.extend([per] * len(table_dets))
            chairs = detect_chairs(frame, dets, self.cfg, sizes=self.object_sizes)
            observations += [t.to_observation(now) for t in tables]
            observations += [c.to_observation(now) for c in chairs]
        if not rendered:
            return
        fused = fuse_object_observations(observations, self.cfg)
        movers = self._movers(now)

        def looked_at(track: ObjectTrack) -> bool:
            # A mover right at the object may hide it (a person carrying a table): not a miss;
            # nor is a view where the object would be too small to be estimated.
            if any(np.hypot(*(track.pose[:2] - m)) < _OCCLUDER_RADIUS for m in movers):
                return False
            return any(self._expected_area(c, track, sc) >= _MIN_OBJECT_AREA_PX
                       for c, sc in rendered)

        near = self.cfg.render_near_distance

        def mobile(track: ObjectTrack) -> bool:
            return any(np.hypot(*(track.pose[:2] - m)) < near for m in movers)

        self.object_tracker.update(fused, now, looked_at=looked_at, mobile=mobile)
        self._object_stamp = now
        self.stats.object_updates += 1

    # ---- output --------------------------------------------------------------------------------
    def scene_model(self, now: float | None = None) -> SceneModel:
        """The current scene model M: confirmed person tracks (predicted to ``now``), the robot's
        external pose estimate (None if unseen) and the confirmed object tracks."""
        now = float(self._stamp if now is None else now)
        return SceneModel(stamp=now, persons=self.person_tracker.persons(now),
                          robot=self.robot_tracker.state(now),
                          objects=self.object_tracker.objects())
