"""Two-parameter stability boundaries in the (eps, ups) plane and the regions they bound (Fig. 8).

Curves, each as ``ups`` over ``eps`` for one pipe count ``n``:

- **H** (Hopf) and **F1** (fold of the rotating equilibria), in closed form. At a rotating
  equilibrium the slip Jacobian depends on the operating point only through the friction
  slope ``q = -dT_b/dw = eps (mu_sb - mu_cb) a exp(-a w)`` (eq. (4)); the fold is where
  ``q = zeta_rt + zeta_rb`` and the Hopf point where ``q = q_H(n)``
  (:func:`~drillstring_twin.model.hopf_friction_slope`). Solving ``q(w) = q`` for ``w`` and
  putting ``w`` into the constant-rotation equation of Section 4.1,
  ``(zeta_rt + zeta_rb) w + [mu_cb + (mu_sb - mu_cb) exp(-a w)] eps = ups``, gives
  ``ups = (zeta_rt + zeta_rb) w + mu_cb eps + q / a`` with
  ``w = ln(eps (mu_sb - mu_cb) a / q) / a``, defined for ``eps > q / ((mu_sb - mu_cb) a)``,
  where the curve starts on BEB.
- **BEB** (boundary-equilibrium bifurcation): ``ups = mu_sb eps`` (the sticking
  equilibrium ``x_bs`` exists for ``ups <= mu_sb eps``, eq. (8)).
- **F2** (fold of cycles) and **GR-SL** (grazing-sliding): the ends of the stable
  stick-slip window at fixed ``eps``, from the periodic-orbit machinery
  (:func:`drillstring_twin.analysis.periodic.stick_slip_limits`, issue 4a), sampled on an
  ``eps`` grid.

Attractors at ``(eps, ups)`` with ``ups >= 0`` (forward drilling):

- ``bit_sticking`` while ``ups <= mu_sb eps`` (BEB);
- ``constant_rotation`` while ``ups`` is above the lower end of the stable rotating branch:
  the H curve (the F1 curve instead when ``q_H >= zeta_rt + zeta_rb``), or BEB where that
  curve does not exist (``eps`` so small that every rotating equilibrium is stable);
- ``stick_slip`` while ``ups`` lies strictly between F2 and GR-SL.

The set names the region (:data:`REGION_NAMES`): ``monostable_rotation``,
``bistable_rotation_sticking``, ``tristable``, ``bistable_stick_slip_sticking``,
``monostable_sticking``, and, where the curves allow them, ``bistable_rotation_stick_slip``
and ``monostable_stick_slip``. Margins are nondimensional (``ups`` at fixed ``eps`` and
``eps`` at fixed ``ups``); :class:`Margin` converts them to N m and N with an ``SIScale``.
The file format is in :mod:`drillstring_twin.analysis.boundary_file`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ..model import DrillString, ModelParameters, ParameterError, SIScale, hopf_friction_slope
from ..model.parameters import check_finite, check_non_negative
from ..output import save_figure
from .parallel import Executor, run_tasks

FloatArray = NDArray[np.float64]

ROTATION = "constant_rotation"
STICK_SLIP = "stick_slip"
STICKING = "bit_sticking"
ATTRACTORS = (ROTATION, STICK_SLIP, STICKING)

REGION_NAMES: dict[frozenset[str], str] = {
    frozenset({ROTATION}): "monostable_rotation",
    frozenset({ROTATION, STICKING}): "bistable_rotation_sticking",
    frozenset({ROTATION, STICK_SLIP, STICKING}): "tristable",
    frozenset({STICK_SLIP, STICKING}): "bistable_stick_slip_sticking",
    frozenset({STICKING}): "monostable_sticking",
    frozenset({ROTATION, STICK_SLIP}): "bistable_rotation_stick_slip",
    frozenset({STICK_SLIP}): "monostable_stick_slip",
    frozenset(): "no_attractor",
}

CLOSED_FORM_CURVES = ("H", "F1", "BEB")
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

DEFAULT_CLOSED_FORM_SAMPLES = 251
DEFAULT_STICK_SLIP_SAMPLES = 26
DEFAULT_SEARCH_FRACTIONS = (0.6, 1.2)
"""Bounds of the ``ups`` search for F2 and GR-SL at fixed ``eps``, as fractions of the BEB
torque ``mu_sb eps`` (the paper's windows lie between 0.83 and 1.0 of it)."""

ProgressCallback = Callable[[int, int, str], None]


class BoundaryCoverageError(ValueError):
    """The boundaries cannot answer at this point: outside their ``eps`` range, a curve
    missing from the file, or a stick-slip sample there failed or was not computed."""


class StickSlipUnavailableError(RuntimeError):
    """The periodic-orbit machinery (``analysis.periodic.stick_slip_limits``) is not available."""


# ---------------------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------------------
def total_damping(params: ModelParameters) -> float:
    """``zeta_rt + zeta_rb``: the friction slope ``q`` of the fold F1."""
    return params.zeta_rt + params.zeta_rb


def rotation_branch_torque(params: ModelParameters, eps: ArrayLike, slope: float) -> FloatArray:
    """``ups`` at which the rotating equilibrium has friction slope ``q = slope`` (closed
    form in the module docstring); NaN where no equilibrium with ``w > 0`` has that slope."""
    e = np.asarray(eps, dtype=np.float64)
    a = params.friction_decay
    weakening = (params.mu_sb - params.mu_cb) * a
    out = np.full(e.shape, np.nan)
    if a <= 0.0 or weakening <= 0.0 or slope <= 0.0:
        return out
    exists = e * weakening > slope
    w = np.log(e[exists] * weakening / slope) / a
    out[exists] = total_damping(params) * w + params.mu_cb * e[exists] + slope / a
    return out


def stability_slope(params: ModelParameters, q_hopf: float) -> float:
    """Friction slope below which a rotating equilibrium is stable: ``min(q_H, q_F1)``
    (above ``q_F1`` a real eigenvalue is positive, above ``q_H`` a complex pair)."""
    return min(q_hopf, total_damping(params))


def beb_torque(params: ModelParameters, eps: ArrayLike) -> FloatArray:
    """The BEB line ``ups = mu_sb eps``."""
    return params.mu_sb * np.asarray(eps, dtype=np.float64)


def rotation_threshold(params: ModelParameters, q_hopf: float, eps: ArrayLike) -> FloatArray:
    """Torque above which a stable constant rotation exists at ``eps`` (module docstring)."""
    lower = rotation_branch_torque(params, eps, stability_slope(params, q_hopf))
    return np.where(np.isnan(lower), beb_torque(params, eps), lower)


# ---------------------------------------------------------------------------------------
# Data
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Curve:
    """A sampled curve ``ups(eps)``; ``ups`` is NaN where the curve does not exist."""

    name: str
    eps: FloatArray
    ups: FloatArray
    method: str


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

    def curve(self, name: str) -> Curve:
        """F2 or GR-SL as a :class:`Curve`."""
        values = self.f2 if name == "F2" else self.grsl
        return Curve(name, self.eps, values, self.method)


@dataclass(frozen=True)
class Provenance:
    """How a set of boundaries was produced."""

    command: str
    package_version: str
    created_utc: str
    computation_time_s: dict[str, float]
    executor: str = ""
    interrupted: bool = False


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
    attractors: frozenset[str]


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
        if name == "H":
            return float(rotation_branch_torque(self.params, eps, self.q_hopf))
        if name == "F1":
            return float(rotation_branch_torque(self.params, eps, total_damping(self.params)))
        if name == "BEB":
            return float(beb_torque(self.params, eps))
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

    def attractors(self, eps: float, ups: float) -> frozenset[str]:
        """The attractors that coexist at ``(eps, ups)`` (rules in the module docstring)."""
        eps, ups = self._check_point(eps, ups)
        found = set()
        if ups <= self.params.mu_sb * eps:
            found.add(STICKING)
        if ups > float(rotation_threshold(self.params, self.q_hopf, eps)):
            found.add(ROTATION)
        window = self._require_stick_slip().window(eps)
        if window is not None and window[0] < ups < window[1]:
            found.add(STICK_SLIP)
        return frozenset(found)

    def region(self, eps: float, ups: float) -> Region:
        """Region name and coexisting attractors at ``(eps, ups)``."""
        attractors = self.attractors(eps, ups)
        return Region(REGION_NAMES[attractors], attractors)

    def monostable_rotation_torque(self, eps: float) -> float:
        """Least ``ups`` above which only constant rotation exists at ``eps``."""
        eps, _ = self._check_point(eps, 0.0)
        levels = [
            float(beb_torque(self.params, eps)),
            float(rotation_threshold(self.params, self.q_hopf, eps)),
        ]
        window = self._require_stick_slip().window(eps)
        if window is not None:
            levels.append(window[1])
        return max(levels)

    def margins(self, eps: float, ups: float) -> tuple[Margin, ...]:
        """Margins from ``(eps, ups)`` to every curve present (see :class:`Margin`)."""
        eps, ups = self._check_point(eps, ups)
        found = []
        for name in CLOSED_FORM_CURVES:
            gap = ups - self.curve_torque(name, eps)
            found.append(Margin(name, gap, self._eps_gap(name, eps, ups)))
        if self.stick_slip is not None:
            samples = self.stick_slip
            ends = samples.ends(eps)
            for k, name in enumerate(STICK_SLIP_CURVES):
                values = samples.f2 if name == "F2" else samples.grsl
                ups_margin = math.nan if ends is None else ups - ends[k]
                found.append(
                    Margin(name, ups_margin, _nearest_crossing(samples.eps, values, eps, ups))
                )
        return tuple(found)

    def _eps_gap(self, name: str, eps: float, ups: float) -> float:
        lo, hi = self.eps_range
        if name == "BEB":
            crossing = ups / self.params.mu_sb
            return eps - crossing if lo <= crossing <= hi else math.nan
        grid = np.linspace(lo, hi, 401)
        slope = self.q_hopf if name == "H" else total_damping(self.params)
        values = rotation_branch_torque(self.params, grid, slope)
        rough = _nearest_crossing(grid, values, eps, ups)
        if math.isnan(rough):
            return math.nan
        target = eps - rough
        step = grid[1] - grid[0]
        a, b = max(lo, target - step), min(hi, target + step)
        fa, fb = self.curve_torque(name, a) - ups, self.curve_torque(name, b) - ups
        if np.isfinite(fa) and np.isfinite(fb) and fa * fb < 0.0:
            target = brentq(lambda e: self.curve_torque(name, e) - ups, a, b, xtol=1e-12)
        return eps - target


def _nearest_crossing(grid: FloatArray, values: FloatArray, eps: float, ups: float) -> float:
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


# ---------------------------------------------------------------------------------------
# Computation
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StickSlipTask:
    """A run of consecutive ``eps`` samples of one pipe count: at each, search F2 and GR-SL
    for ``ups`` in ``fractions x mu_sb eps``."""

    params: ModelParameters
    eps: tuple[float, ...]
    fractions: tuple[float, float]

    def bounds(self, eps: float) -> tuple[float, float]:
        """The ``ups`` search interval at ``eps``."""
        beb = self.params.mu_sb * eps
        return self.fractions[0] * beb, self.fractions[1] * beb


@dataclass(frozen=True)
class StickSlipOutcome:
    """Result of one ``eps`` sample."""

    eps: float
    f2: float
    grsl: float
    status: str
    message: str
    seconds: float


def _outcome(task: StickSlipTask, eps: float, limits: Any, seconds: float) -> StickSlipOutcome:
    f2 = math.nan if limits.f2 is None else float(limits.f2)
    grsl = math.nan if limits.grsl is None else float(limits.grsl)
    found = not math.isnan(f2), not math.isnan(grsl)
    if all(found):
        return StickSlipOutcome(eps, f2, grsl, SAMPLE_OK, "", seconds)
    bounds = task.bounds(eps)
    if any(found):
        missing = "GR-SL" if found[0] else "F2"
        message = f"{missing} not found for ups in [{bounds[0]:.6g}, {bounds[1]:.6g}]"
        return StickSlipOutcome(eps, f2, grsl, SAMPLE_PARTIAL, message, seconds)
    message = f"no stick-slip cycle for ups in [{bounds[0]:.6g}, {bounds[1]:.6g}]"
    return StickSlipOutcome(eps, math.nan, math.nan, SAMPLE_ABSENT, message, seconds)


def stick_slip_samples(task: StickSlipTask) -> tuple[list[StickSlipOutcome], bool]:
    """F2 and GR-SL along the task's ``eps`` samples (a task for :func:`~.parallel.run_tasks`).

    Uses :func:`.periodic.stick_slip_limits_path`, which starts each grazing orbit from the
    previous one; if that raises, the samples are computed one by one and each failure is
    recorded with its message. Returns the outcomes and whether it was interrupted (then
    the outcomes cover only the first samples).
    """
    from . import periodic

    system = DrillString(task.params)
    start = time.perf_counter()
    try:
        path = periodic.stick_slip_limits_path(system, "ups", list(task.eps), task.bounds)
    except NotImplementedError as error:
        raise StickSlipUnavailableError(f"analysis.periodic: {error!r}") from error
    except (ArithmeticError, RuntimeError, ValueError, np.linalg.LinAlgError):
        return _one_by_one(task, system)
    each = (time.perf_counter() - start) / max(1, len(path))
    outcomes = [_outcome(task, e, limits, each) for e, limits in zip(task.eps, path, strict=False)]
    return outcomes, len(outcomes) < len(task.eps)


def _one_by_one(task: StickSlipTask, system: DrillString) -> tuple[list[StickSlipOutcome], bool]:
    from . import periodic

    outcomes: list[StickSlipOutcome] = []
    for eps in task.eps:
        start = time.perf_counter()
        try:
            limits = periodic.stick_slip_limits(system, "ups", eps, task.bounds(eps))
        except KeyboardInterrupt:
            return outcomes, True
        except periodic.OrbitError as error:
            outcomes.append(StickSlipOutcome(
                eps, math.nan, math.nan, SAMPLE_ABSENT, str(error), time.perf_counter() - start
            ))
            continue
        except (ArithmeticError, RuntimeError, ValueError, np.linalg.LinAlgError) as error:
            outcomes.append(StickSlipOutcome(
                eps, math.nan, math.nan, SAMPLE_FAILED, f"{type(error).__name__}: {error}",
                time.perf_counter() - start,
            ))
            continue
        outcomes.append(_outcome(task, eps, limits, time.perf_counter() - start))
    return outcomes, False


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("drillstring_twin")
    except PackageNotFoundError:
        return "unknown"


def _utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _check_range(eps_range: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (check_non_negative("eps range", float(e)) for e in eps_range)
    if not lo < hi:
        raise ParameterError(f"the eps range must be increasing, got {eps_range}")
    return lo, hi


def closed_form_curves(
    params: ModelParameters, q_hopf: float, eps: FloatArray
) -> dict[str, Curve]:
    """H, F1 and BEB sampled at ``eps``."""
    return {
        "H": Curve(
            "H", eps, rotation_branch_torque(params, eps, q_hopf),
            f"closed form, friction slope q_H = {q_hopf:.12g}",
        ),
        "F1": Curve(
            "F1", eps, rotation_branch_torque(params, eps, total_damping(params)),
            "closed form, friction slope q = zeta_rt + zeta_rb",
        ),
        "BEB": Curve("BEB", eps, beb_torque(params, eps), "ups = mu_sb eps"),
    }


@dataclass(frozen=True)
class BoundaryOptions:
    """Sampling and search settings of :func:`compute_boundaries_for_pipes`."""

    closed_form_samples: int = DEFAULT_CLOSED_FORM_SAMPLES
    stick_slip_samples: int = DEFAULT_STICK_SLIP_SAMPLES
    with_stick_slip: bool = True
    search_fractions: tuple[float, float] = DEFAULT_SEARCH_FRACTIONS
    samples_per_task: int = 7  # consecutive eps samples continued from each other in one task

    def __post_init__(self) -> None:
        for name, least in (
            ("closed_form_samples", 2), ("stick_slip_samples", 2), ("samples_per_task", 1)
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"{name} must be an integer >= {least}, got {value!r}")
        low, high = (check_non_negative("search fraction", f) for f in self.search_fractions)
        if not 0.0 < low < high:
            raise ParameterError(
                f"search fractions must satisfy 0 < a < b, got {self.search_fractions}"
            )


def compute_boundaries_for_pipes(
    params: ModelParameters,
    pipe_counts: Sequence[int],
    eps_range: tuple[float, float],
    options: BoundaryOptions | None = None,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
    command: str = "",
) -> dict[int, Boundaries]:
    """The curves for every pipe count in ``pipe_counts``, over ``eps_range``.

    The stick-slip samples of all pipe counts are independent tasks run by ``executor``
    (every local core by default, or a Dask cluster). A ``KeyboardInterrupt`` stops the
    computation but keeps every sample already computed: the remaining ones get status
    ``not_computed`` and the provenance says ``interrupted``. Without the periodic-orbit
    machinery (or with ``with_stick_slip=False``) F2 and GR-SL are left out and listed as
    missing.
    """
    settings = options or BoundaryOptions()
    lo, hi = _check_range(eps_range)
    plan = executor or Executor()
    low_fraction, high_fraction = settings.search_fractions
    counts = sorted(set(pipe_counts))
    if not counts:
        raise ParameterError("give at least one pipe count")
    family = {n: params.with_pipes(n) for n in counts}
    where = f"{plan.describe()}; load average {os.getloadavg()[0]:.2f} at the start"
    started = time.perf_counter()
    q_hopf: dict[int, float] = {}
    closed: dict[int, dict[str, Curve]] = {}
    dense = np.linspace(lo, hi, settings.closed_form_samples)
    for n, member in family.items():
        q_hopf[n] = hopf_friction_slope(DrillString(member))
        closed[n] = closed_form_curves(member, q_hopf[n], dense)
    closed_seconds = time.perf_counter() - started

    grid = np.linspace(lo, hi, settings.stick_slip_samples)
    size = settings.samples_per_task
    tasks = [
        StickSlipTask(
            member, tuple(float(e) for e in grid[i : i + size]), (low_fraction, high_fraction)
        )
        for member in family.values()
        for i in range(0, grid.size, size)
    ]
    outcomes: dict[tuple[int, float], StickSlipOutcome] = {}
    interrupted = False
    available = settings.with_stick_slip
    stick_started = time.perf_counter()
    if available:
        try:
            for index, (rows, stopped) in run_tasks(stick_slip_samples, tasks, plan):
                task = tasks[index]
                for row in rows:
                    outcomes[task.params.n_pipes, row.eps] = row
                    if progress is not None:
                        progress(
                            len(outcomes), len(family) * grid.size,
                            f"n = {task.params.n_pipes}, eps = {row.eps:g}: {row.status}"
                            f" ({row.seconds:.1f} s)",
                        )
                if stopped:
                    raise KeyboardInterrupt
        except StickSlipUnavailableError as error:
            available = False
            if progress is not None:
                progress(0, len(family) * grid.size, f"F2/GR-SL not computed: {error}")
        except KeyboardInterrupt:
            interrupted = True
    stick_seconds = time.perf_counter() - stick_started

    results = {}
    for n, member in family.items():
        samples = None
        cpu_seconds = 0.0
        if available:
            found = [outcomes.get((n, float(e))) for e in grid]
            cpu_seconds = sum(r.seconds for r in found if r is not None)
            samples = StickSlipSamples(
                grid.copy(),
                np.array([r.f2 if r else math.nan for r in found]),
                np.array([r.grsl if r else math.nan for r in found]),
                tuple(r.status if r else SAMPLE_NOT_COMPUTED for r in found),
                tuple(r.message if r else "" for r in found),
                "analysis.periodic.stick_slip_limits_path(system, 'ups', eps samples, bounds),"
                f" bounds = ({low_fraction:g}, {high_fraction:g}) x mu_sb eps",
            )
        timing = {
            "closed_form_curves": closed_seconds / len(family),
            "stick_slip_samples_summed": cpu_seconds,
            "stick_slip_wall_all_pipe_counts": stick_seconds if available else 0.0,
            "total_wall_all_pipe_counts": time.perf_counter() - started,
        }
        results[n] = Boundaries(
            member, (lo, hi), q_hopf[n], closed[n], samples, SIScale(),
            Provenance(command, _package_version(), _utc_now(), timing, where, interrupted),
            search_fractions=(low_fraction, high_fraction),
        )
    return results


def compute_boundaries(
    params: ModelParameters,
    eps_range: tuple[float, float],
    options: BoundaryOptions | None = None,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
    command: str = "",
) -> Boundaries:
    """The curves for ``params.n_pipes`` (see :func:`compute_boundaries_for_pipes`)."""
    found = compute_boundaries_for_pipes(
        params, [params.n_pipes], eps_range, options, executor, progress, command
    )
    return found[params.n_pipes]


# ---------------------------------------------------------------------------------------
# Interpolation between pipe counts
# ---------------------------------------------------------------------------------------
INTERPOLATION_VARIABLE = "1/n"


def _weight(n: int, n_lo: int, n_hi: int) -> float:
    """Weight of the upper file, linear in ``1/n``."""
    return (1.0 / n - 1.0 / n_lo) / (1.0 / n_hi - 1.0 / n_lo)


def _interpolated_samples(
    low: Boundaries, high: Boundaries, n: int, eps_range: tuple[float, float]
) -> StickSlipSamples | None:
    if low.stick_slip is None or high.stick_slip is None:
        return None
    weight = _weight(n, low.n_pipes, high.n_pipes)
    base = low.stick_slip
    keep = (base.eps >= eps_range[0]) & (base.eps <= eps_range[1])
    grid = base.eps[keep]
    f2, grsl, status, messages = [], [], [], []
    for e in grid:
        windows = []
        for source in (low, high):
            try:
                ends = (source.curve_torque("F2", e), source.curve_torque("GR-SL", e))
                windows.append(("ok", *ends))
            except BoundaryCoverageError as error:
                windows.append((str(error), math.nan, math.nan))
        reasons = [w[0] for w in windows if w[0] != "ok"]
        values = np.array([[w[1], w[2]] for w in windows])
        if reasons:
            status.append(SAMPLE_UNCERTAIN)
            messages.append("; ".join(reasons))
            f2.append(math.nan)
            grsl.append(math.nan)
        elif np.all(np.isnan(values)):
            status.append(SAMPLE_ABSENT)
            messages.append("absent in both files")
            f2.append(math.nan)
            grsl.append(math.nan)
        elif np.any(np.isnan(values)):
            status.append(SAMPLE_UNCERTAIN)
            messages.append(f"stick-slip exists for only one of n = {low.n_pipes}, {high.n_pipes}")
            f2.append(math.nan)
            grsl.append(math.nan)
        else:
            mixed = (1.0 - weight) * values[0] + weight * values[1]
            status.append(SAMPLE_OK)
            messages.append("")
            f2.append(float(mixed[0]))
            grsl.append(float(mixed[1]))
    return StickSlipSamples(
        grid, np.array(f2), np.array(grsl), tuple(status), tuple(messages),
        f"interpolated linearly in {INTERPOLATION_VARIABLE} between n = {low.n_pipes} and "
        f"n = {high.n_pipes}",
    )


def _interpolate_pair(low: Boundaries, high: Boundaries, n: int) -> Boundaries:
    eps_range = (max(low.eps_range[0], high.eps_range[0]), min(low.eps_range[1], high.eps_range[1]))
    if not eps_range[0] < eps_range[1]:
        raise BoundaryCoverageError(
            f"the files for n = {low.n_pipes} and n = {high.n_pipes} share no eps range"
        )
    params = low.params.with_pipes(n)
    q_hopf = hopf_friction_slope(DrillString(params))
    dense = np.linspace(*eps_range, DEFAULT_CLOSED_FORM_SAMPLES)
    return Boundaries(
        params, eps_range, q_hopf, closed_form_curves(params, q_hopf, dense),
        _interpolated_samples(low, high, n, eps_range), low.si_scale,
        Provenance(
            f"interpolate_boundaries(n = {n}) from n = {low.n_pipes}, {high.n_pipes}",
            _package_version(), _utc_now(), {},
        ),
        Interpolation((low.n_pipes, high.n_pipes), INTERPOLATION_VARIABLE, None, ""),
        low.search_fractions,
    )


def interpolation_error(estimate: Boundaries, direct: Boundaries) -> float:
    """Largest ``|ups|`` difference of F2 and GR-SL between two sets of boundaries for the
    same pipe count, over the samples of ``direct`` where both know the stick-slip window
    (NaN if there are none)."""
    if direct.stick_slip is None or estimate.stick_slip is None:
        return math.nan
    worst = math.nan
    for e in direct.stick_slip.eps:
        if not estimate.eps_range[0] <= e <= estimate.eps_range[1]:
            continue
        for name in STICK_SLIP_CURVES:
            try:
                gap = abs(estimate.curve_torque(name, e) - direct.curve_torque(name, e))
            except BoundaryCoverageError:
                continue
            if np.isfinite(gap):
                worst = gap if math.isnan(worst) else max(worst, gap)
    return worst


def interpolate_boundaries(
    sources: Iterable[Boundaries | str | Path], n: int
) -> Boundaries:
    """Boundaries for ``n`` pipes from files computed for other pipe counts.

    H, F1 and BEB are computed exactly for ``n``; F2 and GR-SL are interpolated linearly in
    ``1/n`` between the two files that bracket ``n``. The error bound (in ``ups``) is the
    largest of the spread between the two bracketing files and the leave-one-out errors:
    each bracketing file with neighbours on both sides interpolated from them and compared
    with itself. It is an estimate measured on the files, not a proof (below n = 5 the
    curves are not monotone in ``n``: n = 3 lies outside the n = 2 and n = 5 curves). A
    file for ``n`` itself is returned as it is. No extrapolation.
    """
    from .boundary_file import read_boundaries

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"the pipe count must be an integer >= 1, got {n!r}")
    loaded = [s if isinstance(s, Boundaries) else read_boundaries(s) for s in sources]
    if not loaded:
        raise ParameterError("give at least one boundary file")
    reference = loaded[0].params
    for other in loaded[1:]:
        if replace(other.params, n_pipes=reference.n_pipes) != reference:
            raise ParameterError(
                f"the files for n = {reference.n_pipes} and n = {other.n_pipes} were computed "
                "with different model parameters"
            )
    by_pipes = {b.n_pipes: b for b in loaded}
    if n in by_pipes:
        return by_pipes[n]
    counts = sorted(by_pipes)
    if not counts[0] < n < counts[-1]:
        raise BoundaryCoverageError(
            f"n = {n} is outside the pipe counts of the files {counts} (no extrapolation)"
        )
    k = int(np.searchsorted(counts, n))
    n_lo, n_hi = counts[k - 1], counts[k]
    result = _interpolate_pair(by_pipes[n_lo], by_pipes[n_hi], n)
    spread = interpolation_error(by_pipes[n_lo], by_pipes[n_hi])
    errors = [f"spread between n = {n_lo} and {n_hi}: {spread:.4g}"]
    worst = spread
    for j in (k - 1, k):
        if 0 < j < len(counts) - 1:
            left, middle, right = (by_pipes[counts[i]] for i in (j - 1, j, j + 1))
            gap = interpolation_error(_interpolate_pair(left, right, middle.n_pipes), middle)
            errors.append(f"n = {middle.n_pipes} from {left.n_pipes}, {right.n_pipes}: {gap:.4g}")
            if np.isfinite(gap):
                worst = gap if math.isnan(worst) else max(worst, gap)
    note = "largest of: " + "; ".join(errors)
    info = Interpolation(
        (n_lo, n_hi), INTERPOLATION_VARIABLE, None if math.isnan(worst) else worst, note
    )
    return replace(result, interpolation=info)


# ---------------------------------------------------------------------------------------
# Picture
# ---------------------------------------------------------------------------------------
REGION_COLOURS = {
    "monostable_rotation": "#ffffff",
    "bistable_rotation_sticking": "#fff3a0",
    "tristable": "#c8c8c8",
    "bistable_stick_slip_sticking": "#f7c9a6",
    "monostable_sticking": "#cfe8cf",
    "bistable_rotation_stick_slip": "#c9dcf5",
    "monostable_stick_slip": "#f2a7a7",
    "no_attractor": "#000000",
    "unknown": "#ededed",
}
CURVE_STYLES = {  # (colour, line style), the colours of Fig. 8
    "H": ("tab:blue", "-"),
    "GR-SL": ("tab:red", "-"),
    "F2": ("black", "-"),
    "BEB": ("tab:green", "-"),
    "F1": ("grey", "--"),
}


def region_grid(
    boundaries: Boundaries, eps: FloatArray, ups: FloatArray
) -> NDArray[np.int64]:
    """Region codes (indices into ``REGION_COLOURS``) on the grid ``ups x eps``; without
    F2/GR-SL the stick-slip attractor is left out (not assessed)."""
    names = list(REGION_COLOURS)
    codes = np.full((ups.size, eps.size), names.index("unknown"), dtype=np.int64)
    for j, e in enumerate(eps):
        sticking = ups <= boundaries.params.mu_sb * e
        rotation = ups > float(rotation_threshold(boundaries.params, boundaries.q_hopf, e))
        window = None
        if boundaries.stick_slip is not None:
            try:
                window = boundaries.stick_slip.window(float(e))
            except BoundaryCoverageError:
                continue
        cycling = np.zeros(ups.size, dtype=bool)
        if window is not None:
            cycling = (ups > window[0]) & (ups < window[1])
        for i in range(ups.size):
            found = {
                label
                for label, present in (
                    (ROTATION, rotation[i]), (STICK_SLIP, cycling[i]), (STICKING, sticking[i])
                )
                if present
            }
            codes[i, j] = names.index(REGION_NAMES[frozenset(found)])
    return codes


def plot_boundaries(
    boundaries: Boundaries,
    path: str | Path,
    marks: Sequence[tuple[float, float]] = (),
    ups_range: tuple[float, float] | None = None,
) -> Path:
    """Fig. 8-style picture: the curves over ``eps`` with the regions shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    lo, hi = boundaries.eps_range
    curves = boundaries.curves()
    if ups_range is None:
        values = np.concatenate([c.ups[np.isfinite(c.ups)] for c in curves.values()])
        ups_range = (0.9 * float(values.min()), 1.05 * float(values.max()))
    eps = np.linspace(lo, hi, 300)
    ups = np.linspace(*ups_range, 300)
    codes = region_grid(boundaries, eps, ups)
    names = list(REGION_COLOURS)
    figure, axes = plt.subplots(figsize=(7.5, 5.5))
    axes.imshow(
        codes, origin="lower", aspect="auto", interpolation="nearest",
        cmap=ListedColormap([REGION_COLOURS[name] for name in names]),
        vmin=0, vmax=len(names) - 1, extent=(lo, hi, ups_range[0], ups_range[1]),
    )
    for name, curve in curves.items():
        colour, style = CURVE_STYLES[name]
        axes.plot(curve.eps, curve.ups, label=name, linewidth=1.6, color=colour, linestyle=style)
    for k, (e, u) in enumerate(marks, start=1):
        axes.plot(e, u, "k*", markersize=10)
        axes.annotate(f"P{k}", (e, u), textcoords="offset points", xytext=(5, 5))
    shown = sorted(set(codes.ravel().tolist()))
    legend = [Patch(facecolor=REGION_COLOURS[names[c]], edgecolor="grey", label=names[c])
              for c in shown]
    handles, _ = axes.get_legend_handles_labels()
    axes.legend(handles=handles + legend, loc="upper left", fontsize=7)
    axes.set_xlim(lo, hi)
    axes.set_ylim(*ups_range)
    axes.set_xlabel(r"weight on bit $\varepsilon$ (nondimensional)")
    axes.set_ylabel(r"surface torque $\upsilon$ (nondimensional)")
    missing = boundaries.missing_curves
    note = f" (stick-slip not assessed: {', '.join(missing)} missing)" if missing else ""
    axes.set_title(f"Stability boundaries, n = {boundaries.n_pipes}{note}")
    return save_figure(figure, path)
