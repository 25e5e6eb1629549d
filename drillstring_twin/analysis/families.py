"""Every coexisting stable stick-slip family at an operating point, found by simulation.

Many starts spread over the basin slice (:mod:`.basins`) are integrated together
(:func:`~drillstring_twin.model.advance_batch`) past a long transient and classified as
the basins classify them. Each start that settles on stick-slip is followed with the
real-time :class:`~drillstring_twin.model.Stepper` from break-away to break-away: the
section is the forward break-away (``w_b = 0``, ``tau_r = mu_sb eps``, eq. (8)); its time
comes from the exact linear stick flow (eq. (7), :class:`~.periodic.segments.StickFlow`),
and the stepper lands on it. A cycle closes at the first break-away whose reduced state
is within ``return_tolerance`` (relative to ``max(1, |x|)``, infinity norm) of the first
one, after at most ``max_stick_phases`` stick phases. A cycle is then a
sequence ``(slip_1, stick_1, ..., slip_s, stick_s)`` of durations from its section, with the
eq. (9) measure (bit angle gained per period). Cycles of several starts that are one orbit
(same ``s``, same period, one's section on the other's break-aways) are one family; a
family is entered at the break-away that ends its longest stick phase.

The shooting unknowns of a family (:attr:`StickSlipCycle.unknowns`) are
``u = (z, T_slip_1, T_stick_1, ..., T_slip_s, T_stick_s)`` with ``z`` the stick state
(reduced state without the bit speed) at the section, the layout of
:func:`~.periodic.branches.simulation_seed` for ``s = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq
from scipy.stats import qmc

from ..model import (
    DEFAULT_STEP,
    DrillString,
    EventKind,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Stepper,
    ZenoError,
)
from ..model.layout import StateLayout
from ..model.parameters import check_positive
from .basins import (
    BASIN_LABELS,
    UNRESOLVED,
    BasinSettings,
    classify_batch,
    default_slice,
    slice_states,
    slowest_stick_period,
)
from .boundaries import ROTATION, STICK_SLIP, STICKING
from .parallel import Executor, run_tasks
from .periodic.segments import StickFlow
from .progress import ProgressCallback

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

UNCLOSED = "stick_slip_unclosed"
"""Stick-slip that does not close within ``max_stick_phases`` stick phases, or has
backward slip, grazing or Zeno chatter (quasi-periodic, chaotic or still settling)."""
OUTCOMES = (ROTATION, STICK_SLIP, STICKING, UNRESOLVED, UNCLOSED)
"""What a start reaches; ``stick_slip`` starts carry their cycle."""

DEFAULT_STARTS = 64
SEARCH_INTERVAL = 0.05
"""Output interval of the stepper while it looks for the next stop or break-away."""
SHORTEST_STICK = 1e-9
"""A stick phase shorter than this is a graze: the cycle is not a stick-slip sequence."""


@dataclass(frozen=True)
class FamilySettings:
    """How long to settle (``transient_periods`` slowest stick periods ``T_slow``, then the
    basins' two classification windows) and how a cycle is closed and matched."""

    transient_periods: float = 60.0
    max_stick_phases: int = 12
    return_tolerance: float = 1e-6  # relative: a cycle has closed
    period_tolerance: float = 1e-6  # relative: two cycles have the same period
    match_tolerance: float = 1e-4  # relative: two sections are one orbit's break-away
    attempts: int = 3  # runs of max_stick_phases break-aways before a start is unclosed
    max_step: float = DEFAULT_STEP  # of the stepper pass (the batch takes the basins' step)
    batch_step: float = 5e-3

    def __post_init__(self) -> None:
        for name in (
            "transient_periods", "return_tolerance", "period_tolerance", "match_tolerance",
            "max_step", "batch_step",
        ):
            check_positive(name, getattr(self, name))
        for name in ("max_stick_phases", "attempts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")

    def basin_settings(self, system: DrillString) -> BasinSettings:
        """The basins' classification with this transient."""
        transient = self.transient_periods * slowest_stick_period(system)
        return BasinSettings(transient=transient, max_step=self.batch_step)


@dataclass(frozen=True)
class StickSlipCycle:
    """One period of a stick-slip cycle with ``s`` stick phases, from its section."""

    point: OperatingPoint
    layout: StateLayout
    durations: FloatArray  # (slip_1, stick_1, ..., slip_s, stick_s)
    break_aways: FloatArray  # (s, reduced size): reduced state at each break-away, section first
    measure: float  # eq. (9): bit angle gained per period
    return_error: float  # relative distance of the state after one period from the section
    starts: int = 1  # starts that reached it

    @property
    def stick_phases(self) -> int:
        """``s``: stick phases per period."""
        return self.durations.size // 2

    @property
    def period(self) -> float:
        """Sum of the durations."""
        return float(np.sum(self.durations))

    @property
    def section(self) -> FloatArray:
        """Reduced state at the section (the break-away where ``slip_1`` begins)."""
        return np.asarray(self.break_aways[0], dtype=np.float64)

    @property
    def unknowns(self) -> FloatArray:
        """Shooting unknowns ``(z, T_slip_1, T_stick_1, ..., T_slip_s, T_stick_s)``."""
        z = self.layout.stick_part(self.section)
        return np.concatenate([z, self.durations]).astype(np.float64)

    def rotated(self, shift: int) -> StickSlipCycle:
        """The same cycle entered at break-away ``shift`` (0 to s - 1) instead."""
        k = shift % self.stick_phases
        return replace(
            self,
            durations=np.roll(self.durations, -2 * k),
            break_aways=np.roll(self.break_aways, -k, axis=0),
        )

    def canonical(self) -> StickSlipCycle:
        """Entered at the break-away that ends the longest stick phase (the last one)."""
        longest = int(np.argmax(self.durations[1::2]))
        return self.rotated(longest + 1)

    def same_orbit(self, other: StickSlipCycle, settings: FamilySettings) -> bool:
        """Whether ``other`` is this orbit, entered at any of its break-aways."""
        if other.stick_phases != self.stick_phases:
            return False
        if abs(other.period - self.period) > settings.period_tolerance * self.period:
            return False
        distances = np.max(np.abs(self.break_aways - other.section), axis=1)
        scale = max(1.0, float(np.max(np.abs(other.section))))
        return bool(np.min(distances) <= settings.match_tolerance * scale)

    def to_document(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "stick_phases": self.stick_phases,
            "period": self.period,
            "durations": self.durations.tolist(),
            "measure": self.measure,
            "starts": self.starts,
            "return_error": self.return_error,
            "unknowns": self.unknowns.tolist(),
        }


@dataclass(frozen=True)
class StartOutcome:
    """What one start reached (a label of :data:`OUTCOMES`), its cycle for ``stick_slip``
    and, for ``stick_slip_unclosed``, why."""

    label: str
    cycle: StickSlipCycle | None = None
    reason: str = ""


class _LeftCycleError(Exception):
    """The trajectory left the stick-slip sequence (its label and the reason)."""

    def __init__(self, label: str, reason: str) -> None:
        super().__init__(reason)
        self.label = label


# ---------------------------------------------------------------------------------------
# One trajectory, break-away to break-away
# ---------------------------------------------------------------------------------------
class _Tracer:
    """Follows one trajectory from break-away to break-away with the stepper."""

    def __init__(
        self, system: DrillString, point: OperatingPoint, state: HybridState,
        settings: FamilySettings,
    ) -> None:
        self.system, self.point = system, point
        self.flow = StickFlow(system)
        self.threshold = system.params.mu_sb * point.eps
        self.horizon = 20.0 * slowest_stick_period(system)
        self.max_step = settings.max_step
        self.stepper = Stepper(system, state, settings.max_step)

    def _restart(self, state: HybridState) -> None:
        self.stepper = Stepper(self.system, state, self.max_step)

    def next_break_away(self) -> float:
        """Advance through the next stop to the next forward break-away (the stick flow's
        break-away time); return the time of the stop."""
        stop: float | None = None
        checked = False  # whether the stick flow was found to break away (not stuck for good)
        limit = self.stepper.state.time + self.horizon
        while self.stepper.state.time < limit:
            saved = self.stepper.state.copy()
            try:
                events = self.stepper.advance(SEARCH_INTERVAL, self.point)
            except ZenoError as error:
                raise _LeftCycleError(UNCLOSED, f"Zeno chatter: {error}") from error
            for event in events:
                if event.kind not in (EventKind.STOP, EventKind.BREAKAWAY_FORWARD):
                    raise _LeftCycleError(
                        UNCLOSED, f"a {event.kind.name} event at tau = {event.time:.6g}"
                    )
                if event.kind == EventKind.STOP and stop is None:
                    stop = event.time
                elif event.kind == EventKind.BREAKAWAY_FORWARD and stop is not None:
                    self._land_on_break_away(saved, stop, event.time)
                    return stop
            if stop is not None and self.stepper.state.mode == Mode.STICK and not checked:
                if not self._releases():
                    raise _LeftCycleError(STICKING, "the bit stays stuck")
                checked = True
        raise _LeftCycleError(UNRESOLVED, f"no stop and break-away within tau = {self.horizon:.4g}")

    def _releases(self) -> bool:
        """Whether the stick flow from the current (stuck) state ever breaks away."""
        z = self.system.layout.stick_part(self.system.reduced(self.stepper.state.y))
        wait = self.flow.break_away_time(z, self.point.ups, self.threshold, self.horizon)
        return wait is not None

    def _land_on_break_away(self, saved: HybridState, stop: float, kernel_time: float) -> None:
        """From ``saved`` (before the interval that held the break-away at ``kernel_time``)
        stop at the exact break-away of the stick flow."""
        if saved.time < stop:
            # the stop and the break-away are in one interval: first into the stick phase
            if kernel_time - stop < SHORTEST_STICK:
                raise _LeftCycleError(
                    UNCLOSED, f"a stick phase of {kernel_time - stop:.2g} (a graze)"
                )
            self._restart(saved)
            self.stepper.advance(stop + 0.5 * (kernel_time - stop) - saved.time, self.point)
            saved = self.stepper.state.copy()
            if saved.mode != Mode.STICK:
                raise _LeftCycleError(UNCLOSED, f"lost the stick phase after tau = {stop:.6g}")
        z = self.system.layout.stick_part(self.system.reduced(saved.y))
        span = kernel_time - saved.time
        wait = self._stick_root(z, span)
        self._restart(saved)
        if wait > 0.0:
            self.stepper.advance(wait, self.point)

    def _stick_root(self, z: FloatArray, span: float) -> float:
        """Time of the stick flow from ``z`` to break-away, near ``span`` (the kernel's)."""

        def excess(t: float) -> float:
            reaction = self.flow.reaction(z, np.array([t]), self.point.ups)
            return float(reaction[0]) - self.threshold

        high = span + 1e-6
        if excess(0.0) >= 0.0:
            return 0.0
        if excess(high) < 0.0:
            wait = self.flow.break_away_time(z, self.point.ups, self.threshold, self.horizon)
            if wait is None:
                raise _LeftCycleError(STICKING, "the stick flow does not break away")
            return wait
        return float(brentq(excess, 0.0, high, xtol=1e-14))

    def reduced(self) -> FloatArray:
        """The reduced state now."""
        return self.system.reduced(self.stepper.state.y).copy()

    def bit_angle(self) -> float:
        """The bit angle now."""
        return float(self.system.bit_angle(self.stepper.state.y))


def _relative_distance(x: FloatArray, reference: FloatArray) -> float:
    scale = max(1.0, float(np.max(np.abs(reference))))
    return float(np.max(np.abs(x - reference))) / scale


def trace_cycle(
    system: DrillString, point: OperatingPoint, state: HybridState, settings: FamilySettings
) -> StartOutcome:
    """The stick-slip cycle the trajectory from ``state`` (already settled) lies on, or what
    it reaches instead (module docstring)."""
    tracer = _Tracer(system, point, state, settings)
    closest = math.inf
    try:
        tracer.next_break_away()
        for _ in range(settings.attempts):
            times = [tracer.stepper.state.time]
            angles = [tracer.bit_angle()]
            states = [tracer.reduced()]
            stops: list[float] = []
            for _ in range(settings.max_stick_phases):
                stops.append(tracer.next_break_away())
                times.append(tracer.stepper.state.time)
                angles.append(tracer.bit_angle())
                states.append(tracer.reduced())
                error = _relative_distance(states[-1], states[0])
                closest = min(closest, error)
                if error <= settings.return_tolerance:
                    return StartOutcome(STICK_SLIP, _cycle(system, point, times, stops, states,
                                                           angles))
    except _LeftCycleError as left:
        return StartOutcome(left.label, None, str(left))
    return StartOutcome(
        UNCLOSED, None,
        f"no return within {settings.max_stick_phases} stick phases in {settings.attempts} "
        f"tries (closest {closest:.3g})",
    )


def _cycle(
    system: DrillString, point: OperatingPoint, times: list[float], stops: list[float],
    states: list[FloatArray], angles: list[float],
) -> StickSlipCycle:
    durations = np.empty(2 * len(stops))
    durations[0::2] = np.array(stops) - np.array(times[:-1])
    durations[1::2] = np.array(times[1:]) - np.array(stops)
    period = times[-1] - times[0]
    return StickSlipCycle(
        point, system.layout, durations, np.array(states[:-1]),
        (angles[-1] - angles[0]) / period, _relative_distance(states[-1], states[0]),
    ).canonical()


# ---------------------------------------------------------------------------------------
# Many starts
# ---------------------------------------------------------------------------------------
def spread_starts(
    system: DrillString, point: OperatingPoint, count: int
) -> tuple[FloatArray, IntArray]:
    """``count`` starts spread over the basin slice of :func:`~.basins.default_slice`
    (a Halton sequence: the same starts every time), as kernel states and modes."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ParameterError(f"the number of starts must be an integer >= 1, got {count!r}")
    grid = default_slice(system, point, (2, 2))
    unit = qmc.Halton(d=2, scramble=False).random(count + 1)[1:]  # skip the corner (0, 0)
    speeds = grid.speed_range[0] + unit[:, 0] * (grid.speed_range[1] - grid.speed_range[0])
    scales = grid.twist_range[0] + unit[:, 1] * (grid.twist_range[1] - grid.twist_range[0])
    return slice_states(system, point, speeds, scales)


def simulated_cycles(
    system: DrillString,
    point: OperatingPoint,
    starts: tuple[FloatArray, IntArray],
    settings: FamilySettings | None = None,
    progress: ProgressCallback | None = None,
) -> list[StartOutcome]:
    """What each start (kernel states and modes) reaches; stick-slip starts carry one period
    of their cycle (module docstring). ``progress`` counts the starts done."""
    _check_point(system, point)
    rules = settings or FamilySettings()
    states, modes = _check_starts(system, starts)
    total = states.shape[0]
    if progress is not None:
        progress(0, total, f"settling {total} starts")
    outcome = classify_batch(system, point, states, modes, rules.basin_settings(system))
    codes = [BASIN_LABELS[int(code)] for code in outcome.codes]
    done = sum(label != STICK_SLIP for label in codes)
    if progress is not None:
        progress(done, total, f"{total - done} starts on stick-slip")
    results: list[StartOutcome] = []
    for label, row, mode in zip(codes, outcome.states, outcome.modes, strict=True):
        if label != STICK_SLIP:
            results.append(StartOutcome(label))
            continue
        state = HybridState(row.copy(), Mode(int(mode)))
        results.append(trace_cycle(system, point, state, rules))
        done += 1
        if progress is not None:
            progress(done, total, f"traced {results[-1].label}")
    return results


def _check_starts(
    system: DrillString, starts: tuple[FloatArray, IntArray]
) -> tuple[FloatArray, IntArray]:
    """Kernel states ``(B, state size)`` and modes ``(B,)`` with ``B >= 1``."""
    states = np.asarray(starts[0], dtype=np.float64)
    modes = np.asarray(starts[1], dtype=np.int64)
    if states.ndim != 2 or states.shape[0] < 1 or states.shape[1] != system.state_size:
        raise ParameterError(
            f"starts must be kernel states of shape (B >= 1, {system.state_size}), "
            f"got {states.shape}"
        )
    if modes.shape != states.shape[:1]:
        raise ParameterError(f"expected {states.shape[0]} modes, got shape {modes.shape}")
    return states, modes


def distinct_families(
    cycles: list[StickSlipCycle], settings: FamilySettings | None = None
) -> list[StickSlipCycle]:
    """One cycle per orbit, its ``starts`` the sum over the cycles that are that orbit; most
    reached first."""
    rules = settings or FamilySettings()
    families: list[StickSlipCycle] = []
    for cycle in cycles:
        for index, family in enumerate(families):
            if family.same_orbit(cycle, rules):
                families[index] = replace(family, starts=family.starts + cycle.starts)
                break
        else:
            families.append(cycle)
    return sorted(families, key=lambda f: (-f.starts, f.stick_phases, f.period))


@dataclass(frozen=True)
class FamilyCensus:
    """The distinct stable stick-slip families at one point and where every start went."""

    params: ModelParameters
    point: OperatingPoint
    families: tuple[StickSlipCycle, ...]
    counts: dict[str, int]  # starts per label of OUTCOMES
    reasons: tuple[str, ...] = field(default=())  # why starts were unclosed (distinct)

    @property
    def starts(self) -> int:
        """Number of starts."""
        return sum(self.counts.values())

    def to_document(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "n_pipes": self.params.n_pipes,
            "eps": self.point.eps,
            "ups": self.point.ups,
            "starts": self.starts,
            "counts": {str(label): count for label, count in self.counts.items()},
            "families": [family.to_document() for family in self.families],
            "unclosed_reasons": list(self.reasons),
        }


def stick_slip_families(
    system: DrillString,
    point: OperatingPoint,
    starts: tuple[FloatArray, IntArray] | int = DEFAULT_STARTS,
    settings: FamilySettings | None = None,
    progress: ProgressCallback | None = None,
) -> FamilyCensus:
    """The census at ``point`` from ``starts`` (kernel states and modes, or a number of
    starts spread by :func:`spread_starts`)."""
    _check_point(system, point)
    rules = settings or FamilySettings()
    batch = starts if isinstance(starts, tuple) else spread_starts(system, point, starts)
    outcomes = simulated_cycles(system, point, batch, rules, progress)
    counts = {label: sum(o.label == label for o in outcomes) for label in OUTCOMES}
    cycles = [o.cycle for o in outcomes if o.cycle is not None]
    reasons = tuple(sorted({o.reason for o in outcomes if o.label == UNCLOSED}))
    families = tuple(distinct_families(cycles, rules))
    return FamilyCensus(system.params, point, families, counts, reasons)


def _check_point(system: DrillString, point: OperatingPoint) -> None:
    if not isinstance(point, OperatingPoint):
        raise ParameterError(f"families need a torque-driven OperatingPoint, got {point!r}")
    if system.loop is not None:
        raise ParameterError("families are computed for a torque-driven string only")


# ---------------------------------------------------------------------------------------
# A grid of the Fig. 8 plane
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CensusTask:
    """One point of a grid census (a task for :func:`~.parallel.run_tasks`)."""

    params: ModelParameters
    point: OperatingPoint
    starts: int
    settings: FamilySettings


def census_task(task: CensusTask) -> FamilyCensus:
    """The census of one grid point."""
    return stick_slip_families(DrillString(task.params), task.point, task.starts, task.settings)


def family_census_grid(
    params: ModelParameters,
    eps_values: FloatArray,
    ups_values: FloatArray,
    starts: int = 16,
    settings: FamilySettings | None = None,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
) -> list[FamilyCensus]:
    """The census at every ``(eps, ups)`` of the grid (row-major: eps outer, ups inner), on
    ``executor`` (default: one after the other in this process)."""
    rules = settings or FamilySettings()
    eps_grid = [float(e) for e in np.atleast_1d(eps_values)]
    ups_grid = [float(u) for u in np.atleast_1d(ups_values)]
    if not eps_grid or not ups_grid:
        raise ParameterError("the grid needs at least one eps and one ups")
    tasks = [
        CensusTask(params, OperatingPoint(ups=u, eps=e), starts, rules)
        for e in eps_grid for u in ups_grid
    ]
    results: list[FamilyCensus | None] = [None] * len(tasks)
    if progress is not None:
        progress(0, len(tasks), "")
    for done, (index, census) in enumerate(
        run_tasks(census_task, tasks, executor or Executor(local="inline")), start=1
    ):
        results[index] = census
        if progress is not None:
            point = tasks[index].point
            progress(done, len(tasks), f"eps {point.eps:g}, ups {point.ups:g}: "
                     f"{len(census.families)} families")
    return [r for r in results if r is not None]
