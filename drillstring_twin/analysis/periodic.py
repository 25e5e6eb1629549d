"""Periodic orbits of the hybrid drill string: stick-slip cycles and torsional oscillations.

A periodic orbit is a sequence of (mode, event) segments, as in COCO's hybrid toolbox:

* **stick-slip**: slip (eq. (5)) from break-away until the bit stops (``w_b = 0``), then
  stick (eq. (7)) until the reaction torque of eq. (8) reaches break-away
  (``tau_r = mu_sb eps``). The orbit is computed by shooting from the section at the
  stick-to-slip event, ``Sigma = {w_b = 0, tau_r = mu_sb eps}``. Unknowns: the state on the
  section without the bit speed (``z``), the slip and stick durations ``T1``, ``T2``;
  equations: the bit stops at ``T1``, the stick flow returns to ``z`` after ``T2``, and
  ``z`` lies on ``Sigma``. The stick flow is linear and solved exactly (modal
  decomposition, ``expm`` as a fallback); the
  slip segment is integrated with its variational equations
  (:mod:`drillstring_twin.model.variational`). ``T2 = 0`` is the grazing-sliding point
  GR-SL, where the orbit meets the torsional oscillations.
* **torsional oscillation** (slip only, no sticking), born at the subcritical Hopf point:
  shooting from the section ``w_b' = 0`` at the bit speed's minimum; unknowns the state
  and the period. Its minimum bit speed reaching 0 is again GR-SL.

Stability: Floquet multipliers of the monodromy matrix, built from the segment
variational matrices and the saltation matrix of every mode switch, projected on the
section (which removes the trivial multiplier; the stop reset ``w_b := 0`` adds another
zero one). Both problems plug into :func:`..continuation.continuation`, which detects
folds of cycles (F), torus (TR) and period-doubling (PD) points. Every orbit carries the
eq. (9) measure, the mean bit speed over the period.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import brentq

from ..model import (
    DEFAULT_STEP,
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    Stepper,
    equilibrium_branch,
    rotating_state,
    sticking_state,
)
from ..model import variational as var
from ..model.kernel import friction_magnitude
from ..model.layout import StateLayout
from ..model.parameters import check_positive
from .continuation import (
    BifurcationPoint,
    Branch,
    BranchPoint,
    ContinuationOptions,
    Linearisation,
    MonitorEvent,
    PointAnalysis,
    Progress,
    PseudoArclength,
    SpectrumKind,
    continuation,
)

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
SweepParameter = Literal["eps", "ups"]


class OrbitError(RuntimeError):
    """No periodic orbit could be found or started (the message says where and why)."""


@dataclass(frozen=True)
class OrbitOptions:
    """Numerical settings of the orbit computations."""

    max_step: float = DEFAULT_STEP  # slip-segment integration step (equal steps per segment)
    stick_samples: int = 96  # samples of the exact stick solution for admissibility checks


# -- commands along a path ------------------------------------------------------------------
@dataclass(frozen=True)
class Path:
    """A one-parameter path: ``vary`` changes, the other command is ``fixed``."""

    vary: SweepParameter
    fixed: float

    def __post_init__(self) -> None:
        if self.vary not in ("eps", "ups"):
            raise ParameterError(f"the swept parameter must be 'eps' or 'ups', got {self.vary!r}")
        object.__setattr__(self, "fixed", check_positive("the fixed command", self.fixed))

    def point(self, value: float) -> OperatingPoint:
        """The operating point where the swept parameter equals ``value``."""
        if self.vary == "eps":
            return OperatingPoint(ups=self.fixed, eps=value)
        return OperatingPoint(ups=value, eps=self.fixed)

    @property
    def param_code(self) -> int:
        """Which command the variational integrator differentiates by."""
        return var.PARAM_EPS if self.vary == "eps" else var.PARAM_UPS


# -- segments ---------------------------------------------------------------------------
class SlipSegment(NamedTuple):
    """A forward-slip segment with its sensitivities (reduced state: twists, speeds)."""

    end: FloatArray  # reduced state after the segment
    sensitivity: FloatArray  # dx(T)/dx(0)
    param_sensitivity: FloatArray  # dx(T)/d(swept command)
    angle: float  # bit angle gained (integral of w_b)
    interior_minimum: float  # lowest interior local minimum of w_b (inf if none)


def slip_segment(
    system: DrillString, x0: FloatArray, duration: float, point: OperatingPoint, param: int,
    max_step: float,
) -> SlipSegment:
    """Forward slip over ``duration`` from the reduced state ``x0``, with sensitivities."""
    if not math.isfinite(duration) or duration <= 0.0 or duration > 1e4:
        raise ValueError(f"slip duration {duration} is not a positive finite time")
    m = x0.size
    y = system.layout.kernel_state(x0)
    tangents = np.zeros((m + 1, m))
    tangents[:m, :m] = np.eye(m)
    n_steps = max(1, math.ceil(duration / max_step))
    minimum, _ = var.slip_flow(
        y, duration, n_steps, param, point.ups, point.eps, system.kernel, tangents
    )
    if not np.all(np.isfinite(y)):
        raise ArithmeticError("the slip segment diverged")
    return SlipSegment(
        system.reduced(y).copy(), tangents[:m].T.copy(), tangents[m].copy(),
        float(system.bit_angle(y)), float(minimum),
    )


def _slip_field(system: DrillString, x: FloatArray, point: OperatingPoint) -> FloatArray:
    """Reduced forward-slip vector field of eq. (5)."""
    y = system.layout.kernel_state(x)
    return system.reduced(system.vector_field(y, Mode.SLIP_FORWARD, point))


def _stick_field(system: DrillString, x: FloatArray, point: OperatingPoint) -> FloatArray:
    """Reduced stick vector field of eq. (7) (the bit speed stays 0)."""
    y = system.layout.kernel_state(x)
    return system.reduced(system.vector_field(y, Mode.STICK, point))


class StickFlow:
    """Exact solution of the linear stick flow (eq. (7)) in the reduced state without the bit
    speed: ``z(t) = z* + expm(A t) (z(0) - z*)`` with ``z*`` the sticking equilibrium."""

    def __init__(self, system: DrillString) -> None:
        self.matrix = system.stick_matrix()
        eigenvalues, modes = np.linalg.eig(self.matrix)
        self.eigenvalues = eigenvalues
        self.modes = modes
        self.inverse_modes = np.linalg.inv(modes)
        self._modal = bool(np.linalg.cond(modes) < 1e6)
        layout = system.layout
        # tau_r = zeta_b w_r + beta_b (theta_r - theta_b) in stick (eq. (8)): w_b = 0
        self.reaction_row = layout.stick_part(system.reaction_gradient())
        self.unit_equilibrium = np.zeros(layout.stick_size)
        self.unit_equilibrium[layout.twist_slice] = 1.0 / system.chain.link_stiffness
        self._reaction_modes = self.reaction_row @ modes

    def equilibrium(self, ups: float) -> FloatArray:
        """The sticking equilibrium ``x_bs`` (twists ``ups / beta``, speeds 0)."""
        return ups * self.unit_equilibrium

    def propagator(self, duration: float) -> FloatArray:
        """``expm(A t)``, from the modal decomposition (``scipy.linalg.expm`` when the modes
        are ill-conditioned)."""
        if self._modal:
            scaled = self.modes * np.exp(self.eigenvalues * duration)
            return np.real(scaled @ self.inverse_modes)
        return np.asarray(expm(self.matrix * duration))

    def flow(self, z: FloatArray, duration: float, ups: float) -> tuple[FloatArray, FloatArray]:
        """State after ``duration`` of stick and the propagator."""
        propagator = self.propagator(duration)
        rest = self.equilibrium(ups)
        return rest + propagator @ (z - rest), propagator

    def reaction(self, z: FloatArray, times: FloatArray, ups: float) -> FloatArray:
        """``tau_r`` (eq. (8)) at ``times`` of the stick flow from ``z``."""
        amplitudes = self.inverse_modes @ (z - self.equilibrium(ups))
        level = float(self.reaction_row @ self.equilibrium(ups))
        modal = np.exp(np.outer(times, self.eigenvalues)) @ (self._reaction_modes * amplitudes)
        return np.asarray(level + np.real(modal), dtype=np.float64)

    def break_away_time(
        self, z: FloatArray, ups: float, break_away: float, horizon: float = 100.0
    ) -> float | None:
        """First time the reaction torque reaches ``break_away`` (None: not before
        ``horizon``; the stick flow then settles below it or takes longer)."""
        times = np.linspace(0.0, horizon, 20001)
        above = np.nonzero(self.reaction(z, times, ups) >= break_away)[0]
        if above.size == 0:
            return None
        if above[0] == 0:
            return 0.0
        return float(
            brentq(
                lambda t: float(self.reaction(z, np.array([t]), ups)[0]) - break_away,
                times[above[0] - 1], times[above[0]], xtol=1e-14,
            )
        )

    def reaction_extremes(
        self, z: FloatArray, duration: float, ups: float, samples: int = 96
    ) -> tuple[float, float]:
        """Largest interior local maximum and smallest interior local minimum of ``tau_r`` over
        ``(0, duration)`` (``-inf``/``inf`` when there is none), from the modal solution at
        ``samples`` points refined by a parabola through the neighbours of each extremum."""
        if duration <= 0.0:
            return -math.inf, math.inf
        times = np.linspace(0.0, duration, samples + 1)

        def reaction(t: FloatArray) -> FloatArray:
            return self.reaction(z, t, ups)

        values = reaction(times)
        highest, lowest = -math.inf, math.inf
        for i in range(1, samples):
            left, middle, right = values[i - 1], values[i], values[i + 1]
            for sign in (1.0, -1.0):
                if sign * middle >= sign * left and sign * middle >= sign * right:
                    # parabola through the three samples, then its vertex on the exact curve
                    curvature = left - 2.0 * middle + right
                    shift = 0.0 if curvature == 0.0 else 0.5 * (left - right) / curvature
                    t = times[i] + float(np.clip(shift, -1.0, 1.0)) * (times[1] - times[0])
                    value = float(reaction(np.array([t]))[0])
                    if sign > 0:
                        highest = max(highest, value, float(middle))
                    else:
                        lowest = min(lowest, value, float(middle))
        return highest, lowest


def _saltation(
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


def _section_multipliers(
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
    point: OperatingPoint
    segments: tuple[OrbitSegment, ...]
    monodromy: FloatArray  # at the section state, in the reduced state (twists, speeds)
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
        return HybridState(system.layout.kernel_state(self.section_state), self.segments[0].mode)


# -- shooting problems ----------------------------------------------------------------------
@dataclass
class _StickSlipEvaluation:
    u: FloatArray
    p: float
    x0: FloatArray
    slip: SlipSegment
    stick_end: FloatArray
    stick_propagator: FloatArray


class StickSlipProblem:
    """Shooting for stick-slip cycles on the break-away section (continuation problem).

    ``u = (z, T1, T2)``: ``z`` is the reduced state at break-away without the bit speed
    (which is 0), ``T1`` the slip and ``T2`` the stick duration; ``p`` the swept command.
    """

    spectrum_kind: SpectrumKind = "multipliers"
    events: Sequence[MonitorEvent] = (
        MonitorEvent("GR-SL", "stick_time", 0.0, terminal=True),
        MonitorEvent("BEB", "measure", 0.0, terminal=True),
        MonitorEvent("GR", "slip_dip", 0.0, terminal=True),
        MonitorEvent("BA", "stick_overshoot", 0.0, terminal=True),
    )

    def __init__(self, system: DrillString, path: Path, options: OrbitOptions | None = None):
        self.system = system
        self.path = path
        self.options = options or OrbitOptions()
        self.stick = StickFlow(system)
        self.layout = system.layout
        self.m = self.layout.reduced_size
        self.k = self.layout.stick_size  # u[k] is the slip time T1, u[k + 1] the stick time T2
        self.reaction_gradient = system.reaction_gradient()  # of tau_r (eq. (4))
        self._last: _StickSlipEvaluation | None = None

    @property
    def param_name(self) -> str:
        """The swept command."""
        return self.path.vary

    def section_state(self, u: FloatArray) -> FloatArray:
        """Reduced state at break-away: ``z`` with a zero bit speed."""
        return self.layout.with_bit_speed(u[: self.k])

    def _evaluate(self, u: FloatArray, p: float) -> _StickSlipEvaluation:
        last = self._last
        if last is not None and last.p == p and np.array_equal(last.u, u):
            return last
        point = self.path.point(p)
        x0 = self.section_state(u)
        slip = slip_segment(
            self.system, x0, float(u[self.k]), point, self.path.param_code, self.options.max_step
        )
        stick_end, propagator = self.stick.flow(
            self.layout.stick_part(slip.end), float(u[self.k + 1]), point.ups
        )
        evaluation = _StickSlipEvaluation(u.copy(), p, x0, slip, stick_end, propagator)
        self._last = evaluation
        return evaluation

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        """Residual ``[w_b(T1), z(T1 + T2) - z, tau_r(z) - mu_sb eps]`` and its Jacobian."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        layout, k = self.layout, self.k
        bit, keep = layout.bit_speed, layout.stick_indices
        mu_s = self.system.params.mu_sb
        slip_end_field = _slip_field(self.system, e.slip.end, point)
        stick_end_field = layout.stick_part(
            _stick_field(self.system, layout.with_bit_speed(e.stick_end), point)
        )
        residual = np.concatenate(
            [
                [e.slip.end[bit]],
                e.stick_end - u[:k],
                [float(self.reaction_gradient @ e.x0) - mu_s * point.eps],
            ]
        )
        # rows: bit stop, stick return (k rows), section; columns: z (k), T1, T2
        jac = np.zeros((k + 2, k + 2))
        phi = e.slip.sensitivity[:, keep]  # the bit speed at break-away is fixed at 0
        jac[0, :k] = phi[bit]
        jac[0, k] = slip_end_field[bit]
        jac[1 : k + 1, :k] = e.stick_propagator @ phi[keep] - np.eye(k)
        jac[1 : k + 1, k] = e.stick_propagator @ slip_end_field[keep]
        jac[1 : k + 1, k + 1] = stick_end_field
        jac[k + 1, :k] = self.reaction_gradient[keep]
        dparam = np.zeros(k + 2)
        dparam[0] = e.slip.param_sensitivity[bit]
        dparam[1 : k + 1] = e.stick_propagator @ e.slip.param_sensitivity[keep]
        if self.path.vary == "ups":
            rest = self.stick.unit_equilibrium
            dparam[1 : k + 1] += rest - e.stick_propagator @ rest
        else:
            dparam[k + 1] = -mu_s
        return Linearisation(residual, jac, dparam)

    def monodromy(self, u: FloatArray, p: float) -> FloatArray:
        """Monodromy at the break-away point: ``S_ba Phi_stick S_stop Phi_slip``."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        m, b = self.m, self.layout.bit_speed
        keep = self.layout.stick_indices
        bit = np.zeros(m)
        bit[b] = 1.0
        reset = np.eye(m)
        reset[b, b] = 0.0  # w_b := 0 when the bit sticks
        stop_state = reset @ e.slip.end  # on the switching surface w_b = 0
        stop = _saltation(
            _slip_field(self.system, stop_state, point),
            _stick_field(self.system, stop_state, point), bit, reset,
        )
        stick = np.eye(m)
        stick[np.ix_(keep, keep)] = e.stick_propagator
        breakaway = _saltation(
            _stick_field(self.system, e.x0, point), _slip_field(self.system, e.x0, point),
            -self.reaction_gradient, np.eye(m),
        )
        return np.asarray(breakaway @ stick @ stop @ e.slip.sensitivity)

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        """Multipliers, eq. (9) measure and the admissibility of the segment sequence."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        monodromy = self.monodromy(u, p)
        multipliers = _section_multipliers(
            monodromy, _slip_field(self.system, e.x0, point), -self.reaction_gradient, 2
        )
        t_slip, t_stick = float(u[self.k]), float(u[self.k + 1])
        break_away = self.system.params.mu_sb * point.eps
        stop_state = self.layout.stick_part(e.slip.end)
        highest, lowest = self.stick.reaction_extremes(
            stop_state, t_stick, point.ups, self.options.stick_samples
        )
        stop_reaction = float(self.reaction_gradient @ self.layout.with_bit_speed(stop_state))
        monitors = {
            "measure": e.slip.angle / (t_slip + t_stick),
            "period": t_slip + t_stick,
            "slip_time": t_slip,
            "stick_time": t_stick,
            "slip_dip": e.slip.interior_minimum,
            "stick_overshoot": highest - break_away,
            "max_multiplier": float(np.max(np.abs(multipliers))),
        }
        reasons = []
        if t_stick < 0.0:
            reasons.append(f"negative stick time {t_stick:.3g} (virtual orbit past grazing)")
        if e.slip.interior_minimum <= 0.0:
            reasons.append("the bit speed touches 0 inside the slip phase")
        if t_stick > 0.0 and stop_reaction >= break_away:
            reasons.append("the bit does not stick at the stop (reaction above break-away)")
        if highest >= break_away:
            reasons.append("the reaction reaches break-away inside the stick phase")
        if min(lowest, stop_reaction) <= -break_away:
            reasons.append("the reaction reaches backward break-away during the stick phase")
        return PointAnalysis(multipliers, monitors, not reasons, "; ".join(reasons))

    def orbit(self, u: FloatArray, p: float) -> PeriodicOrbit:
        """The converged solution ``(u, p)`` as a segment record."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        analysis = self.analyse(u, p, self.linearise(u, p))
        stuck = self.layout.with_bit_speed(self.layout.stick_part(e.slip.end))
        segments = (
            OrbitSegment(Mode.SLIP_FORWARD, float(u[self.k]), e.x0.copy(), EventKind.STOP),
            OrbitSegment(Mode.STICK, float(u[self.k + 1]), stuck, EventKind.BREAKAWAY_FORWARD),
        )
        return PeriodicOrbit(
            "stick_slip", point, segments, self.monodromy(u, p), analysis.spectrum,
            float(analysis.monitors["measure"]),
        )


@dataclass
class _TorsionalEvaluation:
    u: FloatArray
    p: float
    slip: SlipSegment


class TorsionalProblem:
    """Shooting for slip-only (torsional) oscillations on the section ``w_b' = 0``.

    ``u = (x0, T)``: the reduced state at the bit speed's minimum and the period.
    """

    spectrum_kind: SpectrumKind = "multipliers"
    events: Sequence[MonitorEvent] = (
        MonitorEvent("GR-SL", "min_bit_speed", 0.0, terminal=True),
    )

    def __init__(self, system: DrillString, path: Path, options: OrbitOptions | None = None):
        self.system = system
        self.path = path
        self.options = options or OrbitOptions()
        self.layout = system.layout
        self.m = self.layout.reduced_size  # u[m] is the period
        self._last: _TorsionalEvaluation | None = None

    @property
    def param_name(self) -> str:
        """The swept command."""
        return self.path.vary

    def _evaluate(self, u: FloatArray, p: float) -> _TorsionalEvaluation:
        last = self._last
        if last is not None and last.p == p and np.array_equal(last.u, u):
            return last
        slip = slip_segment(
            self.system, u[: self.m], float(u[self.m]), self.path.point(p), self.path.param_code,
            self.options.max_step,
        )
        evaluation = _TorsionalEvaluation(u.copy(), p, slip)
        self._last = evaluation
        return evaluation

    def _phase_row(self, x0: FloatArray, point: OperatingPoint) -> FloatArray:
        """Gradient of the bit acceleration ``w_b'`` (the section function)."""
        q = self.system.friction_slope(float(x0[self.layout.bit_speed]), point.eps)
        return np.asarray(self.system.slip_matrix(q)[self.layout.bit_speed])

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        """Residual ``[x(T) - x0, w_b'(x0)]`` and its Jacobian."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        m = self.m
        x0 = u[:m]
        start_field = _slip_field(self.system, x0, point)
        residual = np.append(e.slip.end - x0, start_field[self.layout.bit_speed])
        jac = np.zeros((m + 1, m + 1))
        jac[:m, :m] = e.slip.sensitivity - np.eye(m)
        jac[:m, m] = _slip_field(self.system, e.slip.end, point)
        jac[m, :m] = self._phase_row(x0, point)
        dparam = np.append(e.slip.param_sensitivity, 0.0)
        p_ = self.system.params
        if self.path.vary == "ups":
            dparam[m] = 0.0  # the table torque does not act on the bit directly
        else:
            # d(eq. (4) friction)/d(eps): the friction coefficient at the bit speed
            speed = float(x0[self.layout.bit_speed])
            weight = friction_magnitude(speed, 1.0, p_.mu_cb, p_.mu_sb, p_.friction_decay)
            dparam[m] = -weight / p_.gamma_b
        return Linearisation(residual, jac, dparam)

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        """Multipliers, minimum bit speed (the grazing monitor) and the eq. (9) measure."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        x0 = u[: self.m]
        period = float(u[self.m])
        flow = _slip_field(self.system, x0, point)
        multipliers = _section_multipliers(
            e.slip.sensitivity, flow, self._phase_row(x0, point), 1
        )
        curvature = float(self._phase_row(x0, point) @ flow)  # w_b'' at the section point
        monitors = {
            "measure": e.slip.angle / period,
            "period": period,
            "min_bit_speed": float(x0[self.layout.bit_speed]),
            "max_multiplier": float(np.max(np.abs(multipliers))),
        }
        reasons = []
        if curvature <= 0.0:
            reasons.append("the section point is not a minimum of the bit speed")
        if e.slip.interior_minimum < float(x0[self.layout.bit_speed]) - 1e-9:
            reasons.append("the bit speed has a lower minimum away from the section point")
        return PointAnalysis(multipliers, monitors, not reasons, "; ".join(reasons))

    def orbit(self, u: FloatArray, p: float) -> PeriodicOrbit:
        """The converged solution ``(u, p)`` as a segment record."""
        analysis = self.analyse(u, p, self.linearise(u, p))
        e = self._evaluate(u, p)
        segments = (OrbitSegment(Mode.SLIP_FORWARD, float(u[self.m]), u[: self.m].copy(), None),)
        return PeriodicOrbit(
            "torsional", self.path.point(p), segments, e.slip.sensitivity.copy(),
            analysis.spectrum, float(analysis.monitors["measure"]),
        )


