"""Stability of equilibria: the :class:`Equilibrium` record and the Hopf test of the
constant rotation, for the torque-driven string and under a speed loop.

The slip Jacobian at a constant rotation depends on the operating point only through the
friction slope ``q = -dT_b/dw`` (Section 4.1; MODEL_NOTES), with or without the speed loop
(its rows are linear), so the Hopf point of the rotation is one value ``q_H`` per string.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from .hybrid import DrillString, HybridState
from .parameters import ModelParameters, ParameterError
from .top_drive import SpeedLoop

ComplexArray = NDArray[np.complex128]

IMAG_TOL = 1e-9
"""Eigenvalues with a smaller imaginary part count as real."""
REFINE_XTOL = 1e-13


@dataclass(frozen=True)
class Equilibrium:
    """An equilibrium: ``kind`` is ``"rotation"`` or ``"sticking"``; ``speed`` is the eq. (9)
    measure (the constant bit speed); ``eigenvalues`` are of the mode's linear flow."""

    kind: Literal["rotation", "sticking"]
    speed: float
    state: HybridState
    eigenvalues: ComplexArray

    @property
    def stable(self) -> bool:
        """All eigenvalues in the open left half plane."""
        return bool(np.max(self.eigenvalues.real) < 0.0)


def hopf_test(system: DrillString, friction_slope: float) -> float:
    """Largest real part among the complex eigenvalues of the slip Jacobian (zero at Hopf)."""
    eigenvalues = np.linalg.eigvals(system.slip_matrix(friction_slope))
    complex_pairs = eigenvalues[np.abs(eigenvalues.imag) > IMAG_TOL]
    return float(np.max(complex_pairs.real))


class NoHopfError(ParameterError):
    """The rotation keeps its stability at every friction slope up to the search limit."""


HOPF_SLOPE_LIMIT = 1e6
"""The largest friction slope searched for a Hopf point (eq. (4) gives at most
``eps (mu_sb - mu_cb) a``, far below it)."""


@cache
def _hopf_slope_cached(params: ModelParameters, loop: SpeedLoop | None) -> float:
    system = DrillString(params, loop)
    low, high = 0.0, 1.0
    if hopf_test(system, low) >= 0.0:
        raise ParameterError("the constant rotation is unstable even without friction weakening")
    while hopf_test(system, high) < 0.0:
        high *= 2.0
        if high > HOPF_SLOPE_LIMIT:
            raise NoHopfError(
                f"no Hopf bifurcation of the constant rotation up to the friction slope "
                f"{HOPF_SLOPE_LIMIT:g}"
            )
    return float(brentq(lambda q: hopf_test(system, q), low, high, xtol=REFINE_XTOL))


THRESHOLD_SCAN_POINTS = 1200
"""Friction slopes scanned (geometrically spaced) for sign changes of the spectral abscissa."""


def spectral_abscissa(system: DrillString, friction_slope: float) -> float:
    """Largest real part of the slip Jacobian's eigenvalues at ``friction_slope``."""
    return float(np.max(np.linalg.eigvals(system.slip_matrix(friction_slope)).real))


@cache
def _thresholds_cached(
    params: ModelParameters, loop: SpeedLoop | None, q_max: float
) -> tuple[float, ...]:
    system = DrillString(params, loop)
    grid = np.concatenate([[0.0], np.geomspace(1e-6 * q_max, q_max, THRESHOLD_SCAN_POINTS)])
    values = np.array([spectral_abscissa(system, q) for q in grid])
    found = []
    for k in np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:])):
        found.append(float(brentq(
            lambda q: spectral_abscissa(system, q), grid[k], grid[k + 1], xtol=REFINE_XTOL
        )))
    return tuple(found)


def stability_thresholds(system: DrillString, q_max: float) -> tuple[float, ...]:
    """The friction slopes in ``[0, q_max]`` where the rotation gains or loses stability
    (sign changes of the spectral abscissa, ascending). Stable below the first (when stable
    at ``q = 0``), the stability alternating at each: under a speed loop the rotation can
    regain stability at larger slopes. Slopes closer than the scan's spacing (1200 points,
    geometric, from ``1e-6 q_max``) may be missed in pairs."""
    if not math.isfinite(q_max) or q_max <= 0.0:
        raise ParameterError(f"q_max must be a finite number above 0, got {q_max!r}")
    return _thresholds_cached(system.params, system.loop, float(q_max))


SPEED_LOOP_SLOPE_LIMIT = 1e3
"""The friction slopes scanned for the first loss of stability under a speed loop."""


def hopf_friction_slope(system: DrillString) -> float:
    """``q_H``: the friction slope ``-dT_b/dw`` at which the rotation loses stability (Hopf),
    for the torque-driven string or under its speed loop. Under a speed loop the rotation
    can regain stability at larger slopes, so the first sign change of
    :func:`stability_thresholds` is taken there (a search by doubling can step over an
    unstable interval); the torque-driven search is the paper's, unchanged."""
    if system.loop is None:
        return _hopf_slope_cached(system.params, None)
    thresholds = stability_thresholds(system, SPEED_LOOP_SLOPE_LIMIT)
    if not thresholds:
        raise NoHopfError(
            f"the held rotation keeps its stability up to the friction slope "
            f"{SPEED_LOOP_SLOPE_LIMIT:g}"
        )
    return thresholds[0]
