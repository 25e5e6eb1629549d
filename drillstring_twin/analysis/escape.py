"""Escape maneuvers: the least temporary change of the commands that takes the string from
stick-slip or sticking into the basin of constant rotation (issue 13).

At a fixed operating point inside a multistable region the commands change for a while
(the *pulse*), then return **exactly** to what they were. Families:

- ``torque_pulse``: the surface torque ``ups`` raised (torque-driven);
- ``wob_relief``: the weight on bit ``eps`` lowered (a lift-off), either drive;
- ``combined``: both at once, by the same relative size (torque-driven);
- ``speed_pulse``: the speed setpoint raised (speed-driven), as a **step**, no ramp: the
  state's setpoint is set to the pulse's and back afterwards (a batch holds its setpoint;
  a twin that ramps takes the pulse in and out a little later).

**Cost** = relative size x duration (model time); the size is ``|delta| / |command|``
(``combined``: the sum of both). The largest sizes come from :class:`ManeuverLimits`.

**Search.** A geometric grid per family: sizes ``r_top / ratio^k``, durations
``d_top / ratio^k`` (``d_top``: ``longest_duration`` slowest stick periods ``T_slow``,
at most ``max_duration``). Each size's pulse is advanced once with
:func:`~drillstring_twin.model.advance_batch` and snapshot at every duration; snapshots are
judged together at the original commands with :func:`.lookahead.follow` (in rounds of the
judge's horizon, dropping the members of cells already failed): a cell *succeeds* when
every member is certified ``constant_rotation``. Cells are judged in waves in order of
cost; the search stops after the first wave holding an accepted cell (every cheaper cell
has been judged, so it is a cheapest one), adding the dearer cells that refinement could
bring below it and whose cheaper neighbours succeeded. Each family's cheapest accepted
cell is then refined: ``refinements`` sizes spaced geometrically down to the next grid
size, judged together.

**Robustness.** A plan is executed some time after it was made, so every cell is judged
from ``phases`` states: the current state advanced at the original commands by
``k phase_span T_slow / phases`` (identical states merged: a stuck equilibrium has one).
**Margin:** a cell is *accepted* only when it and its two cheaper neighbours, the size
and the duration divided by ``ratio``, succeed from every phase, so a pulse executed
that much weaker or shorter still escapes. Cells on the grid's smallest size or
duration only serve as neighbours.

**Confirmation.** The chosen maneuver is run with the :class:`~.model.Stepper` (its own
step) from the current state: the pulse, then the original commands; it is ``confirmed``
when the end is inside the rotation's certified ellipsoid or :func:`~.model.classify`
calls a final window constant rotation.
"""

from __future__ import annotations

import math
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..model import (
    Commands,
    DrillString,
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    Regime,
    SIScale,
    SpeedPoint,
    Stepper,
    ZenoError,
    advance_batch,
    classify,
    simulate,
)
from ..model._jit import kernel_threads
from ..model.parameters import RPM_PER_RAD_S, check_finite, check_non_negative, check_positive
from .basins import UNRESOLVED, slowest_stick_period
from .boundaries import ROTATION
from .lookahead import FATES, PredictionSettings, certificates, follow

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ManeuverKind = Literal["torque_pulse", "wob_relief", "combined", "speed_pulse"]
TORQUE_FAMILIES: tuple[ManeuverKind, ...] = ("torque_pulse", "wob_relief", "combined")
SPEED_FAMILIES: tuple[ManeuverKind, ...] = ("speed_pulse", "wob_relief")
"""rad/s per rpm."""


