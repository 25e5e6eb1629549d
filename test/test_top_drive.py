"""The top drive's speed loop (model.top_drive) in the hybrid model: gains, ramp, integral
action, anti-windup, bumpless transfer, energy balance and stick-slip mitigation.

Truths used: the gain formulas of Aarsnes, di Meglio & Shor (2018) written out from the
rig's own tube geometry, the reflection coefficient evaluated on a frequency grid, finite
differences of the vector field, the steady state of a loop with integral action, and the
energy balance with the motor's work.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    Rig,
    SpeedPoint,
    Stepper,
    TopDrive,
    advance_batch,
    change_pipe_count,
    controller_gains,
    held_rotation,
    initial_state,
    load_rig,
    reflection_coefficient,
    simulate,
    state_layout,
)
from drillstring_twin.model.rig import polar_moment
from drillstring_twin.model.top_drive import check_controller, check_drive_mode

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def land() -> Rig:
    return load_rig(RIGS / "land_3000m.yaml")


def speed_string(rig: Rig, controller: str, **gains: float) -> DrillString:
    loop = rig.design_top_drive(controller, gains or None).speed_loop(rig.si_scale())  # type: ignore[arg-type]
    return DrillString(rig.model_parameters(), loop)


def speed_point(rig: Rig, rpm: float, wob_n: float) -> SpeedPoint:
    scale = rig.si_scale()
    return SpeedPoint(scale.speed_from_si(rpm * RPM), scale.wob_from_si(wob_n))


def run_from_rest(
    rig: Rig, controller: str, rpm: float, wob_n: float, seconds: float
) -> tuple[DrillString, object]:
    system = speed_string(rig, controller)
    point = speed_point(rig, rpm, wob_n)
    t_end = rig.si_scale().time_from_si(seconds)
    return system, simulate(system, initial_state(system, point, "rest"), point, t_end, 0.01)


def bit_swing_rpm(rig: Rig, trajectory: object) -> float:
    """Max - min of the bit speed (rpm) over the last 40 % of a run."""
    t, bit = trajectory.t, trajectory.bit_speed  # type: ignore[attr-defined]
    late = bit[t > 0.6 * t[-1]]
    return float(rig.si_scale().speed_to_si(late.max() - late.min()) / RPM)


# -- gains ----------------------------------------------------------------------------------
def test_gains_are_aarsnes_formulas_from_the_rig(land: Rig) -> None:
    tube = land.string.drill_pipe  # type: ignore[union-attr]
    steel = land.string.steel  # type: ignore[union-attr]
    zeta = polar_moment(tube.outer_diameter_m, tube.inner_diameter_m) * math.sqrt(
        steel.shear_modulus_pa * steel.density_kg_m3
    )
    inertia = 2900.0
    f1 = land.first_natural_frequency()
    stiff = land.design_top_drive("stiff_pi").gains
    soft = land.design_top_drive("soft_torque").gains
    z = land.design_top_drive("z_torque").gains
    assert stiff.kp_nms_per_rad == pytest.approx(100.0 * zeta, rel=1e-12)
    assert stiff.ki_nm_per_rad == pytest.approx(5.0 * inertia, rel=1e-12)
    assert stiff.impedance_gain == 0.0
    assert soft.kp_nms_per_rad == pytest.approx(4.0 * zeta, rel=1e-12)
    assert soft.ki_nm_per_rad == pytest.approx((2.0 * math.pi * f1) ** 2 * inertia, rel=1e-12)
    assert soft.impedance_gain == 0.0
    assert (z.kp_nms_per_rad, z.ki_nm_per_rad) == (stiff.kp_nms_per_rad, stiff.ki_nm_per_rad)
    assert z.impedance_gain == pytest.approx(1.0 / zeta, rel=1e-12)
    assert (z.high_pass_s, z.low_pass_s) == (10.0, 1e-3)


@pytest.mark.parametrize("rig_name", ["land_3000m", "paper"])
def test_soft_torque_reflects_least_at_the_first_mode(rig_name: str) -> None:
    rig = load_rig(RIGS / f"{rig_name}.yaml")
    gains = rig.design_top_drive("soft_torque").gains
    f1 = rig.first_natural_frequency()
    grid = np.geomspace(f1 / 20.0, f1 * 20.0, 4001)
    reflection = [
        reflection_coefficient(gains, rig.top_drive_inertia_kg_m2, rig.pipe_impedance, f)
        for f in grid
    ]
    lowest = float(grid[int(np.argmin(reflection))])
    assert lowest == pytest.approx(f1, rel=0.02)
    # a stiff loop reflects almost everything at f1 (|R| -> 1 as Kp >> zeta)
    stiff = rig.design_top_drive("stiff_pi").gains
    assert reflection_coefficient(stiff, rig.top_drive_inertia_kg_m2, rig.pipe_impedance, f1) > 0.9


def test_gain_overrides_are_validated(land: Rig) -> None:
    gains = land.design_top_drive("soft_torque", {"kp_nms_per_rad": 500.0}).gains
    assert gains.kp_nms_per_rad == 500.0
    for overrides, reason in [
        ({"kd": 1.0}, "unknown gains kd"),
        ({"kp_nms_per_rad": -1.0}, "kp_nms_per_rad must be > 0"),
        ({"ki_nm_per_rad": math.nan}, "ki_nm_per_rad must be finite"),
        ({"low_pass_s": 0.0}, "low_pass_s must be > 0"),
        ({"impedance_gain": "high"}, "impedance_gain must be a real number"),
    ]:
        with pytest.raises(ParameterError, match=reason):
            land.design_top_drive("stiff_pi", overrides)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="controller must be one of stiff_pi"):
        controller_gains("pid", 1.0, 1.0, 1.0)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="drive mode must be one of torque, speed"):
        check_drive_mode("rpm")
    assert check_controller("z_torque") == "z_torque"


# -- the loop in the hybrid model -----------------------------------------------------------
def test_speed_layout_adds_the_loop_and_the_setpoint() -> None:
    torque, speed = state_layout(5), state_layout(5, True)
    assert (torque.size, torque.reduced_size, torque.loop, torque.setpoint) == (13, 9, -1, -1)
    assert (speed.bit_speed, speed.loop, speed.reduced_size) == (8, 9, 12)
    assert (speed.bit_angle, speed.setpoint, speed.work, speed.size) == (12, 13, 14, 17)
    assert speed.stick_size == 11 and speed.bit_speed not in speed.stick_indices


@pytest.mark.parametrize("controller", ["stiff_pi", "soft_torque", "z_torque"])
def test_held_rotation_is_an_equilibrium(land: Rig, controller: str) -> None:
    system = speed_string(land, controller)
    point = speed_point(land, 120.0, 50e3)
    rotation = held_rotation(system, point)
    rates = system.vector_field(rotation.state.y, rotation.state.mode, point)
    scale = np.max(np.abs(rotation.state.y[system.layout.reduced_slice]))
    assert np.max(np.abs(rates[system.layout.reduced_slice])) <= 1e-12 * scale
    assert np.all(system.speeds(rotation.state.y) == point.setpoint)


@pytest.mark.parametrize("saturated", [False, True])
def test_closed_loop_jacobian_matches_finite_differences(land: Rig, saturated: bool) -> None:
    system = speed_string(land, "z_torque")
    point = speed_point(land, 80.0, 50e3)
    y = held_rotation(system, point).state.y.copy()
    rng = np.random.default_rng(3)
    reduced = system.layout.reduced_slice
    y[reduced] += 1e-3 * rng.standard_normal(system.layout.reduced_size) * np.abs(y[reduced])
    if saturated:
        y[system.layout.loop] *= 100.0  # a demand far above the motor's limit
    assert system.motor_saturated(y) == saturated
    q = system.friction_slope(float(system.bit_speed(y)), point.eps)
    analytic = system.slip_matrix(q, motor_saturated=saturated)
    numeric = np.empty_like(analytic)
    for j in range(system.layout.reduced_size):
        h = 1e-6 * max(1.0, abs(y[j]))
        up, down = y.copy(), y.copy()
        up[j] += h
        down[j] -= h
        numeric[:, j] = (
            system.vector_field(up, Mode.SLIP_FORWARD, point)[reduced]
            - system.vector_field(down, Mode.SLIP_FORWARD, point)[reduced]
        ) / (2.0 * h)
    assert np.allclose(analytic, numeric, rtol=1e-6, atol=1e-6 * np.max(np.abs(analytic)))


def test_setpoint_ramps_at_its_rate_and_stops_on_target(land: Rig) -> None:
    system = speed_string(land, "stiff_pi")
    assert system.loop is not None
    point = speed_point(land, 60.0, 0.0)
    stepper = Stepper(system, initial_state(system, point, "rest"))
    rate = system.loop.speed_ramp
    arrival = point.setpoint / rate
    stepper.advance(0.5 * arrival, point)
    assert system.setpoint(stepper.state.y) == pytest.approx(0.5 * point.setpoint, rel=1e-12)
    stepper.advance(arrival, point)  # passes the arrival inside the interval
    assert system.setpoint(stepper.state.y) == point.setpoint
    lower = SpeedPoint(0.25 * point.setpoint, 0.0)
    stepper.advance(0.5 * arrival, lower)
    assert system.setpoint(stepper.state.y) == pytest.approx(0.5 * point.setpoint, rel=1e-12)
    # in SI: 60 rpm at 2 rad/s^2 takes 3.14 s
    assert land.si_scale().time_to_si(arrival) == pytest.approx(60.0 * RPM / 2.0, rel=1e-12)


def test_integral_action_holds_every_disk_at_the_setpoint(land: Rig) -> None:
    system, run = run_from_rest(land, "soft_torque", 120.0, 50e3, 300.0)
    setpoint = speed_point(land, 120.0, 50e3).setpoint
    final = run.final.y  # type: ignore[attr-defined]
    assert run.final.mode == Mode.SLIP_FORWARD  # type: ignore[attr-defined]
    assert np.max(np.abs(system.speeds(final) / setpoint - 1.0)) < 1e-6


def test_energy_balance_closes_with_the_motor_work(land: Rig) -> None:
    system, run = run_from_rest(land, "stiff_pi", 50.0, 50e3, 120.0)
    assert sum(1 for e in run.events if e.kind.name == "STOP") >= 3  # type: ignore[attr-defined]
    y = run.y  # type: ignore[attr-defined]
    stored = np.array([system.stored_energy(row) for row in y])
    drive, viscous, friction = (y[:, system.layout.work + i] for i in range(3))
    residual = stored - stored[0] - (drive - viscous - friction)
    assert np.max(np.abs(residual)) < 1e-8 * drive[-1]
    # the drive work is the motor's: the integral of tau_m w_TD over the samples
    power = run.motor_torque() * system.speeds(y)[:, 0]  # type: ignore[attr-defined]
    t = run.t  # type: ignore[attr-defined]
    by_samples = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    assert by_samples == pytest.approx(drive[-1], rel=1e-3)


def test_soft_and_z_torque_cure_the_stick_slip_of_a_stiff_loop(land: Rig) -> None:
    swings = {
        controller: bit_swing_rpm(land, run_from_rest(land, controller, 50.0, 50e3, 300.0)[1])
        for controller in ("stiff_pi", "soft_torque", "z_torque")
    }
    assert swings["stiff_pi"] > 100.0  # the bit stops and overshoots to about twice 50 rpm
    assert swings["soft_torque"] < 5.0
    assert swings["z_torque"] < 5.0


def test_motor_torque_saturates_without_winding_up(land: Rig) -> None:
    scale = land.si_scale()
    limit_nm = 8e3
    designed = land.design_top_drive("stiff_pi")
    loop = TopDrive("stiff_pi", designed.gains, limit_nm, 2.0).speed_loop(scale)
    system = DrillString(land.model_parameters(), loop)
    point = speed_point(land, 100.0, 120e3)  # bit friction above 8 kN m: the motor saturates
    run = simulate(
        system, initial_state(system, point, "rest"), point, scale.time_from_si(60.0), 0.01
    )
    torque = scale.torque_to_si(run.motor_torque())
    assert torque.min() >= 0.0 and torque.max() == pytest.approx(limit_nm, rel=1e-12)
    assert system.motor_saturated(run.final.y)
    # back-calculation: Ki * integral stays near the limit, while the plain integral of the
    # error (what a loop without anti-windup would hold) runs far beyond it
    layout = system.layout
    tracked = run.y[:, layout.loop] * loop.ki
    error = run.y[:, layout.setpoint] - run.y[:, layout.speeds]
    plain = loop.ki * np.concatenate(
        [[0.0], np.cumsum(0.5 * (error[1:] + error[:-1]) * np.diff(run.t))]
    )
    assert tracked.max() < 1.05 * loop.max_torque
    assert plain[-1] > 5.0 * loop.max_torque


def test_switching_controllers_is_bumpless(land: Rig) -> None:
    stiff, run = run_from_rest(land, "stiff_pi", 50.0, 50e3, 60.0)
    state = run.final  # type: ignore[attr-defined]
    soft_loop = land.design_top_drive("soft_torque").speed_loop(land.si_scale())
    soft, y = stiff.switch_loop(state.y, soft_loop)
    assert soft.loop == soft_loop
    assert soft.motor_torque(y) == pytest.approx(stiff.motor_torque(state.y), rel=1e-12)
    stepper = Stepper(soft, HybridState(y, state.mode, state.time))
    stepper.advance(1e-3, speed_point(land, 50.0, 50e3))
    assert soft.motor_torque(stepper.state.y) == pytest.approx(
        stiff.motor_torque(state.y), rel=1e-2
    )


def test_commands_must_fit_the_drive(land: Rig) -> None:
    system = speed_string(land, "stiff_pi")
    point = speed_point(land, 50.0, 50e3)
    stepper = Stepper(system, initial_state(system, point, "rest"))
    with pytest.raises(ParameterError, match="speed-driven string takes SpeedPoint"):
        stepper.advance(0.1, OperatingPoint(10.0, 10.0))
    torque_system = DrillString(land.model_parameters())
    with pytest.raises(ParameterError, match="torque-driven string takes OperatingPoint"):
        initial_state(torque_system, point, "rest")
    with pytest.raises(ParameterError, match="setpoint must be >= 0"):
        SpeedPoint(-1.0, 1.0)
    with pytest.raises(ParameterError, match="no sticking equilibrium"):
        initial_state(system, point, "sticking")
    with pytest.raises(ParameterError, match="exists only for a speed-driven string"):
        torque_system.motor_torque(np.zeros(torque_system.state_size))


def test_a_batch_needs_the_setpoint_reached(land: Rig) -> None:
    system = speed_string(land, "z_torque")
    point = speed_point(land, 80.0, 50e3)
    held = held_rotation(system, point).state
    batch = advance_batch(system, np.array([held.y, held.y]), np.array([1, 1]), point, 1.0)
    one = Stepper(system, held)
    one.advance(1.0, point)
    assert np.array_equal(batch.y[0], one.state.y)
    with pytest.raises(ParameterError, match="must hold the setpoint"):
        advance_batch(
            system, np.array([held.y]), np.array([1]), SpeedPoint(0.5 * point.setpoint, 1.0), 1.0
        )


def test_a_pipe_change_keeps_the_loop_and_the_setpoint(land: Rig) -> None:
    system, run = run_from_rest(land, "z_torque", 50.0, 50e3, 10.0)
    state = run.final  # type: ignore[attr-defined]
    longer = DrillString(system.params.with_pipes(22), system.loop)
    moved = change_pipe_count(system, state, longer)
    assert np.array_equal(moved.y[longer.layout.loop_slice], state.y[system.layout.loop_slice])
    assert longer.setpoint(moved.y) == system.setpoint(state.y)
    assert change_pipe_count(longer, moved, system).y.tolist() == state.y.tolist()
    with pytest.raises(ValueError, match="speed-driven state cannot become torque-driven"):
        change_pipe_count(system, state, DrillString(system.params))


def test_the_reaction_gradient_spans_the_reduced_state(land: Rig) -> None:
    system = speed_string(land, "z_torque")
    point = speed_point(land, 80.0, 50e3)
    y = held_rotation(system, point).state.y.copy()
    gradient = system.reaction_gradient()
    assert gradient.shape == (system.layout.reduced_size,)
    assert np.all(gradient[system.layout.loop_slice] == 0.0)
    dx = 1e-3 * np.arange(1.0, system.layout.reduced_size + 1.0)
    moved = y.copy()
    moved[system.layout.reduced_slice] += dx
    change = system.reaction_torque(moved) - system.reaction_torque(y)
    assert change == pytest.approx(float(gradient @ dx), rel=1e-12)
