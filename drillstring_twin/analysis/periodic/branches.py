"""Starting and continuing branches of periodic orbits: seeds at the Hopf point, at a
grazing orbit or from a simulated cycle, and the torsional and stick-slip continuations
(which detect folds of cycles F, torus TR and period-doubling PD points).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...model import (
    DEFAULT_STEP,
    DrillString,
    EventKind,
    HybridState,
    Mode,
    ParameterError,
    Stepper,
    equilibrium_branch,
    held_rotation,
    hopf_friction_slope,
    initial_state,
    rotating_state,
    sticking_state,
)
from ...model.layout import StateLayout
from ...model.speed_equilibria import hopf_wob, motor_limit_wob
from ..continuation import (
    Branch,
    BranchPoint,
    ContinuationOptions,
    Progress,
    PseudoArclength,
    continuation,
)
from .segments import OrbitError, OrbitOptions, stick_command, stick_flow
from .shooting import (
    CommandPath,
    OrbitPath,
    SpeedPath,
    StickSlipProblem,
    TorsionalProblem,
    check_path,
)

FloatArray = NDArray[np.float64]


# -- seeds ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Seed:
    """A start for a continuation: the unknowns, the parameter and the direction to go."""

    u: FloatArray
    p: float
    direction: FloatArray


def hopf_seed(
    system: DrillString,
    path: CommandPath,
    bounds: tuple[float, float],
    options: OrbitOptions | None = None,
    amplitude: float = 0.05,
) -> Seed:
    """Small torsional oscillation near the Hopf point (from its eigenvector), converged
    with its bit-speed amplitude fixed, pointing towards growing amplitude."""
    branch = equilibrium_branch(system, path.vary, path.fixed, bounds)
    hopf = [s for s in branch.special_points if s.type == "H"]
    if not hopf:
        fixed_name = "ups" if path.vary == "eps" else "eps"
        raise OrbitError(
            f"no Hopf point for {path.vary} in {bounds} at {fixed_name} = {path.fixed:g}"
        )
    h = hopf[0]
    q = system.friction_slope(h.speed, h.point.eps)
    center = system.reduced(rotating_state(system, h.speed, h.point.ups).y)
    return _small_torsional_orbit(system, path, options, center, q, h.value, amplitude)


def hopf_setpoint(system: DrillString, eps: float) -> float:
    """``Omega_H(eps)``: the setpoint below which the held rotation at the weight on bit
    ``eps`` is unstable, the inverse of
    :func:`~drillstring_twin.model.speed_equilibria.hopf_wob`:
    ``ln(eps a (mu_sb - mu_cb) / q_H) / a``. OrbitError where there is none: no friction
    weakening, or ``Omega_H <= 0`` (the held rotation is stable at every setpoint)."""
    p = system.params
    weakening = p.friction_decay * (p.mu_sb - p.mu_cb)
    if weakening <= 0.0:
        raise OrbitError(f"no Hopf point at eps = {eps:g}: no friction weakening")
    ratio = eps * weakening / hopf_friction_slope(system)
    if ratio <= 1.0:
        raise OrbitError(
            f"no Hopf point at eps = {eps:g}: the held rotation is stable at every setpoint "
            f"(the Hopf setpoint ln({ratio:.6g}) / a is not above 0)"
        )
    return math.log(ratio) / p.friction_decay


def held_hopf_value(system: DrillString, path: SpeedPath) -> float:
    """Where the held rotation on ``path`` loses stability (the closed-form Hopf WOB at a
    fixed setpoint, or the Hopf setpoint at a fixed WOB); OrbitError where there is none or
    where the motor cannot hold the rotation there."""
    check_path(system, path)
    if path.vary == "eps":
        value = hopf_wob(system, path.fixed)
        if not math.isfinite(value):
            raise OrbitError(
                f"no Hopf point at the setpoint {path.fixed:g}: no friction weakening"
            )
    else:
        value = hopf_setpoint(system, path.fixed)
    point = path.point(value)
    limit = motor_limit_wob(system, point.setpoint)
    if point.eps > limit:
        raise OrbitError(
            f"no Hopf point of the held rotation on this path: at its Hopf point (eps "
            f"{point.eps:.6g}, setpoint {point.setpoint:.6g}) the motor cannot hold the "
            f"setpoint (its limit is eps = {limit:.6g} there)"
        )
    return value


def held_hopf_seed(
    system: DrillString,
    path: SpeedPath,
    options: OrbitOptions | None = None,
    amplitude: float = 0.05,
) -> Seed:
    """As :func:`hopf_seed`, for a speed-driven string along ``eps`` at a fixed setpoint or
    along the setpoint at a fixed ``eps``: the held rotation loses stability at the closed
    form :func:`held_hopf_value`."""
    value = held_hopf_value(system, path)
    point = path.point(value)
    try:
        rotation = held_rotation(system, point)
    except ParameterError as error:
        raise OrbitError(f"no held rotation at the Hopf point: {error}") from error
    q = system.friction_slope(point.setpoint, point.eps)
    center = system.reduced(rotation.state.y)
    return _small_torsional_orbit(system, path, options, center, q, value, amplitude)


def _small_torsional_orbit(
    system: DrillString,
    path: OrbitPath,
    options: OrbitOptions | None,
    center: FloatArray,
    slope: float,
    value: float,
    amplitude: float,
) -> Seed:
    """The torsional orbit about the rotation ``center`` at the Hopf point ``value`` (friction
    slope ``slope`` there), converged with its bit-speed amplitude fixed."""
    eigenvalues, vectors = np.linalg.eig(system.slip_matrix(slope))
    index = int(np.argmax(np.where(eigenvalues.imag > 1e-9, eigenvalues.real, -np.inf)))
    omega = float(eigenvalues[index].imag)
    v = vectors[:, index]
    bit = system.layout.bit_speed
    # phase at the minimum of the bit speed: Re(v_b c) = -|v_b|
    direction = np.real(v * (-np.conj(v[bit]) / abs(v[bit]))) / abs(v[bit])
    m = direction.size
    speed = float(center[bit])
    problem = TorsionalProblem(system, path, options)
    radius = amplitude * max(1.0, speed)
    z = np.concatenate([center + radius * direction, [2.0 * math.pi / omega, value]])
    for _ in range(20):
        lin = problem.linearise(z[: m + 1], float(z[-1]))
        residual = np.append(lin.residual, z[bit] - (speed - radius))
        if np.max(np.abs(residual)) < 1e-10:
            start_direction = np.concatenate([direction, [0.0, 0.0]])
            return Seed(z[: m + 1].copy(), float(z[-1]), start_direction)
        amplitude_row = np.zeros(m + 2)
        amplitude_row[bit] = 1.0
        matrix = np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), amplitude_row])
        z = z + np.linalg.solve(matrix, -residual)
    raise OrbitError(f"the small torsional orbit near H ({path.vary} = {value:.6g}) diverged")


def grazing_seed(torsional: BranchPoint, layout: StateLayout) -> Seed:
    """The stick-slip start at a grazing torsional orbit: its section point is on the
    break-away section, ``T1`` = its period, ``T2 = 0``; direction: growing stick time."""
    m, k = layout.reduced_size, layout.stick_size
    x0 = torsional.state[:m]
    period = float(torsional.state[m])
    u = np.concatenate([layout.stick_part(x0), [period, 0.0]])
    direction = np.zeros(u.size + 1)  # in (u, p)
    direction[k] = -1.0
    direction[k + 1] = 1.0
    return Seed(u, torsional.param, direction)


def simulation_seed(
    system: DrillString,
    path: OrbitPath,
    value: float,
    initial: HybridState | None = None,
    transient: float = 60.0,
) -> Seed | None:
    """A stick-slip cycle reached by simulation (from rest unless ``initial`` is given) at
    ``value`` of the swept command, or None when the run does not settle on stick-slip (a
    speed-driven string's setpoint must also have ramped up to the commanded one)."""
    check_path(system, path)
    point = path.point(value)
    if initial is not None:
        start = initial
    elif system.loop is None:
        start = sticking_state(system, 0.0)
    else:
        start = initial_state(system, point, "rest")
    stepper = Stepper(system, start, max_step=DEFAULT_STEP)
    stepper.advance(transient, point)
    for _ in range(5000):
        if stepper.state.mode == Mode.STICK:
            break
        stepper.advance(0.01, point)
    else:
        return None
    layout = system.layout
    if layout.has_speed_loop and stepper.state.y[layout.setpoint] != stick_command(point):
        return None  # the setpoint still ramps: not yet a cycle at these commands
    wait = stick_flow(system).break_away_time(
        layout.stick_part(system.reduced(stepper.state.y)), stick_command(point),
        system.params.mu_sb * point.eps,
    )
    if wait is None:
        return None  # permanent sticking
    if wait > 0.0:
        stepper.advance(wait, point)
    section = system.reduced(stepper.state.y).copy()
    t_section = stepper.state.time
    events: list[tuple[float, EventKind]] = []
    while len(events) < 2 and stepper.state.time - t_section < 200.0:
        for event in stepper.advance(0.05, point):
            if event.time - t_section > 1e-9:
                events.append((event.time - t_section, event.kind))
    if [kind for _, kind in events[:2]] != [EventKind.STOP, EventKind.BREAKAWAY_FORWARD]:
        return None
    t_slip, t_end = events[0][0], events[1][0]
    u = np.concatenate([layout.stick_part(section), [t_slip, t_end - t_slip]])
    direction = np.zeros(u.size + 1)  # in (u, p): along the swept command
    direction[-1] = 1.0
    return Seed(u, value, direction)


# -- branches ---------------------------------------------------------------------------------
def orbit_continuation_options(
    bounds: tuple[float, float], **changes: float
) -> ContinuationOptions:
    """Default continuation options for periodic orbits within ``bounds``."""
    low, high = sorted(bounds)
    settings: dict[str, float] = {
        "ds": 0.2, "ds_min": 1e-6, "ds_max": 1.5, "max_steps": 600, "param_min": low,
        "param_max": high, "newton_tol": 1e-9, "refine_tol": 1e-9,
    }
    settings.update(changes)
    return ContinuationOptions(**settings)  # type: ignore[arg-type]


def torsional_branch(
    system: DrillString,
    path: OrbitPath,
    bounds: tuple[float, float],
    options: ContinuationOptions | None = None,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> tuple[Branch, TorsionalProblem]:
    """Torsional oscillations from the Hopf point in ``bounds`` (of the constant rotation, or
    of the held rotation for a :class:`SpeedPath`) until they graze ``w_b = 0`` (GR-SL)."""
    problem = TorsionalProblem(system, path, orbit_options)
    if isinstance(path, SpeedPath):
        value = held_hopf_value(system, path)
        low, high = sorted(bounds)
        if not low <= value <= high:
            raise OrbitError(
                f"the Hopf point of the held rotation ({path.vary} = {value:.6g}) is outside "
                f"the range [{low:g}, {high:g}]"
            )
        seed = held_hopf_seed(system, path, orbit_options)
    else:
        seed = hopf_seed(system, path, bounds, orbit_options)
    branch = continuation(
        problem, seed.u, seed.p, PseudoArclength(), options or orbit_continuation_options(bounds),
        direction=seed.direction, name="torsional", progress=progress,
    )
    return branch, problem


def stick_slip_branch(
    system: DrillString,
    path: OrbitPath,
    bounds: tuple[float, float],
    seed: Seed,
    options: ContinuationOptions | None = None,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
    until: Callable[[Branch], bool] | None = None,
) -> tuple[Branch, StickSlipProblem]:
    """Stick-slip cycles continued from ``seed`` (a grazing orbit or a simulated cycle)."""
    problem = StickSlipProblem(system, path, orbit_options)
    branch = continuation(
        problem, seed.u, seed.p, PseudoArclength(), options or orbit_continuation_options(bounds),
        direction=seed.direction, name="stick_slip", progress=progress, until=until,
    )
    return branch, problem
