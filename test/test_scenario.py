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