@dataclass(frozen=True)
class ManeuverLimits:
    """Bounds of a pulse, nondimensional: the largest torque command (torque-driven), the
    smallest WOB, the largest speed setpoint (speed-driven), the longest pulse."""

    max_ups: float
    min_eps: float
    max_setpoint: float
    max_duration: float

    def __post_init__(self) -> None:
        check_finite("max_ups", self.max_ups)
        check_non_negative("min_eps", self.min_eps)
        check_non_negative("max_setpoint", self.max_setpoint)
        check_positive("max_duration", self.max_duration)

    def check(self, point: Commands) -> None:
        """ParameterError unless the current commands lie within the limits."""
        if point.eps < self.min_eps:
            raise ParameterError(f"the WOB {point.eps} is below the limit min_eps {self.min_eps}")
        if isinstance(point, OperatingPoint) and point.ups > self.max_ups:
            raise ParameterError(f"torque {point.ups} is above the limit max_ups {self.max_ups}")
        if isinstance(point, SpeedPoint) and point.setpoint > self.max_setpoint:
            raise ParameterError(
                f"the setpoint {point.setpoint} is above the limit max_setpoint "
                f"{self.max_setpoint}"
            )


def _check_count(name: str, value: object, least: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ParameterError(f"{name} must be an integer >= {least}, got {value!r}")


@dataclass(frozen=True)
class EscapeSettings:
    """The search (module docstring): grid points per axis, their geometric ``ratio`` (also
    the margin), the largest relative size, the longest duration and the span of the
    phases (in ``T_slow``), phases, refined sizes, cells per wave, the judge (None: horizon
    ``T_slow`` in 8 pieces, up to 6 ``T_slow``), the confirmation run after the pulse (in
    ``T_slow``), the families searched (None: every family of the string's drive) and
    whether the batches run on the calling thread alone (``serial``: the many small
    batches gain little from a second core, lose much when it is busy, e.g. with the
    twin). The defaults suit the paper's torque-driven strings; under a speed loop whose
    ``T_slow`` is far below its stick-slip period (land_3000m, stiff PI: 1.8 s against
    5.3 s) the grid, the phases' span and the judge must be longer (see the tests)."""

    sizes: int = 8
    durations: int = 9
    ratio: float = 1.5
    largest_size: float = 1.0
    longest_duration: float = 2.0
    phases: int = 8
    phase_span: float = 1.0
    refinements: int = 3
    wave: int = 16
    judge: PredictionSettings | None = None
    confirm_periods: float = 10.0
    families: tuple[ManeuverKind, ...] | None = None
    serial: bool = True

    def __post_init__(self) -> None:
        for name, least in (("sizes", 2), ("durations", 2), ("phases", 1), ("wave", 1)):
            _check_count(name, getattr(self, name), least)
        _check_count("refinements", self.refinements, 0)
        if check_positive("ratio", self.ratio) <= 1.0:
            raise ParameterError(f"ratio must be > 1, got {self.ratio}")
        check_positive("largest_size", self.largest_size)
        check_positive("longest_duration", self.longest_duration)
        check_positive("phase_span", self.phase_span)
        check_positive("confirm_periods", self.confirm_periods)
        if self.families is not None and (not self.families or any(
                kind not in (*TORQUE_FAMILIES, *SPEED_FAMILIES) for kind in self.families)):
            raise ParameterError(f"families must name maneuver kinds, got {self.families!r}")

    def searched(self, point: Commands) -> tuple[ManeuverKind, ...]:
        """The families searched at ``point`` (ParameterError if one needs the other drive)."""
        torque = isinstance(point, OperatingPoint)
        allowed = TORQUE_FAMILIES if torque else SPEED_FAMILIES
        for kind in self.families or ():
            if kind not in allowed:
                drive = "torque" if torque else "speed"
                raise ParameterError(f"{kind} needs the other drive (this one is {drive})")
        return self.families or allowed

    def judging(self, period: float) -> PredictionSettings:
        """The judge's settings for a string of slowest stick period ``period``."""
        if self.judge is not None:
            return self.judge
        return PredictionSettings(horizon=period, horizon_limit=6.0 * period, chunks=8)


@dataclass(frozen=True)
class Maneuver:
    """A pulse: what is added to the torque and setpoint and removed from the WOB during
    ``duration`` (model time), its cost and whether the stepper confirmed it."""

    kind: ManeuverKind
    torque_change: float
    wob_change: float
    speed_change: float
    duration: float
    cost: float
    confirmed: bool

    def schedule(self, point: Commands) -> tuple[tuple[float, Commands], tuple[float, Commands]]:
        """(duration, commands) pairs: the pulse, then ``point`` itself for ever."""
        return (self.duration, self.pulse(point)), (math.inf, point)

    def pulse(self, point: Commands) -> Commands:
        """The commands during the pulse, from the current commands ``point``."""
        if isinstance(point, OperatingPoint):
            if self.speed_change:
                raise ParameterError("a speed pulse needs SpeedPoint commands")
            return OperatingPoint(point.ups + self.torque_change, point.eps - self.wob_change)
        if self.torque_change:
            raise ParameterError(f"a {self.kind} needs OperatingPoint commands")
        return SpeedPoint(point.setpoint + self.speed_change, point.eps - self.wob_change)

    def amount_si(self, scale: SIScale) -> float:
        """The main size in SI: N m (torque pulse, combined), N (WOB relief), rad/s."""
        if self.kind in ("torque_pulse", "combined"):
            return scale.torque_to_si(self.torque_change)
        if self.kind == "wob_relief":
            return scale.wob_to_si(self.wob_change)
        return scale.speed_to_si(self.speed_change)

    def describe(self, scale: SIScale) -> str:
        """In words, e.g. ``lift WOB by 4.2 kN for 12 s``."""
        parts = []
        if self.torque_change:
            torque = scale.torque_to_si(self.torque_change)
            parts.append(f"raise the surface torque by {torque:.0f} N m")
        if self.wob_change:
            parts.append(f"lift WOB by {scale.wob_to_si(self.wob_change) / 1e3:.1f} kN")
        if self.speed_change:
            rpm = scale.speed_to_si(self.speed_change) * RPM_PER_RAD_S
            parts.append(f"raise the speed by {rpm:.1f} rpm")
        return f"{' and '.join(parts)} for {scale.time_to_si(self.duration):.1f} s"


def _largest_size(kind: ManeuverKind, point: Commands, limits: ManeuverLimits) -> float:
    """The largest relative size the limits allow (0: none)."""
    wob = 1.0 - limits.min_eps / point.eps if point.eps > 0.0 else 0.0
    if isinstance(point, OperatingPoint):
        torque = (limits.max_ups - point.ups) / abs(point.ups) if point.ups else 0.0
        return {"torque_pulse": torque, "wob_relief": wob, "combined": min(torque, wob)}[kind]
    if kind == "speed_pulse":
        return (limits.max_setpoint - point.setpoint) / point.setpoint if point.setpoint else 0.0
    return wob


def pulse_commands(kind: ManeuverKind, size: float, point: Commands) -> Commands:
    """The commands of a pulse of relative ``size`` of family ``kind``."""
    if isinstance(point, OperatingPoint):
        torque = size * abs(point.ups) if kind in ("torque_pulse", "combined") else 0.0
        wob = size * point.eps if kind in ("wob_relief", "combined") else 0.0
        return OperatingPoint(point.ups + torque, max(point.eps - wob, 0.0))
    if kind == "speed_pulse":
        return SpeedPoint(point.setpoint * (1.0 + size), point.eps)
    return SpeedPoint(point.setpoint, max(point.eps * (1.0 - size), 0.0))


def _maneuver(kind: ManeuverKind, size: float, duration: float, point: Commands,
              confirmed: bool = False) -> Maneuver:
    pulse = pulse_commands(kind, size, point)
    torque = speed = 0.0
    if isinstance(pulse, OperatingPoint) and isinstance(point, OperatingPoint):
        torque = pulse.ups - point.ups
    if isinstance(pulse, SpeedPoint) and isinstance(point, SpeedPoint):
        speed = pulse.setpoint - point.setpoint
    cost = (2.0 if kind == "combined" else 1.0) * size * duration
    return Maneuver(kind, torque, point.eps - pulse.eps, speed, duration, cost, confirmed)


def _hold_setpoint(system: DrillString, states: FloatArray, point: Commands) -> FloatArray:
    """``states`` holding ``point``'s setpoint (a step; a torque-driven string: unchanged)."""
    if isinstance(point, SpeedPoint):
        states = states.copy()
        states[:, system.layout.setpoint] = point.setpoint
    return states


def phase_states(system: DrillString, state: HybridState, point: Commands, phases: int,
                 span: float, max_step: float) -> tuple[FloatArray, IntArray]:
    """The current state advanced at ``point`` by ``k span / phases`` (module docstring);
    states equal to an earlier one are merged."""
    states = [state.y.copy()]
    modes = [int(state.mode)]
    y, mode = state.y[None, :].copy(), np.array([int(state.mode)], dtype=np.int64)
    for _ in range(phases - 1):
        result = advance_batch(system, y, mode, point, span / phases, max_step)
        y, mode = result.y, result.mode
        scale = max(1.0, float(np.max(np.abs(system.reduced(y[0])))))
        if not any(m == int(mode[0]) and float(np.max(np.abs(
                system.reduced(y[0]) - system.reduced(s)))) <= 1e-9 * scale
                for s, m in zip(states, modes, strict=True)):
            states.append(y[0].copy())
            modes.append(int(mode[0]))
    return np.array(states), np.array(modes, dtype=np.int64)


class _PulseRow:
    """The phase states under one pulse, advanced lazily to each duration of the grid."""

    def __init__(self, system: DrillString, start: tuple[FloatArray, IntArray],
                 pulse: Commands, durations: FloatArray, max_step: float) -> None:
        self.system, self.pulse, self.durations, self.max_step = system, pulse, durations, max_step
        self.states = _hold_setpoint(system, start[0], pulse)
        self.modes = start[1].copy()
        self.ok = np.ones(self.modes.size, dtype=np.bool_)
        self.snapshots: list[tuple[FloatArray, IntArray, NDArray[np.bool_]]] = []

    def snapshot(self, index: int) -> tuple[FloatArray, IntArray, NDArray[np.bool_]]:
        """States, modes and health after the pulse of duration ``durations[index]``."""
        while len(self.snapshots) <= index:
            done = self.durations[len(self.snapshots) - 1] if self.snapshots else 0.0
            result = advance_batch(
                self.system, self.states, self.modes, self.pulse,
                float(self.durations[len(self.snapshots)] - done), self.max_step,
            )
            self.states, self.modes = result.y, result.mode
            self.ok = self.ok & (result.status == 0)
            self.snapshots.append((self.states.copy(), self.modes.copy(), self.ok.copy()))
        return self.snapshots[index]


@dataclass(frozen=True)
class Candidate:
    """One grid cell of the search: family, relative size, duration, cost, and whether it
    succeeded from every phase and was accepted (with its cheaper neighbours)."""

    kind: ManeuverKind
    size: float
    duration: float
    cost: float
    succeeded: bool
    accepted: bool


class _Search:
    """The state of one search: phases, pulse rows, judged cells."""

    def __init__(self, system: DrillString, state: HybridState, point: Commands,
                 limits: ManeuverLimits, settings: EscapeSettings,
                 attractors: frozenset[str] | None) -> None:
        self.system, self.point, self.settings = system, point, settings
        self.attractors = attractors
        period = slowest_stick_period(system)
        self.judge = settings.judging(period)
        self.start = phase_states(system, state, point, settings.phases,
                                  settings.phase_span * period, self.judge.max_step)
        top = min(settings.longest_duration * period, limits.max_duration)
        self.durations = top / settings.ratio ** np.arange(settings.durations - 1, -1, -1.0)
        families = settings.searched(point)
        self.sizes: dict[ManeuverKind, FloatArray] = {}
        for kind in families:
            largest = min(settings.largest_size, _largest_size(kind, point, limits))
            if largest > 0.0:
                self.sizes[kind] = largest / settings.ratio ** np.arange(
                    settings.sizes - 1, -1, -1.0)
        self.rows: dict[tuple[ManeuverKind, float], _PulseRow] = {}
        self.success: dict[tuple[ManeuverKind, float, int], bool] = {}

    def row(self, kind: ManeuverKind, size: float) -> _PulseRow:
        """The pulse row of ``kind`` at ``size`` (made on first use)."""
        key = (kind, size)
        if key not in self.rows:
            self.rows[key] = _PulseRow(
                self.system, self.start, pulse_commands(kind, size, self.point),
                self.durations, self.judge.max_step,
            )
        return self.rows[key]

    def judge_cells(self, cells: list[tuple[ManeuverKind, float, int]]) -> None:
        """Judge every cell not judged yet, with :func:`follow` at the original commands, in
        rounds of the judge's horizon up to its limit. Each cell's first phase leads by one
        round; the members of a cell that has already failed are dropped (most cells fail,
        and a failure is decided within a round)."""
        cells = [c for c in dict.fromkeys(cells) if c not in self.success]
        if not cells:
            return
        snaps = [self.row(kind, size).snapshot(index) for kind, size, index in cells]
        states = _hold_setpoint(self.system, np.concatenate([s[0] for s in snaps]), self.point)
        modes = np.concatenate([s[1] for s in snaps])
        healthy = np.concatenate([s[2] for s in snaps])
        phases = self.start[1].size
        owner = np.repeat(np.arange(len(cells)), phases)
        starts = np.tile(np.minimum(np.arange(phases), 1), len(cells))
        codes = np.full(owner.size, FATES.index(UNRESOLVED), dtype=np.int64)
        rounds = max(1, math.ceil(self.judge.limit / self.judge.horizon - 1e-9))
        piece = replace(self.judge, horizon_limit=None)
        for done in range(rounds + 1):
            failed = np.zeros(len(cells), dtype=np.bool_)
            failed[owner[~healthy | ((codes != FATES.index(ROTATION))
                                      & (codes != FATES.index(UNRESOLVED)))]] = True
            active = np.flatnonzero((codes == FATES.index(UNRESOLVED)) & ~failed[owner]
                                    & (starts <= done) & (done - starts < rounds))
            if active.size == 0:
                break
            part_states, part_modes = states[active], modes[active]
            fates = follow(self.system, part_states, part_modes, self.point, piece,
                           self.attractors)
            states[active], modes[active], codes[active] = part_states, part_modes, fates.codes
        rotating = healthy & (codes == FATES.index(ROTATION))
        for k, cell in enumerate(cells):
            self.success[cell] = bool(np.all(rotating[owner == k]))

    def accepted(self, kind: ManeuverKind, size: float, below: float, index: int) -> bool:
        """Whether the judged cell and its cheaper neighbours (size ``below``, duration
        ``index - 1``) succeeded."""
        return index > 0 and all(
            self.success.get(cell, False)
            for cell in ((kind, size, index), (kind, below, index), (kind, size, index - 1))
        )

    def cost(self, kind: ManeuverKind, size: float, index: int) -> float:
        """Cost of a cell (module docstring)."""
        return (2.0 if kind == "combined" else 1.0) * size * float(self.durations[index])

    def grid(self) -> list[tuple[ManeuverKind, int, int]]:
        """Every grid cell as (family, size index, duration index), cheapest first (ties:
        the shorter duration first)."""
        cells = [(kind, i, j) for kind, sizes in self.sizes.items()
                 for i in range(sizes.size) for j in range(self.durations.size)]
        return sorted(cells, key=lambda c: (self.cost(c[0], self.size(c[0], c[1]), c[2]), c[2]))

    def size(self, kind: ManeuverKind, index: int) -> float:
        """The grid's size ``index`` of ``kind``."""
        return float(self.sizes[kind][index])

    def grid_accepted(self, kind: ManeuverKind, i: int, j: int) -> bool:
        """:meth:`accepted` for a grid cell (its smaller size is the grid's)."""
        return i > 0 and self.accepted(kind, self.size(kind, i), self.size(kind, i - 1), j)


def _grid_search(search: _Search, exhaustive: bool) -> list[Candidate]:
    """Judge the grid in waves of cost until one holds an accepted cell, then the dearer
    cells that refinement could still bring below it and whose cheaper neighbours
    succeeded (``exhaustive``: the whole grid); the candidates judged."""
    cells = search.grid()

    def cost(cell: tuple[ManeuverKind, int, int]) -> float:
        return search.cost(cell[0], search.size(cell[0], cell[1]), cell[2])

    def judge(wave: list[tuple[ManeuverKind, int, int]]) -> None:
        search.judge_cells([(kind, search.size(kind, i), j) for kind, i, j in wave])
        judged.extend(wave)

    judged: list[tuple[ManeuverKind, int, int]] = []
    position = 0
    while position < len(cells):
        wave = cells[position : position + search.settings.wave]
        position += len(wave)
        judge(wave)
        if not exhaustive and any(search.grid_accepted(*cell) for cell in wave):
            least = min(cost(c) for c in wave if search.grid_accepted(*c))
            steps = search.settings.refinements
            reach = search.settings.ratio ** (steps / (steps + 1))
            judge([(kind, i, j) for kind, i, j in cells[position:]
                   if cost((kind, i, j)) < reach * least and i > 0 and j > 0
                   and search.success[(kind, search.size(kind, i - 1), j)]
                   and search.success[(kind, search.size(kind, i), j - 1)]])
            break
    return [
        Candidate(kind, search.size(kind, i), float(search.durations[j]), cost((kind, i, j)),
                  search.success[(kind, search.size(kind, i), j)],
                  search.grid_accepted(kind, i, j))
        for kind, i, j in judged
    ]


def _refine(search: _Search, best: list[Candidate]) -> list[Candidate]:
    """Refine the size of each family's cheapest accepted cell that could beat the overall
    cheapest (refinement divides a cost by ``ratio^(refinements / (refinements + 1))`` at
    most): ``refinements`` sizes spaced geometrically between it and the next smaller
    grid size, judged together (with their cheaper neighbours) in one round. The accepted
    ones."""
    ratio = search.settings.ratio
    steps = search.settings.refinements
    least = min(c.cost for c in best)
    tests: list[tuple[ManeuverKind, float, int]] = []
    for kind in search.sizes:
        found = [c for c in best if c.kind == kind]
        top = min(found, key=lambda c: c.cost) if found else None
        if top is not None and top.cost < ratio ** (steps / (steps + 1)) * least:
            index = int(np.flatnonzero(search.durations == top.duration)[0])
            tests.extend((kind, top.size / ratio ** (k / (steps + 1)), index)
                         for k in range(1, steps + 1))
    search.judge_cells([cell for kind, size, j in tests for cell in (
        (kind, size, j), (kind, size / ratio, j), (kind, size, j - 1))])
    return [
        Candidate(kind, size, float(search.durations[j]), search.cost(kind, size, j), True, True)
        for kind, size, j in tests if search.accepted(kind, size, size / ratio, j)
    ]


def confirm(system: DrillString, state: HybridState, point: Commands, maneuver: Maneuver,
            periods: float = 10.0) -> bool:
    """Whether the stepper, from ``state``, through the pulse and then at ``point`` for up
    to ``periods`` ``T_slow``, ends certified in rotation or classified constant rotation
    over a final window of one ``T_slow``."""
    period = slowest_stick_period(system)
    pulse = maneuver.pulse(point)
    start = state.copy()
    layout = system.layout
    if isinstance(pulse, SpeedPoint):
        start.y[layout.setpoint] = pulse.setpoint  # a step, no ramp (module docstring)
    stepper = Stepper(system, start)
    rotation = certificates(system, point).rotation
    try:
        stepper.advance(maneuver.duration, pulse)
        if isinstance(point, SpeedPoint):
            stepper.state.y[layout.setpoint] = point.setpoint
        for _ in range(max(1, round(8 * periods))):
            stepper.advance(period / 8.0, point)
            state_now = stepper.state
            if rotation is not None and state_now.mode == Mode.SLIP_FORWARD and bool(
                    rotation.contains(state_now.y[None, :])[0]):
                return True
    except ZenoError:
        return False
    interval = period / 400.0
    window = simulate(system, stepper.state, point, stepper.state.time + period, interval)
    return window.status == 0 and classify(
        window.bit_speed, interval).regime == Regime.CONSTANT_ROTATION


def _search_threads(serial: bool) -> AbstractContextManager[None]:
    """The search's batches on the calling thread alone while ``serial``."""
    return kernel_threads(1) if serial else nullcontext()


def _search(system: DrillString, state: HybridState, point: Commands, limits: ManeuverLimits,
            settings: EscapeSettings | None, attractors: frozenset[str] | None) -> _Search:
    """Validate the inputs (ParameterError) and set the search up."""
    if not isinstance(system, DrillString):
        raise ParameterError(f"system must be a DrillString, got {type(system).__name__}")
    if not isinstance(limits, ManeuverLimits):
        raise ParameterError(f"limits must be ManeuverLimits, got {type(limits).__name__}")
    system.check_commands(point)
    limits.check(point)
    if not isinstance(state, HybridState):
        raise ParameterError(f"state must be a HybridState, got {type(state).__name__}")
    try:
        state = HybridState(np.array(state.y, dtype=np.float64), Mode(int(state.mode)))
        system.check_state(state.y, state.mode)
    except (ValueError, TypeError) as error:
        raise ParameterError(f"the state is not a state of this string: {error}") from None
    if isinstance(point, SpeedPoint) and state.y[system.layout.setpoint] != point.setpoint:
        raise ParameterError(
            f"the state holds the setpoint {state.y[system.layout.setpoint]}, the commands "
            f"{point.setpoint}: plan from a state that has taken the setpoint in"
        )
    return _Search(system, state, point, limits, settings or EscapeSettings(), attractors)


def search_escape(system: DrillString, state: HybridState, point: Commands,
                  limits: ManeuverLimits, settings: EscapeSettings | None = None,
                  attractors: frozenset[str] | None = None, exhaustive: bool = True,
                  ) -> list[Candidate]:
    """The grid of the search (module docstring), judged: every cell when ``exhaustive``,
    else in waves of cost up to the first accepted cell; cheapest first."""
    search = _search(system, state, point, limits, settings, attractors)
    with _search_threads(search.settings.serial):
        return _grid_search(search, exhaustive)


def plan_escape(system: DrillString, state: HybridState, point: Commands,
                limits: ManeuverLimits, settings: EscapeSettings | None = None,
                attractors: frozenset[str] | None = None) -> Maneuver | None:
    """The least-cost accepted maneuver from ``state`` at the commands ``point`` (module
    docstring), refined and checked with the stepper; None if no cell within the limits is
    accepted. ``attractors``: what a boundary map claims at ``point`` (see
    :func:`.lookahead.follow`). Call it when the rig is in, or bound for, stick-slip or
    sticking; from a state already bound for rotation the cheapest cell wins all the same.
    """
    search = _search(system, state, point, limits, settings, attractors)
    with _search_threads(search.settings.serial):
        accepted = [c for c in _grid_search(search, exhaustive=False) if c.accepted]
        if not accepted:
            return None
        best = min(accepted + _refine(search, accepted), key=lambda c: c.cost)
    maneuver = _maneuver(best.kind, best.size, best.duration, point)
    confirmed = confirm(system, state, point, maneuver, search.settings.confirm_periods)
    return _maneuver(best.kind, best.size, best.duration, point, confirmed)
