"""Every stable stick-slip family at P3 of Fig. 8 (10 pipes, eps 368, ups 246), found by
simulation, shot with its own segment sequence and continued along ups to where it is born
and dies (drillstring_twin.analysis.family_windows, ``families --window``).

Truths: the cycles the census reports are stable solutions of the shooting problem (its
multipliers inside the unit circle, checked by cycle_window), a window brackets the census
point, and at its fold ends a multiplier reaches 1.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from drillstring_twin.analysis.families import (
    FamilyCensus,
    simulated_cycles,
    spread_starts,
    stick_slip_families,
)
from drillstring_twin.analysis.family_windows import family_curve, family_windows
from drillstring_twin.cli import main
from drillstring_twin.model import (
    DrillString,
    EventKind,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Stepper,
)

P3 = OperatingPoint(ups=246.0, eps=368.0)
SIX_STICK_START = 289  # of spread_starts(system, P3, 300): a cycle with six stick phases


@pytest.fixture(scope="module")
def ten_pipes() -> DrillString:
    return DrillString(ModelParameters(n_pipes=10))


@pytest.fixture(scope="module")
def p3_census(ten_pipes: DrillString) -> FamilyCensus:
    return stick_slip_families(ten_pipes, P3, 12)


def test_the_period_seven_family_at_p3_is_found_continued_and_bracketed(
    ten_pipes: DrillString, p3_census: FamilyCensus
) -> None:
    periods = sorted(round(f.period, 2) for f in p3_census.families)
    assert periods[0] == pytest.approx(1.09, abs=0.01)
    assert periods[-1] == pytest.approx(7.28, abs=0.02)
    windows = family_windows(ten_pipes, p3_census, "ups", (200.0, 300.0))
    assert len(windows) == len(p3_census.families)
    for found in windows:
        assert found.window is not None, found.error
        low, high = found.window.low, found.window.high
        assert low.value < P3.ups < high.value
        assert {low.kind, high.kind} <= {"F", "PD", "TR", "GR-SL", "BA", "BEB"}
        assert found.window.period == pytest.approx(found.cycle.period, rel=1e-6)
    seven = [w for w in windows if w.cycle.period > 7.0]
    assert seven and all(w.window is not None for w in seven)
    # whole-string cycles live in a narrow window of a few units of ups around P3
    for found in seven:
        assert found.window is not None
        assert 1.0 < found.window.high.value - found.window.low.value < 20.0


def test_at_a_fold_end_of_a_window_a_multiplier_reaches_one(
    ten_pipes: DrillString, p3_census: FamilyCensus
) -> None:
    found = next(w for w in family_windows(ten_pipes, p3_census, "ups", (200.0, 300.0))
                 if w.cycle.period > 7.0)
    assert found.window is not None and found.window.high.kind == "F"
    up = found.window.families[1]
    branch = up.pieces[-1].branch
    fold = next(s for s in branch.special_points if s.type == "F")
    assert fold.value == pytest.approx(found.window.high.value, abs=1e-9)
    assert abs(fold.monitors["max_multiplier"] - 1.0) < 1e-3
    assert np.all(np.abs(branch.points[fold.index - 1].spectrum) < 1.0)


def test_the_six_stick_cycle_is_a_stable_shooting_solution(ten_pipes: DrillString) -> None:
    states, modes = spread_starts(ten_pipes, P3, SIX_STICK_START + 1)
    rows = slice(SIX_STICK_START, SIX_STICK_START + 1)
    (outcome,) = simulated_cycles(ten_pipes, P3, (states[rows], modes[rows]))
    assert outcome.cycle is not None and outcome.cycle.stick_phases == 6
    census = FamilyCensus(ten_pipes.params, P3, (outcome.cycle,), {"stick_slip": 1})
    (found,) = family_windows(ten_pipes, census, "ups", (200.0, 300.0))
    assert found.window is not None, found.error
    assert found.window.stick_phases == 6
    assert found.window.low.value < P3.ups < found.window.high.value


def test_a_range_without_the_point_is_refused(
    ten_pipes: DrillString, p3_census: FamilyCensus, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(ParameterError, match="must hold the census point"):
        family_windows(ten_pipes, p3_census, "ups", (100.0, 200.0))
    code = main(["families", "--n", "10", "--eps", "368", "--ups", "246", "--window", "ups",
                 "--range", "100", "200", "--quiet"])
    assert code == 2 and "--range" in capsys.readouterr().err
    code = main(["families", "--n", "10", "--eps", "368", "--ups", "246", "--window", "ups",
                 "--quiet"])
    assert code == 2 and "together" in capsys.readouterr().err


def test_families_window_writes_each_window_in_the_json(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = main(["families", "--n", "10", "--eps", "368", "--ups", "246", "--starts", "6",
                 "--window", "ups", "--range", "220", "280", "--json", "-", "--quiet"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    document = json.loads(captured.out)
    assert document["window_along"] == "ups"
    assert document["families"]
    for family in document["families"]:
        window = family["window"]
        assert window["low"]["value"] < 246.0 < window["high"]["value"]
        assert window["low"]["stick_phases"] >= 1
    assert "stable for ups in" in captured.err


def test_a_whole_string_family_is_tracked_across_eps(
    ten_pipes: DrillString, p3_census: FamilyCensus
) -> None:
    found = next(w for w in family_windows(ten_pipes, p3_census, "ups", (200.0, 300.0))
                 if w.cycle.period > 7.0)
    rows = family_curve(ten_pipes, found, [364.0, 372.0], (200.0, 300.0))
    assert [row.eps for row in rows] == [364.0, 368.0, 372.0]
    windows = [row.window for row in rows]
    assert all(w is not None for w in windows)
    lows = [w.low.value for w in windows if w is not None]
    highs = [w.high.value for w in windows if w is not None]
    assert lows == sorted(lows) and highs == sorted(highs)  # the band moves up with eps
    # the tracked family at eps = 372 is a cycle of the model: periodic under its stepper
    last = windows[-1]
    assert last is not None
    middle = 0.5 * (last.low.value + last.high.value)
    piece, point = min(
        ((piece, point) for family in last.families for piece in family.pieces
         for point in piece.branch.points if point.stable),
        key=lambda pair: abs(pair[1].param - middle),
    )
    orbit = piece.problem.orbit(point.state, point.param)
    assert orbit.period == pytest.approx(7.3, abs=0.2)
    stepper = Stepper(ten_pipes, orbit.hybrid_state(ten_pipes), max_step=1e-3)
    events = stepper.advance(orbit.period - 1e-6, orbit.point)  # just before the break-away
    assert [e.kind for e in events] == [EventKind.STOP]
    assert events[0].time == pytest.approx(orbit.segments[0].duration, abs=1e-6)
    end = ten_pipes.reduced(stepper.state.y)
    assert np.max(np.abs(end - orbit.section_state)) < 1e-5 * np.max(np.abs(end))


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--curves", "364", "372", "1"], "integer >= 2"),
     (["--curves", "372", "364", "3"], "A must be less than B"),
     (["--curves", "364", "372", "2.5"], "integer >= 2")],
)
def test_bad_curves_are_refused_before_the_census(
    capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    code = main(["families", "--n", "10", "--eps", "368", "--ups", "246", "--window", "ups",
                 "--range", "200", "300", "--quiet", *extra])
    assert code == 2 and message in capsys.readouterr().err
