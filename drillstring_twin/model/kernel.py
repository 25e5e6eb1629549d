"""Integration kernel of the hybrid stick/slip system, eq. (5)-(8), compiled by numba.

The state vector ``y`` follows :class:`~.layout.StateLayout` (twists, speeds, speed-loop
states, bit angle, setpoint, work integrals); every kernel takes the string as one
:class:`KernelSystem` (chain arrays and friction law) and reads offsets from its layout
(:func:`layout_of`). The drive is either a torque command ``ups`` (the paper; ``loop`` is
None) or the top drive's speed loop of :mod:`.top_drive` (``loop`` is its
:class:`LoopGains`), whose motor torque is a function of the state (:func:`motor_torque`);
the loop's states join the flow, so the events stay those of the bit. The loop is an
argument of its own rather than part of the system so that numba compiles the torque-driven
kernels without it (a branch on a flag would cost them a fifth of their speed).

Modes: ``+1`` slip forward, ``-1`` slip backward (the sign-symmetric friction of eq. (4)),
``0`` stick (eq. (7)). Every event function is positive while its mode holds and the mode
ends when it reaches zero: in slip ``s w_b`` (eq. (6): the bit stops), in stick
``mu_sb eps - tau_r`` and ``mu_sb eps + tau_r`` (eq. (8): break-away forwards/backwards).

Time stepping is a fixed-step 5th-order Dormand-Prince Runge-Kutta method; an event inside
a step is located by safeguarded Newton/regula-falsi iteration on the step length (the
event function evaluated after a Runge-Kutta step of that length), to ``EVENT_TIME_TOL``;
one that close to the step's end, with the end past it too, is placed at the end (no step
is left shorter than the event resolution, see :func:`_earliest_event`).
A touch of zero between two positive end values (grazing) is found from the cubic Hermite
interpolant of the event function and confirmed on the Runge-Kutta flow.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._jit import jit, jit_parallel, prange
from .layout import StateLayout, state_layout

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

STICK = 0
SLIP_FORWARD = 1
SLIP_BACKWARD = -1

# Event kinds written into the event log.
EVENT_STOP = 0  # slip -> stick: the bit stops and the reaction torque is below break-away
EVENT_BREAKAWAY_FORWARD = 1  # stick -> slip forward: tau_r reaches +mu_sb eps
EVENT_BREAKAWAY_BACKWARD = 2  # stick -> slip backward: tau_r reaches -mu_sb eps
EVENT_REVERSAL = 3  # slip -> slip the other way: the bit stops with |tau_r| above break-away
EVENT_GRAZE = 4  # the bit touches zero speed and slips on (a stick phase of zero length)
EVENT_FAILED_BREAKAWAY = 5  # break-away reached tangentially: the bit sticks again at once

STATUS_OK = 0
STATUS_EVENT_LIMIT = 1  # more events in one interval than the log holds (Zeno or chatter)

EVENT_TIME_TOL = 1e-13
_MAX_ROOT_ITERATIONS = 60

# Dormand-Prince 5(4) tableau; the 5th-order solution is propagated (row s of DP5_A holds
# the coefficients of stage s + 2, DP5_B the weights of the step).
DP5_A = np.array(
    [
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0],
        [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0],
        [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
    ]
)
DP5_B = np.array([35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0])
_A21 = float(DP5_A[0, 0])
_A31, _A32 = float(DP5_A[1, 0]), float(DP5_A[1, 1])
_A41, _A42, _A43 = (float(c) for c in DP5_A[2, :3])
_A51, _A52, _A53, _A54 = (float(c) for c in DP5_A[3, :4])
_A61, _A62, _A63, _A64, _A65 = (float(c) for c in DP5_A[4])
_B1, _B3, _B4, _B5, _B6 = (float(DP5_B[i]) for i in (0, 2, 3, 4, 5))


@jit
def friction_magnitude(slip: float, eps: float, mu_c: float, mu_s: float, decay: float) -> float:
    """``[mu_cb + (mu_sb - mu_cb) exp(-a s)] eps``: the slip friction of eq. (4) and (6) at the
    slip speed ``s = mode * w_b`` (``|w_b|`` in slip; smooth, not kinked, through ``s = 0``)."""
    return (mu_c + (mu_s - mu_c) * math.exp(-decay * slip)) * eps


@jit
def friction_slope(slip: float, eps: float, mu_c: float, mu_s: float, decay: float) -> float:
    """``q = -dT/ds = eps (mu_sb - mu_cb) a exp(-a s)``: the friction weakening of eq. (4)
    at the slip speed ``s`` (negative damping on the bit in the slip Jacobian)."""
    return eps * (mu_s - mu_c) * decay * math.exp(-decay * slip)


class KernelSystem(NamedTuple):
    """The drill string as the compiled kernels see it: the chain arrays of eq. (3) and the
    friction law of eq. (4), one argument instead of seven. Kernels get the state layout
    from it with :func:`layout_of`."""

    inv_inertia: FloatArray  # (N,) 1 / J_i
    link_damping: FloatArray  # (N - 1,) c of each link
    link_stiffness: FloatArray  # (N - 1,) k of each link
    ground_damping: FloatArray  # (N,) damping of each disk to ground
    mu_c: float  # Coulomb friction coefficient mu_cb
    mu_s: float  # static friction coefficient mu_sb
    decay: float  # decay rate a of the Stribeck term


class LoopGains(NamedTuple):
    """The top drive's speed loop as the compiled kernels see it (nondimensional)."""

    kp: float  # proportional gain Kp
    ki: float  # integral gain Ki
    impedance_gain: float  # Z on the band-passed top-link torque
    high_pass_rate: float  # 1 / t_hp
    low_pass_rate: float  # 1 / t_lp
    max_torque: float  # motor torque limit (the lower limit is 0)


