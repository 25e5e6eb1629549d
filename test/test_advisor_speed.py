"""The advisor with the real simulator in speed mode on land_3000m (in-process, own rclpy
Context; the simulator stepped with ``step_once``, the advisor on its ``/clock``): the
advisory's keys and the recommended setpoint, commands that are absurd, a map made for
another controller, and the twin brought from stick-slip to constant rotation by
``auto_apply`` on the shipped map."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from test_advisor_node import ADVISORY_PROBE_QOS
from test_advisor_node import Harness as AdvisorHarness
from test_speed_advice import rpm, write_maps

from drillstring_twin.analysis.advice import Level
from drillstring_twin.analysis.speed_advice import SpeedAdvice
from drillstring_twin.nodes.advisor import AdvisorNode
from drillstring_twin.nodes.interface import COMMAND_QOS
from drillstring_twin.nodes.simulator import SimulatorNode
from drillstring_twin.resources import config_file

SPEED_RAD_S = rpm(50.0)
WOB_N = 50e3  # stiff_pi: bistable rotation / stick-slip at 50 rpm; stick-slip from rest
SHIPPED_MAP = config_file("boundaries", "speed_land_3000m_n20_stiff_pi.json")
PUBLISH_RATE_HZ = 20.0


class Harness(AdvisorHarness):
    """The advisor tests' harness, plus the speed topics and a lock-stepped simulator."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.recommended_speed: list[float] = []
        self.speed_commands: list[float] = []
        self.speed_pub = self.probe.create_publisher(Float64, "cmd/surface_speed", COMMAND_QOS)
        self.probe.create_subscription(
            Float64, "advisor/recommended_surface_speed",
            lambda m: self.recommended_speed.append(m.data), ADVISORY_PROBE_QOS,
        )
        self.probe.create_subscription(
            Float64, "cmd/surface_speed", lambda m: self.speed_commands.append(m.data),
            COMMAND_QOS,
        )
        self.sim: SimulatorNode | None = None
        self.publish_rate_hz = PUBLISH_RATE_HZ  # the twin's, for simulate()

    def speed_twin(self, **parameters: Any) -> SimulatorNode:
        """The simulator in speed mode on land_3000m at 50 rpm and 50 kN, from rest."""
        values = {
            "drive_mode": "speed", "rig": "land_3000m", "initial_state": "rest",
            "initial_surface_speed_rad_s": SPEED_RAD_S, "initial_wob_n": WOB_N,
            "publish_rate_hz": PUBLISH_RATE_HZ, "real_time_factor": 0.0, "publish_clock": True,
        } | parameters
        self.sim = SimulatorNode(
            context=self.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
        self.add(self.sim)
        return self.sim

    def speed_advisor(self, boundaries: Path | str, **parameters: Any) -> AdvisorNode:
        """The advisor on the twin's initial commands, once it advises in speed mode."""
        node = self.advisor(
            boundaries_path=str(boundaries), initial_surface_speed_rad_s=SPEED_RAD_S,
            initial_wob_n=WOB_N, **parameters,
        )
        self.spin_until(lambda: isinstance(node.advice, SpeedAdvice)
                        and node.advice.level is not Level.STALE, timeout=30.0)
        return node

    def simulate(self, seconds: float, chunk: int = 2) -> None:
        """Step the twin ``seconds`` of simulated time, ``chunk`` steps at a time, letting
        every node handle what is ready after each chunk."""
        assert self.sim is not None
        for _ in range(round(seconds * self.publish_rate_hz / chunk)):
            for _ in range(chunk):
                assert self.sim.step_once()
            for _ in range(10):
                self.executor.spin_once(timeout_sec=0.0)


@pytest.fixture
def ros(ros_domain_id: int) -> Iterator[Harness]:
    harness = Harness(ros_domain_id)
    try:
        yield harness
    finally:
        harness.close()


def test_the_advisory_of_a_speed_driven_twin(ros: Harness, tmp_path: Path) -> None:
    ros.speed_twin()
    ros.simulate(1.0)
    advisor = ros.speed_advisor(write_maps(tmp_path / "maps"))
    advisory = ros.advisory_after(lambda: None, lambda a: a["region"] != "unknown")
    assert advisory["drive_mode"] == "speed" and advisory["rig"] == "land_3000m"
    assert advisory["controller"] == "stiff_pi" and advisory["n_pipes"] == "20"
    assert advisory["region"] == "bistable_rotation_stick_slip"
    assert advisory["twin_model_parameters"] == "speed-driven: rig 'land_3000m', n = 20, stiff_pi"
    assert float(advisory["surface_speed_rpm"]) == pytest.approx(50.0)
    for key in ("margin_F2_n", "margin_H_n", "margin_H_rad_s", "monostable_margin_n",
                "monostable_margin_rad_s", "recommended_surface_speed_rad_s",
                "recommended_surface_speed_rpm", "recommended_wob_n"):
        assert math.isfinite(float(advisory[key])), key
    assert advisory["recommendation"] == "lower_wob"
    assert advisory["recommended_controller"] == "z_torque"
    ros.spin_until(lambda: SPEED_RAD_S in ros.recommended_speed)
    wob = float(advisory["recommended_wob_n"])
    assert any(a == "wob" and v == pytest.approx(wob, rel=1e-8) for a, v in ros.recommended)

    advisory = ros.advisory_after(
        lambda: ros.speed_pub.publish(Float64(data=rpm(100.0))),
        lambda a: a.get("surface_speed_rpm") == "100",
    )
    assert advisory["region"] == "monostable_rotation" and advisory["recommendation"] == "hold"
    assert advisory["command_source"] == "cmd topics"
    ros.spin_until(lambda: ros.recommended_speed[-1] == rpm(100.0))

    for value, reason in ((math.nan, "surface speed command nan is not finite"),
                          (-1.0, "surface speed command -1 rad/s is negative"),
                          (40.0, "above the limit 30 rad/s")):
        advisory = ros.advisory_after(
            lambda v=value: ros.speed_pub.publish(Float64(data=v)),
            lambda a, r=reason: r in a["message"],
        )
        assert advisory["level"] is Level.ERROR and advisory["message"].startswith(
            "command rejected")
        assert advisory["surface_speed_rpm"] == "100"  # the last good one
    advisory = ros.advisory_after(lambda: ros.wob_pub.publish(Float64(data=20e3)),
                                  lambda a: a["wob_n"] == "20000")
    assert advisory["region"] == "monostable_rotation"  # the node goes on after the rejections
    assert advisory["commands_rejected"] == "3" and advisor.advice is not None
    for name, value, reason in (
        ("speed_rate_limit_rad_s2", 0.0, "out of range"),
        ("margin_speed_rad_s", -1.0, "out of range"),
        ("max_surface_speed_rad_s", 1.0, "initial command: surface speed command 5.23599 rad/s "
         "is above the limit 1 rad/s"),
    ):
        (result,) = advisor.set_parameters([Parameter(name, value=value)])
        assert not result.successful and reason in result.reason, (name, result.reason)
    (result,) = advisor.set_parameters([Parameter("margin_speed_rad_s", value=1.0)])
    assert result.successful and advisor.config.speed.settings.margin_speed_rad_s == 1.0


def test_a_map_for_another_controller_is_refused_naming_the_field(
    ros: Harness, tmp_path: Path
) -> None:
    soft = write_maps(tmp_path / "maps", ("soft_torque",)) / "speed_land_3000m_n20_soft_torque.json"
    ros.speed_twin()
    ros.simulate(1.0)
    advisor = ros.speed_advisor(soft)
    advice = advisor.advice
    assert advice is not None and advice.level is Level.ERROR
    assert "made for top_drive.controller 'soft_torque', the twin has 'stiff_pi'" in advice.message
    assert advice.recommendation is None and advice.region == "unknown"
    # the twin switches to the map's controller: the map is its own, the advice returns
    assert ros.sim is not None
    assert ros.sim.set_parameters(
        [Parameter("top_drive_controller", value="soft_torque")])[0].successful
    ros.simulate(0.1)  # the switch applies at the next step
    ros.spin_until(lambda: advisor.advice is not None
                   and advisor.advice.region == "monostable_rotation", timeout=30.0)
    assert advisor.advice is not None and "soft_torque" in advisor.advice.source


@pytest.mark.parametrize("maps", ["shipped", "synthetic"])
def test_auto_apply_brings_the_twin_from_stick_slip_to_constant_rotation(
    ros: Harness, tmp_path: Path, maps: str
) -> None:
    """stiff_pi at 50 rpm and 50 kN from rest: stick-slip. The advisor on the shipped maps,
    with auto_apply switched on, changes the commands until the twin rotates steadily.

    ``synthetic``: the same on the maps of :mod:`test_speed_advice`, whose window at 50 rpm
    starts at the measured F2 = 22.7 kN (the real twin decides whether that is right).
    """
    if maps == "shipped" and not SHIPPED_MAP.is_file():
        pytest.skip("shipped map missing")
    directory = SHIPPED_MAP.parent if maps == "shipped" else write_maps(tmp_path / "maps")
    wob_rate, speed_rate, rate_hz = 1000.0, 0.2, 2.0
    ros.speed_twin()
    ros.simulate(1.0)
    advisor = ros.speed_advisor(
        directory, use_sim_time=True, auto_apply_rate_hz=rate_hz,
        wob_rate_limit_n_s=wob_rate, speed_rate_limit_rad_s2=speed_rate,
    )
    for _ in range(120):  # up to 2 minutes of simulated time for stick-slip to show
        ros.simulate(1.0)
        if "stick_slip" in ros.regimes:
            break
    before = advisor.advice
    assert isinstance(before, SpeedAdvice) and before.observed_regime == "stick_slip"
    assert before.level is Level.ERROR and before.recommendation is not None
    assert before.region == "bistable_rotation_stick_slip"
    target = before.recommendation.command

    regimes_from = len(ros.regimes)
    commands_from = (len(ros.commands), len(ros.speed_commands))
    assert advisor.set_parameters([Parameter("auto_apply", value=True)])[0].successful
    for _ in range(300):
        ros.simulate(1.0)
        advice = advisor.advice
        if ros.regimes[-1] == "constant_rotation" and advice is not None and (
            advice.level is Level.OK
        ):
            break
    observed = [r for r in ros.regimes if r != "transient"]
    sequence = [r for k, r in enumerate(observed) if k == 0 or r != observed[k - 1]]
    assert sequence[-2:] == ["stick_slip", "constant_rotation"], sequence
    assert set(sequence[:-2]) <= {"bit_sticking"}  # from rest the bit may stick first
    assert "stick_slip" in ros.regimes[:regimes_from]  # before the advisor acted
    final = advisor.advice
    assert isinstance(final, SpeedAdvice) and final.level is Level.OK
    assert final.region == "monostable_rotation"
    # the advice is re-planned from every intermediate command, so the end may mix the
    # two remedies; it moved towards the first target and never past the map's edge
    first_moves = (
        math.copysign(1.0, target.surface_speed_rad_s - SPEED_RAD_S)
        if target.surface_speed_rad_s != SPEED_RAD_S else 0.0,
        math.copysign(1.0, target.wob_n - WOB_N) if target.wob_n != WOB_N else 0.0,
    )
    assert first_moves != (0.0, 0.0)
    assert final.monostable_margin_n >= 1000.0 - 1e-3  # N
    assert final.monostable_margin_rad_s >= 0.5 - 1e-6  # rad/s
    wobs = [WOB_N] + [v for a, v in ros.commands[commands_from[0]:] if a == "wob"]
    speeds = [SPEED_RAD_S, *ros.speed_commands[commands_from[1]:]]
    for values, limit in ((wobs, wob_rate), (speeds, speed_rate)):
        steps = [abs(b - a) for a, b in itertools.pairwise(values)]
        assert all(s <= 2.0 * limit / rate_hz * (1 + 1e-9) for s in steps), steps
    assert (speeds[-1], wobs[-1]) == (final.command.surface_speed_rad_s, final.command.wob_n)
    assert len(wobs) + len(speeds) > 5  # it moved in steps
