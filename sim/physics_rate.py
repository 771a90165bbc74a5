"""The simulator's physics rate and the per-step quantities that follow from it.

PyBullet works per physics step: a POSITION_CONTROL motor's position gain, a constraint's or a
contact's ERP are the fraction of the remaining error corrected in *one step*. The simulator's
values of those were chosen at 240 Hz (:data:`REFERENCE_DT`); :func:`step_fraction` converts such a
fraction to the one that corrects the same share of the error per *second* at another step, so
the simulation behaves alike at 120 and 240 Hz (``config.robot.physics_rate``).
"""

from __future__ import annotations

import math

from anticipate.config import Config, ConfigError

__all__ = ["REFERENCE_DT", "physics_dt", "step_fraction"]

REFERENCE_DT = 1.0 / 240.0
"""Physics step at which the simulator's per-step gains and ERPs were chosen, s."""


def physics_dt(config: Config) -> float:
    """The physics step ``1 / config.robot.physics_rate``, s.

    Raises:
        ConfigError: The rate is not a positive finite number.
    """
    rate = config.robot.physics_rate
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) \
            or rate <= 0:
        raise ConfigError(f"robot.physics_rate: must be a positive finite rate in Hz, got {rate!r}")
    return 1.0 / float(rate)


def step_fraction(fraction: float, dt: float, reference_dt: float = REFERENCE_DT) -> float:
    """The per-step correction fraction at step ``dt`` equivalent to ``fraction`` per
    ``reference_dt``: after one second both leave the same share of an error,
    ``(1 - f_dt) ** (1 / dt) == (1 - fraction) ** (1 / reference_dt)``.

    Args:
        fraction: Share of the error corrected per reference step, in ``[0, 1]``.
        dt: The actual physics step, s.
        reference_dt: The step ``fraction`` was chosen at, s.

    Returns:
        The fraction for ``dt``, in ``[0, 1]`` (``fraction`` itself at ``dt == reference_dt``).
    """
    f = min(max(float(fraction), 0.0), 1.0)
    if f >= 1.0 or dt == reference_dt:
        return f
    return 1.0 - (1.0 - f) ** (float(dt) / float(reference_dt))
