"""The model state from published angles and speeds (model.measurement.measured_state).

Truths: the published angles are ``system.angles(y)`` (the bit angle plus the twists
below each disk) and the speeds ``system.speeds(y)``, so the state they give back has the
same twists, speeds and bit angle, and the mode the bit speed implies (stuck exactly at 0).
A speed loop's integral is estimated so that ``tau_m = Kp e + Ki int e`` is the motor torque
passed in; at a held rotation the filters are at rest, so the whole state comes back.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drillstring_twin.analysis.lookahead import PredictionSettings, certificates, predict
from drillstring_twin.model import (
    CONTROLLERS,
    DrillString,
    Mode,
    ParameterError,
    SIScale,
    SpeedPoint,
    drill_string,
    held_rotation,
    held_sticking,
    kernel,
    load_rig,
    measured_state,
    override_rig,
)
from drillstring_twin.resources import config_file

PIPES = (1, 2, 5, 10)
SETPOINT = SIScale().speed_from_si(2.0 * math.pi)  # 60 rpm
HELD = SpeedPoint(SETPOINT, 4000.0)  # paper rig, 1 pipe: held rotation and held sticking
ROUND_TRIP = settings(max_examples=60, deadline=None)


@cache
def torque_string(n: int) -> DrillString:
    return drill_string(n)


@cache
def speed_string(n: int, controller: str) -> DrillString:
    rig = override_rig(load_rig(config_file("rigs", "paper.yaml")), {"pipe_elements": n})
    top = rig.design_top_drive(controller)  # type: ignore[arg-type]
    return DrillString(rig.model_parameters(), top.speed_loop(rig.si_scale()))


finite = st.floats(-50.0, 50.0, allow_nan=False)
bit_speeds = st.one_of(st.just(0.0), st.just(-0.0), st.floats(-30.0, 30.0))
angles = st.floats(-1e4, 1e4)


@st.composite
def string_states(draw: st.DrawFn, n_disks: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Twists, speeds (the bit speed often exactly 0) and bit angle of ``n_disks`` disks."""
    twists = np.array(draw(st.lists(finite, min_size=n_disks - 1, max_size=n_disks - 1)))
    upper = draw(st.lists(finite, min_size=n_disks - 1, max_size=n_disks - 1))
    speeds = np.array([*upper, draw(bit_speeds)])
    return twists, speeds, draw(angles)


def _expected_mode(bit_speed: float) -> Mode:
    if bit_speed == 0.0:
        return Mode.STICK
    return Mode.SLIP_FORWARD if bit_speed > 0.0 else Mode.SLIP_BACKWARD


def _check_round_trip(system: DrillString, y: np.ndarray, estimate: np.ndarray) -> None:
    layout = system.layout
    # angle differences: the rounding of the angles' sums only
    scale = abs(float(y[layout.bit_angle])) + float(np.sum(np.abs(system.twists(y))))
    tolerance = 2 * system.n_disks * np.finfo(float).eps * max(1.0, scale)
    np.testing.assert_allclose(
        system.twists(estimate), system.twists(y), rtol=0.0, atol=tolerance
    )
    np.testing.assert_array_equal(system.speeds(estimate), system.speeds(y))
    assert estimate[layout.bit_angle] == y[layout.bit_angle]
    assert np.all(estimate[layout.work_slice] == 0.0)


@ROUND_TRIP
@given(data=st.data(), n=st.sampled_from(PIPES))
def test_a_torque_driven_state_comes_back_from_its_angles_and_speeds(
    data: st.DataObject, n: int
) -> None:
    system = torque_string(n)
    twists, speeds, bit_angle = data.draw(string_states(system.n_disks))
    y = system.make_state(twists, speeds, bit_angle)
    state = measured_state(system, system.angles(y), system.speeds(y))
    _check_round_trip(system, y, state.y)
    assert state.mode == _expected_mode(speeds[-1])
    system.check_state(state.y, state.mode)


