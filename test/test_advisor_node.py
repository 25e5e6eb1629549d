"""The advisor node in-process (own rclpy Context per test, talking over DDS): what the
advisory says as commands, regime and pipe count change; bad files and absurd commands;
parameters; and the twin end to end (simulator + scenario + advisor with auto_apply)."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import RosHarness
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from drillstring_twin.analysis.advice import Level
from drillstring_twin.model import SIScale, disk_names
from drillstring_twin.nodes.advisor import AdvisorNode
from drillstring_twin.nodes.interface import (
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    MODEL_STATUS_NAME,
    STATE_QOS,
)
from drillstring_twin.nodes.scenario import ScenarioNode
from drillstring_twin.nodes.simulator import SimulatorNode
from drillstring_twin.nodes.simulator_settings import SimulatorSettings, default_values

SCALE = SIScale()
TORQUE_NM = 3191.2  # ups = 129.42
WOB_N = 27692.2  # eps = 174.72: tristable, stick-slip from rest (Fig. 3)

ADVISORY_PROBE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


class Harness(RosHarness):
    """A context, an executor, a probe node (publishes inputs, records outputs)."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.advisories: list[dict[str, Any]] = []
        self.recommended: list[tuple[str, float]] = []
        self.commands: list[tuple[str, float]] = []
        self.regimes: list[str] = []
        self.nodes: list[Node] = []
        probe = self.probe
        probe.create_subscription(DiagnosticArray, "advisory", self._on_advisory,
                                  ADVISORY_PROBE_QOS)
        for axis in ("surface_torque", "wob"):
            probe.create_subscription(
                Float64, f"advisor/recommended_{axis}",
                lambda m, a=axis: self.recommended.append((a, m.data)), ADVISORY_PROBE_QOS,
            )
            probe.create_subscription(
                Float64, f"cmd/{axis}", lambda m, a=axis: self.commands.append((a, m.data)),
                COMMAND_QOS,
            )
        probe.create_subscription(String, "regime", lambda m: self.regimes.append(m.data),
                                  LATCHED_QOS)
        self.torque_pub = probe.create_publisher(Float64, "cmd/surface_torque", COMMAND_QOS)
        self.wob_pub = probe.create_publisher(Float64, "cmd/wob", COMMAND_QOS)
        self.regime_pub = probe.create_publisher(String, "regime", LATCHED_QOS)
        self.diagnostics_pub = probe.create_publisher(
            DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS
        )
        self._joints_pub: Any = None  # created when first used: a second publisher counts

    def _on_advisory(self, message: DiagnosticArray) -> None:
        status = message.status[0]
        record: dict[str, Any] = {kv.key: kv.value for kv in status.values}
        record["level"] = Level(status.level[0])
        record["message"] = status.message
        self.advisories.append(record)

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def advisor(self, **parameters: Any) -> AdvisorNode:
        """An advisor node; its look-ahead (test_advisor_lookahead) is off unless asked for,
        so that its worker thread does not compete with the twin stepped here."""
        parameters.setdefault("lookahead", False)
        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        node = AdvisorNode(context=self.context, parameter_overrides=overrides)
        self.add(node)
        self.spin_until(lambda: bool(self.advisories))
        return node

    def advisory_after(self, action: Callable[[], None], condition: Callable[
        [dict[str, Any]], bool
    ] = lambda a: True, repeat: bool = False) -> dict[str, Any]:
        """Do ``action`` (again every 0.1 s with ``repeat``: a volatile topic whose
        subscription may not be matched yet), then wait for an advisory that satisfies
        ``condition``."""
        start = len(self.advisories)

        def seen() -> bool:
            return any(condition(a) for a in self.advisories[start:])

        for _ in range(100 if repeat else 1):
            action()
            if repeat:
                self.spin_for(0.1)
            if seen():
                break
        self.spin_until(seen)
        return next(a for a in self.advisories[start:] if condition(a))

    @property
    def joints_pub(self) -> Any:
        if self._joints_pub is None:
            self._joints_pub = self.probe.create_publisher(JointState, "joint_states", STATE_QOS)
        return self._joints_pub

    def pipes(self, n_pipes: int) -> None:
        self.joints_pub.publish(JointState(name=disk_names(n_pipes)))

    def pipe_count(self, n_pipes: int) -> dict[str, Any]:
        """Publish the names of ``n_pipes`` until an advisory reports that count."""
        return self.advisory_after(lambda: self.pipes(n_pipes),
                                   lambda a: a["n_pipes"] == str(n_pipes), repeat=True)

    def twin_model(self, **overrides: Any) -> None:
        """Publish what a simulator with ``overrides`` publishes as its model parameters."""
        settings = SimulatorSettings.from_values(default_values() | overrides)
        status = DiagnosticStatus(
            name=f"drillstring_simulator: {MODEL_STATUS_NAME}",
            values=[KeyValue(key=k, value=repr(v)) for k, v in settings.model_values().items()],
        )
        self.diagnostics_pub.publish(DiagnosticArray(status=[status]))

    def twin_matches(self) -> dict[str, Any]:
        """Publish the default model parameters until the advisor says they match."""
        return self.advisory_after(self.twin_model,
                                   lambda a: a["twin_model_parameters"] == "match", repeat=True)

    def close(self) -> None:
        for node in self.nodes:
            if isinstance(node, SimulatorNode):
                node.stop()
            self.executor.remove_node(node)
            node.destroy_node()  # type: ignore[no-untyped-call]
        self.shutdown()


