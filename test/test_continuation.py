"""The generic pseudo-arclength continuation on problems with known answers."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from drillstring_twin.analysis.continuation import (
    Branch,
    ContinuationOptions,
    Linearisation,
    MonitorEvent,
    Natural,
    PointAnalysis,
    PseudoArclength,
    SpectrumKind,
    bifurcation_tests,
    continuation,
)

FloatArray = np.ndarray


class Circle:
    """``x^2 + p^2 = 1``: folds at ``p = +-1``; "eigenvalue" ``2 x``; an event at x = 0.5."""

    param_name = "p"
    spectrum_kind: SpectrumKind = "eigenvalues"

    def __init__(self, events: Sequence[MonitorEvent] = ()) -> None:
        self.events = events
        self.calls = 0

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        self.calls += 1
        x = float(u[0])
        return Linearisation(np.array([x * x + p * p - 1.0]), np.array([[2.0 * x]]),
                             np.array([2.0 * p]))

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        return PointAnalysis(np.array([2.0 * u[0]], dtype=complex), {"x": float(u[0])})


class HopfNormalForm:
    """The trivial branch of the Hopf normal form: eigenvalues ``p +- i``."""

    param_name = "p"
    spectrum_kind: SpectrumKind = "eigenvalues"
    events: Sequence[MonitorEvent] = ()

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        x, y = u
        r2 = x * x + y * y
        residual = np.array([p * x - y - x * r2, x + p * y - y * r2])
        jacobian = np.array(
            [[p - r2 - 2 * x * x, -1.0 - 2 * x * y], [1.0 - 2 * x * y, p - r2 - 2 * y * y]]
        )
        return Linearisation(residual, jacobian, np.array([x, y]))

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        return PointAnalysis(np.linalg.eigvals(linearisation.jacobian).astype(complex))


class Multipliers:
    """``x = p`` with prescribed Floquet multipliers: a complex pair ``0.8 x e^{+-0.7i}``
    (torus at p = 1.25), ``-x/2`` (period doubling at p = 2), and the real pair ``3, x/9``
    (a neutral saddle at p = 3, which is no bifurcation)."""

    param_name = "p"
    spectrum_kind: SpectrumKind = "multipliers"
    events: Sequence[MonitorEvent] = ()

    def __init__(self, fail_above: float = math.inf, interrupt_after: int = 0) -> None:
        self.fail_above = fail_above
        self.interrupt_after = interrupt_after
        self.calls = 0

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        self.calls += 1
        if self.interrupt_after and self.calls > self.interrupt_after:
            raise KeyboardInterrupt
        if p > self.fail_above:
            raise ValueError("undefined here")
        return Linearisation(np.array([u[0] - p]), np.eye(1), np.array([-1.0]))

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        x = float(u[0])
        pair = 0.8 * x * np.exp(0.7j)
        spectrum = np.array([pair, np.conj(pair), -x / 2.0, 3.0, x / 9.0], dtype=complex)
        return PointAnalysis(spectrum, {"x": x})


def _assert_converged(problem: Circle | Multipliers | HopfNormalForm, branch: Branch,
                      tol: float) -> None:
    for point in branch.points:
        residual = problem.linearise(point.state, point.param).residual
        assert np.max(np.abs(residual)) <= tol


def test_fold_is_refined_and_the_branch_turns() -> None:
    problem = Circle([MonitorEvent("HALF", "x", 0.5, terminal=True)])
    options = ContinuationOptions(ds=0.05, ds_max=0.1, max_steps=200)
    branch = continuation(problem, np.array([-1.0]), 0.0, PseudoArclength(), options)
    folds = [s for s in branch.special_points if s.type == "F"]
    assert len(folds) == 1
    assert folds[0].value == pytest.approx(1.0, abs=1e-8)
    assert folds[0].refined
    # the fold of x^2 + p^2 = 1 changes the sign of the "eigenvalue" 2x: no extra BP
    assert [s.type for s in branch.special_points] == ["F", "HALF"]
    end = branch.special_points[-1]
    assert end.state[0] == pytest.approx(0.5, abs=1e-9)
    assert end.value == pytest.approx(math.sqrt(0.75), abs=1e-9)
    assert branch.points[-1].param == end.value
    assert "HALF" in branch.message
    stable = [p.stable for p in branch.points]
    assert stable[0] and not stable[-1]
    _assert_converged(problem, branch, options.newton_tol)


def test_hopf_point_from_the_eigenvalues() -> None:
    problem = HopfNormalForm()
    options = ContinuationOptions(ds=0.13, ds_max=0.2, param_max=1.0)
    branch = continuation(problem, np.zeros(2), -1.0, PseudoArclength(), options)
    hopf = [s for s in branch.special_points if s.type == "H"]
    assert len(hopf) == 1
    assert hopf[0].value == pytest.approx(0.0, abs=1e-8)
    assert branch.points[-1].param == pytest.approx(1.0, abs=1e-9)
    assert "bound" in branch.message


def test_torus_and_period_doubling_but_no_neutral_saddle() -> None:
    problem = Multipliers()
    options = ContinuationOptions(ds=0.1, ds_max=0.3, param_min=0.1, param_max=4.0)
    branch = continuation(problem, np.array([0.2]), 0.2, PseudoArclength(), options)
    found = {s.type: s.value for s in branch.special_points}
    assert set(found) == {"TR", "PD"}
    assert found["TR"] == pytest.approx(1.25, abs=1e-8)
    assert found["PD"] == pytest.approx(2.0, abs=1e-8)
    n_unstable = [p.n_unstable for p in branch.points]
    assert n_unstable[0] == 1 and n_unstable[-1] == 4  # 3.0 always, then the pair and -x/2


def test_test_functions_do_not_change_sign_when_a_pair_collides() -> None:
    # a complex pair outside the unit circle meeting on the real axis is not a bifurcation
    before = bifurcation_tests(np.array([1.5 + 0.01j, 1.5 - 0.01j, 0.3]), "multipliers")
    after = bifurcation_tests(np.array([1.52, 1.48, 0.3], dtype=complex), "multipliers")
    assert np.sign(before["TR"].value) == np.sign(after["TR"].value)
    assert np.sign(before["BP"].value) == np.sign(after["BP"].value)


def test_newton_failure_is_reported_with_its_parameter_value() -> None:
    problem = Multipliers(fail_above=0.5)
    options = ContinuationOptions(ds=0.1, ds_min=1e-4, ds_max=0.1, param_max=4.0)
    branch = continuation(problem, np.array([0.0]), 0.0, PseudoArclength(), options)
    assert branch.failures, branch.message
    assert branch.failures[-1].param == pytest.approx(0.5, abs=2e-4)
    assert "lost the branch" in branch.message
    assert all(p.param <= 0.5 for p in branch.points)
    _assert_converged(Multipliers(), branch, options.newton_tol)


def test_unconverged_start_is_not_returned() -> None:
    problem = Multipliers(fail_above=0.5)
    branch = continuation(problem, np.array([1.0]), 1.0)
    assert branch.points == []
    assert branch.failures and branch.failures[0].param == 1.0


def test_interrupt_keeps_the_points_computed() -> None:
    problem = Multipliers(interrupt_after=12)
    options = ContinuationOptions(ds=0.1, ds_max=0.1, param_max=4.0)
    branch = continuation(problem, np.array([0.2]), 0.2, PseudoArclength(), options)
    assert branch.interrupted
    assert 1 <= len(branch.points) < 12
    _assert_converged(Multipliers(), branch, options.newton_tol)


def test_natural_parameter_stepping_goes_the_requested_way() -> None:
    problem = Circle()
    options = ContinuationOptions(ds=-0.1, ds_max=0.1, param_min=-0.75, max_steps=50)
    branch = continuation(problem, np.array([-1.0]), 0.0, Natural(), options)
    params = branch.params
    assert np.all(np.diff(params) < 0)
    assert params[-1] == pytest.approx(-0.75, abs=1e-9)
    _assert_converged(problem, branch, options.newton_tol)


def test_bad_options_are_rejected() -> None:
    with pytest.raises(ValueError):
        ContinuationOptions(ds=0.0)
    with pytest.raises(ValueError):
        ContinuationOptions(param_min=2.0, param_max=1.0)
    with pytest.raises(ValueError):
        continuation(Circle(), np.array([-1.0]), 0.0, direction=np.zeros(2))
