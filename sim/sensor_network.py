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
  table and chair poses -> cross-view fusion -> Kalman tracks.

Rendering is sparse, by one rule: *furniture moves only while something in contact with it moves*.
A tracked person or the robot whose centre is within ``render_contact_distance`` of a tracked
object's footprint is in contact with it (the person gripping a table's end, the robot grasping a
table edge or a chair's backrest, anyone pushing), and stays so out to twice that distance while
the track lags behind (the robot pulling a chair backwards). Which views are rendered at an object update:

1. start-up, full resolution: a view never rendered, and the two best views (largest expected
   image) of each unconfirmed track nobody is in contact with (a new object; one being moved is
   rendered by rule 2);
2. motion, ``object_motion_render_scale``: a view that shows an object with a mover in contact
   (where the object is tracked, or where its movers are if the track lags behind them) when one
   of those movers moved more than ``render_moved_distance`` since that view's last render (the
   robot's turn counts 0.5 m per radian); of each object's two best views (largest expected
   image) the one rendered longest ago, at most ``object_max_views_per_update`` views per update,
   least recently rendered first; a view in which the object would be too small at that scale
   is rendered larger instead (a far table at the smallest scale at which it covers as many
   pixels as a near one at the motion scale, a chair at full resolution), and when the track
   lags behind its movers the views are ranked by the object's expected image where the movers
   are. Between updates the track moves with the mean displacement of two or more movers that
   stayed in contact and moved alike (a table carried between a person and the robot goes where
   they go), so it stays in the association gate when a view misses it (hidden by its
   carriers); a table gets its motion views only every ``table_motion_render_period`` (tables
   move only when carried, and then their track goes with the carriers; a table bumped out of
   the gate between two views is re-found by its identity, see below), a chair (pushed by the
   robot alone: its track cannot follow it) at every object update;
3. settle, full resolution: an object that moved, once the movers in contact with it stand still
   (it was set down, or they let go and left): its best view (largest expected image of its
   top), retried after ``render_settle_period`` (then twice, four and eight times as long: its
   movers may stand in the way) until that view sees it where it is tracked (or the track is
   dropped), and once more after the next (backed-off) period while a mover is still in contact
   (lowering it or letting go may nudge it), so the scene model holds an accurate pose of moved
   furniture.

4. search, full resolution: when the track of a moved object is dropped, the view nearest to
   each mover last in contact with it (where the object went), every ``render_settle_period``
   until a track of that object in contact with them is confirmed anew (at most 10 s).

Windows: a view rendered for particular objects (the tentative tracks of rule 1, rules 2 and 3)
renders only the window of its image in which those objects can be - their tracked boxes grown by
``_WINDOW_MARGIN``, projected - with the intrinsics of that window
(:func:`anticipate.sim.cameras.crop_intrinsics`): the very pixels of the whole image there, at a
cost that falls with the window's pixels (a table 8 m away: ~5 % of them). A motion view whose
window has no more pixels than the whole image at the motion scale renders at full resolution
(as cheap, and sharper). A detection that reaches a window edge inside the image is dropped (its
object goes on beyond the window); a settle view after one that missed its object, start-up and
search views render the whole image. Only the movers in contact with a window's objects count
their motion from a window render.

An object moved out of its track's association gate between two sightings (a fast push, a carry
whose views were blocked) keeps its track: an observation naming the object (the detector's
instance hint, standing in for re-identification by appearance) re-seeds the track of that name
when someone was in contact with it (``ObjectTracker.update(relocatable=...)``). Should a new track
start anyway, the confirmed track seen now whose observations carry the object's identity takes
the identity back from a track of it not seen for a second (a ghost left behind, dropped).

Static scenes, and people walking about without touching furniture, need no renders; their
tracks stay. A track is dropped only after ``track_lost_after`` seconds in which rendered views
that should see it found nothing and no person or robot stood at it (they hide it while
carrying).

Occlusion test of a keypoint: the depth the camera would read at its pixel, obtained by a ray
cast from the optical centre toward the joint (what a full-resolution depth image reads there,
without rendering one); a hit on something other than the body itself nearer than the joint by
more than ``occlusion_tolerance`` hides the keypoint. That depth is also what the single-view
fallback of the triangulation uses. All bodies of an update are projected at once and cast in one
``rayTestBatch``, with the noise drawn in the order of separate detections: the same views.

Ground truth is read only to simulate the detectors (joint positions, the robot's link
positions); the scene model is built from the detections and rendered images alone.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from itertools import chain

import cv2
import numpy as np
import pybullet as p