@pytest.fixture
def ros(ros_domain_id: int) -> Iterator[Harness]:
    harness = Harness(ros_domain_id)
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture(scope="module")
def shipped(repo_root: Path) -> str:
    return str(repo_root / "config" / "boundaries")


def test_advisory_follows_commands_regime_and_pipe_count(ros: Harness, shipped: str) -> None:
    ros.advisor(boundaries_path=shipped)
    first = ros.advisories[-1]
    assert first["level"] is Level.STALE and "waiting for joint_states" in first["message"]
    ros.twin_matches()

    advisory = ros.pipe_count(1)
    assert advisory["region"] == "tristable"  # the initial commands: Fig. 3's point
    assert advisory["coexisting_attractors"] == "constant_rotation,stick_slip,bit_sticking"
    assert advisory["level"] is Level.WARN and advisory["command_source"] == "initial parameters"
    assert float(advisory["surface_torque_nm"]) == TORQUE_NM

    advisory = ros.advisory_after(
        lambda: ros.regime_pub.publish(String(data="stick_slip")),
        lambda a: a["observed_regime"] == "stick_slip",
    )
    assert advisory["level"] is Level.ERROR and "stick_slip observed" in advisory["message"]
    assert advisory["recommendation"] == "raise_torque"
    recommended = float(advisory["recommended_surface_torque_nm"])
    ros.spin_until(lambda: any(
        a == "surface_torque" and v == pytest.approx(recommended, rel=1e-8)
        for a, v in ros.recommended
    ))
    assert ("wob", WOB_N) in ros.recommended
    for key in ("margin_BEB_nm", "margin_BEB_n", "margin_GR-SL_nm", "monostable_margin_nm"):
        assert math.isfinite(float(advisory[key]))

    advisory = ros.advisory_after(
        lambda: ros.torque_pub.publish(Float64(data=recommended)),
        lambda a: float(a["surface_torque_nm"]) == recommended,
    )
    assert advisory["region"] == "monostable_rotation"
    assert advisory["level"] is Level.ERROR  # stick-slip is still observed
    advisory = ros.advisory_after(
        lambda: ros.regime_pub.publish(String(data="constant_rotation")),
        lambda a: a["observed_regime"] == "constant_rotation",
    )
    assert advisory["level"] is Level.OK and advisory["recommendation"] == "hold"
    assert float(advisory["monostable_margin_nm"]) >= 100.0 - 1e-3

    def both() -> None:  # two changes within the coalescing interval: one advisory
        ros.torque_pub.publish(Float64(data=3300.0))
        ros.wob_pub.publish(Float64(data=21000.0))

    advisory = ros.advisory_after(
        both, lambda a: (a["surface_torque_nm"], a["wob_n"]) == ("3300", "21000")
    )
    assert advisory["region"] == "monostable_rotation"

    advisory = ros.pipe_count(3)
    assert advisory["interpolated"] == "true" and "between n = 2" in advisory["boundaries"]
    assert float(advisory["interpolation_error_bound_nm"]) > 0.0
    advisory = ros.pipe_count(1000)
    assert advisory["level"] is Level.ERROR and "no extrapolation" in advisory["message"]


