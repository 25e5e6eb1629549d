"""Slip-mode flow with its variational equations, for shooting on periodic orbits.

A slip segment of eq. (5) is integrated together with its linearisation: the state
sensitivity ``Phi = dx(T)/dx(0)`` (the reduced state: twists, speeds and, for a speed-driven
string, the loop's states) and the sensitivity to one command (``ups``, ``eps`` or the speed
setpoint). The slip Jacobian at a state depends on the state only through the bit speed, via
``q = -dT_b/dw_b`` (:meth:`DrillString.slip_matrix`), and, with a speed loop, through whether
the motor is saturated there; the chain operator is applied link by link, so a step costs
``O(N)`` per tangent vector. The scheme is the fixed-step Dormand-Prince 5th-order method of
:mod:`.kernel` with ``n_steps`` equal steps, applied to the augmented system, so ``Phi`` is
the exact derivative of the discrete flow map. As in :mod:`.kernel`, the speed loop is an
argument of its own (``None`` when torque-driven), so that numba compiles the torque-driven
flow without it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ._jit import jit
from .kernel import (
    DP5_A,
    DP5_B,
    SLIP_FORWARD,
    KernelSystem,
    LoopGains,
    chain_field,
    friction_magnitude,
    friction_slope,
    hermite_interior_minimum,
    layout_of,
    motor_torque,
    vector_field,
)

FloatArray = NDArray[np.float64]

PARAM_NONE = 0
PARAM_UPS = 1
PARAM_EPS = 2
PARAM_SETPOINT = 3  # the speed loop's setpoint (a constant state in an orbit)


@jit
def _tangent_field(rows: FloatArray, slope: float, system: KernelSystem, out: FloatArray) -> None:
    """``out[r] = A(q) rows[r]`` for every row: the slip Jacobian of eq. (5) (reduced state),
    the linear chain plus the friction weakening ``q`` as negative damping on the bit."""
    layout = layout_of(system)
    bit = layout.bit_speed
    bit_inertia = system.inv_inertia[layout.n_disks - 1]
    for r in range(rows.shape[0]):
        chain_field(rows[r], system, out[r])
        out[r, bit] += slope * rows[r, bit] * bit_inertia


@jit
def _loop_tangent_field(
    y: FloatArray, rows: FloatArray, param: int, system: KernelSystem, loop: LoopGains,
    out: FloatArray,
) -> None:
    """Add the speed loop's part of the slip Jacobian at the state ``y`` to ``out`` (as
    :meth:`DrillString.slip_matrix`): the motor torque follows the demand, or stays at its
    limit where the motor saturates (then only the back-calculation acts on the integral).
    With ``param = PARAM_SETPOINT`` the last row gets the setpoint's inhomogeneous term."""
    layout = layout_of(system, loop)
    table = layout.speeds
    integral, slow, band = layout.loop, layout.loop + 1, layout.loop + 2
    _, demand, torque = motor_torque(y, system, loop)
    saturated = demand != torque
    k0, c0 = system.link_stiffness[0], system.link_damping[0]
    inv_table = system.inv_inertia[0]
    for r in range(rows.shape[0]):
        row = rows[r]
        pipe = k0 * row[0] + c0 * (row[table] - row[table + 1])  # the top link's torque
        error = -row[table] - loop.impedance_gain * row[band]
        if saturated:
            out[r, integral] = -(loop.ki / loop.kp) * row[integral]
        else:
            out[r, table] += (loop.kp * error + loop.ki * row[integral]) * inv_table
            out[r, integral] = error
        out[r, slow] = (pipe - row[slow]) * loop.high_pass_rate
        out[r, band] = (pipe - row[slow] - row[band]) * loop.low_pass_rate
    if param == PARAM_SETPOINT and not saturated:
        last = rows.shape[0] - 1
        out[last, table] += loop.kp * inv_table  # the error grows with the setpoint
        out[last, integral] += 1.0


