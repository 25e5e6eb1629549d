"""Stick-slip cycles with any number of stick phases per period: the shooting problem, the
continuation through changes of the segment sequence (Fig. 7 of the paper, n = 10, past
the point where a second stick phase begins), branch switching at period doubling, and the
matching of the paper's points on unstable branches.

Truths used: a cycle traversed twice is a solution with twice the stick phases and the
squared monodromy; a cycle the continuation reports is periodic under the model's own
hybrid stepper, with the recorded events at the recorded times; the Jacobian equals its
finite differences.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drillstring_twin.analysis import cli as analysis_cli
from drillstring_twin.analysis.bifurcation import (
    PAPER_CASES,
    BifurcationDiagram,
    DiagramPoint,
    bifurcation_diagram,
    doubled_branches,
    matched_points,
    record_periodic,
)
from drillstring_twin.analysis.continuation import Branch
from drillstring_twin.analysis.periodic import (
    CommandPath,
    Family,
    OrbitError,
    StickSlipProblem,
    cycle_window,
    doubled_seed,
    grazing_point,
    grazing_seed,
    stick_phases_of,
    stick_slip_family,
    torsional_branch,
)
from drillstring_twin.analysis.periodic.branches import orbit_continuation_options
from drillstring_twin.cli import main as cli_main
from drillstring_twin.model import (
    DrillString,
    EventKind,
    ModelParameters,
    ParameterError,
    Stepper,
)

FIG6 = PAPER_CASES[1]
FIG7 = PAPER_CASES[2]
FIG7_PATH = CommandPath("ups", 180.0)


def _first_family(system: DrillString, path: CommandPath, bounds: tuple[float, float],
                  max_pieces: int = 8) -> Family:
    torsional, problem = torsional_branch(system, path, bounds)
    grazing = grazing_point(torsional)
    if grazing is None:
        raise OrbitError("no grazing orbit")
    seed = grazing_seed(grazing, problem.layout)
    return stick_slip_family(StickSlipProblem(system, path), seed, bounds,
                             max_pieces=max_pieces)


@pytest.fixture(scope="module")
def fig7_system() -> DrillString:
    return DrillString(ModelParameters(n_pipes=10))


@pytest.fixture(scope="module")
def fig7_family(fig7_system: DrillString) -> Family:
    return _first_family(fig7_system, FIG7_PATH, FIG7.bounds)


def _simulated_events(system: DrillString, problem: StickSlipProblem, u: np.ndarray,
                      p: float) -> tuple[list[tuple[float, EventKind]], np.ndarray]:
    """The events and the end state of one period from the cycle's section state."""
    orbit = problem.orbit(u, p)
    stepper = Stepper(system, orbit.hybrid_state(system), max_step=1e-3)
    events = stepper.advance(orbit.period, orbit.point)
    return [(e.time, e.kind) for e in events], system.reduced(stepper.state.y)


# -- the problem -----------------------------------------------------------------------------
def test_a_cycle_traversed_twice_solves_the_two_phase_problem() -> None:
    system = DrillString(ModelParameters(n_pipes=3))
    family = _first_family(system, FIG7_PATH, FIG7.bounds, max_pieces=1)
    one = family.pieces[0].problem
    point = family.pieces[0].branch.points[10]
    u, p = point.state, point.param
    two = StickSlipProblem(system, FIG7_PATH, stick_phases=2)
    twice = np.concatenate([u[: one.k], one.durations(u), one.durations(u)])
    assert np.max(np.abs(two.linearise(twice, p).residual)) < 1e-8
    m1, m2 = one.monodromy(u, p), two.monodromy(twice, p)
    assert np.max(np.abs(m2 - m1 @ m1)) < 1e-8 * np.max(np.abs(m2))
    assert two.orbit(twice, p).period == pytest.approx(2.0 * one.orbit(u, p).period)
    # the Jacobian of the two-phase problem away from a solution, against finite differences
    rng = np.random.default_rng(3)
    x = twice + 1e-3 * rng.standard_normal(twice.size)
    lin = two.linearise(x, p)
    h = 1e-6
    numeric = np.column_stack([
        (two.linearise(x + h * e, p).residual - two.linearise(x - h * e, p).residual) / (2 * h)
        for e in np.eye(x.size)
    ])
    assert np.max(np.abs(numeric - lin.jacobian)) < 1e-6 * np.max(np.abs(numeric))
    dp = (two.linearise(x, p + h).residual - two.linearise(x, p - h).residual) / (2 * h)
    assert np.max(np.abs(dp - lin.param_derivative)) < 1e-6 * np.max(np.abs(dp))