def test_absurd_commands_give_an_error_and_keep_the_last_good_one(
    ros: Harness, shipped: str
) -> None:
    ros.advisor(boundaries_path=shipped)
    ros.twin_matches()
    ros.pipe_count(1)
    for publisher, value, reason in (
        (ros.torque_pub, math.nan, "surface torque command nan is not finite"),
        (ros.wob_pub, math.inf, "WOB command inf is not finite"),
        (ros.wob_pub, -5.0, "WOB command -5 N is negative"),
        (ros.torque_pub, 1e9, "above the limit 20000 N m"),
    ):
        advisory = ros.advisory_after(
            lambda p=publisher, v=value: p.publish(Float64(data=v)),
            lambda a, r=reason: r in a["message"],
        )
        assert advisory["level"] is Level.ERROR
        assert advisory["message"].startswith("command rejected")
        assert (float(advisory["surface_torque_nm"]), float(advisory["wob_n"])) == (
            TORQUE_NM, WOB_N
        )
        assert advisory["region"] == "tristable"
    advisory = ros.advisory_after(
        lambda: ros.wob_pub.publish(Float64(data=20000.0)),
        lambda a: float(a["wob_n"]) == 20000.0,
    )
    assert advisory["level"] is Level.OK and advisory["region"] == "monostable_rotation"


@pytest.mark.parametrize(("setup", "expected"), [
    ("missing", "does not exist"),
    ("corrupt", "not valid JSON"),
    ("mismatched", "computed for other model parameters (mu_sb: file 0.8, expected 0.81)"),
])
def test_bad_boundary_files_give_an_error_and_the_node_recovers(
    ros: Harness, shipped: str, tmp_path: Path, setup: str, expected: str
) -> None:
    parameters: dict[str, Any] = {"boundaries_path": str(tmp_path / "absent")}
    if setup == "corrupt":
        text = (Path(shipped) / "boundaries_n1.json").read_text()
        (tmp_path / "boundaries_n1.json").write_text(text[:1000])
        parameters["boundaries_path"] = str(tmp_path)
    elif setup == "mismatched":
        parameters = {"boundaries_path": shipped, "mu_sb": 0.81}
    node = ros.advisor(**parameters)
    assert ros.advisories[-1]["level"] is Level.ERROR  # before the pipe count is known
    assert expected in ros.advisories[-1]["message"]
    advisory = ros.pipe_count(1)
    assert advisory["level"] is Level.ERROR and expected in advisory["message"]
    count = len(ros.advisories)
    ros.spin_until(lambda: len(ros.advisories) > count, timeout=5.0)  # the heartbeat goes on
    fixed = [Parameter("boundaries_path", value=shipped), Parameter("mu_sb", value=0.8)]
    advisory = ros.advisory_after(
        lambda: node.set_parameters(fixed), lambda a: a["region"] == "tristable"
    )
    assert advisory["level"] is Level.WARN and advisory["problems"] == ""


def test_parameters_are_validated(ros: Harness, shipped: str) -> None:
    node = ros.advisor(boundaries_path=shipped)
    refused = node.set_parameters([Parameter("margin_torque_nm", value=-1.0)])[0]
    assert not refused.successful
    refused = node.set_parameters([Parameter("max_wob_n", value=-1.0)])[0]
    assert not refused.successful
    read_only = node.set_parameters([Parameter("auto_apply_rate_hz", value=5.0)])[0]
    assert not read_only.successful
    inverted = node.set_parameters([Parameter("max_surface_torque_nm", value=-10.0)])[0]
    assert not inverted.successful and "must be finite and not exceed" in inverted.reason
    advisory = ros.advisory_after(
        lambda: node.set_parameters([Parameter("margin_torque_nm", value=150.0)]),
        lambda a: a["parameters_rejected"] == "4",
    )
    assert node.get_parameter("margin_torque_nm").value == 150.0
    assert advisory["level"] is Level.STALE  # still waiting for the pipe count


