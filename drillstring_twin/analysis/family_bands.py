"""Every stable stick-slip family of a boundary file: the bands in the Fig. 8 plane where the
families other than the period-1 one (whose window is F2 to GR-SL) are stable.

A family found by simulation at a census point (:mod:`.families`) is continued along ups
at the eps of its census point and tracked over the stick-slip samples' eps
(:func:`~.family_windows.family_curve`): at each sample it is stable for ``ups`` strictly
between ``born`` and ``dies`` (NaN where it was not found there). :class:`FamilyBands`
holds those bands and the period of every family (the period-1 one included) at each
sample, and answers which families coexist at a point. Between two samples where a band
is found its ends and period are linear in eps; where it is found at only one of the two,
the nearer sample decides (the rule of :meth:`.boundary_model.StickSlipSamples.ends`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .provenance import Provenance

FloatArray = NDArray[np.float64]

PRIMARY_FAMILY = 0
"""Index of the period-1 family (the F2 to GR-SL window) among a point's families."""


def _at(grid: FloatArray, values: tuple[FloatArray, ...], eps: float) -> tuple[float, ...] | None:
    """``values`` (NaN where absent, all absent together) at ``eps`` inside ``grid``: linear
    between two samples where both are present, else those of the nearer sample (None
    where it is absent); None outside the grid."""
    if not grid[0] <= eps <= grid[-1]:
        return None
    hi = int(np.searchsorted(grid, eps, side="left"))
    lo = hi if grid[hi] == eps else hi - 1
    found = ~np.isnan(values[0])
    if lo != hi and found[lo] and found[hi]:
        weight = (eps - grid[lo]) / (grid[hi] - grid[lo])
        return tuple(float((1.0 - weight) * v[lo] + weight * v[hi]) for v in values)
    nearest = lo if eps - grid[lo] <= grid[hi] - eps else hi
    if not found[nearest]:
        return None
    return tuple(float(v[nearest]) for v in values)


@dataclass(frozen=True)
class FamilyBand:
    """One stable stick-slip family other than the period-1 one, per eps sample: stable for
    ``born < ups < dies`` (NaN where not found), with what ends it on each side (F, PD,
    TR, a terminal event, ``bound`` or ``lost``; "" where not found) and the period of its
    cycle nearest the middle of the window."""

    stick_phases: int  # at the census point
    census_eps: float
    census_ups: float
    born: FloatArray
    dies: FloatArray
    born_kind: tuple[str, ...]
    dies_kind: tuple[str, ...]
    period: FloatArray


@dataclass(frozen=True)
class CensusPlan:
    """Where the census looked for families: at ``eps`` (stick-slip samples) and ``ups`` at
    ``ups_fractions`` of the period-1 window there, with ``starts`` starts settled for
    ``transient_periods`` slowest stick periods."""

    eps: tuple[float, ...]
    ups_fractions: tuple[float, ...]
    starts: int
    transient_periods: float


@dataclass(frozen=True)
class FamilyPresence:
    """A family stable at a point: its index (:data:`PRIMARY_FAMILY` for the period-1 one,
    k >= 1 for band k) and its period there (NaN where unknown)."""

    index: int
    period: float


@dataclass(frozen=True)
class FamilyBands:
    """The stable families of one pipe count on the stick-slip samples' ``eps``."""

    eps: FloatArray
    primary_period: FloatArray  # NaN where the census did not see the period-1 family
    bands: tuple[FamilyBand, ...]
    census: CensusPlan
    method: str
    provenance: Provenance

    def band_window(self, index: int, eps: float) -> tuple[float, float, float] | None:
        """``(born, dies, period)`` of band ``index`` (1-based) at ``eps``, or None."""
        band = self.bands[index - 1]
        found = _at(self.eps, (band.born, band.dies, band.period), eps)
        return None if found is None else (found[0], found[1], found[2])

    def primary_period_at(self, eps: float) -> float:
        """The period-1 family's period at ``eps`` (NaN where unknown)."""
        found = _at(self.eps, (self.primary_period,), eps)
        return math.nan if found is None else found[0]

    def bands_at(self, eps: float, ups: float) -> tuple[FamilyPresence, ...]:
        """The bands stable at ``(eps, ups)``."""
        present = []
        for index in range(1, len(self.bands) + 1):
            window = self.band_window(index, eps)
            if window is not None and window[0] < ups < window[1]:
                present.append(FamilyPresence(index, window[2]))
        return tuple(present)

    def highest_death(self, eps: float) -> float:
        """The largest ``dies`` of the bands at ``eps`` (NaN where none is found)."""
        ends = [w[1] for i in range(1, len(self.bands) + 1) if (w := self.band_window(i, eps))]
        return max(ends) if ends else math.nan

    def mask(self, eps: FloatArray, ups: FloatArray) -> NDArray[np.bool_]:
        """Where any band is stable on the grid of ``eps`` (a row) and ``ups`` (a column)."""
        found = np.zeros((ups.size, eps.size), dtype=np.bool_)
        for j, e in enumerate(eps):
            for index in range(1, len(self.bands) + 1):
                window = self.band_window(index, float(e))
                if window is not None:
                    found[:, j] |= (window[0] < ups) & (ups < window[1])
        return found
