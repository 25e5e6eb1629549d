"""Equilibria of the hybrid system and their bifurcations (Section 4.1 of the paper).

Constant rotation: every disk turns at ``w`` with
``(zeta_rt + zeta_rb) w + [mu_cb + (mu_sb - mu_cb) exp(-a w)] eps = ups``; each link's twist
is its transmitted torque ``h = ups - zeta_rt w`` over its stiffness (``x_c`` of Section 4.1).
Bit sticking: all speeds zero and each twist ``ups / beta`` (``x_bs``), while
``|ups| <= mu_sb eps``. The slip Jacobian at a rotating equilibrium depends on the operating
point only through ``q = -dT_b/dw``, so the fold F1 is ``q = zeta_rt + zeta_rb`` and the Hopf
point ``q = q_H(n)``. Along a sweep of ``eps`` or ``ups`` the rotating branch is a graph over
``w``, which this module samples to detect H, F1 and the boundary-equilibrium point BEB
(``w -> 0``, where the branch meets the sticking one), then refines by root finding.

The equilibria of a string under a speed loop are in :mod:`.speed_equilibria`; the Hopf
test here serves both (the loop's rows join the slip Jacobian).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from .hybrid import Commands, DrillString, HybridState, Mode, OperatingPoint, SpeedPoint
from .parameters import ParameterError
from .speed_equilibria import initial_speed_state
from .stability import REFINE_XTOL, Equilibrium, hopf_friction_slope, hopf_test

__all__ = ["Equilibrium", "hopf_friction_slope", "hopf_test"]  # also from here, as before

FloatArray = NDArray[np.float64]
SweepParameter = Literal["eps", "ups"]


@dataclass(frozen=True)
class SpecialPoint:
    """A bifurcation point on a branch: ``type`` H, F1 or BEB, at ``param`` = ``value``."""

    type: str
    param: SweepParameter
    value: float
    speed: float
    point: OperatingPoint


@dataclass(frozen=True)
class EquilibriumBranch:
    """Equilibria along a one-parameter sweep, as sampled points and refined special points.

    ``rotation`` rows are (parameter value, speed ``w``, stable 0/1); ``sticking`` rows are
    (parameter value, stable 0/1) where the sticking equilibrium exists.
    """

    param: SweepParameter
    fixed: float
    rotation: FloatArray
    sticking: FloatArray
    special_points: list[SpecialPoint]


def _slip_curve(system: DrillString, w: float, eps: float) -> float:
    """Left side of the constant-rotation equation minus nothing: ``(z_rt+z_rb) w + T_b(w)``."""
    p = system.params
    return (p.zeta_rt + p.zeta_rb) * w + (
        p.mu_cb + (p.mu_sb - p.mu_cb) * math.exp(-p.friction_decay * w)
    ) * eps


def rotation_speeds(system: DrillString, point: OperatingPoint) -> list[float]:
    """Every constant-rotation speed ``w`` at the operating point, ascending.

    For ``ups > 0`` the bit turns forwards (``w > 0``); the friction law is odd, so
    ``ups < 0`` mirrors the result.
    """
    if point.ups == 0.0:
        return []
    sign = 1.0 if point.ups > 0 else -1.0
    ups = abs(point.ups)
    p = system.params
    total_damping = p.zeta_rt + p.zeta_rb

    def residual(w: float) -> float:
        return _slip_curve(system, w, point.eps) - ups

    w_max = ups / total_damping  # residual(w_max) >= 0 since T_b >= 0
    slope0 = point.eps * (p.mu_sb - p.mu_cb) * p.friction_decay
    speeds: list[float] = []
    if residual(0.0) < 0.0:
        speeds.append(brentq(residual, 0.0, w_max, xtol=REFINE_XTOL))
    elif slope0 > total_damping:
        # residual is convex with its minimum where q(w) = zeta_rt + zeta_rb
        w_min = math.log(slope0 / total_damping) / p.friction_decay
        lowest = residual(w_min)
        if lowest == 0.0:
            speeds.append(w_min)  # exactly at the fold F1: a double root
        elif lowest < 0.0:
            speeds.append(brentq(residual, 0.0, w_min, xtol=REFINE_XTOL))
            speeds.append(brentq(residual, w_min, max(w_max, w_min * 2.0), xtol=REFINE_XTOL))
    return sorted(sign * w for w in speeds)


def rotating_state(system: DrillString, speed: float, ups: float) -> HybridState:
    """The constant-rotation state ``x_c``: speeds ``w`` and twists ``h / beta``."""
    transmitted = ups - system.params.zeta_rt * speed
    twists = transmitted / system.chain.link_stiffness
    y = system.make_state(twists, np.full(system.n_disks, speed))
    return HybridState(y, Mode.SLIP_FORWARD if speed > 0 else Mode.SLIP_BACKWARD)


def sticking_state(system: DrillString, ups: float) -> HybridState:
    """The bit-sticking state ``x_bs``: speeds zero, twists ``ups / beta``."""
    y = system.make_state(ups / system.chain.link_stiffness, np.zeros(system.n_disks))
    return HybridState(y, Mode.STICK)


InitialStateName = Literal["rest", "rotating", "sticking"]
INITIAL_STATES: tuple[InitialStateName, ...] = ("rest", "rotating", "sticking")


def initial_state(system: DrillString, point: Commands, name: InitialStateName) -> HybridState:
    """A named initial state: ``rest`` (no twist, no motion, bit stuck), ``rotating`` (the
    stable constant-rotation equilibrium ``x_c``) or ``sticking`` (the equilibrium ``x_bs``).
    A speed-driven string starts ``rest`` with its setpoint at 0 (it ramps up from there),
    ``rotating`` in :func:`~.speed_equilibria.held_rotation` and ``sticking`` in
    :func:`~.speed_equilibria.held_sticking`.

    Raises ParameterError when the named equilibrium does not exist at ``point``.
    """
    system.check_commands(point)
    if name not in INITIAL_STATES:
        raise ParameterError(f"initial state must be one of {INITIAL_STATES}, got {name!r}")
    if name == "rest":
        n = system.n_disks
        return HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)
    if isinstance(point, SpeedPoint):
        return initial_speed_state(system, point, name)
    if name == "rotating":
        rotation = stable_rotation(system, point)
        if rotation is None:
            raise ParameterError(
                f"no stable constant rotation exists at ups = {point.ups}, eps = {point.eps}"
            )
        return rotation.state.copy()
    if not sticking_exists(system, point):  # name == "sticking"
        raise ParameterError(
            f"no sticking equilibrium at ups = {point.ups}, eps = {point.eps}: "
            f"|ups| exceeds the break-away torque mu_sb eps = {system.params.mu_sb * point.eps}"
        )
    return sticking_state(system, point.ups)


def sticking_exists(system: DrillString, point: OperatingPoint) -> bool:
    """Whether ``x_bs`` exists: the reaction ``ups`` is within break-away (``<= mu_sb eps``)."""
    return abs(point.ups) <= system.params.mu_sb * point.eps


def equilibria(system: DrillString, point: OperatingPoint) -> list[Equilibrium]:
    """Every equilibrium at the operating point: the rotating ones, then sticking if it exists."""
    found = []
    for speed in rotation_speeds(system, point):
        q = system.friction_slope(speed, point.eps)
        found.append(
            Equilibrium(
                "rotation",
                speed,
                rotating_state(system, speed, point.ups),
                np.linalg.eigvals(system.slip_matrix(q)).astype(np.complex128),
            )
        )
    if sticking_exists(system, point):
        found.append(
            Equilibrium(
                "sticking",
                0.0,
                sticking_state(system, point.ups),
                np.linalg.eigvals(system.stick_matrix()).astype(np.complex128),
            )
        )
    return found


def stable_rotation(system: DrillString, point: OperatingPoint) -> Equilibrium | None:
    """The stable constant-rotation equilibrium, if there is one."""
    stable = [e for e in equilibria(system, point) if e.kind == "rotation" and e.stable]
    return stable[-1] if stable else None


def fold_friction_slope(system: DrillString) -> float:
    """``q`` at the fold F1 of the rotating equilibria: ``zeta_rt + zeta_rb``."""
    return system.params.zeta_rt + system.params.zeta_rb


def _branch_parameter(system: DrillString, param: SweepParameter, fixed: float, w: float) -> float:
    """Value of the swept parameter at which ``w`` is a constant-rotation speed."""
    p = system.params
    total_damping = p.zeta_rt + p.zeta_rb
    weight = p.mu_cb + (p.mu_sb - p.mu_cb) * math.exp(-p.friction_decay * w)
    if param == "eps":
        return (fixed - total_damping * w) / weight
    return total_damping * w + weight * fixed


def _branch_slope(system: DrillString, param: SweepParameter, fixed: float, w: float) -> float:
    """``q(w)`` along the branch."""
    eps = _branch_parameter(system, param, fixed, w) if param == "eps" else fixed
    return system.friction_slope(w, eps)


def _operating_point(param: SweepParameter, fixed: float, value: float) -> OperatingPoint:
    return OperatingPoint(ups=fixed, eps=value) if param == "eps" else OperatingPoint(value, fixed)


def equilibrium_branch(
    system: DrillString,
    param: SweepParameter,
    fixed: float,
    bounds: tuple[float, float],
    n_samples: int = 400,
) -> EquilibriumBranch:
    """Sweep ``param`` (``"eps"`` with ``ups = fixed``, or ``"ups"`` with ``eps = fixed``) over
    ``bounds``: sample both rotating branches and the sticking branch, detect H, F1 and BEB
    by sign changes of their test functions and refine them to ``REFINE_XTOL`` in ``w``."""
    if param not in ("eps", "ups"):
        raise ParameterError(f"the swept parameter must be 'eps' or 'ups', got {param!r}")
    low, high = sorted(float(b) for b in bounds)
    if not (math.isfinite(low) and math.isfinite(high)) or low == high:
        raise ParameterError(f"bounds must be two different finite numbers, got {bounds}")
    if fixed <= 0.0:
        raise ParameterError(f"the fixed parameter must be > 0, got {fixed}")
    p = system.params
    total_damping = p.zeta_rt + p.zeta_rb
    w_end = (
        fixed / total_damping
        if param == "eps"
        else max(1.0, (high - p.mu_cb * fixed) / total_damping)
    )
    # the rotating branch as a graph over w (denser near w = 0, where the fold and BEB lie)
    ws = w_end * np.linspace(0.0, 1.0, n_samples) ** 2
    values = np.array([_branch_parameter(system, param, fixed, w) for w in ws])
    slopes = np.array([_branch_slope(system, param, fixed, w) for w in ws])
    q_hopf = hopf_friction_slope(system)
    q_fold = fold_friction_slope(system)
    inside = (values >= low) & (values <= high)
    rotation = np.column_stack([values, ws, (slopes < q_hopf).astype(float)])[inside]

    special: list[SpecialPoint] = []
    for label, q_star in (("H", q_hopf), ("F1", q_fold)):
        test = slopes - q_star
        for i in np.nonzero(np.sign(test[:-1]) * np.sign(test[1:]) < 0)[0]:
            w_star = brentq(
                lambda w, q=q_star: _branch_slope(system, param, fixed, w) - q,
                ws[i],
                ws[i + 1],
                xtol=REFINE_XTOL,
            )
            q_star_found = _branch_slope(system, param, fixed, w_star)
            if label == "H" and abs(hopf_test(system, q_star_found)) > 1e-7:
                continue  # no complex pair crosses the imaginary axis here
            value = _branch_parameter(system, param, fixed, w_star)
            if low <= value <= high:
                special.append(
                    SpecialPoint(label, param, value, w_star, _operating_point(param, fixed, value))
                )
    beb_value = _branch_parameter(system, param, fixed, 0.0)
    if low <= beb_value <= high:
        special.append(
            SpecialPoint("BEB", param, beb_value, 0.0, _operating_point(param, fixed, beb_value))
        )

    grid = np.linspace(low, high, n_samples)
    exists = grid >= beb_value if param == "eps" else grid <= beb_value
    sticking = np.column_stack([grid[exists], np.ones(int(exists.sum()))])
    special.sort(key=lambda s: s.value)
    return EquilibriumBranch(param, fixed, rotation, sticking, special)