def test_advisor_brings_the_twin_from_stick_slip_to_constant_rotation(
    ros: Harness, shipped: str, tmp_path: Path
) -> None:
    """Simulator (rest, Fig. 3's tristable point: stick-slip), a scenario holding those
    commands for 40 s, then the advisor with auto_apply switched on."""
    profile = tmp_path / "hold.yaml"
    profile.write_text(yaml.safe_dump({
        "name": "hold_in_stick_slip",
        "commands": {"surface_torque_nm": [[0.0, TORQUE_NM]], "wob_n": [[0.0, WOB_N]]},
        "duration_s": 40.0,
    }))
    rate_nm_s, rate_hz = 50.0, 10.0
    simulator = SimulatorNode(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {
            "n_pipes": 1, "initial_state": "rest", "initial_surface_torque_nm": TORQUE_NM,
            "initial_wob_n": WOB_N, "publish_rate_hz": 20.0, "real_time_factor": 50.0,
            "start_paused": True, "publish_clock": True,
        }.items()
    ])
    ros.add(simulator)
    advisor = ros.advisor(
        boundaries_path=shipped, use_sim_time=True, torque_rate_limit_nm_s=rate_nm_s,
        auto_apply_rate_hz=rate_hz,
    )
    scenario = ScenarioNode(context=ros.context, parameter_overrides=[
        Parameter("profile", value=str(profile)), Parameter("use_sim_time", value=True),
    ])
    ros.add(scenario)
    simulator.start()
    ros.spin_until(lambda: scenario.finished, timeout=60.0)
    assert scenario.exit_code == 0 and "stick_slip" in scenario.summary
    before = advisor.advice
    assert before is not None and before.region == "tristable"
    assert before.observed_regime == "stick_slip" and before.level is Level.ERROR
    assert before.recommendation is not None
    target = before.recommendation.command

    ros.spin_for(0.2)  # the scenario's last commands reach everyone
    applied_from = len(ros.commands)
    regimes_from = len(ros.regimes)
    assert advisor.set_parameters([Parameter("auto_apply", value=True)])[0].successful
    ros.spin_until(
        lambda: bool(ros.regimes) and ros.regimes[-1] == "constant_rotation", timeout=60.0
    )
    ros.spin_until(lambda: advisor.advice is not None and advisor.advice.level is Level.OK)

    observed = [r for r in ros.regimes if r != "transient"]
    sequence = [r for k, r in enumerate(observed) if k == 0 or r != observed[k - 1]]
    # from rest the bit is stuck until the string has wound up; then stick-slip until the
    # advisor's torque removes every attractor but constant rotation
    assert sequence == ["bit_sticking", "stick_slip", "constant_rotation"]
    assert "stick_slip" in ros.regimes[:regimes_from]
    final = advisor.advice
    assert final is not None and final.region == "monostable_rotation"
    assert final.command == target  # the advisor stopped at its recommendation
    assert final.monostable_margin_nm >= 100.0 - 1e-6
    assert final.monostable_margin_n >= 1000.0 - 1e-3
    applied = [(a, v) for a, v in ros.commands[applied_from:] if v not in (TORQUE_NM, WOB_N)]
    torques = [TORQUE_NM] + [v for a, v in applied]  # (the scenario's last hold dropped)
    assert torques[-1] == target.surface_torque_nm
    steps = [b - a for a, b in itertools.pairwise(torques)]
    assert len(steps) >= 5 and all(0.0 < s <= 2.0 * rate_nm_s / rate_hz + 1e-9 for s in steps)
    assert all(a == "surface_torque" for a, _ in applied)  # the WOB is kept


