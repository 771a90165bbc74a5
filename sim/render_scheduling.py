"""Which external camera views to render when: the sensor network's render-scheduling policy.

Pure: its decisions take plain data - the movers' poses, the object tracks, the camera models
and the time - and return the views (and windows of them) to render; the
:class:`~anticipate.sim.sensor_network.SensorNetwork` renders them and reports back.

Rendering is sparse, by one rule: *furniture moves only while something in contact with it moves*.
A mover (a tracked person, key ``person_<track id>`` with yaw NaN, or the robot, key ``robot``)
whose centre is within ``render_contact_distance`` of a tracked object's footprint is in contact
with it (the person gripping a table's end, the robot grasping a table edge or a chair's backrest,
anyone pushing), and stays so out to ``render_contact_hold`` times that distance while the track
lags behind (the robot pulling a chair backwards). Which views are rendered at an object update:

1. start-up, full resolution: a view never rendered, and the two best views (largest expected
   image) of each unconfirmed track nobody is in contact with (a new object; one being moved is
   rendered by rule 2);
2. motion, ``object_motion_render_scale``: a view that shows an object with a mover in contact
   (where the object is tracked, or where its movers are if the track lags behind them) when one
   of those movers moved more than ``render_moved_distance`` since that view's last render (the
   robot's turn counts :data:`TURN_LEVER` m per radian); of each object's two best views (largest
   expected image) the one rendered longest ago, at most ``object_max_views_per_update`` views per
   update, least recently rendered first; a view in which the object would be too small at that
   scale is rendered larger instead (:func:`~anticipate.sim.view_geometry.view_scale`), and when
   the track lags behind its movers the views are ranked by the object's expected image where the
   movers are. Between updates the track moves with the mean displacement of two or more movers
   that stayed in contact and moved alike (:func:`carry_shift`: a table carried between a person
   and the robot goes where they go), so it stays in the association gate when a view misses it
   (hidden by its carriers, or where no camera sees it well) for as long as they carry it; each
   mover carries one object, the nearest (not the neighbour a table is lifted away from); a
   table gets its motion views only every
   ``table_motion_render_period`` (tables move only when carried, and then their track goes with
   the carriers), a chair (pushed by the robot alone: its track cannot follow it) at every object
   update;
3. settle, full resolution: an object that moved, once the movers in contact with it stand still
   (it was set down, or they let go and left): its best view (largest expected image), retried
   after ``render_settle_period`` (then twice, four and eight times as long: its movers may stand
   in the way) until that view sees it where it is tracked (or the track is dropped), and while a
   mover is still in contact verified again after the next (backed-off) period, up to
   ``render_settle_checks`` settle views in all (lowering it or letting go may nudge it), so the
   scene model holds an accurate pose of moved furniture;
4. search, full resolution: when the track of a moved object is dropped, or is left where no
   camera can verify it while the movers last in contact with it went on, the view nearest to
   each of those movers (where the object went), every ``render_settle_period`` until a track of
   that object in contact with them is confirmed anew (at most :data:`SEARCH_TIME`).

Windows: a view rendered for particular objects (the tentative tracks of rule 1, rules 2 and 3)
renders only the window of its image in which those objects can be
(:func:`~anticipate.sim.view_geometry.view_window`). A motion view whose window has no more pixels
than the whole image at the motion scale renders at full resolution (as cheap, and sharper). A
settle view after one that missed its object, start-up and search views render the whole image.
Only the movers in contact with a window's objects count their motion from a window render.

Static scenes, and people walking about without touching furniture, need no renders.

The module stays whole: its four cases are one rule over one state (which tracks moved, their
settle tries, the searches, when each view was last rendered and where the movers were then).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.furniture import TABLE_SIZE
from anticipate.sim.view_geometry import (
    MIN_OBJECT_AREA_PX,
    CameraModel,
    Footprint,
    Window,
    expected_area,
    footprint_distance,
    motion_render_scale,
    sees_point,
    view_scale,
    view_window,
)

__all__ = [
    "TURN_LEVER",
    "SEARCH_TIME",
    "TrackedObject",
    "RenderJob",
    "RenderPlan",
    "RenderScheduler",
    "mover_motion",
    "carry_shift",
]

TURN_LEVER = 0.5
"""Metres of motion a radian of the robot's turn counts for (what it holds swings about it)."""

