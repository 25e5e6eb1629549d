"""Classification of the bit's motion from a window of bit speed samples.

Rules, applied in this order to the uniformly sampled window ``w[0..m-1]`` (spacing ``dt``),
a sample counting as *stuck* when ``|w| <= stick_speed``:

1. ``bit_sticking``: every sample is stuck.
2. ``stick_slip``: the window holds at least ``min_cycles`` stick onsets (a stuck sample
   after a moving one); the period is the mean spacing of the onsets.
3. ``constant_rotation``: no sample is stuck and the stick-slip severity index
   ``SSI = (max - min) / (2 |mean|)`` is at most ``rotation_ssi`` (0.05), or at most
   ``rotation_release_ssi`` (0.10) when the previous window was already constant rotation
   (hysteresis, so that a slowly growing oscillation does not flicker between labels).
4. ``transient``: anything else (a single stick phase, a release from sticking, torsional
   oscillation without sticking, or a window shorter than two samples).

``stick_fraction`` is the fraction of stuck samples. SSI is NaN when the mean is zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike

from .parameters import ParameterError, check_non_negative, check_positive


class Regime(StrEnum):
    """Regime labels, as published on the ``regime`` topic."""

    BIT_STICKING = "bit_sticking"
    STICK_SLIP = "stick_slip"
    CONSTANT_ROTATION = "constant_rotation"
    TRANSIENT = "transient"


@dataclass(frozen=True)
class RegimeThresholds:
    """Thresholds of the rules in the module docstring (speeds in the samples' units)."""

    stick_speed: float = 1e-9
    rotation_ssi: float = 0.05
    rotation_release_ssi: float = 0.10
    min_cycles: int = 2

    def __post_init__(self) -> None:
        check_non_negative("stick_speed", self.stick_speed)
        check_positive("rotation_ssi", self.rotation_ssi)
        if check_positive("rotation_release_ssi", self.rotation_release_ssi) < self.rotation_ssi:
            raise ParameterError("rotation_release_ssi must be >= rotation_ssi")
        if isinstance(self.min_cycles, bool) or not isinstance(self.min_cycles, int):
            raise ParameterError("min_cycles must be an integer")
        if self.min_cycles < 2:
            raise ParameterError(f"min_cycles must be >= 2, got {self.min_cycles}")


@dataclass(frozen=True)
class RegimeReport:
    """Outcome of :func:`classify`; ``period`` is NaN unless the regime is stick-slip."""

    regime: Regime
    ssi: float
    stick_fraction: float
    period: float
    mean_speed: float


def stick_slip_severity(speeds: ArrayLike) -> float:
    """``SSI = (max - min) / (2 |mean|)`` of the samples (NaN for a zero mean)."""
    w = np.asarray(speeds, dtype=np.float64)
    mean = abs(float(np.mean(w)))
    spread = float(np.max(w) - np.min(w))
    if spread == 0.0:
        return 0.0 if mean > 0.0 else math.nan
    return spread / (2.0 * mean) if mean > 0.0 else math.nan


def classify(
    speeds: ArrayLike,
    dt: float,
    thresholds: RegimeThresholds | None = None,
    previous: Regime | None = None,
) -> RegimeReport:
    """Classify a window of bit speed samples taken every ``dt`` (rules in the module doc);
    ``previous`` is the regime of the window before, for the hysteresis of rule 3."""
    rules = thresholds or RegimeThresholds()
    check_positive("dt", dt)
    w = np.asarray(speeds, dtype=np.float64)
    if w.ndim != 1:
        raise ValueError(f"expected a 1-D window of samples, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("the speed samples must be finite")
    if w.size < 2:
        mean = float(w.mean()) if w.size else math.nan
        return RegimeReport(Regime.TRANSIENT, math.nan, math.nan, math.nan, mean)
    stuck = np.abs(w) <= rules.stick_speed
    stick_fraction = float(np.mean(stuck))
    ssi = stick_slip_severity(w)
    mean = float(np.mean(w))
    if stick_fraction == 1.0:
        return RegimeReport(Regime.BIT_STICKING, ssi, 1.0, math.nan, mean)
    onsets = np.nonzero(stuck[1:] & ~stuck[:-1])[0] + 1
    if onsets.size >= rules.min_cycles:
        period = float(np.mean(np.diff(onsets))) * dt
        return RegimeReport(Regime.STICK_SLIP, ssi, stick_fraction, period, mean)
    limit = (
        rules.rotation_release_ssi
        if previous == Regime.CONSTANT_ROTATION
        else rules.rotation_ssi
    )
    if stick_fraction == 0.0 and ssi <= limit:
        return RegimeReport(Regime.CONSTANT_ROTATION, ssi, 0.0, math.nan, mean)
    return RegimeReport(Regime.TRANSIENT, ssi, stick_fraction, math.nan, mean)
