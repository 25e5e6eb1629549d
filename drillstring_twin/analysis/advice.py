"""The multistability advice: where an operating point stands and what to change (no ROS).

Given the stability boundaries of the twin's pipe count (:mod:`.boundaries`, Fig. 8) and a
command in SI units (surface torque in N m, weight on bit in N), :func:`assess` reports

- the region and the set of coexisting attractors (:meth:`Boundaries.region`);
- the signed margins to each boundary curve: ``torque_nm = T - T_curve(W)`` (positive:
  above the curve) and ``wob_n = W - W_curve(T)`` for the crossing of the curve with the
  line of constant torque nearest to ``W`` (positive: right of it); NaN where the curve
  does not exist there;
- the margin to the monostable constant-rotation region: ``T - T_mono(W)`` in N m and
  ``W_mono(T) - W`` in N, with ``T_mono`` from :meth:`Boundaries.monostable_rotation_torque`;
- a recommended command that reaches monostable rotation with the configured margins at
  the least change (:func:`recommend`);
- a status level: OK in monostable rotation, WARN in a multistable region, ERROR when
  stick-slip or bit sticking is observed, when constant rotation is not among the
  attractors (only sticking and/or stick-slip possible), when the command was rejected,
  when a boundary file is unusable, or when the point cannot be assessed.

:class:`BoundaryLibrary` loads the boundary files of one model (a file or a directory),
refuses those computed for other model parameters, and interpolates between pipe counts
(:func:`.boundaries.interpolate_boundaries`) with the leave-one-out error bound.

:func:`advise` is what the advisor node calls: it adds what is known about the twin
(:mod:`.twin_inputs`: whether it runs the advice's model parameters, whether its pipe
count can be trusted) to :func:`assess`. :func:`auto_apply_step` is one rate-limited
step of ``auto_apply``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import IntEnum, StrEnum
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..model import ModelParameters, ParameterError, Regime, SIScale
from ..model.parameters import check_non_negative, command_refusal
from .boundaries import (
    ATTRACTORS,
    ROTATION,
    Boundaries,
    BoundaryCoverageError,
    interpolate_boundaries,
)
from .boundary_file import BoundaryFileError, read_boundaries
from .family_bands import FamilyPresence
from .twin_inputs import ModelCheck, PipeCountTracker, check_twin_model, model_values

FloatArray = NDArray[np.float64]

BOUNDARY_FILE_PATTERN = "*.json"
BAD_REGIMES = (Regime.STICK_SLIP.value, Regime.BIT_STICKING.value)
UNKNOWN = "unknown"
TORQUE_RESOLUTION_NM = 1e-3
"""A torque shortfall below this is no reason to change the command (hold)."""


class Level(IntEnum):
    """Status levels, with the values of ``diagnostic_msgs/DiagnosticStatus``."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3  # nothing to assess yet (no pipe count known)


class Action(StrEnum):
    """What the recommendation changes."""

    HOLD = "hold"  # already monostable with the margins
    RAISE_TORQUE = "raise_torque"  # same WOB, more surface torque
    RAISE_TORQUE_LOWER_WOB = "raise_torque_lower_wob"  # the torque limit forces a lower WOB


class AdviceError(ValueError):
    """The advice cannot be given: no usable boundaries, or a point they do not cover."""


# ---------------------------------------------------------------------------------------
# Settings and commands
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AdviceSettings:
    """Margins of the recommendation and the command limits (SI units)."""

    margin_torque_nm: float = 100.0
    margin_wob_n: float = 1000.0
    min_surface_torque_nm: float = 0.0
    max_surface_torque_nm: float = 20000.0
    min_wob_n: float = 0.0
    max_wob_n: float = 150000.0

    def __post_init__(self) -> None:
        check_non_negative("margin_torque_nm", self.margin_torque_nm)
        check_non_negative("margin_wob_n", self.margin_wob_n)
        check_non_negative("min_wob_n", self.min_wob_n)
        for low, high in (
            ("min_surface_torque_nm", "max_surface_torque_nm"), ("min_wob_n", "max_wob_n")
        ):
            a, b = getattr(self, low), getattr(self, high)
            if not (math.isfinite(a) and math.isfinite(b) and a <= b):
                raise ParameterError(f"{low} ({a:g}) must be finite and not exceed {high} ({b:g})")

    def command_refusal(self, surface_torque_nm: float, wob_n: float) -> str | None:
        """Why a command is absurd (not finite, negative WOB, outside the limits), or None."""
        checks = (
            ("surface torque", surface_torque_nm, "N m", self.min_surface_torque_nm,
             self.max_surface_torque_nm),
            ("WOB", wob_n, "N", self.min_wob_n, self.max_wob_n),
        )
        for what, value, unit, low, high in checks:
            refusal = command_refusal(what, value, unit, low, high, non_negative=what == "WOB")
            if refusal is not None:
                return refusal
        return None


