"""Stick-slip orbits of the closed loop: a string driven by the top drive's speed loop.

The case: config/rigs/land_3000m.yaml with stiff_pi at 50 rpm and 50 kN WOB, where the
string sticks and slips from rest (bit 0-118 rpm, period about 5.3 s). Truths used: finite
differences of the event-located flow map of the simulator (kernel.advance, an independent
integration), the simulated stick-slip period, and the one-period map of direct simulation.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.continuation import ContinuationOptions, Natural, continuation
from drillstring_twin.analysis.periodic import (
    CommandPath,
    LoopStickFlow,
    MotorSaturationError,
    PeriodicOrbit,
    Seed,
    SpeedPath,
    StickSlipProblem,
    TorsionalProblem,
    held_hopf_seed,
    orbit_continuation_options,
    simulation_seed,
    slip_segment,
    stick_flow,
    stick_slip_branch,
)
from drillstring_twin.analysis.periodic.segments import kernel_state
from drillstring_twin.model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    ParameterError,
    Rig,
    SpeedPoint,
    Stepper,
    TopDrive,
    initial_state,
    load_rig,
    simulate,
)
from drillstring_twin.model import variational as var
from drillstring_twin.model.speed_equilibria import hopf_wob

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def rig() -> Rig:
    return load_rig(RIGS / "land_3000m.yaml")


def _string(rig: Rig, max_torque_nm: float | None = None) -> DrillString:
    top = rig.design_top_drive("stiff_pi")
    if max_torque_nm is not None:
        top = TopDrive(top.controller, top.gains, max_torque_nm, top.speed_ramp_rad_s2)
    return DrillString(rig.model_parameters(), top.speed_loop(rig.si_scale()))


@pytest.fixture(scope="module")
def system(rig: Rig) -> DrillString:
    return _string(rig)


@pytest.fixture(scope="module")
def point(rig: Rig) -> SpeedPoint:
    scale = rig.si_scale()
    return SpeedPoint(scale.speed_from_si(50.0 * RPM), scale.wob_from_si(50e3))


@pytest.fixture(scope="module")
def path(point: SpeedPoint) -> SpeedPath:
    return SpeedPath("eps", point.setpoint)


@pytest.fixture(scope="module")
def orbit_solution(system: DrillString, path: SpeedPath, point: SpeedPoint) -> np.ndarray:
    """The stick-slip orbit at ``point``, seeded by simulation and corrected by Newton:
    the unknowns ``u`` with the WOB appended."""
    seed = simulation_seed(system, path, point.eps)
    assert seed is not None
    problem = StickSlipProblem(system, path)
    assert np.max(np.abs(problem.linearise(seed.u, seed.p).residual)) < 1e-6
    corrected = continuation(problem, seed.u, seed.p, Natural(), ContinuationOptions(max_steps=1))
    solution = corrected.points[0]
    assert solution.param == point.eps
    return np.append(solution.state, solution.param)


@pytest.fixture(scope="module")
def orbit(system: DrillString, path: SpeedPath, orbit_solution: np.ndarray) -> PeriodicOrbit:
    return StickSlipProblem(system, path).orbit(orbit_solution[:-1], float(orbit_solution[-1]))


@pytest.fixture(scope="module")
def slipping(system: DrillString, point: SpeedPoint) -> np.ndarray:
    """A reduced state of the settled stick-slip cycle, the bit slipping fast."""
    stepper = Stepper(system, initial_state(system, point, "rest"))
    stepper.advance(40.0, point)
    while stepper.state.mode != Mode.SLIP_FORWARD or float(system.bit_speed(stepper.state.y)) < 5:
        stepper.advance(0.01, point)
    return system.reduced(stepper.state.y).copy()


def _slip_map(
    system: DrillString, x0: np.ndarray, duration: float, point: SpeedPoint
) -> np.ndarray:
    """The simulator's flow over ``duration`` from the slipping reduced state ``x0``."""
    stepper = Stepper(system, HybridState(kernel_state(system, x0, point), Mode.SLIP_FORWARD))
    assert stepper.advance(duration, point) == []  # a slip segment: no event
    return system.reduced(stepper.state.y).copy()


def _difference_jacobian(
    system: DrillString, x0: np.ndarray, duration: float, point: SpeedPoint
) -> np.ndarray:
    m = x0.size
    matrix = np.zeros((m, m))
    for j in range(m):
        step = np.zeros(m)
        step[j] = 1e-6 * max(1.0, abs(x0[j]))
        plus = _slip_map(system, x0 + step, duration, point)
        minus = _slip_map(system, x0 - step, duration, point)
        matrix[:, j] = (plus - minus) / (2.0 * step[j])
    return matrix


