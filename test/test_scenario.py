"""Scenario profiles, the regime summary, and the main job end to end (simulator and
scenario as processes talking over DDS)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from ros_harness import RosHarness

from drillstring_twin.bags.info import bag_info
from drillstring_twin.model import DrillString, ModelParameters, SIScale, equilibrium_branch
from drillstring_twin.nodes.scenario import format_summary, regime_visits
from drillstring_twin.nodes.scenario_profile import (
    Breakpoints,
    ProfileError,
    ScenarioProfile,
    resolve_profile,
)

SCALE = SIScale()


def test_breakpoints_interpolate_hold_and_step() -> None:
    wob = Breakpoints.parse("wob_n", [[0, 10.0], [10, 20.0], [10, 50.0], [20, 50.0], [30, 0.0]])
    assert wob.value_at(-1.0) == 10.0
    assert wob.value_at(5.0) == pytest.approx(15.0)
    assert wob.value_at(9.999) == pytest.approx(19.999)
    assert wob.value_at(10.0) == 50.0  # the step takes effect at its time
    assert wob.value_at(15.0) == 50.0
    assert wob.value_at(25.0) == pytest.approx(25.0)
    assert wob.value_at(99.0) == 0.0


@pytest.mark.parametrize(
    ("raw", "reason"),
    [
        ([], "non-empty"),
        ([[1.0, 2.0]], "start at time 0"),
        ([[0.0, 1.0], [5.0, 1.0], [4.0, 1.0]], "must not decrease"),
        ([[0.0, 1.0], [5.0, 1.0], [5.0, 2.0], [5.0, 3.0]], "more than twice"),
        ([[0.0, "heavy"]], "must be a number"),
        ([[0.0, math.nan]], "finite"),
        ([[0.0, 1.0, 2.0]], "pair"),
    ],
)
def test_bad_breakpoints_are_refused(raw: object, reason: str) -> None:
    with pytest.raises(ProfileError, match=reason):
        Breakpoints.parse("wob_n", raw)


def _profile(**changes: object) -> dict[str, object]:
    data: dict[str, object] = {
        "name": "t",
        "commands": {"surface_torque_nm": [[0.0, 3191.2]], "wob_n": [[0.0, 2.0e4]]},
        "duration_s": 10.0,
    }
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"speed": 3}, "unknown profile keys"),
        ({"commands": {"wob_n": [[0.0, 1.0]]}}, "either surface_torque_nm or surface_speed_rad_s"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0]]}}, "must give wob_n"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0]], "wob_n": [[0.0, 1.0]],
                       "rpm": [[0.0, 1.0]]}}, "unknown commands rpm"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0]], "wob_n": [[0.0, -1.0]]}},
         "negative"),
        ({"duration_s": 0.0}, "must be > 0"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0], [20.0, 2.0]], "wob_n": [[0.0, 1.0]]}},
         "cover every breakpoint"),
        ({"simulator": {"n_pipes": [1, 2]}}, "scalar"),
    ],
)
def test_bad_profiles_are_refused(changes: dict[str, object], reason: str) -> None:
    with pytest.raises(ProfileError, match=reason):
        ScenarioProfile.from_mapping(_profile(**changes))


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"commands": {"surface_torque_nm": [[0.0, 1.0]], "wob_n": [[0.0, 1.0], [5.0, "x"]]}},
         "commands.wob_n[1].value"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0], [-1.0, 1.0]], "wob_n": [[0.0, 1.0]]}},
         "commands.surface_torque_nm[1].time"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0]], "wob_n": [[0.0, 1.0], [1.0, -5.0]]}},
         "commands.wob_n[1].value"),
        ({"commands": {"surface_torque_nm": [[0.0, 10**400]], "wob_n": [[0.0, 1.0]]}},
         "commands.surface_torque_nm[0].value"),
        ({"commands": {"surface_torque_nm": [[0.0, 1.0]], "wob_n": [7]}}, "commands.wob_n[0]"),
        ({"duration_s": "long"}, "duration_s"),
        ({"simulator": {"n_pipes": {"a": 1}}}, "simulator.n_pipes"),
        ({"name": ["a", "b"]}, "name"),
        ({"commands": None}, "commands"),
    ],
)
def test_a_bad_field_is_named_with_its_file(
    tmp_path: Path, changes: dict[str, object], field: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_profile(**changes)))
    with pytest.raises(ProfileError) as caught:
        ScenarioProfile.load(path)
    assert (caught.value.path, caught.value.field) == (path, field)
    assert str(caught.value).startswith(f"{path}: {field}: ")


@pytest.mark.parametrize(
    "content",
    [
        b"\xff\xfe\x00garbage\x80",  # not UTF-8
        b"commands: [unclosed",  # not YAML
        b"- just\n- a list\n",  # not a mapping
        b"",  # empty
        b"[" * 5000 + b"]" * 5000,  # nested beyond the parser's depth
        b"commands: {surface_torque_nm: [[0, 1]], wob_n: [[0, 1]]}\n\tduration_s: 3",
    ],
)
def test_a_damaged_file_gives_a_profile_error_naming_it(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "damaged.yaml"
    path.write_bytes(content)
    with pytest.raises(ProfileError) as caught:
        ScenarioProfile.load(path)
    assert caught.value.path == path
    assert str(caught.value).startswith(f"{path}: ")


def test_a_missing_profile_is_a_profile_error(tmp_path: Path) -> None:
    with pytest.raises(ProfileError) as caught:
        ScenarioProfile.load(tmp_path / "none.yaml")
    assert caught.value.path == tmp_path / "none.yaml" and caught.value.field is None
    with pytest.raises(ProfileError, match="no profile"):
        resolve_profile("no_such_scenario")


def test_the_scenario_node_refuses_a_bad_profile_with_exit_2(
    tmp_path: Path, ros_domain_id: int
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_profile(duration_s=-1.0)))
    result = subprocess.run(
        [sys.executable, "-P", "-m", "drillstring_twin.nodes.scenario", "--ros-args",
         "-p", f"profile:={path}"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert f"{path}: duration_s: " in result.stderr
    assert "Traceback" not in result.stderr
    result = subprocess.run(
        [sys.executable, "-P", "-m", "drillstring_twin.nodes.scenario", "--ros-args",
         "-p", "command_rate_hz:=0.0"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert "command_rate_hz" in result.stderr and "Traceback" not in result.stderr
    result = subprocess.run(
        [sys.executable, "-P", "-m", "drillstring_twin.nodes.scenario", "--ros-args",
         "-p", "profile:=soft_torque_demo", "-p", "simulator_node:=no such node"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert "no such node/set_parameters" in result.stderr and "Traceback" not in result.stderr


def test_main_job_sets_its_rates_and_lets_the_profile_and_user_override() -> None:
    from drillstring_twin.nodes.main_job import (
        JOB_COMMAND_RATE_HZ,
        JOB_PUBLISH_RATE_HZ,
        job_processes,
        simulator_arguments,
    )

    profile = ScenarioProfile.from_mapping(_profile())

    def rate(arguments: list[str]) -> str:
        values = [a.split(":=")[1] for a in arguments if a.startswith("publish_rate_hz:=")]
        return values[-1]  # the last one wins

    assert rate(simulator_arguments(profile, 16.7, [])) == repr(JOB_PUBLISH_RATE_HZ)
    own = ScenarioProfile.from_mapping(_profile(simulator={"publish_rate_hz": 50.0}))
    assert rate(simulator_arguments(own, 16.7, [])) == "50.0"
    assert rate(simulator_arguments(own, 16.7, ["publish_rate_hz:=100.0"])) == "100.0"
    processes = {p.name: p for p in job_processes(Path("p.yaml"), profile, 16.7, "", [])}
    assert f"command_rate_hz:={JOB_COMMAND_RATE_HZ!r}" in processes["scenario"].argv


def test_default_profile_sweeps_through_the_multistable_window(repo_root: Path) -> None:
    profile = ScenarioProfile.load(repo_root / "config" / "scenarios" / "default.yaml")
    assert profile.drive_command == "surface_torque_nm" and profile.drive_mode == "torque"
    torque = set(profile.drive.values)
    assert len(torque) == 1
    ups = SCALE.torque_from_si(torque.pop())
    system = DrillString(ModelParameters(n_pipes=int(profile.simulator["n_pipes"])))
    branch = equilibrium_branch(system, "eps", ups, (100.0, 250.0))
    special = {point.type: SCALE.wob_to_si(point.value) for point in branch.special_points}
    wob = profile.wob_n.values
    # it starts and ends below BEB (rotation only) and goes beyond F1 (sticking only)
    assert wob[0] < special["BEB"] and wob[-1] < special["BEB"]
    assert max(wob) > special["F1"]
    assert profile.simulator["initial_state"] == "rotating"
    assert 600.0 <= profile.duration_s <= 1500.0


def test_every_packaged_profile_loads(repo_root: Path) -> None:
    paths = sorted((repo_root / "config" / "scenarios").glob("*.yaml"))
    assert paths
    for path in paths:
        ScenarioProfile.load(path)


def test_regime_visits_merge_repeats_and_carry_the_commands() -> None:
    profile = ScenarioProfile.from_mapping(
        _profile(commands={"surface_torque_nm": [[0.0, 3000.0]],
                           "wob_n": [[0.0, 0.0], [10.0, 1000.0]]})
    )
    visits = regime_visits(
        profile,
        [(0.0, "constant_rotation"), (2.0, "constant_rotation"), (4.0, "transient"),
         (6.0, "bit_sticking")],
        end_s=10.0,
    )
    assert [(v.regime, v.start_s, v.end_s) for v in visits] == [
        ("constant_rotation", 0.0, 4.0), ("transient", 4.0, 6.0), ("bit_sticking", 6.0, 10.0)
    ]
    assert visits[1].wob_n_start == pytest.approx(400.0)
    assert visits[1].wob_n_end == pytest.approx(600.0)
    text = format_summary(profile, visits, wall_s=2.0)
    assert "real-time factor 5" in text
    assert "Final regime: bit_sticking" in text


def test_main_job_runs_simulator_and_scenario(tmp_path: Path, ros_domain_id: int) -> None:
    """A short WOB step (eps 150 -> 190) and a live parameter change through the real
    processes."""
    profile = {
        "name": "short_step",
        "simulator": {"n_pipes": 1, "initial_state": "rotating", "publish_rate_hz": 20.0},
        "commands": {
            "surface_torque_nm": [[0.0, 3191.2]],
            "wob_n": [[0.0, SCALE.wob_to_si(150.0)], [10.0, SCALE.wob_to_si(150.0)],
                      [10.0, SCALE.wob_to_si(190.0)]],
        },
        "parameters": [{"time_s": 5.0, "set": {"max_wob_n": 140000.0}}],  # a live limit
        "duration_s": 150.0,
    }
    path = tmp_path / "short_step.yaml"
    path.write_text(yaml.safe_dump(profile))
    summary = tmp_path / "summary.json"
    result = subprocess.run(
        [sys.executable, "-P", "-m", "drillstring_twin.nodes.main_job", "--scenario", str(path),
         "--real-time-factor", "50.0", "--summary-json", str(summary),
         "--bag", str(tmp_path / "run_bag")],
        capture_output=True, text=True, timeout=180, check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Traceback" not in result.stdout
    # the run was recorded from its start (the scenario waited for the recorder)
    assert f"main job: bag {tmp_path / 'run_bag'}" in result.stdout
    assert (tmp_path / "run_bag.png").stat().st_size > 10_000
    info = bag_info(tmp_path / "run_bag")
    counts = {topic.name: topic.message_count for topic in info.topics}
    assert counts["/joint_states"] >= 0.99 * 150.0 * 20.0
    assert counts["/cmd/wob"] > 0 and counts["/clock"] > 0
    assert [span.regime for span in info.regimes][-1] == "bit_sticking"
    record = json.loads(summary.read_text())
    regimes = [visit["regime"] for visit in record["regimes"]]
    assert regimes[0] == "constant_rotation"
    assert regimes[-1] == "bit_sticking"
    assert record["simulated_s"] == pytest.approx(150.0)
    # the simulator took the live change and runs with the profile's simulator settings
    [change] = record["parameter_changes"]
    assert (change["name"], change["value"], change["status"]) == ("max_wob_n", 140000.0, "applied")
    assert change["sent_s"] >= 5.0  # (how much later depends on the machine's load)
    assert record["simulator_differences"] == []
    sticking = record["regimes"][-1]
    assert sticking["wob_n_start"] == pytest.approx(SCALE.wob_to_si(190.0))
    assert "Final regime: bit_sticking" in result.stdout
    assert "running from t = 0.000 s" in result.stdout  # it started paused, then resumed


# -- speed-driven profiles and timed parameter changes ------------------------------------


def _speed_profile(**changes: object) -> dict[str, object]:
    data: dict[str, object] = {
        "name": "s",
        "commands": {"surface_speed_rad_s": [[0.0, 5.236]], "wob_n": [[0.0, 5.0e4]]},
        "parameters": [{"time_s": 2.0, "set": {"top_drive_controller": "soft_torque"}}],
        "duration_s": 10.0,
    }
    data.update(changes)
    return data


def test_a_speed_profile_commands_the_surface_speed() -> None:
    profile = ScenarioProfile.from_mapping(
        _speed_profile(commands={"surface_speed_rad_s": [[0.0, 0.0], [4.0, 8.0]],
                                 "wob_n": [[0.0, 5.0e4]]})
    )
    assert (profile.drive_mode, profile.drive_command) == ("speed", "surface_speed_rad_s")
    assert profile.commands_at(1.0) == pytest.approx((2.0, 5.0e4))
    [change] = profile.parameter_changes
    assert (change.time_s, change.values) == (2.0, {"top_drive_controller": "soft_torque"})
    visits = regime_visits(profile, [(0.0, "transient"), (2.0, "stick_slip")], end_s=4.0)
    assert (visits[1].surface_speed_rad_s_start, visits[1].surface_speed_rad_s_end) == (4.0, 8.0)
    assert visits[1].surface_torque_nm_start is None
    assert "speed  4.000 ->  8.000 rad/s" in format_summary(profile, visits, wall_s=1.0)


_SPEED = "commands.surface_speed_rad_s"


@pytest.mark.parametrize(
    ("changes", "field", "reason"),
    [
        ({"commands": {"surface_speed_rad_s": [[0.0, -1.0]], "wob_n": [[0.0, 1.0]]}},
         f"{_SPEED}[0].value", "must not be negative"),
        ({"commands": {"surface_speed_rad_s": [[0.0, math.inf]], "wob_n": [[0.0, 1.0]]}},
         f"{_SPEED}[0].value", "finite"),
        ({"commands": {"surface_speed_rad_s": [[0.0, "50 rpm"]], "wob_n": [[0.0, 1.0]]}},
         f"{_SPEED}[0].value", "must be a number"),
        ({"commands": {"surface_speed_rad_s": 5.0, "wob_n": [[0.0, 1.0]]}},
         _SPEED, "non-empty list"),
        ({"commands": {"surface_speed_rad_s": [[0.0, 1.0]], "surface_torque_nm": [[0.0, 1.0]],
                       "wob_n": [[0.0, 1.0]]}}, "commands", "both surface_torque_nm and"),
        ({"parameters": {"time_s": 1.0}}, "parameters", "must be a list"),
        ({"parameters": [{"time_s": 1.0}]}, "parameters[0]", "exactly time_s and set"),
        ({"parameters": [{"time_s": 1.0, "set": {"a": 1}, "when": 2}]}, "parameters[0]",
         "exactly time_s and set"),
        ({"parameters": [{"time_s": "soon", "set": {"a": 1}}]}, "parameters[0].time_s",
         "must be a number"),
        ({"parameters": [{"time_s": -1.0, "set": {"a": 1}}]}, "parameters[0].time_s",
         "must be >= 0 and before the end"),
        ({"parameters": [{"time_s": 10.0, "set": {"a": 1}}]}, "parameters[0].time_s",
         "before the end of the profile (10)"),
        ({"parameters": [{"time_s": 3.0, "set": {"a": 1}}, {"time_s": 3.0, "set": {"b": 1}}]},
         "parameters[1].time_s", "later than the entry before"),
        ({"parameters": [{"time_s": 3.0, "set": {"a": 1}}, {"time_s": 2.0, "set": {"b": 1}}]},
         "parameters[1].time_s", "later than the entry before"),
        ({"parameters": [{"time_s": 1.0, "set": {}}]}, "parameters[0].set",
         "at least one parameter"),
        ({"parameters": [{"time_s": 1.0, "set": "soft_torque"}]}, "parameters[0].set",
         "must map parameter names"),
        ({"parameters": [{"time_s": 1.0, "set": {"gains": [1, 2]}}]},
         "parameters[0].set.gains", "scalar values"),
        ({"parameters": [{"time_s": 1.0, "set": {"kp": math.nan}}]},
         "parameters[0].set.kp", "finite"),
        ({"simulator": {"real_time_factor": math.inf}}, "simulator.real_time_factor", "finite"),
    ],
)
def test_a_bad_speed_command_or_parameter_change_is_refused_by_name(
    changes: dict[str, object], field: str, reason: str
) -> None:
    with pytest.raises(ProfileError) as caught:
        ScenarioProfile.from_mapping(_speed_profile(**changes))
    assert caught.value.field == field
    assert reason in caught.value.reason


def _play_through_the_model(profile: ScenarioProfile, dt_s: float = 0.1) -> np.ndarray:
    """(time s, bit speed rpm) of the profile played on the model of its rig, switching the
    top drive's controller at the profile's parameter changes (as the simulator would)."""
    from drillstring_twin.model import HybridState, SpeedPoint, Stepper, initial_state, load_rig
    from drillstring_twin.resources import config_file

    rig = load_rig(config_file("rigs", f"{profile.simulator['rig']}.yaml"))
    scale = rig.si_scale()
    switches = {c.time_s: str(c.values["top_drive_controller"]) for c in profile.parameter_changes}

    def loop(controller: str) -> Any:
        return rig.design_top_drive(controller).speed_loop(scale)

    def point(t: float) -> SpeedPoint:
        speed, wob = profile.commands_at(t)
        return SpeedPoint(scale.speed_from_si(speed), scale.wob_from_si(wob))

    first = str(profile.simulator["top_drive_controller"])
    system = DrillString(rig.model_parameters(), loop(first))
    stepper = Stepper(system, initial_state(system, point(0.0), "rest"))
    rows = []
    for k in range(round(profile.duration_s / dt_s)):
        t = round(k * dt_s, 9)
        if t in switches:
            system, y = stepper.system.switch_loop(stepper.state.y, loop(switches[t]))
            stepper = Stepper(system, HybridState(y, stepper.state.mode, stepper.state.time))
        stepper.advance(scale.time_from_si(dt_s), point(t))
        bit = scale.speed_to_si(float(system.bit_speed(stepper.state.y)))
        rows.append((t + dt_s, bit * 60.0 / (2.0 * math.pi)))
    return np.array(rows)


def test_the_soft_torque_demo_loads_and_does_what_its_comments_say(repo_root: Path) -> None:
    from drillstring_twin.model import CONTROLLERS

    profile = ScenarioProfile.load(resolve_profile("soft_torque_demo"))
    assert profile.drive_mode == "speed"
    assert profile.simulator == {
        "drive_mode": "speed", "rig": "land_3000m", "top_drive_controller": "stiff_pi"
    }
    assert [(c.time_s, c.values) for c in profile.parameter_changes] == [
        (150.0, {"top_drive_controller": "soft_torque"}),
        (300.0, {"top_drive_controller": "z_torque"}),
    ]
    assert {str(c.values["top_drive_controller"]) for c in profile.parameter_changes} < set(
        CONTROLLERS
    )
    assert profile.commands_at(100.0) == pytest.approx((50.0 * 2.0 * math.pi / 60.0, 5.0e4),
                                                       rel=1e-4)
    rows = _play_through_the_model(profile)
    t, rpm = rows[:, 0], rows[:, 1]

    def swing(start: float, end: float) -> float:
        stretch = rpm[(t > start) & (t <= end)]
        return float(stretch.max() - stretch.min())

    def stuck(start: float, end: float) -> bool:
        return bool(np.any(rpm[(t > start) & (t <= end)] < 1e-6))

    assert swing(60.0, 150.0) == pytest.approx(118.0, abs=1.0)  # stiff_pi: stick-slip
    assert stuck(60.0, 150.0)
    assert not stuck(160.0, 300.0) and swing(200.0, 300.0) < 1.0  # soft_torque: rotation
    assert stuck(300.0, 333.0)  # the connection stops the bit
    assert not stuck(335.0, 450.0) and swing(360.0, 450.0) < 2.0  # z_torque restarts it


def test_the_main_job_refuses_a_speed_profile(capsys: pytest.CaptureFixture[str]) -> None:
    from drillstring_twin.nodes.main_job import main as main_job

    assert main_job(["--scenario", "soft_torque_demo", "--bag", ""]) == 2
    assert "runs torque-driven profiles only" in capsys.readouterr().err


# -- the node against a fake simulator on a controlled clock ------------------------------


class FakeSimulator:
    """A node named like the simulator: it takes the speed and WOB commands, publishes a
    regime, and offers rclpy's parameter services on ``top_drive_controller`` (refusing
    names it does not know), recording the simulated time of every change request."""

    def __init__(self, harness: RosHarness, now: list[float]) -> None:
        from rcl_interfaces.msg import SetParametersResult
        from rclpy.node import Node
        from std_msgs.msg import Float64, String

        from drillstring_twin.model import CONTROLLERS
        from drillstring_twin.nodes.interface import (
            COMMAND_QOS,
            LATCHED_QOS,
            REGIME_TOPIC,
            SIMULATOR_NODE_NAME,
            SURFACE_SPEED_TOPIC,
            WOB_TOPIC,
        )

        self.node = Node(SIMULATOR_NODE_NAME, context=harness.context)
        self.node.declare_parameter("drive_mode", "speed")
        self.node.declare_parameter("rig", "paper")
        self.node.declare_parameter("top_drive_controller", "stiff_pi")
        self.requests: list[tuple[float, str, object]] = []
        self.speeds: list[float] = []
        self.wobs: list[float] = []

        def check(parameters: list[Any]) -> Any:
            for parameter in parameters:
                self.requests.append((now[0], parameter.name, parameter.value))
                if parameter.value not in CONTROLLERS:
                    return SetParametersResult(
                        successful=False, reason=f"{parameter.name} must be one of "
                        f"{', '.join(CONTROLLERS)}; got {parameter.value!r}"
                    )
            return SetParametersResult(successful=True)

        self.node.add_on_set_parameters_callback(check)
        self.node.create_subscription(
            Float64, SURFACE_SPEED_TOPIC, lambda m: self.speeds.append(m.data), COMMAND_QOS
        )
        self.node.create_subscription(
            Float64, WOB_TOPIC, lambda m: self.wobs.append(m.data), COMMAND_QOS
        )
        regime = self.node.create_publisher(String, REGIME_TOPIC, LATCHED_QOS)
        regime.publish(String(data="stick_slip"))
        harness.executor.add_node(self.node)


def test_the_scenario_node_commands_speed_and_changes_parameters_on_simulated_time(
    tmp_path: Path, ros_domain_id: int
) -> None:
    """Speed commands at each tick of the simulated clock; the parameter changes reach the
    (fake) simulator at their simulated times; the refused one is reported, exit code 1."""
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from drillstring_twin.nodes.interface import CLOCK_QOS, SURFACE_TORQUE_TOPIC
    from drillstring_twin.nodes.scenario import ScenarioNode

    profile = tmp_path / "switches.yaml"
    profile.write_text(yaml.safe_dump({
        "simulator": {"drive_mode": "speed", "rig": "land_3000m", "n_pipes": 4},
        "commands": {"surface_speed_rad_s": [[0.0, 0.0], [3.0, 3.0]], "wob_n": [[0.0, 1.0e4]]},
        "parameters": [
            {"time_s": 1.0, "set": {"top_drive_controller": "soft_torque"}},
            {"time_s": 2.0, "set": {"top_drive_controller": "bang_bang"}},
        ],
        "duration_s": 3.0,
    }))
    summary = tmp_path / "summary.json"
    harness = RosHarness(ros_domain_id)
    now = [0.0]  # the simulated time the test has published on /clock
    try:
        simulator = FakeSimulator(harness, now)
        clock = harness.probe.create_publisher(Clock, "/clock", CLOCK_QOS)
        node = ScenarioNode(context=harness.context, parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("profile", value=str(profile)),
            Parameter("command_rate_hz", value=10.0),
            Parameter("simulator_pause_service", value=""),
            Parameter("summary_json", value=str(summary)),
        ])
        harness.executor.add_node(node)

        def settled() -> bool:
            answered = node.simulator_parameters.waiting == 0
            return answered and bool(simulator.speeds) and simulator.speeds[-1] >= now[0] - 1e-9

        clock.publish(Clock(clock=Time(sec=0, nanosec=0)))
        # the scenario started (the commands at time 0) and has the fake's latched regime,
        # whenever discovery delivers it: the clock stands still until then
        harness.spin_until(lambda: settled() and bool(node.regime_changes))
        assert node.regime_changes == [(0.0, "stick_slip")]
        for step in range(1, 31):  # 0.1 s of simulated time per step, one command tick each
            now[0] = step / 10.0
            clock.publish(Clock(clock=Time(sec=step // 10, nanosec=step % 10 * 100_000_000)))
            harness.spin_until(lambda: settled() or node.finished)
        # the commands at the end (3 s) are published as the node finishes
        harness.spin_until(lambda: node.finished and len(simulator.wobs) == 31)

        assert simulator.speeds == pytest.approx([k / 10.0 for k in range(31)])
        assert set(simulator.wobs) == {1.0e4} and len(simulator.wobs) == 31
        assert harness.probe.count_publishers(SURFACE_TORQUE_TOPIC) == 0
        assert simulator.requests == [
            (1.0, "top_drive_controller", "soft_torque"),
            (2.0, "top_drive_controller", "bang_bang"),
        ]
        assert simulator.node.get_parameter("top_drive_controller").value == "soft_torque"
        applied, refused = node.simulator_parameters.outcomes
        assert (applied.status, applied.sent_s) == ("applied", pytest.approx(1.0))
        assert (refused.status, refused.sent_s) == ("refused", pytest.approx(2.0))
        assert "must be one of stiff_pi, soft_torque, z_torque; got 'bang_bang'" in refused.reason
        assert sorted(node.simulator_parameters.differences) == [
            "drillstring_simulator has no parameter n_pipes (profile: 4)",
            "drillstring_simulator has rig = 'paper', the profile 'land_3000m'",
        ]
        assert node.exit_code == 1
        assert "Parameter changes of the simulator" in node.summary
        assert "1 applied, 1 refused" in node.summary
        assert "Warning: drillstring_simulator has rig = 'paper'" in node.summary
        assert "Final regime: stick_slip" in node.summary
        record = json.loads(summary.read_text())
        assert record["drive_mode"] == "speed" and record["exit_code"] == 1
        assert record["parameter_change_counts"] == {"applied": 1, "refused": 1, "unanswered": 0}
        assert [c["status"] for c in record["parameter_changes"]] == ["applied", "refused"]
        assert record["regimes"][0]["surface_speed_rad_s_start"] == 0.0
        assert record["regimes"][0]["surface_torque_nm_start"] is None
    finally:
        harness.shutdown()


def test_a_change_without_the_simulators_service_is_refused(ros_domain_id: int) -> None:
    from drillstring_twin.nodes.scenario_parameters import SimulatorParameters
    from drillstring_twin.nodes.scenario_profile import ParameterChange

    harness = RosHarness(ros_domain_id)
    try:
        parameters = SimulatorParameters(
            harness.probe, "no_simulator", [ParameterChange(1.0, {"top_drive_controller": "z"})],
            {},
        )
        assert not parameters.ready()
        parameters.apply_due(0.5)
        assert parameters.outcomes == []  # not due yet
        parameters.apply_due(1.2)
        parameters.apply_due(1.3)  # sent once only
        [outcome] = parameters.outcomes
        assert (outcome.status, outcome.sent_s) == ("refused", 1.2)
        assert outcome.reason == "no service no_simulator/set_parameters"
        assert parameters.counts() == {"applied": 0, "refused": 1, "unanswered": 0}
    finally:
        harness.shutdown()


def test_main_job_without_a_summary_passes_an_empty_string_ros_can_parse() -> None:
    """``--summary-json ''`` (no summary): ``-p summary_json:=`` alone fails rcl's parsing,
    which ended the scenario at start (exit 2); the empty string is YAML's ``''``."""
    from drillstring_twin.nodes.main_job import job_processes

    path = resolve_profile("default")
    processes = {p.name: p for p in job_processes(path, ScenarioProfile.load(path), 16.7, "", [])}
    for name in ("scenario", "advisor"):
        assert "summary_json:=''" in processes[name].argv
        assert "summary_json:=" not in processes[name].argv