@dataclass(frozen=True)
class Command:
    """Surface torque (N m) and weight on bit (N)."""

    surface_torque_nm: float
    wob_n: float


def rate_limited(current: Command, target: Command, torque_step_nm: float, wob_step_n: float) -> (
    Command
):
    """``current`` moved towards ``target`` by at most the given steps on each axis."""
    check_non_negative("torque step", torque_step_nm)
    check_non_negative("WOB step", wob_step_n)

    def towards(value: float, goal: float, step: float) -> float:
        return goal if abs(goal - value) <= step else value + math.copysign(step, goal - value)

    return Command(
        towards(current.surface_torque_nm, target.surface_torque_nm, torque_step_nm),
        towards(current.wob_n, target.wob_n, wob_step_n),
    )


# ---------------------------------------------------------------------------------------
# Boundary files by pipe count
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Selection:
    """The boundaries used for one pipe count and where they come from."""

    boundaries: Boundaries
    source: str
    error_bound_ups: float | None  # interpolation error bound (None: exact, or not estimated)
    note: str = ""

    @property
    def interpolated(self) -> bool:
        """Whether the curves were interpolated between pipe counts."""
        return self.boundaries.interpolation is not None


class BoundaryLibrary:
    """The boundary files at ``path`` (a file, or every ``*.json`` of a directory), each
    checked against ``params`` (all fields but the pipe count); see the module docstring.

    ``problems`` lists every file that could not be used, with the reason.
    """

    def __init__(self, path: str | Path, params: ModelParameters) -> None:
        self.path = Path(path)
        self.params = params
        self.problems: list[str] = []
        self.by_pipes: dict[int, Boundaries] = {}
        self.files: dict[int, Path] = {}
        self._selected: dict[int, Selection] = {}
        if self.path.is_dir():
            paths = sorted(self.path.glob(BOUNDARY_FILE_PATTERN))
            if not paths:
                self.problems.append(f"boundary directory {self.path}: no {BOUNDARY_FILE_PATTERN}")
        elif self.path.exists():
            paths = [self.path]
        else:
            paths = []
            self.problems.append(f"boundary path {self.path} does not exist")
        for file in paths:
            try:
                found = read_boundaries(file, params, match_pipes=False)
            except BoundaryFileError as error:
                if error.field != "drive_mode" or not self.path.is_dir():
                    self.problems.append(str(error))  # (a directory's speed maps are skipped)
                continue
            if found.n_pipes in self.by_pipes:
                self.problems.append(
                    f"boundary file {file}: a second file for n = {found.n_pipes} "
                    f"(after {self.files[found.n_pipes]}); ignored"
                )
                continue
            self.by_pipes[found.n_pipes] = found
            self.files[found.n_pipes] = file

    @property
    def pipe_counts(self) -> list[int]:
        """Pipe counts with a usable file."""
        return sorted(self.by_pipes)

    def select(self, n_pipes: int) -> Selection:
        """The boundaries for ``n_pipes``: its own file, else interpolated (cached)."""
        if n_pipes in self._selected:
            return self._selected[n_pipes]
        if not self.by_pipes:
            raise AdviceError(
                f"no usable boundary file at {self.path}"
                + (f": {'; '.join(self.problems)}" if self.problems else "")
            )
        if n_pipes in self.by_pipes:
            selection = Selection(self.by_pipes[n_pipes], str(self.files[n_pipes]), None)
        else:
            try:
                found = interpolate_boundaries(list(self.by_pipes.values()), n_pipes)
            except (BoundaryCoverageError, ParameterError) as error:
                raise AdviceError(
                    f"no boundaries for n = {n_pipes}: {error} (files at {self.path})"
                ) from error
            info = found.interpolation
            assert info is not None
            low, high = info.from_pipes
            selection = Selection(
                found,
                f"interpolated in {info.variable} between n = {low} ({self.files[low]}) and "
                f"n = {high} ({self.files[high]})",
                info.error_bound_ups,
                info.error_bound_note,
            )
        self._selected[n_pipes] = selection
        return selection


