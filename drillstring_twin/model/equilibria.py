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

A speed loop with integral action holds the top drive at its setpoint, so its constant
rotation (:func:`held_rotation`) has every disk at the setpoint: each link carries the bit's
friction plus the ground damping below it, and the motor supplies that plus the top's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from .hybrid import Commands, DrillString, HybridState, Mode, OperatingPoint, SpeedPoint
from .kernel import friction_magnitude
from .parameters import ModelParameters, ParameterError

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
SweepParameter = Literal["eps", "ups"]

_IMAG_TOL = 1e-9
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
    and ``rotating`` in :func:`held_rotation`.

    Raises ParameterError when the named equilibrium does not exist at ``point``.
    """
    system.check_commands(point)
    if name == "rest":
        n = system.n_disks
        return HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)
    if isinstance(point, SpeedPoint):
        return _initial_speed_state(system, point, name)
    if name == "rotating":
        rotation = stable_rotation(system, point)
        if rotation is None:
            raise ParameterError(
                f"no stable constant rotation exists at ups = {point.ups}, eps = {point.eps}"
            )
        return rotation.state.copy()
    if name == "sticking":
        if not sticking_exists(system, point):
            raise ParameterError(
                f"no sticking equilibrium at ups = {point.ups}, eps = {point.eps}: "
                f"|ups| exceeds the break-away torque mu_sb eps = {system.params.mu_sb * point.eps}"
            )
        return sticking_state(system, point.ups)
    raise ParameterError(f"initial state must be one of {INITIAL_STATES}, got {name!r}")


def _initial_speed_state(system: DrillString, point: SpeedPoint, name: str) -> HybridState:
    if name == "rotating":
        rotation = held_rotation(system, point)
        if not rotation.stable:
            raise ParameterError(
                f"the constant rotation at the setpoint {point.setpoint} (eps = {point.eps}) "
                "is unstable under this speed loop"
            )
        return rotation.state.copy()
    if name == "sticking":
        raise ParameterError(
            "a speed-driven string has no sticking equilibrium at a setpoint above 0 (the top "
            "drive winds the string up until the bit breaks away): start from rest"
        )
    raise ParameterError(f"initial state must be one of {INITIAL_STATES}, got {name!r}")


def held_rotation(system: DrillString, point: SpeedPoint) -> Equilibrium:
    """The constant rotation a speed loop holds at ``point``: every disk at the setpoint.

    The loop's integral holds the motor torque ``tau_m = Ki int e`` (so ``e = 0``), the
    band-passed torque is 0 and the high-pass's state is the top link's torque.
    ParameterError when the motor cannot supply the torque within its limits, or the
    loop has no integral action (``Ki = 0``: the top drive then turns below its setpoint).
    """
    loop = system.loop
    if loop is None or not isinstance(point, SpeedPoint):
        raise ParameterError("held_rotation needs a speed-driven string and a SpeedPoint")
    speed = point.setpoint
    if speed <= 0.0:
        raise ParameterError("a held rotation needs a setpoint above 0")
    if loop.ki == 0.0:
        raise ParameterError("without integral action (Ki = 0) the loop holds no setpoint")
    p = system.params
    friction = friction_magnitude(speed, point.eps, p.mu_cb, p.mu_sb, p.friction_decay)
    ground = system.chain.ground_damping
    below = np.cumsum(ground[::-1])[::-1]  # ground damping of each disk and those below it
    transmitted = friction + speed * below[1:]  # each link carries what is below it
    motor = float(transmitted[0] + ground[0] * speed)
    if motor > loop.max_torque:
        raise ParameterError(
            f"holding the setpoint {speed} needs the motor torque {motor:.6g}, above its "
            f"limit {loop.max_torque:.6g}"
        )
    loop_states = np.array([motor / loop.ki, transmitted[0], 0.0])
    y = system.make_state(
        transmitted / system.chain.link_stiffness,
        np.full(system.n_disks, speed),
        loop_states=loop_states,
        setpoint=speed,
    )
    q = system.friction_slope(speed, point.eps)
    eigenvalues = np.linalg.eigvals(system.slip_matrix(q)).astype(np.complex128)
    return Equilibrium("rotation", speed, HybridState(y, Mode.SLIP_FORWARD), eigenvalues)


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


def hopf_test(system: DrillString, friction_slope: float) -> float:
    """Largest real part among the complex eigenvalues of the slip Jacobian (zero at Hopf)."""
    eigenvalues = np.linalg.eigvals(system.slip_matrix(friction_slope))
    complex_pairs = eigenvalues[np.abs(eigenvalues.imag) > _IMAG_TOL]
    return float(np.max(complex_pairs.real))


@cache
def _hopf_slope_cached(params: ModelParameters) -> float:
    system = DrillString(params)
    low, high = 0.0, 1.0
    if hopf_test(system, low) >= 0.0:
        raise ParameterError("the constant rotation is unstable even without friction weakening")
    while hopf_test(system, high) < 0.0:
        high *= 2.0
        if high > 1e6:
            raise ParameterError("no Hopf bifurcation of the constant rotation was found")
    return float(brentq(lambda q: hopf_test(system, q), low, high, xtol=REFINE_XTOL))


def hopf_friction_slope(system: DrillString) -> float:
    """``q_H``: the friction slope ``-dT_b/dw`` at which the rotation loses stability (Hopf)."""
    return _hopf_slope_cached(system.params)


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
