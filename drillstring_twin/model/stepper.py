"""Time stepping of the hybrid system: a real-time stepper, ``simulate`` and a batch mode.

A speed-driven string ramps its setpoint towards the commanded one at the loop's rate
limit: the stepper cuts an interval where the ramp arrives, so the ramp is exact (a
setpoint state that moves at a constant rate, then stays), and integrates with steps no
longer than the loop's :attr:`~.hybrid.DrillString.stable_step`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import kernel
from .hybrid import Commands, DrillString, EventKind, HybridState, Mode, OperatingPoint, SpeedPoint
from .parameters import ModelParameters, ParameterError, check_positive

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_STEP = 2e-3
"""Default integration step (nondimensional time): the stick-slip period of Fig. 3 is then
converged to about 1e-10 (see ``bench/bench_model.py``)."""

DEFAULT_EVENT_LIMIT = 10_000
"""Most events allowed in one call of :meth:`Stepper.advance` before it reports Zeno chatter."""


class ZenoError(RuntimeError):
    """More mode switches in one interval than the event limit: chattering or a Zeno sequence."""


@dataclass(frozen=True)
class Event:
    """A mode switch at time ``time``."""

    time: float
    kind: EventKind


class Stepper:
    """Advances one hybrid state by fixed output intervals, for real-time use.

    Commands may change between calls; a call integrates with steps of at most ``max_step``
    that end exactly on the interval's end, and handles any number of events inside it.
    """

    def __init__(
        self,
        system: DrillString,
        state: HybridState,
        max_step: float = DEFAULT_STEP,
        event_limit: int = DEFAULT_EVENT_LIMIT,
    ) -> None:
        system.check_state(state.y, state.mode)
        if isinstance(event_limit, bool) or not isinstance(event_limit, int) or event_limit < 1:
            raise ParameterError(f"event_limit must be an integer >= 1, got {event_limit!r}")
        self.system = system
        self.state = state.copy()
        self.max_step = check_positive("max_step", max_step)
        self._step = min(self.max_step, system.stable_step)
        self._log = kernel.EventLog(np.empty(event_limit), np.empty(event_limit, dtype=np.int64))

    def advance(self, interval: float, point: Commands) -> list[Event]:
        """Advance by ``interval`` at the commands ``point`` (an OperatingPoint when
        torque-driven, a SpeedPoint when speed-driven); return the events.

        On a Zeno error the state is left as it was before the call.
        """
        check_positive("interval", interval)
        self.system.check_commands(point)
        y = self.state.y.copy()
        mode = int(self.state.mode)
        t0 = self.state.time
        events: list[Event] = []
        t = t0
        for duration, drive, arrived in self._pieces(interval, point):
            system = self.system
            mode, n_events, status = kernel.advance(
                y, mode, t, t + duration, self._step, drive, point.eps,
                system.kernel, system.kernel_loop, self._log,
            )
            if status == kernel.STATUS_EVENT_LIMIT:
                raise ZenoError(
                    f"more than {self._log.time.size} mode switches between tau = {t:.9g} "
                    f"and {t + duration:.9g} ({_describe(point)})"
                )
            if arrived is not None:
                y[self.system.layout.setpoint] = arrived  # the ramp ends exactly on target
            events.extend(
                Event(float(self._log.time[i]), EventKind(int(self._log.kind[i])))
                for i in range(n_events)
            )
            t += duration
        self.state = HybridState(y, Mode(mode), t0 + interval)
        return events

    def _pieces(self, interval: float, point: Commands) -> list[tuple[float, float, float | None]]:
        """The interval as (duration, drive, setpoint reached at its end or None) pieces: one
        piece at the torque ``ups``; for a speed loop, the setpoint's ramp and its rest."""
        if isinstance(point, OperatingPoint):
            return [(interval, point.ups, None)]
        assert self.system.loop is not None
        current = float(self.state.y[self.system.layout.setpoint])
        gap = point.setpoint - current
        if gap == 0.0:
            return [(interval, 0.0, None)]
        rate = math.copysign(self.system.loop.speed_ramp, gap)
        arrival = gap / rate
        if arrival >= interval:
            return [(interval, rate, None)]
        return [(arrival, rate, point.setpoint), (interval - arrival, 0.0, None)]


@dataclass
class Trajectory:
    """Result of :func:`simulate` (field names after ``scipy.integrate.solve_ivp``)."""

    t: FloatArray  # (T,) sample times
    y: FloatArray  # (T, state size) kernel states
    mode: IntArray  # (T,) mode at each sample
    events: list[Event]
    system: DrillString
    point: Commands
    final: HybridState
    status: int = 0
    message: str = "reached t_end"
    extras: dict[str, float] = field(default_factory=dict)

    @property
    def bit_speed(self) -> FloatArray:
        """Bit speed at the samples."""
        return np.asarray(self.system.bit_speed(self.y))

    @property
    def speeds(self) -> FloatArray:
        """All disk speeds at the samples, shape (T, N)."""
        return self.system.speeds(self.y)

    def mean_bit_speed(self, t_from: float | None = None) -> float:
        """Eq. (9): mean bit speed over ``[t_from, t_end]`` (default: the whole run).

        Computed exactly as the bit's angle gained divided by the time.
        """
        index = 0 if t_from is None else int(np.searchsorted(self.t, t_from))
        index = min(index, self.t.size - 2)
        angle = np.asarray(self.system.bit_angle(self.y))
        return float((angle[-1] - angle[index]) / (self.t[-1] - self.t[index]))

    def stick_slip_period(self, t_from: float | None = None) -> float:
        """Mean time between successive stops (slip -> stick events) after ``t_from``
        (NaN with fewer than two stops): the period of a stick-slip cycle."""
        start = self.t[0] if t_from is None else t_from
        stops = [e.time for e in self.events if e.kind == EventKind.STOP and e.time >= start]
        return float(np.mean(np.diff(stops))) if len(stops) >= 2 else float("nan")

    def motor_torque(self) -> FloatArray:
        """The top drive's motor torque at the samples (speed-driven strings only)."""
        return np.array([self.system.motor_torque(row) for row in self.y])

    def bit_torque(self) -> FloatArray:
        """Torque on bit at the samples (friction in slip, reaction in stick)."""
        return np.array(
            [
                self.system.bit_torque(row, Mode(int(m)), self.point.eps)
                for row, m in zip(self.y, self.mode, strict=True)
            ]
        )