# ---------------------------------------------------------------------------------------
# Margins and recommendation
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CurveMargin:
    """Signed distance to one boundary curve in SI (module docstring); NaN if none."""

    curve: str
    torque_nm: float
    wob_n: float


@dataclass(frozen=True)
class Recommendation:
    """A command in monostable rotation, the change it asks for and the margins it keeps."""

    command: Command
    action: Action
    torque_change_nm: float
    wob_change_n: float
    torque_margin_nm: float  # T - T_mono(W) at the recommended command
    wob_margin_n: float  # W_mono(T) - W at the recommended command (NaN: beyond the range)


def curve_margins(
    boundaries: Boundaries, scale: SIScale, eps: float, ups: float
) -> tuple[CurveMargin, ...]:
    """Margins to every curve of ``boundaries`` at the nondimensional point, in SI."""
    return tuple(
        CurveMargin(m.curve, m.torque_margin_nm(scale), m.wob_margin_n(scale))
        for m in boundaries.margins(eps, ups)
    )


def _monostable_wob(boundaries: Boundaries, ups: float) -> float:
    """Largest ``eps`` in range with ``T_mono(eps) <= ups`` (NaN: none, or the whole range)."""
    lo, hi = boundaries.eps_range

    def gap(e: float) -> float:
        return boundaries.monostable_rotation_torque(e) - ups

    try:
        at_lo, at_hi = gap(lo), gap(hi)
        if at_lo > 0.0 or at_hi <= 0.0:
            return math.nan
        return float(brentq(gap, lo, hi, xtol=1e-6))
    except BoundaryCoverageError:
        return math.nan


def recommend(
    boundaries: Boundaries,
    scale: SIScale,
    settings: AdviceSettings,
    command: Command,
    error_bound_ups: float = 0.0,
) -> Recommendation:
    """The least change of ``command`` that reaches monostable constant rotation.

    Required torque at WOB ``W``: ``T_req(W) = max(T_mono(W) + m_T, T_mono(W + m_W)) + e``
    (``m_T``, ``m_W``: the configured margins, so that both the torque and the WOB margin
    hold; ``W + m_W`` is capped at the end of the boundaries' range; ``e``: the
    interpolation error bound). At the monostable region's boundary ``T_mono`` rises with
    ``W``, and above it only rotation exists, so:

    - ``T >= T_req(W)`` (to within :data:`TORQUE_RESOLUTION_NM`): hold;
    - ``T_req(W) <= T_max``: raise the torque to ``T_req(W)``, keep the WOB;
    - else (the torque limit forces it): torque ``T_max`` and the largest WOB ``W' < W``
      with ``T_req(W') <= T_max`` (the least WOB reduction).

    Raises :class:`AdviceError` when no command within the limits qualifies.
    """
    eps = scale.wob_from_si(command.wob_n)
    ups = scale.torque_from_si(command.surface_torque_nm)
    margin_ups = scale.torque_from_si(settings.margin_torque_nm)
    margin_eps = scale.wob_from_si(settings.margin_wob_n)
    lo, hi = boundaries.eps_range

    def required(e: float) -> float:
        mono = boundaries.monostable_rotation_torque
        return max(mono(e) + margin_ups, mono(min(e + margin_eps, hi))) + error_bound_ups

    def result(target_ups: float, target_eps: float, action: Action, torque_nm: float,
               wob_n: float) -> Recommendation:
        mono_wob = _monostable_wob(boundaries, target_ups)
        return Recommendation(
            Command(torque_nm, wob_n), action, torque_nm - command.surface_torque_nm,
            wob_n - command.wob_n,
            scale.torque_to_si(target_ups - boundaries.monostable_rotation_torque(target_eps)),
            scale.wob_to_si(mono_wob - target_eps) if math.isfinite(mono_wob) else math.nan,
        )

    try:
        needed = required(eps)
        if ups >= needed - scale.torque_from_si(TORQUE_RESOLUTION_NM):
            return result(ups, eps, Action.HOLD, command.surface_torque_nm, command.wob_n)
        max_ups = scale.torque_from_si(settings.max_surface_torque_nm)
        if needed <= max_ups:
            return result(needed, eps, Action.RAISE_TORQUE, scale.torque_to_si(needed),
                          command.wob_n)
        floor = max(lo, scale.wob_from_si(settings.min_wob_n))
        if floor >= eps or required(floor) > max_ups:
            raise AdviceError(
                f"no command within the limits reaches monostable rotation with the margins: "
                f"at most {settings.max_surface_torque_nm:g} N m, and at the least WOB "
                f"{scale.wob_to_si(floor):.6g} N it needs "
                f"{scale.torque_to_si(required(floor)):.6g} N m"
            )
        lowered = float(brentq(lambda e: required(e) - max_ups, floor, eps, xtol=1e-6))
        while required(lowered) > max_ups and lowered > floor:
            lowered = max(floor, lowered - 1e-6)
        return result(max_ups, lowered, Action.RAISE_TORQUE_LOWER_WOB,
                      settings.max_surface_torque_nm, scale.wob_to_si(lowered))
    except BoundaryCoverageError as error:
        raise AdviceError(f"cannot recommend a command: {error}") from error


