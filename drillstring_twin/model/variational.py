"""Slip-mode flow with its variational equations, for shooting on periodic orbits.

A slip segment of eq. (5) is integrated together with its linearisation: the state
sensitivity ``Phi = dx(T)/dx(0)`` (the reduced state: twists, speeds and, for a speed-driven
string, the loop's states) and the sensitivity to one command (``ups``, ``eps`` or the speed
setpoint). The slip Jacobian at a state depends on the state only through the bit speed, via
``q = -dT_b/dw_b`` (:meth:`DrillString.slip_matrix`), and, with a speed loop, through whether
the motor is saturated there; the chain operator (eq. (3)) is applied link by link, so a
step costs ``O(N)`` per tangent vector. The tangent vectors are the columns of one array, so
that each link is applied to all of them in one contiguous (vectorised) loop. The scheme is
the fixed-step Dormand-Prince 5th-order method of :mod:`.kernel` with ``n_steps`` equal
steps, applied to the augmented system, so ``Phi`` is the exact derivative of the discrete
flow map. As in :mod:`.kernel`, the speed loop is an argument of its own (``None`` when
torque-driven), so that numba compiles the torque-driven flow without it.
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

# the Dormand-Prince tableau of :mod:`.kernel` as scalars (row s of DP5_A: stage s + 2)
_A21 = float(DP5_A[0, 0])
_A31, _A32 = float(DP5_A[1, 0]), float(DP5_A[1, 1])
_A41, _A42, _A43 = (float(c) for c in DP5_A[2, :3])
_A51, _A52, _A53, _A54 = (float(c) for c in DP5_A[3, :4])
_A61, _A62, _A63, _A64, _A65 = (float(c) for c in DP5_A[4])
_B1, _B3, _B4, _B5, _B6 = (float(DP5_B[i]) for i in (0, 2, 3, 4, 5))  # DP5_B[1] is 0


@jit
def _tangent_field(
    columns: FloatArray, slope: float, system: KernelSystem, carried: FloatArray,
    out: FloatArray,
) -> None:
    """``out[:, c] = A(q) columns[:, c]`` for every tangent vector (a column): the slip
    Jacobian of eq. (5) (reduced state), the linear chain of :func:`.kernel.chain_field`
    applied link by link to all vectors at once, plus the friction weakening ``q`` as negative
    damping on the bit. ``carried`` (one entry per vector) is scratch space for the torque of
    the link above the current disk."""
    layout = layout_of(system)
    n, w0, bit = layout.n_disks, layout.speeds, layout.bit_speed
    inv_inertia = system.inv_inertia
    link_c, link_k, ground = system.link_damping, system.link_stiffness, system.ground_damping
    k = columns.shape[1]
    for a in range(k):
        carried[a] = 0.0
    for i in range(n):
        g, inv = ground[i], inv_inertia[i]
        speed, rate = columns[w0 + i], out[w0 + i]
        if i < n - 1:
            c_i, k_i = link_c[i], link_k[i]
            below, twist, twist_rate = columns[w0 + i + 1], columns[i], out[i]
            for a in range(k):
                torque = carried[a] - g * speed[a]
                relative = speed[a] - below[a]
                transmitted = k_i * twist[a] + c_i * relative
                carried[a] = transmitted
                twist_rate[a] = relative
                rate[a] = (torque - transmitted) * inv
        else:
            for a in range(k):
                rate[a] = (carried[a] - g * speed[a]) * inv
    weakening, bit_speeds, bit_rates = slope, columns[bit], out[bit]
    bit_inertia = inv_inertia[n - 1]
    for a in range(k):
        bit_rates[a] += weakening * bit_speeds[a] * bit_inertia


@jit
def _loop_tangent_field(
    y: FloatArray, columns: FloatArray, param: int, system: KernelSystem, loop: LoopGains,
    out: FloatArray,
) -> None:
    """Add the speed loop's part of the slip Jacobian at the state ``y`` to ``out`` (as
    :meth:`DrillString.slip_matrix`): the motor torque follows the demand, or stays at its
    limit where the motor saturates (then only the back-calculation acts on the integral).
    With ``param = PARAM_SETPOINT`` the last column gets the setpoint's inhomogeneous term."""
    layout = layout_of(system, loop)
    table = layout.speeds
    integral, slow, band = layout.loop, layout.loop + 1, layout.loop + 2
    _, demand, torque = motor_torque(y, system, loop)
    saturated = demand != torque
    k0, c0 = system.link_stiffness[0], system.link_damping[0]
    inv_table = system.inv_inertia[0]
    for a in range(columns.shape[1]):
        # the top link's torque
        pipe = k0 * columns[0, a] + c0 * (columns[table, a] - columns[table + 1, a])
        error = -columns[table, a] - loop.impedance_gain * columns[band, a]
        if saturated:
            out[integral, a] = -(loop.ki / loop.kp) * columns[integral, a]
        else:
            out[table, a] += (loop.kp * error + loop.ki * columns[integral, a]) * inv_table
            out[integral, a] = error
        out[slow, a] = (pipe - columns[slow, a]) * loop.high_pass_rate
        out[band, a] = (pipe - columns[slow, a] - columns[band, a]) * loop.low_pass_rate
    if param == PARAM_SETPOINT and not saturated:
        last = columns.shape[1] - 1
        out[table, last] += loop.kp * inv_table  # the error grows with the setpoint
        out[integral, last] += 1.0


