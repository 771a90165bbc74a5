"""The simulated co-carrier's parameters and the two subjects S1 and S2 of the paper (Table II).

A scenario names them for its ``co-carrier`` person (``people[i].params``), so the scenario loader
validates them with the rest of the file (:mod:`anticipate.validation`): every number within its
bounds, every choice one of its options. ``params`` may name a preset with ``subject: subject_1``
and override any key beside it. The policy that uses them is
:class:`anticipate.sim.cocarrier.CoCarrier`; every value is fixed up front, none is tuned to make
a method win.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from anticipate.errors import ValidationError
from anticipate.validation import Invalid, bounded, choice, from_mapping

__all__ = ["MODES", "SUBJECT_NAMES", "CoCarrierParams", "SUBJECTS", "preset_for", "cocarrier_params"]

MODES: tuple[str, ...] = ("anticipation", "baseline")
"""``anticipation``: the person hands the final approach over to the robot; ``baseline``: the person
judges the table's arrival and sets it down where it believes the slot is."""

SUBJECT_NAMES: tuple[str, ...] = ("subject_1", "subject_2")
"""The presets of :data:`SUBJECTS`."""


@dataclass(frozen=True)
class CoCarrierParams:
    """Every parameter of the co-carrier's policy."""

    subject: str | None = choice(None, SUBJECT_NAMES)
    """The preset these parameters start from (None: the defaults below)."""
    mode: str = choice("anticipation", MODES)
    """Final behaviour: hand over to the robot (anticipation) or set down itself (baseline)."""
    walk_speed: float = bounded(1.2, 0.8, 1.6, unit="m/s")
    """Walking speed to the pickup area, m/s."""
    carry_speed: float = bounded(0.4, 0.05, 1.0, unit="m/s")
    """Speed of its table end while carrying, m/s."""
    min_speed_fraction: float = bounded(0.2, 0.05, 1.0)
    """Slowest carry speed near the target, as a fraction of carry_speed."""
    slow_distance: float = bounded(1.2, 0.05, 10.0, unit="m")
    """It slows down linearly within this distance, m."""
    k_yaw: float = bounded(0.8, 0.0, 10.0, unit="1/s")
    """Table yaw rate it asks for per radian of yaw error, 1/s."""
    max_yaw_rate: float = bounded(0.3, 0.0, 2.0, unit="rad/s")
    """Largest table yaw rate it asks for, rad/s."""
    k_body: float = bounded(3.0, 0.1, 20.0, unit="1/s")
    """Gain keeping its body at its end of the table, 1/s."""
    stand_off: float = bounded(0.35, 0.1, 1.0, unit="m")
    """Table edge to the person's root while holding, m."""
    table_choice: str = choice("nearest", ("nearest", "random"))
    """Which table in the pickup area it goes for first."""
    side_choice: str = choice("lead", ("lead", "near", "random"))
    """Which end of the table it takes: 'lead' the end toward its intended slot (it walks ahead,
    the robot follows forward, as in the paper's Fig. 4), 'near' the end nearer to it, or a
    random one."""
    slot_choice: str = choice("nearest", ("nearest", "random", "fill_order"))
    """Which free table slot it intends: the nearest, a random one, or the nearest of those that
    stand in no other free slot's way from the pickup area (a person who fills a room from its far
    end, so no table is carried past one already placed: control.placement.fillable_slots)."""
    approach_half_width: float = bounded(1.6, 0.0, 5.0, unit="m")
    """fill_order: half-width of the band a carried table sweeps on its way to a slot, m (as the
    robot's carry.approach_half_width)."""
    p_switch: float = bounded(0.0, 0.0, 1.0)
    """Probability it changes its mind on the way."""
    switch_min_dist: float = bounded(1.5, 0.0, 20.0, unit="m")
    """It changes its mind between these distances ..."""
    switch_max_dist: float = bounded(3.0, 0.0, 20.0, unit="m")
    """... from its first target, m."""
    p_switch_table: float = bounded(0.5, 0.0, 1.0)
    """When it changes its mind: probability of another table (else the other end)."""
    reaction_time: float = bounded(1.0, 0.0, 10.0, unit="s")
    """From the robot holding the far end to lifting, s."""
    lift_time: float = bounded(0.8, 0.0, 10.0, unit="s")
    """Lifting (and, at the end, lowering) its end, s."""
    lift_height: float = bounded(0.05, 0.0, 0.3, unit="m")
    """How high it lifts its end, m (as the robot: GraspConfig.lift_height)."""
    grip_force: float = bounded(150.0, 1.0, 2000.0, unit="N")
    """Force limit of its hands, N."""
    sigma_pos: float = bounded(0.1, 0.0, 1.0, unit="m")
    """Std of its target position error per axis, m."""
    sigma_yaw: float = bounded(math.radians(6.0), 0.0, 1.0, unit="rad")
    """Std of its target yaw error, rad."""
    arrive_tol: float = bounded(0.04, 0.005, 1.0, unit="m")
    """Baseline: its table is 'there' within this, m."""
    arrive_yaw_tol: float = bounded(math.radians(3.0), 0.001, 1.0, unit="rad")
    """... and within this yaw, rad."""
    arrive_patience: float = bounded(4.0, 0.0, 60.0, unit="s")
    """Baseline: within arrive_tol this long, it accepts the yaw as it is, s."""
    stall_time: float = bounded(10.0, 1.0, 600.0, unit="s")
    """No 5 cm of progress toward its target for this long: it gives up and sets the table down
    where it is, s."""
    settle_time: float = bounded(1.0, 0.0, 10.0, unit="s")
    """Baseline: standing still before setting down, s."""
    handover_distance: float = bounded(1.0, 0.0, 5.0, unit="m")
    """Anticipation: within this of its target it lets the robot finish, m."""
    k_rest: float = bounded(1.0, 0.0, 10.0, unit="1/s")
    """Handover: gain bringing the robot's hands back to where they held the table at the grasp
    (the paper's operator 'moves the end-effectors back'), 1/s."""
    handover_patience: float = bounded(2.5, 0.1, 60.0, unit="s")
    """Anticipation: table still this long after handover: it sets down, s."""
    hesitation_rate: float = bounded(0.05, 0.0, 5.0, unit="1/s")
    """Pauses per second of carrying, 1/s."""
    hesitation_duration: float = bounded(1.0, 0.0, 20.0, unit="s")
    """Mean pause length (uniform 0.5x-1.5x), s."""
    retreat_distance: float = bounded(1.0, 0.0, 5.0, unit="m")
    """After setting down it steps back this far (less where a wall stops it), m."""
    repeat: bool = True
    """After one table, go for the next one in the pickup area."""
    rest_time: float = bounded(2.0, 0.0, 60.0, unit="s")
    """Pause between two tables, s."""
    let_go_at: float | None = bounded(None, 0.0, 86400.0, unit="s")
    """Bad input test: world time at which it lets go mid-carry (None: never), s."""

    def validate(self) -> None:
        """Checks across fields: the switch distances in order."""
        if self.switch_min_dist > self.switch_max_dist:
            raise Invalid("switch_min_dist", f"must be <= switch_max_dist "
                                             f"({self.switch_min_dist:g} > {self.switch_max_dist:g})")