@ROUND_TRIP
@given(
    data=st.data(), n=st.sampled_from((1, 10)), controller=st.sampled_from(CONTROLLERS),
    torque_fraction=st.floats(0.01, 0.99), setpoint=st.floats(0.0, 80.0),
    filters=st.tuples(finite, finite),
)
def test_a_speed_driven_state_reproduces_its_motor_torque(
    data: st.DataObject, n: int, controller: str, torque_fraction: float, setpoint: float,
    filters: tuple[float, float],
) -> None:
    system = speed_string(n, controller)
    loop, layout = system.loop, system.layout
    assert loop is not None
    twists, speeds, bit_angle = data.draw(string_states(system.n_disks))
    y = system.make_state(twists, speeds, bit_angle, np.array([0.0, *filters]), setpoint)
    torque = torque_fraction * loop.max_torque  # unsaturated: the integral that gives it
    error, _, _ = kernel.motor_torque(y, system.kernel, system.kernel_loop)
    y[layout.loop] = (torque - loop.kp * error) / loop.ki
    torque = system.motor_torque(y)
    assert 0.0 < torque < loop.max_torque
    state = measured_state(system, system.angles(y), system.speeds(y), torque, setpoint)
    _check_round_trip(system, y, state.y)
    assert state.mode == _expected_mode(speeds[-1])
    assert system.setpoint(state.y) == setpoint
    assert system.motor_torque(state.y) == pytest.approx(torque, rel=1e-12)
    band_passed = state.y[layout.loop + 2]
    assert band_passed == 0.0  # the filters at rest: the top link's torque is their input
    top_link = float(system.link_torques(state.y)[0])  # (of the twists the angles give)
    assert state.y[layout.loop + 1] == pytest.approx(top_link, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_held_rotation_comes_back_whole(controller: str) -> None:
    system = speed_string(1, controller)
    held = held_rotation(system, HELD).state.y
    state = measured_state(
        system, system.angles(held), system.speeds(held), system.motor_torque(held), SETPOINT
    )
    np.testing.assert_allclose(state.y, held, rtol=1e-12, atol=1e-12)
    assert state.mode == Mode.SLIP_FORWARD


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_held_sticking_is_measured_stuck_and_predicted_stuck(controller: str) -> None:
    system = speed_string(1, controller)
    stuck = held_sticking(system, HELD)
    assert stuck is not None
    y = stuck.state.y
    torque = system.motor_torque(y)
    assert torque == system.loop.max_torque  # type: ignore[union-attr]
    state = measured_state(system, system.angles(y), system.speeds(y), torque, SETPOINT)
    assert state.mode == Mode.STICK
    assert system.motor_torque(state.y) == torque  # saturated, as published
    np.testing.assert_allclose(system.reduced(state.y)[: system.layout.loop],
                               system.reduced(y)[: system.layout.loop], atol=1e-12)
    prediction = predict(system, state, HELD, PredictionSettings(
        horizon=10.0, horizon_limit=100.0, members=8))
    assert prediction.probabilities["bit_sticking"] == 1.0


def test_a_measured_held_sticking_is_certified_at_once() -> None:
    system = speed_string(1, "soft_torque")
    stuck = held_sticking(system, HELD)
    assert stuck is not None
    y = stuck.state.y
    state = measured_state(system, system.angles(y), system.speeds(y),
                           system.motor_torque(y), SETPOINT)
    ellipsoid = certificates(system, HELD).sticking
    assert ellipsoid is not None and ellipsoid.contains(y[None, :])[0]
    assert ellipsoid.contains(state.y[None, :])[0]


# ---------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------
N10 = drill_string(10).n_disks  # table, pipes, collars, bit


@pytest.mark.parametrize(("angles_", "speeds_"), [
    ([0.0] * (N10 - 1), [0.0] * N10), ([0.0] * N10, [0.0] * (N10 + 1)),
    ([[0.0] * N10], [0.0] * N10), ([0.0] * N10, []), ([0.0] * N10, 1.0),
    ([math.nan] + [0.0] * (N10 - 1), [0.0] * N10),
    ([0.0] * N10, [0.0] * (N10 - 1) + [math.inf]),
    ([0.0] * N10, [-math.inf] + [0.0] * (N10 - 1)),
])
def test_bad_angles_or_speeds_are_refused(angles_: list[object], speeds_: list[object]) -> None:
    system = torque_string(10)
    zeros = np.zeros(N10)
    state = measured_state(system, zeros, zeros)  # the right size is a state
    assert state.mode == Mode.STICK
    with pytest.raises(ParameterError):
        measured_state(system, angles_, speeds_)  # type: ignore[arg-type]


def test_a_torque_driven_string_has_no_motor_torque_or_setpoint() -> None:
    zeros = np.zeros(N10)
    with pytest.raises(ParameterError, match="torque-driven"):
        measured_state(torque_string(10), zeros, zeros, motor_torque=100.0)
    with pytest.raises(ParameterError, match="torque-driven"):
        measured_state(torque_string(10), zeros, zeros, setpoint=10.0)


@pytest.mark.parametrize(("torque", "setpoint"), [
    (None, 10.0), (100.0, None), (None, None), (math.nan, 10.0), (math.inf, 10.0),
    (100.0, math.nan), (100.0, -math.inf), (100.0, -1.0),
])
def test_a_speed_driven_string_needs_a_finite_torque_and_setpoint(
    torque: float | None, setpoint: float | None
) -> None:
    system = speed_string(1, "soft_torque")
    zeros = np.zeros(system.n_disks)
    assert measured_state(system, zeros, zeros, 100.0, 10.0).mode == Mode.STICK
    with pytest.raises(ParameterError):
        measured_state(system, zeros, zeros, torque, setpoint)
    with pytest.raises(ParameterError):  # the angles are checked too
        measured_state(system, zeros[:-1], zeros, 100.0, 10.0)


@pytest.mark.parametrize("torque", [-500.0, "twice the limit", "100", [100.0], True])
def test_a_motor_torque_outside_the_motor_s_range_is_refused_not_clamped(torque: object) -> None:
    system = speed_string(1, "soft_torque")
    assert system.loop is not None
    zeros = np.zeros(system.n_disks)
    value = 2.0 * system.loop.max_torque if torque == "twice the limit" else torque
    with pytest.raises(ParameterError, match="motor torque"):
        measured_state(system, zeros, zeros, value, 10.0)  # type: ignore[arg-type]
    at_limit = measured_state(system, zeros, zeros, system.loop.max_torque, 10.0)
    assert system.motor_torque(at_limit.y) == system.loop.max_torque
