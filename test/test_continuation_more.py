"""How the generic continuation reports a start point or a branch it cannot follow: each
Newton failure has its own reason, inadmissible points end the branch, bad options are
refused. Toy problems with known answers; none uses the drill-string model."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest

from drillstring_twin.analysis.continuation import (
    ContinuationOptions,
    Linearisation,
    MonitorEvent,
    Natural,
    PointAnalysis,
    PseudoArclength,
    SpectrumKind,
    bifurcation_tests,
    continuation,
    count_unstable,
)

FloatArray = np.ndarray


class Scalar:
    """One equation ``F(x, p) = residual(x, p)`` with the Jacobian the test hands it (which
    may be wrong on purpose); ``admissible(x, p)`` says which points the problem accepts."""

    param_name = "p"
    spectrum_kind: SpectrumKind = "none"
    events: Sequence[MonitorEvent] = ()

    def __init__(
        self,
        residual: Callable[[float, float], float],
        jacobian: Callable[[float, float], float],
        admissible: Callable[[float, float], bool] = lambda x, p: True,
    ) -> None:
        self.residual = residual
        self.jacobian = jacobian
        self.admissible = admissible

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        x = float(u[0])
        return Linearisation(
            np.array([self.residual(x, p)]), np.array([[self.jacobian(x, p)]]), np.array([-1.0])
        )

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        x = float(u[0])
        ok = self.admissible(x, p)
        return PointAnalysis(monitors={"x": x}, admissible=ok, reason="" if ok else "x >= 0.5")


def _start(problem: Scalar, x0: float, p0: float = 0.0, **options: float) -> str:
    branch = continuation(
        problem, np.array([x0]), p0, Natural(), ContinuationOptions(**options)  # type: ignore[arg-type]
    )
    assert branch.points == []
    assert len(branch.failures) == 1 and branch.failures[0].param == p0
    return branch.message


def test_a_non_finite_residual_is_reported() -> None:
    assert _start(Scalar(lambda x, p: math.nan, lambda x, p: 1.0), 0.0) == (
        "the start point did not converge: residual is not finite"
    )


def test_a_singular_jacobian_is_reported() -> None:
    # x^3 = p + 1 at x = 0: the derivative 3 x^2 vanishes there
    message = _start(Scalar(lambda x, p: x**3 - p - 1.0, lambda x, p: 3.0 * x * x), 0.0)
    assert message == "the start point did not converge: singular Jacobian"


def test_a_diverging_newton_iteration_is_reported() -> None:
    # a Jacobian a million times too small sends the first step far off
    message = _start(Scalar(lambda x, p: x - p - 1.0, lambda x, p: 1e-6), 0.0)
    assert message.startswith("the start point did not converge: Newton diverged (residual ")


def test_too_few_newton_iterations_are_reported() -> None:
    # the cube root: Newton doubles the distance each step, x -> -2 x, without diverging fast
    def cube_root(x: float, p: float) -> float:
        return math.copysign(abs(x) ** (1.0 / 3.0), x)

    def slope(x: float, p: float) -> float:
        return abs(x) ** (-2.0 / 3.0) / 3.0

    message = _start(Scalar(cube_root, slope), 0.1, newton_max_iter=4)
    assert message == "the start point did not converge: no convergence in 4 Newton iterations"


def test_an_inadmissible_start_point_is_refused() -> None:
    problem = Scalar(lambda x, p: x - p, lambda x, p: 1.0, lambda x, p: x < 0.5)
    branch = continuation(problem, np.array([0.7]), 0.7)
    assert branch.points == []
    assert branch.message == "the start point is not admissible: x >= 0.5"
    assert branch.failures[0].param == pytest.approx(0.7)


def test_the_branch_ends_where_it_leaves_the_admissible_set() -> None:
    problem = Scalar(lambda x, p: x - p, lambda x, p: 1.0, lambda x, p: x < 0.5)
    options = ContinuationOptions(ds=0.1, ds_max=0.1, param_max=2.0)
    branch = continuation(problem, np.array([0.0]), 0.0, PseudoArclength(), options)
    assert branch.points
    assert all(point.state[0] < 0.5 for point in branch.points)
    assert branch.points[-1].param == pytest.approx(0.4, abs=1e-9)
    assert branch.message.startswith("the solution left the admissible set: x >= 0.5 (p = 0.5")
    assert branch.failures[-1].param == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize(
    "options",
    [{"max_steps": 0}, {"newton_max_iter": 0}, {"ds": 2.0, "ds_max": 1.0},
     {"ds": 1e-6, "ds_min": 1e-5}, {"param_min": 1.0, "param_max": 1.0}],
)
def test_inconsistent_options_are_refused(options: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        ContinuationOptions(**options)  # type: ignore[arg-type]


def test_a_problem_without_a_spectrum_has_no_stability_or_bifurcation_tests() -> None:
    spectrum = np.array([2.0 + 0j, 0.5 + 0j])
    assert count_unstable(spectrum, "none") == 0
    assert bifurcation_tests(spectrum, "none") == {}
    assert count_unstable(spectrum, "eigenvalues") == 2
    assert count_unstable(spectrum, "multipliers") == 1
