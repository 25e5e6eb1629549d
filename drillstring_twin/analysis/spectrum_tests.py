"""What the spectrum of a branch point tells the continuation: how many eigenvalues or
multipliers are unstable, the smooth test functions of the stability boundary, and whether a
step between two points resolved the spectrum's change (:func:`unresolved_step`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
SpectrumKind = Literal["eigenvalues", "multipliers", "none"]

_REAL_TOL = 1e-7  # |Im| below this (relative) counts as a real eigenvalue/multiplier

CROSSINGS = {"H": 2, "TR": 2, "PD": 1, "BP": 1}
"""How many eigenvalues or multipliers cross the stability boundary where each test
function changes sign (a complex pair for H and TR, one real value for PD and BP)."""

BEND_FRACTION = 0.5
"""Within a step, the path of a value near the stability boundary may bend towards it by at
most this fraction of its distance at the nearer end (:func:`unresolved_step`)."""

APPROACH_FACTOR = 2.0
"""Within a branch's first step, or a step that changes the number of unstable values, a
value near the stability boundary may change its distance to it by at most this factor
(:func:`unresolved_step`)."""


def count_unstable(spectrum: ComplexArray, kind: SpectrumKind) -> int:
    """Eigenvalues with positive real part, or multipliers outside the unit circle."""
    if kind == "eigenvalues":
        return int(np.sum(spectrum.real > 0.0))
    if kind == "multipliers":
        return int(np.sum(np.abs(spectrum) > 1.0))
    return 0


def _is_real(values: ComplexArray) -> NDArray[np.bool_]:
    return np.abs(values.imag) <= _REAL_TOL * np.maximum(1.0, np.abs(values))


class SpectrumTest(NamedTuple):
    """The value of one test function at a point."""

    value: float  # changes sign at the crossing
    genuine: bool  # the factor nearest to zero is of the kind the label names


def _product_test(genuine: Sequence[float], other: Sequence[float]) -> SpectrumTest:
    """Sign of the product of all factors, magnitude of the smallest one."""
    factors = np.array([*genuine, *other], dtype=float)
    if factors.size == 0:
        return SpectrumTest(1.0, False)
    sign = -1.0 if int(np.sum(factors < 0.0)) % 2 else 1.0
    nearest = int(np.argmin(np.abs(factors)))
    return SpectrumTest(sign * float(abs(factors[nearest])), nearest < len(genuine))


def bifurcation_tests(spectrum: ComplexArray, kind: SpectrumKind) -> dict[str, SpectrumTest]:
    """Test functions of the stability boundary, smooth along a branch.

    Multipliers: ``TR`` from ``prod_{i<j} (mu_i mu_j - 1)`` (zero on a complex pair on the
    unit circle, or at a neutral saddle of two reciprocal real multipliers, which is not
    ``genuine``), ``PD`` from ``prod (1 + mu)``, ``BP`` from ``prod (mu - 1)``.
    Eigenvalues: ``H`` from ``prod_{i<j} (lambda_i + lambda_j)``, ``BP`` from ``prod lambda``.
    Each value has the sign of its product and the size of the factor nearest to zero, so
    collisions of eigenvalues on the real axis do not change its sign.
    """
    real = _is_real(spectrum)
    reals = np.sort(spectrum[real].real)
    upper = spectrum[~real & (spectrum.imag > 0.0)]
    i, j = np.triu_indices(reals.size, k=1)
    if kind == "eigenvalues":
        return {
            "H": _product_test(list(2.0 * upper.real), list(reals[i] + reals[j])),
            "BP": _product_test(list(reals), []),
        }
    if kind == "multipliers":
        return {
            "TR": _product_test(list(np.abs(upper) ** 2 - 1.0), list(reals[i] * reals[j] - 1.0)),
            "PD": _product_test(list(1.0 + reals), []),
            "BP": _product_test(list(reals - 1.0), []),
        }
    return {}


def boundary_distances(spectrum: ComplexArray, kind: SpectrumKind) -> FloatArray:
    """Signed distances of the spectrum to the stability boundary, ascending: ``log |mu|``
    for multipliers, ``Re lambda`` for eigenvalues (``log |exp lambda|``, the same measure on
    the time-one map); positive is unstable."""
    if kind == "multipliers":
        with np.errstate(divide="ignore"):
            return np.sort(np.log(np.abs(spectrum)))
    if kind == "eigenvalues":
        return np.sort(spectrum.real.astype(float))
    return np.zeros(0)


class Previous(NamedTuple):
    """The accepted point before a step's start: its spectrum and its arclength to the start."""

    spectrum: ComplexArray
    ds: float


