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

import math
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
class CyclePhase:
    """One slip-then-stick phase of an evaluated stick-slip cycle."""

    start: FloatArray  # reduced state at its break-away (bit speed 0)
    slip: SlipSegment
    stick_end: FloatArray  # stick part of the state at the next break-away
    stick_propagator: FloatArray


@dataclass
class _StickSlipEvaluation:
    u: FloatArray
    p: float
    phases: list[CyclePhase]

    @property
    def x0(self) -> FloatArray:
        """The section state (the first break-away)."""
        return self.phases[0].start


class StickSlipProblem:
    """Shooting for stick-slip cycles on the break-away section (continuation problem).

    A cycle has ``stick_phases`` phases ``i = 1..s``, each a forward slip from break-away
    until the bit stops, then a stick until the reaction reaches break-away again.
    ``u = (z, T_slip_1, T_stick_1, ..., T_slip_s, T_stick_s)``: ``z`` is the reduced state at
    the first break-away without the bit speed (which is 0); ``p`` the swept command
    (``path`` a :class:`CommandPath`, or a :class:`SpeedPath` for a speed-driven string).
    Equations: the bit stops at the end of every slip phase, the reaction reaches
    break-away at the end of every stick phase but the last, the last returns to ``z``, and
    ``z`` lies on the section. With one stick phase ``u = (z, T1, T2)``.

    Events: GR-SL, a stick phase shrinks to zero (with one stick phase the cycle becomes a
    torsional oscillation; with more, it loses that stick phase); BEB, the mean bit speed
    reaches 0; GR, the bit speed grazes 0 inside a slip phase (a new stick phase begins); BA,
    the reaction reaches break-away inside a stick phase.
    """

    spectrum_kind: SpectrumKind = "multipliers"
    events: Sequence[MonitorEvent] = (
        MonitorEvent("GR-SL", "stick_time", 0.0, terminal=True),
        MonitorEvent("BEB", "measure", 0.0, terminal=True),
        MonitorEvent("GR", "slip_dip", 0.0, terminal=True),
        MonitorEvent("BA", "stick_overshoot", 0.0, terminal=True),
    )

    def __init__(
        self,
        system: DrillString,
        path: OrbitPath,
        options: OrbitOptions | None = None,
        stick_phases: int = 1,
    ):
        check_path(system, path)
        if isinstance(stick_phases, bool) or not isinstance(stick_phases, int) or stick_phases < 1:
            raise ParameterError(f"stick_phases must be an integer >= 1, got {stick_phases!r}")
        self.system = system
        self.path = path
        self.options = options or OrbitOptions()
        self.stick_phases = stick_phases
        self.step = orbit_step(system, self.options.max_step)
        self.stick = stick_flow(system)
        self.layout = system.layout
        self.m = self.layout.reduced_size
        self.k = self.layout.stick_size  # u[k + 2 i] is a slip time, u[k + 2 i + 1] a stick time
        self.reaction_gradient = system.reaction_gradient()  # of tau_r (eq. (4))
        self._last: _StickSlipEvaluation | None = None

    @property
    def param_name(self) -> str:
        """The swept command."""
        return self.path.vary

    def section_state(self, u: FloatArray) -> FloatArray:
        """Reduced state at break-away: ``z`` with a zero bit speed."""
        return self.layout.with_bit_speed(u[: self.k])

    def durations(self, u: FloatArray) -> FloatArray:
        """``(T_slip_1, T_stick_1, ..., T_slip_s, T_stick_s)`` of ``u``."""
        return np.asarray(u[self.k :], dtype=np.float64)

    def _evaluate(self, u: FloatArray, p: float) -> _StickSlipEvaluation:
        last = self._last
        if last is not None and last.p == p and np.array_equal(last.u, u):
            return last
        point = self.path.point(p)
        command = stick_command(point)
        start = self.section_state(u)
        phases = []
        for slip_time, stick_time in self.durations(u).reshape(-1, 2):
            slip = slip_segment(
                self.system, start, float(slip_time), point, self.path.param_code, self.step
            )
            stop = self.layout.stick_part(slip.end)
            self.stick.check_drive(stop, float(stick_time), command)
            stick_end, propagator = self.stick.flow(stop, float(stick_time), command)
            phases.append(CyclePhase(start, slip, stick_end, propagator))
            start = self.layout.with_bit_speed(stick_end)
        evaluation = _StickSlipEvaluation(u.copy(), p, phases)
        self._last = evaluation
        return evaluation

    def phases(self, u: FloatArray, p: float) -> list[CyclePhase]:
        """The slip-then-stick phases of the cycle ``(u, p)``, from the section on."""
        return self._evaluate(u, p).phases

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        """Residual ``[w_b at every stop, tau_r - mu_sb eps at every break-away but the last,
        z(period) - z, tau_r(z) - mu_sb eps]`` and its Jacobian."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        layout, k, size = self.layout, self.k, u.size
        bit, keep = layout.bit_speed, layout.stick_indices
        mu_s = self.system.params.mu_sb
        swept_eps = self.path.vary == "eps"
        durations = self.durations(u)
        # derivatives of the current phase's start state by (u, p); the bit speed stays 0
        d_start = np.zeros((self.m, size))
        d_start[keep, :k] = np.eye(k)
        dp_start = np.zeros(self.m)
        stop_rows: list[tuple[float, FloatArray, float]] = []
        break_rows: list[tuple[float, FloatArray, float]] = []
        d_stick, dp_stick = np.zeros((k, size)), np.zeros(k)
        for i, phase in enumerate(e.phases):
            d_end = phase.slip.sensitivity @ d_start
            d_end[:, k + 2 * i] += slip_field(self.system, phase.slip.end, point)
            dp_end = phase.slip.sensitivity @ dp_start + phase.slip.param_sensitivity
            stop_rows.append((float(phase.slip.end[bit]), d_end[bit], float(dp_end[bit])))
            end_field = stick_field(self.system, layout.with_bit_speed(phase.stick_end), point)
            d_stick = phase.stick_propagator @ d_end[keep]
            d_stick[:, k + 2 * i + 1] += layout.stick_part(end_field)
            dp_stick = phase.stick_propagator @ dp_end[keep]
            if not swept_eps:  # the drive's command acts in stick too
                dp_stick += self.stick.command_sensitivity(float(durations[2 * i + 1]))
            if i + 1 < len(e.phases):
                row = self.stick.reaction_row
                break_rows.append((
                    float(row @ phase.stick_end) - mu_s * point.eps, row @ d_stick,
                    float(row @ dp_stick) - (mu_s if swept_eps else 0.0),
                ))
                d_start = np.zeros((self.m, size))
                d_start[keep] = d_stick
                dp_start = np.zeros(self.m)
                dp_start[keep] = dp_stick
        section = np.zeros(size)
        section[:k] = self.reaction_gradient[keep]
        closing = d_stick.copy()
        closing[:, :k] -= np.eye(k)
        residual = np.concatenate([
            [r for r, _, _ in stop_rows], [r for r, _, _ in break_rows],
            e.phases[-1].stick_end - u[:k],
            [float(self.reaction_gradient @ e.x0) - mu_s * point.eps],
        ])
        jac = np.vstack([
            *[row for _, row, _ in stop_rows], *[row for _, row, _ in break_rows], closing,
            section,
        ])
        dparam = np.concatenate([
            [d for _, _, d in stop_rows], [d for _, _, d in break_rows], dp_stick,
            [-mu_s if swept_eps else 0.0],
        ])
        return Linearisation(residual, jac, dparam)

    def monodromy(self, u: FloatArray, p: float) -> FloatArray:
        """Monodromy at the first break-away: the product over the phases of
        ``S_ba Phi_stick S_stop Phi_slip`` (saltation matrices at every switch)."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        m, b = self.m, self.layout.bit_speed
        keep = self.layout.stick_indices
        bit = np.zeros(m)
        bit[b] = 1.0
        reset = np.eye(m)
        reset[b, b] = 0.0  # w_b := 0 when the bit sticks
        monodromy = np.eye(m)
        for i, phase in enumerate(e.phases):
            stop_state = reset @ phase.slip.end  # on the switching surface w_b = 0
            stop = saltation_matrix(
                slip_field(self.system, stop_state, point),
                stick_field(self.system, stop_state, point), bit, reset,
            )
            stick = np.eye(m)
            stick[np.ix_(keep, keep)] = phase.stick_propagator
            after = e.x0 if i + 1 == len(e.phases) else e.phases[i + 1].start
            breakaway = saltation_matrix(
                stick_field(self.system, after, point), slip_field(self.system, after, point),
                -self.reaction_gradient, np.eye(m),
            )
            monodromy = breakaway @ stick @ stop @ phase.slip.sensitivity @ monodromy
        return monodromy

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        """Multipliers, eq. (9) measure and the admissibility of the segment sequence."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        multipliers = section_multipliers(
            self.monodromy(u, p), slip_field(self.system, e.x0, point),
            -self.reaction_gradient, 2,
        )
        durations = self.durations(u)
        slip_times, stick_times = durations[0::2], durations[1::2]
        break_away = self.system.params.mu_sb * point.eps
        reasons = []
        overshoot = -math.inf
        for i, phase in enumerate(e.phases):
            where = "" if len(e.phases) == 1 else f" {i + 1}"
            stick_time = float(stick_times[i])
            stop_state = self.layout.stick_part(phase.slip.end)
            highest, lowest = self.stick.reaction_extremes(
                stop_state, stick_time, stick_command(point), self.options.stick_samples
            )
            overshoot = max(overshoot, highest - break_away)
            stop_reaction = float(self.stick.reaction_row @ stop_state)
            if stick_time < 0.0:
                reasons.append(
                    f"negative stick time{where} {stick_time:.3g} (virtual orbit past grazing)"
                )
            if phase.slip.interior_minimum <= 0.0:
                reasons.append(f"the bit speed touches 0 inside the slip phase{where}")
            if stick_time > 0.0 and stop_reaction >= break_away:
                reasons.append(
                    f"the bit does not stick at the stop{where} (reaction above break-away)"
                )
            if highest >= break_away:
                reasons.append(f"the reaction reaches break-away inside the stick phase{where}")
            if min(lowest, stop_reaction) <= -break_away:
                reasons.append(
                    f"the reaction reaches backward break-away during the stick phase{where}"
                )
        period = float(np.sum(durations))
        monitors = {
            "measure": sum(phase.slip.angle for phase in e.phases) / period,
            "period": period,
            "slip_time": float(np.sum(slip_times)),
            "shortest_slip": float(np.min(slip_times)),
            "stick_time": float(np.min(stick_times)),
            "slip_dip": min(phase.slip.interior_minimum for phase in e.phases),
            "stick_overshoot": overshoot,
            "max_multiplier": float(np.max(np.abs(multipliers))),
            "stick_phases": float(self.stick_phases),
        }
        return PointAnalysis(multipliers, monitors, not reasons, "; ".join(reasons))

    def orbit(self, u: FloatArray, p: float) -> PeriodicOrbit:
        """The converged solution ``(u, p)`` as a segment record."""
        e = self._evaluate(u, p)
        point = self.path.point(p)
        analysis = self.analyse(u, p, self.linearise(u, p))
        segments = []
        for phase, (slip_time, stick_time) in zip(
            e.phases, self.durations(u).reshape(-1, 2), strict=True
        ):
            stuck = self.layout.with_bit_speed(self.layout.stick_part(phase.slip.end))
            segments += [
                OrbitSegment(Mode.SLIP_FORWARD, float(slip_time), phase.start.copy(),
                             EventKind.STOP),
                OrbitSegment(Mode.STICK, float(stick_time), stuck, EventKind.BREAKAWAY_FORWARD),
            ]
        return PeriodicOrbit(
            "stick_slip", point, tuple(segments), self.monodromy(u, p), analysis.spectrum,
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
