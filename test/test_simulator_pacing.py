"""The simulator's paced loop against a controlled clock, and its command inbox (no ROS).

Time here is a :class:`ManualClock`: a sleep advances it by exactly the time asked for
and a spin jumps to the deadline, so every schedule is checked to the nanosecond.
"""

from __future__ import annotations

import math

import pytest

from drillstring_twin.nodes.simulator_inbox import Command, CommandInbox
from drillstring_twin.nodes.simulator_pacing import (
    MAX_LAG_S,
    PAUSED_POLL_S,
    Pace,
    PacedLoop,
    WallClock,
)

PERIOD_NS = 10_000_000  # 100 Hz of simulated time


class ManualClock:
    """A wall clock that moves only when the loop sleeps or spins (or a test moves it)."""

    def __init__(self, start: float = 1000.0) -> None:
        self.t = start
        self.sleeps: list[float] = []
        self._woken = False

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> bool:
        if self._woken:
            self._woken = False
            return True
        self.sleeps.append(seconds)
        self.t += seconds
        return False

    def spin_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)

    def wake(self) -> None:
        self._woken = True


class FakeSimulation:
    """A target that records the wall time of each step; a step may cost wall time."""

    def __init__(self, clock: ManualClock, factor: float) -> None:
        self.clock = clock
        self.factor = factor
        self.clock_ns = 0
        self.paused = False
        self.step_cost = 0.0
        self.step_times: list[float] = []

    def pace(self) -> Pace | None:
        return None if self.paused else Pace(self.clock_ns, PERIOD_NS, self.factor)

    def paced_step(self) -> bool:
        self.step_times.append(self.clock.t)
        self.clock.t += self.step_cost
        self.clock_ns += PERIOD_NS
        return True


def _loop(factor: float) -> tuple[ManualClock, FakeSimulation, PacedLoop]:
    clock = ManualClock()
    simulation = FakeSimulation(clock, factor)
    return clock, simulation, PacedLoop(simulation, clock)


def test_simulated_time_is_the_factor_times_wall_time() -> None:
    clock, simulation, loop = _loop(20.0)
    start = clock.t
    for _ in range(100):
        assert loop.run_once()
    wall_period = 1e-9 * PERIOD_NS / 20.0
    # each step at its deadline: anchor + k periods of wall time
    for k, when in enumerate(simulation.step_times, start=1):
        assert when == pytest.approx(start + k * wall_period, abs=1e-9)
    assert 1e-9 * simulation.clock_ns / (clock.t - start) == pytest.approx(20.0, rel=1e-9)
    assert loop.schedule.overruns == 0 and loop.schedule.resyncs == 0
    assert max(loop.schedule.lateness.values()) == pytest.approx(0.0, abs=1e-9)
    # it slept most of each wait and spun only the last stretch
    assert all(s == pytest.approx(wall_period - 0.25 * wall_period) for s in clock.sleeps)


def test_a_factor_change_reanchors_the_schedule() -> None:
    clock, simulation, loop = _loop(20.0)
    for _ in range(30):
        loop.run_once()
    clock.t += 2.0  # the change comes late
    simulation.factor = 50.0
    loop.schedule.reanchor(simulation.clock_ns)  # what the node does on a pacing change
    changed_at, clock_at = clock.t, simulation.clock_ns
    for _ in range(40):
        assert loop.run_once()
    # no burst to catch up: 40 steps at the new factor, from the change on
    assert clock.t - changed_at == pytest.approx(40 * 1e-9 * PERIOD_NS / 50.0, abs=1e-9)
    assert 1e-9 * (simulation.clock_ns - clock_at) / (clock.t - changed_at) == pytest.approx(50.0)
    assert loop.schedule.overruns == 0


def test_without_a_reanchor_a_late_change_would_burst() -> None:
    """The counterpart of the test above: it shows that the re-anchoring matters."""
    clock, simulation, loop = _loop(20.0)
    for _ in range(30):
        loop.run_once()
    clock.t += 0.2
    simulation.factor = 50.0  # not re-anchored: the deadlines of the new factor have passed
    before = clock.t
    loop.run_once()
    assert clock.t == before  # stepped at once, behind its deadline


def test_pause_stops_stepping_and_resume_reanchors() -> None:
    clock, simulation, loop = _loop(10.0)
    for _ in range(10):
        loop.run_once()
    steps = len(simulation.step_times)
    simulation.paused = True
    for _ in range(20):
        assert not loop.run_once()
    assert len(simulation.step_times) == steps
    assert clock.sleeps[-20:] == [PAUSED_POLL_S] * 20  # polled, not spun
    simulation.paused = False
    loop.schedule.reanchor(simulation.clock_ns)  # what the node does on resume
    resumed = clock.t
    for _ in range(5):
        assert loop.run_once()
    wall_period = 1e-9 * PERIOD_NS / 10.0
    assert simulation.step_times[steps:] == pytest.approx(
        [resumed + k * wall_period for k in range(1, 6)], abs=1e-9
    )
    assert loop.schedule.resyncs == 0 and loop.schedule.overruns == 0