@pytest.mark.parametrize("integral_kick", [0.0, 10.0])
def test_slip_sensitivities_match_finite_differences(
    system: DrillString, point: SpeedPoint, slipping: np.ndarray, integral_kick: float
) -> None:
    """State, setpoint and WOB sensitivities of a slip segment under the speed loop; with
    the integral kicked, the motor starts at its upper limit, leaves it and ends at 0, so
    both Jacobians of the loop (saturated and not) are in the compared flow map."""
    layout = system.layout
    x0 = slipping.copy()
    x0[layout.loop] += integral_kick
    duration = 0.1
    if integral_kick:
        assert system.motor_saturated(kernel_state(system, x0, point))
        end = _slip_map(system, x0, duration, point)
        assert system.motor_torque(kernel_state(system, end, point)) == 0.0
    segment = slip_segment(system, x0, duration, point, var.PARAM_SETPOINT, 2e-3)
    assert np.max(np.abs(segment.end - _slip_map(system, x0, duration, point))) < 1e-12
    numeric = _difference_jacobian(system, x0, duration, point)
    scale = np.max(np.abs(segment.sensitivity))
    assert np.max(np.abs(segment.sensitivity - numeric)) <= 1e-7 * scale
    delta = 1e-5
    for code, shifted in (
        (var.PARAM_SETPOINT, lambda d: SpeedPoint(point.setpoint + d, point.eps)),
        (var.PARAM_EPS, lambda d: SpeedPoint(point.setpoint, point.eps + d)),
    ):
        exact = slip_segment(system, x0, duration, point, code, 2e-3).param_sensitivity
        numeric_param = (
            _slip_map(system, x0, duration, shifted(delta))
            - _slip_map(system, x0, duration, shifted(-delta))
        ) / (2.0 * delta)
        assert np.max(np.abs(exact)) > 0.1  # the command moves the state
        assert np.max(np.abs(exact - numeric_param)) <= 1e-7 * np.max(np.abs(exact))


def test_slip_segment_refuses_a_command_of_the_other_drive(
    system: DrillString, point: SpeedPoint, slipping: np.ndarray
) -> None:
    with pytest.raises(ValueError, match="speed-driven"):
        slip_segment(system, slipping, 0.1, point, var.PARAM_UPS, 2e-3)


# -- stick segments with the loop ----------------------------------------------------------
@pytest.fixture(scope="module")
def stuck(system: DrillString, point: SpeedPoint) -> np.ndarray:
    """A stick state of the settled cycle just after the bit stopped."""
    stepper = Stepper(system, initial_state(system, point, "rest"))
    stepper.advance(40.0, point)
    while stepper.state.mode != Mode.STICK:
        stepper.advance(0.001, point)
    return system.layout.stick_part(system.reduced(stepper.state.y))


def _stick_map(
    system: DrillString, z: np.ndarray, duration: float, point: SpeedPoint
) -> np.ndarray:
    """The simulator's stick flow over ``duration`` from the stick state ``z``."""
    layout = system.layout
    y = kernel_state(system, layout.with_bit_speed(z), point)
    stepper = Stepper(system, HybridState(y, Mode.STICK))
    assert stepper.advance(duration, point) == []  # the bit stays stuck
    return layout.stick_part(system.reduced(stepper.state.y))


def test_loop_stick_flow_matches_the_simulator(
    system: DrillString, point: SpeedPoint, stuck: np.ndarray
) -> None:
    flow = stick_flow(system)
    assert isinstance(flow, LoopStickFlow)
    wait = flow.break_away_time(stuck, point.setpoint, system.params.mu_sb * point.eps)
    assert wait is not None and wait > 0.1
    stepper = Stepper(system, HybridState(
        kernel_state(system, system.layout.with_bit_speed(stuck), point), Mode.STICK))
    events = stepper.advance(1.5 * wait, point)
    assert events[0].kind == EventKind.BREAKAWAY_FORWARD
    assert events[0].time == pytest.approx(wait, rel=1e-9)
    flow.check_drive(stuck, wait, point.setpoint)  # the motor follows its demand
    duration = 0.5 * wait
    end, propagator = flow.flow(stuck, duration, point.setpoint)
    assert np.max(np.abs(end - _stick_map(system, stuck, duration, point))) < 1e-9
    k = stuck.size
    numeric = np.zeros((k, k))
    for j in range(k):
        step = np.zeros(k)
        step[j] = 1e-6 * max(1.0, abs(stuck[j]))
        numeric[:, j] = (
            _stick_map(system, stuck + step, duration, point)
            - _stick_map(system, stuck - step, duration, point)
        ) / (2.0 * step[j])
    assert np.max(np.abs(propagator - numeric)) <= 1e-7 * np.max(np.abs(propagator))
    delta = 1e-5
    numeric_setpoint = (
        _stick_map(system, stuck, duration, SpeedPoint(point.setpoint + delta, point.eps))
        - _stick_map(system, stuck, duration, SpeedPoint(point.setpoint - delta, point.eps))
    ) / (2.0 * delta)
    exact = flow.command_sensitivity(duration)
    assert np.max(np.abs(exact - numeric_setpoint)) <= 1e-7 * np.max(np.abs(exact))