SUBJECTS: dict[str, CoCarrierParams] = {
    "subject_1": CoCarrierParams(
        subject="subject_1", walk_speed=1.3, carry_speed=0.45, reaction_time=0.8,
        sigma_pos=0.10, sigma_yaw=math.radians(6.0), hesitation_rate=0.04, hesitation_duration=1.0,
        p_switch=0.2, side_choice="lead", table_choice="nearest", slot_choice="nearest"),
    "subject_2": CoCarrierParams(
        subject="subject_2", walk_speed=1.0, carry_speed=0.35, reaction_time=1.3,
        sigma_pos=0.25, sigma_yaw=math.radians(14.0), hesitation_rate=0.10, hesitation_duration=1.6,
        p_switch=0.3, side_choice="lead", table_choice="nearest", slot_choice="nearest"),
}
"""Two people mirroring the paper's subjects S1 and S2 (Table II). S1 is quicker and more precise,
S2 slower, more hesitant and less precise. The target imprecision is set from the paper's errors of
the carry *without* anticipation (S1 0.13 m / 6.4 deg, S2 0.29 m / 14.5 deg), the only measurement
of how precisely each subject placed a table on their own; it is fixed here, before any run."""


def preset_for(params: Mapping[str, Any]) -> CoCarrierParams:
    """The parameters a mapping overrides: the preset its ``subject`` names, else the defaults (an
    unknown subject is reported by the validator)."""
    name = params.get("subject")
    return SUBJECTS[name] if isinstance(name, str) and name in SUBJECTS else CoCarrierParams()


def cocarrier_params(name_or_params: str | Mapping[str, Any] | CoCarrierParams | None = None,
                     where: str = "co-carrier", **overrides: Any) -> CoCarrierParams:
    """Validated parameters of a preset by name (``"subject_1"``), of a mapping (``{"subject":
    ..., "walk_speed": ...}``) or of parameters already validated, with keyword overrides.

    Args:
        name_or_params: The preset, mapping or parameters (None: the defaults).
        where: How error messages name the source (e.g. ``"bench carry"``).
        **overrides: Keys that replace those of ``name_or_params``.

    Raises:
        ValidationError: ``"<where>: <key>: <problem>"``.
    """
    if isinstance(name_or_params, CoCarrierParams):
        return from_mapping(CoCarrierParams, overrides, source=where, error=ValidationError,
                            base=name_or_params)
    if isinstance(name_or_params, str):
        data: Any = {"subject": name_or_params, **overrides}
    elif name_or_params is None or isinstance(name_or_params, Mapping):
        data = {**(name_or_params or {}), **overrides}
    else:
        data = name_or_params
    base = preset_for(data) if isinstance(data, Mapping) else None
    return from_mapping(CoCarrierParams, data, source=where, error=ValidationError, base=base)