@jit
def layout_of(system: KernelSystem, loop: LoopGains | None = None) -> StateLayout:
    """The layout of the state vector of ``system`` (with a speed loop when ``loop`` is
    given). Twists and speeds sit at the same offsets in both layouts, so the chain's
    kernels ask without a loop.

    Computed rather than stored in :class:`KernelSystem`: numba's parallel loops cannot
    take a named tuple nested in another.
    """
    return state_layout(system.inv_inertia.size, loop is not None)


@jit
def chain_field(x: FloatArray, system: KernelSystem, out: FloatArray) -> float:
    """The chain of eq. (3) without drive or friction: twist rates ``D w`` and accelerations
    ``-J^-1 (C w + D^T k d)`` of the reduced state ``x`` (twists, speeds) into ``out``.

    Returns the viscous dissipation ``sum c (w_i - w_{i+1})^2 + sum c_g w_i^2``. Being
    linear, the same operator applied to a tangent vector is the linearised chain.
    """
    inv_inertia = system.inv_inertia
    link_c = system.link_damping
    link_k = system.link_stiffness
    ground = system.ground_damping
    layout = layout_of(system)
    n = layout.n_disks
    w0 = layout.speeds
    transmitted = 0.0  # torque of the link above the current disk
    dissipation = 0.0
    for i in range(n):
        w_i = x[w0 + i]
        torque = transmitted - ground[i] * w_i
        dissipation += ground[i] * w_i * w_i
        if i < n - 1:
            relative = w_i - x[w0 + i + 1]
            transmitted = link_k[i] * x[i] + link_c[i] * relative
            torque -= transmitted
            dissipation += link_c[i] * relative * relative
            out[i] = relative
        out[w0 + i] = torque * inv_inertia[i]
    return dissipation


@jit
def reaction_torque(y: FloatArray, system: KernelSystem) -> float:
    """``tau_r = zeta_b (w_r - w_b) + beta_b (theta_r - theta_b) - zeta_rb w_b`` (eq. (4), (8))."""
    layout = layout_of(system)
    bit_link = layout.speeds - 1  # the collar-bit link (its twist is the last twist)
    w_r = y[layout.bit_speed - 1]
    w_b = y[layout.bit_speed]
    return float(
        system.link_damping[bit_link] * (w_r - w_b)
        + system.link_stiffness[bit_link] * y[bit_link]
        - system.ground_damping[layout.n_disks - 1] * w_b
    )


def reaction_gradient(system: KernelSystem, loop: LoopGains | None = None) -> FloatArray:
    """Gradient of :func:`reaction_torque` (a linear function) in the reduced state (with the
    speed loop's states, where it has no part, when ``loop`` is given)."""
    layout = layout_of(system, loop)
    bit_link = layout.speeds - 1
    gradient = np.zeros(layout.reduced_size)
    gradient[bit_link] = system.link_stiffness[bit_link]
    gradient[layout.bit_speed - 1] = system.link_damping[bit_link]
    gradient[layout.bit_speed] = -(
        system.link_damping[bit_link] + system.ground_damping[layout.n_disks - 1]
    )
    return gradient