# -- seeds ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Seed:
    """A start for a continuation: the unknowns, the parameter and the direction to go."""

    u: FloatArray
    p: float
    direction: FloatArray


def hopf_seed(
    system: DrillString,
    path: Path,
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
    eigenvalues, vectors = np.linalg.eig(system.slip_matrix(q))
    index = int(np.argmax(np.where(eigenvalues.imag > 1e-9, eigenvalues.real, -np.inf)))
    omega = float(eigenvalues[index].imag)
    v = vectors[:, index]
    bit = system.layout.bit_speed
    # phase at the minimum of the bit speed: Re(v_b c) = -|v_b|
    direction = np.real(v * (-np.conj(v[bit]) / abs(v[bit]))) / abs(v[bit])
    m = direction.size
    center = system.reduced(rotating_state(system, h.speed, h.point.ups).y)
    problem = TorsionalProblem(system, path, options)
    radius = amplitude * max(1.0, h.speed)
    z = np.concatenate([center + radius * direction, [2.0 * math.pi / omega, h.value]])
    for _ in range(20):
        lin = problem.linearise(z[: m + 1], float(z[-1]))
        residual = np.append(lin.residual, z[bit] - (h.speed - radius))
        if np.max(np.abs(residual)) < 1e-10:
            start_direction = np.concatenate([direction, [0.0, 0.0]])
            return Seed(z[: m + 1].copy(), float(z[-1]), start_direction)
        amplitude_row = np.zeros(m + 2)
        amplitude_row[bit] = 1.0
        matrix = np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), amplitude_row])
        z = z + np.linalg.solve(matrix, -residual)
    raise OrbitError(f"the small torsional orbit near H ({path.vary} = {h.value:.6g}) diverged")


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
    path: Path,
    value: float,
    initial: HybridState | None = None,
    transient: float = 60.0,
) -> Seed | None:
    """A stick-slip cycle reached by simulation (from rest unless ``initial`` is given) at
    ``value`` of the swept command, or None when the run does not settle on stick-slip."""
    point = path.point(value)
    start = initial if initial is not None else sticking_state(system, 0.0)
    stepper = Stepper(system, start, max_step=DEFAULT_STEP)
    stepper.advance(transient, point)
    for _ in range(5000):
        if stepper.state.mode == Mode.STICK:
            break
        stepper.advance(0.01, point)
    else:
        return None
    layout = system.layout
    stick = StickFlow(system)
    wait = stick.break_away_time(
        layout.stick_part(system.reduced(stepper.state.y)), point.ups,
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
    path: Path,
    bounds: tuple[float, float],
    options: ContinuationOptions | None = None,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> tuple[Branch, TorsionalProblem]:
    """Torsional oscillations from the Hopf point until they graze ``w_b = 0`` (GR-SL)."""
    problem = TorsionalProblem(system, path, orbit_options)
    seed = hopf_seed(system, path, bounds, orbit_options)
    branch = continuation(
        problem, seed.u, seed.p, PseudoArclength(), options or orbit_continuation_options(bounds),
        direction=seed.direction, name="torsional", progress=progress,
    )
    return branch, problem


def stick_slip_branch(
    system: DrillString,
    path: Path,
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


# -- F2 and GR-SL for the two-parameter curves -------------------------------------------------
class StickSlipLimits(NamedTuple):
    """The two ends of the stable stick-slip window on a one-parameter path."""

    f2: float | None  # fold of cycles ending the stable stick-slip branch
    grsl: float | None  # grazing-sliding point: the stick phase shrinks to zero


def stable_fold(branch: Branch) -> BifurcationPoint | None:
    """``F2``: the first fold of the branch where stable cycles turn unstable (stable just
    before it, unstable just after it, in the branch's direction). Folds where cycles gain
    stability, as just beyond grazing for large ``eps`` in Fig. 8, are not F2."""
    points = branch.points
    for special in branch.special_points:
        k = special.index
        if special.type == "F" and 0 < k < len(points) - 1:
            before, after = points[k - 1], points[k + 1]
            if before.stable and not after.stable:
                return special
    return None


def _interrupted(branch: Branch) -> None:
    if branch.interrupted:
        raise KeyboardInterrupt(branch.message)


def grazing_point(branch: Branch) -> BranchPoint | None:
    """The refined GR-SL point that ended a torsional branch."""
    if branch.special_points and branch.special_points[-1].type == "GR-SL":
        return branch.points[branch.special_points[-1].index]
    return None


def _solve_grazing(
    problem: TorsionalProblem, state: FloatArray, param: float, tol: float = 1e-9,
    max_iter: int = 12,
) -> BranchPoint | None:
    """Newton on the grazing orbit (a torsional orbit whose minimum bit speed is 0) from a
    nearby guess: unknowns state, period and the swept command."""
    bit = problem.layout.bit_speed
    z = np.append(state, param)
    for _ in range(max_iter):
        try:
            lin = problem.linearise(z[:-1], float(z[-1]))
        except (ArithmeticError, ValueError):
            return None
        residual = np.append(lin.residual, z[bit])
        if not np.all(np.isfinite(residual)):
            return None
        if float(np.max(np.abs(residual))) <= tol:
            analysis = problem.analyse(z[:-1], float(z[-1]), lin)
            if not analysis.admissible:
                return None
            n_unstable = int(np.sum(np.abs(analysis.spectrum) > 1.0))
            return BranchPoint(
                float(z[-1]), z[:-1].copy(), n_unstable == 0, n_unstable, analysis.spectrum,
                dict(analysis.monitors), math.nan,
            )
        row = np.zeros(z.size)
        row[bit] = 1.0
        matrix = np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), row])
        try:
            z = z + np.linalg.solve(matrix, -residual)
        except np.linalg.LinAlgError:
            return None
    return None


