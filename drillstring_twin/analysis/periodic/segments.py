"""Segments of hybrid orbits: the slip flow with its sensitivities, the exact stick flow,
saltation matrices and Floquet multipliers on a section, and the orbit record.

The slip segment (eq. (5)) is integrated with its variational equations
(:mod:`drillstring_twin.model.variational`); the stick flow (eq. (7)) is linear and solved
exactly by modal decomposition (``expm`` as a fallback), including the first time the
reaction torque of eq. (8) reaches break-away: :class:`StickFlow` for a torque-driven
string, :class:`LoopStickFlow` under the top drive's speed loop (linear while the motor
follows its demand; a motor saturating in stick is refused, :class:`MotorSaturationError`).
The reduced state holds the loop's states too; the setpoint, constant on an orbit, is a
command. Stability comes from the monodromy matrix
built from the segment matrices and the saltation matrix of every mode switch, projected
along the flow onto the section (which removes the trivial multiplier).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import brentq

from ...model import (
    Commands,
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    SpeedPoint,
)
from ...model import variational as var

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


class OrbitError(RuntimeError):
    """No periodic orbit could be found or started (the message says where and why)."""


ORBIT_STEP = 1e-2
"""Longest step of the slip segments of an orbit (nondimensional time). With the paper's
Table 1 the slip Jacobian's spectral radius is 12.2 for every n (45 at w_b = 0 and eps = 500,
the friction weakening's growth), so ``|h lambda|`` stays below 0.5 and the 5th-order steps
are far more accurate than the shooting needs: against the 2e-3 steps used before, F2 and
GR-SL moved by at most 2e-9 (relative) at eps <= 200 and 1e-7 at eps = 480 (n = 10, 20)."""


@dataclass(frozen=True)
class OrbitOptions:
    """Numerical settings of the orbit computations."""

    max_step: float = ORBIT_STEP  # slip-segment integration step (equal steps per segment)
    stick_samples: int = 96  # samples of the exact stick solution for admissibility checks


def orbit_step(system: DrillString, max_step: float) -> float:
    """The step of the slip segments: ``max_step``, or ``1 / rho`` for the spectral radius
    ``rho`` of the slip Jacobian at ``q = 0`` if shorter (a stiff string, or the speed loop's
    fast low-pass: :attr:`~drillstring_twin.model.DrillString.stable_step`)."""
    radius = float(np.max(np.abs(np.linalg.eigvals(system.slip_matrix(0.0)))))
    return min(max_step, 1.0 / radius)


# -- segments ---------------------------------------------------------------------------
class SlipSegment(NamedTuple):
    """A forward-slip segment with its sensitivities (reduced state: twists, speeds and the
    speed loop's states)."""

    end: FloatArray  # reduced state after the segment
    sensitivity: FloatArray  # dx(T)/dx(0)
    param_sensitivity: FloatArray  # dx(T)/d(swept command)
    angle: float  # bit angle gained (integral of w_b)
    interior_minimum: float  # lowest interior local minimum of w_b (inf if none)


def kernel_state(system: DrillString, x: FloatArray, point: Commands) -> FloatArray:
    """The kernel state of the reduced state ``x`` at the commands ``point`` (a speed-driven
    string's setpoint state holds the setpoint: it is constant on an orbit)."""
    if isinstance(point, SpeedPoint):
        return system.layout.kernel_state(x, point.setpoint)
    return system.layout.kernel_state(x)


def slip_segment(
    system: DrillString, x0: FloatArray, duration: float, point: Commands, param: int,
    max_step: float,
) -> SlipSegment:
    """Forward slip over ``duration`` from the reduced state ``x0``, with sensitivities (to
    the command ``param``, one of ``model.variational.PARAM_*`` of this string's drive)."""
    if not math.isfinite(duration) or duration <= 0.0 or duration > 1e4:
        raise ValueError(f"slip duration {duration} is not a positive finite time")
    system.check_commands(point)
    drive_code = var.PARAM_UPS if isinstance(point, OperatingPoint) else var.PARAM_SETPOINT
    if param not in (var.PARAM_NONE, var.PARAM_EPS, drive_code):
        raise ValueError(f"no sensitivity {param} for a {system.drive_mode}-driven string")
    m = x0.size
    y = kernel_state(system, x0, point)
    tangents = np.zeros((m, m + 1))  # columns: dx/dx0, then dx/d(command)
    tangents[:, :m] = np.eye(m)
    n_steps = max(1, math.ceil(duration / min(max_step, system.stable_step)))
    # the drive: the torque ``ups``, or the setpoint's ramp (none: it holds on an orbit)
    drive = point.ups if isinstance(point, OperatingPoint) else 0.0
    minimum, _ = var.slip_flow(
        y, duration, n_steps, param, drive, point.eps, system.kernel, system.kernel_loop,
        tangents,
    )
    if not np.all(np.isfinite(y)):
        raise ArithmeticError("the slip segment diverged")
    return SlipSegment(
        system.reduced(y).copy(), tangents[:, :m].copy(), tangents[:, m].copy(),
        float(system.bit_angle(y)), float(minimum),
    )


def slip_field(system: DrillString, x: FloatArray, point: Commands) -> FloatArray:
    """Reduced forward-slip vector field of eq. (5)."""
    y = kernel_state(system, x, point)
    return system.reduced(system.vector_field(y, Mode.SLIP_FORWARD, point))


def stick_field(system: DrillString, x: FloatArray, point: Commands) -> FloatArray:
    """Reduced stick vector field of eq. (7) (the bit speed stays 0)."""
    y = kernel_state(system, x, point)
    return system.reduced(system.vector_field(y, Mode.STICK, point))


def stick_command(point: Commands) -> float:
    """The command the stick flow takes: the torque ``ups``, or the speed setpoint."""
    return point.ups if isinstance(point, OperatingPoint) else point.setpoint


class LinearStickFlow(ABC):
    """The linear stick flow (eq. (7)) ``z' = A z + (command) b`` in the reduced state without
    the bit speed, solved exactly by modal decomposition (``expm`` where the modes are
    ill-conditioned), with the first time the reaction torque of eq. (8) reaches break-away."""

    def __init__(self, system: DrillString) -> None:
        self.matrix = system.stick_matrix()
        eigenvalues, modes = np.linalg.eig(self.matrix)
        self.eigenvalues = eigenvalues
        self.modes = modes
        self.inverse_modes = np.linalg.inv(modes)
        self._modal = bool(np.linalg.cond(modes) < 1e6)
        # tau_r = zeta_b w_r + beta_b (theta_r - theta_b) in stick (eq. (8)): w_b = 0
        self.reaction_row = system.layout.stick_part(system.reaction_gradient())
        self._reaction_modes = self.reaction_row @ modes

    def propagator(self, duration: float) -> FloatArray:
        """``expm(A t)``, from the modal decomposition (``scipy.linalg.expm`` when the modes
        are ill-conditioned)."""
        if self._modal:
            scaled = self.modes * np.exp(self.eigenvalues * duration)
            return np.real(scaled @ self.inverse_modes)
        return np.asarray(expm(self.matrix * duration))

    @abstractmethod
    def flow(
        self, z: FloatArray, duration: float, command: float
    ) -> tuple[FloatArray, FloatArray]:
        """State after ``duration`` of stick from ``z`` and the propagator."""

    @abstractmethod
    def command_sensitivity(self, duration: float) -> FloatArray:
        """``dz(duration)/d(command)`` of the stick flow."""

    @abstractmethod
    def reaction(self, z: FloatArray, times: FloatArray, command: float) -> FloatArray:
        """``tau_r`` (eq. (8)) at ``times`` of the stick flow from ``z``."""

    @abstractmethod
    def check_drive(self, z: FloatArray, duration: float, command: float) -> None:
        """Raise :class:`OrbitError` where the drive leaves the linear stick flow over
        ``duration`` from ``z``."""

    def break_away_time(
        self, z: FloatArray, command: float, break_away: float, horizon: float = 100.0
    ) -> float | None:
        """First time the reaction torque reaches ``break_away`` (None: not before
        ``horizon``; the stick flow then settles below it or takes longer)."""
        times = np.linspace(0.0, horizon, 20001)
        above = np.nonzero(self.reaction(z, times, command) >= break_away)[0]
        if above.size == 0:
            return None
        if above[0] == 0:
            return 0.0
        return float(
            brentq(
                lambda t: float(self.reaction(z, np.array([t]), command)[0]) - break_away,
                times[above[0] - 1], times[above[0]], xtol=1e-14,
            )
        )

    def reaction_extremes(
        self, z: FloatArray, duration: float, command: float, samples: int = 96
    ) -> tuple[float, float]:
        """Largest interior local maximum and smallest interior local minimum of ``tau_r`` over
        ``(0, duration)`` (``-inf``/``inf`` when there is none)."""

        def reaction(t: FloatArray) -> FloatArray:
            return self.reaction(z, t, command)

        return interior_extremes(reaction, duration, samples)


def interior_extremes(
    output: Callable[[FloatArray], FloatArray], duration: float, samples: int
) -> tuple[float, float]:
    """Largest interior local maximum and smallest interior local minimum of ``output(t)``
    over ``(0, duration)`` (``-inf``/``inf`` when there is none), from ``samples`` points
    refined by a parabola through the neighbours of each extremum."""
    if duration <= 0.0:
        return -math.inf, math.inf
    times = np.linspace(0.0, duration, samples + 1)
    values = output(times)
    highest, lowest = -math.inf, math.inf
    for i in range(1, samples):
        left, middle, right = values[i - 1], values[i], values[i + 1]
        for sign in (1.0, -1.0):
            if sign * middle >= sign * left and sign * middle >= sign * right:
                # parabola through the three samples, then its vertex on the exact curve
                curvature = left - 2.0 * middle + right
                shift = 0.0 if curvature == 0.0 else 0.5 * (left - right) / curvature
                t = times[i] + float(np.clip(shift, -1.0, 1.0)) * (times[1] - times[0])
                value = float(output(np.array([t]))[0])
                if sign > 0:
                    highest = max(highest, value, float(middle))
                else:
                    lowest = min(lowest, value, float(middle))
    return highest, lowest


class StickFlow(LinearStickFlow):
    """The stick flow of a torque-driven string (command: the torque ``ups``):
    ``z(t) = z* + expm(A t) (z(0) - z*)`` with ``z*`` the sticking equilibrium."""

    def __init__(self, system: DrillString) -> None:
        super().__init__(system)
        layout = system.layout
        self.unit_equilibrium = np.zeros(layout.stick_size)
        self.unit_equilibrium[layout.twist_slice] = 1.0 / system.chain.link_stiffness

    def equilibrium(self, ups: float) -> FloatArray:
        """The sticking equilibrium ``x_bs`` (twists ``ups / beta``, speeds 0)."""
        return ups * self.unit_equilibrium

    def flow(
        self, z: FloatArray, duration: float, command: float
    ) -> tuple[FloatArray, FloatArray]:
        """State after ``duration`` of stick and the propagator."""
        propagator = self.propagator(duration)
        rest = self.equilibrium(command)
        return rest + propagator @ (z - rest), propagator

    def command_sensitivity(self, duration: float) -> FloatArray:
        """``dz/d(ups)``: the equilibrium's share that the flow has reached."""
        rest = self.unit_equilibrium
        return np.asarray(rest - self.propagator(duration) @ rest)

    def check_drive(self, z: FloatArray, duration: float, command: float) -> None:
        """Nothing to check: a torque command keeps the stick flow linear."""

    def reaction(self, z: FloatArray, times: FloatArray, command: float) -> FloatArray:
        """``tau_r`` (eq. (8)) at ``times`` of the stick flow from ``z``."""
        amplitudes = self.inverse_modes @ (z - self.equilibrium(command))
        level = float(self.reaction_row @ self.equilibrium(command))
        modal = np.exp(np.outer(times, self.eigenvalues)) @ (self._reaction_modes * amplitudes)
        return np.asarray(level + np.real(modal), dtype=np.float64)


class MotorSaturationError(OrbitError, ArithmeticError):
    """The top drive's motor saturates inside a stick phase: the stick flow is then not
    linear, and this layer does not compute such orbits. (An ArithmeticError too, so that a
    continuation treats it as a point where the problem is not defined.)"""


class LoopStickFlow(LinearStickFlow):
    """The stick flow of a speed-driven string whose motor follows the demand (command: the
    setpoint ``s``): ``z' = A z + s b``, the setpoint driving the table and the integral.

    ``A`` has a zero eigenvalue (a stuck string holds any torque level) and the setpoint
    forces it (the error integral grows while the table cannot follow), so there is no
    equilibrium; mode ``j`` moves as ``c_j(t) = exp(l_j t) c_j(0) + t phi1(l_j t) beta_j``
    with ``phi1(x) = (exp(x) - 1) / x``. The motor must stay inside its limits
    (:meth:`check_drive`): a saturated motor makes the stick flow nonlinear.
    """

    def __init__(self, system: DrillString) -> None:
        super().__init__(system)
        loop, layout = system.kernel_loop, system.layout
        assert loop is not None
        self.max_torque = loop.max_torque
        self.kp = loop.kp
        self.forcing = layout.stick_part(system.setpoint_forcing())  # b: d(x')/d(setpoint)
        # demand = kp s + demand_row x
        self.demand_row = layout.stick_part(system.demand_gradient())
        self._forcing_modes = self.inverse_modes @ self.forcing
        self._demand_modes = self.demand_row @ self.modes

    def _forced_factor(self, times: FloatArray) -> ComplexArray:
        """``t phi1(l t)`` for every time (rows) and mode (columns)."""
        exponent = np.outer(times, self.eigenvalues)
        safe = np.where(exponent == 0.0, 1.0, exponent)
        phi = np.where(exponent == 0.0, 1.0, np.expm1(safe) / safe)
        return np.asarray(times[:, None] * phi, dtype=np.complex128)

    def command_sensitivity(self, duration: float) -> FloatArray:
        """``dz/d(setpoint) = int_0^t expm(A r) b dr``."""
        if self._modal:
            factor = self._forced_factor(np.array([duration]))[0]
            return np.asarray(np.real(self.modes @ (factor * self._forcing_modes)))
        k = self.forcing.size
        augmented = np.zeros((k + 1, k + 1))
        augmented[:k, :k] = self.matrix
        augmented[:k, k] = self.forcing
        return np.asarray(expm(augmented * duration)[:k, k])

    def flow(
        self, z: FloatArray, duration: float, command: float
    ) -> tuple[FloatArray, FloatArray]:
        """State after ``duration`` of stick and the propagator."""
        propagator = self.propagator(duration)
        return propagator @ z + command * self.command_sensitivity(duration), propagator

    def _output(
        self, output_modes: FloatArray, z: FloatArray, times: FloatArray, command: float
    ) -> FloatArray:
        """``row z(t)`` at ``times`` for the row whose modal weights are ``output_modes``."""
        amplitudes = self.inverse_modes @ z
        free = np.exp(np.outer(times, self.eigenvalues)) @ (output_modes * amplitudes)
        forced = self._forced_factor(times) @ (output_modes * self._forcing_modes)
        return np.asarray(np.real(free + command * forced), dtype=np.float64)

    def reaction(self, z: FloatArray, times: FloatArray, command: float) -> FloatArray:
        """``tau_r`` (eq. (8)) at ``times`` of the stick flow from ``z``."""
        return self._output(self._reaction_modes, z, times, command)

    def demand(self, z: FloatArray, times: FloatArray, command: float) -> FloatArray:
        """The motor torque the loop demands at ``times`` of the stick flow from ``z``."""
        return self.kp * command + self._output(self._demand_modes, z, times, command)

    def check_drive(self, z: FloatArray, duration: float, command: float) -> None:
        """:class:`MotorSaturationError` where the demand leaves ``[0, max_torque]`` during
        the stick phase (at its ends or at an interior extremum)."""

        def demand(t: FloatArray) -> FloatArray:
            return self.demand(z, t, command)

        ends = demand(np.array([0.0, max(duration, 0.0)]))
        highest, lowest = interior_extremes(demand, duration, 96)
        top, bottom = max(highest, float(np.max(ends))), min(lowest, float(np.min(ends)))
        if top > self.max_torque or bottom < 0.0:
            raise MotorSaturationError(
                f"the motor saturates inside the stick phase (demanded torque from {bottom:.6g} "
                f"to {top:.6g}, limits 0 and {self.max_torque:.6g}): the stick flow is not "
                "linear there, and orbits with a saturated stick phase are not computed"
            )


def stick_flow(system: DrillString) -> LinearStickFlow:
    """The stick flow of ``system``'s drive: torque-driven, or under the speed loop."""
    return StickFlow(system) if system.loop is None else LoopStickFlow(system)


def saltation_matrix(
    f_before: FloatArray, f_after: FloatArray, event_gradient: FloatArray, reset: FloatArray
) -> FloatArray:
    """Saltation matrix ``R + (f+ - R f-) h_x / (h_x f-)`` of a mode switch with event
    gradient ``h_x`` and reset Jacobian ``R``."""
    jump = f_after - reset @ f_before
    if not np.any(jump):
        return reset  # continuous field across the switch (e.g. the stop): no correction
    rate = float(event_gradient @ f_before)
    if rate == 0.0:
        raise ArithmeticError("the event is tangential: the saltation matrix is undefined")
    return reset + np.outer(jump, event_gradient) / rate


def section_multipliers(
    monodromy: FloatArray, flow: FloatArray, section_gradient: FloatArray, n_zero: int
) -> ComplexArray:
    """Nontrivial Floquet multipliers: eigenvalues of the monodromy projected along the flow
    onto the section, without the ``n_zero`` structural zeros, by decreasing modulus."""
    projector = np.eye(flow.size) - np.outer(flow, section_gradient) / float(
        section_gradient @ flow
    )
    values = np.linalg.eigvals(projector @ monodromy).astype(complex)
    order = np.argsort(-np.abs(values))
    return values[order[: values.size - n_zero]]


# -- the orbit record -----------------------------------------------------------------------
@dataclass(frozen=True)
class OrbitSegment:
    """One segment of a hybrid orbit: ``mode`` for ``duration`` from the reduced state
    ``start``, ended by ``end_event`` (``None``: the orbit closes on its section)."""

    mode: Mode
    duration: float
    start: FloatArray
    end_event: EventKind | None


@dataclass(frozen=True)
class PeriodicOrbit:
    """A periodic orbit as (mode, event) segments, with its Floquet multipliers."""

    kind: Literal["stick_slip", "torsional"]
    point: Commands
    segments: tuple[OrbitSegment, ...]
    monodromy: FloatArray  # at the section state, in the reduced state
    multipliers: ComplexArray  # nontrivial, by decreasing modulus
    measure: float  # eq. (9): mean bit speed over the period

    @property
    def period(self) -> float:
        """Sum of the segment durations."""
        return float(sum(segment.duration for segment in self.segments))

    @property
    def section_state(self) -> FloatArray:
        """Reduced state where the orbit starts (its section point)."""
        return self.segments[0].start

    @property
    def stable(self) -> bool:
        """All nontrivial multipliers inside the unit circle."""
        return bool(np.all(np.abs(self.multipliers) < 1.0))

    def hybrid_state(self, system: DrillString) -> HybridState:
        """The section point as a kernel state (zero bit angle and work integrals)."""
        y = kernel_state(system, self.section_state, self.point)
        return HybridState(y, self.segments[0].mode)