@jit
def _augmented_field(
    y: FloatArray,
    columns: FloatArray,
    param: int,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    carried: FloatArray,
    dy: FloatArray,
    dcolumns: FloatArray,
) -> None:
    """Field of the state (kernel layout) and of the tangent vectors (the columns); the last
    column carries the command sensitivity when ``param`` is set. ``drive`` is as in
    :func:`.kernel.vector_field`; ``carried`` (one entry per vector) is scratch space."""
    layout = layout_of(system)
    vector_field(y, SLIP_FORWARD, drive, eps, system, loop, dy)
    w_b = y[layout.bit_speed]
    slope = friction_slope(w_b, eps, system.mu_c, system.mu_s, system.decay)
    _tangent_field(columns, slope, system, carried, dcolumns)
    if loop is not None:
        _loop_tangent_field(y, columns, param, system, loop, dcolumns)
    last = columns.shape[1] - 1
    if param == PARAM_UPS:
        dcolumns[layout.speeds, last] += system.inv_inertia[0]  # the drive acts on the table
    elif param == PARAM_EPS:
        dcolumns[layout.bit_speed, last] -= (
            friction_magnitude(w_b, 1.0, system.mu_c, system.mu_s, system.decay)
            * system.inv_inertia[layout.n_disks - 1]
        )


@jit
def _stage_state(base: FloatArray, h: float, stage: int, k: FloatArray, out: FloatArray) -> None:
    """``out = base + h sum_c DP5_A[stage - 2, c] k[c]``, the argument of Runge-Kutta stage
    ``stage`` (2 to 6), or with ``stage = 7`` the step's result (weights ``DP5_B``), over flat
    arrays in one pass (the sums in the order of :func:`.kernel.rk_step`)."""
    k1, k2, k3, k4, k5, k6 = k[0], k[1], k[2], k[3], k[4], k[5]
    if stage == 2:
        for j in range(base.size):
            out[j] = base[j] + h * (_A21 * k1[j])
    elif stage == 3:
        for j in range(base.size):
            out[j] = base[j] + h * (_A31 * k1[j] + _A32 * k2[j])
    elif stage == 4:
        for j in range(base.size):
            out[j] = base[j] + h * (_A41 * k1[j] + _A42 * k2[j] + _A43 * k3[j])
    elif stage == 5:
        for j in range(base.size):
            out[j] = base[j] + h * (_A51 * k1[j] + _A52 * k2[j] + _A53 * k3[j] + _A54 * k4[j])
    elif stage == 6:
        for j in range(base.size):
            out[j] = base[j] + h * (
                _A61 * k1[j] + _A62 * k2[j] + _A63 * k3[j] + _A64 * k4[j] + _A65 * k5[j]
            )
    else:
        for j in range(base.size):
            out[j] = base[j] + h * (
                _B1 * k1[j] + _B3 * k3[j] + _B4 * k4[j] + _B5 * k5[j] + _B6 * k6[j]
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
    ``tangents`` (reduced size, vectors; C-contiguous) holds tangent vectors of the reduced
    state as its columns, advanced by the linearised flow; with ``param`` set, its last
    column is advanced with the inhomogeneous term of that command (start it at zero to get
    ``dx/d(command)``). Columns let every stage treat all vectors in one pass per link.
    Returns the lowest interior local minimum of the bit speed (from the cubic Hermite
    interpolant of each step) and its time, or ``(inf, nan)`` when the bit speed has no
    local minimum inside the segment.
    """
    m = y.size
    r, k = tangents.shape
    h = duration / n_steps
    stage_y = np.empty((7, m))
    stage_t = np.empty((7, r, k))
    y_tmp = np.empty(m)
    t_tmp = np.empty((r, k))
    carried = np.empty(k)
    flat = tangents.reshape(r * k)
    flat_tmp = t_tmp.reshape(r * k)
    flat_stages = stage_t.reshape(7, r * k)
    w_index = layout_of(system).bit_speed
    best = math.inf
    best_time = math.nan
    _augmented_field(
        y, tangents, param, drive, eps, system, loop, carried, stage_y[0], stage_t[0]
    )
    for step in range(n_steps):
        w_start = y[w_index]
        slope_start = stage_y[0, w_index]
        for s in range(5):
            _stage_state(y, h, s + 2, stage_y, y_tmp)
            _stage_state(flat, h, s + 2, flat_stages, flat_tmp)
            _augmented_field(
                y_tmp, t_tmp, param, drive, eps, system, loop, carried, stage_y[s + 1],
                stage_t[s + 1],
            )
        _stage_state(y, h, 7, stage_y, y)
        _stage_state(flat, h, 7, flat_stages, flat)
        _augmented_field(
            y, tangents, param, drive, eps, system, loop, carried, stage_y[0], stage_t[0]
        )
        value, where = hermite_interior_minimum(
            w_start, slope_start * h, y[w_index], stage_y[0, w_index] * h
        )
        at_start = step == 0 and where < 1e-6
        at_end = step == n_steps - 1 and where > 1.0 - 1e-6
        if value < best and not (at_start or at_end):
            best, best_time = value, (step + where) * h
    return best, best_time