def _simulated_seed(system: DrillString, path: Path, bounds: tuple[float, float]) -> Seed | None:
    """A stick-slip cycle found by simulation from rest at a few commands between the
    boundary-equilibrium and Hopf points (clipped to ``bounds``)."""
    low, high = sorted(bounds)
    equilibria = equilibrium_branch(system, path.vary, path.fixed, (low, high))
    marks = {s.type: s.value for s in equilibria.special_points}
    a = marks.get("BEB", low)
    b = marks.get("H", high)
    for fraction in (0.5, 0.3, 0.7, 0.15, 0.85):
        value = float(np.clip(a + fraction * (b - a), low, high))
        seed = simulation_seed(system, path, value)
        if seed is not None:
            return seed
    return None


@dataclass(frozen=True)
class _Fold:
    """F2 with what a warm start at a neighbouring fixed value needs."""

    point: BranchPoint
    direction: FloatArray  # unit chord of the branch through the fold, in (u, p)


def _limit_options(bounds: tuple[float, float], **changes: float) -> ContinuationOptions:
    """Continuation options for the limits: only folds and events are located."""
    settings: dict[str, float] = {"ds_max": 3.0}
    settings.update(changes)
    return orbit_continuation_options(bounds, detect_bifurcations=False, **settings)


def _fold_of(branch: Branch) -> _Fold | None:
    """F2 of a branch as a warm-start record."""
    special = stable_fold(branch)
    if special is None:
        return None
    k = special.index
    before, after = branch.points[k - 1], branch.points[k + 1]
    chord = np.append(after.state - before.state, after.param - before.param)
    return _Fold(branch.points[k], chord / float(np.linalg.norm(chord)))


