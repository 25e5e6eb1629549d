"""Equilibria of a string under the top drive's speed loop (:mod:`.top_drive`).

- **Held rotation** (:func:`held_rotation`): with integral action the loop holds the top
  drive at its setpoint ``Omega``, so every disk turns at ``Omega``; each link carries the
  bit's friction ``T_b(Omega)`` of eq. (4) plus the ground damping below it, and the motor
  supplies ``tau_m = T_b(Omega) + (zeta_rt + zeta_rb) Omega``, which must lie within
  ``[0, max_torque]``.
- **Stability**: the closed-loop slip Jacobian depends on ``(Omega, eps)`` only through the
  friction slope ``q = eps (mu_sb - mu_cb) a exp(-a Omega)``, so the rotation loses
  stability at one value ``q_H`` per controller (:func:`~.stability.hopf_friction_slope`),
  and the Hopf curve in the (setpoint, WOB) plane has the closed form
  ``eps_H(Omega) = q_H exp(a Omega) / (a (mu_sb - mu_cb))`` (:func:`hopf_wob`).
- **Sticking** (:func:`held_sticking`): a stuck bit keeps every disk at rest, so at a
  setpoint above 0 the speed error stays ``Omega``; the integral then winds the demand past
  the motor's limit and the back-calculation holds ``Ki int e`` at it. The stuck string is
  an equilibrium when that torque cannot break the bit away: ``max_torque <= mu_sb eps``
  (eq. (8)), each twist ``max_torque / k``. At setpoint 0 the string rests untwisted.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from .hybrid import DrillString, HybridState, Mode, SpeedPoint
from .kernel import friction_magnitude
from .parameters import ParameterError
from .stability import Equilibrium, NoHopfError, hopf_friction_slope


def initial_speed_state(system: DrillString, point: SpeedPoint, name: str) -> HybridState:
    """The ``rotating`` or ``sticking`` start of a speed-driven string (``rest`` is common)."""
    if name == "rotating":
        rotation = held_rotation(system, point)
        if not rotation.stable:
            raise ParameterError(
                f"the constant rotation at the setpoint {point.setpoint} (eps = {point.eps}) "
                "is unstable under this speed loop"
            )
        return rotation.state.copy()
    sticking = held_sticking(system, point)
    if sticking is None:
        raise ParameterError(
            f"no sticking equilibrium at the setpoint {point.setpoint} (eps = {point.eps}): "
            "the motor's torque limit exceeds the break-away torque mu_sb eps, so the top "
            "drive winds the string up until the bit breaks away; start from rest"
        )
    return sticking.state.copy()


def _require_loop(system: DrillString, point: SpeedPoint) -> None:
    if system.loop is None or not isinstance(point, SpeedPoint):
        raise ParameterError("a held equilibrium needs a speed-driven string and a SpeedPoint")


def held_rotation(system: DrillString, point: SpeedPoint) -> Equilibrium:
    """The constant rotation a speed loop holds at ``point``: every disk at the setpoint.

    The loop's integral holds the motor torque ``tau_m = Ki int e`` (so ``e = 0``), the
    band-passed torque is 0 and the high-pass's state is the top link's torque.
    ParameterError when the motor cannot supply the torque within its limits, or the
    loop has no integral action (``Ki = 0``: the top drive then turns below its setpoint).
    """
    _require_loop(system, point)
    loop = system.loop
    assert loop is not None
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


def held_sticking(system: DrillString, point: SpeedPoint) -> Equilibrium | None:
    """The stuck string the loop holds at ``point``, or None where there is none (see the
    module doc). Its eigenvalues are those of the stick flow with the motor at its limit."""
    _require_loop(system, point)
    loop = system.loop
    assert loop is not None
    n = system.n_disks
    if point.setpoint == 0.0:
        torque, saturated = 0.0, False
        loop_states = np.zeros(3)
    else:
        torque, saturated = loop.max_torque, True
        if point.eps < sticking_wob(system):
            return None
        integral = torque / loop.ki if loop.ki > 0.0 else 0.0
        loop_states = np.array([integral, torque, 0.0])
    y = system.make_state(
        np.full(n - 1, torque) / system.chain.link_stiffness,
        np.zeros(n),
        loop_states=loop_states,
        setpoint=point.setpoint,
    )
    keep = system.layout.stick_indices
    stick = system.slip_matrix(0.0, motor_saturated=saturated)[np.ix_(keep, keep)]
    eigenvalues = np.linalg.eigvals(stick).astype(np.complex128)
    return Equilibrium("sticking", 0.0, HybridState(y, Mode.STICK), eigenvalues)


def held_equilibria(system: DrillString, point: SpeedPoint) -> list[Equilibrium]:
    """Every equilibrium at ``point``: the held rotation where the motor can hold it, then the
    stuck string where it exists."""
    found = []
    if point.setpoint > 0.0:
        # beyond the motor's limit (or without integral action) there is no held rotation
        with contextlib.suppress(ParameterError):
            found.append(held_rotation(system, point))
    sticking = held_sticking(system, point)
    if sticking is not None:
        found.append(sticking)
    return found


def held_hopf_slope(system: DrillString) -> float:
    """``q_H`` of the closed loop, or inf where the held rotation keeps its stability at
    every friction slope (as under SoftTorque on some strings)."""
    try:
        return hopf_friction_slope(system)
    except NoHopfError:
        return math.inf


def hopf_wob(system: DrillString, setpoint: float) -> float:
    """``eps_H(Omega)``: the weight on bit at which the held rotation at ``setpoint`` loses
    stability, ``q_H exp(a Omega) / (a (mu_sb - mu_cb))`` (inf without friction weakening
    or without a Hopf point)."""
    p = system.params
    weakening = p.friction_decay * (p.mu_sb - p.mu_cb)
    q_hopf = held_hopf_slope(system)
    if weakening == 0.0 or math.isinf(q_hopf):
        return math.inf
    return q_hopf * math.exp(p.friction_decay * setpoint) / weakening


def motor_limit_wob(system: DrillString, setpoint: float) -> float:
    """The largest weight on bit at which the motor can hold ``setpoint``:
    ``(max_torque - (zeta_rt + zeta_rb) Omega) / [mu_cb + (mu_sb - mu_cb) exp(-a Omega)]``."""
    loop = system.loop
    if loop is None:
        raise ParameterError("the motor limit exists only for a speed-driven string")
    p = system.params
    coefficient = p.mu_cb + (p.mu_sb - p.mu_cb) * math.exp(-p.friction_decay * setpoint)
    return (loop.max_torque - (p.zeta_rt + p.zeta_rb) * setpoint) / coefficient


def sticking_wob(system: DrillString) -> float:
    """The least weight on bit at which a stuck bit is held (at any setpoint above 0): the
    motor's limit cannot break it away, ``max_torque <= mu_sb eps`` (eq. (8))."""
    loop = system.loop
    if loop is None:
        raise ParameterError("the held sticking exists only for a speed-driven string")
    return loop.max_torque / system.params.mu_sb
