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

from drillstring_twin.analysis.periodic import slip_segment
from drillstring_twin.analysis.periodic.segments import kernel_state
from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    SpeedPoint,
    Stepper,
    initial_state,
    load_rig,
)
from drillstring_twin.model import variational as var

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def system() -> DrillString:
    rig = load_rig(RIGS / "land_3000m.yaml")
    return DrillString(rig.model_parameters(), rig.design_top_drive("stiff_pi").speed_loop(
        rig.si_scale()))


@pytest.fixture(scope="module")
def point(system: DrillString) -> SpeedPoint:
    rig = load_rig(RIGS / "land_3000m.yaml")
    scale = rig.si_scale()
    return SpeedPoint(scale.speed_from_si(50.0 * RPM), scale.wob_from_si(50e3))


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