def _fold_from_seed(
    system: DrillString,
    path: Path,
    bounds: tuple[float, float],
    seed: Seed,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> _Fold | None:
    """F2 on the stick-slip branch continued from ``seed``, or None."""
    branch, _ = stick_slip_branch(
        system, path, bounds, seed, _limit_options(bounds), orbit_options, progress,
        until=lambda b: stable_fold(b) is not None,
    )
    _interrupted(branch)
    return _fold_of(branch)


def _fold_near(
    system: DrillString,
    path: Path,
    bounds: tuple[float, float],
    guess: FloatArray,
    direction: FloatArray,
    orbit_options: OrbitOptions | None,
) -> _Fold | None:
    """F2 near a predicted fold point ``guess`` (in ``(u, p)``): a short continuation each
    way from it, along the previous fold's chord ``direction``."""
    options = _limit_options(bounds, ds=0.05, ds_max=0.4, max_steps=12)
    for sign in (1.0, -1.0):
        branch, _ = stick_slip_branch(
            system, path, bounds, Seed(guess[:-1], float(guess[-1]), sign * direction),
            options, orbit_options, until=lambda b: stable_fold(b) is not None,
        )
        _interrupted(branch)
        fold = _fold_of(branch)
        if fold is not None:
            return fold
        folds = [s for s in branch.special_points if s.type == "F"]
        if folds:
            # the fold passed the other way: continue back through it
            reverse = _fold_of(_reversed(branch))
            if reverse is not None:
                return reverse
    return None


def _reversed(branch: Branch) -> Branch:
    """The same branch traversed the other way."""
    n = len(branch.points)
    flipped = Branch(branch.name, branch.param, list(reversed(branch.points)))
    flipped.special_points = [
        BifurcationPoint(s.type, s.param, s.value, s.state, s.monitors, s.refined, n - 1 - s.index)
        for s in reversed(branch.special_points)
    ]
    return flipped


@dataclass(frozen=True)
class _LimitsResult:
    limits: StickSlipLimits
    grazing: BranchPoint | None
    fold: _Fold | None


def _cold_limits(
    system: DrillString,
    path: Path,
    bounds: tuple[float, float],
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> _LimitsResult:
    """F2 and GR-SL from scratch: Hopf -> torsional orbits -> grazing -> stick-slip -> F2."""
    grazing = None
    try:
        seed = hopf_seed(system, path, bounds, orbit_options)
        problem = TorsionalProblem(system, path, orbit_options)
        branch = continuation(
            problem, seed.u, seed.p, PseudoArclength(),
            _limit_options(bounds, detect_folds=False), direction=seed.direction,
            name="torsional", progress=progress,
        )
        _interrupted(branch)
        grazing = grazing_point(branch)
    except OrbitError:
        pass
    if grazing is not None:
        fold = _fold_from_seed(
            system, path, bounds, grazing_seed(grazing, system.layout), orbit_options, progress
        )
        return _LimitsResult(
            StickSlipLimits(None if fold is None else fold.point.param, grazing.param),
            grazing, fold,
        )
    simulated = _simulated_seed(system, path, bounds)
    if simulated is None:
        raise OrbitError(
            f"no stick-slip cycle found for {path.vary} in {bounds} at fixed {path.fixed}"
        )
    fold = _fold_from_seed(system, path, bounds, simulated, orbit_options, progress)
    if fold is None:
        backwards = Seed(simulated.u, simulated.p, -simulated.direction)
        fold = _fold_from_seed(system, path, bounds, backwards, orbit_options, progress)
    return _LimitsResult(
        StickSlipLimits(None if fold is None else fold.point.param, None), None, fold
    )


def stick_slip_limits(
    system: DrillString,
    vary: SweepParameter,
    fixed: float,
    bounds: tuple[float, float],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> StickSlipLimits:
    """F2 and GR-SL of the stick-slip branch for one path (``vary`` = ``"eps"`` at
    ``ups = fixed``, or ``"ups"`` at ``eps = fixed``), searched inside ``bounds``.

    The torsional oscillations are continued from the Hopf point to grazing (GR-SL); the
    stick-slip cycles from the grazing orbit until the first fold where stable cycles turn
    unstable (F2). Without a Hopf point or grazing inside ``bounds``, the stick-slip branch
    starts from a simulated cycle. Returns ``StickSlipLimits(f2, grsl)`` (unpacks as a
    pair); a value is ``None`` when that point was not found inside ``bounds``. Raises
    ``OrbitError`` when no stick-slip cycle can be found at all, ``KeyboardInterrupt`` when
    interrupted. For many fixed values use :func:`stick_slip_limits_path` (warm starts).
    """
    return _cold_limits(system, Path(vary, fixed), bounds, orbit_options, progress).limits


def _extrapolate(
    history: Sequence[tuple[float, FloatArray]], fixed: float
) -> FloatArray | None:
    """Linear extrapolation in the fixed value of the last two solutions (or the last)."""
    if not history:
        return None
    if len(history) == 1:
        return history[-1][1].copy()
    (f0, z0), (f1, z1) = history[-2], history[-1]
    return np.asarray(z1 + (z1 - z0) * (fixed - f1) / (f1 - f0))


def _warm_limits(
    system: DrillString,
    path: Path,
    bounds: tuple[float, float],
    grazing_guess: FloatArray,
    fold_guess: FloatArray | None,
    fold_direction: FloatArray | None,
    orbit_options: OrbitOptions | None,
) -> _LimitsResult | None:
    """F2 and GR-SL from predicted grazing and fold solutions; None if they do not
    converge (the caller then starts from scratch)."""
    problem = TorsionalProblem(system, path, orbit_options)
    grazing = _solve_grazing(problem, grazing_guess[:-1], float(grazing_guess[-1]))
    if grazing is None or not min(bounds) <= grazing.param <= max(bounds):
        return None
    fold = None
    if fold_guess is not None and fold_direction is not None:
        fold = _fold_near(system, path, bounds, fold_guess, fold_direction, orbit_options)
    if fold is None:
        seed = grazing_seed(grazing, system.layout)
        fold = _fold_from_seed(system, path, bounds, seed, orbit_options, None)
    return _LimitsResult(
        StickSlipLimits(None if fold is None else fold.point.param, grazing.param), grazing, fold
    )


def stick_slip_limits_path(
    system: DrillString,
    vary: SweepParameter,
    fixed_values: Sequence[float],
    bounds: tuple[float, float] | Callable[[float], tuple[float, float]],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> list[StickSlipLimits]:
    """:func:`stick_slip_limits` along a list of fixed values (a two-parameter sweep, as for
    the curves of Fig. 8): the grazing orbit and F2 are predicted from the previous fixed
    values and corrected, with a fresh start whenever that fails.

    ``bounds`` is one interval or a function of the fixed value. A value where no
    stick-slip cycle is found gives ``(None, None)``. Ctrl-C returns the values computed so
    far (a shorter list).
    """
    results: list[StickSlipLimits] = []
    grazings: list[tuple[float, FloatArray]] = []
    folds: list[tuple[float, FloatArray]] = []
    fold_direction: FloatArray | None = None
    try:
        for fixed in fixed_values:
            window = bounds(fixed) if callable(bounds) else bounds
            path = Path(vary, fixed)
            result = None
            grazing_guess = _extrapolate(grazings, fixed)
            if grazing_guess is not None:
                result = _warm_limits(
                    system, path, window, grazing_guess, _extrapolate(folds, fixed),
                    fold_direction, orbit_options,
                )
            if result is None:
                grazings, folds = [], []
                try:
                    result = _cold_limits(system, path, window, orbit_options, None)
                except OrbitError:
                    result = _LimitsResult(StickSlipLimits(None, None), None, None)
            if result.grazing is not None:
                grazings.append((fixed, np.append(result.grazing.state, result.grazing.param)))
            else:
                grazings = []
            if result.fold is not None:
                point = result.fold.point
                folds.append((fixed, np.append(point.state, point.param)))
                fold_direction = result.fold.direction
            else:
                folds, fold_direction = [], None
            results.append(result.limits)
            if progress is not None:
                f2, grsl = result.limits
                progress(f"fixed {path.fixed:g}: F2 {f2}, GR-SL {grsl} ({path.vary})")
    except KeyboardInterrupt:
        pass
    return results
