"""Steps that cross the stability boundary twice: two crossings of one test function within
one step leave its sign as it was, so the continuation must cut such steps to see them
(``ContinuationOptions.resolve_spectrum``). Toy problems ``x = p`` whose multipliers are
given functions of ``x``, with the crossings known in closed form, at default options."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pytest

from drillstring_twin.analysis.continuation import (
    Branch,
    ContinuationOptions,
    Linearisation,
    MonitorEvent,
    PointAnalysis,
    continuation,
)
from drillstring_twin.analysis.spectrum_tests import (
    Previous,
    SpectrumKind,
    bifurcation_tests,
    unresolved_step,
)

FloatArray = np.ndarray


class Prescribed:
    """``x = p`` with multipliers ``spectrum(x)``."""

    param_name = "p"
    spectrum_kind: SpectrumKind = "multipliers"
    events: Sequence[MonitorEvent] = ()

    def __init__(self, spectrum: Callable[[float], list[complex]]) -> None:
        self.spectrum = spectrum

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        return Linearisation(np.array([u[0] - p]), np.eye(1), np.array([-1.0]))

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        return PointAnalysis(np.array(self.spectrum(float(u[0])), dtype=complex))


def _flip(x: float) -> list[complex]:
    """A real multiplier that leaves the unit circle through -1 at x = 5.0 and comes back
    at 5.4 (``|mu| = 1.02 - 0.5 (x - 5.2)^2``), beside two that stay inside."""
    return [-(1.02 - 0.5 * (x - 5.2) ** 2), 0.5, 0.3 * np.exp(1j), 0.3 * np.exp(-1j)]


def _two_pairs(x: float) -> list[complex]:
    """Two complex pairs leaving the unit circle, at x = 5.0 and 5.3."""
    a, b = 1.0 + 0.1 * (x - 5.0), 1.0 + 0.1 * (x - 5.3)
    return [a * np.exp(0.7j), a * np.exp(-0.7j), b * np.exp(2j), b * np.exp(-2j), 0.2]


def _run(spectrum: Callable[[float], list[complex]], **changes: float) -> Branch:
    options = ContinuationOptions(param_max=10.0, **changes)  # type: ignore[arg-type]
    return continuation(Prescribed(spectrum), np.array([0.0]), 0.0, options=options)


def _found(branch: Branch, kind: str) -> list[float]:
    return [s.value for s in branch.special_points if s.type == kind]


def test_a_multiplier_out_through_minus_one_and_back_within_a_step_is_resolved() -> None:
    # at default options the step grows to ds_max = 1 and jumps from 4.46 to 5.46
    assert _found(_run(_flip, resolve_spectrum=False), "PD") == []
    branch = _run(_flip)
    assert _found(branch, "PD") == pytest.approx([5.0, 5.4], abs=1e-8)
    assert all(s.refined for s in branch.special_points)
    assert branch.points[-1].param == pytest.approx(10.0)
    unstable = [p.n_unstable for p in branch.points if 5.0 < p.param < 5.4]
    assert unstable and set(unstable) == {1}


def test_two_torus_points_in_one_step_are_resolved_by_the_count_alone() -> None:
    # two pairs leave the circle: the TR test function changes sign twice, the count by 4
    assert _found(_run(_two_pairs, resolve_spectrum=False), "TR") == []
    branch = _run(_two_pairs, resolve_band=0.0)
    assert _found(branch, "TR") == pytest.approx([5.0, 5.3], abs=1e-8)
    assert [p.n_unstable for p in branch.points][-1] == 4


def test_the_default_step_stays_long_away_from_the_boundary() -> None:
    # far from the unit circle the check changes nothing: same points as without it
    def far(x: float) -> list[complex]:
        return [0.5 + 0.01 * x, 3.0 + x, 0.2 * np.exp(1j + 0.1j * x)]

    with_check, without = _run(far), _run(far, resolve_spectrum=False)
    assert np.array_equal(with_check.params, without.params)
    assert with_check.special_points == [] and len(with_check.points) < 20


def _check(base: Sequence[complex], new: Sequence[complex],
           kind: SpectrumKind = "multipliers", band: float = 0.1, ds: float = 1.0,
           previous: tuple[Sequence[complex], float] | None = None) -> str:
    a, b = np.array(base, dtype=complex), np.array(new, dtype=complex)
    before = None if previous is None else Previous(np.array(previous[0], dtype=complex),
                                                    previous[1])
    return unresolved_step(a, b, kind, (bifurcation_tests(a, kind), bifurcation_tests(b, kind)),
                           band, ds, before)


def test_what_a_step_must_resolve() -> None:
    # a crossing the test functions see is resolved: PD and BP, one value each
    assert _check([-0.9, 0.5], [-1.1, 0.5]) == ""
    assert _check([0.9, 0.5], [1.1, 0.5]) == ""
    # two real multipliers out through +1 and -1 is two sign changes: explained
    assert _check([-0.9, 0.9], [-1.1, 1.1]) == ""
    # two through +1: the BP sign is as it was, the count changes by 2
    assert "2 values cross" in _check([0.9, 0.95, 0.1], [1.1, 1.05, 0.1])
    # without the point before, a value may not close on the circle by more than half
    assert "may have crossed" in _check([-0.954, 0.3], [-0.992, 0.3])
    assert _check([-0.954, 0.3], [-0.992, 0.3], band=0.0) == ""
    # with it, a straight approach may land close: it has not turned (a fold, a crossing)
    straight = _check([0.9, 0.3], [0.99, 0.3], ds=0.9, previous=([0.8, 0.3], 1.0))
    assert straight == ""
    # Fig. 6 before its PD pair: 0.8 (0.6 before), 0.954, then 0.992 after a step of 1.67;
    # the approach slows down so much that it may have turned beyond the circle
    turned = _check([-0.954, 0.3], [-0.992, 0.3], ds=1.67, previous=([-0.8, 0.3], 0.6))
    assert "may have crossed" in turned
    # nor does a value leaving the circle on a straight path after a crossing
    assert _check([1.001, 0.3], [1.03, 0.3], ds=1.0, previous=([0.97, 0.3], 1.0)) == ""
    # but in a step that changes the count (here a PD), its signs explain the count only up
    # to pairs, and a value near the circle may not halve its distance either
    calm = _check([-0.5, 0.96], [-0.6, 0.995], ds=0.6, previous=([-0.45, 0.9], 1.0))
    assert calm == ""
    crossing = _check([-0.9, 0.96], [-1.1, 0.995], ds=0.6, previous=([-0.85, 0.9], 1.0))
    assert "may have crossed" in crossing
    # far from the circle, fast motion is no concern, nor is a collision outside it
    assert _check([10.0, 0.01], [30.0, 0.001]) == ""
    assert _check([1.5 + 0.01j, 1.5 - 0.01j, 0.3], [1.52, 1.48, 0.3]) == ""
    # eigenvalues: the distance is the real part
    assert "may have crossed" in _check([-0.05 + 1j, -0.05 - 1j], [-0.01 + 1j, -0.01 - 1j],
                                "eigenvalues")
    # no spectrum, or spectra of different sizes: nothing to compare
    assert _check([], [], "none") == ""
    assert _check([0.9], [1.1, 0.5]) == ""
    assert _check([0.0, 0.5], [0.0, 0.6]) == ""  # a zero multiplier is infinitely far