from anticipate.config import Config
from anticipate.geometry import rectangle_corners
from anticipate.perception.chairs import detect_chairs
from anticipate.perception.detector import Detector, SegmentationDetector
from anticipate.perception.fusion import ObjectTrack, ObjectTracker, fuse_object_observations
from anticipate.perception.persons import KeypointView, PersonTracker
from anticipate.perception.pointcloud import project_points
from anticipate.perception.robot_pose import RobotPoseTracker, robot_pose_from_views
from anticipate.perception.tables import detect_tables
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scene import SceneModel, SceneObject
from anticipate.sim.cameras import crop_intrinsics, render_rgbd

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
_MIN_MOTION_AREA_PX = 1500.0
"""A motion view renders at ``object_motion_render_scale`` when the object covers at least this
many pixels there, else at full resolution (in the demo, half-resolution views of tables covering
600-700 px there were biased by ~5 cm, against ~0.5 cm at full resolution)."""
_MOTION_SCALE_STEP = 0.125
"""Render scales of table motion views that are too small at ``object_motion_render_scale`` are
rounded up to multiples of this (a few distinct image sizes)."""
_WINDOW_MARGIN = 0.4
"""A view rendered for some objects only covers the window of the image in which they can be:
their tracked boxes grown by this much on the ground (what a carried object moves between two
object updates, or a pushed chair ahead of its lagging track), m."""
_WINDOW_HEIGHT_MARGIN = 0.3
"""... and this much upward (a table lifted by its carriers), m."""
_WINDOW_PAD_PX = 8
_WINDOW_MAX_FRACTION = 0.6
"""A window larger than this fraction of the image is rendered as the whole image."""
_OCCLUDER_RADIUS = 1.2
"""A tracked object with a person or the robot this close is not counted as missed when a view
that should see it finds nothing (they hide it), m."""
_TURN_LEVER = 0.5
_SEARCH_TIME = 10.0
"""How long the views around the movers of a lost moved object are searched, s."""
_GHOST_AGE = 1.0
"""A track not seen for this long while another track is seen now with its identity is a ghost
left behind by its object, s."""
"""Metres of motion a radian of the robot's turn counts for (what it holds swings about it)."""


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
    """Renders of an image window (see :meth:`SensorNetwork.cameras_due`)."""


@dataclass
class _TrackAt:
    """Where a lagging track's object probably is (at its movers), for view selection."""

    pose: np.ndarray
    size: tuple
    cls: str