def test_a_motor_saturating_in_stick_is_refused_by_name(
    rig: Rig, system: DrillString, path: SpeedPath, point: SpeedPoint, stuck: np.ndarray,
    orbit_solution: np.ndarray,
) -> None:
    flow = stick_flow(system)
    assert isinstance(flow, LoopStickFlow)
    wound = stuck.copy()
    wound[system.layout.loop - 1] += 6.0  # the error integral: the demand passes the limit
    with pytest.raises(MotorSaturationError, match="saturates inside the stick phase"):
        flow.check_drive(wound, 0.3, point.setpoint)
    # the orbit's own stick phase under a motor limited below its peak demand there
    u, eps = orbit_solution[:-1], float(orbit_solution[-1])
    problem = StickSlipProblem(system, path)
    stop = problem.layout.stick_part(problem.orbit(u, eps).segments[1].start)
    peak = float(np.max(flow.demand(stop, np.linspace(0.0, float(u[-1]), 200), point.setpoint)))
    weaker = _string(rig, 0.9 * rig.si_scale().torque_to_si(peak))
    with pytest.raises(MotorSaturationError):
        StickSlipProblem(weaker, path).linearise(u, eps)


# -- shooting the closed loop's stick-slip orbit ------------------------------------------------
def test_orbit_period_equals_the_simulated_stick_slip_period(
    rig: Rig, system: DrillString, point: SpeedPoint, orbit: PeriodicOrbit
) -> None:
    scale = rig.si_scale()
    t_end = scale.time_from_si(300.0)
    run = simulate(system, initial_state(system, point, "rest"), point, t_end, 0.05)
    simulated = run.stick_slip_period(0.6 * t_end)
    assert scale.time_to_si(simulated) == pytest.approx(5.33, abs=0.01)  # the measured fact
    assert orbit.period == pytest.approx(simulated, rel=1e-6)
    speeds = run.bit_speed[run.t >= 0.6 * t_end]
    assert float(np.min(speeds)) == 0.0 and scale.speed_to_si(float(np.max(speeds))) / RPM > 100
    assert orbit.stable


def test_orbit_closes_and_its_measure_is_the_simulated_mean_bit_speed(
    system: DrillString, path: SpeedPath, orbit: PeriodicOrbit, orbit_solution: np.ndarray
) -> None:
    problem = StickSlipProblem(system, path)
    u, eps = orbit_solution[:-1], float(orbit_solution[-1])
    assert np.max(np.abs(problem.linearise(u, eps).residual)) < 1e-9
    assert [s.mode for s in orbit.segments] == [Mode.SLIP_FORWARD, Mode.STICK]
    run = simulate(system, orbit.hybrid_state(system), orbit.point, 3.0 * orbit.period,
                   output_interval=orbit.period / 50.0)
    returned = system.reduced(run.y[-1])
    assert np.max(np.abs(returned - orbit.section_state)) < 1e-8 * np.max(
        np.abs(orbit.section_state))
    assert orbit.measure == pytest.approx(run.mean_bit_speed(), rel=1e-8)