# ---------------------------------------------------------------------------------------
# The advice
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Advice:
    """One assessment (see :func:`assess`); :meth:`key_values` is the advisory's content."""

    level: Level
    message: str
    command: Command
    observed_regime: str
    n_pipes: int | None
    region: str = UNKNOWN
    attractors: tuple[str, ...] = ()
    margins: tuple[CurveMargin, ...] = ()
    monostable_torque_nm: float = math.nan
    monostable_margin_nm: float = math.nan
    monostable_margin_n: float = math.nan
    recommendation: Recommendation | None = None
    source: str = ""
    interpolated: bool = False
    error_bound_nm: float | None = None
    interpolation_note: str = ""
    problems: tuple[str, ...] = field(default_factory=tuple)
    families: tuple[FamilyPresence, ...] | None = None  # None: not computed for the file
    time_unit_s: float = math.nan  # seconds per nondimensional time unit (the periods)

    def key_values(self) -> dict[str, str]:
        """The advisory's keys and values as text (floats to 9 significant digits)."""
        rec = self.recommendation
        values: dict[str, object] = {
            "region": self.region,
            "coexisting_attractors": ",".join(self.attractors),
            "stick_slip_families": _family_indices(self.families),
            "stick_slip_period_s": _family_periods(self.families, self.time_unit_s),
            "observed_regime": self.observed_regime,
            "n_pipes": "unknown" if self.n_pipes is None else self.n_pipes,
            "surface_torque_nm": self.command.surface_torque_nm,
            "wob_n": self.command.wob_n,
            "monostable_rotation_torque_nm": self.monostable_torque_nm,
            "monostable_margin_nm": self.monostable_margin_nm,
            "monostable_margin_n": self.monostable_margin_n,
        }
        for margin in self.margins:
            values[f"margin_{margin.curve}_nm"] = margin.torque_nm
            values[f"margin_{margin.curve}_n"] = margin.wob_n
        nearest = self.nearest_boundary()
        values["nearest_boundary"] = nearest.curve if nearest is not None else "none"
        values.update({
            "recommendation": rec.action.value if rec is not None else "none",
            "recommended_surface_torque_nm": rec.command.surface_torque_nm if rec else math.nan,
            "recommended_wob_n": rec.command.wob_n if rec else math.nan,
            "recommended_torque_change_nm": rec.torque_change_nm if rec else math.nan,
            "recommended_wob_change_n": rec.wob_change_n if rec else math.nan,
            "recommended_margin_nm": rec.torque_margin_nm if rec else math.nan,
            "recommended_margin_n": rec.wob_margin_n if rec else math.nan,
            "boundaries": self.source,
            "interpolated": "true" if self.interpolated else "false",
            "interpolation_error_bound_nm": (
                "not estimated" if self.interpolated and self.error_bound_nm is None
                else (self.error_bound_nm if self.error_bound_nm is not None else 0.0)
            ),
            "interpolation_note": self.interpolation_note,
            "problems": "; ".join(self.problems),
        })
        return {key: f"{v:.9g}" if isinstance(v, float) else str(v) for key, v in values.items()}

    def nearest_boundary(self) -> CurveMargin | None:
        """The curve with the smallest torque margin in magnitude (None if none exists)."""
        finite = [m for m in self.margins if math.isfinite(m.torque_nm)]
        return min(finite, key=lambda m: abs(m.torque_nm)) if finite else None