def test_main_job_prints_what_the_advisor_said(tmp_path: Path, ros_domain_id: int) -> None:
    """The main job with a short WOB step (eps 150 -> 190: monostable rotation, then only
    sticking possible): the advisor runs with it and the job prints its changes."""
    profile = {
        "name": "short_step",
        "simulator": {"n_pipes": 1, "initial_state": "rotating", "publish_rate_hz": 20.0},
        "commands": {
            "surface_torque_nm": [[0.0, TORQUE_NM]],
            "wob_n": [[0.0, SCALE.wob_to_si(150.0)], [10.0, SCALE.wob_to_si(150.0)],
                      [10.0, SCALE.wob_to_si(190.0)]],
        },
        "duration_s": 100.0,
    }
    path = tmp_path / "short_step.yaml"
    path.write_text(yaml.safe_dump(profile))
    summary = tmp_path / "scenario_summary.json"
    result = subprocess.run(
        [sys.executable, "-P", "-m", "drillstring_twin.nodes.main_job", "--scenario", str(path),
         "--real-time-factor", "20.0", "--summary-json", str(summary), "--bag", ""],
        capture_output=True, text=True, timeout=180, check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stdout
    said = json.loads((tmp_path / "advisor_summary.json").read_text())["changes"]
    # (discovery between the processes can take a few seconds on a loaded machine: the
    # advisor may learn the pipe count only after the step)
    assert said[0]["level"] == "STALE" and "waiting for joint_states" in said[0]["message"]
    assert said[-1]["region"] == "monostable_sticking" and said[-1]["level"] == "ERROR"
    assert said[-1]["wob_n"] == pytest.approx(SCALE.wob_to_si(190.0))
    assert "Advisor (multistability_advisor):" in result.stdout
    assert "Final advisory: ERROR monostable_sticking" in result.stdout


# -- the twin's model parameters (/diagnostics) -------------------------------------------
def test_a_twin_with_other_model_parameters_gives_an_error_naming_them(
    ros: Harness, shipped: str
) -> None:
    """The advisor on defaults, the twin on mu_sb = 0.81 (the reported bug: it said
    'tristable, raise the surface torque to 3571.03 N m' from mu_sb = 0.8 files)."""
    ros.advisor(boundaries_path=shipped)
    advisory = ros.pipe_count(1)
    assert advisory["twin_model_parameters"] == "unknown"
    assert advisory["level"] is Level.WARN  # not silently OK: it says why
    assert "model parameters are not known yet" in advisory["message"]

    advisory = ros.advisory_after(lambda: ros.twin_model(mu_sb=0.81),
                                  lambda a: a["level"] is Level.ERROR, repeat=True)
    difference = "mu_sb: twin 0.81, advisor 0.8, boundary files 0.8"
    assert difference in advisory["message"]
    assert advisory["twin_model_parameters"] == difference
    assert advisory["region"] == "unknown" and advisory["recommendation"] == "none"
    assert "raise the surface torque" not in advisory["message"]

    advisory = ros.twin_matches()  # the twin back on the advisor's parameters: recovered
    assert (advisory["level"], advisory["region"]) == (Level.WARN, "tristable")
    assert advisory["recommendation"] == "raise_torque"


def test_a_real_simulator_on_other_parameters_is_caught_end_to_end(
    ros: Harness, shipped: str
) -> None:
    simulator = SimulatorNode(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {
            "n_pipes": 1, "mu_sb": 0.81, "publish_rate_hz": 20.0, "real_time_factor": 1.0,
        }.items()
    ])
    ros.add(simulator)
    simulator.start()
    advisor = ros.advisor(boundaries_path=shipped)

    def said(text: str) -> bool:
        return advisor.advice is not None and text in advisor.advice.message

    ros.spin_until(lambda: said("mu_sb: twin 0.81, advisor 0.8, boundary files 0.8"),
                   timeout=30.0)
    assert advisor.advice is not None and advisor.advice.level is Level.ERROR
    assert advisor.advice.n_pipes == 1 and advisor.advice.recommendation is None
    assert said("from drillstring_simulator: model parameters")
    assert simulator.set_parameters([Parameter("mu_sb", value=0.8)])[0].successful
    ros.spin_until(lambda: advisor.advice is not None and advisor.advice.region == "tristable",
                   timeout=30.0)
    assert not said("other model parameters")


def test_a_speed_driven_twin_gets_no_torque_advice(ros: Harness, shipped: str) -> None:
    """The advice is for the torque-driven model: a twin on its top drive's speed loop is
    an error naming the drive, with no recommendation (closed-loop advice: issue 12)."""
    simulator = SimulatorNode(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {
            "drive_mode": "speed", "initial_surface_speed_rad_s": 5.0,
            "publish_rate_hz": 20.0, "real_time_factor": 1.0,
        }.items()
    ])
    ros.add(simulator)
    simulator.start()
    advisor = ros.advisor(boundaries_path=shipped)
    ros.spin_until(lambda: advisor.advice is not None and "drive_mode" in advisor.advice.message,
                   timeout=30.0)
    assert advisor.advice is not None and advisor.advice.level is Level.ERROR
    assert "the twin is driven by 'speed'" in advisor.advice.message
    assert advisor.advice.recommendation is None and advisor.advice.region == "unknown"