@jit
def _augmented_field(
    y: FloatArray,
    rows: FloatArray,
    param: int,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    dy: FloatArray,
    drows: FloatArray,
) -> None:
    """Field of the state (kernel layout) and of the tangent rows; the last row carries the
    command sensitivity when ``param`` is set. ``drive`` is as in :func:`.kernel.vector_field`."""
    layout = layout_of(system)
    vector_field(y, SLIP_FORWARD, drive, eps, system, loop, dy)
    w_b = y[layout.bit_speed]
    slope = friction_slope(w_b, eps, system.mu_c, system.mu_s, system.decay)
    _tangent_field(rows, slope, system, drows)
    if loop is not None:
        _loop_tangent_field(y, rows, param, system, loop, drows)
    last = rows.shape[0] - 1
    if param == PARAM_UPS:
        drows[last, layout.speeds] += system.inv_inertia[0]  # the drive acts on the table
    elif param == PARAM_EPS:
        drows[last, layout.bit_speed] -= (
            friction_magnitude(w_b, 1.0, system.mu_c, system.mu_s, system.decay)
            * system.inv_inertia[layout.n_disks - 1]
        )


@jit
def slip_flow(
    y: FloatArray,
    duration: float,
    n_steps: int,
    param: int,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    tangents: FloatArray,
) -> tuple[float, float]:
    """Integrate forward slip (eq. (5)) over ``duration`` in ``n_steps`` equal steps, in place.

    ``y`` is a kernel state (its bit angle accumulates the integral of the bit speed);
    ``drive`` and ``loop`` are as in :func:`.kernel.vector_field` (the torque ``ups``, or the
    setpoint's ramp under the speed loop ``loop``).
    ``tangents`` (rows, reduced size) holds tangent vectors of the reduced state, advanced by
    the linearised flow; with ``param`` set, its last row is advanced with the inhomogeneous
    term of that command (start it at zero to get ``dx/d(command)``).
    Returns the lowest interior local minimum of the bit speed (from the cubic Hermite
    interpolant of each step) and its time, or ``(inf, nan)`` when the bit speed has no
    local minimum inside the segment.
    """
    m = y.size
    k = tangents.shape[0]
    r = tangents.shape[1]
    h = duration / n_steps
    stage_y = np.empty((7, m))
    stage_t = np.empty((7, k, r))
    y_tmp = np.empty(m)
    t_tmp = np.empty((k, r))
    w_index = layout_of(system).bit_speed
    best = math.inf
    best_time = math.nan
    _augmented_field(y, tangents, param, drive, eps, system, loop, stage_y[0], stage_t[0])
    for step in range(n_steps):
        w_start = y[w_index]
        slope_start = stage_y[0, w_index]
        for s in range(5):
            for j in range(m):
                acc = 0.0
                for c in range(s + 1):
                    acc += DP5_A[s, c] * stage_y[c, j]
                y_tmp[j] = y[j] + h * acc
            for a in range(k):
                for j in range(r):
                    acc = 0.0
                    for c in range(s + 1):
                        acc += DP5_A[s, c] * stage_t[c, a, j]
                    t_tmp[a, j] = tangents[a, j] + h * acc
            _augmented_field(
                y_tmp, t_tmp, param, drive, eps, system, loop, stage_y[s + 1], stage_t[s + 1]
            )
        for j in range(m):
            acc = 0.0
            for c in range(6):
                acc += DP5_B[c] * stage_y[c, j]
            y[j] += h * acc
        for a in range(k):
            for j in range(r):
                acc = 0.0
                for c in range(6):
                    acc += DP5_B[c] * stage_t[c, a, j]
                tangents[a, j] += h * acc
        _augmented_field(y, tangents, param, drive, eps, system, loop, stage_y[0], stage_t[0])
        value, where = hermite_interior_minimum(
            w_start, slope_start * h, y[w_index], stage_y[0, w_index] * h
        )
        at_start = step == 0 and where < 1e-6
        at_end = step == n_steps - 1 and where > 1.0 - 1e-6
        if value < best and not (at_start or at_end):
            best, best_time = value, (step + where) * h
    return best, best_time
