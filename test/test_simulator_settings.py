"""The simulator's parameter table, its validation, the pipe-count change and the window
(no ROS needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    SIScale,
    change_pipe_count,
    stable_rotation,
)
from drillstring_twin.nodes.simulator_settings import (
    PARAMETER_SPECS,
    SimulatorSettings,
    default_values,
)
from drillstring_twin.nodes.simulator_window import SampleWindow


def test_config_file_holds_every_parameter_at_its_default(repo_root: Path) -> None:
    data = yaml.safe_load((repo_root / "config" / "simulator.yaml").read_text())
    values = data["/**"]["ros__parameters"]
    assert set(values) == set(PARAMETER_SPECS)
    for name, value in values.items():
        default = PARAMETER_SPECS[name].default
        assert type(value) is type(default), name  # 10 would be an integer to ROS
        assert value == default, name


def test_readme_documents_every_parameter(repo_root: Path) -> None:
    readme = (repo_root / "README.md").read_text()
    section = readme[readme.index("## ROS interface") :]
    section = section[: section.find("\n## ", 1)]
    for name in PARAMETER_SPECS:
        assert f"`{name}`" in section, name


def test_defaults_are_valid_and_match_the_paper() -> None:
    settings = SimulatorSettings.from_values(default_values())
    scale = SIScale()
    point = settings.operating_point(
        settings.initial_surface_torque_nm, settings.initial_wob_n
    )
    assert point.ups == pytest.approx(129.42, abs=0.01)  # Fig. 3
    assert point.eps == pytest.approx(174.72, abs=0.01)
    assert settings.publish_period_ns == 10_000_000
    assert settings.regime_samples == 2000
    assert settings.regime_stride == 10
    assert settings.scale == scale


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("gamma_p", 3, "of type float"),
        ("n_pipes", 2.0, "of type int"),
        ("publish_clock", 1, "of type bool"),
        ("real_time_factor", math.nan, "finite"),
        ("real_time_factor", -1.0, ">= 0"),
        ("n_pipes", 201, "<= 200"),
        ("zeta_r", -0.5, ">= 0"),
        ("beta_p", 0.0, "> 0"),  # within the descriptor range, refused by the model
        ("mu_cb", 0.85, "mu_sb"),
        ("initial_state", "spinning", "one of"),
        ("min_wob_n", 200000.0, "must not exceed max_wob_n"),
        ("regime_update_hz", 200.0, "must not exceed publish_rate_hz"),
        ("regime_window_s", 0.1, "two samples"),  # at 10 Hz below
        ("initial_wob_n", 2e5, "initial command"),
    ],
)
def test_invalid_values_are_refused_with_a_reason(name: str, value: object, reason: str) -> None:
    values = default_values()
    values[name] = value  # type: ignore[assignment]
    if name == "regime_window_s":
        values["publish_rate_hz"] = 10.0
        values["regime_update_hz"] = 10.0
    with pytest.raises(ParameterError, match=reason):
        SimulatorSettings.from_values(values)


def test_initial_states_exist_or_are_refused() -> None:
    values = default_values()
    values["initial_state"] = "rotating"
    settings = SimulatorSettings.from_values(values)
    state = settings.initial_hybrid_state(DrillString(settings.model))
    assert state.mode == Mode.SLIP_FORWARD
    values["initial_wob_n"] = SIScale().wob_to_si(190.0)  # above F1: no rotation left
    with pytest.raises(ParameterError, match="no stable constant rotation"):
        SimulatorSettings.from_values(values)
    values["initial_state"] = "sticking"
    assert SimulatorSettings.from_values(values).initial_state.value == "sticking"
    values["initial_wob_n"] = SIScale().wob_to_si(150.0)  # below BEB: the bit cannot stick
    with pytest.raises(ParameterError, match="no sticking equilibrium"):
        SimulatorSettings.from_values(values)


def test_command_limits() -> None:
    settings = SimulatorSettings.from_values(default_values())
    assert settings.command_refusal("wob", 20000.0) is None
    assert settings.command_refusal("surface_torque", 0.0) is None
    for kind, value, reason in [
        ("wob", math.nan, "not finite"),
        ("wob", math.inf, "not finite"),
        ("wob", -1.0, "negative"),
        ("wob", 150000.5, "above the limit"),
        ("surface_torque", -0.5, "below the limit"),
        ("surface_torque", 20001.0, "above the limit"),
    ]:
        refusal = settings.command_refusal(kind, value)
        assert refusal is not None and reason in refusal, (kind, value, refusal)


def _rotating(n_pipes: int) -> tuple[DrillString, HybridState]:
    system = DrillString(ModelParameters(n_pipes=n_pipes))
    equilibrium = stable_rotation(system, OperatingPoint(129.42, 174.72))
    assert equilibrium is not None
    state = equilibrium.state
    state.y[-3:] = [1.0, 2.0, 3.0]  # work integrals must carry over
    state.y[system.n_disks - 1] += 0.3  # a table speed different from the rest
    return system, state


def test_adding_pipes_keeps_every_disk_where_it_was() -> None:
    old, state = _rotating(2)
    new = DrillString(ModelParameters(n_pipes=5))
    changed = change_pipe_count(old, state, new)
    old_angles, new_angles = old.angles(state.y), new.angles(changed.y)
    old_speeds, new_speeds = old.speeds(state.y), new.speeds(changed.y)
    # table, then 3 new pipes, then the old pipes, collar and bit
    np.testing.assert_allclose(new_angles[0], old_angles[0], rtol=1e-14)
    np.testing.assert_allclose(new_angles[1:4], old_angles[0], rtol=1e-14)
    np.testing.assert_allclose(new_angles[4:], old_angles[1:], rtol=1e-14)
    np.testing.assert_array_equal(new_speeds[:4], old_speeds[0])
    np.testing.assert_array_equal(new_speeds[4:], old_speeds[1:])
    np.testing.assert_array_equal(new.twists(changed.y)[:3], 0.0)
    assert changed.mode == state.mode and changed.time == state.time
    np.testing.assert_array_equal(changed.y[-3:], [1.0, 2.0, 3.0])


def test_removing_pipes_merges_twists_and_undoes_adding() -> None:
    old, state = _rotating(4)
    new = DrillString(ModelParameters(n_pipes=2))
    changed = change_pipe_count(old, state, new)
    old_angles, new_angles = old.angles(state.y), new.angles(changed.y)
    np.testing.assert_allclose(new_angles[0], old_angles[0], rtol=1e-14)
    np.testing.assert_allclose(new_angles[1:], old_angles[3:], rtol=1e-14)
    np.testing.assert_allclose(
        new.twists(changed.y)[0], np.sum(old.twists(state.y)[:3]), rtol=1e-14
    )
    grown = change_pipe_count(old, state, DrillString(ModelParameters(n_pipes=7)))
    restored = change_pipe_count(DrillString(ModelParameters(n_pipes=7)), grown, old)
    np.testing.assert_allclose(restored.y, state.y, rtol=1e-14, atol=1e-15)


def test_sample_window_keeps_the_latest_samples_in_order() -> None:
    window = SampleWindow(4)
    for value in range(3):
        window.append(float(value))
    np.testing.assert_array_equal(window.values(), [0.0, 1.0, 2.0])
    for value in range(3, 10):
        window.append(float(value))
    np.testing.assert_array_equal(window.values(), [6.0, 7.0, 8.0, 9.0])
    assert len(window) == 4
    np.testing.assert_array_equal(window.resized(2).values(), [8.0, 9.0])
    np.testing.assert_array_equal(window.resized(6).values(), [6.0, 7.0, 8.0, 9.0])
