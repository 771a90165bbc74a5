"""The sensor network's object pipeline: rendered frames -> table and chair observations -> tracks.

Per rendered view, :class:`ObjectPipeline` runs the instance detector (default: the renderer's
segmentation), drops the detections a window cuts (:func:`cut_by_window`), and estimates tables
(:func:`~anticipate.perception.tables.detect_tables`) and chairs
(:func:`~anticipate.perception.chairs.detect_chairs`); the observations of all views of an update
are fused across views and fed to the :class:`~anticipate.perception.fusion.ObjectTracker`. An
object update is :meth:`ObjectPipeline.plan` (the views the render-scheduling policy asks for, the
carried tracks moved with their carriers), the renders and :meth:`~ObjectPipeline.observe` of each,
then :meth:`ObjectPipeline.finish` (tracks updated, the policy told).

A track is dropped only after ``track_lost_after`` seconds in which rendered views that should see
it found nothing and no person or robot stood at it (they hide it while carrying).

An object moved out of its track's association gate between two sightings (a fast push, a carry
whose views were blocked) keeps its track: an observation naming the object (the detector's
instance hint, standing in for re-identification by appearance) re-seeds the track of that name
when someone was in contact with it (``ObjectTracker.update(relocatable=...)``). Should a new track
start anyway, the confirmed track seen now whose observations carry the object's identity takes
the identity back from a track of it not seen for :data:`GHOST_AGE` (a ghost left behind, dropped):
:meth:`ObjectPipeline.restore_identities`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.perception.chairs import detect_chairs
from anticipate.perception.detector import Detection, Detector, SegmentationDetector
from anticipate.perception.fusion import ObjectObservation, ObjectTrack, ObjectTracker, fuse_object_observations
from anticipate.perception.tables import detect_tables
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.scene import SceneObject
from anticipate.sim.render_scheduling import RenderJob, RenderScheduler, TrackedObject
from anticipate.sim.view_geometry import MIN_OBJECT_AREA_PX, CameraModel, Window, expected_area

__all__ = ["GHOST_AGE", "OCCLUDER_RADIUS", "ObjectPipeline", "cut_by_window"]

GHOST_AGE = 1.0
"""A track not seen for this long while another track is seen now with its identity is a ghost
left behind by its object, s."""

OCCLUDER_RADIUS = 1.2
"""A tracked object with a person or the robot this close is not counted as missed when a view
that should see it finds nothing (they hide it), m."""


def cut_by_window(det: Detection, image: CameraIntrinsics, window: Window) -> bool:
    """Whether detection ``det`` of a window frame reaches an edge of the window inside the
    image (the object goes on beyond the window: its pose from this part would be wrong).

    Args:
        det: A detection in the window frame's pixels.
        image: Intrinsics of the whole image the window is part of.
        window: The window ``(u0, v0, u1, v1)`` in that image's pixels.
    """
    u0, v0, u1, v1 = det.box
    h, w = det.mask.shape
    return ((u0 < 1 and window[0] > 0) or (v0 < 1 and window[1] > 0)
            or (u1 >= w - 1 and window[2] < image.width)
            or (v1 >= h - 1 and window[3] < image.height))


class ObjectPipeline:
    """Rendered views -> object observations -> the object tracker (see the module docstring).

    Args:
        cfg: Perception parameters.
        tracker: The object tracker it feeds.
        detector: Instance detector (default: the renderer's segmentation of tables and chairs).
        sizes: Furniture model size per class, for the table and chair estimators.
    """

    def __init__(self, cfg: PerceptionConfig, tracker: ObjectTracker, detector: Detector | None = None,
                 sizes: dict[str, tuple[float, float, float]] | None = None) -> None:
        self.cfg = cfg
        self.tracker = tracker
        self.detector = detector or SegmentationDetector(classes=("table", "chair"))
        self.sizes = sizes
        self._scene_objects_cache: tuple[tuple, list[SceneObject]] | None = None

    def tracked_objects(self) -> list[TrackedObject]:
        """The object tracks as the render-scheduling policy sees them."""
        return [TrackedObject(t.track_id, t.object_id, t.cls, t.pose, t.size, t.confirmed,
                              t.last_update, t.hints) for t in self.tracker.tracks]

    def plan(self, scheduler: RenderScheduler, now: float, movers: Mapping[str, np.ndarray],
             cameras: Mapping[str, CameraModel]) -> list[RenderJob]:
        """The views ``scheduler`` asks for at the object update at ``now``; the tracks of objects
        carried between their movers are moved with them (the plan's ``shifts``).

        Args:
            scheduler: The render-scheduling policy.
            now: Time of the update.
            movers: Poses ``(x, y, yaw)`` of the movers by key, as perceived.
            cameras: The camera models by name.
        """
        plan = scheduler.plan(now, movers, self.tracked_objects(), cameras)
        tracks = {t.track_id: t for t in self.tracker.tracks}
        for tid, (dx, dy) in plan.shifts.items():
            tracks[tid].kf.x[0, 0] += dx
            tracks[tid].kf.x[1, 0] += dy
        return plan.jobs

    def finish(self, scheduler: RenderScheduler, observations: list[ObjectObservation], now: float,
               views: Sequence[tuple[CameraModel, float, Window | None]],
               movers: Sequence[np.ndarray]) -> None:
        """The tracks updated with the observations of the views rendered for ``scheduler``'s plan
        (:meth:`update`, :meth:`restore_identities`), and the policy told of the result.

        Args:
            scheduler: The render-scheduling policy whose plan was rendered.
            observations: The observations of every view rendered in the update.
            now: Time of the update.
            views: ``(camera, scale, window)`` of each view rendered.
            movers: Ground positions ``(x, y)`` of the tracked persons and the robot.
        """
        self.update(observations, now, views, movers,
                    relocatable=lambda track: scheduler.relocatable(track.track_id))
        self.restore_identities(now)
        # a moved object seen again in its settle view at full resolution is settled
        full_views = {c.name for c, sc, _ in views if sc >= 0.999}
        scheduler.after_update(now, self.tracked_objects(), full_views)

    def observe(self, frame: RGBDFrame, image: CameraIntrinsics, window: Window | None, scale: float,
                now: float) -> tuple[list[ObjectObservation], list[float]]:
        """The table and chair observations of one rendered view.

        Args:
            frame: The rendered frame (of the whole image, or of ``window``).
            image: Intrinsics of the whole image at the render's scale.
            window: The frame's window of that image, None for the whole image.
            scale: The render's scale (tables are timed at full resolution only).
            now: Stamp of the observations.

        Returns:
            ``(observations, table_ms)``: the observations (tables first) and, per table
            estimate, the table pipeline's wall time, ms.
        """
        dets = self.detector.detect(frame)
        if window is not None:
            dets = [d for d in dets if not cut_by_window(d, image, window)]
        table_dets = [d for d in dets if d.cls == "table"]
        t0 = time.perf_counter()
        tables = detect_tables(frame, table_dets, self.cfg, sizes=self.sizes)
        table_ms: list[float] = []
        if table_dets and scale >= 0.999:
            per = (time.perf_counter() - t0) * 1e3 / len(table_dets)
            table_ms = [per] * len(table_dets)
        chairs = detect_chairs(frame, dets, self.cfg, sizes=self.sizes)
        observations = [t.to_observation(now) for t in tables]
        observations += [c.to_observation(now) for c in chairs]
        return observations, table_ms

    def update(self, observations: list[ObjectObservation], now: float,
               views: Sequence[tuple[CameraModel, float, Window | None]], movers: Sequence[np.ndarray],
               relocatable: Callable[[ObjectTrack], bool]) -> None:
        """Fuses an update's observations across views and updates the tracks.

        Args:
            observations: The observations of every view rendered in the update.
            now: Time of the update.
            views: ``(camera, scale, window)`` of each view rendered.
            movers: Ground positions ``(x, y)`` of the tracked persons and the robot.
            relocatable: Whether a track's object may have been moved out of its gate.
        """
        fused = fuse_object_observations(observations, self.cfg)

        def looked_at(track: ObjectTrack) -> bool:
            # A mover right at the object may hide it (a person carrying a table): not a miss;
            # nor is a view where the object would be too small to be estimated.
            if any(np.hypot(*(track.pose[:2] - m)) < OCCLUDER_RADIUS for m in movers):
                return False
            return any(expected_area(c, track, self.cfg.table_top_thickness, sc, win) >= MIN_OBJECT_AREA_PX
                       for c, sc, win in views)

        near = self.cfg.render_near_distance

        def mobile(track: ObjectTrack) -> bool:
            return any(np.hypot(*(track.pose[:2] - m)) < near for m in movers)

        self.tracker.update(fused, now, looked_at=looked_at, mobile=mobile, relocatable=relocatable)

    def restore_identities(self, now: float) -> None:
        """Keeps one track per object identity (the detector's hint: the segmentation's
        instance, standing in for re-identification by appearance).

        A track started for an object whose old track still existed (it was moved out of the
        association gate) gets a fresh name. The confirmed track seen now whose observations
        name the object takes the identity back: from nobody, or from a track of that identity
        not seen for :data:`GHOST_AGE` seconds, which is a ghost the object left behind (it is
        dropped)."""
        tracks = self.tracker.tracks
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
                                           and now - holder.last_update >= GHOST_AGE):
                continue
            if holder is not None:
                ghosts.append(holder)
            by_id.pop(t.object_id, None)
            t.object_id = hint
            by_id[hint] = t
        if ghosts:
            self.tracker.tracks = [t for t in tracks if all(t is not g for g in ghosts)]

    def scene_objects(self) -> list[SceneObject]:
        """The confirmed tracks as scene objects (``tracker.objects()``), rebuilt only when a
        confirmed track changed.

        Object tracks change at object updates (a few Hz) while the scene model is asked for at
        the tree's rate. The cache is invalidated by any change of what a
        :class:`~anticipate.scene.SceneObject` is made of: the set and order of confirmed tracks,
        their id, class, size, filter state (``kf.x``, ``kf.P``), last update and confidence.
        The objects are shared between scene models of that state (read-only by contract); the
        list is new each time.
        """
        tracks = [t for t in self.tracker.tracks if t.confirmed]
        key = tuple((id(t), t.object_id, t.cls, tuple(t.size), t.last_update, t.confidence,
                     t.kf.x.tobytes(), t.kf.P.tobytes()) for t in tracks)
        cached = self._scene_objects_cache
        if cached is None or cached[0] != key:
            cached = (key, [t.to_scene_object() for t in tracks])
            self._scene_objects_cache = cached
        return list(cached[1])