SEARCH_TIME = 10.0
"""How long the views around the movers of a lost moved object are searched, s."""

_SEARCH_HEIGHT = TABLE_SIZE[2]
"""A searched view must see the point at a table top's height above a mover."""


@dataclass
class TrackedObject:
    """What the policy knows of one object track (a copy of the tracker's at an update).

    Attributes:
        track_id: The track's numeric id.
        object_id: The track's object name.
        cls: Class name (``table``, ``chair``).
        pose: ``(x, y, theta)`` in ``map``.
        size: ``(length, width, height)``, m.
        confirmed: The track is confirmed.
        last_update: Stamp of the track's last observation.
        hints: Observed object names and how often each was seen.
    """

    track_id: int
    object_id: str
    cls: str
    pose: np.ndarray
    size: tuple[float, ...]
    confirmed: bool
    last_update: float
    hints: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class RenderJob:
    """One view to render.

    Attributes:
        camera: Camera name.
        scale: Render scale (1.0: full resolution).
        window: Window of the full-resolution image to render, None for the whole image.
        movers: Mover keys whose motion counts from this render (those in contact with the
            window's objects), None for all.
    """

    camera: str
    scale: float
    window: Window | None
    movers: frozenset[str] | None


@dataclass(frozen=True)
class RenderPlan:
    """The decisions of one object update.

    Attributes:
        jobs: Views to render, in this order: full-resolution views first (start-up, search,
            views of tentative tracks, settle views), then motion views, least recently
            rendered first.
        shifts: ``{track_id: (dx, dy)}``: tracks of objects carried between their movers, to be
            moved by their movers' mean displacement (:func:`carry_shift`).
    """

    jobs: list[RenderJob]
    shifts: dict[int, tuple[float, float]]


@dataclass
class _Region:
    """Where a lagging track's object probably is (at its movers), for view selection."""

    pose: np.ndarray
    size: tuple[float, ...]
    cls: str


@dataclass
class _Search:
    """The search for a moved object whose track was dropped (rule 4)."""

    keys: list[str]
    start: float
    next: float
    until: float
    object: str | None


def mover_motion(a: np.ndarray | None, b: np.ndarray) -> float:
    """How far a mover went from pose ``a`` to ``b``: translation plus :data:`TURN_LEVER` per
    radian turned (a turning robot swings what it holds); infinite without ``a``."""
    if a is None:
        return math.inf
    d = math.hypot(b[0] - a[0], b[1] - a[1])
    if math.isfinite(a[2]) and math.isfinite(b[2]):
        d += TURN_LEVER * abs(math.remainder(b[2] - a[2], 2.0 * math.pi))
    return d


def carry_shift(keys: Sequence[str], previous: Mapping[str, np.ndarray],
                movers: Mapping[str, np.ndarray], limit: float) -> tuple[float, float] | None:
    """The shift of the track of an object carried between movers, or None.

    When two or more movers (``keys``) have been in contact with it since the previous object
    update and all moved alike (each more than ``limit``, within it of their mean displacement),
    the object went where they went: its track is shifted by their mean displacement, so it
    stays within the association gate and in contact when a render misses it (hidden by its
    carriers). The next view that sees it corrects the shift. One mover alone (letting go and
    walking off, or driving away after a push) moves nothing for certain: no shift.
    """
    if len(keys) < 2:
        return None
    moves = np.array([movers[k][:2] - previous[k][:2] for k in keys])
    shift = moves.mean(axis=0)
    if not np.all(np.isfinite(moves)) or np.any(np.hypot(moves[:, 0], moves[:, 1]) <= limit):
        return None
    if np.any(np.hypot(*(moves - shift).T) > limit):
        return None
    return float(shift[0]), float(shift[1])