@pytest.mark.parametrize("phases", [0, -1, 1.5, True])
def test_the_number_of_stick_phases_is_checked(phases: object) -> None:
    with pytest.raises(ParameterError, match="stick_phases"):
        StickSlipProblem(DrillString(ModelParameters(n_pipes=1)), FIG7_PATH,
                         stick_phases=phases)  # type: ignore[arg-type]


# -- Fig. 7: through the segment-sequence changes ----------------------------------------------
def test_fig7_family_goes_on_where_a_second_stick_phase_begins(fig7_family: Family) -> None:
    pieces = fig7_family.pieces
    assert [piece.problem.stick_phases for piece in pieces] == [1, 2, 1, 2, 1]
    first, second = pieces[0].branch, pieces[1].branch
    assert first.message.startswith("stopped at GR,")
    grazing = first.special_points[-1].value
    assert grazing == pytest.approx(133.5047, abs=1e-3)
    # the two-phase piece starts where the one-phase piece grazed, with a short stick phase
    start = second.points[0]
    assert start.param == pytest.approx(grazing, abs=1e-3)
    assert 0.0 < pieces[1].problem.durations(start.state)[1] < 1e-2
    assert any(s.type == "F" for s in second.special_points)


def test_a_two_phase_cycle_of_fig7_is_periodic_under_the_hybrid_stepper(
    fig7_system: DrillString, fig7_family: Family
) -> None:
    piece = fig7_family.pieces[1]
    point = piece.branch.points[len(piece.branch.points) // 2]
    durations = piece.problem.durations(point.state)
    assert np.all(durations > 1e-3)
    events, end = _simulated_events(fig7_system, piece.problem, point.state, point.param)
    kinds = [kind for _, kind in events]
    assert kinds == [EventKind.STOP, EventKind.BREAKAWAY_FORWARD] * 2
    times = [t for t, _ in events]
    assert times == pytest.approx(np.cumsum(durations), abs=1e-6)
    start = piece.problem.orbit(point.state, point.param).section_state
    assert np.max(np.abs(end - start)) < 1e-5 * np.max(np.abs(start))


def test_where_a_slip_phase_vanishes_the_stick_phases_merge(
    fig7_system: DrillString, fig7_family: Family
) -> None:
    two, merged = fig7_family.pieces[1], fig7_family.pieces[2]
    last = two.branch.points[-1]
    assert min(two.problem.durations(last.state)[0::2]) < 1e-4
    first = merged.branch.points[0]
    assert first.param == pytest.approx(last.param, abs=1e-3)
    assert merged.problem.durations(first.state)[1] == pytest.approx(
        sum(two.problem.durations(last.state)[1::2]), rel=1e-2
    )
    events, _ = _simulated_events(fig7_system, merged.problem, first.state, first.param)
    assert [kind for _, kind in events] == [EventKind.STOP, EventKind.BREAKAWAY_FORWARD]


def test_past_ba_a_slip_burst_splits_the_stick_phase_and_the_family_reaches_beb(
    fig7_system: DrillString, fig7_family: Family
) -> None:
    one, two = fig7_family.pieces[2], fig7_family.pieces[3]
    assert one.branch.message.startswith("stopped at BA")
    ba = one.branch.special_points[-1].value
    start = two.branch.points[0]
    assert abs(start.param - ba) < 1e-3
    first, burst, rest = two.problem.durations(start.state)[1:4]
    assert 0.0 < burst < 0.05 and first > 0.1 and rest > 0.1  # a short burst inside the stick
    events, _ = _simulated_events(fig7_system, two.problem, start.state, start.param)
    assert [kind for _, kind in events] == [EventKind.STOP, EventKind.BREAKAWAY_FORWARD] * 2
    assert [t for t, _ in events] == pytest.approx(
        np.cumsum(two.problem.durations(start.state)), abs=1e-6
    )
    # the family ends where the paper's does: its mean bit speed reaches 0 at BEB (ups = 144)
    assert fig7_family.message.startswith("stopped at BEB")
    assert fig7_family.pieces[-1].branch.points[-1].param == pytest.approx(144.0, abs=1e-4)


def test_period_doubling_switches_onto_the_doubled_branch(
    fig7_system: DrillString, fig7_family: Family
) -> None:
    piece = fig7_family.pieces[0]
    pd = [s for s in piece.branch.special_points if s.type == "PD"]
    assert len(pd) >= 2
    start = doubled_seed(piece.problem, pd[1])
    assert start is not None
    doubled, seed = start
    assert doubled.stick_phases == 2
    family = stick_slip_family(doubled, seed, FIG7.bounds, max_pieces=2)
    branch = family.pieces[0].branch
    assert len(branch.points) > 5
    halves = [doubled.durations(point.state).reshape(2, 2) for point in branch.points[1:]]
    assert max(float(np.max(np.abs(h[0] - h[1]))) for h in halves) > 1e-2
    # this doubled branch ends where one of its stick phases vanishes: one phase again
    assert branch.message.startswith("stopped at GR-SL")
    assert family.pieces[1].problem.stick_phases == 1
    again = family.pieces[1].branch.points[0]
    events, _ = _simulated_events(
        fig7_system, family.pieces[1].problem, again.state, again.param
    )
    assert [kind for _, kind in events] == [EventKind.STOP, EventKind.BREAKAWAY_FORWARD]


# -- the paper's points on unstable branches -----------------------------------------------
def test_paper_values_are_matched_one_to_one_with_the_least_total_distance() -> None:
    diagram = BifurcationDiagram(10, "ups", 180.0, (115.0, 150.0))
    diagram.points = [
        DiagramPoint("F2", "ups", 128.0, 3.9, "stick_slip"),
        DiagramPoint("TR", "ups", 140.07, 0.46, "stick_slip"),
        DiagramPoint("TR", "ups", 141.82, 0.29, "stick_slip"),
        DiagramPoint("TR", "ups", 128.5, 3.0, "rotation"),  # not a periodic branch
        DiagramPoint("F", "ups", 133.45, 1.7, "stick_slip/2"),
    ]
    tr = matched_points(diagram, "TR", (139.48, 140.56, 120.0))
    # nearest-first would give 140.56 -> 140.07 and 139.48 -> 141.82 (1.7 %)
    assert [m.point.value if m.point else None for m in tr] == [140.07, 141.82, None]
    folds = matched_points(diagram, "F", (133.15, 128.0))
    assert folds[0].point is not None and folds[0].point.branch == "stick_slip/2"
    assert folds[1].point is None  # F2 is checked on its own, not matched as another fold


def test_reproduce_checks_the_points_on_unstable_branches(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli_main(["reproduce", "--figures", "7", "--quiet"])
    table = capsys.readouterr().out
    rows = [line.split() for line in table.splitlines() if line.strip().startswith(("TR", "F "))]
    assert len(rows) == len(FIG7.unstable["TR"]) + len(FIG7.unstable["F"])
    f4 = next(line for line in table.splitlines() if line.strip().startswith("F          133.15"))
    assert "ok" in f4 and "stick_slip/2" in f4  # on the two-stick-phase piece
    assert code == (1 if "FAIL" in table else 0)


def test_the_diagram_records_every_piece_with_its_stick_phases(fig7_system: DrillString) -> None:
    diagram = bifurcation_diagram(fig7_system, "ups", 180.0, FIG7.bounds)
    names = [b.name for b in diagram.branches if b.name.startswith("stick_slip")]
    assert names == ["stick_slip", *(f"stick_slip/{k}" for k in range(2, 6))]
    phases = {b.name: b.stick_phases for b in diagram.branches}
    assert phases["stick_slip"] == 1 and phases["stick_slip/2"] == 2
    document = diagram.to_json()
    assert {b["name"]: b.get("stick_phases") for b in document["branches"]}["stick_slip/2"] == 2
    assert isinstance(diagram.continuation_branches["stick_slip/2"], Branch)


def test_the_diagram_follows_the_doubled_branch_of_a_pd_point(
    fig7_system: DrillString, fig7_family: Family
) -> None:
    first = fig7_family.pieces[0]
    pd = [s for s in first.branch.special_points if s.type == "PD"][1]
    one_pd = dataclasses.replace(first.branch, special_points=[pd])
    diagram = BifurcationDiagram(10, "ups", 180.0, FIG7.bounds)
    record_periodic(diagram, "stick_slip", one_pd, first.problem.stick_phases)
    doubled_branches(fig7_system, FIG7_PATH, FIG7.bounds, diagram, None, None)
    phases = {b.name: b.stick_phases for b in diagram.branches}
    assert phases["stick_slip_pd1"] == 2 and phases["stick_slip_pd1/2"] == 1
    doubled = diagram.continuation_branches["stick_slip_pd1"]
    assert doubled.points[0].param == pytest.approx(pd.value, abs=1e-3)


def test_period_doubling_is_refused_for_the_speed_drive(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli_main(["bifurcation", "--drive", "speed", "--vary", "wob", "--fixed", "5",
                     "--range", "1e4", "2e4", "--period-doubling"])
    assert code == 2
    assert "--period-doubling" in capsys.readouterr().err


def test_the_stable_window_of_a_cycle_is_the_diagrams_f2_to_grsl(
    fig7_system: DrillString, fig7_family: Family
) -> None:
    first = fig7_family.pieces[0]
    f2 = next(s for s in first.branch.special_points if s.type == "F")
    stable = next(p for p in first.branch.points if p.stable and abs(p.param - 136.0) < 1.5)
    window = cycle_window(StickSlipProblem(fig7_system, FIG7_PATH), stable.state,
                          stable.param, FIG7.bounds)
    assert (window.low.kind, window.high.kind) == ("F", "GR-SL")
    assert window.low.value == pytest.approx(f2.value, abs=1e-6)
    assert window.high.value == pytest.approx(first.branch.points[0].param, abs=1e-6)
    assert window.stick_phases == 1 and window.period == pytest.approx(
        stable.monitors["period"], rel=1e-9
    )
    unstable = next(p for p in first.branch.points if p.monitors["max_multiplier"] > 2.0)
    with pytest.raises(OrbitError, match="not stable"):
        cycle_window(StickSlipProblem(fig7_system, FIG7_PATH), unstable.state,
                     unstable.param, FIG7.bounds)
    with pytest.raises(OrbitError, match="not a stick-slip cycle"):
        stick_phases_of(first.problem.k, stable.state[:-1])
    two = StickSlipProblem(fig7_system, FIG7_PATH, stick_phases=2)
    with pytest.raises(OrbitError, match="1 stick phases, the problem 2"):
        cycle_window(two, stable.state, stable.param, FIG7.bounds)


def test_a_sequence_change_that_cannot_start_ends_the_family_with_the_reason(
    fig7_system: DrillString, monkeypatch: pytest.MonkeyPatch
) -> None:
    from drillstring_twin.analysis.periodic import sequences

    def no_minimum(*args: object) -> float:
        raise ValueError("the bit speed has no interior minimum in this slip phase")

    monkeypatch.setattr(sequences, "dip_time", no_minimum)
    family = _first_family(fig7_system, FIG7_PATH, FIG7.bounds)
    assert len(family.pieces) == 1
    assert family.message.startswith("stopped at GR,")
    assert "could not start: the bit speed has no interior minimum" in family.message


# -- Fig. 6's TR4 (178.94): not a torus point of this model --------------------------------
def test_fig6_has_one_torus_point_where_the_paper_has_tr3_and_tr4(
    fig7_system: DrillString,
) -> None:
    path = CommandPath("eps", 140.0)
    torsional, problem = torsional_branch(fig7_system, path, FIG6.bounds)
    assert {p.n_unstable for p in torsional.points} == {1}  # one real multiplier, no TR
    grazing = grazing_point(torsional)
    assert grazing is not None
    fine = orbit_continuation_options(FIG6.bounds, ds=0.05, ds_max=0.05, max_steps=3000)
    family = stick_slip_family(StickSlipProblem(fig7_system, path),
                               grazing_seed(grazing, problem.layout), FIG6.bounds, fine)
    assert len(family.pieces) == 1 and family.message.startswith("stopped at BEB")
    branch = family.pieces[0].branch
    low_tr = [s for s in branch.special_points if s.type == "TR" and s.value < 182.0]
    assert [round(s.value, 2) for s in low_tr] == [179.89]  # between 180.83 and 178.94
    last_fold = max(s.index for s in branch.special_points if s.type == "F")
    low = branch.points[last_fold:]
    above = next(p for p in reversed(low[: low_tr[0].index - last_fold]) if p.param > 179.95)
    below = next(p for p in low[low_tr[0].index - last_fold :] if p.param < 179.85)
    assert (above.n_unstable, below.n_unstable) == (7, 5)  # a complex pair moves inside
    pair = [m for m in below.spectrum if abs(abs(m) - 1.0) < 0.01]
    assert len(pair) == 2 and all(abs(m.imag) > 0.5 for m in pair)
    # from there to BEB no multiplier comes back to the unit circle
    rest = [p for p in low if p.param <= 179.3]
    assert {p.n_unstable for p in rest} == {5} and rest[-1].param == pytest.approx(175.0)
    gap = [float(np.min(np.abs(np.abs(p.spectrum) - 1.0))) for p in rest]
    assert min(gap) > 0.01 and gap == sorted(gap)  # moving away as eps falls
    stable = [p for p in branch.points[:last_fold] if p.stable and p.param < 182.5]
    assert max(float(np.max(np.abs(p.spectrum))) for p in stable) < 0.95


def test_reproduce_shows_fig6_tr4_not_in_this_model_with_the_evidence(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code = cli_main(["reproduce", "--figures", "6", "--quiet"])
    table = capsys.readouterr().out
    lines = table.splitlines()
    row = next(i for i, line in enumerate(lines) if line.strip().startswith("TR         178.94"))
    assert "not in model" in lines[row] and "ok: no TR of this model there" in lines[row]
    through = [line for line in lines[row + 1 : row + 4] if "through it:" in line]
    assert [line.split()[2] for line in through] == ["torsional", "stick_slip", "stick_slip"]
    assert "TR 179.8907 (+0.53 %, matched to 180.83)" in lines[row + 4]
    assert "Fig. 6 TR 178.94 (not in this model)" in lines[-1]
    assert code == (1 if "FAIL" in table else 0)
    original = analysis_cli.absence_evidence
    monkeypatch.setattr(analysis_cli, "absence_evidence",
                        lambda *args: original(*args)._replace(holds=False))
    assert cli_main(["reproduce", "--figures", "6", "--quiet"]) == 1
    assert "FAIL: evidence lacking" in capsys.readouterr().out
