"""The speed-driven simulator through the node: cmd/surface_speed, joint_states, the live
controller switch, refusals and the top drive's /diagnostics status (stepped with
``step_once`` and compared with the model layer stepped the same way), and start errors
of the console script."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from std_msgs.msg import Float64
from test_simulator_node import Harness as NodeHarness
from test_simulator_node import ModelMirror, _rest, _status

from drillstring_twin.model import (
    ControllerName,
    DrillString,
    HybridState,
    SpeedPoint,
    Stepper,
    initial_state,
    load_rig,
)
from drillstring_twin.nodes.interface import COMMAND_QOS, TOP_DRIVE_STATUS_NAME
from drillstring_twin.resources import config_file

LAND = load_rig(config_file("rigs", "land_3000m.yaml"))
SCALE = LAND.si_scale()
WOB_N = 50e3
SETPOINT = 6.0  # rad/s
SPEED_MODE = {"drive_mode": "speed", "rig": "land_3000m", "initial_wob_n": WOB_N}


class Harness(NodeHarness):
    """The node tests' harness with a publisher on cmd/surface_speed."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.speed_pub = self.probe.create_publisher(Float64, "cmd/surface_speed", COMMAND_QOS)

    def start(self, **parameters: Any) -> None:
        self.simulator(**parameters)
        self.spin_until(lambda: self.speed_pub.get_subscription_count() > 0)

    def rejected(self, publisher: Any, value: float, key: str, count: int) -> dict[str, str]:
        """Publish a command that the node rejects; wait until ``key`` counts ``count``."""
        publisher.publish(Float64(data=value))
        deadline = time.monotonic() + 30.0
        values: dict[str, str] = {}
        while values.get(key) != str(count):
            assert time.monotonic() < deadline, values
            values = self.diagnostic_values()
        return values


@pytest.fixture
def ros(ros_domain_id: int) -> Iterator[Harness]:
    harness = Harness(ros_domain_id)
    try:
        yield harness
    finally:
        harness.close()


class SpeedMirror:
    """The land rig's speed-driven model stepped as the node steps it (100 Hz)."""

    def __init__(self, controller: ControllerName = "stiff_pi") -> None:
        self.system = DrillString(
            LAND.model_parameters(), LAND.design_top_drive(controller).speed_loop(SCALE)
        )
        self.setpoint = 0.0
        self.stepper = Stepper(self.system, initial_state(self.system, self._point(), "rest"))

    def _point(self) -> SpeedPoint:
        return SpeedPoint(SCALE.speed_from_si(self.setpoint), SCALE.wob_from_si(WOB_N))

    def step(self) -> tuple[np.ndarray, float]:
        self.stepper.advance(SCALE.time_from_si(0.01), self._point())
        y = self.stepper.state.y
        return self.system.speeds(y) * SCALE.speed_unit, SCALE.torque_to_si(
            self.system.motor_torque(y)
        )

    def switch(self, controller: ControllerName) -> None:
        loop = LAND.design_top_drive(controller).speed_loop(SCALE)
        state = self.stepper.state
        self.system, y = self.system.switch_loop(state.y, loop)
        self.stepper = Stepper(self.system, HybridState(y, state.mode, state.time))


def _check_steps(ros: Harness, mirror: SpeedMirror, count: int) -> None:
    """Step node and mirror ``count`` times: the same speeds, the motor torque as effort."""
    start = len(ros.joint_states)
    for chunk in range(0, count, 50):  # within the probe's history depth (100)
        ros.steps(min(50, count - chunk))
    for message in ros.joint_states[start:]:
        speeds, motor = mirror.step()
        np.testing.assert_array_equal(np.asarray(message.velocity), speeds)
        assert message.effort[0] == motor