@jit
def top_link_torque(y: FloatArray, system: KernelSystem) -> float:
    """``tau_pipe = k_0 d_0 + c_0 (w_0 - w_1)``: the torque of the top link, which the top
    drive feels."""
    w0 = layout_of(system).speeds
    return float(system.link_stiffness[0] * y[0] + system.link_damping[0] * (y[w0] - y[w0 + 1]))


@jit
def motor_torque(
    y: FloatArray, system: KernelSystem, loop: LoopGains
) -> tuple[float, float, float]:
    """(speed error ``e``, demanded torque ``Kp e + Ki int e``, motor torque) of the speed
    loop (:mod:`.top_drive`): ``e = Omega_sp - w_TD - Z BP tau_pipe``, and the motor torque
    is the demand clipped to ``[0, max_torque]``."""
    layout = layout_of(system, loop)
    states = layout.loop
    error = y[layout.setpoint] - y[layout.speeds] - loop.impedance_gain * y[states + 2]
    demand = loop.kp * error + loop.ki * y[states]
    return error, demand, min(max(demand, 0.0), loop.max_torque)


@jit
def speed_loop_field(
    y: FloatArray, ramp: float, system: KernelSystem, loop: LoopGains, out: FloatArray
) -> float:
    """Write the rates of the loop's states and of the setpoint (``ramp``) into ``out``;
    return the motor torque."""
    layout = layout_of(system, loop)
    error, demand, torque = motor_torque(y, system, loop)
    states = layout.loop
    pipe = top_link_torque(y, system)
    out[states] = error + (torque - demand) / loop.kp  # back-calculation anti-windup
    out[states + 1] = (pipe - y[states + 1]) * loop.high_pass_rate
    out[states + 2] = (pipe - y[states + 1] - y[states + 2]) * loop.low_pass_rate
    out[layout.setpoint] = ramp
    return torque


@jit
def vector_field(
    y: FloatArray,
    mode: int,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    out: FloatArray,
) -> None:
    """Write ``dy/dtau`` of eq. (5) (slip, ``mode = +-1``) or eq. (7) (stick, ``mode = 0``).

    ``drive`` is the torque command ``ups`` when torque-driven, and the setpoint's rate of
    change (the ramp) when the speed loop drives: the motor torque then replaces ``ups``.
    """
    layout = layout_of(system, loop)
    inv_inertia = system.inv_inertia
    w0 = layout.speeds
    bit = layout.bit_speed
    w_b = y[bit]
    bit_friction = 0.0
    if mode != 0:
        # eq. (4) continued smoothly past w_b = 0 (mode * w_b, not |w_b|): the Runge-Kutta
        # stages of the step that holds a stop event must not straddle the kink of |w_b|
        slip = mode * w_b
        bit_friction = mode * friction_magnitude(slip, eps, system.mu_c, system.mu_s, system.decay)
    dissipation = chain_field(y, system, out)
    torque = drive
    if loop is not None:
        torque = speed_loop_field(y, drive, system, loop, out)
    out[w0] += torque * inv_inertia[0]
    if mode == 0:
        out[bit] = 0.0
    else:
        out[bit] -= bit_friction * inv_inertia[layout.n_disks - 1]
    work = layout.work
    out[layout.bit_angle] = w_b
    out[work] = torque * y[w0]
    out[work + 1] = dissipation
    out[work + 2] = bit_friction * w_b


@jit
def event_value(
    y: FloatArray, dy: FloatArray, mode: int, which: int, eps: float, system: KernelSystem
) -> tuple[float, float]:
    """Event function ``g`` (positive inside the mode) and its time derivative.

    In slip (``which`` ignored): ``g = s w_b``. In stick, ``which = +1`` gives
    ``mu_sb eps - tau_r`` (break-away forwards) and ``which = -1`` gives ``mu_sb eps + tau_r``.
    """
    layout = layout_of(system)
    bit = layout.bit_speed
    if mode != 0:
        return mode * y[bit], mode * dy[bit]
    tau = reaction_torque(y, system)
    # In stick w_b = w_b' = 0, so tau_r' = zeta_b w_r' + beta_b d_r'.
    bit_link = layout.speeds - 1
    dtau = (
        system.link_damping[bit_link] * dy[bit - 1] + system.link_stiffness[bit_link] * dy[bit_link]
    )
    return system.mu_s * eps - which * tau, -which * dtau


