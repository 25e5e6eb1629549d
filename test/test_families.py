"""Tests of the stick-slip family census (drillstring_twin.analysis.families).

At P3 of Fig. 8 (10 pipes, eps 368, ups 246) the first 12 starts of the Halton spread reach
the period-about-1 cycle (period 1.0883) and two of the whole-string cycles (period 7.28,
one stick phase); start 289 of the spread reaches a cycle with six stick phases per period
(period 7.568). The truths: the model's own stepper, integrated over one period from each
reported section, and the single-stick shooting problem of analysis/periodic.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drillstring_twin.analysis.basins import slice_states
from drillstring_twin.analysis.families import (
    OUTCOMES,
    FamilyCensus,
    FamilySettings,
    StickSlipCycle,
    distinct_families,
    family_census_grid,
    simulated_cycles,
    spread_starts,
    stick_slip_families,
)
from drillstring_twin.analysis.periodic import CommandPath, StickSlipProblem
from drillstring_twin.cli import main
from drillstring_twin.model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Stepper,
)

P3 = OperatingPoint(ups=246.0, eps=368.0)
FIG4 = OperatingPoint(ups=129.42, eps=175.0)
SIX_STICK_START = 289  # of spread_starts(system, P3, 300)
RETURN_TOLERANCE = 1e-7


@pytest.fixture(scope="module")
def ten_pipes() -> DrillString:
    return DrillString(ModelParameters(n_pipes=10))


@pytest.fixture(scope="module")
def p3_census(ten_pipes: DrillString) -> FamilyCensus:
    return stick_slip_families(ten_pipes, P3, 12)


@pytest.fixture(scope="module")
def six_stick_cycle(ten_pipes: DrillString) -> StickSlipCycle:
    states, modes = spread_starts(ten_pipes, P3, SIX_STICK_START + 1)
    rows = slice(SIX_STICK_START, SIX_STICK_START + 1)
    (outcome,) = simulated_cycles(ten_pipes, P3, (states[rows], modes[rows]))
    assert outcome.cycle is not None, outcome
    return outcome.cycle


def _return_error(system: DrillString, cycle: StickSlipCycle) -> tuple[float, list[EventKind]]:
    """Relative distance from the section after one period of the stepper, and its events."""
    stepper = Stepper(system, HybridState(system.layout.kernel_state(cycle.section), Mode.STICK))
    events = stepper.advance(cycle.period, cycle.point)
    end = system.reduced(stepper.state.y)
    scale = max(1.0, float(np.max(np.abs(cycle.section))))
    kinds = [e.kind for e in events if e.time < stepper.state.time - 1e-6]  # not the next one
    times = np.array([e.time for e in events if e.time < stepper.state.time - 1e-6])
    expected = np.concatenate([[0.0], np.cumsum(cycle.durations)[:-1]])
    assert times.shape == expected.shape
    np.testing.assert_allclose(times, expected, atol=1e-6)
    return float(np.max(np.abs(end - cycle.section))) / scale, kinds


def test_p3_has_the_period_one_and_the_whole_string_families(p3_census: FamilyCensus) -> None:
    families = p3_census.families
    assert p3_census.starts == 12
    assert set(p3_census.counts) == set(OUTCOMES)
    assert sum(f.starts for f in families) == p3_census.counts["stick_slip"]
    periods = sorted(round(f.period, 4) for f in families)
    assert all(f.stick_phases == 1 for f in families)
    assert periods[0] == pytest.approx(1.0883, abs=1e-4)  # the family continued from Hopf
    whole_string = [f for f in families if 7.0 < f.period < 7.5]
    assert len(whole_string) >= 2  # distinct orbits of about the same period
    measures = sorted(f.measure for f in whole_string)
    assert measures[-1] - measures[0] > 1.0  # not one orbit counted twice
    for family in families:
        assert family.return_error < 1e-6
        assert 0.0 < family.measure < 20.0


def test_every_p3_family_is_periodic_under_the_stepper(
    ten_pipes: DrillString, p3_census: FamilyCensus, six_stick_cycle: StickSlipCycle
) -> None:
    for cycle in (*p3_census.families, six_stick_cycle):
        error, kinds = _return_error(ten_pipes, cycle)
        assert error < RETURN_TOLERANCE
        assert kinds == [EventKind.BREAKAWAY_FORWARD, EventKind.STOP] * cycle.stick_phases


def test_a_cycle_with_six_stick_phases_coexists_at_p3(six_stick_cycle: StickSlipCycle) -> None:
    assert six_stick_cycle.stick_phases == 6
    assert six_stick_cycle.period == pytest.approx(7.5676, abs=1e-3)
    sticks = six_stick_cycle.durations[1::2]
    assert sticks[-1] == np.max(sticks)  # entered after its longest stick phase


def test_unknowns_are_the_stick_state_and_the_durations(
    ten_pipes: DrillString, p3_census: FamilyCensus, six_stick_cycle: StickSlipCycle
) -> None:
    layout = ten_pipes.layout
    for cycle in (*p3_census.families, six_stick_cycle):
        u = cycle.unknowns
        assert u.dtype == np.float64
        assert u.size == layout.stick_size + 2 * cycle.stick_phases
        np.testing.assert_array_equal(u[: layout.stick_size], layout.stick_part(cycle.section))
        np.testing.assert_array_equal(u[layout.stick_size :], cycle.durations)
        assert abs(cycle.section[layout.bit_speed]) < 1e-12  # on the break-away section


def test_single_stick_unknowns_solve_the_shooting_problem(
    p3_census: FamilyCensus, ten_pipes: DrillString
) -> None:
    problem = StickSlipProblem(ten_pipes, CommandPath("ups", fixed=P3.eps))
    for cycle in p3_census.families:
        linearisation = problem.linearise(cycle.unknowns, P3.ups)
        assert np.max(np.abs(linearisation.residual)) < 1e-4  # its steps are 5x longer
        orbit = problem.orbit(cycle.unknowns, P3.ups)
        assert orbit.stable
        assert orbit.measure == pytest.approx(cycle.measure, rel=1e-6)


def test_two_starts_on_one_family_give_one_family(p3_census: FamilyCensus) -> None:
    assert max(f.starts for f in p3_census.families) >= 2
    family = p3_census.families[0]
    merged = distinct_families([family, family, p3_census.families[-1]])
    assert len(merged) == 2
    assert merged[0].starts == 2 * family.starts


def test_a_cyclic_rotation_is_the_same_family(six_stick_cycle: StickSlipCycle) -> None:
    rotated = six_stick_cycle.rotated(2)
    assert not np.array_equal(rotated.durations, six_stick_cycle.durations)
    np.testing.assert_array_equal(rotated.canonical().durations, six_stick_cycle.durations)
    merged = distinct_families([six_stick_cycle, rotated])
    assert len(merged) == 1
    assert merged[0].starts == 2


def test_cycles_of_other_periods_are_other_families(p3_census: FamilyCensus) -> None:
    a, b = p3_census.families[0], p3_census.families[1]
    settings = FamilySettings()
    assert not a.same_orbit(b, settings)
    assert len(distinct_families([a, b])) == 2


def test_a_fig4_point_has_one_family() -> None:
    system = DrillString(ModelParameters(n_pipes=1))
    census = stick_slip_families(system, FIG4, 24)
    assert len(census.families) == 1
    family = census.families[0]
    assert family.stick_phases == 1
    assert family.starts == census.counts["stick_slip"] > 1
    error, _ = _return_error(system, family)
    assert error < RETURN_TOLERANCE


def test_the_grid_census_covers_every_point_and_reports_progress() -> None:
    params = ModelParameters(n_pipes=1)
    calls: list[tuple[int, int]] = []
    results = family_census_grid(
        params, np.array([175.0]), np.array([129.42, 60.0]), starts=4,
        progress=lambda done, total, _: calls.append((done, total)),
    )
    assert [(c.point.eps, c.point.ups) for c in results] == [(175.0, 129.42), (175.0, 60.0)]
    assert calls[0] == (0, 2) and calls[-1] == (2, 2)
    assert all(c.starts == 4 for c in results)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: OperatingPoint(ups=246.0, eps=math.nan), "eps"),
        (lambda: FamilySettings(max_stick_phases=0), "max_stick_phases"),
        (lambda: FamilySettings(return_tolerance=-1e-6), "return_tolerance"),
        (lambda: spread_starts(DrillString(ModelParameters(1)), FIG4, -3), "starts"),
        (lambda: stick_slip_families(DrillString(ModelParameters(1)), FIG4, 0), "starts"),
    ],
)
def test_bad_input_is_refused(build: object, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        build()  # type: ignore[operator]


def test_starts_of_the_wrong_shape_are_refused() -> None:
    system = DrillString(ModelParameters(n_pipes=1))
    states, modes = slice_states(system, FIG4, np.array([1.0]), np.array([0.5]))
    with pytest.raises(ParameterError, match="shape"):
        simulated_cycles(system, FIG4, (states[:, :-1], modes))


def test_the_command_writes_only_json_to_stdout(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["families", "--n", "1", "--eps", "175", "--ups", "129.42", "--starts", "6",
                 "--quiet", "--json", "-"])
    captured = capsys.readouterr()
    assert code == 0
    document = json.loads(captured.out)
    assert document["starts"] == 6
    assert len(document["families"]) == 1
    assert document["families"][0]["stick_phases"] == 1
    assert "1 stick-slip families" in captured.err


@pytest.mark.parametrize(
    "arguments",
    [["--eps", "nan", "--ups", "129"], ["--eps", "175", "--ups", "129", "--starts", "0"]],
)
def test_the_command_refuses_bad_input(
    arguments: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["families", "--n", "1", *arguments]) == 2
    assert "error" in capsys.readouterr().err
