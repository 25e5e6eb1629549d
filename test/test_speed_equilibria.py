"""Equilibria of the string under the top drive's speed loop (model.speed_equilibria).

Truths used: the steady state of a loop with integral action, the eigenvalues of the
closed-loop Jacobian on both sides of the closed-form Hopf curve, the growth or decay of a
small perturbation in simulation, and the break-away inequality of eq. (8) for a stuck bit
held by a saturated motor.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.model import (
    CONTROLLERS,
    DrillString,
    HybridState,
    Mode,
    ParameterError,
    Rig,
    SpeedPoint,
    Stepper,
    TopDrive,
    held_equilibria,
    held_rotation,
    held_sticking,
    initial_state,
    load_rig,
)
from drillstring_twin.model.speed_equilibria import hopf_wob, motor_limit_wob
from drillstring_twin.model.stability import hopf_friction_slope

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def land() -> Rig:
    return load_rig(RIGS / "land_3000m.yaml")


def string(rig: Rig, controller: str, max_torque_nm: float | None = None) -> DrillString:
    top = rig.design_top_drive(controller)  # type: ignore[arg-type]
    if max_torque_nm is not None:
        top = TopDrive(top.controller, top.gains, max_torque_nm, top.speed_ramp_rad_s2)
    return DrillString(rig.model_parameters(), top.speed_loop(rig.si_scale()))


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_hopf_curve_separates_stable_from_unstable_rotation(land: Rig, controller: str) -> None:
    system = string(land, controller)
    setpoint = land.si_scale().speed_from_si(30.0 * RPM)
    eps_h = hopf_wob(system, setpoint)
    below = held_rotation(system, SpeedPoint(setpoint, 0.99 * eps_h))
    above = held_rotation(system, SpeedPoint(setpoint, 1.01 * eps_h))
    assert below.stable and not above.stable
    # a complex pair crosses there: the rotation's Hopf point, q_H of the closed loop
    at = held_rotation(system, SpeedPoint(setpoint, eps_h))
    crossing = at.eigenvalues[np.argmax(at.eigenvalues.real)]
    assert abs(crossing.real) < 1e-8 and abs(crossing.imag) > 1e-3


def test_softer_tops_move_the_hopf_point(land: Rig) -> None:
    slopes = {c: hopf_friction_slope(string(land, c)) for c in CONTROLLERS}
    torque = hopf_friction_slope(DrillString(land.model_parameters()))
    assert slopes["stiff_pi"] < torque < slopes["soft_torque"] < slopes["z_torque"]


@pytest.mark.parametrize(("factor", "grows"), [(0.6, False), (1.25, True)])
def test_a_small_perturbation_decays_below_and_grows_above_hopf(
    land: Rig, factor: float, grows: bool
) -> None:
    system = string(land, "stiff_pi")
    scale = land.si_scale()
    setpoint = scale.speed_from_si(30.0 * RPM)
    point = SpeedPoint(setpoint, factor * hopf_wob(system, setpoint))
    held = held_rotation(system, point).state
    y = held.y.copy()
    y[system.layout.bit_speed] *= 1.0 + 1e-4
    stepper = Stepper(system, HybridState(y, Mode.SLIP_FORWARD))
    deviations = []
    for _ in range(4):
        stepper.advance(scale.time_from_si(30.0), point)
        deviations.append(abs(float(system.bit_speed(stepper.state.y)) - setpoint))
    if grows:
        assert deviations[-1] > 10.0 * deviations[0]
    else:
        assert deviations[-1] < 0.1 * deviations[0]


def test_the_motor_limit_bounds_the_held_rotation(land: Rig) -> None:
    system = string(land, "soft_torque", max_torque_nm=20e3)
    setpoint = land.si_scale().speed_from_si(60.0 * RPM)
    limit = motor_limit_wob(system, setpoint)
    held = held_rotation(system, SpeedPoint(setpoint, 0.999 * limit))
    assert system.motor_torque(held.state.y) == pytest.approx(
        0.999 * system.loop.max_torque, rel=2e-3
    )  # type: ignore[union-attr]
    with pytest.raises(ParameterError, match="above its limit"):
        held_rotation(system, SpeedPoint(setpoint, 1.001 * limit))
    assert [e.kind for e in held_equilibria(system, SpeedPoint(setpoint, 1.001 * limit))] == [
        "sticking"
    ]


def test_a_saturated_motor_holds_a_stuck_bit_below_break_away(land: Rig) -> None:
    limit_nm = 20e3
    system = string(land, "stiff_pi", max_torque_nm=limit_nm)
    scale = land.si_scale()
    setpoint = scale.speed_from_si(60.0 * RPM)
    break_away = system.params.mu_sb  # per unit eps
    limit = scale.torque_from_si(limit_nm)
    assert held_sticking(system, SpeedPoint(setpoint, 0.99 * limit / break_away)) is None
    point = SpeedPoint(setpoint, 1.01 * limit / break_away)
    stuck = held_sticking(system, point)
    assert stuck is not None and stuck.stable
    assert system.motor_saturated(stuck.state.y)
    assert system.reaction_torque(stuck.state.y) == pytest.approx(limit, rel=1e-12)
    stepper = Stepper(system, stuck.state)
    assert stepper.advance(scale.time_from_si(60.0), point) == []  # no break-away
    assert stepper.state.mode == Mode.STICK
    assert np.allclose(
        stepper.state.y[system.layout.reduced_slice],
        stuck.state.y[system.layout.reduced_slice],
        rtol=1e-9,
        atol=1e-12,
    )
    assert initial_state(system, point, "sticking").y.tolist() == stuck.state.y.tolist()


def test_the_default_motor_breaks_any_ordinary_bit_away(land: Rig) -> None:
    system = string(land, "z_torque")
    point = SpeedPoint(
        land.si_scale().speed_from_si(60.0 * RPM), land.si_scale().wob_from_si(100e3)
    )
    assert held_sticking(system, point) is None  # 60 kN m > mu_sb * 100 kN * R_b
    assert [e.kind for e in held_equilibria(system, point)] == ["rotation"]
    rest = held_sticking(system, SpeedPoint(0.0, point.eps))
    assert rest is not None and np.all(rest.state.y == 0.0)
    with pytest.raises(ParameterError, match="no sticking equilibrium at the setpoint"):
        initial_state(system, point, "sticking")
