"""The stable stick-slip window of the closed loop at a fixed setpoint (speed_limits.py).

Case: the paper's string (config/rigs/paper.yaml, n = 1) under stiff_pi at the
nondimensional setpoints 0.5 and 0.75, eps searched in [20, 30]. Truths: direct simulation
(a settled cycle just above F2 keeps sticking and slipping; from the same state just below
F2 the bit no longer sticks), the cold computation for the warm one, and the
closed-form Hopf WOB (the held rotation is stable everywhere in the bounds of the absent
case).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.periodic import (
    SPEED_WINDOW_ABSENT,
    SPEED_WINDOW_FAILED,
    SPEED_WINDOW_OK,
    SpeedWindow,
    speed_stick_slip_window,
    speed_stick_slip_windows,
)
from drillstring_twin.model import (
    DrillString,
    HybridState,
    ParameterError,
    Rig,
    SpeedPoint,
    Stepper,
    initial_state,
    load_rig,
    simulate,
)
from drillstring_twin.model.speed_equilibria import hopf_wob

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
BOUNDS = (20.0, 30.0)
SETPOINTS = (0.5, 0.75)


def _string(rig: Rig, controller: str) -> DrillString:
    return DrillString(
        rig.model_parameters(), rig.design_top_drive(controller).speed_loop(rig.si_scale())
    )


@pytest.fixture(scope="module")
def system() -> DrillString:
    return _string(load_rig(RIGS / "paper.yaml"), "stiff_pi")


@pytest.fixture(scope="module")
def walked(system: DrillString) -> list[SpeedWindow]:
    return speed_stick_slip_windows(system, SETPOINTS, BOUNDS)


@pytest.fixture(scope="module")
def cold(system: DrillString) -> SpeedWindow:
    return speed_stick_slip_window(system, SETPOINTS[1], BOUNDS)


def _settled(system: DrillString, point: SpeedPoint, start: HybridState, duration: float
             ) -> HybridState:
    stepper = Stepper(system, start)
    stepper.advance(duration, point)
    return stepper.state.copy()


def test_f2_is_where_simulated_stick_slip_ends(system: DrillString, cold: SpeedWindow) -> None:
    """On the paper's string the stable stick-slip branch ends where its stick phase
    shrinks to 0 (GR-SL, just below the Hopf WOB): below it the bit no longer sticks."""
    assert cold.status == SPEED_WINDOW_OK and cold.f2_type == "GR-SL" and cold.top is None
    assert cold.grsl == cold.f2
    f2 = cold.f2
    assert f2 is not None and BOUNDS[0] < f2 < BOUNDS[1]
    setpoint = SETPOINTS[1]
    above = SpeedPoint(setpoint, f2 * 1.01)
    below = SpeedPoint(setpoint, f2 * 0.99)
    # a cycle from rest at the upper bound, brought down to just above F2 in two steps
    top = SpeedPoint(setpoint, BOUNDS[1])
    state = _settled(system, top, initial_state(system, top, "rest"), 300.0)
    state = _settled(system, SpeedPoint(setpoint, 0.5 * (f2 + BOUNDS[1])), state, 300.0)
    state = _settled(system, above, state, 300.0)
    runs = {p.eps: simulate(system, state, p, state.time + 300.0, 0.05) for p in (above, below)}
    late = {eps: run.bit_speed[run.t >= state.time + 200.0] for eps, run in runs.items()}
    assert float(np.min(late[above.eps])) == 0.0  # still sticking ...
    assert float(np.max(late[above.eps])) > 1.5 * setpoint  # ... and slipping
    assert math.isfinite(runs[above.eps].stick_slip_period(state.time + 200.0))
    assert float(np.min(late[below.eps])) > 0.0  # the bit never sticks again
    assert f2 < hopf_wob(system, setpoint)  # the window reaches below the Hopf WOB


def test_warm_windows_equal_cold_ones(
    system: DrillString, walked: list[SpeedWindow], cold: SpeedWindow
) -> None:
    assert [w.status for w in walked] == [SPEED_WINDOW_OK, SPEED_WINDOW_OK]
    first, second = walked
    assert first.f2 is not None and second.f2 is not None and cold.f2 is not None
    assert second.f2 == pytest.approx(cold.f2, rel=1e-6)
    assert second.f2_type == cold.f2_type
    assert first.f2 < second.f2  # the window moves up with the setpoint


def test_absent_where_the_rotation_is_stable_and_no_cycle_is_found() -> None:
    rig = load_rig(RIGS / "land_3000m.yaml")
    system = _string(rig, "stiff_pi")
    scale = rig.si_scale()
    setpoint = scale.speed_from_si(130.0 * 2.0 * math.pi / 60.0)
    bounds = (scale.wob_from_si(15e3), scale.wob_from_si(40e3))
    assert hopf_wob(system, setpoint) > bounds[1]  # the held rotation is stable in bounds
    window = speed_stick_slip_window(system, setpoint, bounds)
    assert window.status == SPEED_WINDOW_ABSENT
    assert window.f2 is None and window.top is None and "no stick-slip found" in window.message


def test_failed_where_stick_slip_saturates_the_motor_in_its_stick_phase() -> None:
    """soft_torque on land_3000m at 50 rpm and 200 kN sticks and slips, its motor saturating
    while the bit sticks: a cycle this layer does not compute, so not absent but failed."""
    rig = load_rig(RIGS / "land_3000m.yaml")
    system = _string(rig, "soft_torque")
    scale = rig.si_scale()
    setpoint = scale.speed_from_si(50.0 * 2.0 * math.pi / 60.0)
    bounds = (scale.wob_from_si(20e3), scale.wob_from_si(200e3))
    window = speed_stick_slip_window(system, setpoint, bounds)
    assert window.status == SPEED_WINDOW_FAILED and window.f2 is None
    assert "the motor saturates in the stick phase" in window.message


@pytest.mark.parametrize(
    ("setpoint", "bounds", "match"),
    [
        (0.0, BOUNDS, "setpoint"),
        (-1.0, BOUNDS, "setpoint"),
        (math.nan, BOUNDS, "setpoint"),
        (0.5, (math.nan, 30.0), "bounds"),
        (0.5, (30.0, 20.0), "bounds"),
        (0.5, (0.0, 30.0), "bounds"),
        (0.5, (20.0, math.inf), "bounds"),
    ],
)
def test_bad_input_is_refused(
    system: DrillString, setpoint: float, bounds: tuple[float, float], match: str
) -> None:
    with pytest.raises(ParameterError, match=match):
        speed_stick_slip_window(system, setpoint, bounds)
    with pytest.raises(ParameterError, match=match):
        speed_stick_slip_windows(system, [0.5, setpoint], lambda _: bounds)


def test_a_torque_driven_string_is_refused(system: DrillString) -> None:
    torque_driven = DrillString(system.params)
    with pytest.raises(ParameterError, match="speed-driven"):
        speed_stick_slip_window(torque_driven, 0.5, BOUNDS)
    with pytest.raises(ParameterError, match="speed-driven"):
        speed_stick_slip_windows(torque_driven, [0.5], BOUNDS)