# -- start-up values ----------------------------------------------------------------------
@pytest.mark.parametrize(("override", "expected"), [
    ("boundaries_path:=", "invalid arguments"),  # an empty value: rcl refuses to parse it
    ("boundaries_path:=''", "boundaries_path must not be empty"),
    ("margin_torque_nm:=abc", "expecting type 'DOUBLE'"),
    ("margin_torque_nm:=.nan", "margin_torque_nm out of range"),
    ("history_limit:=1", "history_limit out of range"),
])
def test_bad_start_up_values_exit_2_with_a_message(
    ros_domain_id: int, override: str, expected: str
) -> None:
    advisor = Path(sys.executable).parent / "advisor"  # the console script
    result = subprocess.run(
        [str(advisor), "--ros-args", "-p", override], capture_output=True, text=True,
        timeout=120, check=False,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                 ROS_DOMAIN_ID=str(ros_domain_id)),
    )
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert expected in result.stderr


# -- joint_states from two twins ----------------------------------------------------------
def test_two_twins_on_one_joint_states_do_not_flip_the_pipe_count(
    ros: Harness, shipped: str
) -> None:
    advisor = ros.advisor(boundaries_path=shipped)
    ros.twin_matches()
    ros.pipe_count(1)
    other = ros.add(Node("drillstring_simulator", context=ros.context))
    other_pub = other.create_publisher(JointState, "joint_states", STATE_QOS)
    advisory = ros.advisory_after(lambda: None, lambda a: a["joint_states_publishers"] == "2")
    assert advisory["level"] is Level.WARN and "2 publishers on joint_states" in advisory["message"]

    def sample(publisher: Any, n_pipes: int) -> None:
        """One joint_states sample read by the advisor (published until it is read)."""
        before = advisor.pipes.samples
        for _ in range(100):
            publisher.publish(JointState(name=disk_names(n_pipes)))
            ros.spin_for(0.06)
            if advisor.pipes.samples > before:
                return
        raise AssertionError("the advisor read no joint_states sample")

    sample(other_pub, 3)  # at first, a pipe count change like any other
    start = len(ros.advisories)
    for publisher, n_pipes in [(ros.joints_pub, 1), (other_pub, 3)] * 4:
        sample(publisher, n_pipes)
    ros.spin_until(lambda: any(a["level"] is Level.ERROR for a in ros.advisories[start:]))
    after = ros.advisories[start:]
    assert {a["n_pipes"] for a in after} == {"3"}  # held: no flip-flop
    conflict = next(a for a in after if a["level"] is Level.ERROR)
    assert "joint_states names alternate between 1 and 3 pipes (2 publishers" in (
        conflict["message"]
    )
    assert conflict["recommendation"] == "none" and conflict["pipe_count_conflicts"] == "1"

    other.destroy_publisher(other_pub)  # the second twin goes
    ros.advisory_after(lambda: None, lambda a: a["joint_states_publishers"] == "1")
    for _ in range(advisor.pipes.window):
        sample(ros.joints_pub, 1)
    advisory = ros.advisory_after(lambda: None, lambda a: a["n_pipes"] == "1")
    assert (advisory["level"], advisory["region"]) == (Level.WARN, "tristable")
    assert advisory["pipe_count_conflicts"] == "1"


# -- bounded memory -----------------------------------------------------------------------
def test_the_change_history_is_bounded_and_counts_what_it_drops(
    ros: Harness, shipped: str, tmp_path: Path
) -> None:
    summary = tmp_path / "advisor_summary.json"
    node = ros.advisor(boundaries_path=shipped, history_limit=4, summary_json=str(summary))
    ros.twin_matches()
    ros.pipe_count(1)
    before = node.history.total
    for k in range(10):
        regime = "stick_slip" if k % 2 == 0 else "constant_rotation"
        ros.advisory_after(lambda r=regime: ros.regime_pub.publish(String(data=r)),
                           lambda a, r=regime: a["observed_regime"] == r)
    assert node.history.total == before + 10  # each regime change changed the level
    advisory = ros.advisory_after(lambda: None, lambda a: a["history_changes"] == str(
        before + 10))
    assert advisory["history_dropped"] == str(before + 10 - 4)
    text = node.report()
    assert f"... {before + 6} changes dropped (bounded memory) ..." in text
    record = json.loads(summary.read_text())
    assert len(record["changes"]) == 4 and record["changes_dropped"] == before + 6
    assert record["changes"][0]["level"] == "STALE"  # the first ones are kept
    assert record["changes"][-1]["observed_regime"] == "constant_rotation"