def test_speed_mode_follows_cmd_surface_speed_and_switches_bumplessly(ros: Harness) -> None:
    ros.start(**SPEED_MODE)
    mirror = SpeedMirror()
    assert ros.sim is not None
    ros.speed_pub.publish(Float64(data=SETPOINT))
    ros.spin_until(lambda: ros.sim is not None and ros.sim.queued_commands == 1)
    mirror.setpoint = SETPOINT
    _check_steps(ros, mirror, 500)  # 5 s: the setpoint ramps to 6 rad/s in 3 s
    last = ros.joint_states[-1]
    assert len(last.name) == 23  # the rig's 20 pipe elements
    assert last.velocity[0] == pytest.approx(SETPOINT, rel=0.02)
    assert last.effort[0] > 1000.0  # the motor drives the string

    # the other drive's command is rejected and counted; nothing changes
    values = ros.rejected(ros.torque_pub, 4000.0, "rejected_wrong_drive_mode", 1)
    assert values["rejected_surface_torque"] == "1"
    assert "surface_torque commands apply only in torque mode" in values["last_rejection"]
    _check_steps(ros, mirror, 20)

    # a live controller switch: bumpless, as the model's switch_loop
    before = ros.joint_states[-1].effort[0]
    (result,) = ros.set_parameters(top_drive_controller="soft_torque")
    assert result.successful, result.reason
    mirror.switch("soft_torque")
    _check_steps(ros, mirror, 50)
    ros.diagnostic_values()  # a fresh report
    status = _status(ros.diagnostics[-1], TOP_DRIVE_STATUS_NAME)
    values = {kv.key: kv.value for kv in status.values}
    assert values["controller"] == "soft_torque"
    assert values["loop_changes"] == "1"
    kept = float(values["last_loop_change"].split("goes on at ")[1].split(" N m")[0])
    assert kept == pytest.approx(before, rel=1e-5)
    assert float(values["setpoint_command_rad_s"]) == SETPOINT
    assert float(values["setpoint_ramped_rad_s"]) == pytest.approx(SETPOINT)
    assert float(values["motor_torque_nm"]) == pytest.approx(ros.joint_states[-1].effort[0])
    assert values["motor_saturated"] == "False"
    soft = LAND.design_top_drive("soft_torque").gains
    assert float(values["kp_nms_per_rad"]) == pytest.approx(soft.kp_nms_per_rad)

    # refusals: each returns its reason, is counted, and changes nothing
    refused = {
        "top_drive_controller": ("bang_bang", "must be one of"),
        "top_drive_kp_nms_per_rad": (-0.5, "must be -1"),
        "drive_mode": ("torque", "read-only"),
        "gamma_p": (3.0, "derived from the rig 'land_3000m'"),
        "n_pipes": (10, "only without a rig"),
    }
    for name, (value, reason) in refused.items():
        (result,) = ros.set_parameters(**{name: value})
        assert not result.successful, name
        assert reason in result.reason, (name, result.reason)
    assert ros.diagnostic_values()["rejected_parameters"] == str(len(refused))
    assert ros.sim.get_parameter("top_drive_controller").value == "soft_torque"
    _check_steps(ros, mirror, 20)


def test_torque_mode_rejects_speed_commands_and_top_drive_changes(ros: Harness) -> None:
    ros.start()
    ros.command(torque_nm=4000.0, wob_n=20000.0)
    ros.steps(3)
    values = ros.rejected(ros.speed_pub, 5.0, "rejected_surface_speed", 1)
    assert values["rejected_wrong_drive_mode"] == "1"
    assert values["drive_mode"] == "torque"
    assert _status(ros.diagnostics[-1], TOP_DRIVE_STATUS_NAME).message == (
        "torque-driven (no top drive loop)"
    )
    (result,) = ros.set_parameters(top_drive_controller="z_torque")
    assert not result.successful and "only in speed mode" in result.reason
    ros.steps(2)
    assert ros.joint_states[-1].effort[0] == 4000.0  # the torque command, as before
    mirror = ModelMirror(_rest())
    mirror.torque_nm, mirror.wob_n = 4000.0, 20000.0
    for message in ros.joint_states:
        _, speeds = mirror.step()
        np.testing.assert_allclose(np.asarray(message.velocity), speeds, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("arguments, reason", [
    (["-p", "rig:=offshore"], "no shipped rig of that name"),
    (["-p", "drive_mode:=speed", "-p", "initial_state:=sticking",
      "-p", "initial_surface_speed_rad_s:=5.0"],
     "initial_state 'sticking' at 5 rad/s, 27692.2 N: no sticking equilibrium at the setpoint"),
])  # fmt: skip
def test_a_bad_start_is_a_clear_error_and_exit_code_2(
    venv_bin: Path, ros_domain_id: int, arguments: list[str], reason: str
) -> None:
    process = subprocess.run(
        [str(venv_bin / "simulator"), "--ros-args", *arguments],
        capture_output=True, text=True, timeout=120.0, check=False,
    )
    assert process.returncode == 2, process.stderr
    assert "invalid parameters" in process.stderr and reason in process.stderr
    assert "Traceback" not in process.stderr
