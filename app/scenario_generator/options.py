"""The generator's options, as ``anticipate scenario generate`` takes them.

Each option either fixes something or leaves it to the seed (``any``, or no value): counts are
drawn uniformly from their ranges, choices uniformly from their options (the co-carrier's
``slot_choice`` is ``fill_order`` half of the time, ``nearest`` or ``random`` the other half).
Bad values raise :class:`GeneratorError`, a :class:`~anticipate.errors.UserError` (one line, exit
status 2).
"""

from __future__ import annotations

from dataclasses import dataclass

from anticipate.errors import UserError
from anticipate.robot.model import ROBOT_MODELS
from anticipate.scenario_specs import GENERATED_ARRANGEMENTS, GENERATED_SHAPES, MAX_SEED, UNREACHABLE_KINDS

__all__ = [
    "GeneratorError",
    "TABLES_RANGE",
    "EXTRA_TABLES_MAX",
    "CHAIRS_RANGE",
    "WALKERS_RANGE",
    "SIZE_LIMITS",
    "DEFAULT_SIZE",
    "SLOT_CHOICES",
    "SUBJECTS",
    "GeneratorOptions",
    "parse_count",
    "parse_seed",
]


class GeneratorError(UserError):
    """Options the generator cannot satisfy (one line: the option and what is wrong)."""


TABLES_RANGE = (1, 6)
"""Tables of a generated room (with and without a slot)."""

EXTRA_TABLES_MAX = 2
"""Most tables without a slot (drawn: none in 3 rooms of 5)."""

CHAIRS_RANGE = (0, 4)
"""Chairs of a generated room (each has a slot at a table)."""

WALKERS_RANGE = (0, 4)
"""Scripted walkers of a generated room."""

SIZE_LIMITS = (8.0, 40.0)
"""Bounds of ``--size`` (each side of the room's bounding rectangle), m."""

DEFAULT_SIZE = (10.0, 30.0)
"""Default range of each side of the room's bounding rectangle, m."""

SLOT_CHOICES = ("nearest", "random", "fill_order")
"""The co-carrier's ``slot_choice`` (``CoCarrierParams.slot_choice``)."""

SUBJECTS = ("default", "subject_1", "subject_2")
"""The co-carrier's preset: the default parameters or the paper's subjects S1, S2."""


@dataclass(frozen=True)
class GeneratorOptions:
    """What a generated room must have; None (or ``any``) leaves it to the seed.

    Attributes:
        tables: Tables in all (1-6).
        extra_tables: Tables without a slot (0-2, fewer than ``tables``).
        chairs: Chairs (0-4), each with a slot at a table.
        walkers: Scripted walkers (0-4).
        shape: ``rect``, ``L`` or ``any``.
        size: ``(min, max)`` of each side of the room's bounding rectangle, m.
        arrangement: A slot arrangement (``rows``, ``U``, ``L``, ``facing``, ``arbitrary``) or ``any``.
        unreachable: None (every slot reachable), ``walled_slot``, ``narrow_gap`` or ``any``.
        slot_choice: The co-carrier's slot choice or ``any``.
        subject: The co-carrier's preset or ``any``.
        robot: The robot model.
    """

    tables: int | None = None
    extra_tables: int | None = None
    chairs: int | None = None
    walkers: int | None = None
    shape: str = "any"
    size: tuple[float, float] = DEFAULT_SIZE
    arrangement: str = "any"
    unreachable: str | None = None
    slot_choice: str = "any"
    subject: str = "any"
    robot: str = "tiago"

    def check(self) -> None:
        """Raises :class:`GeneratorError` naming the first bad option."""
        for name, value, (lo, hi) in (("--tables", self.tables, TABLES_RANGE),
                                      ("--extra-tables", self.extra_tables, (0, EXTRA_TABLES_MAX)),
                                      ("--chairs", self.chairs, CHAIRS_RANGE),
                                      ("--walkers", self.walkers, WALKERS_RANGE)):
            if value is not None and not lo <= value <= hi:
                raise GeneratorError(f"{name}: must be between {lo} and {hi}, got {value}")
        if self.tables is not None and self.extra_tables is not None and self.extra_tables >= self.tables:
            raise GeneratorError(f"--extra-tables: must be fewer than --tables ({self.tables}), "
                                 f"got {self.extra_tables}")
        for flag, text, options in (("--shape", self.shape, GENERATED_SHAPES),
                                    ("--arrangement", self.arrangement, GENERATED_ARRANGEMENTS),
                                    ("--slot-choice", self.slot_choice, SLOT_CHOICES),
                                    ("--subject", self.subject, SUBJECTS)):
            if text != "any" and text not in options:
                raise GeneratorError(f"{flag}: expected one of {', '.join((*options, 'any'))}, got {text!r}")
        if self.unreachable is not None and self.unreachable != "any" and self.unreachable not in UNREACHABLE_KINDS:
            raise GeneratorError(f"--unreachable: expected one of {', '.join((*UNREACHABLE_KINDS, 'any'))}, "
                                 f"got {self.unreachable!r}")
        if self.robot not in ROBOT_MODELS:
            raise GeneratorError(f"--robot: expected one of {', '.join(ROBOT_MODELS)}, got {self.robot!r}")
        small, large = self.size
        if not (SIZE_LIMITS[0] <= small <= large <= SIZE_LIMITS[1]):
            raise GeneratorError(f"--size: expected MIN MAX with {SIZE_LIMITS[0]:g} <= MIN <= MAX <= "
                                 f"{SIZE_LIMITS[1]:g} m, got {small:g} {large:g}")

    def command(self, seed: int) -> str:
        """The command line that generates the same file (every option spelled out)."""
        parts = [f"anticipate scenario generate --seed {seed}"]
        for flag, value in (("--tables", self.tables), ("--extra-tables", self.extra_tables),
                            ("--chairs", self.chairs), ("--walkers", self.walkers)):
            parts.append(f"{flag} {'any' if value is None else value}")
        parts += [f"--shape {self.shape}", f"--size {self.size[0]:g} {self.size[1]:g}",
                  f"--arrangement {self.arrangement}"]
        if self.unreachable is not None:
            parts.append(f"--unreachable {self.unreachable}")
        parts += [f"--slot-choice {self.slot_choice}", f"--subject {self.subject}", f"--robot {self.robot}"]
        return " ".join(parts)


def parse_count(text: str | None, flag: str) -> int | None:
    """An option's count: None for ``any`` (or no value), else an integer.

    Raises:
        GeneratorError: Not an integer.
    """
    if text is None or text == "any":
        return None
    try:
        return int(text)
    except ValueError:
        raise GeneratorError(f"{flag}: expected an integer or 'any', got {text!r}") from None


def parse_seed(text: str) -> int:
    """The ``--seed`` value.

    Raises:
        GeneratorError: Not an integer in 0..2^32-1.
    """
    try:
        seed = int(text)
    except ValueError:
        raise GeneratorError(f"--seed: expected an integer, got {text!r}") from None
    if not 0 <= seed <= MAX_SEED:
        raise GeneratorError(f"--seed: must be between 0 and {MAX_SEED}, got {seed}")
    return seed