@jit
def rk_step(
    y: FloatArray,
    k1: FloatArray,
    h: float,
    mode: int,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    stages: FloatArray,
    y_new: FloatArray,
) -> None:
    """One Dormand-Prince 5th-order step of length ``h`` from ``y`` (with ``k1 = f(y)``);
    ``stages`` (6, size) is scratch space."""
    m = y.size
    tmp = stages[0]
    k2, k3, k4, k5, k6 = stages[1], stages[2], stages[3], stages[4], stages[5]
    for j in range(m):
        tmp[j] = y[j] + h * _A21 * k1[j]
    vector_field(tmp, mode, drive, eps, system, loop, k2)
    for j in range(m):
        tmp[j] = y[j] + h * (_A31 * k1[j] + _A32 * k2[j])
    vector_field(tmp, mode, drive, eps, system, loop, k3)
    for j in range(m):
        tmp[j] = y[j] + h * (_A41 * k1[j] + _A42 * k2[j] + _A43 * k3[j])
    vector_field(tmp, mode, drive, eps, system, loop, k4)
    for j in range(m):
        tmp[j] = y[j] + h * (_A51 * k1[j] + _A52 * k2[j] + _A53 * k3[j] + _A54 * k4[j])
    vector_field(tmp, mode, drive, eps, system, loop, k5)
    for j in range(m):
        tmp[j] = y[j] + h * (
            _A61 * k1[j] + _A62 * k2[j] + _A63 * k3[j] + _A64 * k4[j] + _A65 * k5[j]
        )
    vector_field(tmp, mode, drive, eps, system, loop, k6)
    for j in range(m):
        y_new[j] = y[j] + h * (_B1 * k1[j] + _B3 * k3[j] + _B4 * k4[j] + _B5 * k5[j] + _B6 * k6[j])


@jit
def hermite_interior_minimum(g0: float, d0: float, g1: float, d1: float) -> tuple[float, float]:
    """Lowest local minimum in (0, 1] of the cubic Hermite interpolant on [0, 1] with end
    values ``g`` and end slopes ``d`` (scaled to the unit interval): (value, position), or
    (inf, nan) when it has none there."""
    # p(s) = g0 + d0 s + c2 s^2 + c3 s^3; a minimum where p'(s) = 0 and p''(s) > 0
    c2 = 3.0 * (g1 - g0) - 2.0 * d0 - d1
    c3 = 2.0 * (g0 - g1) + d0 + d1
    best, where = math.inf, math.nan
    if abs(c3) < 1e-300:
        if c2 > 0.0:
            s = -d0 / (2.0 * c2)
            if 0.0 < s <= 1.0:
                best, where = g0 + s * (d0 + s * c2), s
        return best, where
    disc = c2 * c2 - 3.0 * c3 * d0
    if disc < 0.0:
        return best, where
    root = math.sqrt(disc)
    for s in ((-c2 + root) / (3.0 * c3), (-c2 - root) / (3.0 * c3)):
        if 0.0 < s <= 1.0 and 2.0 * c2 + 6.0 * c3 * s > 0.0:
            value = g0 + s * (d0 + s * (c2 + s * c3))
            if value < best:
                best, where = value, s
    return best, where


class StepStart(NamedTuple):
    """The start of a Runge-Kutta step in which an event is located, with scratch space:
    state ``y0``, its field ``k1``, the mode and commands, and arrays for probe steps."""

    y0: FloatArray
    k1: FloatArray
    mode: int
    drive: float
    eps: float
    system: KernelSystem
    loop: LoopGains | None
    stages: FloatArray  # (6, size) Runge-Kutta stages
    y_probe: FloatArray  # state after a probe step
    dy_probe: FloatArray  # its field


class EventLog(NamedTuple):
    """Where :func:`advance` writes its events: their times and kinds (``EVENT_*``)."""

    time: FloatArray
    kind: IntArray


