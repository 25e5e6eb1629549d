"""The advice for a speed-driven twin: where (setpoint, WOB) stands and what to change (no ROS).

The closed-loop map of the twin's rig, pipe count and controller
(:class:`~.speed_boundary_model.SpeedBoundaries`) and a command in SI units (the top drive's
speed setpoint in rad/s, the weight on bit in N) give, in :func:`assess`:

- the region and the coexisting attractors (:meth:`SpeedBoundaries.region`);
- the signed margins to each curve (``margin_<C>_n = W - W_C(Omega)``, positive above it;
  ``margin_<C>_rad_s = Omega - Omega_C`` for the crossing nearest to ``Omega`` at constant
  WOB); NaN where the curve does not exist there;
- the edge of monostable rotation: the largest WOB of monostable rotation at this setpoint
  (``W_mono``, and ``W_mono - W``) and, at this WOB, the nearest setpoint of monostable
  rotation; ``monostable_margin_rad_s`` is the distance to the nearer setpoint edge inside
  the region (``inf``: monostable over the whole map), minus the distance to the region
  outside it;
- a recommended command (:func:`recommend`) and, when switching the controller alone at the
  same commands gives monostable rotation with the margins, the controller to switch to
  (:func:`recommend_controller`, from the maps of the other controllers);
- the level, with the rules of :mod:`.advice` (OK, WARN, ERROR; STALE while waiting).

:class:`SpeedBoundaryLibrary` reads the closed-loop maps of a file or directory and picks
the one made for the twin (:class:`~.twin_inputs.SpeedTwin`); a map made for another drive
mode, rig, pipe count, model, controller, gain or limit is refused naming the field (the
reader's :class:`~.boundary_file.BoundaryParameterMismatchError`, or ``si_scale.<name>``).
:func:`auto_apply_step` is one rate-limited step of ``auto_apply``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from pathlib import Path

import numpy as np

from ..model import CONTROLLERS, ParameterError, SIScale, design_top_drive
from ..model.parameters import RPM_PER_RAD_S, check_non_negative, command_refusal
from .advice import (
    BAD_REGIMES,
    BOUNDARY_FILE_PATTERN,
    UNKNOWN,
    Advice,
    AdviceError,
    Command,
    Level,
)
from .boundaries import ATTRACTORS, ROTATION, BoundaryCoverageError
from .boundary_file import BoundaryFileError
from .speed_boundary_file import SpeedBoundaryKey, read_speed_boundaries
from .speed_boundary_model import SpeedBoundaries, inner_edge
from .twin_inputs import PipeCountTracker, SpeedTwin

DRIVE_MODE_FIELD = "drive_mode"
SEARCH_POINTS = 201
"""Commands scanned along one axis for the nearest qualifying one (then bisected)."""
TORQUE_ONLY_KEYS = (
    "surface_torque_nm", "monostable_rotation_torque_nm", "monostable_margin_nm",
    "recommended_surface_torque_nm", "recommended_torque_change_nm", "recommended_margin_nm",
)
"""Advisory keys of the torque-driven advice that a speed-driven one has as NaN (so that
both have the same keys, besides the curves' margins)."""


class SpeedAction(StrEnum):
    """What the recommendation changes."""

    HOLD = "hold"  # already monostable with the margins
    RAISE_SETPOINT = "raise_setpoint"
    LOWER_SETPOINT = "lower_setpoint"
    LOWER_WOB = "lower_wob"
    RAISE_WOB = "raise_wob"


# ---------------------------------------------------------------------------------------
# Settings and commands
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeedAdviceSettings:
    """Margins of the recommendation and the command limits (SI units)."""

    margin_speed_rad_s: float = 0.5
    margin_wob_n: float = 1000.0
    max_surface_speed_rad_s: float = 30.0
    min_wob_n: float = 0.0
    max_wob_n: float = 150000.0

    def __post_init__(self) -> None:
        for f in fields(self):
            check_non_negative(f.name, getattr(self, f.name))
        if not (math.isfinite(self.max_wob_n) and self.min_wob_n <= self.max_wob_n):
            raise ParameterError(
                f"min_wob_n ({self.min_wob_n:g}) must be finite and not exceed max_wob_n "
                f"({self.max_wob_n:g})"
            )

    def command_refusal(self, surface_speed_rad_s: float, wob_n: float) -> str | None:
        """Why a command is absurd (not finite, negative, outside the limits), or None."""
        return command_refusal(
            "surface speed", surface_speed_rad_s, "rad/s", 0.0, self.max_surface_speed_rad_s,
            non_negative=True,
        ) or command_refusal("WOB", wob_n, "N", self.min_wob_n, self.max_wob_n, non_negative=True)


@dataclass(frozen=True)
class SpeedCommand:
    """The top drive's speed setpoint (rad/s) and the weight on bit (N)."""

    surface_speed_rad_s: float
    wob_n: float


def _towards(value: float, goal: float, step: float) -> float:
    return goal if abs(goal - value) <= step else value + math.copysign(step, goal - value)


def rate_limited(
    current: SpeedCommand, target: SpeedCommand, speed_step_rad_s: float, wob_step_n: float
) -> SpeedCommand:
    """``current`` moved towards ``target`` by at most the given steps on each axis."""
    check_non_negative("speed step", speed_step_rad_s)
    check_non_negative("WOB step", wob_step_n)
    return SpeedCommand(
        _towards(current.surface_speed_rad_s, target.surface_speed_rad_s, speed_step_rad_s),
        _towards(current.wob_n, target.wob_n, wob_step_n),
    )


def auto_apply_step(
    current: SpeedCommand, target: SpeedCommand, elapsed_s: float, period_s: float,
    speed_rate_rad_s2: float, wob_rate_n_s: float,
) -> SpeedCommand:
    """One step of ``auto_apply`` towards ``target`` at the rate limits (rad/s^2, N/s).

    ``elapsed_s`` counts at most two periods (a pause or a clock jump is not a licence for
    a larger step); a negative one counts as none. Rates must be positive and finite.
    """
    for name, rate in (("speed rate limit", speed_rate_rad_s2), ("WOB rate limit", wob_rate_n_s)):
        if not (math.isfinite(rate) and rate > 0.0):
            raise ParameterError(f"{name} must be positive and finite, got {rate!r}")
    dt = min(max(elapsed_s, 0.0), 2.0 * period_s)
    return rate_limited(current, target, speed_rate_rad_s2 * dt, wob_rate_n_s * dt)


# ---------------------------------------------------------------------------------------
# The maps of one rig
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeedSelection:
    """The map used for the twin and the file it comes from."""

    boundaries: SpeedBoundaries
    source: str


def _named(error: BoundaryFileError) -> str:
    """The reader's message, naming the field if it does not already."""
    text = str(error)
    return text if not error.field or error.field in text else f"{text} (field {error.field})"


def _scale_refusal(source: Path, recorded: SIScale, twin: SIScale) -> str | None:
    for f in fields(SIScale):
        a, b = getattr(recorded, f.name), getattr(twin, f.name)
        if a != b:
            return (f"closed-loop boundary file {source}: made for si_scale.{f.name} {a!r}, "
                    f"the twin has {b!r}")
    return None


class SpeedBoundaryLibrary:
    """The closed-loop maps at ``path`` (a file, or every ``*.json`` of a directory; in a
    directory the torque-driven files are skipped). ``problems`` lists the files that could
    not be used, with the reason; :meth:`select` picks the twin's map."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.problems: list[str] = []
        self.maps: list[tuple[Path, SpeedBoundaries]] = []
        self._checked: dict[tuple[Path, SpeedBoundaryKey], SpeedBoundaries | str] = {}
        single = not self.path.is_dir()
        if not single:
            paths = sorted(self.path.glob(BOUNDARY_FILE_PATTERN))
        elif self.path.exists():
            paths = [self.path]
        else:
            paths = []
            self.problems.append(f"boundary path {self.path} does not exist")
        for file in paths:
            try:
                self.maps.append((file, read_speed_boundaries(file)))
            except BoundaryFileError as error:
                if single or error.field != DRIVE_MODE_FIELD:
                    self.problems.append(_named(error))
        if not single and not self.maps:
            self.problems.append(f"boundary directory {self.path}: no closed-loop map")

    def _checked_map(self, file: Path, key: SpeedBoundaryKey, twin: SpeedTwin) -> (
        SpeedBoundaries | str
    ):
        """The map of ``file`` if it was made for ``key`` and the twin's scale, else why not."""
        if (file, key) not in self._checked:
            try:
                read = read_speed_boundaries(file, key)
            except BoundaryFileError as error:
                self._checked[(file, key)] = _named(error)
            else:
                refusal = _scale_refusal(file, read.si_scale, twin.scale)
                self._checked[(file, key)] = read if refusal is None else refusal
        return self._checked[(file, key)]

    def _candidates(self, twin: SpeedTwin, controller: str) -> list[Path]:
        return [
            file for file, b in self.maps
            if (b.rig_name, b.n_pipes, b.controller)
            == (twin.rig_name, twin.params.n_pipes, controller)
        ]

    def select(self, twin: SpeedTwin) -> SpeedSelection:
        """The map made for ``twin``; AdviceError naming the field when there is none."""
        key = SpeedBoundaryKey(twin.rig_name, twin.params, twin.top_drive)
        files = self._candidates(twin, twin.top_drive.controller)
        if not files and self.maps and not self.path.is_dir():
            files = [self.maps[0][0]]  # a single file: the reader says what differs
        refusals = []
        for file in files:
            found = self._checked_map(file, key, twin)
            if isinstance(found, SpeedBoundaries):
                return SpeedSelection(found, str(file))
            refusals.append(found)
        if refusals:
            raise AdviceError("; ".join(refusals))
        present = ", ".join(
            f"{file.name} ({b.rig_name}, n = {b.n_pipes}, {b.controller})" for file, b in self.maps
        ) or "none"
        problems = f"; {'; '.join(self.problems)}" if self.problems else ""
        raise AdviceError(
            f"no closed-loop map at {self.path} for rig.name {twin.rig_name!r}, n_pipes "
            f"{twin.params.n_pipes}, top_drive.controller {twin.top_drive.controller!r} "
            f"(maps there: {present}){problems}"
        )

    def alternatives(self, twin: SpeedTwin) -> dict[str, SpeedBoundaries]:
        """The maps of the twin's rig and string for the other controllers (designed gains,
        the twin's limits), by controller; those missing or refused are left out."""
        found: dict[str, SpeedBoundaries] = {}
        top = twin.top_drive
        for controller in CONTROLLERS:
            if controller == top.controller:
                continue
            designed = design_top_drive(
                controller, twin.params, twin.scale, None, top.max_torque_nm,
                top.speed_ramp_rad_s2,
            )
            key = SpeedBoundaryKey(twin.rig_name, twin.params, designed)
            for file in self._candidates(twin, controller):
                result = self._checked_map(file, key, twin)
                if isinstance(result, SpeedBoundaries):
                    found[controller] = result
                    break
        return found


# ---------------------------------------------------------------------------------------
# Margins and recommendation
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeedCurveMargin:
    """Signed distance to one curve in SI (module docstring); NaN if none."""

    curve: str
    wob_n: float
    speed_rad_s: float


@dataclass(frozen=True)
class SpeedRecommendation:
    """A command in monostable rotation, the change it asks for and the margins it keeps."""

    command: SpeedCommand
    action: SpeedAction
    speed_change_rad_s: float
    wob_change_n: float
    speed_margin_rad_s: float  # distance to the nearer setpoint edge of monostable rotation
    wob_margin_n: float  # W_mono(Omega) - W at the recommended command


def _nearest(
    inside: Callable[[float], bool], x0: float, lo: float, hi: float
) -> float | None:
    """The point of ``[lo, hi]`` nearest to ``x0`` where ``inside`` holds (on a scan of
    :data:`SEARCH_POINTS`, then bisected towards ``x0``); None if there is none."""
    if lo > hi:
        return None
    grid = np.unique(np.append(np.linspace(lo, hi, SEARCH_POINTS), min(max(x0, lo), hi)))
    good = np.array([inside(float(x)) for x in grid])
    if not good.any():
        return None
    candidates = grid[good]
    best = float(candidates[np.argmin(np.abs(candidates - x0))])
    if best == x0:
        return best
    index = int(np.searchsorted(grid, best))
    neighbour = index - 1 if x0 < best else index + 1
    if not 0 <= neighbour < grid.size:
        return best
    return inner_edge(inside, best, float(grid[neighbour]))


class _Rules:
    """The rules of :func:`recommend` on one map, the margins and limits in its units."""

    def __init__(self, boundaries: SpeedBoundaries, settings: SpeedAdviceSettings) -> None:
        self.b = boundaries
        self.scale = scale = boundaries.si_scale
        self.margin_speed = scale.speed_from_si(settings.margin_speed_rad_s)
        self.margin_eps = scale.wob_from_si(settings.margin_wob_n)
        lo_w, hi_w = boundaries.setpoint_range
        lo_e, hi_e = boundaries.eps_range
        self.speed_limits = (lo_w, min(hi_w, scale.speed_from_si(settings.max_surface_speed_rad_s)))
        self.wob_limits = (
            max(lo_e, scale.wob_from_si(settings.min_wob_n)),
            min(hi_e, scale.wob_from_si(settings.max_wob_n)),
        )

    def qualifies(self, w: float, e: float) -> bool:
        """Monostable rotation at ``(w, e)`` and at the ends of the margins: the WOB
        ``margin_wob_n`` higher and the setpoint ``margin_speed_rad_s`` either side
        (capped at the map's range)."""
        (lo_w, hi_w), (_, hi_e) = self.b.setpoint_range, self.b.eps_range
        points = (
            (w, e), (w, min(e + self.margin_eps, hi_e)),
            (max(w - self.margin_speed, lo_w), e), (min(w + self.margin_speed, hi_w), e),
        )
        return all(self.b.monostable(*p) for p in points)

    def setpoint_edge(self, w: float, e: float) -> tuple[float | None, float]:
        """At ``e``: the nearest setpoint of monostable rotation (``w`` inside; None if
        none) and the signed distance to the region's edge along the setpoint (module doc)."""
        lo, hi = self.b.setpoint_range
        if self.b.monostable(w, e):
            edge = _nearest(lambda x: not self.b.monostable(x, e), w, lo, hi)
            return w, math.inf if edge is None else abs(edge - w)
        edge = _nearest(lambda x: self.b.monostable(x, e), w, lo, hi)
        return edge, math.nan if edge is None else -abs(edge - w)

    def wob_margin(self, w: float, e: float) -> float:
        """``W_mono(w) - e`` (NaN where there is no monostable rotation at ``w``)."""
        edge = self.b.monostable_rotation_wob(w)
        return math.nan if edge is None else edge - e


def _relative(change: float, value: float) -> float:
    return abs(change) / max(abs(value), 1e-12)


def recommend(
    boundaries: SpeedBoundaries, settings: SpeedAdviceSettings, command: SpeedCommand
) -> SpeedRecommendation:
    """The least change of ``command`` that reaches monostable rotation with the margins.

    A command qualifies when it is in monostable rotation and stays there with the WOB
    ``margin_wob_n`` higher and the setpoint ``margin_speed_rad_s`` lower or higher
    (:meth:`_Rules.qualifies`). If the command qualifies: hold. Else two candidates, each
    changing one command only, within the limits and the map:

    - the nearest setpoint that qualifies at the same WOB (up or down);
    - the nearest WOB that qualifies at the same setpoint (mostly lower).

    The change is measured relative to the command it changes (``|dOmega| / Omega`` against
    ``|dW| / W``): the rate of penetration grows with both, so a driller weighs a change by
    its fraction of what he runs, and neither unit decides. The smaller relative change
    wins; a tie keeps the WOB. Raises :class:`AdviceError` when neither qualifies.
    """
    rules = _Rules(boundaries, settings)
    scale = rules.scale
    w = scale.speed_from_si(command.surface_speed_rad_s)
    e = scale.wob_from_si(command.wob_n)
    try:
        if rules.qualifies(w, e):
            target_w, target_e = w, e
        else:
            speed = _nearest(lambda x: rules.qualifies(x, e), w, *rules.speed_limits)
            wob = _nearest(lambda x: rules.qualifies(w, x), e, *rules.wob_limits)
            options = [
                (_relative(x - w, w), 0, x, e) for x in [speed] if x is not None
            ] + [(_relative(x - e, e), 1, w, x) for x in [wob] if x is not None]
            if not options:
                raise AdviceError(
                    "no setpoint (within 0 ... "
                    f"{scale.speed_to_si(rules.speed_limits[1]):.6g} rad/s) at this WOB and no "
                    f"WOB (within {scale.wob_to_si(rules.wob_limits[0]):.6g} ... "
                    f"{scale.wob_to_si(rules.wob_limits[1]):.6g} N) at this setpoint reaches "
                    "monostable rotation with the margins"
                )
            _, _, target_w, target_e = min(options)
        speed_si, wob_si = scale.speed_to_si(target_w), scale.wob_to_si(target_e)
        if (target_w, target_e) == (w, e):
            action, speed_si, wob_si = SpeedAction.HOLD, command.surface_speed_rad_s, command.wob_n
        elif target_w != w:
            action = SpeedAction.RAISE_SETPOINT if target_w > w else SpeedAction.LOWER_SETPOINT
            wob_si = command.wob_n
        else:
            action = SpeedAction.LOWER_WOB if target_e < e else SpeedAction.RAISE_WOB
            speed_si = command.surface_speed_rad_s
        return SpeedRecommendation(
            SpeedCommand(speed_si, wob_si), action, speed_si - command.surface_speed_rad_s,
            wob_si - command.wob_n,
            scale.speed_to_si(rules.setpoint_edge(target_w, target_e)[1]),
            scale.wob_to_si(rules.wob_margin(target_w, target_e)),
        )
    except BoundaryCoverageError as error:
        raise AdviceError(f"cannot recommend a command: {error}") from error


def recommend_controller(
    alternatives: Mapping[str, SpeedBoundaries], settings: SpeedAdviceSettings,
    command: SpeedCommand,
) -> str | None:
    """The controller whose map gives monostable rotation with the margins at ``command``
    unchanged (the one with the largest WOB margin ``W_mono - W``); None if none does."""
    best: tuple[float, str] | None = None
    for controller, boundaries in alternatives.items():
        rules = _Rules(boundaries, settings)
        w = rules.scale.speed_from_si(command.surface_speed_rad_s)
        e = rules.scale.wob_from_si(command.wob_n)
        try:
            if not rules.qualifies(w, e):
                continue
            margin = rules.wob_margin(w, e)
        except (BoundaryCoverageError, ParameterError):
            continue
        if best is None or margin > best[0]:
            best = (margin, controller)
    return None if best is None else best[1]


# ---------------------------------------------------------------------------------------
# The advice
# ---------------------------------------------------------------------------------------
def _si(value: float | None, to_si: Callable[[float], float]) -> float:
    return math.nan if value is None or math.isnan(value) else to_si(value)


@dataclass(frozen=True)
class SpeedAdvice:
    """One assessment of a speed-driven twin; :meth:`key_values` is the advisory's content."""

    level: Level
    message: str
    command: SpeedCommand
    observed_regime: str
    n_pipes: int | None
    rig_name: str = ""
    controller: str = ""
    region: str = UNKNOWN
    attractors: tuple[str, ...] = ()
    margins: tuple[SpeedCurveMargin, ...] = ()
    monostable_wob_n: float = math.nan
    monostable_margin_n: float = math.nan
    monostable_setpoint_rad_s: float = math.nan
    monostable_margin_rad_s: float = math.nan
    recommendation: SpeedRecommendation | None = None
    recommended_controller: str | None = None
    source: str = ""
    problems: tuple[str, ...] = field(default_factory=tuple)

    def key_values(self) -> dict[str, str]:
        """The advisory's keys and values as text (floats to 9 significant digits)."""
        rec = self.recommendation
        speed = self.command.surface_speed_rad_s
        values: dict[str, object] = {
            "region": self.region,
            "coexisting_attractors": ",".join(self.attractors),
            # the closed-loop maps follow only the one-stick family (README "Not done")
            "stick_slip_families": UNKNOWN,
            "stick_slip_period_s": UNKNOWN,
            "observed_regime": self.observed_regime,
            "n_pipes": "unknown" if self.n_pipes is None else self.n_pipes,
            "drive_mode": "speed",
            "rig": self.rig_name,
            "controller": self.controller,
            "surface_speed_rad_s": speed,
            "surface_speed_rpm": speed * RPM_PER_RAD_S,
            "wob_n": self.command.wob_n,
            "monostable_rotation_wob_n": self.monostable_wob_n,
            "monostable_margin_n": self.monostable_margin_n,
            "monostable_rotation_setpoint_rad_s": self.monostable_setpoint_rad_s,
            "monostable_margin_rad_s": self.monostable_margin_rad_s,
        }
        for margin in self.margins:
            values[f"margin_{margin.curve}_n"] = margin.wob_n
            values[f"margin_{margin.curve}_rad_s"] = margin.speed_rad_s
        finite = [m for m in self.margins if math.isfinite(m.wob_n)]
        nearest = min(finite, key=lambda m: abs(m.wob_n)).curve if finite else "none"
        rec_speed = rec.command.surface_speed_rad_s if rec else math.nan
        values.update({
            "nearest_boundary": nearest,
            "recommendation": rec.action.value if rec is not None else "none",
            "recommended_surface_speed_rad_s": rec_speed,
            "recommended_surface_speed_rpm": rec_speed * RPM_PER_RAD_S,
            "recommended_wob_n": rec.command.wob_n if rec else math.nan,
            "recommended_speed_change_rad_s": rec.speed_change_rad_s if rec else math.nan,
            "recommended_wob_change_n": rec.wob_change_n if rec else math.nan,
            "recommended_margin_rad_s": rec.speed_margin_rad_s if rec else math.nan,
            "recommended_margin_n": rec.wob_margin_n if rec else math.nan,
            "recommended_controller": self.recommended_controller or "none",
            "boundaries": self.source,
            "interpolated": "false",
            "interpolation_error_bound_nm": 0.0,
            "interpolation_note": "",
            "problems": "; ".join(self.problems),
        })
        values.update(dict.fromkeys(TORQUE_ONLY_KEYS, math.nan))
        return {key: f"{v:.9g}" if isinstance(v, float) else str(v) for key, v in values.items()}


def _level(attractors: frozenset[str], observed: str) -> Level:
    if observed in BAD_REGIMES or ROTATION not in attractors:
        return Level.ERROR
    return Level.WARN if len(attractors) > 1 else Level.OK


def _describe(region: str, attractors: tuple[str, ...], observed: str,
              rec: SpeedRecommendation | None, controller: str | None) -> str:
    parts = [f"{region} ({', '.join(attractors) or 'no attractor'})"]
    if observed in BAD_REGIMES:
        parts.append(f"{observed} observed")
    elif observed != UNKNOWN:
        parts.append(f"observed {observed}")
    if rec is not None and rec.action is SpeedAction.HOLD:
        parts.append("hold: monostable rotation with the margins")
    elif rec is not None:
        if rec.speed_change_rad_s:
            speed = rec.command.surface_speed_rad_s
            change = (f"{rec.action.value.split('_')[0]} the setpoint to {speed:.6g} rad/s "
                      f"({speed * RPM_PER_RAD_S:.4g} rpm, {rec.speed_change_rad_s:+.4g} rad/s)")
        else:
            change = (f"{rec.action.value.split('_')[0]} the WOB to {rec.command.wob_n:.6g} N "
                      f"({rec.wob_change_n:+.4g} N)")
        if attractors == (ROTATION,):
            change = "closer to the boundary than the margins: " + change
        parts.append(change)
    if controller is not None:
        parts.append(f"or switch the controller to {controller}: monostable rotation at "
                     "these commands")
    return "; ".join(parts)


def assess(
    selection: SpeedSelection,
    settings: SpeedAdviceSettings,
    command: SpeedCommand,
    observed_regime: str = UNKNOWN,
    alternatives: Mapping[str, SpeedBoundaries] | None = None,
    problems: tuple[str, ...] = (),
    rejected: str | None = None,
) -> SpeedAdvice:
    """Region, attractors, margins, recommendations and level at ``command`` (SI units).

    ``alternatives``: the maps of the other controllers (for ``recommended_controller``).
    ``problems`` and ``rejected`` make the level ERROR and lead the message, as in
    :func:`.advice.assess`; a point the map does not cover gives an ERROR saying why.
    """
    b = selection.boundaries
    scale = b.si_scale
    base = SpeedAdvice(
        Level.ERROR, "", command, observed_regime, b.n_pipes, b.rig_name, b.controller,
        source=selection.source, problems=problems,
    )
    lead = [f"command rejected: {rejected}; assessing the last good command"] if rejected else []
    lead += list(problems)
    w = scale.speed_from_si(command.surface_speed_rad_s)
    e = scale.wob_from_si(command.wob_n)
    rules = _Rules(b, settings)
    try:
        region = b.region(w, e)
        margins = tuple(
            SpeedCurveMargin(m.curve, m.wob_margin_n(scale), m.speed_margin_rad_s(scale))
            for m in b.margins(w, e)
        )
        mono_setpoint, setpoint_margin = rules.setpoint_edge(w, e)
        wob_margin = rules.wob_margin(w, e)
    except (BoundaryCoverageError, ParameterError) as error:
        message = "; ".join([
            *lead, f"cannot assess {command.surface_speed_rad_s:.6g} rad/s, "
            f"{command.wob_n:.6g} N: {error}",
        ])
        return replace(base, message=message)
    attractors = tuple(a.value for a in ATTRACTORS if a in region.attractors)
    rec: SpeedRecommendation | None = None
    failures = []
    try:
        rec = recommend(b, settings, command)
    except AdviceError as error:
        failures.append(str(error))
    controller = None
    if rec is None or rec.action is not SpeedAction.HOLD:
        controller = recommend_controller(alternatives or {}, settings, command)
    level = Level.ERROR if lead or failures else _level(
        frozenset(a.value for a in region.attractors), observed_regime
    )
    text = _describe(region.name, attractors, observed_regime, rec, controller)
    return replace(
        base, level=level, message="; ".join([*lead, text, *failures]), region=region.name,
        attractors=attractors, margins=margins,
        monostable_wob_n=_si(None if math.isnan(wob_margin) else wob_margin + e, scale.wob_to_si),
        monostable_margin_n=_si(wob_margin, scale.wob_to_si),
        monostable_setpoint_rad_s=_si(mono_setpoint, scale.speed_to_si),
        monostable_margin_rad_s=_si(setpoint_margin, scale.speed_to_si),
        recommendation=rec, recommended_controller=controller,
    )


def unavailable(
    message: str, command: SpeedCommand, observed_regime: str = UNKNOWN,
    n_pipes: int | None = None, problems: tuple[str, ...] = (), level: Level = Level.ERROR,
) -> SpeedAdvice:
    """An advice that says why nothing could be assessed (ERROR, or STALE while waiting)."""
    return SpeedAdvice(level, message, command, observed_regime, n_pipes, problems=problems)


# ---------------------------------------------------------------------------------------
# What the advisor node calls
# ---------------------------------------------------------------------------------------
def advise(
    library: SpeedBoundaryLibrary,
    twin: SpeedTwin | None,
    twin_problem: str | None,
    pipes: PipeCountTracker,
    settings: SpeedAdviceSettings,
    command: SpeedCommand,
    observed_regime: str = UNKNOWN,
    rejected: str | None = None,
) -> SpeedAdvice:
    """The advice for a speed-driven twin as known: :func:`assess` on its map.

    The pipe count is the twin's published ``n_pipes`` (joint names that disagree with it,
    or alternate, are an ERROR); ``twin_problem`` (its status could not be read) and a twin
    without a rig (the maps are per rig) are ERRORs without a region or recommendation, and
    so is a map that is missing or refused (the reader's message, naming the field).
    STALE until the twin's status arrives.
    """
    problems = tuple(library.problems)
    errors = [*pipes.errors(), *([twin_problem] if twin_problem else [])]
    n_pipes = twin.params.n_pipes if twin is not None else pipes.pipe_count
    if twin is not None and pipes.pipe_count not in (None, n_pipes):
        errors.append(f"n_pipes: the joint_states names have {pipes.pipe_count} pipes, the "
                      f"twin's model parameters {n_pipes}")
    if twin is not None and not twin.rig_name:
        errors.append("drive_mode: the twin is driven by 'speed' without a rig (rig ''): the "
                      "closed-loop maps are made per rig; start it with -p rig:=NAME")
    if twin is None and not errors:
        return unavailable("waiting for the twin's model parameters (speed mode)", command,
                           observed_regime, n_pipes, problems, Level.STALE)
    if errors or twin is None:
        return unavailable("; ".join([*problems, *errors]), command, observed_regime, n_pipes,
                           problems)
    try:
        selection = library.select(twin)
        advice = assess(selection, settings, command, observed_regime,
                        library.alternatives(twin), problems, rejected)
    except (AdviceError, ValueError, ArithmeticError, RuntimeError) as error:
        return unavailable("; ".join([*problems, str(error)]), command, observed_regime,
                           n_pipes, problems)
    cautions = pipes.warnings()
    if not cautions:
        return advice
    return replace(advice, level=max(advice.level, Level.WARN),
                   message="; ".join([advice.message, *cautions]))


def history_view(advice: SpeedAdvice) -> Advice:
    """The advice as the change history records it (no surface torque: NaN)."""
    return Advice(advice.level, advice.message, Command(math.nan, advice.command.wob_n),
                  advice.observed_regime, advice.n_pipes, region=advice.region)