def test_a_wake_up_replans_the_wait_without_stepping() -> None:
    _clock, simulation, loop = _loop(1.0)
    loop.wake()
    assert not loop.run_once()
    assert simulation.step_times == []
    assert loop.run_once()


def test_a_late_step_is_an_overrun_and_a_very_late_one_resyncs() -> None:
    clock, simulation, loop = _loop(1.0)  # wall period 10 ms
    loop.run_once()
    simulation.step_cost = 0.015  # 1.5 periods: an overrun, caught up
    loop.run_once()
    assert loop.schedule.overruns == 1 and loop.schedule.resyncs == 0
    simulation.step_cost = 0.0
    before = clock.t
    loop.run_once()  # its deadline has passed: stepped at once to catch up
    assert simulation.step_times[-1] == before
    simulation.step_cost = MAX_LAG_S + 0.1
    loop.run_once()
    assert loop.schedule.resyncs == 1
    simulation.step_cost = 0.0
    after_resync = clock.t
    loop.run_once()  # re-anchored: one period after the late step, no catching up
    assert simulation.step_times[-1] == pytest.approx(after_resync + 0.01, abs=1e-9)


def test_factor_zero_steps_without_waiting() -> None:
    clock, _simulation, loop = _loop(0.0)
    start = clock.t
    for _ in range(50):
        assert loop.run_once()
    assert clock.t == start and clock.sleeps == []
    assert len(loop.schedule.lateness) == 0  # no deadline, no lateness
    assert loop.schedule.deadline(Pace(0, PERIOD_NS, 0.0)) == -math.inf


def test_stop_ends_run() -> None:
    _clock, simulation, loop = _loop(0.0)
    simulation.paused = True
    loop.stop()
    loop.run()  # returns at once
    assert loop.stopped


def test_the_wall_clock_wakes_early_when_woken() -> None:
    clock = WallClock()
    clock.wake()
    assert clock.sleep(60.0)  # woken: returns at once
    assert not clock.sleep(0.0)
    deadline = clock.now()
    clock.spin_until(deadline)
    assert clock.now() >= deadline


# -- the command inbox -----------------------------------------------------------------
def _command(kind: str, value: float) -> Command:
    return Command(kind, value, arrival=value)


def test_paused_inbox_keeps_the_latest_command_of_each_topic() -> None:
    inbox = CommandInbox()
    inbox.offer(_command("wob", 1.0), None)
    inbox.offer(_command("wob", 2.0), None)
    inbox.offer(_command("surface_torque", 3.0), None)
    inbox.set_paused(True)  # the queue collapses at once
    assert len(inbox) == 2
    for k in range(1000):
        assert inbox.offer(_command("wob" if k % 3 else "surface_torque", 10.0 + k), None)
        assert len(inbox) <= 2
    assert not inbox.offer(_command("wob", -1.0), "negative")
    counters, queued = inbox.snapshot()
    assert queued == 2
    assert counters.superseded_while_paused == 1 + 1000  # the collapse, then every offer
    assert counters.dropped == 1001
    assert counters.rejected == {"surface_torque": 0, "wob": 1, "surface_speed": 0}
    # the latest of each, in arrival order
    assert [(c.kind, c.value) for c in inbox.take()] == [
        ("wob", 1008.0), ("surface_torque", 1009.0)
    ]
    assert inbox.counters.applied == 2 and len(inbox) == 0


def test_running_inbox_is_bounded_and_drops_the_oldest() -> None:
    inbox = CommandInbox(limit=5)
    for k in range(8):
        inbox.offer(_command("wob", float(k)), None)
    assert len(inbox) == 5
    assert [c.value for c in inbox.take()] == [3.0, 4.0, 5.0, 6.0, 7.0]
    counters, _ = inbox.snapshot()
    assert counters.dropped_queue_full == 3 and counters.dropped == 3
    assert counters.applied == 5


def test_sequence_gaps_count_lost_commands_of_a_single_publisher() -> None:
    inbox = CommandInbox()
    for sequence in (1, 2, 5, 6, 10):
        inbox.note_sequence("wob", sequence)
    inbox.note_sequence("surface_torque", None)  # not numbered: nothing known
    assert inbox.counters.sequence_gaps == 2 + 3
    inbox.set_single_publisher("wob", False)  # interleaved streams: gaps mean nothing
    for sequence in (1, 20, 3):
        inbox.note_sequence("wob", sequence)
    assert inbox.counters.sequence_gaps == 5
    inbox.note_lost("wob", 4)  # several publishers: the event is the only count
    inbox.set_single_publisher("wob", True)
    inbox.note_lost("wob", 2)  # the same losses show as a sequence gap: not counted twice
    inbox.note_lost("surface_torque", 3)  # never numbered: the event counts
    counters, _ = inbox.snapshot()
    assert counters.lost_events == 9 and counters.lost_events_not_in_gaps == 7
    assert counters.lost == 5 + 7