class BatchOutcome(NamedTuple):
    """What :func:`advance_batch` counts: events of each kind per trajectory, and status."""

    event_counts: IntArray  # (B, number of event kinds)
    status: IntArray  # (B,)


@jit
def _event_after(theta: float, step: StepStart, which: int) -> tuple[float, float]:
    """Event function and slope after a Runge-Kutta step of length ``theta`` from ``y0``."""
    s = step
    rk_step(s.y0, s.k1, theta, s.mode, s.drive, s.eps, s.system, s.loop, s.stages, s.y_probe)
    vector_field(s.y_probe, s.mode, s.drive, s.eps, s.system, s.loop, s.dy_probe)
    return event_value(s.y_probe, s.dy_probe, s.mode, which, s.eps, s.system)


@jit
def _bracketed_root(
    lo: float,
    g_lo: float,
    hi: float,
    g_hi: float,
    of_slope: bool,
    step: StepStart,
    which: int,
) -> float:
    """Zero in [lo, hi] of the event function after a step (or of its slope, ``of_slope``).

    ``g_lo`` and ``g_hi`` are the values at the ends and have opposite signs. Each iterate
    is a Newton step where it stays inside the bracket (values only), else an Illinois
    regula-falsi step; the bracket shrinks to ``EVENT_TIME_TOL``. Returns the end of the
    final bracket on the far side of the zero (where the mode has ended).
    """
    side = 0
    guess = -1.0
    for _ in range(_MAX_ROOT_ITERATIONS):
        if hi - lo <= EVENT_TIME_TOL:
            break
        x = guess if lo < guess < hi else (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not lo < x < hi:
            x = 0.5 * (lo + hi)
        value, slope = _event_after(x, step, which)
        if of_slope:
            value = slope
        if value == 0.0:
            return x
        guess = -1.0 if of_slope or slope == 0.0 else x - value / slope
        if guess > 0.0 and abs(guess - x) <= 0.5 * EVENT_TIME_TOL:
            # Newton has converged: step just past the zero, to where the mode has ended
            return min(hi, max(guess, x) + 0.5 * EVENT_TIME_TOL)
        if (value > 0.0) == (g_lo > 0.0):
            lo, g_lo = x, value
            if side == -1:
                g_hi *= 0.5
            side = -1
        else:
            hi, g_hi = x, value
            if side == 1:
                g_lo *= 0.5
            side = 1
    return hi


@jit
def _earliest_event(h: float, step: StepStart, y1: FloatArray, f1: FloatArray) -> tuple[float, int]:
    """Earliest event in (0, h] of the step ``y0 -> y1`` (``f1`` the field at ``y1``):
    (time in the step, which), or (-1, 0) when the mode holds through the whole step."""
    best_time = -1.0
    best_which = 0
    mode, eps, system = step.mode, step.eps, step.system
    n_functions = 1 if mode != 0 else 2
    for index in range(n_functions):
        which = 1 if index == 0 else -1
        g0, s0 = event_value(step.y0, step.k1, mode, which, eps, system)
        g1, s1 = event_value(y1, f1, mode, which, eps, system)
        hi = -1.0
        # stick holds while |tau_r| <= mu_sb eps (eq. (8)), so only g < 0 breaks away: a
        # bit held at exactly the limit (zero torque on a bit with no WOB) stays stuck
        if g1 < 0.0 or (g1 == 0.0 and mode != 0):
            # g0 <= 0: the mode began on its own boundary and did not get away from it
            hi = 0.0 if g0 <= 0.0 else _bracketed_root(0.0, g0, h, g1, False, step, which)
            if hi > 0.0 and h - hi <= EVENT_TIME_TOL:
                # the step's end is past the zero too and as close to it as the location
                # tolerance: the event is placed there rather than split off a remainder
                # shorter than the event resolution, in which the new mode's event function
                # moves less than its rounding (a bit that has just broken away would seem
                # to turn backwards, stick again, break away again: a Zeno loop in no time)
                hi = h
        elif g0 > 0.0 and hermite_interior_minimum(g0, s0 * h, g1, s1 * h)[0] <= 0.0:
            t_min = _bracketed_root(0.0, s0, h, s1, True, step, which)
            g_min, _ = _event_after(t_min, step, which)
            if g_min <= 0.0:
                hi = _bracketed_root(0.0, g0, t_min, g_min, False, step, which)
        if hi >= 0.0 and (best_time < 0.0 or hi < best_time):
            best_time = hi
            best_which = which
    return best_time, best_which


@jit
def _switch_mode(
    y: FloatArray, mode: int, which: int, eps: float, system: KernelSystem
) -> tuple[int, int]:
    """New mode and event kind at an event of ``mode`` (the state sits on the boundary)."""
    bit = layout_of(system).bit_speed
    if mode == 0:
        y[bit] = 0.0
        if which == 1:
            return SLIP_FORWARD, EVENT_BREAKAWAY_FORWARD
        return SLIP_BACKWARD, EVENT_BREAKAWAY_BACKWARD
    y[bit] = 0.0  # the bit speed is zero on the switching manifold Gamma
    tau = reaction_torque(y, system)
    break_away = system.mu_s * eps
    if mode * tau >= break_away:
        return mode, EVENT_GRAZE
    if -mode * tau >= break_away:
        return -mode, EVENT_REVERSAL
    return STICK, EVENT_STOP


@jit
def advance(
    y: FloatArray,
    mode: int,
    t_start: float,
    t_end: float,
    max_step: float,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    log: EventLog,
) -> tuple[int, int, int]:
    """Advance ``y`` (in place) from ``t_start`` to ``t_end`` with steps of at most ``max_step``.

    Events are written to ``log`` (its length is the event limit).
    Returns ``(mode, number of events, status)``.
    """
    m = y.size
    stages = np.empty((6, m))
    k1 = np.empty(m)
    f1 = np.empty(m)
    y1 = np.empty(m)
    y_event = np.empty(m)
    dy_event = np.empty(m)
    span = t_end - t_start
    if span <= 0.0:
        return mode, 0, STATUS_OK
    n_steps = max(1, math.ceil(span / max_step - 1e-9))
    capacity = log.time.size
    n_events = 0
    t = t_start
    vector_field(y, mode, drive, eps, system, loop, k1)
    for step in range(1, n_steps + 1):
        t_target = t_end if step == n_steps else t_start + step * (span / n_steps)
        while t < t_target:
            h = t_target - t
            rk_step(y, k1, h, mode, drive, eps, system, loop, stages, y1)
            vector_field(y1, mode, drive, eps, system, loop, f1)
            start = StepStart(y, k1, mode, drive, eps, system, loop, stages, y_event, dy_event)
            theta, which = _earliest_event(h, start, y1, f1)
            if theta < 0.0:
                y[:] = y1
                k1[:] = f1
                t = t_target
                continue
            if n_events >= capacity:
                return mode, n_events, STATUS_EVENT_LIMIT
            if theta > 0.0:
                rk_step(y, k1, theta, mode, drive, eps, system, loop, stages, y1)
                y[:] = y1
            if theta == 0.0 and mode != 0:
                # released exactly at break-away but the bit does not move off: stick again
                y[layout_of(system).bit_speed] = 0.0
                mode, kind = STICK, EVENT_FAILED_BREAKAWAY
            else:
                mode, kind = _switch_mode(y, mode, which, eps, system)
            t = min(t + theta, t_target)
            log.time[n_events] = t
            log.kind[n_events] = kind
            n_events += 1
            vector_field(y, mode, drive, eps, system, loop, k1)
    return mode, n_events, STATUS_OK


@jit_parallel
def advance_batch(
    states: FloatArray,
    modes: IntArray,
    duration: float,
    max_step: float,
    drive: float,
    eps: float,
    system: KernelSystem,
    loop: LoopGains | None,
    event_limit: int,
    outcome: BatchOutcome,
) -> None:
    """Advance many trajectories (rows of ``states``) over ``[0, duration]`` in parallel, in
    place. ``outcome.event_counts[i, kind]`` counts the events of each kind of trajectory
    ``i``; ``outcome.status[i]`` is its :func:`advance` status."""
    event_counts, status = outcome.event_counts, outcome.status
    for i in prange(states.shape[0]):
        log = EventLog(np.empty(event_limit), np.empty(event_limit, dtype=np.int64))
        kinds = log.kind
        row = states[i].copy()
        mode, n_events, code = advance(
            row, modes[i], 0.0, duration, max_step, drive, eps, system, loop, log
        )
        states[i] = row
        modes[i] = mode
        status[i] = code
        for j in range(n_events):
            event_counts[i, kinds[j]] += 1