@dataclass
class _Gone:
    """A dropped track, known by its id only."""

    track_id: int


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
        self._movers_at_render: dict[str, dict[str, np.ndarray]] = {}
        self._movers_at_update: dict[str, np.ndarray] = {}
        self._movers_cache: tuple[float, dict[str, np.ndarray]] | None = None
        self._contacts_at_update: dict[int, list[str]] = {}
        self._moved_tracks: set[int] = set()
        self._settling: dict[int, str] = {}
        self._next_settle: dict[int, float] = {}
        self._settle_tries: dict[int, int] = {}
        self._last_contacts: dict[int, list[str]] = {}
        self._searches: list[dict] = []
        self._track_names: dict[int, str] = {}
        self._motion_scale: dict[str, float] = {}
        self._motion_views_of: dict[str, set[int]] = {}
        self._table_motion_render: dict[int, float] = {}
        self._view_windows: dict[str, tuple[int, int, int, int] | None] = {}
        self._view_keys: dict[str, set[str]] = {}
        self._scene_objects_cache: tuple[tuple, list[SceneObject]] | None = None
        self._stamp = float(world.time)
        self._object_stamp = -math.inf
        self._rig: dict | None = None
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
        if not points_by_body:
            return out
        rig = self._camera_rig(cams)
        # every body's keypoints projected into every camera at once
        pts_all = [np.asarray(pts, dtype=float).reshape(-1, 3) for _, pts, _ in points_by_body]
        sizes = [len(pts) for pts in pts_all]
        offsets = np.cumsum([0] + sizes)
        all_pts = np.concatenate(pts_all) if len(pts_all) > 1 else pts_all[0]
        uv_all, _, inside_all = self._project_all(rig, all_pts)
        # (body, camera) pairs that see enough keypoints: one ray per keypoint inside the image,
        # ordered by body, camera, keypoint
        B, K = len(sizes), max(sizes)
        if min(sizes) == K:  # every body has K keypoints: (camera, body, keypoint) at once
            inside = inside_all.reshape(len(cams), B, K)
            counts = inside.sum(axis=2)  # (C, B)
            enough = (counts >= _MIN_VISIBLE_KEYPOINTS).T  # (B, C)
            ray_b, ray_cam, ray_k = np.nonzero(inside.transpose(1, 0, 2) & enough[:, :, None])
            pair_b, pair_c = np.nonzero(enough)
            n_rays = counts.T[pair_b, pair_c]
        else:
            ray_b, ray_cam, ray_k, pair_b, pair_c, n_rays = [], [], [], [], [], []
            for bi in range(B):
                inside = inside_all[:, offsets[bi]:offsets[bi + 1]]
                n_in = inside.sum(axis=1)
                cs = np.flatnonzero(n_in >= _MIN_VISIBLE_KEYPOINTS)
                ci, ki = np.nonzero(inside[cs])
                ray_b.append(np.full(len(ki), bi))
                ray_cam.append(cs[ci])
                ray_k.append(ki)
                pair_b.append(np.full(len(cs), bi))
                pair_c.append(cs)
                n_rays.append(n_in[cs])
            ray_b, ray_cam, ray_k, pair_b, pair_c, n_rays = map(
                np.concatenate, (ray_b, ray_cam, ray_k, pair_b, pair_c, n_rays))
        if not len(pair_b):
            return out
        ray_pt = offsets[ray_b] + ray_k
        owner = np.array([body for body, _, _ in points_by_body])[ray_b]
        frm = rig["t"][ray_cam]  # the optical centres
        to = all_pts[ray_pt]
        centres, points = rig["t_list"], all_pts.tolist()
        frm_l = [centres[c] for c in ray_cam.tolist()]
        to_l = [points[i] for i in ray_pt.tolist()]
        hits = []
        batch = 16000
        for s0 in range(0, len(frm_l), batch):
            hits += p.rayTestBatch(frm_l[s0:s0 + batch], to_l[s0:s0 + batch],
                                   physicsClientId=self.world.client)
        hit_id, _, frac, hit_pos, _ = zip(*hits)
        hit_id = np.array(hit_id)
        no_hit = hit_id < 0
        # what the depth image reads: the hit, or the joint itself
        seen_at = np.fromiter(chain.from_iterable(hit_pos), float, 3 * len(hits)).reshape(-1, 3)
        seen_at[no_hit] = to[no_hit]
        d = to - frm
        length = np.sqrt((d * d).sum(axis=1))  # (np.linalg.norm's sum)
        tol = self.cfg.occlusion_tolerance
        visible = no_hit | (hit_id == owner) | ((1.0 - np.array(frac)) * length <= tol)
        # depth along each camera's optical axis of what the ray reads
        depth_all = np.einsum("ij,ij->i", seen_at - frm, rig["R"][ray_cam][:, :, 2])
        # the pairs that still see enough keypoints; their noise in one draw, in pair order
        pair_of_ray = np.repeat(np.arange(len(n_rays)), n_rays)
        n_vis = np.bincount(pair_of_ray[visible], minlength=len(n_rays))
        good = n_vis >= _MIN_VISIBLE_KEYPOINTS
        if not good.any():
            return out
        kept = visible & good[pair_of_ray]
        noise = self.rng.normal(0.0, self.cfg.keypoint_pixel_noise, (int(kept.sum()), 2))
        slot = (np.cumsum(good) - 1)[pair_of_ray[kept]]
        noisy = np.full((int(good.sum()), K, 2), np.nan)
        depth = np.full((int(good.sum()), K), np.nan)
        noisy[slot, ray_k[kept]] = uv_all[ray_cam[kept], ray_pt[kept]] + noise
        depth[slot, ray_k[kept]] = depth_all[kept]
        for j, (bi, ci) in enumerate(zip(pair_b[good].tolist(), pair_c[good].tolist())):
            cam = cams[ci]
            hint = points_by_body[bi][2]
            out[hint].append(KeypointView(cam.name, cam.intrinsics, cam.pose, noisy[j, :sizes[bi]],
                                          depth[j, :sizes[bi]], now, hint=hint))
        return out

    def _camera_rig(self, cams) -> dict:
        """The external cameras stacked for vectorised projection (they do not move: built once
        per camera set)."""
        key = tuple(id(c) for c in cams)
        if self._rig is None or self._rig["key"] != key:
            R = np.array([np.asarray(c.pose, float)[:3, :3] for c in cams]).reshape(-1, 3, 3)
            t = np.array([np.asarray(c.pose, float)[:3, 3] for c in cams]).reshape(-1, 3)
            intr = [c.intrinsics for c in cams]
            self._rig = {
                "key": key, "R": R, "t": t, "t_list": t.tolist(),
                "f": np.array([[i.fx, i.fy] for i in intr], float).reshape(-1, 2),
                "c": np.array([[i.cx, i.cy] for i in intr], float).reshape(-1, 2),
                "size": np.array([[i.width - 1, i.height - 1] for i in intr], float).reshape(-1, 2),
                "near": np.array([c.near for c in cams], float),
                "far": np.array([c.far for c in cams], float),
            }
        return self._rig

    @staticmethod
    def _project_all(rig: dict, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(C, K, 2)`` pixels (NaN behind a camera), ``(C, K)`` depths and ``(C, K)`` "inside
        the image between the clipping planes" of ``(K, 3)`` points in every camera of ``rig``
        (the same as :func:`project_points` per camera)."""
        local = np.einsum("ckj,cji->cki", pts[None, :, :] - rig["t"][:, None, :], rig["R"])
        z = local[:, :, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = rig["f"][:, None, :] * local[:, :, :2] / z[:, :, None] + rig["c"][:, None, :]
            uv[~(z > 1e-9)] = np.nan
            # (a NaN pixel fails the comparisons: inside implies finite)
            u, v = uv[:, :, 0], uv[:, :, 1]
            inside = ((z > rig["near"][:, None]) & (z < rig["far"][:, None]) & (u >= 0.0)
                      & (v >= 0.0) & (u <= rig["size"][:, 0:1]) & (v <= rig["size"][:, 1:2]))
        return uv, z, inside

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
            ref.append(np.array([T[:3, 3] for T in self.robot.link_poses_in_base(self._robot_links)]))
        return np.vstack(ref)

    def _robot_body(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot's reference keypoints (``base_link``) and where they truly are in ``map``."""
        ref = self.robot_reference_keypoints()
        T = self.robot.base_pose_matrix()  # the simulated detector sees the true robot
        return ref, ref @ T[:3, :3].T + T[:3, 3]

    def update_robot(self, now: float) -> None:
        """Simulated detections of the robot's keypoints -> SE(2) pose -> robot track."""
        ref, world_pts = self._robot_body()
        views = self._detect_keypoints([(self.robot.body, world_pts, "robot")], now).get("robot", [])
        fit = robot_pose_from_views(views, ref, outlier_px=self.cfg.robot_fit_outlier_px)
        self.robot_tracker.update(fit, now)
        self.stats.robot_updates += 1

    # ---- objects -------------------------------------------------------------------------------
    def _sees(self, cam, track: ObjectTrack) -> bool:
        x, y = track.pose[:2]
        z = track.size[2] if len(track.size) > 2 else 0.5
        return self._sees_point(cam, np.array([x, y, z]))

    @staticmethod
    def _sees_point(cam, point: np.ndarray) -> bool:
        uv, d = project_points(np.asarray(point, float)[None, :3], cam.intrinsics, cam.pose)
        u, v = uv[0]
        return bool(np.isfinite(u) and cam.near < d[0] < cam.far
                    and 0 <= u < cam.intrinsics.width and 0 <= v < cam.intrinsics.height)

    def _expected_area(self, cam, track: ObjectTrack, scale: float = 1.0,
                       window: tuple[int, int, int, int] | None = None) -> float:
        """Pixels the object would cover in ``cam`` rendered at ``scale`` (0 if unseen): the
        convex hull of its projected bounding box - a table's tabletop slab, a chair's whole
        box (its top face alone, 0.45 m square, would badly underrate the backrest and seat a
        camera sees) - within the image, or within ``window`` (full-resolution pixels) of it."""
        if not self._sees(cam, track):
            return 0.0
        L, W = track.size[0], track.size[1]
        H = track.size[2] if len(track.size) > 2 else 0.5
        z0 = max(0.0, H - self.cfg.table_top_thickness) if track.cls == "table" else 0.0
        corners = rectangle_corners(track.pose, L, W)
        box = np.vstack([np.column_stack([corners, np.full(4, H)]),
                         np.column_stack([corners, np.full(4, z0)])])
        uv, d = project_points(box, cam.intrinsics, cam.pose)
        if not np.all(np.isfinite(uv)) or np.any(d <= cam.near):
            return 0.0
        hull = cv2.convexHull(uv.astype(np.float32))
        u0, v0, u1, v1 = window or (0, 0, cam.intrinsics.width, cam.intrinsics.height)
        image = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], np.float32).reshape(-1, 1, 2)
        area, _ = cv2.intersectConvexConvex(hull, image)  # the part inside the image
        return float(area) * scale * scale

    def _window(self, cam, regions: list) -> tuple[int, int, int, int] | None:
        """The window ``(u0, v0, u1, v1)`` (full-resolution pixels, ``u1``/``v1`` exclusive) of
        ``cam``'s image in which the objects of ``regions`` (tracks, or :class:`_TrackAt` where
        a lagging track's movers are) can be: their boxes grown by ``_WINDOW_MARGIN`` on the
        ground and ``_WINDOW_HEIGHT_MARGIN`` upward, projected, padded by ``_WINDOW_PAD_PX``.
        None (the whole image) without regions, for a box reaching behind the camera, or for a
        window larger than ``_WINDOW_MAX_FRACTION`` of the image."""
        if not regions:
            return None
        boxes = []
        for r in regions:
            corners = rectangle_corners(r.pose, r.size[0] + 2.0 * _WINDOW_MARGIN,
                                        r.size[1] + 2.0 * _WINDOW_MARGIN)
            top = (r.size[2] if len(r.size) > 2 else 0.5) + _WINDOW_HEIGHT_MARGIN
            boxes += [np.column_stack([corners, np.full(4, top)]),
                      np.column_stack([corners, np.zeros(4)])]
        uv, d = project_points(np.vstack(boxes), cam.intrinsics, cam.pose)
        if not np.all(np.isfinite(uv)) or np.any(d <= cam.near):
            return None
        w, h = cam.intrinsics.width, cam.intrinsics.height
        u0 = max(0, int(math.floor(uv[:, 0].min())) - _WINDOW_PAD_PX)
        v0 = max(0, int(math.floor(uv[:, 1].min())) - _WINDOW_PAD_PX)
        u1 = min(w, int(math.ceil(uv[:, 0].max())) + 1 + _WINDOW_PAD_PX)
        v1 = min(h, int(math.ceil(uv[:, 1].max())) + 1 + _WINDOW_PAD_PX)
        if u1 - u0 < 2 or v1 - v0 < 2 or (u1 - u0) * (v1 - v0) > _WINDOW_MAX_FRACTION * w * h:
            return None
        return u0, v0, u1, v1

    def _view_scale(self, cam, track, scale: float) -> tuple[float, float]:
        """``(render scale, expected area at it)`` of a motion view of ``track``: the motion
        scale when the object is large enough there; else, for a table, the smallest scale on a
        grid of ``_MOTION_SCALE_STEP`` at which it still covers ``_MIN_MOTION_AREA_PX`` (a far
        table; the image costs in proportion to its pixels), for a chair full resolution (a
        small object's pose from a coarse mask is biased); ``(0, 0)`` when even full resolution
        is too small."""
        full_area = self._expected_area(cam, track)
        if full_area * scale * scale >= _MIN_MOTION_AREA_PX:
            return scale, full_area * scale * scale
        if full_area >= _MIN_OBJECT_AREA_PX:
            if track.cls != "table":
                return 1.0, full_area
            needed = math.sqrt(_MIN_MOTION_AREA_PX / full_area)
            s = min(1.0, math.ceil(needed / _MOTION_SCALE_STEP - 1e-9) * _MOTION_SCALE_STEP)
            return s, full_area * s * s
        return 0.0, 0.0

    def _movers(self, now: float) -> list[np.ndarray]:
        """Ground positions ``(x, y)`` of what can move furniture: tracked persons and the robot."""
        return [m[:2] for m in self._keyed_movers(now).values()]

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

    @staticmethod
    def _motion(a: np.ndarray | None, b: np.ndarray) -> float:
        """How far a mover went from pose ``a`` to ``b``: translation plus ``_TURN_LEVER`` per
        radian turned (a turning robot swings what it holds); infinite without ``a``."""
        if a is None:
            return math.inf
        d = math.hypot(b[0] - a[0], b[1] - a[1])
        if math.isfinite(a[2]) and math.isfinite(b[2]):
            d += _TURN_LEVER * abs(math.remainder(b[2] - a[2], 2.0 * math.pi))
        return d

    @staticmethod
    def _footprint_distance(track: ObjectTrack, xy: np.ndarray) -> float:
        """Distance of ``xy`` to the tracked object's footprint rectangle (0 inside), m."""
        c, s = math.cos(track.pose[2]), math.sin(track.pose[2])
        dx, dy = xy[0] - track.pose[0], xy[1] - track.pose[1]
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        ex = max(abs(lx) - 0.5 * track.size[0], 0.0)
        ey = max(abs(ly) - 0.5 * track.size[1], 0.0)
        return math.hypot(ex, ey)

    def contacts(self, now: float) -> dict[int, list[str]]:
        """Movers in contact with each tracked object: ``{track_id: [mover key...]}`` for the
        tracks that have any (centre within ``render_contact_distance`` of the footprint, or
        within ``render_contact_hold`` times that for a mover in contact at the previous object update:
        the robot pulling a chair backwards gets farther from the chair's track while that lags
        behind the chair, and must stay its mover until a render catches up)."""
        reach = self.cfg.render_contact_distance
        hold = reach * self.cfg.render_contact_hold
        movers = self._keyed_movers(now)
        before = self._contacts_at_update
        out: dict[int, list[str]] = {}
        for t in self.object_tracker.tracks:
            held = before.get(t.track_id, ())
            keys = [k for k, m in movers.items()
                    if self._footprint_distance(t, m) < (hold if k in held else reach)]
            if keys:
                out[t.track_id] = keys
        return out

    def _carry_along(self, track: ObjectTrack, keys: list[str], previous: dict[str, np.ndarray],
                     movers: dict[str, np.ndarray]) -> bool:
        """Moves the track of an object carried between movers: when two or more movers have
        been in contact with it since the previous object update and all moved alike (each more
        than ``render_moved_distance``, within it of their mean displacement), the object went
        where they went; its track is shifted by their mean displacement, so it stays within the
        association gate and in contact when a render misses it (hidden by its carriers). The
        next view that sees it corrects the shift. One mover alone (letting go and walking off,
        or driving away after a push) moves nothing for certain: no shift.

        Returns:
            Whether the track was shifted (the object is carried between its movers)."""
        if len(keys) < 2:
            return False
        moves = np.array([movers[k][:2] - previous[k][:2] for k in keys])
        shift = moves.mean(axis=0)
        limit = self.cfg.render_moved_distance
        if not np.all(np.isfinite(moves)) or np.any(np.hypot(moves[:, 0], moves[:, 1]) <= limit):
            return False
        if np.any(np.hypot(*(moves - shift).T) > limit):
            return False
        track.kf.x[0, 0] += float(shift[0])
        track.kf.x[1, 0] += float(shift[1])
        return True

    def cameras_due(self, now: float) -> tuple[list[str], list[str]]:
        """Cameras whose object view must be rendered now (the rule of the module docstring).

        Also advances the rule's state (which tracks moved, when a moved one was last verified),
        so it is called once per object update.

        Returns:
            ``(full, motion)``: views to render at full resolution (start-up views, views of
            unconfirmed tracks, the settle view of each moved object whose movers stand still)
            and views to render at ``object_motion_render_scale`` because a mover in contact with
            an object they show has moved since their last render (least recently rendered first;
            :meth:`update_objects` keeps the first ``object_max_views_per_update``).
        """
        cfg = self.cfg
        movers = self._keyed_movers(now)
        contacts = self.contacts(now)
        tracks = {t.track_id: t for t in self.object_tracker.tracks}
        previous = self._movers_at_update
        self._movers_at_update = {k: m.copy() for k, m in movers.items()}
        previous_contacts = self._contacts_at_update
        self._contacts_at_update = contacts
        self._last_contacts.update(contacts)
        self._last_contacts = {tid: k for tid, k in self._last_contacts.items() if tid in tracks}
        self._track_names = {tid: t.object_id for tid, t in tracks.items()}
        cams = self.world.cameras
        full: list[str] = [n for n in cams if n not in self._rendered]
        full += [n for n in self._search_views(now, movers) if n not in full]
        whole = set(full)  # start-up and search views: the whole image
        regions: dict[str, list] = {}  # the objects a view is rendered for (its window)
        keys_of: dict[str, set[str]] = {}  # the movers in contact with them
        for t in tracks.values():
            if t.confirmed or t.track_id in contacts:
                continue  # (one being moved is rendered by the motion rule below)
            # a tentative track: its two best views until it is confirmed or dropped
            views = sorted(((self._expected_area(cam, t), n) for n, cam in cams.items()), reverse=True)
            for a, n in views[:2]:
                if a >= _MIN_OBJECT_AREA_PX:
                    if n not in full:
                        full.append(n)
                    regions.setdefault(n, []).append(t)
        scale = cfg.object_motion_render_scale
        motion: dict[str, float] = {}
        self._motion_scale = {}
        self._motion_views_of = {}
        self._table_motion_render = {tid: s for tid, s in self._table_motion_render.items()
                                     if tid in tracks}
        for tid, keys in contacts.items():
            t = tracks[tid]
            if any(self._motion(previous.get(k), movers[k]) > cfg.render_moved_distance for k in keys):
                self._moved_tracks.add(tid)
                self._settle_tries.pop(tid, None)  # moving again: settle promptly when it stops
            if t.confirmed and now - t.last_update <= cfg.track_lost_after:
                # (a track not seen for long may be a ghost left by its object: not carried)
                stayed = [k for k in keys if k in previous and k in previous_contacts.get(tid, ())]
                self._carry_along(t, stayed, previous, movers)
            if (t.cls == "table" and now - self._table_motion_render.get(tid, -math.inf)
                    < cfg.table_motion_render_period - 1e-9):
                continue  # a table's motion views: one per period (see the module docstring)
            views = [(n,) + self._view_scale(cam, t, scale) for n, cam in cams.items()]
            views = [v for v in views if v[1] > 0]
            target = t
            if not views:  # the track lags behind: look where its movers are now, with the views
                # that would show the object there best
                centre = np.mean([movers[k][:2] for k in keys], axis=0)
                target = _TrackAt(np.array([centre[0], centre[1], t.pose[2]]), t.size, t.cls)
                views = [(n,) + self._view_scale(cam, target, scale) for n, cam in cams.items()]
                views = [v for v in views if v[1] > 0]
            # the two views that show it best, alternately: one of them may be blocked by the
            # people carrying it (ranked by the object's image at full resolution)
            views = sorted(views, key=lambda v: -v[2] / v[1] ** 2)[:2]
            for n, sc, area in views:
                before = self._movers_at_render.get(n, {})
                if any(self._motion(before.get(k), movers[k]) > cfg.render_moved_distance for k in keys):
                    motion[n] = max(motion.get(n, 0.0), area)
                    self._motion_scale[n] = max(self._motion_scale.get(n, 0.0), sc)
                    self._motion_views_of.setdefault(n, set()).add(tid)
                    regions.setdefault(n, []).append(target)
                    keys_of.setdefault(n, set()).update(keys)
        # settle views: a moved object whose movers in contact stand still (set down, or let go
        # and walked away) is re-rendered at full resolution until it is seen there
        for tid in sorted(self._moved_tracks):
            t = tracks.get(tid)
            if t is None:
                continue
            keys = contacts.get(tid, [])
            if any(self._motion(previous.get(k), movers[k]) > cfg.render_moved_distance for k in keys):
                continue
            if now < self._next_settle.get(tid, -math.inf):
                continue
            best = max(((self._expected_area(cam, t), n) for n, cam in cams.items()), default=(0.0, ""))
            if best[0] >= _MIN_OBJECT_AREA_PX:
                # retries back off (2, 4, 8... periods): its movers may stand in the way a while
                tries = self._settle_tries.get(tid, 0)
                self._settle_tries[tid] = tries + 1
                self._next_settle[tid] = now + cfg.render_settle_period * 2 ** min(tries, 3)
                missed = tid in self._settling  # (a settle view that saw it cleared this)
                self._settling[tid] = best[1]
                if best[1] not in full:
                    full.append(best[1])
                if not missed:  # the window around the track; after a settle view that missed
                    # it, the whole image (it may have gone beyond the window while unseen)
                    regions.setdefault(best[1], []).append(t)
                    keys_of.setdefault(best[1], set()).update(keys)
                else:
                    whole.add(best[1])
            else:  # no camera sees where it is tracked: nothing to verify
                self._moved_tracks.discard(tid)
        ordered = sorted((n for n in motion if n not in full),
                         key=lambda n: (self._rendered.get(n, -math.inf), -motion[n]))
        self._view_windows = {n: None if n in whole else self._window(cams[n], regions.get(n, []))
                              for n in full + ordered}
        self._view_keys = keys_of
        return full, ordered

    def _image_window(self, name: str, scale: float,
                      window: tuple[int, int, int, int] | None) -> tuple[CameraIntrinsics, tuple | None]:
        """The intrinsics of ``name``'s image at ``scale`` and ``window`` (full-resolution
        pixels) in that image's pixels (None: the whole image)."""
        cam = self.world.cameras[name]
        i = cam.intrinsics
        if scale < 0.999:
            i = CameraIntrinsics.from_fov(max(16, int(round(i.width * scale))),
                                          max(12, int(round(i.height * scale))), cam.fov)
        if window is None:
            return i, None
        sx, sy = i.width / cam.intrinsics.width, i.height / cam.intrinsics.height
        u0, v0 = int(math.floor(window[0] * sx)), int(math.floor(window[1] * sy))
        u1 = min(i.width, int(math.ceil(window[2] * sx)))
        v1 = min(i.height, int(math.ceil(window[3] * sy)))
        return i, (u0, v0, u1, v1)

    def _render(self, name: str, image: CameraIntrinsics,
                window: tuple[int, int, int, int] | None = None, movers: set[str] | None = None):
        """Renders view ``name`` as an image of intrinsics ``image`` (see :meth:`_image_window`),
        the whole of it or its pixel ``window``; the motion of ``movers`` (default: all) counts
        from now for that view."""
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
        self._rendered[name] = self.world.time
        now_movers = self._keyed_movers(self.world.time)
        if movers is None:
            self._movers_at_render[name] = {k: m.copy() for k, m in now_movers.items()}
        else:
            before = self._movers_at_render.setdefault(name, {})
            before.update({k: now_movers[k].copy() for k in movers if k in now_movers})
        return frame

    def _motion_render_scale(self, name: str, window: tuple[int, int, int, int] | None) -> float:
        """A motion view's scale: full resolution when its window has no more pixels than the
        whole image at the motion scale (as cheap, and sharper), else the motion scale."""
        scale = self._motion_scale.get(name, self.cfg.object_motion_render_scale)
        if window is not None:
            i = self.world.cameras[name].intrinsics
            if (window[2] - window[0]) * (window[3] - window[1]) <= scale * scale * i.width * i.height:
                return 1.0
        return scale

    @staticmethod
    def _cut_by_window(det, image: CameraIntrinsics, window: tuple[int, int, int, int]) -> bool:
        """Whether detection ``det`` of a window frame reaches an edge of the window inside the
        image (the object goes on beyond the window: its pose from this part would be wrong)."""
        u0, v0, u1, v1 = det.box
        h, w = det.mask.shape
        return ((u0 < 1 and window[0] > 0) or (v0 < 1 and window[1] > 0)
                or (u1 >= w - 1 and window[2] < image.width)
                or (v1 >= h - 1 and window[3] < image.height))

    def update_objects(self, now: float, cameras: list[str] | None = None) -> None:
        """Renders the due cameras, estimates tables and chairs per view, fuses and tracks.

        Args:
            now: Time.
            cameras: Render exactly these (full resolution) instead of the due ones.
        """
        if cameras is None:
            full, motion = self.cameras_due(now)
            limit = self.cfg.object_max_views_per_update
            if limit > 0:
                motion = motion[:limit]
            for n in motion:  # when the carried objects these views show were last rendered
                for tid in self._motion_views_of.get(n, ()):
                    self._table_motion_render[tid] = now
            windows = self._view_windows
            jobs = [(n, 1.0) for n in full] + [(n, self._motion_render_scale(n, windows.get(n)))
                                               for n in motion]
        else:
            jobs = [(n, 1.0) for n in cameras if n in self.world.cameras]
            windows = {}
        observations = []
        rendered = []
        for name, scale in jobs:
            window = windows.get(name)
            image, win = self._image_window(name, scale, window)
            frame = self._render(name, image, win,
                                 None if win is None else self._view_keys.get(name, set()))
            rendered.append((self.world.cameras[name], scale, window))
            dets = self.detector.detect(frame)
            if win is not None:
                dets = [d for d in dets if not self._cut_by_window(d, image, win)]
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
            return any(self._expected_area(c, track, sc, win) >= _MIN_OBJECT_AREA_PX
                       for c, sc, win in rendered)

        near = self.cfg.render_near_distance

        def mobile(track: ObjectTrack) -> bool:
            return any(np.hypot(*(track.pose[:2] - m)) < near for m in movers)

        def relocatable(track: ObjectTrack) -> bool:
            # someone was in contact with the object since its track last saw it: it may have
            # been carried or pushed out of the association gate
            return track.track_id in self._last_contacts or track.track_id in self._moved_tracks

        self.object_tracker.update(fused, now, looked_at=looked_at, mobile=mobile,
                                   relocatable=relocatable)
        self._object_stamp = now
        self.stats.object_updates += 1
        self._restore_identities(now)
        # a moved object seen again in its settle view at full resolution is settled
        full_views = {c.name for c, sc, _ in rendered if sc >= 0.999}
        alive = {t.track_id: t for t in self.object_tracker.tracks}
        for tid in list(self._moved_tracks):
            t = alive.get(tid)
            if t is None:
                self._lost_while_moved(_Gone(tid), now)
                self._moved_tracks.discard(tid)
                self._settling.pop(tid, None)
                self._next_settle.pop(tid, None)
                self._settle_tries.pop(tid, None)
            elif self._settling.get(tid) in full_views and t.last_update == now:
                self._settling.pop(tid, None)
                if (tid in self._contacts_at_update
                        and self._settle_tries.get(tid, 0) < self.cfg.render_settle_checks):
                    continue  # a mover still at it may still nudge it (lowering, letting go):
                    # verified once more after the backed-off settle period
                self._moved_tracks.discard(tid)
                self._settle_tries.pop(tid, None)


    def _restore_identities(self, now: float) -> None:
        """Keeps one track per object identity (the detector's hint: the segmentation's
        instance, standing in for re-identification by appearance).

        A track started for an object whose old track still existed (it was moved out of the
        association gate) gets a fresh name. The confirmed track seen now whose observations
        name the object takes the identity back: from nobody, or from a track of that identity
        not seen for ``_GHOST_AGE`` seconds, which is a ghost the object left behind (it is
        dropped)."""
        tracks = self.object_tracker.tracks
        by_id = {t.object_id: t for t in tracks}
        ghosts = []
        for t in tracks:
            if not t.confirmed or not t.hints:
                continue
            hint = max(sorted(t.hints), key=lambda h: t.hints[h])
            if hint == t.object_id:
                continue
            holder = by_id.get(hint)
            if holder is not None and not (t.last_update == now
                                           and now - holder.last_update >= _GHOST_AGE):
                continue
            if holder is not None:
                ghosts.append(holder)
            by_id.pop(t.object_id, None)
            t.object_id = hint
            by_id[hint] = t
        if ghosts:
            self.object_tracker.tracks = [t for t in tracks if all(t is not g for g in ghosts)]

    def _lost_while_moved(self, track, now: float) -> None:
        """A moved object's track is gone: the movers last in contact with it know where the
        object went; the views nearest to them are searched (see :meth:`_search_views`)."""
        keys = list(self._last_contacts.get(track.track_id, []))
        if keys:
            self._searches.append({"keys": keys, "start": now, "next": now,
                                   "until": now + _SEARCH_TIME,
                                   "object": self._track_names.get(track.track_id)})

    def _search_views(self, now: float, movers: dict[str, np.ndarray]) -> list[str]:
        """Views of the searches due now: for each mover of a search, the camera nearest to it
        that has it in view, every ``render_settle_period``, until a track in contact with one of
        them, of the lost object's identity, is confirmed by an observation made since the search
        began (or for ``_SEARCH_TIME``)."""
        out: list[str] = []
        kept = []
        reach = self.cfg.render_contact_distance
        for search in self._searches:
            pts = [movers[k] for k in search["keys"] if k in movers]
            found = any(t.confirmed and t.last_update >= search["start"]
                        and (t.object_id == search["object"] or t.hints.get(search["object"], 0) > 0)
                        and any(self._footprint_distance(t, m) < reach for m in pts)
                        for t in self.object_tracker.tracks)
            if found or not pts or now > search["until"]:
                continue
            kept.append(search)
            if now < search["next"]:
                continue
            search["next"] = now + self.cfg.render_settle_period
            for m in pts:
                pt = np.array([m[0], m[1], 0.75])
                seeing = [(float(np.linalg.norm(cam.position - pt)), n)
                          for n, cam in self.world.cameras.items() if self._sees_point(cam, pt)]
                if seeing and min(seeing)[1] not in out:
                    out.append(min(seeing)[1])
        self._searches = kept
        return out

    # ---- output --------------------------------------------------------------------------------
    def scene_model(self, now: float | None = None) -> SceneModel:
        """The current scene model M: confirmed person tracks (predicted to ``now``), the robot's
        external pose estimate (None if unseen) and the confirmed object tracks."""
        now = float(self._stamp if now is None else now)
        return SceneModel(stamp=now, persons=self.person_tracker.persons(now),
                          robot=self.robot_tracker.state(now),
                          objects=self._scene_objects())

    def _scene_objects(self) -> list[SceneObject]:
        """``object_tracker.objects()``, rebuilt only when a confirmed track changed.

        Object tracks change at object updates (a few Hz) while the scene model is asked for at
        the tree's rate. The cache is invalidated by any change of what a
        :class:`~anticipate.scene.SceneObject` is made of: the set and order of confirmed tracks,
        their id, class, size, filter state (``kf.x``, ``kf.P``), last update and confidence.
        The objects are shared between scene models of that state (read-only by contract); the
        list is new each time.
        """
        tracks = [t for t in self.object_tracker.tracks if t.confirmed]
        key = tuple((id(t), t.object_id, t.cls, tuple(t.size), t.last_update, t.confidence,
                     t.kf.x.tobytes(), t.kf.P.tobytes()) for t in tracks)
        cached = self._scene_objects_cache
        if cached is None or cached[0] != key:
            cached = (key, [t.to_scene_object() for t in tracks])
            self._scene_objects_cache = cached
        return list(cached[1])
