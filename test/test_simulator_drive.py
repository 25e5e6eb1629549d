"""The simulator's drive settings without ROS: drive mode, rig, top drive controller, gains,
limits, speed commands, and the speed-driven simulation (settings, core and diagnostics)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_simulator_diagnostics import _snapshot, _status, _values

from drillstring_twin.model import (
    DrillString,
    ParameterError,
    RigFileError,
    SpeedPoint,
    Stepper,
    initial_state,
    load_rig,
    override_rig,
)
from drillstring_twin.nodes.interface import TOP_DRIVE_STATUS_NAME
from drillstring_twin.nodes.simulator_core import Simulation
from drillstring_twin.nodes.simulator_diagnostics import DiagnosticsReport
from drillstring_twin.nodes.simulator_inbox import Command
from drillstring_twin.nodes.simulator_settings import SimulatorSettings, default_values
from drillstring_twin.resources import config_file

LAND = load_rig(config_file("rigs", "land_3000m.yaml"))
SETPOINT = 6.0  # rad/s (57 rpm)
WOB_N = 50e3


def _settings(**changes: Any) -> SimulatorSettings:
    return SimulatorSettings.from_values({**default_values(), **changes})


def _speed(**changes: Any) -> SimulatorSettings:
    return _settings(**{"drive_mode": "speed", "rig": "land_3000m", "initial_wob_n": WOB_N,
                        **changes})


def test_defaults_are_the_torque_driven_paper_model() -> None:
    settings = _settings()
    assert settings.drive.mode == "torque"
    assert settings.rig is None and settings.top_drive is None and settings.speed_loop is None
    assert settings.drill_string().drive_mode == "torque"
    assert settings.drive.controller == "stiff_pi"
    assert settings.drive.max_surface_speed_rad_s == 30.0


def test_a_rig_sets_the_model_and_n_pipes_overrides_its_elements(tmp_path: Path) -> None:
    settings = _settings(rig="land_3000m")
    assert settings.model == LAND.model_parameters()
    assert settings.scale == LAND.si_scale()
    assert settings.model_values()["n_pipes"] == 20
    assert settings.model_values()["table_inertia"] == 2900.0
    ten = _settings(rig="land_3000m", n_pipes=10)
    assert ten.model == override_rig(LAND, {"pipe_elements": 10}).model_parameters()
    assert ten.scale.pipe_damping == pytest.approx(10 * 31.75)
    paper, table_1 = _settings(rig="paper"), _settings()
    assert paper.scale == table_1.scale
    for name, value in table_1.model_values().items():
        assert paper.model_values()[name] == pytest.approx(value, rel=1e-9), name
    path = tmp_path / "copy.yaml"
    path.write_text(config_file("rigs", "land_3000m.yaml").read_text())
    assert _settings(rig=str(path)).model == settings.model


@pytest.mark.parametrize("name, value", [("gamma_p", 3.0), ("beta_b", 30.0),
                                         ("table_inertia", 1000.0), ("friction_decay", 0.2)])
def test_a_model_parameter_set_with_a_rig_is_a_conflict(name: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf"{name} = .*derived from the rig 'land_3000m' "
                                             r"\(.+\); change the rig file"):
        _settings(rig="land_3000m", **{name: value})


def test_a_bad_rig_is_refused_with_the_reason(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"no shipped rig of that name \(shipped: "
                                             r"land_3000m, paper\)"):
        _settings(rig="offshore")
    with pytest.raises(RigFileError, match="cannot read the rig file"):
        _settings(rig=str(tmp_path / "missing.yaml"))
    damaged = tmp_path / "damaged.yaml"
    damaged.write_text("name: x\npipe_elements: [1\n")
    with pytest.raises(RigFileError, match=r"damaged\.yaml"):
        _settings(rig=str(damaged))


def test_gains_are_the_design_unless_overridden() -> None:
    settings = _speed()
    assert settings.top_drive == LAND.design_top_drive("stiff_pi")
    soft = _speed(top_drive_controller="soft_torque", top_drive_kp_nms_per_rad=2000.0)
    assert soft.top_drive == LAND.design_top_drive("soft_torque", {"kp_nms_per_rad": 2000.0})
    assert soft.top_drive is not None and soft.top_drive.gains.kp_nms_per_rad == 2000.0
    assert settings.top_drive is not None
    assert settings.top_drive.max_torque_nm == 60e3  # the rig's limits
    assert settings.top_drive.speed_ramp_rad_s2 == 2.0
    limited = _speed(top_drive_max_torque_nm=40e3, top_drive_speed_ramp_rad_s2=1.0)
    assert limited.top_drive is not None
    assert (limited.top_drive.max_torque_nm, limited.top_drive.speed_ramp_rad_s2) == (40e3, 1.0)
    bare = _settings(drive_mode="speed")  # no rig: the paper's string, the default limits
    assert bare.top_drive is not None and bare.top_drive.max_torque_nm == 60e3


@pytest.mark.parametrize("name, value, reason", [
    ("top_drive_kp_nms_per_rad", -0.5, "must be -1 .* or >= 0"),
    ("top_drive_kp_nms_per_rad", -2.0, "must be >= -1"),
    ("top_drive_ki_nm_per_rad", math.nan, "must be finite"),
    ("top_drive_low_pass_s", math.inf, "must be finite"),
    ("top_drive_kp_nms_per_rad", 0.0, "top drive: kp_nms_per_rad"),
    ("top_drive_max_torque_nm", 0.0, "top drive: max_torque_nm"),
    ("top_drive_speed_ramp_rad_s2", -0.1, "must be -1 .* or >= 0"),
    ("top_drive_controller", "bang_bang", "must be one of stiff_pi, soft_torque, z_torque"),
    ("drive_mode", "position", "must be one of torque, speed"),
])  # fmt: skip
def test_bad_drive_values_are_refused(name: str, value: Any, reason: str) -> None:
    with pytest.raises(ParameterError, match=reason):
        _speed(**{name: value})


def test_commands_of_the_other_drive_mode_are_refused() -> None:
    torque, speed = _settings(), _speed()
    assert torque.command_refusal("surface_torque", 4000.0) is None
    assert torque.command_refusal("surface_speed", 5.0) == (
        "surface_speed commands apply only in speed mode; drive_mode is torque "
        "(send surface_torque)"
    )
    assert speed.command_refusal("surface_speed", 5.0) is None
    reason = speed.command_refusal("surface_torque", 4000.0)
    assert reason is not None and "only in torque mode" in reason
    for settings in (torque, speed):
        assert settings.command_refusal("wob", 20e3) is None
    assert "negative" in str(speed.command_refusal("surface_speed", -1.0))
    assert "not finite" in str(speed.command_refusal("surface_speed", math.nan))
    assert "above the limit 30" in str(speed.command_refusal("surface_speed", 30.5))
    assert _speed(max_surface_speed_rad_s=40.0).command_refusal("surface_speed", 30.5) is None
    with pytest.raises(ParameterError, match="initial command: surface_speed command 12"):
        _speed(initial_surface_speed_rad_s=12.0, max_surface_speed_rad_s=10.0)


def test_initial_states_in_speed_mode() -> None:
    rotating = _speed(initial_state="rotating", initial_surface_speed_rad_s=SETPOINT)
    system = rotating.drill_string()
    state = rotating.initial_hybrid_state(system)
    np.testing.assert_allclose(system.speeds(state.y) * rotating.scale.speed_unit, SETPOINT)
    assert system.setpoint(state.y) * rotating.scale.speed_unit == pytest.approx(SETPOINT)
    with pytest.raises(ParameterError, match="initial_state 'rotating' at 0 rad/s, 50000 N: "
                                             "a held rotation needs a setpoint above 0"):
        _speed(initial_state="rotating")
    idle = _speed(initial_state="sticking")  # setpoint 0: the string rests, bit stuck
    assert np.all(idle.initial_hybrid_state(idle.drill_string()).y == 0.0)
    with pytest.raises(ParameterError, match=f"initial_state 'sticking' at {SETPOINT:g} rad/s"
                       ".*the motor's torque limit exceeds the break-away torque"):
        _speed(initial_state="sticking", initial_surface_speed_rad_s=SETPOINT)
    held = _speed(initial_state="sticking", initial_surface_speed_rad_s=SETPOINT,
                  top_drive_max_torque_nm=2000.0)  # below mu_sb W R_b = 4318 N m: held stuck
    system = held.drill_string()
    assert system.motor_saturated(held.initial_hybrid_state(system).y)


def test_live_changes_refused_by_mode_and_rig() -> None:
    torque, speed = _settings(), _speed()
    assert "only in speed mode" in str(
        torque.change_refusal(_settings(top_drive_controller="z_torque"))
    )
    assert "only in speed mode" in str(
        torque.change_refusal(_settings(top_drive_ki_nm_per_rad=100.0))
    )
    assert "read-only" in str(torque.change_refusal(_settings(drive_mode="speed")))
    assert speed.change_refusal(_speed(top_drive_controller="z_torque")) is None
    assert "without a rig" in str(speed.change_refusal(_speed(n_pipes=10)))
    bare = _settings(drive_mode="speed", initial_surface_speed_rad_s=5.0)
    assert bare.change_refusal(_settings(drive_mode="speed", n_pipes=2)) is None
    assert torque.change_refusal(_settings(n_pipes=2)) is None  # as before


def test_a_live_pipe_change_in_speed_mode_keeps_the_motor_torque() -> None:
    settings = _settings(drive_mode="speed", initial_surface_speed_rad_s=5.0)
    simulation = Simulation(settings)
    for _ in range(40):
        simulation.step()
    before = simulation.system.motor_torque(simulation.state.y)
    setpoint = simulation.system.setpoint(simulation.state.y)
    simulation.accepted = _settings(
        drive_mode="speed", initial_surface_speed_rad_s=5.0, n_pipes=2
    )
    switch = simulation.switch_settings()
    assert switch is not None and switch.pipe_change is not None
    assert simulation.system.params.n_pipes == 2
    assert simulation.system.motor_torque(simulation.state.y) == pytest.approx(before, rel=1e-9)
    assert simulation.system.setpoint(simulation.state.y) == setpoint
    simulation.step()


def test_speed_mode_follows_the_setpoint_like_the_model() -> None:
    settings = _speed()
    simulation = Simulation(settings)
    simulation.apply([Command("surface_speed", SETPOINT, 0.0)])
    scale = settings.scale
    system = DrillString(LAND.model_parameters(), LAND.design_top_drive("stiff_pi")
                         .speed_loop(scale))
    point = SpeedPoint(scale.speed_from_si(SETPOINT), scale.wob_from_si(WOB_N))
    mirror = Stepper(system, initial_state(system, point, "rest"))
    interval = scale.time_from_si(0.01)
    for _ in range(600):  # 6 s: the ramp reaches 6 rad/s after 3 s
        simulation.step()
        mirror.advance(interval, point)
    np.testing.assert_array_equal(simulation.state.y, mirror.state.y)
    assert simulation.drive_torque_nm == scale.torque_to_si(system.motor_torque(mirror.state.y))
    table_speed = system.speeds(mirror.state.y)[0] * scale.speed_unit
    assert table_speed == pytest.approx(SETPOINT, rel=0.02)
    assert system.setpoint(mirror.state.y) * scale.speed_unit == pytest.approx(SETPOINT)


def test_controller_and_gain_switches_are_bumpless() -> None:
    simulation = Simulation(_speed())
    simulation.apply([Command("surface_speed", SETPOINT, 0.0)])
    for _ in range(300):
        simulation.step()
    torques = [simulation.drive_torque_nm]
    for changes in ({"top_drive_controller": "soft_torque"},
                    {"top_drive_controller": "z_torque"},
                    {"top_drive_controller": "z_torque", "top_drive_kp_nms_per_rad": 5000.0}):
        simulation.accepted = _speed(**changes)
        switch = simulation.switch_settings()
        assert switch is not None and switch.loop_change is not None
        assert "bumpless" in switch.loop_change
        assert simulation.drive_torque_nm == pytest.approx(torques[-1], rel=1e-9)
        simulation.step()
        torques.append(simulation.drive_torque_nm)
    assert simulation.system.loop == simulation.settings.speed_loop
    assert simulation.system.loop is not None and simulation.system.loop.controller == "z_torque"
    assert simulation.loop_changes == 3
    assert torques[0] > 1000.0  # driving the string, not idling at 0


def test_the_top_drive_status_reports_the_loop() -> None:
    simulation = Simulation(_speed())
    report = DiagnosticsReport("drillstring_simulator", wall=0.0)
    torque_status = _status(
        report.build(_snapshot(Simulation(_settings()), 1.0)), TOP_DRIVE_STATUS_NAME
    )
    assert torque_status.message == "torque-driven (no top drive loop)"
    assert _values(torque_status) == {"drive_mode": "torque"}
    simulation.apply([Command("surface_speed", SETPOINT, 0.0)])
    for _ in range(100):  # 1 s: the setpoint has ramped to 2 rad/s
        simulation.step()
    status = _status(report.build(_snapshot(simulation, 2.0)), TOP_DRIVE_STATUS_NAME)
    values = _values(status)
    top_drive = LAND.design_top_drive("stiff_pi")
    assert values["drive_mode"] == "speed" and values["controller"] == "stiff_pi"
    assert float(values["setpoint_command_rad_s"]) == SETPOINT
    assert float(values["setpoint_command_rpm"]) == pytest.approx(SETPOINT * 30 / math.pi)
    assert float(values["setpoint_ramped_rad_s"]) == pytest.approx(2.0, rel=1e-6)
    assert float(values["setpoint_ramped_rpm"]) == pytest.approx(60 / math.pi, rel=1e-6)
    assert float(values["motor_torque_nm"]) == pytest.approx(simulation.drive_torque_nm, 1e-8)
    assert values["motor_saturated"] == "False"
    assert float(values["max_torque_nm"]) == 60e3
    assert float(values["kp_nms_per_rad"]) == pytest.approx(top_drive.gains.kp_nms_per_rad)
    assert float(values["ki_nm_per_rad"]) == pytest.approx(top_drive.gains.ki_nm_per_rad)
    assert float(values["impedance_gain"]) == 0.0
    regime = _values(_status(report.build(_snapshot(simulation, 3.0)), "regime"))
    assert float(regime["surface_torque_nm"]) == pytest.approx(simulation.drive_torque_nm, 1e-8)


def test_a_saturated_motor_warns() -> None:
    simulation = Simulation(_speed(top_drive_max_torque_nm=2000.0))
    simulation.apply([Command("surface_speed", SETPOINT, 0.0)])
    for _ in range(300):
        simulation.step()
    status = _status(
        DiagnosticsReport("drillstring_simulator", 0.0).build(_snapshot(simulation, 1.0)),
        TOP_DRIVE_STATUS_NAME,
    )
    assert _values(status)["motor_saturated"] == "True"
    assert float(_values(status)["motor_torque_nm"]) == pytest.approx(2000.0)
    assert status.level == b"\x01"  # WARN
    assert "(saturated)" in status.message