def _level(attractors: frozenset[str], observed: str) -> Level:
    if observed in BAD_REGIMES or ROTATION not in attractors:
        return Level.ERROR
    return Level.WARN if len(attractors) > 1 else Level.OK


def _describe(
    region: str, attractors: tuple[str, ...], observed: str, rec: Recommendation | None,
    families: tuple[FamilyPresence, ...] | None, scale: SIScale,
) -> str:
    parts = [f"{region} ({', '.join(attractors) or 'no attractor'})"]
    if families is not None and len(families) > 1:
        periods = ", ".join(f"{scale.time_to_si(f.period):.3g}" for f in families)
        parts.append(f"{len(families)} stick-slip cycles coexist (periods {periods} s)")
    if observed in BAD_REGIMES:
        parts.append(f"{observed} observed")
    elif observed != UNKNOWN:
        parts.append(f"observed {observed}")
    if rec is not None and rec.action is not Action.HOLD:
        change = f"raise the surface torque to {rec.command.surface_torque_nm:.6g} N m " \
                 f"({rec.torque_change_nm:+.4g} N m)"
        if attractors == (ROTATION,):
            change = "closer to the boundary than the margins: " + change
        if rec.action is Action.RAISE_TORQUE_LOWER_WOB:
            change += f" and lower the WOB to {rec.command.wob_n:.6g} N " \
                      f"({rec.wob_change_n:+.4g} N; the torque limit forces it)"
        parts.append(change)
    elif rec is not None:
        parts.append("hold: monostable rotation with the margins")
    return "; ".join(parts)


def _family_indices(families: tuple[FamilyPresence, ...] | None) -> str:
    """``stick_slip_families``: the indices of the stable stick-slip families at the point
    (0 the period-1 family, k band k of the boundary file), or ``unknown``."""
    if families is None:
        return UNKNOWN
    return ",".join(str(f.index) for f in families)


def _family_periods(families: tuple[FamilyPresence, ...] | None, time_unit_s: float) -> str:
    """``stick_slip_period_s``: their periods in seconds, in the same order (``nan`` where
    unknown), or ``unknown``."""
    if families is None:
        return UNKNOWN
    return ",".join(f"{f.period * time_unit_s:.6g}" for f in families)


def assess(
    selection: Selection,
    scale: SIScale,
    settings: AdviceSettings,
    command: Command,
    observed_regime: str = UNKNOWN,
    problems: tuple[str, ...] = (),
    rejected: str | None = None,
) -> Advice:
    """Region, attractors, margins, recommendation and level at ``command`` (SI units).

    ``problems`` (unusable boundary files) and ``rejected`` (why the latest command was
    refused; ``command`` is then the last good one) make the level ERROR and lead the
    message. A point the boundaries do not cover gives an ERROR advice saying why.
    """
    boundaries = selection.boundaries
    base = Advice(
        Level.ERROR, "", command, observed_regime, boundaries.n_pipes,
        source=selection.source, interpolated=selection.interpolated,
        error_bound_nm=None if selection.error_bound_ups is None
        else scale.torque_to_si(selection.error_bound_ups),
        interpolation_note=selection.note, problems=problems,
    )
    lead = [f"command rejected: {rejected}; assessing the last good command"] if rejected else []
    lead += list(problems)
    eps = scale.wob_from_si(command.wob_n)
    ups = scale.torque_from_si(command.surface_torque_nm)
    try:
        region = boundaries.region(eps, ups)
        mono = boundaries.monostable_rotation_torque(eps)
        families = boundaries.stick_slip_families(eps, ups)
    except (BoundaryCoverageError, ParameterError) as error:
        message = "; ".join([*lead, f"cannot assess {command.surface_torque_nm:.6g} N m, "
                             f"{command.wob_n:.6g} N: {error}"])
        return replace(base, message=message)
    attractors = tuple(a for a in ATTRACTORS if a in region.attractors)
    mono_wob = _monostable_wob(boundaries, ups)
    rec: Recommendation | None = None
    failures = []
    try:
        rec = recommend(boundaries, scale, settings, command, selection.error_bound_ups or 0.0)
    except AdviceError as error:
        failures.append(str(error))
    level = Level.ERROR if lead or failures else _level(region.attractors, observed_regime)
    text = _describe(region.name, attractors, observed_regime, rec, families, scale)
    return replace(
        base, level=level, message="; ".join([*lead, text, *failures]), region=region.name,
        attractors=attractors, margins=curve_margins(boundaries, scale, eps, ups),
        monostable_torque_nm=scale.torque_to_si(mono),
        monostable_margin_nm=scale.torque_to_si(ups - mono),
        monostable_margin_n=scale.wob_to_si(mono_wob - eps) if math.isfinite(mono_wob)
        else math.nan,
        recommendation=rec, families=families, time_unit_s=scale.time_unit,
    )