class RenderScheduler:
    """The render rule of the module docstring, with its state between object updates.

    Call :meth:`plan` once per object update, :meth:`rendered` after each render, and
    :meth:`after_update` once the object tracker has taken the update's observations.

    Args:
        cfg: Perception parameters (the ``render_*`` ones, ``object_motion_render_scale``,
            ``object_max_views_per_update``, ``table_motion_render_period``,
            ``track_lost_after``, ``table_top_thickness``).

    Attributes:
        moved_tracks: Tracks of objects that moved and are not verified at rest yet.
        last_contacts: The movers last in contact with each live track.
    """

    def __init__(self, cfg: PerceptionConfig) -> None:
        self.cfg = cfg
        self.moved_tracks: set[int] = set()
        self.last_contacts: dict[int, list[str]] = {}
        self._rendered: dict[str, float] = {}
        self._movers_at_render: dict[str, dict[str, np.ndarray]] = {}
        self._movers_at_update: dict[str, np.ndarray] = {}
        self._contacts_at_update: dict[int, list[str]] = {}
        self._settling: dict[int, str] = {}
        self._next_settle: dict[int, float] = {}
        self._settle_tries: dict[int, int] = {}
        self._searches: list[_Search] = []
        self._track_names: dict[int, str] = {}
        self._table_motion_render: dict[int, float] = {}
        self._carriers: dict[int, frozenset[str]] = {}
        """The movers carrying each carried track (see :meth:`_carry_shifts`)."""

    def _area(self, cam: CameraModel, obj: Footprint) -> float:
        return expected_area(cam, obj, self.cfg.table_top_thickness)

    def contacts(self, movers: Mapping[str, np.ndarray],
                 tracks: Sequence[TrackedObject]) -> dict[int, list[str]]:
        """Movers in contact with each tracked object: ``{track_id: [mover key...]}`` for the
        tracks that have any (centre within ``render_contact_distance`` of the footprint, or
        within ``render_contact_hold`` times that for a mover in contact at the previous object
        update: the robot pulling a chair backwards gets farther from the chair's track while
        that lags behind the chair, and must stay its mover until a render catches up)."""
        reach = self.cfg.render_contact_distance
        hold = reach * self.cfg.render_contact_hold
        before = self._contacts_at_update
        out: dict[int, list[str]] = {}
        for t in tracks:
            held = before.get(t.track_id, ())
            keys = [k for k, m in movers.items()
                    if footprint_distance(t, m) < (hold if k in held else reach)]
            if keys:
                out[t.track_id] = keys
        return out

    def plan(self, now: float, movers: Mapping[str, np.ndarray], tracks: Sequence[TrackedObject],
             cameras: Mapping[str, CameraModel]) -> RenderPlan:
        """The views to render at the object update at ``now``.

        Also advances the rule's state (which tracks moved, when a moved one was last verified),
        so it is called once per object update. Carried tracks in ``tracks`` are shifted in place
        (and listed in the plan's ``shifts``).

        Args:
            now: Time of the update.
            movers: Poses ``(x, y, yaw)`` of the movers by key, as perceived.
            tracks: The object tracks, in the tracker's order.
            cameras: The camera models by name.
        """
        cfg = self.cfg
        contacts = self.contacts(movers, tracks)
        by_id = {t.track_id: t for t in tracks}
        previous = self._movers_at_update
        self._movers_at_update = {k: m.copy() for k, m in movers.items()}
        previous_contacts = self._contacts_at_update
        self._contacts_at_update = contacts
        self.last_contacts.update(contacts)
        self.last_contacts = {tid: k for tid, k in self.last_contacts.items() if tid in by_id}
        self._track_names = {tid: t.object_id for tid, t in by_id.items()}
        full: list[str] = [n for n in cameras if n not in self._rendered]
        full += [n for n in self._search_views(now, movers, tracks, cameras) if n not in full]
        whole = set(full)  # start-up and search views: the whole image
        regions: dict[str, list[Footprint]] = {}  # the objects a view is rendered for (its window)
        keys_of: dict[str, set[str]] = {}  # the movers in contact with them
        for t in by_id.values():
            if t.confirmed or t.track_id in contacts:
                continue  # (one being moved is rendered by the motion rule below)
            # a tentative track: its two best views until it is confirmed or dropped
            ranked = sorted(((self._area(cam, t), n) for n, cam in cameras.items()), reverse=True)
            for a, n in ranked[:2]:
                if a >= MIN_OBJECT_AREA_PX:
                    if n not in full:
                        full.append(n)
                    regions.setdefault(n, []).append(t)
        scale = cfg.object_motion_render_scale
        motion: dict[str, float] = {}
        motion_scale: dict[str, float] = {}
        motion_views_of: dict[str, set[int]] = {}
        shifts: dict[int, tuple[float, float]] = {}
        self._table_motion_render = {tid: s for tid, s in self._table_motion_render.items()
                                     if tid in by_id}
        for tid, keys in contacts.items():
            if any(mover_motion(previous.get(k), movers[k]) > cfg.render_moved_distance for k in keys):
                self.moved_tracks.add(tid)
                self._settle_tries.pop(tid, None)  # moving again: settle promptly when it stops
        for tid, shift in self._carry_shifts(now, movers, previous, contacts, previous_contacts, by_id).items():
            t = by_id[tid]
            t.pose[0] += shift[0]
            t.pose[1] += shift[1]
            shifts[tid] = shift
        for tid, keys in contacts.items():
            t = by_id[tid]
            if (t.cls == "table" and now - self._table_motion_render.get(tid, -math.inf)
                    < cfg.table_motion_render_period - 1e-9):
                continue  # a table's motion views: one per period (see the module docstring)
            target: Footprint = t
            views = self._motion_views(cameras, target, scale)
            if not views:  # the track lags behind: look where its movers are now, with the views
                # that would show the object there best
                centre = np.mean([movers[k][:2] for k in keys], axis=0)
                target = _Region(np.array([centre[0], centre[1], t.pose[2]]), t.size, t.cls)
                views = self._motion_views(cameras, target, scale)
            # the two views that show it best, alternately: one of them may be blocked by the
            # people carrying it (ranked by the object's image at full resolution)
            views = sorted(views, key=lambda v: -v[2] / v[1] ** 2)[:2]
            for n, sc, area in views:
                before = self._movers_at_render.get(n, {})
                if any(mover_motion(before.get(k), movers[k]) > cfg.render_moved_distance for k in keys):
                    motion[n] = max(motion.get(n, 0.0), area)
                    motion_scale[n] = max(motion_scale.get(n, 0.0), sc)
                    motion_views_of.setdefault(n, set()).add(tid)
                    regions.setdefault(n, []).append(target)
                    keys_of.setdefault(n, set()).update(keys)
        self._settle_views(now, movers, previous, contacts, by_id, cameras, full, whole, regions, keys_of)
        ordered = sorted((n for n in motion if n not in full),
                         key=lambda n: (self._rendered.get(n, -math.inf), -motion[n]))
        limit = cfg.object_max_views_per_update
        if limit > 0:
            ordered = ordered[:limit]
        for n in ordered:  # when the carried objects these views show were last rendered
            for tid in motion_views_of.get(n, ()):
                self._table_motion_render[tid] = now
        jobs: list[RenderJob] = []
        for n in full + ordered:
            window = None if n in whole else view_window(cameras[n], regions.get(n, []))
            sc = 1.0
            if n not in full:
                sc = motion_render_scale(cameras[n], motion_scale.get(n, scale), window)
            counted = None if window is None else frozenset(keys_of.get(n, ()))
            jobs.append(RenderJob(n, sc, window, counted))
        return RenderPlan(jobs, shifts)

    def _carry_shifts(self, now: float, movers: Mapping[str, np.ndarray], previous: Mapping[str, np.ndarray],
                      contacts: Mapping[int, list[str]], previous_contacts: Mapping[int, list[str]],
                      by_id: Mapping[int, TrackedObject]) -> dict[int, tuple[float, float]]:
        """The shifts of the tracks carried between their movers since the previous update (rule 2).

        A confirmed track is carried by the movers in contact with it at both updates
        (:func:`carry_shift`) when it was seen within ``track_lost_after``, or when it is being
        carried already: shifted at an update since by movers that have stood still or moved it
        alike ever since (its views may all miss it for long while its carriers hide it, or where
        no camera sees it well; a track not seen for long and not being carried may be a ghost left
        by its object: not carried). Each mover carries one object: movers in contact with several
        tracks (a table carried away from its neighbour standing a few centimetres off) carry the
        one nearest to them (mean distance to its footprint), and only that one is shifted.
        """
        cfg = self.cfg
        limit = cfg.render_moved_distance
        candidates: list[tuple[float, int, list[str], tuple[float, float]]] = []
        for tid, keys in contacts.items():
            t = by_id[tid]
            stayed = [k for k in keys if k in previous and k in previous_contacts.get(tid, ())]
            carriers = self._carriers.get(tid)
            carrying = carriers is not None and len(carriers & set(stayed)) >= 2
            if not t.confirmed or not (carrying or now - t.last_update <= cfg.track_lost_after):
                continue
            if carrying and carriers is not None:
                stayed = [k for k in stayed if k in carriers]
            shift = carry_shift(stayed, previous, movers, limit)
            if shift is None:
                if carrying and any(mover_motion(previous[k], movers[k]) > limit for k in stayed):
                    self._carriers.pop(tid, None)  # its carriers went apart: no longer carried
                continue
            spread = float(np.mean([footprint_distance(t, movers[k]) for k in stayed]))
            candidates.append((spread, tid, stayed, shift))
        out: dict[int, tuple[float, float]] = {}
        busy: set[str] = set()
        for _, tid, stayed, shift in sorted(candidates, key=lambda c: (c[0], c[1])):
            if busy.intersection(stayed):
                continue  # these movers carry a nearer object
            busy.update(stayed)
            out[tid] = shift
            self._carriers[tid] = frozenset(stayed)
        # carried tracks whose carriers no longer hold them together are no longer carried
        self._carriers = {tid: keys for tid, keys in self._carriers.items()
                          if tid in by_id and len(keys.intersection(contacts.get(tid, ()))) >= 2
                          and not (tid not in out and busy.intersection(keys))}
        return out

    def _motion_views(self, cameras: Mapping[str, CameraModel], obj: Footprint,
                      scale: float) -> list[tuple[str, float, float]]:
        """``(camera, render scale, expected area)`` of the views that can show ``obj``'s motion."""
        views = [(n, *view_scale(cam, obj, scale, self.cfg.table_top_thickness))
                 for n, cam in cameras.items()]
        return [v for v in views if v[1] > 0]

    def _settle_views(self, now: float, movers: Mapping[str, np.ndarray],
                      previous: Mapping[str, np.ndarray], contacts: Mapping[int, list[str]],
                      by_id: Mapping[int, TrackedObject], cameras: Mapping[str, CameraModel],
                      full: list[str], whole: set[str], regions: dict[str, list[Footprint]],
                      keys_of: dict[str, set[str]]) -> None:
        """Rule 3: a moved object whose movers in contact stand still (set down, or let go and
        walked away) is re-rendered at full resolution until it is seen there; its view is added
        to ``full`` (and its window's objects and movers to ``regions``/``keys_of``, or the view
        to ``whole``)."""
        cfg = self.cfg
        for tid in sorted(self.moved_tracks):
            t = by_id.get(tid)
            if t is None:
                continue
            keys = contacts.get(tid, [])
            if any(mover_motion(previous.get(k), movers[k]) > cfg.render_moved_distance for k in keys):
                continue
            if now < self._next_settle.get(tid, -math.inf):
                continue
            best = max(((self._area(cam, t), n) for n, cam in cameras.items()), default=(0.0, ""))
            if best[0] >= MIN_OBJECT_AREA_PX:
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
            else:  # no camera sees where it is tracked: nothing to verify there; if its movers
                # went on without it, it may have gone with them (rule 4)
                self.moved_tracks.discard(tid)
                if not keys:
                    self._lost_while_moved(tid, now)

    def rendered(self, camera: str, stamp: float, movers: Mapping[str, np.ndarray],
                 keys: frozenset[str] | None) -> None:
        """Records a render of ``camera`` at ``stamp``: the motion of the movers ``keys`` (None:
        all) counts from their poses ``movers`` now for that view."""
        self._rendered[camera] = stamp
        if keys is None:
            self._movers_at_render[camera] = {k: m.copy() for k, m in movers.items()}
        else:
            before = self._movers_at_render.setdefault(camera, {})
            before.update({k: movers[k].copy() for k in keys if k in movers})

    def relocatable(self, track_id: int) -> bool:
        """Someone was in contact with the track's object since its track last saw it: it may
        have been carried or pushed out of the association gate."""
        return track_id in self.last_contacts or track_id in self.moved_tracks

    def after_update(self, now: float, tracks: Sequence[TrackedObject], full_views: set[str]) -> None:
        """Settles the moved objects seen again in their settle view at full resolution, and
        starts a search for each moved object whose track is gone.

        Args:
            now: Time of the update.
            tracks: The tracks after the update.
            full_views: The views rendered at full resolution in the update.
        """
        alive = {t.track_id: t for t in tracks}
        for tid in list(self.moved_tracks):
            t = alive.get(tid)
            if t is None:
                self._lost_while_moved(tid, now)
                self.moved_tracks.discard(tid)
                self._settling.pop(tid, None)
                self._next_settle.pop(tid, None)
                self._settle_tries.pop(tid, None)
            elif self._settling.get(tid) in full_views and t.last_update == now:
                self._settling.pop(tid, None)
                if (tid in self._contacts_at_update
                        and self._settle_tries.get(tid, 0) < self.cfg.render_settle_checks):
                    continue  # a mover still at it may still nudge it (lowering, letting go):
                    # verified once more after the backed-off settle period
                self.moved_tracks.discard(tid)
                self._settle_tries.pop(tid, None)

    def _lost_while_moved(self, track_id: int, now: float) -> None:
        """A moved object's track is gone (or left where no camera verifies it): the movers last
        in contact with it know where the object went; the views nearest to them are searched
        (see :meth:`_search_views`)."""
        keys = list(self.last_contacts.get(track_id, []))
        if keys:
            self._searches.append(_Search(keys, now, now, now + SEARCH_TIME,
                                          self._track_names.get(track_id)))

    def _search_views(self, now: float, movers: Mapping[str, np.ndarray],
                      tracks: Sequence[TrackedObject], cameras: Mapping[str, CameraModel]) -> list[str]:
        """Views of the searches due now: for each mover of a search, the camera nearest to it
        that has it in view, every ``render_settle_period``, until a track in contact with one of
        them, of the lost object's identity, is confirmed by an observation made since the search
        began (or for :data:`SEARCH_TIME`)."""
        out: list[str] = []
        kept = []
        reach = self.cfg.render_contact_distance
        for search in self._searches:
            pts = [movers[k] for k in search.keys if k in movers]
            found = any(t.confirmed and t.last_update >= search.start
                        and (t.object_id == search.object
                             or (search.object is not None and t.hints.get(search.object, 0) > 0))
                        and any(footprint_distance(t, m) < reach for m in pts)
                        for t in tracks)
            if found or not pts or now > search.until:
                continue
            kept.append(search)
            if now < search.next:
                continue
            search.next = now + self.cfg.render_settle_period
            for m in pts:
                pt = np.array([m[0], m[1], _SEARCH_HEIGHT])
                seeing = [(float(np.linalg.norm(cam.position - pt)), n)
                          for n, cam in cameras.items() if sees_point(cam, pt)]
                if seeing and min(seeing)[1] not in out:
                    out.append(min(seeing)[1])
        self._searches = kept
        return out