def simulate(
    system: DrillString,
    initial: HybridState,
    point: Commands,
    t_end: float,
    output_interval: float = 0.01,
    max_step: float = DEFAULT_STEP,
) -> Trajectory:
    """Integrate from ``initial`` to ``t_end`` and sample every ``output_interval``.

    Returns the sampled trajectory and the event log; a Zeno sequence ends the run early
    with ``status = 1`` and a message.
    """
    return next(simulate_pieces(system, initial, point, t_end, output_interval, max_step))


def simulate_pieces(
    system: DrillString,
    initial: HybridState,
    point: Commands,
    t_end: float,
    output_interval: float = 0.01,
    max_step: float = DEFAULT_STEP,
    piece_intervals: int | None = None,
) -> Iterator[Trajectory]:
    """:func:`simulate` in pieces of at most ``piece_intervals`` output intervals (all in one
    piece by default), for runs too long to hold in memory.

    Each piece is a trajectory from its own start, which is the last sample of the piece
    before, with the events inside it; the samples are those :func:`simulate` takes. A Zeno
    sequence ends the last piece with ``status = 1``.
    """
    check_positive("t_end", t_end - initial.time)
    check_positive("output_interval", output_interval)
    n_intervals = max(1, int(np.ceil((t_end - initial.time) / output_interval - 1e-9)))
    interval = (t_end - initial.time) / n_intervals
    per_piece = n_intervals if piece_intervals is None else piece_intervals
    if isinstance(per_piece, bool) or not isinstance(per_piece, int) or per_piece < 1:
        raise ParameterError(f"piece_intervals must be an integer >= 1, got {piece_intervals!r}")
    stepper = Stepper(system, initial, max_step)
    remaining = n_intervals
    while remaining > 0:
        start = stepper.state.copy()
        times = [start.time]
        states = [start.y.copy()]
        modes = [int(start.mode)]
        events: list[Event] = []
        status, message = 0, ""
        for _ in range(min(per_piece, remaining)):
            try:
                events.extend(stepper.advance(interval, point))
            except ZenoError as error:
                status, message = 1, str(error)
                break
            times.append(stepper.state.time)
            states.append(stepper.state.y.copy())
            modes.append(int(stepper.state.mode))
        remaining = 0 if status else remaining - (len(times) - 1)
        if not status:
            message = "reached t_end" if remaining == 0 else "continues in the next piece"
        yield Trajectory(
            np.array(times),
            np.array(states),
            np.array(modes, dtype=np.int64),
            events,
            system,
            point,
            stepper.state.copy(),
            status,
            message,
        )


@dataclass
class BatchResult:
    """Final states of :func:`advance_batch`, with per-trajectory event counts by kind."""

    y: FloatArray  # (B, state size)
    mode: IntArray  # (B,)
    event_counts: IntArray  # (B, number of event kinds)
    status: IntArray  # (B,) 0 ok, 1 event limit reached


def advance_batch(
    system: DrillString,
    states: FloatArray,
    modes: IntArray,
    point: Commands,
    duration: float,
    max_step: float = DEFAULT_STEP,
    event_limit: int = DEFAULT_EVENT_LIMIT,
) -> BatchResult:
    """Advance many initial conditions together over ``duration`` (on all cores).

    Each trajectory follows exactly the arithmetic of :class:`Stepper`. A speed-driven
    string's states must hold the commanded setpoint already (no ramp in a batch).
    """
    check_positive("duration", duration)
    system.check_commands(point)
    states = np.array(states, dtype=np.float64, copy=True)
    modes = np.array(modes, dtype=np.int64, copy=True)
    if states.ndim != 2 or states.shape[1] != system.state_size or modes.shape != states.shape[:1]:
        raise ParameterError(
            f"expected states of shape (B, {system.state_size}) and modes of shape (B,)"
        )
    for row, mode in zip(states, modes, strict=True):
        system.check_state(row, Mode(int(mode)))
    drive = point.ups if isinstance(point, OperatingPoint) else 0.0
    if isinstance(point, SpeedPoint) and np.any(
        states[:, system.layout.setpoint] != point.setpoint
    ):
        raise ParameterError(
            f"every state of a batch must hold the setpoint {point.setpoint} already"
        )
    counts = np.zeros((states.shape[0], len(EventKind)), dtype=np.int64)
    status = np.zeros(states.shape[0], dtype=np.int64)
    kernel.advance_batch(
        states, modes, duration, min(max_step, system.stable_step), drive, point.eps,
        system.kernel, system.kernel_loop, event_limit, kernel.BatchOutcome(counts, status),
    )
    return BatchResult(states, modes, counts, status)


def _describe(point: Commands) -> str:
    if isinstance(point, OperatingPoint):
        return f"ups = {point.ups}, eps = {point.eps}"
    return f"setpoint = {point.setpoint}, eps = {point.eps}"


def drill_string(n_pipes: int = 1, **overrides: float) -> DrillString:
    """Shortcut: the Table 1 string with ``n_pipes`` pipes and any parameter overridden."""
    return DrillString(ModelParameters(n_pipes, **overrides))
