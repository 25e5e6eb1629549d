"""The data model of the Fig. 8 boundaries: curve records, stick-slip samples, and the
:class:`Boundaries` of one pipe count with their region, margin and curve queries.

Margins are nondimensional (``ups`` at fixed ``eps`` and ``eps`` at fixed ``ups``);
:class:`Margin` converts them to N m and N with an ``SIScale``. The closed forms are in
:mod:`.boundary_closed_form`, the region rules in :mod:`.boundary_regions`, the file format
in :mod:`.boundary_file`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..model import ModelParameters, ParameterError, Regime, SIScale
from ..model.parameters import check_finite, check_non_negative
from .boundary_closed_form import (
    CLOSED_FORM_CURVES,
    beb_torque,
    closed_form_method,
    closed_form_torque,
    rotation_threshold,
)
from .boundary_regions import StickSlipWindow, attractor_masks, region_name
from .family_bands import PRIMARY_FAMILY, FamilyBands, FamilyPresence
from .provenance import Provenance

FloatArray = NDArray[np.float64]

STICK_SLIP_CURVES = ("F2", "GR-SL")
CURVE_NAMES = CLOSED_FORM_CURVES + STICK_SLIP_CURVES

# Status of one eps sample of the stick-slip window.
SAMPLE_OK = "ok"  # both ends found inside the search bounds
SAMPLE_ABSENT = "absent"  # no stick-slip orbit exists at this eps (stick_slip_limits: OrbitError)
SAMPLE_PARTIAL = "partial"  # one end lies outside the search bounds
SAMPLE_FAILED = "failed"  # the computation failed (message recorded)
SAMPLE_NOT_COMPUTED = "not_computed"  # interrupted before this sample
SAMPLE_UNCERTAIN = "uncertain"  # interpolated between files that disagree on existence
SAMPLE_STATUSES = (
    SAMPLE_OK, SAMPLE_ABSENT, SAMPLE_PARTIAL, SAMPLE_FAILED, SAMPLE_NOT_COMPUTED, SAMPLE_UNCERTAIN,
)

DEFAULT_SEARCH_FRACTIONS = (0.6, 1.2)
"""Bounds of the ``ups`` search for F2 and GR-SL at fixed ``eps``, as fractions of the BEB
torque ``mu_sb eps`` (the paper's windows lie between 0.83 and 1.0 of it)."""


class BoundaryCoverageError(ValueError):
    """The boundaries cannot answer at this point: outside their ``eps`` range, a curve
    missing from the file, or a stick-slip sample there failed or was not computed."""


@dataclass(frozen=True)
class Curve:
    """A sampled curve ``ups(eps)``; ``ups`` is NaN where the curve does not exist."""

    name: str
    eps: FloatArray
    ups: FloatArray
    method: str


def closed_form_curves(
    params: ModelParameters, q_hopf: float, eps: FloatArray
) -> dict[str, Curve]:
    """H, F1 and BEB sampled at ``eps``."""
    return {
        name: Curve(
            name, eps, closed_form_torque(params, q_hopf, name, eps),
            closed_form_method(name, q_hopf),
        )
        for name in CLOSED_FORM_CURVES
    }


@dataclass(frozen=True)
class StickSlipSamples:
    """F2 and GR-SL on an ``eps`` grid, with a status per sample (``SAMPLE_*``)."""

    eps: FloatArray
    f2: FloatArray  # NaN where not found
    grsl: FloatArray
    status: tuple[str, ...]
    messages: tuple[str, ...]
    method: str

    def ends(self, eps: float) -> tuple[float, float] | None:
        """``(F2, GR-SL)`` torques at ``eps``, or None where no stable stick-slip exists.

        Linear between samples; where a sample and its neighbour disagree on existence the
        nearer sample decides. Raises :class:`BoundaryCoverageError` outside the samples or
        next to a sample that failed or was not computed.
        """
        grid = self.eps
        if not grid[0] <= eps <= grid[-1]:
            raise BoundaryCoverageError(
                f"eps = {eps:g} is outside the stick-slip samples [{grid[0]:g}, {grid[-1]:g}]"
            )
        hi = int(np.searchsorted(grid, eps, side="left"))
        if grid[hi] == eps:
            return self._sample_ends(hi)
        lo = hi - 1
        for index in (lo, hi):
            if self.status[index] not in (SAMPLE_OK, SAMPLE_ABSENT):
                raise BoundaryCoverageError(
                    f"the stick-slip window is unknown near eps = {eps:g}: the sample at "
                    f"eps = {grid[index]:g} is {self.status[index]!r} {self.messages[index]}"
                )
        if self.status[lo] == self.status[hi] == SAMPLE_OK:
            weight = (eps - grid[lo]) / (grid[hi] - grid[lo])
            f2, grsl = (
                float((1.0 - weight) * values[lo] + weight * values[hi])
                for values in (self.f2, self.grsl)
            )
            return f2, grsl
        return self._sample_ends(lo if eps - grid[lo] <= grid[hi] - eps else hi)

    def window(self, eps: float) -> tuple[float, float] | None:
        """``(lower, upper)`` ``ups`` of the stable stick-slip window at ``eps``, or None."""
        ends = self.ends(eps)
        return None if ends is None else (min(ends), max(ends))

    def _sample_ends(self, index: int) -> tuple[float, float] | None:
        status = self.status[index]
        if status == SAMPLE_ABSENT:
            return None
        if status != SAMPLE_OK:
            raise BoundaryCoverageError(
                f"the stick-slip window at eps = {self.eps[index]:g} is {status!r} "
                f"{self.messages[index]}"
            )
        return float(self.f2[index]), float(self.grsl[index])

    def values(self, name: str) -> FloatArray:
        """The samples of F2 or GR-SL."""
        return self.f2 if name == "F2" else self.grsl

    def curve(self, name: str) -> Curve:
        """F2 or GR-SL as a :class:`Curve`."""
        return Curve(name, self.eps, self.values(name), self.method)


@dataclass(frozen=True)
class Interpolation:
    """Boundaries interpolated between pipe counts (only F2 and GR-SL are interpolated;
    H, F1 and BEB are exact for the target pipe count)."""

    from_pipes: tuple[int, int]
    variable: str
    error_bound_ups: float | None  # estimate from the files (see interpolate_boundaries)
    error_bound_note: str


class Region(NamedTuple):
    """Region of the (eps, ups) plane: its name and the attractors that coexist there."""

    name: str
    attractors: frozenset[Regime]


@dataclass(frozen=True)
class Margin:
    """Distance from the operating point to one boundary curve (nondimensional).

    ``ups_margin = ups - ups_curve(eps)`` (positive: above the curve), NaN where the curve
    does not exist at this ``eps``. ``eps_margin = eps - eps_curve`` for the crossing of the
    curve with the line of constant ``ups`` nearest to ``eps``, NaN if none in range.
    """

    curve: str
    ups_margin: float
    eps_margin: float

    def torque_margin_nm(self, scale: SIScale) -> float:
        """``ups_margin`` in N m."""
        return scale.torque_to_si(self.ups_margin)

    def wob_margin_n(self, scale: SIScale) -> float:
        """``eps_margin`` in N."""
        return scale.wob_to_si(self.eps_margin)


@dataclass(frozen=True)
class Boundaries:
    """The Fig. 8 curves of one pipe count and the regions they bound."""

    params: ModelParameters
    eps_range: tuple[float, float]
    q_hopf: float
    closed_form: dict[str, Curve]
    stick_slip: StickSlipSamples | None
    si_scale: SIScale
    provenance: Provenance
    interpolation: Interpolation | None = None
    search_fractions: tuple[float, float] = DEFAULT_SEARCH_FRACTIONS
    families: FamilyBands | None = None  # the stick-slip families beyond the period-1 one

    @property
    def n_pipes(self) -> int:
        """Number of pipes the curves hold for."""
        return self.params.n_pipes

    @property
    def missing_curves(self) -> tuple[str, ...]:
        """Curves the boundaries lack (F2 and GR-SL when no periodic-orbit data)."""
        return () if self.stick_slip is not None else STICK_SLIP_CURVES

    @property
    def complete(self) -> bool:
        """Every curve present and every stick-slip sample computed (``ok`` or ``absent``)."""
        return self.stick_slip is not None and all(
            s in (SAMPLE_OK, SAMPLE_ABSENT) for s in self.stick_slip.status
        )

    def curves(self) -> dict[str, Curve]:
        """Every curve present, by name."""
        found = dict(self.closed_form)
        if self.stick_slip is not None:
            for name in STICK_SLIP_CURVES:
                found[name] = self.stick_slip.curve(name)
        return found

    # -- evaluation --------------------------------------------------------------------
    def _check_point(self, eps: float, ups: float) -> tuple[float, float]:
        eps = check_non_negative("eps", eps)
        ups = check_finite("ups", ups)
        if ups < 0.0:
            raise ParameterError(
                f"ups must be >= 0 (the boundaries cover forward drilling), got {ups}"
            )
        lo, hi = self.eps_range
        if not lo <= eps <= hi:
            raise BoundaryCoverageError(
                f"eps = {eps:g} is outside the range [{lo:g}, {hi:g}] of the boundaries "
                f"for n = {self.n_pipes}"
            )
        return eps, ups

    def curve_torque(self, name: str, eps: float) -> float:
        """``ups`` of curve ``name`` at ``eps`` (NaN where it does not exist there)."""
        if name in CLOSED_FORM_CURVES:
            return float(closed_form_torque(self.params, self.q_hopf, name, eps))
        if name not in STICK_SLIP_CURVES:
            raise ParameterError(f"unknown curve {name!r}; expected one of {CURVE_NAMES}")
        ends = self._require_stick_slip().ends(eps)
        if ends is None:
            return math.nan
        return ends[0] if name == "F2" else ends[1]

    def _require_stick_slip(self) -> StickSlipSamples:
        if self.stick_slip is None:
            raise BoundaryCoverageError(
                f"the boundaries for n = {self.n_pipes} have no F2/GR-SL curves "
                "(computed without the periodic-orbit machinery); stick-slip is not assessed"
            )
        return self.stick_slip

    def attractors(self, eps: float, ups: float) -> frozenset[Regime]:
        """The attractors that coexist at ``(eps, ups)`` (rules in :mod:`.boundary_regions`;
        stick-slip also where a family band of :attr:`families` holds the point)."""
        eps, ups = self._check_point(eps, ups)
        window = StickSlipWindow.at(self._require_stick_slip().window(eps))
        found = attractor_masks(self.params, self.q_hopf, eps, ups, window).at()
        if self.families is not None and self.families.bands_at(eps, ups):
            found = found | {Regime.STICK_SLIP}
        return found

    def stick_slip_families(self, eps: float, ups: float) -> tuple[FamilyPresence, ...] | None:
        """The stable stick-slip families at ``(eps, ups)``, the period-1 one (index
        :data:`~.family_bands.PRIMARY_FAMILY`) first; None when the families were not
        computed for these boundaries."""
        eps, ups = self._check_point(eps, ups)
        if self.families is None:
            return None
        found = []
        window = self._require_stick_slip().window(eps)
        if window is not None and window[0] < ups < window[1]:
            found.append(FamilyPresence(PRIMARY_FAMILY, self.families.primary_period_at(eps)))
        return (*found, *self.families.bands_at(eps, ups))

    def region(self, eps: float, ups: float) -> Region:
        """Region name and coexisting attractors at ``(eps, ups)``."""
        attractors = self.attractors(eps, ups)
        return Region(region_name(attractors), attractors)

    def monostable_rotation_torque(self, eps: float) -> float:
        """Least ``ups`` above which only constant rotation exists at ``eps`` (above every
        stick-slip family's band too)."""
        eps, _ = self._check_point(eps, 0.0)
        levels = [
            float(beb_torque(self.params, eps)),
            float(rotation_threshold(self.params, self.q_hopf, eps)),
        ]
        window = self._require_stick_slip().window(eps)
        if window is not None:
            levels.append(window[1])
        if self.families is not None:
            highest = self.families.highest_death(eps)
            if math.isfinite(highest):
                levels.append(highest)
        return max(levels)

    def margins(self, eps: float, ups: float) -> tuple[Margin, ...]:
        """Margins from ``(eps, ups)`` to every curve present (see :class:`Margin`), the
        ends of the family bands (``family<k>_born``, ``family<k>_dies``) last."""
        eps, ups = self._check_point(eps, ups)
        found: list[Margin] = []
        for name in CLOSED_FORM_CURVES:
            gap = ups - self.curve_torque(name, eps)
            found.append(Margin(name, gap, self._eps_gap(name, eps, ups)))
        if self.stick_slip is not None:
            samples = self.stick_slip
            ends = samples.ends(eps)
            for k, name in enumerate(STICK_SLIP_CURVES):
                ups_margin = math.nan if ends is None else ups - ends[k]
                found.append(
                    Margin(name, ups_margin, nearest_crossing(
                        samples.eps, samples.values(name), eps, ups
                    ))
                )
        return (*found, *self._band_margins(eps, ups))

    def _band_margins(self, eps: float, ups: float) -> list[Margin]:
        """Margins to the ends of every family band (the ups margin NaN where the band is
        not found at ``eps``; the eps margin to the crossing of the ends' polyline)."""
        if self.families is None:
            return []
        found = []
        for index, band in enumerate(self.families.bands, start=1):
            window = self.families.band_window(index, eps)
            for end, (name, values) in enumerate((("born", band.born), ("dies", band.dies))):
                ups_margin = math.nan if window is None else ups - window[end]
                found.append(Margin(
                    f"family{index}_{name}", ups_margin,
                    nearest_crossing(self.families.eps, values, eps, ups),
                ))
        return found

    def _eps_gap(self, name: str, eps: float, ups: float) -> float:
        lo, hi = self.eps_range
        if name == "BEB":
            crossing = ups / self.params.mu_sb
            return eps - crossing if lo <= crossing <= hi else math.nan
        grid = np.linspace(lo, hi, 401)
        values = closed_form_torque(self.params, self.q_hopf, name, grid)
        rough = nearest_crossing(grid, values, eps, ups)
        if math.isnan(rough):
            return math.nan
        target = eps - rough
        step = grid[1] - grid[0]
        a, b = max(lo, target - step), min(hi, target + step)
        fa, fb = self.curve_torque(name, a) - ups, self.curve_torque(name, b) - ups
        if np.isfinite(fa) and np.isfinite(fb) and fa * fb < 0.0:
            target = brentq(lambda e: self.curve_torque(name, e) - ups, a, b, xtol=1e-12)
        return eps - target


def nearest_crossing(grid: FloatArray, values: FloatArray, eps: float, ups: float) -> float:
    """``eps - e*`` for the crossing ``values(e*) = ups`` of the polyline nearest to ``eps``
    (NaN if none; NaN values, where the curve does not exist, never cross)."""
    diff = values - ups
    d0, d1 = diff[:-1], diff[1:]
    segments = np.nonzero((np.minimum(d0, d1) <= 0.0) & (np.maximum(d0, d1) >= 0.0) & (d0 != d1))[0]
    if segments.size == 0:
        return math.nan
    a, b = d0[segments], d1[segments]
    crossings = grid[segments] + (grid[segments + 1] - grid[segments]) * a / (a - b)
    return float(eps - crossings[np.argmin(np.abs(eps - crossings))])


def region_at(boundaries: Boundaries, eps: float, ups: float) -> Region:
    """``(region name, set of attractors)`` at the operating point ``(eps, ups)``."""
    return boundaries.region(eps, ups)