def test_floquet_multipliers_match_the_simulated_one_period_map(
    system: DrillString, path: SpeedPath, orbit: PeriodicOrbit, orbit_solution: np.ndarray
) -> None:
    """Start half-way through the slip phase, so that both mode switches happen inside the
    compared map. The low-pass state of the loop decays within the slip phase (its
    sensitivity underflows), so the maps are compared as ``F Phi = Phi M`` (``Phi`` from the
    section to the start), and the multipliers against the eigenvalues of ``F``."""
    u, eps = orbit_solution[:-1], float(orbit_solution[-1])
    point = orbit.point
    assert isinstance(point, SpeedPoint)
    problem = StickSlipProblem(system, path)
    half = slip_segment(system, orbit.section_state, 0.5 * float(u[-2]), point, path.param_code,
                        2e-3)
    m = half.end.size
    numeric = np.zeros((m, m))
    for j in range(m):
        step = np.zeros(m)
        step[j] = 1e-6 * max(1.0, abs(half.end[j]))
        plus = _one_period(system, half.end + step, orbit.period, point)
        minus = _one_period(system, half.end - step, orbit.period, point)
        numeric[:, j] = (plus - minus) / (2.0 * step[j])
    exact = half.sensitivity @ problem.monodromy(u, eps)
    assert np.max(np.abs(numeric @ half.sensitivity - exact)) <= 1e-7 * np.max(np.abs(exact))
    eigenvalues = np.linalg.eigvals(numeric)
    eigenvalues = eigenvalues[np.argsort(-np.abs(eigenvalues))]
    assert eigenvalues[0] == pytest.approx(1.0, abs=1e-6)  # along the flow
    leading = orbit.multipliers[:5]
    assert np.max(np.abs(eigenvalues[1:6] - leading)) < 1e-6
    # the largest is the loop's high-pass filter, exp(-T / t_hp): Z = 0 leaves it decoupled
    loop = system.loop
    assert loop is not None
    assert abs(leading[0]) == pytest.approx(math.exp(-orbit.period / loop.high_pass_time), rel=1e-9)
    assert 0.1 < abs(leading[1]) < 0.5  # the string's own, stable


def _one_period(
    system: DrillString, x0: np.ndarray, period: float, point: SpeedPoint
) -> np.ndarray:
    stepper = Stepper(system, HybridState(kernel_state(system, x0, point), Mode.SLIP_FORWARD))
    kinds = [event.kind for event in stepper.advance(period, point)]
    assert kinds == [EventKind.STOP, EventKind.BREAKAWAY_FORWARD]
    return system.reduced(stepper.state.y).copy()


def test_paths_must_match_the_drive(system: DrillString, point: SpeedPoint) -> None:
    with pytest.raises(ParameterError, match="SpeedPath"):
        StickSlipProblem(system, CommandPath("eps", 10.0))
    with pytest.raises(ParameterError, match="setpoint"):
        SpeedPath("ups", point.setpoint)  # type: ignore[arg-type]
    assert SpeedPath("setpoint", point.eps).point(2.0) == SpeedPoint(2.0, point.eps)


def test_continuation_in_wob_follows_the_simulated_cycles(
    system: DrillString, path: SpeedPath, orbit_solution: np.ndarray
) -> None:
    """Pseudo-arclength continuation of the orbit towards lower WOB: every point converges,
    and the last one is the cycle that simulation settles on there."""
    u, eps = orbit_solution[:-1], float(orbit_solution[-1])
    direction = np.zeros(u.size + 1)
    direction[-1] = -1.0
    options = orbit_continuation_options((0.5 * eps, 2.0 * eps), max_steps=3, ds=2.0, ds_max=2.0)
    branch, problem = stick_slip_branch(system, path, (0.5 * eps, 2.0 * eps),
                                        Seed(u, eps, direction), options)
    assert len(branch.points) == 4
    last = branch.points[-1]
    assert last.param < eps - 3.0
    orbit = problem.orbit(last.state, last.param)
    assert orbit.stable
    run = simulate(system, orbit.hybrid_state(system), orbit.point, 8.0 * orbit.period, 0.05)
    assert run.stick_slip_period() == pytest.approx(orbit.period, rel=1e-8)
    assert run.stick_slip_period() < 0.995 * StickSlipProblem(system, path).orbit(u, eps).period


def test_torsional_orbit_born_at_the_closed_loop_hopf_point(
    system: DrillString, path: SpeedPath
) -> None:
    """The small torsional orbit near the closed-form Hopf WOB: it closes in simulation, and
    its monodromy (the slip segment's sensitivity) is the simulated one-period map."""
    seed = held_hopf_seed(system, path)
    assert 0.98 * hopf_wob(system, path.fixed) < seed.p < hopf_wob(system, path.fixed)
    orbit = TorsionalProblem(system, path).orbit(seed.u, seed.p)
    point = orbit.point
    assert isinstance(point, SpeedPoint)
    x0 = orbit.section_state
    assert np.max(np.abs(_slip_map(system, x0, orbit.period, point) - x0)) < 1e-9
    numeric = _difference_jacobian(system, x0, orbit.period, point)
    scale = np.max(np.abs(orbit.monodromy))
    assert np.max(np.abs(orbit.monodromy - numeric)) <= 1e-7 * scale
    eigenvalues = np.linalg.eigvals(numeric)
    eigenvalues = eigenvalues[np.argsort(-np.abs(eigenvalues))]
    # subcritical, as for the open loop: the orbit below the Hopf WOB is unstable
    assert abs(orbit.multipliers[0]) > 1.0 and not orbit.stable
    assert orbit.multipliers[0] == pytest.approx(eigenvalues[0], abs=1e-6)