def unavailable(
    message: str,
    command: Command,
    observed_regime: str = UNKNOWN,
    n_pipes: int | None = None,
    problems: tuple[str, ...] = (),
    level: Level = Level.ERROR,
) -> Advice:
    """An advice that says why nothing could be assessed (ERROR, or STALE while waiting)."""
    return Advice(level, message, command, observed_regime, n_pipes, problems=problems)


# ---------------------------------------------------------------------------------------
# What the advisor node calls
# ---------------------------------------------------------------------------------------
def twin_model_check(
    published: Mapping[str, str], source: str, scale: SIScale, library: BoundaryLibrary
) -> ModelCheck:
    """The twin's published model and SI-scale parameters against the advisor's own
    (``library.params``, ``scale``) and its boundary files' (which
    :class:`BoundaryLibrary` loads only when they equal the advisor's)."""
    references = {"advisor": model_values(library.params, scale)}
    if library.by_pipes:
        first = library.by_pipes[library.pipe_counts[0]]
        references["boundary files"] = model_values(first.params)
    return check_twin_model(published, source, references)


def advise(
    library: BoundaryLibrary,
    twin_model: ModelCheck,
    pipes: PipeCountTracker,
    scale: SIScale,
    settings: AdviceSettings,
    command: Command,
    observed_regime: str = UNKNOWN,
    rejected: str | None = None,
) -> Advice:
    """The advice at ``command`` for the twin as known: :func:`assess` for its pipe count,
    unless it cannot be trusted.

    ERROR without a region or recommendation when the twin runs other model parameters
    (each differing field named) or its joint names alternate between pipe counts; STALE
    until the pipe count is known. Until the twin's parameters are known, or with several
    joint_states publishers, an OK advice is only a WARN, saying why.
    """
    problems = tuple(library.problems)
    errors = list(pipes.errors())
    if twin_model.known and twin_model.differences:
        errors.append(
            f"the twin runs other model parameters than the advice is for "
            f"({'; '.join(twin_model.differences)}; from {twin_model.source}): no advice "
            "until they match"
        )
    n_pipes = pipes.pipe_count
    if n_pipes is None:
        waiting = "waiting for joint_states to learn the pipe count"
        return unavailable(
            "; ".join([*problems, *errors, waiting]), command, observed_regime,
            problems=problems, level=Level.ERROR if problems or errors else Level.STALE,
        )
    if errors:
        return unavailable("; ".join([*problems, *errors]), command, observed_regime, n_pipes,
                           problems)
    try:
        advice = assess(library.select(n_pipes), scale, settings, command, observed_regime,
                        problems, rejected)
    except (AdviceError, ValueError, ArithmeticError, RuntimeError) as error:
        return unavailable(str(error), command, observed_regime, n_pipes, problems)
    cautions = pipes.warnings()
    if not twin_model.known:
        cautions.append(
            "the twin's model parameters are not known yet (no 'model parameters' status "
            "on /diagnostics): the advice assumes the advisor's"
        )
    if not cautions:
        return advice
    return replace(advice, level=max(advice.level, Level.WARN),
                   message="; ".join([advice.message, *cautions]))


def auto_apply_step(
    current: Command, target: Command, elapsed_s: float, period_s: float,
    torque_rate_nm_s: float, wob_rate_n_s: float,
) -> Command:
    """One step of ``auto_apply`` from ``current`` towards ``target`` at the rate limits.

    ``elapsed_s`` is the time since the previous step (at most two periods count: a pause
    or a clock jump is not a licence for a larger step; a negative one counts as none).
    """
    dt = min(max(elapsed_s, 0.0), 2.0 * period_s)
    return rate_limited(current, target, torque_rate_nm_s * dt, wob_rate_n_s * dt)
