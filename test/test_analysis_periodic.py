"""Periodic orbits of the hybrid model and the one-parameter diagram of Fig. 4 (n = 1)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from drillstring_twin.analysis import cli as analysis_cli
from drillstring_twin.analysis.bifurcation import (
    PAPER_CASES,
    BifurcationDiagram,
    PaperCase,
    bifurcation_diagram,
    checked_value,
)
from drillstring_twin.analysis.continuation import (
    Branch,
    ContinuationOptions,
    Natural,
    continuation,
)
from drillstring_twin.analysis.periodic import (
    CommandPath,
    StickSlipProblem,
    TorsionalProblem,
    simulation_seed,
    slip_segment,
    stick_slip_limits,
)
from drillstring_twin.model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    ModelParameters,
    ParameterError,
    Stepper,
    simulate,
)

FIG4 = PAPER_CASES[0]
EPS_FIG3 = 174.72  # Fig. 3: rotation, stick-slip and sticking coexist


@pytest.fixture(scope="module")
def system() -> DrillString:
    return DrillString(ModelParameters(n_pipes=1))


@pytest.fixture(scope="module")
def fig4(system: DrillString) -> BifurcationDiagram:
    return bifurcation_diagram(system, FIG4.vary, FIG4.fixed, FIG4.bounds)


def _point_near(branch: Branch, value: float, stable: bool) -> tuple[np.ndarray, float]:
    """State and parameter of the branch point nearest to ``value`` with that stability."""
    candidates = [p for p in branch.points if p.stable == stable]
    best = min(candidates, key=lambda p: abs(p.param - value))
    return best.state, best.param


def _flow_map(system: DrillString, x0: np.ndarray, duration: float, point: object) -> np.ndarray:
    """The hybrid flow (event-located kernel) over a fixed time, reduced state."""
    m = x0.size
    y = np.zeros(system.state_size)
    y[:m] = x0
    stepper = Stepper(system, HybridState(y, Mode.SLIP_FORWARD), max_step=1e-3)
    stepper.advance(duration, point)  # type: ignore[arg-type]
    return stepper.state.y[:m].copy()


def _finite_difference_monodromy(
    system: DrillString, x0: np.ndarray, duration: float, point: object, delta: float = 1e-6
) -> np.ndarray:
    m = x0.size
    matrix = np.zeros((m, m))
    for j in range(m):
        step = np.zeros(m)
        step[j] = delta
        plus = _flow_map(system, x0 + step, duration, point)
        minus = _flow_map(system, x0 - step, duration, point)
        matrix[:, j] = (plus - minus) / (2.0 * delta)
    return matrix


def test_fig4_values_within_one_percent_of_the_paper(fig4: BifurcationDiagram) -> None:
    for kind, paper in FIG4.checked.items():
        computed = checked_value(fig4, kind)
        assert computed is not None, kind
        assert abs(computed - paper) / paper < 0.01, (kind, computed, paper)
    assert not fig4.interrupted


def test_branches_meet_at_grazing_and_f2_ends_the_stable_cycles(
    fig4: BifurcationDiagram,
) -> None:
    torsional = fig4.continuation_branches["torsional"]
    stick_slip = fig4.continuation_branches["stick_slip"]
    assert torsional.special_points[-1].type == "GR-SL"
    grazing = torsional.points[-1]
    assert grazing.monitors["min_bit_speed"] == pytest.approx(0.0, abs=1e-9)
    start = stick_slip.points[0]
    assert start.param == pytest.approx(grazing.param, abs=1e-9)
    assert start.monitors["stick_time"] == 0.0
    assert start.monitors["measure"] == pytest.approx(grazing.monitors["measure"], rel=1e-9)
    f2 = next(s for s in stick_slip.special_points if s.type == "F")
    assert stick_slip.points[f2.index - 1].stable and not stick_slip.points[f2.index + 1].stable
    # the stable stick-slip cycles live between GR-SL and F2 (Fig. 4)
    for point in stick_slip.points[1:]:
        if point.stable:
            assert grazing.param <= point.param <= f2.value
    # torsional oscillations born at the subcritical Hopf point are unstable
    assert not any(point.stable for point in torsional.points)
    # the eq. (9) measure of the stick-slip cycles falls to 0 towards BEB
    assert stick_slip.points[-1].monitors["measure"] < 0.05


def test_continuation_returns_only_converged_admissible_points(
    system: DrillString, fig4: BifurcationDiagram
) -> None:
    path = CommandPath(FIG4.vary, FIG4.fixed)
    problems = {
        "torsional": TorsionalProblem(system, path),
        "stick_slip": StickSlipProblem(system, path),
    }
    for name, problem in problems.items():
        branch = fig4.continuation_branches[name]
        assert len(branch.points) > 10
        for point in branch.points:
            lin = problem.linearise(point.state, point.param)
            assert np.max(np.abs(lin.residual)) <= 1e-9
            analysis = problem.analyse(point.state, point.param, lin)
            if point is not branch.points[-1]:  # the last one may end on the boundary
                assert analysis.admissible, analysis.reason


def test_saltation_monodromy_matches_finite_differences(
    system: DrillString, fig4: BifurcationDiagram
) -> None:
    path = CommandPath(FIG4.vary, FIG4.fixed)
    problem = StickSlipProblem(system, path)
    branch = fig4.continuation_branches["stick_slip"]
    near_grazing = next(p for p in branch.points if 0.01 < p.monitors["stick_time"] < 0.05)
    cases = [
        _point_near(branch, EPS_FIG3, stable=True),
        _point_near(branch, EPS_FIG3, stable=False),
        (near_grazing.state, near_grazing.param),
    ]
    for u, p in cases:
        # start half-way through the slip phase, so that both mode switches (stop and
        # break-away) happen inside the compared flow map and its ends are smooth
        point = path.point(p)
        half = slip_segment(
            system, problem.section_state(u), 0.5 * float(u[-2]), point, path.param_code,
            1e-3,
        )
        shift = half.sensitivity
        exact = shift @ problem.monodromy(u, p) @ np.linalg.inv(shift)
        period = float(u[-2] + u[-1])
        numeric = _finite_difference_monodromy(system, half.end, period, point)
        assert np.max(np.abs(exact - numeric)) <= 1e-5 * np.max(np.abs(exact))


def test_torsional_monodromy_matches_finite_differences(
    system: DrillString, fig4: BifurcationDiagram
) -> None:
    path = CommandPath(FIG4.vary, FIG4.fixed)
    problem = TorsionalProblem(system, path)
    point = fig4.continuation_branches["torsional"].points[5]
    orbit = problem.orbit(point.state, point.param)
    numeric = _finite_difference_monodromy(
        system, orbit.section_state, orbit.period, orbit.point
    )
    assert np.max(np.abs(orbit.monodromy - numeric)) <= 1e-5 * np.max(np.abs(orbit.monodromy))


def _cycle_periods(system: DrillString, x0: np.ndarray, point: object, t_end: float) -> np.ndarray:
    y = np.zeros(system.state_size)
    y[: x0.size] = x0
    run = simulate(system, HybridState(y, Mode.SLIP_FORWARD), point, t_end,  # type: ignore[arg-type]
                   output_interval=0.1)
    starts = [e.time for e in run.events if e.kind == EventKind.BREAKAWAY_FORWARD]
    return np.diff(starts)


def test_floquet_stability_agrees_with_simulation(
    system: DrillString, fig4: BifurcationDiagram
) -> None:
    path = CommandPath(FIG4.vary, FIG4.fixed)
    problem = StickSlipProblem(system, path)
    branch = fig4.continuation_branches["stick_slip"]
    kick = np.zeros(2 * system.n_disks - 1)
    kick[system.n_disks - 1] = 1e-3  # the rotary table a little faster
    for stable in (True, False):
        u, p = _point_near(branch, EPS_FIG3, stable)
        orbit = problem.orbit(u, p)
        assert orbit.stable == stable
        largest = float(np.max(np.abs(orbit.multipliers)))
        periods = _cycle_periods(system, orbit.section_state + kick, orbit.point, 30.0)
        error = np.abs(periods - orbit.period)
        if stable:
            # attracted: the period error shrinks about like the largest multiplier
            assert largest < 0.8
            assert error[-1] < 1e-3 * error[0]
        else:
            # repelled: the cycle is left within a few periods
            assert largest > 2.0
            assert np.max(error[:8]) > 100.0 * error[0]


def test_simulated_cycle_lies_on_the_section(system: DrillString) -> None:
    path = CommandPath(FIG4.vary, FIG4.fixed)
    seed = simulation_seed(system, path, EPS_FIG3)
    assert seed is not None
    assert seed.u[-2] + seed.u[-1] == pytest.approx(1.0888, abs=1e-4)  # the Fig. 3 period
    problem = StickSlipProblem(system, path)
    residual = problem.linearise(seed.u, seed.p).residual
    assert np.max(np.abs(residual)) < 1e-6  # the simulated cycle is on the section
    corrected = continuation(problem, seed.u, seed.p, Natural(), ContinuationOptions(max_steps=1))
    orbit = problem.orbit(corrected.points[0].state, corrected.points[0].param)
    # the eq. (9) measure of the orbit is the simulated mean bit speed over whole periods
    run = simulate(system, orbit.hybrid_state(system), orbit.point, 5.0 * orbit.period,
                   output_interval=orbit.period / 50.0)
    assert orbit.measure == pytest.approx(run.mean_bit_speed(), rel=1e-8)


def test_stick_slip_limits_agree_with_the_diagram(
    system: DrillString, fig4: BifurcationDiagram
) -> None:
    f2, grsl = stick_slip_limits(system, FIG4.vary, FIG4.fixed, FIG4.bounds)
    assert f2 == pytest.approx(checked_value(fig4, "F2"), abs=1e-7)
    assert grsl == pytest.approx(checked_value(fig4, "GR-SL"), abs=1e-7)


@pytest.mark.parametrize(
    ("vary", "fixed", "bounds"),
    [("wob", 129.42, (150.0, 195.0)), ("eps", math.nan, (150.0, 195.0)),
     ("eps", -1.0, (150.0, 195.0)), ("eps", 129.42, (150.0, math.inf)),
     ("eps", 129.42, (170.0, 170.0))],
)
def test_bad_paths_are_rejected(system: DrillString, vary: str, fixed: float,
                                bounds: tuple[float, float]) -> None:
    with pytest.raises(ParameterError):
        bifurcation_diagram(system, vary, fixed, bounds)  # type: ignore[arg-type]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drillstring-twin")
    analysis_cli.register_cli(parser.add_subparsers(dest="command", required=True))
    return parser


def test_bifurcation_command_writes_json_and_plot(
    tmp_path: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    plot = tmp_path / "fig4.png"  # type: ignore[operator]
    args = _parser().parse_args(
        ["bifurcation", "--n", "1", "--vary", "eps", "--fixed", "129.42", "--range", "150",
         "195", "--json", "-", "--plot", str(plot), "--quiet"]
    )
    assert args.func(args) == 0
    document = json.loads(capsys.readouterr().out)
    names = {branch["name"] for branch in document["branches"]}
    assert names == {"rotation", "sticking", "torsional", "stick_slip"}
    types = {point["type"] for point in document["points"]}
    assert {"H", "F1", "BEB", "F2", "GR-SL"} <= types
    assert types <= {"H", "F1", "BEB", "F2", "F", "GR-SL", "TR", "PD"}
    for branch in document["branches"]:
        assert {"param", "measure", "stable"} == set(branch["points"][0])
    assert plot.stat().st_size > 10_000


def test_reproduce_fails_when_a_value_is_off(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _parser().parse_args(["reproduce", "--figures", "4", "--quiet"])
    assert args.func(args) == 0
    table = capsys.readouterr().out
    assert "GR-SL" in table and "FAIL" not in table
    shifted = dict(FIG4.checked, F2=FIG4.checked["F2"] * 1.02)
    wrong = PaperCase(FIG4.figure, 1, "eps", 129.42, FIG4.bounds, shifted, FIG4.unstable)
    monkeypatch.setattr(analysis_cli, "PAPER_CASES", (wrong,))
    assert args.func(args) == 1
    assert "FAIL" in capsys.readouterr().out


def test_interrupted_diagram_keeps_what_it_computed(
    system: DrillString, monkeypatch: pytest.MonkeyPatch
) -> None:
    from drillstring_twin.analysis.periodic import shooting

    calls = {"n": 0}
    original = shooting.slip_segment

    def interrupt_later(*args: object, **kwargs: object) -> shooting.SlipSegment:
        calls["n"] += 1
        if calls["n"] > 40:
            raise KeyboardInterrupt
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(shooting, "slip_segment", interrupt_later)
    diagram = bifurcation_diagram(system, FIG4.vary, FIG4.fixed, FIG4.bounds)
    assert diagram.interrupted
    names = [branch.name for branch in diagram.branches]
    assert names[:3] == ["rotation", "sticking", "torsional"]
    assert 1 <= diagram.branches[2].param.size < 40
    assert {"H", "F1", "BEB"} <= {point.type for point in diagram.points}
    assert diagram.to_json()["interrupted"] is True
