"""The closed loop's stability boundaries in the driller's plane (speed setpoint, WOB).

Under a top-drive speed loop (:mod:`..model.top_drive`) the commands are the setpoint
``Omega`` and the weight on bit ``eps``, and every curve is a WOB as a function of the
setpoint (all nondimensional, eq. (3); :class:`SpeedMargin` converts to rad/s and N):

- ``H``: the held rotation loses stability, ``q_1 exp(a Omega) / (a (mu_sb - mu_cb))``, and
  ``H2``, ``H3``, ...: where it regains and loses it again at larger friction slopes
  ``q_2 < q_3 < ...`` (the slip Jacobian depends on the commands only through
  ``q = eps (mu_sb - mu_cb) a exp(-a Omega)``; :func:`~..model.stability.stability_thresholds`
  finds every ``q_k`` the map's WOB range can reach);
- ``ML``: the motor's limit, above which it cannot hold the setpoint
  (:func:`~..model.speed_equilibria.motor_limit_wob`);
- ``SAT``: the WOB above which a stuck bit is held by the saturated motor
  (:func:`~..model.speed_equilibria.sticking_wob`, the same at every setpoint);
- ``F2``: the fold of cycles where the stable stick-slip branch ends, going down in WOB;
- ``GR-SL``: the grazing of the unstable cycles beyond it;
- ``TOP``: where the stable stick-slip branch ends going up in WOB (NaN: stable to the top
  of the map).

The region rules (:data:`SPEED_REGION_RULES`) give the attractors at a point; the set
names the region as in torque mode (:data:`.boundary_regions.REGION_NAMES`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import DrillString, ModelParameters, ParameterError, Regime, SIScale
from ..model.parameters import check_finite, check_non_negative
from ..model.speed_equilibria import motor_limit_wob, sticking_wob
from ..model.stability import spectral_abscissa, stability_thresholds
from ..model.top_drive import TopDrive
from .boundary_model import (
    SAMPLE_ABSENT,
    SAMPLE_OK,
    SAMPLE_PARTIAL,
    BoundaryCoverageError,
    Region,
    nearest_crossing,
)
from .boundary_regions import ROTATION, STICK_SLIP, STICKING, region_name
from .provenance import Provenance

FloatArray = NDArray[np.float64]

SPEED_STABILITY_CURVES = ("H", "H2", "H3", "H4", "H5", "H6")
SPEED_CLOSED_FORM_CURVES = (*SPEED_STABILITY_CURVES, "ML", "SAT")
SPEED_STICK_SLIP_CURVES = ("F2", "GR-SL", "TOP")
SPEED_CURVE_NAMES = SPEED_CLOSED_FORM_CURVES + SPEED_STICK_SLIP_CURVES

SPEED_REGION_RULES = {
    ROTATION.value: "eps < ML(Omega) and below H, or between H2 and H3, ... (the held "
    "rotation exists and is stable)",
    STICK_SLIP.value: "F2(Omega) < eps < TOP(Omega) (TOP null: to the top of the map), "
    "linear between setpoint samples",
    STICKING.value: "eps >= SAT = max_torque / mu_sb: the saturated motor holds a stuck bit",
    "regions": "the set of attractors names the region, as for the torque-driven string; "
    "where none of the three exists the map cannot answer (another attractor, outside this "
    "analysis)",
}
"""The rules above as text, recorded in every closed-loop boundary file."""

_SEARCH_POINTS = 2001  # setpoints scanned for the nearest monostable rotation
_BISECTIONS = 48


@dataclass(frozen=True)
class SpeedWindowSamples:
    """The stable stick-slip window ``(F2, TOP)`` in WOB on a setpoint grid, with GR-SL
    and a status per sample (the ``SAMPLE_*`` names of torque mode)."""

    setpoint: FloatArray
    f2: FloatArray  # NaN where not found
    grsl: FloatArray
    top: FloatArray  # NaN: stable up to the top of the map
    status: tuple[str, ...]
    messages: tuple[str, ...]
    method: str

    def window(self, setpoint: float) -> tuple[float, float] | None:
        """``(lower, upper)`` WOB of the stable stick-slip window at ``setpoint`` (upper
        ``inf`` when stable to the top), or None where there is none.

        Linear between samples; where a sample and its neighbour disagree on existence the
        nearer sample decides, its lower end extended along the line through it and its
        other neighbour. Raises :class:`BoundaryCoverageError` outside the samples or
        next to a sample that failed or was not computed.
        """
        grid = self.setpoint
        if not grid[0] <= setpoint <= grid[-1]:
            raise BoundaryCoverageError(
                f"setpoint {setpoint:g} is outside the stick-slip samples "
                f"[{grid[0]:g}, {grid[-1]:g}]"
            )
        hi = int(np.searchsorted(grid, setpoint, side="left"))
        if grid[hi] == setpoint:
            return self._sample_window(hi)
        lo = hi - 1
        for index in (lo, hi):
            self._sample_window(index)  # raises where the sample is unusable
        if self.status[lo] == self.status[hi] == SAMPLE_OK:
            weight = (setpoint - grid[lo]) / (grid[hi] - grid[lo])
            lower = (1.0 - weight) * self.f2[lo] + weight * self.f2[hi]
            tops = self.top[[lo, hi]]
            upper = (
                math.inf if np.isnan(tops).any() else (1.0 - weight) * tops[0] + weight * tops[1]
            )
            return float(lower), float(upper)
        nearer, other = (lo, hi) if setpoint - grid[lo] <= grid[hi] - setpoint else (hi, lo)
        window = self._sample_window(nearer)
        beyond = nearer + (nearer - other)  # the nearer sample's neighbour on its far side
        extendable = self.status[nearer] == SAMPLE_OK and 0 <= beyond < grid.size
        if window is None or not extendable or self.status[beyond] != SAMPLE_OK:
            return window
        # the window ends between the samples: extend the nearer pair's line to here
        slope = (self.f2[nearer] - self.f2[beyond]) / (grid[nearer] - grid[beyond])
        return float(self.f2[nearer] + slope * (setpoint - grid[nearer])), window[1]

    def _sample_window(self, index: int) -> tuple[float, float] | None:
        status = self.status[index]
        if status == SAMPLE_ABSENT:
            return None
        top = self.top[index]
        upper = math.inf if math.isnan(top) else float(top)
        if status == SAMPLE_PARTIAL:  # stable down to the bottom of the map
            return -math.inf, upper
        if status != SAMPLE_OK:
            raise BoundaryCoverageError(
                f"the stick-slip window at setpoint {self.setpoint[index]:g} is {status!r} "
                f"{self.messages[index]}"
            )
        return float(self.f2[index]), upper

    def values(self, name: str) -> FloatArray:
        """The samples of F2, GR-SL or TOP."""
        return {"F2": self.f2, "GR-SL": self.grsl, "TOP": self.top}[name]


@dataclass(frozen=True)
class SpeedMargin:
    """Distance from the commands to one curve (nondimensional).

    ``wob_margin = eps - eps_curve(Omega)`` (positive: above the curve; NaN where the curve
    does not exist at this setpoint). ``speed_margin = Omega - Omega*`` for the crossing of
    the curve with the line of constant ``eps`` nearest to ``Omega`` (NaN if none in range).
    """

    curve: str
    wob_margin: float
    speed_margin: float

    def wob_margin_n(self, scale: SIScale) -> float:
        """``wob_margin`` in N."""
        return scale.wob_to_si(self.wob_margin)

    def speed_margin_rad_s(self, scale: SIScale) -> float:
        """``speed_margin`` in rad/s."""
        return scale.speed_to_si(self.speed_margin)


@dataclass(frozen=True)
class SpeedBoundaries:
    """The closed-loop curves of one string, top drive and controller, and their regions."""

    rig_name: str
    params: ModelParameters
    si_scale: SIScale
    top_drive: TopDrive
    setpoint_range: tuple[float, float]
    eps_range: tuple[float, float]
    stick_slip: SpeedWindowSamples | None
    provenance: Provenance

    @cached_property
    def system(self) -> DrillString:
        """The speed-driven string the curves hold for."""
        return DrillString(self.params, self.top_drive.speed_loop(self.si_scale))

    @property
    def controller(self) -> str:
        """The top drive's controller."""
        return self.top_drive.controller

    @property
    def n_pipes(self) -> int:
        """Number of pipes the curves hold for."""
        return self.params.n_pipes

    @property
    def complete(self) -> bool:
        """Every stick-slip sample computed (``ok``, ``absent``, or ``partial``: stable
        down to the bottom of the map)."""
        return self.stick_slip is not None and all(
            s in (SAMPLE_OK, SAMPLE_ABSENT, SAMPLE_PARTIAL) for s in self.stick_slip.status
        )

    # -- curves --------------------------------------------------------------------------
    def curve_wob(self, name: str, setpoint: float) -> float:
        """``eps`` of curve ``name`` at ``setpoint`` (NaN where it does not exist there)."""
        if name in SPEED_STABILITY_CURVES:
            index = SPEED_STABILITY_CURVES.index(name)
            slopes = self.stability_slopes
            if index >= len(slopes):
                return math.inf if index == 0 else math.nan
            p = self.params
            weakening = p.friction_decay * (p.mu_sb - p.mu_cb)
            return slopes[index] * math.exp(p.friction_decay * setpoint) / weakening
        if name == "ML":
            return motor_limit_wob(self.system, setpoint)
        if name == "SAT":
            return sticking_wob(self.system)
        if name not in SPEED_STICK_SLIP_CURVES:
            raise ParameterError(f"unknown curve {name!r}; expected one of {SPEED_CURVE_NAMES}")
        samples = self._require_stick_slip()
        window = samples.window(setpoint)
        if window is None:
            return math.nan
        if name == "TOP":
            return math.nan if math.isinf(window[1]) else window[1]
        if name == "F2":  # NaN: stable below the bottom of the map
            return window[0] if math.isfinite(window[0]) else math.nan
        values = samples.values(name)
        return float(np.interp(setpoint, samples.setpoint, values))

    @cached_property
    def stability_slopes(self) -> tuple[float, ...]:
        """The friction slopes where the held rotation changes stability, up to the largest
        slope the map reaches (its top WOB at setpoint 0); none without friction weakening."""
        p = self.params
        q_max = self.eps_range[1] * (p.mu_sb - p.mu_cb) * p.friction_decay
        return stability_thresholds(self.system, q_max) if q_max > 0.0 else ()

    @cached_property
    def closed_form_names(self) -> tuple[str, ...]:
        """The closed-form curves of this map: H (always), H2 ... as the map's slopes
        reach them, ML and SAT."""
        count = max(1, len(self.stability_slopes))
        return (*SPEED_STABILITY_CURVES[:count], "ML", "SAT")

    def rotation_stable(self, setpoint: float, eps: float) -> bool:
        """Whether the held rotation at ``(setpoint, eps)`` is stable (the stability changes
        at each of :attr:`stability_slopes`; stable below the first)."""
        q = self.system.friction_slope(setpoint, eps)
        crossed = int(np.searchsorted(self.stability_slopes, q, side="right"))
        return crossed % 2 == (0 if self._stable_without_weakening else 1)

    @cached_property
    def _stable_without_weakening(self) -> bool:
        return spectral_abscissa(self.system, 0.0) < 0.0

    def closed_form(self, name: str, setpoints: ArrayLike) -> FloatArray:
        """A closed-form curve (H, ML or SAT) sampled at ``setpoints``."""
        if name not in SPEED_CLOSED_FORM_CURVES:
            raise ParameterError(f"{name!r} is not one of {SPEED_CLOSED_FORM_CURVES}")
        grid = np.atleast_1d(np.asarray(setpoints, dtype=np.float64))
        return np.array([self.curve_wob(name, float(w)) for w in grid])

    def _require_stick_slip(self) -> SpeedWindowSamples:
        if self.stick_slip is None:
            raise BoundaryCoverageError(
                "these closed-loop boundaries have no stick-slip curves; stick-slip is not "
                "assessed"
            )
        return self.stick_slip

    # -- evaluation ----------------------------------------------------------------------
    def _check_point(self, setpoint: float, eps: float) -> tuple[float, float]:
        setpoint = check_finite("setpoint", setpoint)
        eps = check_non_negative("eps", eps)
        for name, value, (lo, hi) in (
            ("setpoint", setpoint, self.setpoint_range), ("eps", eps, self.eps_range)
        ):
            if not lo <= value <= hi:
                raise BoundaryCoverageError(
                    f"{name} {value:g} is outside the range [{lo:g}, {hi:g}] of the "
                    f"closed-loop boundaries ({self.rig_name}, {self.controller})"
                )
        return setpoint, eps

    def attractors(self, setpoint: float, eps: float) -> frozenset[Regime]:
        """The attractors that coexist at ``(setpoint, eps)`` (:data:`SPEED_REGION_RULES`)."""
        setpoint, eps = self._check_point(setpoint, eps)
        found = set()
        if eps < self.curve_wob("ML", setpoint) and self.rotation_stable(setpoint, eps):
            found.add(ROTATION)
        window = self._require_stick_slip().window(setpoint)
        if window is not None and window[0] < eps < window[1]:
            found.add(STICK_SLIP)
        if eps >= self.curve_wob("SAT", setpoint):
            found.add(STICKING)
        if not found:
            raise BoundaryCoverageError(
                f"no attractor this map knows of at setpoint {setpoint:g}, eps {eps:g}: the "
                "held rotation is unstable and no stable one-stick cycle was found there; "
                "another attractor (a cycle with several stick phases) is outside this "
                "analysis"
            )
        return frozenset(found)

    def region(self, setpoint: float, eps: float) -> Region:
        """Region name and coexisting attractors at ``(setpoint, eps)``."""
        attractors = self.attractors(setpoint, eps)
        return Region(region_name(attractors), attractors)

    def monostable(self, setpoint: float, eps: float) -> bool:
        """Whether constant rotation is the only attractor at ``(setpoint, eps)`` (false
        where the map cannot answer)."""
        try:
            return self.attractors(setpoint, eps) == frozenset({ROTATION})
        except BoundaryCoverageError:
            return False

    def monostable_rotation_wob(self, setpoint: float) -> float | None:
        """The largest WOB (just inside the edge) at or below which only constant rotation
        exists at ``setpoint``; None when there is none in the map."""
        setpoint, _ = self._check_point(setpoint, self.eps_range[0])
        levels = [self.curve_wob(name, setpoint) for name in ("H", "ML", "SAT")]
        window = self._require_stick_slip().window(setpoint)
        if window is not None:
            levels.append(window[0])
        edge = min([*levels, self.eps_range[1]])
        if edge <= self.eps_range[0]:
            return None
        return inner_edge(lambda e: self.monostable(setpoint, e), self.eps_range[0], edge)

    def monostable_rotation_setpoint(self, setpoint: float, eps: float) -> float | None:
        """The setpoint nearest to ``setpoint`` at which only constant rotation exists at
        ``eps`` (just inside the edge of that region); None when there is none in the map."""
        setpoint, eps = self._check_point(setpoint, eps)
        if self.monostable(setpoint, eps):
            return setpoint
        grid, curves = self._scan
        rotation = np.array([self.rotation_stable(float(w), eps) for w in grid])
        good = (
            rotation & (eps < curves["ML"])
            & (eps < curves["SAT"])
            & ~((curves["F2"] < eps) & (eps < np.where(np.isnan(curves["TOP"]), np.inf,
                                                           curves["TOP"])))
        )
        if not good.any():
            return None
        nearest = float(grid[np.flatnonzero(good)[np.argmin(np.abs(grid[good] - setpoint))]])
        return inner_edge(lambda w: self.monostable(w, eps), nearest, setpoint)

    def margins(self, setpoint: float, eps: float) -> tuple[SpeedMargin, ...]:
        """Margins from ``(setpoint, eps)`` to every curve present (:class:`SpeedMargin`)."""
        setpoint, eps = self._check_point(setpoint, eps)
        grid, curves = self._scan
        return tuple(
            SpeedMargin(
                name, eps - self.curve_or_nan(name, setpoint),
                nearest_crossing(grid, values, setpoint, eps),
            )
            for name, values in curves.items()
            if name in self.closed_form_names
            or (name in SPEED_STICK_SLIP_CURVES and self.stick_slip is not None)
        )

    @cached_property
    def _scan(self) -> tuple[FloatArray, dict[str, FloatArray]]:
        """Every curve on a fine setpoint grid (NaN where it does not exist or the
        stick-slip samples cannot answer), for the margins and the monostable edges."""
        grid = np.linspace(*self.setpoint_range, _SEARCH_POINTS)
        curves = {
            name: np.array([self.curve_or_nan(name, float(w)) for w in grid])
            for name in SPEED_CURVE_NAMES
        }
        return grid, curves

    def curve_or_nan(self, name: str, setpoint: float) -> float:
        """The curve's WOB, NaN where the stick-slip samples cannot answer."""
        try:
            value = self.curve_wob(name, setpoint)
        except BoundaryCoverageError:
            return math.nan
        return value if math.isfinite(value) else math.nan


def inner_edge(inside: Callable[[float], bool], good: float, bad: float) -> float:
    """The point nearest to ``bad`` still inside (``inside(good)`` is true), by bisection."""
    if inside(bad):
        return bad
    for _ in range(_BISECTIONS):
        middle = 0.5 * (good + bad)
        if inside(middle):
            good = middle
        else:
            bad = middle
    return good

