"""An output interval that ends at (or a hair after) a break-away: no Zeno loop, same flow.

The kernel locates a break-away to ``EVENT_TIME_TOL`` and may place it a few ulps before the
end of the step it falls in. It used to split the step there and integrate the new slip mode
over the remainder (one ulp at tau = 2.9): too short for the bit's speed to grow beyond its
rounding, so the bit seemed to turn backwards, stuck again (FAILED_BREAKAWAY), broke away
again, and so on with no time elapsing until the event limit raised ZenoError.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from drillstring_twin.model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    Stepper,
    drill_string,
)
from drillstring_twin.model.stepper import Event

FloatArray = NDArray[np.float64]

P1 = OperatingPoint(ups=168.0, eps=235.0)
FIG3 = OperatingPoint(ups=129.42, eps=174.72)

# The stuck state (n = 10, P1) at tau = 2.8999999999999977 that a helper's landing on the
# stick flow's break-away produced, and the wait to that break-away, bit for bit.
REPRO_STATE = tuple(
    float.fromhex(v)
    for v in (
        "0x1.19dd128a9e2ffp+2", "0x1.1f7e862a47e73p+2", "0x1.270783a1bad4dp+2",
        "0x1.3251560fb2015p+2", "0x1.433259672892bp+2", "0x1.5e2cb2d3f9750p+2",
        "0x1.8c3246199dcecp+2", "0x1.cc53b75a041d7p+2", "0x1.f1c28497799e8p+2",
        "0x1.cb5dfbe8b1bc6p+2", "0x1.12a68f2042f93p+2", "0x1.43900704ddde6p+2",
        "0x1.007ad69af657cp+4", "0x1.fd2a42ccb9c31p+3", "0x1.f423d80b83a72p+3",
        "0x1.e8939af135fc8p+3", "0x1.d06ea571a10fbp+3", "0x1.ab334e23bec3ep+3",
        "0x1.704a8c9096948p+3", "0x1.0de6e93a7c280p+3", "0x1.1e912fa021716p+2",
        "0x1.5b2a4449570efp+1", "0x1.1b278105c4b0ep+1", "0x1.190711877cdbfp+0",
        "0x0.0p+0", "0x1.5792540328d02p+13", "0x1.c58ff2698dfa7p+20",
        "0x1.166f0ffb2193cp+19", "0x1.3935e830bcdecp+20",
    )
)
REPRO_TIME = float.fromhex("0x1.733333333332ep+1")  # 2.8999999999999977
REPRO_WAIT = float.fromhex("0x1.e0f67d666dd89p-7")  # 0.014677821379207827

# The old kernel looped at 2.9 and 3.7 (repro, +1 ulp) and at 0.1 and 0.2 (Fig. 3, +6, +4).
START_TIMES = (0.0, 0.1, 0.2, 2.9, 3.7, 1e3)
ULP_OFFSETS = tuple(range(-8, 9))
LEAD = 0.01  # the states below start this long before their break-away
FURTHER = 0.5  # the common interval after the break-away (slipping)
STATE_TOL = 1e-11  # interrupted vs uninterrupted advance (they differ by about 2e-13)


def test_reproduction_breaks_away_once_at_the_interval_end() -> None:
    """The helper's reproduction: one forward break-away, at the interval's end, and the bit
    then slips forward (it used to raise ZenoError after 10000 zero-length events)."""
    system = drill_string(10)
    stepper = Stepper(system, HybridState(np.array(REPRO_STATE), Mode.STICK, REPRO_TIME))
    events = stepper.advance(REPRO_WAIT, P1)
    assert [e.kind for e in events] == [EventKind.BREAKAWAY_FORWARD]
    end = REPRO_TIME + REPRO_WAIT
    assert math.isclose(events[0].time, end, rel_tol=0.0, abs_tol=1e-13)
    assert stepper.state.mode == Mode.SLIP_FORWARD
    assert system.bit_speed(stepper.state.y) == 0.0  # on the switching manifold
    assert system.reaction_torque(stepper.state.y) >= system.params.mu_sb * P1.eps
    later = stepper.advance(0.05, P1)
    assert later == [] and stepper.state.mode == Mode.SLIP_FORWARD
    assert system.bit_speed(stepper.state.y) > 0.0


def _stuck_states() -> list[tuple[str, DrillString, OperatingPoint, FloatArray]]:
    """Stuck states ``LEAD`` before a forward break-away: the reproduction's, the first one
    from rest at P1 (n = 10) and one of the Fig. 3 stick-slip cycle (n = 1)."""
    cases: list[tuple[str, DrillString, OperatingPoint, FloatArray]] = []
    n10 = drill_string(10)
    for name, system, point, state in (
        ("repro", n10, P1, HybridState(np.array(REPRO_STATE), Mode.STICK)),
        ("P1 rest", n10, P1, HybridState(np.zeros(n10.state_size), Mode.STICK)),
        ("Fig. 3 cycle", drill_string(1), FIG3, _after_a_stop(drill_string(1), FIG3)),
    ):
        probe = Stepper(system, state)
        wait = _first_break_away(probe.advance(5.0, point)) - state.time
        stepper = Stepper(system, state)
        stepper.advance(wait - LEAD, point)
        assert stepper.state.mode == Mode.STICK
        cases.append((name, system, point, stepper.state.y))
    return cases


def _after_a_stop(system: DrillString, point: OperatingPoint) -> HybridState:
    """The state just after the second stop of a run from rest (the bit stuck)."""
    stepper = Stepper(system, HybridState(np.zeros(system.state_size), Mode.STICK))
    stops = 0
    while stops < 2 or stepper.state.mode != Mode.STICK:
        stops += sum(e.kind == EventKind.STOP for e in stepper.advance(0.01, point))
    return HybridState(stepper.state.y, Mode.STICK)


def _first_break_away(events: list[Event]) -> float:
    return next(e.time for e in events if e.kind == EventKind.BREAKAWAY_FORWARD)


def _nudged(time: float, ulps: int) -> float:
    """``time`` moved by ``ulps`` units in the last place."""
    toward = math.inf if ulps > 0 else -math.inf
    for _ in range(abs(ulps)):
        time = math.nextafter(time, toward)
    return time


CASES = _stuck_states()


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("t0", START_TIMES)
def test_interval_ending_at_a_break_away_changes_nothing(
    case: tuple[str, DrillString, OperatingPoint, FloatArray], t0: float
) -> None:
    """An interval that ends exactly at, or a few ulps before or after, the located
    break-away: no ZenoError, one break-away, and after a further common interval the same
    events and state as one uninterrupted advance."""
    _, system, point, y = case
    whole = Stepper(system, HybridState(y.copy(), Mode.STICK, t0))
    reference = whole.advance(LEAD + FURTHER, point)
    assert reference[0].kind == EventKind.BREAKAWAY_FORWARD
    located = reference[0].time
    end = whole.state.time
    for ulps in ULP_OFFSETS:
        split = _nudged(located, ulps)
        stepper = Stepper(system, HybridState(y.copy(), Mode.STICK, t0))
        first = stepper.advance(split - t0, point)
        events = first + stepper.advance(end - stepper.state.time, point)
        assert [e.kind for e in events] == [e.kind for e in reference], ulps
        times = np.array([e.time for e in events])
        np.testing.assert_allclose(times, [e.time for e in reference], rtol=0.0, atol=1e-12)
        assert stepper.state.mode == whole.state.mode
        assert abs(stepper.state.time - end) <= 2.0 * math.ulp(end)
        scale = np.maximum(1.0, np.abs(whole.state.y))
        error = float(np.max(np.abs(stepper.state.y - whole.state.y) / scale))
        assert error <= STATE_TOL, (ulps, error)
