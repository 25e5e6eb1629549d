"""Pacing of the simulator's steps against absolute wall-clock deadlines, with an injectable clock.

The schedule is anchored at a wall time and a simulated time; the step that brings the
simulated clock to ``c`` is due at ``anchor_wall + (c - anchor_ns) / factor``, so that
simulated time advances at ``factor`` times wall time however long single steps take.
A pause, a change of factor or rate, or falling more than :data:`MAX_LAG_S` behind
re-anchors the schedule at the present instead of catching up. The wall clock and the
waits are a :class:`WallClock` (``time.perf_counter`` and a ``threading.Event``); tests
pass a controlled clock and drive :meth:`PacedLoop.run_once` step by step.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from .simulator_window import SampleWindow

MAX_LAG_S = 0.5
"""When the loop falls this far (wall seconds) behind its deadlines it stops catching up
and re-anchors the schedule (counted as a resync)."""

SPIN_S = 1e-3
"""The loop sleeps until this long (at most a quarter of the period) before a deadline,
then spins to it: wake-ups from sleeps of several ms came up to 5 ms late on the reference
machine."""

PAUSED_POLL_S = 0.1
"""While paused the loop re-checks this often (a pause change also wakes it at once)."""

STATS_SAMPLES = 2000
"""Recent lateness samples kept for the percentiles in /diagnostics."""


class PacingClock(Protocol):
    """What the loop needs of the wall clock: read it, sleep interruptibly, spin to a time."""

    def now(self) -> float:
        """Wall time in seconds (monotonic)."""

    def sleep(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True when woken early (see :meth:`wake`)."""

    def spin_until(self, deadline: float) -> None:
        """Return at ``deadline`` (busy-waiting: more punctual than a sleep)."""

    def wake(self) -> None:
        """Interrupt the current or the next :meth:`sleep`."""


class WallClock:
    """The real clock: ``time.perf_counter`` and a ``threading.Event`` to be woken by."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def now(self) -> float:
        """``time.perf_counter()``."""
        return time.perf_counter()

    def sleep(self, seconds: float) -> bool:
        """Wait on the wake-up event for at most ``seconds``."""
        woken = self._event.wait(seconds)
        self._event.clear()
        return woken

    def spin_until(self, deadline: float) -> None:
        """Busy-wait: waking from a long sleep is late on a virtual machine."""
        while time.perf_counter() < deadline:
            pass

    def wake(self) -> None:
        """Set the wake-up event."""
        self._event.set()


@dataclass(frozen=True)
class Pace:
    """Where the simulation stands for the schedule: simulated clock, step and factor."""

    clock_ns: int
    period_ns: int
    real_time_factor: float

    @property
    def wall_period(self) -> float:
        """Wall seconds between steps (0 at real-time factor 0)."""
        factor = self.real_time_factor
        return 1e-9 * self.period_ns / factor if factor > 0.0 else 0.0


class Schedule:
    """Absolute deadlines anchored at (wall time, simulated time), and how late steps were."""

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self._lock = threading.Lock()
        self.anchor_wall = now()
        self.anchor_ns = 0
        self.overruns = 0
        self.resyncs = 0
        self.lateness = SampleWindow(STATS_SAMPLES)

    def reanchor(self, clock_ns: int) -> None:
        """Restart the deadlines from now at simulated time ``clock_ns``."""
        with self._lock:
            self.anchor_wall = self._now()
            self.anchor_ns = clock_ns

    def deadline(self, pace: Pace) -> float:
        """Wall time at which the step after ``pace.clock_ns`` is due (-inf at factor 0)."""
        if pace.real_time_factor == 0.0:
            return -math.inf
        with self._lock:
            due_ns = pace.clock_ns + pace.period_ns - self.anchor_ns
            return self.anchor_wall + 1e-9 * due_ns / pace.real_time_factor

    def record(self, lateness: float, pace: Pace) -> None:
        """Count a step that came ``lateness`` s after its deadline; resync when too late.

        ``pace`` is the pace after the step (its clock is the one to re-anchor at).
        """
        with self._lock:
            self.lateness.append(lateness)
            if lateness > pace.wall_period:
                self.overruns += 1
            if lateness <= MAX_LAG_S:
                return
            self.resyncs += 1
        self.reanchor(pace.clock_ns)

    def lateness_values(self) -> list[float]:
        """The recent lateness samples (s), oldest first (a copy)."""
        with self._lock:
            return [float(v) for v in self.lateness.values()]


class Steppable(Protocol):
    """The simulation as the loop sees it."""

    def pace(self) -> Pace | None:
        """The current pace (after applying pending settings); None while paused."""

    def paced_step(self) -> bool:
        """Advance one step and publish unless paused meanwhile; False when no step was made."""


class PacedLoop:
    """Calls ``target.paced_step`` at the schedule's deadlines until stopped."""

    def __init__(self, target: Steppable, clock: PacingClock, spin_s: float = SPIN_S) -> None:
        self.target = target
        self.clock = clock
        self.schedule = Schedule(clock.now)
        self._spin_s = spin_s
        self._stop = False

    def run_once(self) -> bool:
        """One pass: wait for the next deadline and step. True when a step was made.

        Returns without stepping while paused or when woken early (a pause, stop or
        pacing change re-plans the wait).
        """
        pace = self.target.pace()
        if pace is None:
            self.clock.sleep(PAUSED_POLL_S)
            return False
        deadline = self.schedule.deadline(pace)
        spin = min(self._spin_s, 0.25 * pace.wall_period)
        remaining = deadline - self.clock.now()
        if remaining > spin and self.clock.sleep(remaining - spin):
            return False
        self.clock.spin_until(deadline)
        if not self.target.paced_step():
            return False
        if deadline > -math.inf:
            after = self.target.pace()
            if after is not None:
                self.schedule.record(self.clock.now() - deadline, after)
        return True

    def run(self) -> None:
        """Run passes until :meth:`stop`."""
        while not self._stop:
            self.run_once()

    @property
    def stopped(self) -> bool:
        """Whether :meth:`stop` was called."""
        return self._stop

    def stop(self) -> None:
        """Make :meth:`run` return after the current pass."""
        self._stop = True
        self.clock.wake()

    def wake(self) -> None:
        """Re-plan the current wait (a pause, resume or pacing change)."""
        self.clock.wake()
