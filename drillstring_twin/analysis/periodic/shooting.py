"""Shooting problems for periodic orbits (residual, Jacobian, monodromy, multipliers), in
the form :func:`..continuation.continuation` takes, along a one-parameter command path.

* **stick-slip** (:class:`StickSlipProblem`): slip from break-away until the bit stops
  (``w_b = 0``), then stick until the reaction torque of eq. (8) reaches break-away
  (``tau_r = mu_sb eps``). Shooting from the section at the stick-to-slip event,
  ``Sigma = {w_b = 0, tau_r = mu_sb eps}``. Unknowns: the stick state on the section
  (``z``, the reduced state without the bit speed), the slip and stick durations ``T1``,
  ``T2``; equations: the bit stops at ``T1``, the stick flow returns to ``z`` after ``T2``,
  and ``z`` lies on ``Sigma``. ``T2 = 0`` is the grazing-sliding point GR-SL. The stop
  reset ``w_b := 0`` adds a zero multiplier. The string is torque-driven (path
  :class:`CommandPath`) or driven by the top drive's speed loop (path :class:`SpeedPath`):
  then ``z`` holds the loop's states too, and the setpoint, constant on an orbit, is a
  command like ``eps``; the motor must not saturate during the stick phase
  (:class:`~.segments.MotorSaturationError`).
* **torsional oscillation** (:class:`TorsionalProblem`, slip only), born at the subcritical
  Hopf point: shooting from the section ``w_b' = 0`` at the bit speed's minimum; unknowns
  the reduced state and the period. Its minimum bit speed reaching 0 is again GR-SL.

Every orbit carries the eq. (9) measure, the mean bit speed over the period. Offsets into
the state come from the model's :class:`~drillstring_twin.model.layout.StateLayout`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ...model import (
    Commands,
    DrillString,
    EventKind,
    Mode,
    OperatingPoint,
    ParameterError,
    SpeedPoint,
)
from ...model import variational as var
from ...model.kernel import friction_magnitude
from ...model.parameters import check_positive
from ..continuation import (
    Linearisation,
    MonitorEvent,
    PointAnalysis,
    SpectrumKind,
)
from .segments import (
    OrbitOptions,
    OrbitSegment,
    PeriodicOrbit,
    SlipSegment,
    orbit_step,
    saltation_matrix,
    section_multipliers,
    slip_field,
    slip_segment,
    stick_command,
    stick_field,
    stick_flow,
)

FloatArray = NDArray[np.float64]
SweepParameter = Literal["eps", "ups"]
SpeedSweepParameter = Literal["eps", "setpoint"]


# -- commands along a path ------------------------------------------------------------------
@dataclass(frozen=True)
class CommandPath:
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


@dataclass(frozen=True)
class SpeedPath:
    """A one-parameter path of a speed-driven string: ``vary`` (the weight on bit ``eps`` or
    the speed ``setpoint``) changes, the other command is ``fixed``."""

    vary: SpeedSweepParameter
    fixed: float

    def __post_init__(self) -> None:
        if self.vary not in ("eps", "setpoint"):
            raise ParameterError(
                f"the swept parameter must be 'eps' or 'setpoint', got {self.vary!r}"
            )
        object.__setattr__(self, "fixed", check_positive("the fixed command", self.fixed))

    def point(self, value: float) -> SpeedPoint:
        """The commands where the swept parameter equals ``value``."""
        if self.vary == "eps":
            return SpeedPoint(setpoint=self.fixed, eps=value)
        return SpeedPoint(setpoint=value, eps=self.fixed)

    @property
    def param_code(self) -> int:
        """Which command the variational integrator differentiates by."""
        return var.PARAM_EPS if self.vary == "eps" else var.PARAM_SETPOINT


OrbitPath = CommandPath | SpeedPath
"""A command path of either drive."""


def check_path(system: DrillString, path: OrbitPath) -> None:
    """ParameterError unless ``path`` commands ``system``'s drive (torque or speed)."""
    wanted = CommandPath if system.loop is None else SpeedPath
    if not isinstance(path, wanted):
        raise ParameterError(
            f"a {system.drive_mode}-driven string takes a {wanted.__name__}, "
            f"got {type(path).__name__}"
        )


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
    (which is 0), ``T1`` the slip and ``T2`` the stick duration; ``p`` the swept command
    (``path`` a :class:`CommandPath`, or a :class:`SpeedPath` for a speed-driven string).
    """

    spectrum_kind: SpectrumKind = "multipliers"
    events: Sequence[MonitorEvent] = (
        MonitorEvent("GR-SL", "stick_time", 0.0, terminal=True),
        MonitorEvent("BEB", "measure", 0.0, terminal=True),
        MonitorEvent("GR", "slip_dip", 0.0, terminal=True),
        MonitorEvent("BA", "stick_overshoot", 0.0, terminal=True),
    )

    def __init__(self, system: DrillString, path: OrbitPath, options: OrbitOptions | None = None):
        check_path(system, path)
        self.system = system
        self.path = path
        self.options = options or OrbitOptions()
        self.step = orbit_step(system, self.options.max_step)
        self.stick = stick_flow(system)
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
            self.system, x0, float(u[self.k]), point, self.path.param_code, self.step
        )
        stop = self.layout.stick_part(slip.end)
        stick_time = float(u[self.k + 1])
        self.stick.check_drive(stop, stick_time, stick_command(point))
        stick_end, propagator = self.stick.flow(stop, stick_time, stick_command(point))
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
        slip_end_field = slip_field(self.system, e.slip.end, point)
        stick_end_field = layout.stick_part(
            stick_field(self.system, layout.with_bit_speed(e.stick_end), point)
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
        if self.path.vary != "eps":  # the drive's command acts in stick too
            dparam[1 : k + 1] += self.stick.command_sensitivity(float(u[k + 1]))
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
        stop = saltation_matrix(
            slip_field(self.system, stop_state, point),
            stick_field(self.system, stop_state, point), bit, reset,
        )
        stick = np.eye(m)
        stick[np.ix_(keep, keep)] = e.stick_propagator
        breakaway = saltation_matrix(
            stick_field(self.system, e.x0, point), slip_field(self.system, e.x0, point),
            -self.reaction_gradient, np.eye(m),
        )
        return np.asarray(breakaway @ stick @ stop @ e.slip.sensitivity)

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        """Multipliers, eq. (9) measure and the admissibility of the segment sequence."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        monodromy = self.monodromy(u, p)
        multipliers = section_multipliers(
            monodromy, slip_field(self.system, e.x0, point), -self.reaction_gradient, 2
        )
        t_slip, t_stick = float(u[self.k]), float(u[self.k + 1])
        break_away = self.system.params.mu_sb * point.eps
        stop_state = self.layout.stick_part(e.slip.end)
        highest, lowest = self.stick.reaction_extremes(
            stop_state, t_stick, stick_command(point), self.options.stick_samples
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

    def __init__(self, system: DrillString, path: OrbitPath, options: OrbitOptions | None = None):
        check_path(system, path)
        self.system = system
        self.path = path
        self.options = options or OrbitOptions()
        self.step = orbit_step(system, self.options.max_step)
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
            self.step,
        )
        evaluation = _TorsionalEvaluation(u.copy(), p, slip)
        self._last = evaluation
        return evaluation

    def _phase_row(self, x0: FloatArray, point: Commands) -> FloatArray:
        """Gradient of the bit acceleration ``w_b'`` (the section function; the drive acts on
        the table only, so the bit's row needs no motor saturation)."""
        q = self.system.friction_slope(float(x0[self.layout.bit_speed]), point.eps)
        return np.asarray(self.system.slip_matrix(q)[self.layout.bit_speed])

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        """Residual ``[x(T) - x0, w_b'(x0)]`` and its Jacobian."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        m = self.m
        x0 = u[:m]
        start_field = slip_field(self.system, x0, point)
        residual = np.append(e.slip.end - x0, start_field[self.layout.bit_speed])
        jac = np.zeros((m + 1, m + 1))
        jac[:m, :m] = e.slip.sensitivity - np.eye(m)
        jac[:m, m] = slip_field(self.system, e.slip.end, point)
        jac[m, :m] = self._phase_row(x0, point)
        dparam = np.append(e.slip.param_sensitivity, 0.0)
        p_ = self.system.params
        if self.path.vary != "eps":
            dparam[m] = 0.0  # the drive's command does not act on the bit directly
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
        flow = slip_field(self.system, x0, point)
        multipliers = section_multipliers(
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
