"""The stick-slip map of the top drive's controllers (drillstring_twin.analysis.controllers)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.controllers import (
    ControllerRow,
    ControllerRun,
    SweepSettings,
    compare_controllers,
    rad_s,
    rpm,
    sweep_runs,
)
from drillstring_twin.model import (
    DrillString,
    ParameterError,
    Regime,
    Rig,
    SpeedPoint,
    held_rotation,
    initial_state,
    load_rig,
    simulate,
)

SETPOINT = rad_s(50.0)
WOB_N = 50e3
# 120 s from rest is enough at 50 rpm: stiff PI is in its cycle after about 40 s
SHORT = SweepSettings(duration_s=120.0, window_s=30.0)


@pytest.fixture(scope="module")
def land(repo_root: Path) -> Rig:
    return load_rig(repo_root / "config" / "rigs" / "land_3000m.yaml")


def _direct_window(rig: Rig, controller: str) -> tuple[np.ndarray, float]:
    """Bit speeds (rad/s) of the final window of a run built here from the model alone,
    and the motor torque (N m) of the held rotation at the setpoint."""
    scale = rig.si_scale()
    system = DrillString(
        rig.model_parameters(), rig.design_top_drive(controller).speed_loop(scale)
    )
    point = SpeedPoint(scale.speed_from_si(SETPOINT), scale.wob_from_si(WOB_N))
    interval = scale.time_from_si(SHORT.output_interval_s)
    run = simulate(
        system, initial_state(system, point, "rest"), point,
        scale.time_from_si(SHORT.duration_s), interval,
    )
    seconds = run.t * scale.time_unit
    window = seconds >= seconds[-1] - SHORT.window_s - 1e-6
    held = system.motor_torque(held_rotation(system, point).state.y) * scale.torque_unit
    return run.bit_speed[window] * scale.speed_unit, held


def test_stiff_pi_sticks_and_slips_where_soft_and_z_torque_rotate(land: Rig) -> None:
    """At 50 rpm and 50 kN on land_3000m: stiff PI swings the bit by more than 100 rpm (it
    stops), SoftTorque and ZTorque hold it at the setpoint."""
    controllers = ("stiff_pi", "soft_torque", "z_torque")
    runs = sweep_runs(controllers, [SETPOINT], [WOB_N])
    seen: list[tuple[int, int, str]] = []

    def progress(done: int, total: int, row: ControllerRow) -> None:
        seen.append((done, total, row.controller))

    rows = compare_controllers(land, runs, SHORT, progress=progress)
    assert [row.controller for row in rows] == list(controllers)
    assert [(d, t) for d, t, _ in seen] == [(1, 3), (2, 3), (3, 3)]
    by_name = {row.controller: row for row in rows}
    for name, row in by_name.items():
        speeds, held_torque = _direct_window(land, name)
        swing_rpm = rpm(float(speeds.max() - speeds.min()))
        assert row.ssi == pytest.approx((speeds.max() - speeds.min()) / (2 * abs(speeds.mean())))
        assert row.speed_rad_s == SETPOINT and row.wob_n == WOB_N
        if name == "stiff_pi":
            assert row.regime == Regime.STICK_SLIP
            assert swing_rpm > 100.0 and speeds.min() == 0.0  # the bit stops
            assert row.ssi > 1.0
            # stick-slip needs more torque than holding the rotation (the break-away)
            assert row.peak_motor_torque_nm > 1.5 * held_torque
            assert row.mean_bit_speed_rad_s == pytest.approx(SETPOINT, rel=0.05)
        else:
            assert row.regime == Regime.CONSTANT_ROTATION
            assert swing_rpm < 0.5 and speeds.min() > 0.9 * SETPOINT
            assert row.mean_bit_speed_rad_s == pytest.approx(SETPOINT, rel=1e-4)
            assert row.peak_motor_torque_nm == pytest.approx(held_torque, rel=1e-3)


def test_a_row_as_json_names_the_regime_and_writes_nan_as_it_is() -> None:
    row = ControllerRow("z_torque", 1.0, 2.0, Regime.BIT_STICKING, math.nan, 0.0, 3.0)
    document = row.as_json()
    assert set(document) == {
        "controller", "speed_rad_s", "wob_n", "regime", "ssi", "mean_bit_speed_rad_s",
        "peak_motor_torque_nm",
    }
    assert document["regime"] == "bit_sticking"
    assert document["peak_motor_torque_nm"] == 3.0


def test_sweep_order_is_wob_then_controller_then_setpoint() -> None:
    runs = sweep_runs(("stiff_pi", "z_torque"), [1.0, 2.0], [10.0, 20.0])
    assert [(r.wob_n, r.controller, r.speed_rad_s) for r in runs[:3]] == [
        (10.0, "stiff_pi", 1.0), (10.0, "stiff_pi", 2.0), (10.0, "z_torque", 1.0),
    ]
    assert len(runs) == 8 and runs[-1] == ControllerRun("z_torque", 2.0, 20.0)


def test_rpm_and_rad_s_are_inverse() -> None:
    assert rpm(2.0 * math.pi) == pytest.approx(60.0)
    assert rad_s(rpm(1.234)) == pytest.approx(1.234)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: sweep_runs((), [1.0], [1.0]), "at least one of its controllers"),
        (lambda: sweep_runs(("stiff_pi",), [], [1.0]), "at least one of its speeds"),
        (lambda: ControllerRun("pid", 1.0, 1.0), "controller must be one of"),
        (lambda: ControllerRun("stiff_pi", -1.0, 1.0), "speed_rad_s"),
        (lambda: ControllerRun("stiff_pi", 1.0, math.nan), "wob_n"),
        (lambda: SweepSettings(duration_s=10.0, window_s=20.0), "at most duration_s"),
        (lambda: SweepSettings(duration_s=math.inf), "duration_s"),
        (lambda: SweepSettings(window_s=0.01), "at least two samples"),
    ],
)
def test_bad_sweeps_are_refused(make: object, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        make()