def unresolved_step(
    base: ComplexArray,
    new: ComplexArray,
    kind: SpectrumKind,
    tests: tuple[Mapping[str, SpectrumTest], Mapping[str, SpectrumTest]],
    band: float,
    ds: float,
    previous: Previous | None = None,
) -> str:
    """Why a step of arclength ``ds`` from a point with spectrum ``base`` to one with ``new``
    (``tests`` at both) does not resolve the change of the spectrum, or ``""`` when it does.

    Two crossings of the boundary within one step can leave every test function's sign as
    it was, and detection then finds neither. A step is unresolved when

    - the number of unstable values changes by more than the test functions that changed
      sign account for (:data:`CROSSINGS`; a sign change counts where the factor nearest
      to zero is genuine at one end): two torus points, or a torus point beside a neutral
      saddle, within the step;
    - a value within ``band`` of the boundary (:func:`boundary_distances`), on the same side
      of it at both ends, may have crossed it and come back within the step. With the
      ``previous`` point, the parabola in arclength through the three distances may bend
      towards the boundary (``c ds^2 / 4``, its largest departure from the chord) by at
      most :data:`BEND_FRACTION` of the distance at the nearer end. Where along the step it
      turns is not trusted: a three-point fit places the turn poorly (trusting the fitted
      parabola's nearest approach misses Fig. 6's PD pair), so the bend counts as if it
      were at the nearer end. A straight approach, as to a fold or a crossing, passes; one
      that turns near the boundary is cut until the turn is resolved. Without the previous
      point, and in a step that changes the number of unstable values (where the signs
      explain the count only up to pairs: a PD inwards beside a TR outwards whose test
      function changes sign again at a product of two real multipliers through 1 looks like
      one PD outwards), the distance may change by at most :data:`APPROACH_FACTOR` within
      the step.

    Values are paired by their rank in :func:`boundary_distances`, which needs no matching
    and is not disturbed by collisions (the rank-ordered distances move no more than any
    pairing of the values does).
    """
    if kind == "none" or base.size != new.size:
        return ""
    before, after = boundary_distances(base, kind), boundary_distances(new, kind)
    change = int(np.sum(after > 0.0)) - int(np.sum(before > 0.0))
    signs = sum(
        CROSSINGS.get(label, 0) for label, test in tests[0].items()
        if label in tests[1] and (test.value > 0.0) != (tests[1][label].value > 0.0)
        and (test.genuine or tests[1][label].genuine)
    )
    if abs(change) > signs:
        return (
            f"{abs(change)} values cross the stability boundary, the test functions account "
            f"for {signs}"
        )
    if band <= 0.0:
        return ""
    near = np.minimum(np.abs(before), np.abs(after))
    watched = (
        np.isfinite(before) & np.isfinite(after) & ((before > 0.0) == (after > 0.0))
        & (near < band)
    )
    history = previous is not None and previous.spectrum.size == base.size
    if previous is not None and history:
        earlier = boundary_distances(previous.spectrum, kind)
        with np.errstate(invalid="ignore"):
            # q(s) = chord(s) + c s (s - ds) through (-previous.ds, 0, ds)
            c = ((after - before) / ds - (before - earlier) / previous.ds) / (ds + previous.ds)
            bend = np.sign(before) * c * ds * ds / 4.0  # towards the boundary, at mid-step
        fast = watched & np.isfinite(earlier) & (bend > BEND_FRACTION * near)
    else:
        fast = np.zeros(before.size, dtype=bool)
    if change or not history:
        fast |= watched & (np.maximum(np.abs(before), np.abs(after)) > APPROACH_FACTOR * near)
    if np.any(fast):
        k = int(np.argmax(fast))
        return (
            f"a value at {abs(before[k]):.3g} and {abs(after[k]):.3g} from the stability "
            f"boundary at the step's ends may have crossed it within the step"
        )
    return ""
