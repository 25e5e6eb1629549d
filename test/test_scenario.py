"""Scenario profiles, the regime summary, and the main job end to end (simulator and
scenario as processes talking over DDS)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from drillstring_twin.bags.info import bag_info
from drillstring_twin.model import DrillString, ModelParameters, SIScale, equilibrium_branch
from drillstring_twin.nodes.scenario import (
    Breakpoints,
    ProfileError,
    ScenarioProfile,
    format_summary,
    regime_visits,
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
        ({"commands": {"wob_n": [[0.0, 1.0]]}}, "exactly surface_torque_nm and wob_n"),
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
    torque = set(profile.surface_torque_nm.values)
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
    """A short WOB step (eps 150 -> 190) through the real processes."""
    profile = {
        "name": "short_step",
        "simulator": {"n_pipes": 1, "initial_state": "rotating", "publish_rate_hz": 20.0},
        "commands": {
            "surface_torque_nm": [[0.0, 3191.2]],
            "wob_n": [[0.0, SCALE.wob_to_si(150.0)], [10.0, SCALE.wob_to_si(150.0)],
                      [10.0, SCALE.wob_to_si(190.0)]],
        },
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
    sticking = record["regimes"][-1]
    assert sticking["wob_n_start"] == pytest.approx(SCALE.wob_to_si(190.0))
    assert "Final regime: bit_sticking" in result.stdout
    assert "running from t = 0.000 s" in result.stdout  # it started paused, then resumed
