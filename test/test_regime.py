"""The regime classifier: each rule on synthetic windows, then the three attractors of Fig. 3."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from drillstring_twin.model import (
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    Regime,
    RegimeThresholds,
    classify,
    drill_string,
    equilibria,
    simulate,
    stick_slip_severity,
)

DT = 0.01


def stick_slip_window(period: float, cycles: int, amplitude: float = 10.0) -> np.ndarray:
    """Half-wave rectified sine: the bit stuck for half of each period."""
    t = np.arange(round(cycles * period / DT)) * DT
    return np.maximum(0.0, amplitude * np.sin(2.0 * np.pi * t / period))


def test_rule_1_bit_sticking() -> None:
    report = classify(np.zeros(500), DT)
    assert report.regime == Regime.BIT_STICKING
    assert report.stick_fraction == 1.0
    assert math.isnan(report.ssi)  # zero mean
    assert math.isnan(report.period)
    assert report.mean_speed == 0.0
    # within the stick speed counts as stuck
    assert classify(np.full(100, 1e-10), DT).regime == Regime.BIT_STICKING
    assert classify(np.full(100, 1e-8), DT).regime != Regime.BIT_STICKING


def test_rule_2_stick_slip_with_period_fraction_and_severity() -> None:
    period = 1.2
    report = classify(stick_slip_window(period, cycles=6), DT)
    assert report.regime == Regime.STICK_SLIP
    assert report.period == pytest.approx(period, abs=1e-9)
    assert report.stick_fraction == pytest.approx(0.5, abs=0.02)
    # SSI = (max - min) / (2 mean) = 10 / (2 * 10 / pi) for a rectified sine
    assert report.ssi == pytest.approx(math.pi / 2.0, rel=0.01)
    assert report.mean_speed == pytest.approx(10.0 / math.pi, rel=0.01)


def test_rule_2_needs_min_cycles_onsets() -> None:
    window = stick_slip_window(1.0, cycles=2)  # onsets at 0.5 and 1.5: two
    assert classify(window, DT).regime == Regime.STICK_SLIP
    strict = RegimeThresholds(min_cycles=3)
    assert classify(window, DT, strict).regime == Regime.TRANSIENT
    assert classify(stick_slip_window(1.0, cycles=3), DT, strict).regime == Regime.STICK_SLIP
    # a window starting stuck: the first stuck run is no onset
    starts_stuck = np.concatenate([np.zeros(30), window])
    assert classify(starts_stuck, DT).period == pytest.approx(1.0, abs=1e-9)


def test_rule_3_constant_rotation() -> None:
    t = np.arange(1000) * DT
    ripple = 10.0 + 0.2 * np.sin(2.0 * np.pi * t)
    report = classify(ripple, DT)
    assert report.regime == Regime.CONSTANT_ROTATION
    assert report.ssi == pytest.approx(0.02, rel=1e-3)
    assert report.stick_fraction == 0.0
    assert math.isnan(report.period)
    backwards = classify(np.full(100, -7.5), DT)
    assert backwards.regime == Regime.CONSTANT_ROTATION
    assert backwards.ssi == 0.0
    assert backwards.mean_speed == -7.5
    # the SSI threshold is the rule's boundary
    assert classify(ripple, DT, RegimeThresholds(rotation_ssi=0.019)).regime == Regime.TRANSIENT


@pytest.mark.parametrize(
    "window",
    [
        pytest.param(10.0 + 3.0 * np.sin(np.arange(1000) * DT * 2 * np.pi), id="oscillation"),
        pytest.param(np.concatenate([np.full(50, 8.0), np.zeros(100), np.full(50, 8.0)]),
                     id="one-stick-phase"),
        pytest.param(np.concatenate([np.zeros(100), np.linspace(0.0, 12.0, 100)]),
                     id="release-from-sticking"),
        pytest.param(np.array([3.0]), id="one-sample"),
        pytest.param(np.array([]), id="empty"),
    ],
)
def test_rule_4_transient(window: np.ndarray) -> None:
    assert classify(window, DT).regime == Regime.TRANSIENT


def test_short_windows_report_nan() -> None:
    report = classify([3.0], DT)
    assert math.isnan(report.ssi)
    assert math.isnan(report.stick_fraction)
    assert report.mean_speed == 3.0


def test_stick_slip_severity() -> None:
    assert stick_slip_severity([4.0, 6.0, 5.0]) == pytest.approx(2.0 / 10.0)
    assert stick_slip_severity([-4.0, -6.0]) == pytest.approx(2.0 / 10.0)
    assert stick_slip_severity([5.0, 5.0]) == 0.0
    assert math.isnan(stick_slip_severity([-1.0, 1.0]))


@pytest.mark.parametrize(
    ("arguments", "error"),
    [
        ({"speeds": [1.0, math.nan], "dt": DT}, ValueError),
        ({"speeds": [1.0, math.inf], "dt": DT}, ValueError),
        ({"speeds": np.zeros((3, 2)), "dt": DT}, ValueError),
        ({"speeds": [1.0, 2.0], "dt": 0.0}, ParameterError),
        ({"speeds": [1.0, 2.0], "dt": math.nan}, ParameterError),
    ],
)
def test_classify_rejects_bad_windows(arguments: dict[str, Any], error: type) -> None:
    with pytest.raises(error):
        classify(**arguments)


@pytest.mark.parametrize(
    "overrides",
    [{"min_cycles": 1}, {"min_cycles": 2.5}, {"min_cycles": True}, {"stick_speed": -1.0},
     {"rotation_ssi": 0.0}, {"rotation_ssi": math.nan}],
)
def test_bad_thresholds_raise(overrides: dict[str, Any]) -> None:
    with pytest.raises(ParameterError):
        RegimeThresholds(**overrides)


# --- Fig. 3: three coexisting attractors from three different starting states -------------
FIG3 = OperatingPoint(ups=129.42, eps=174.72)


def _fig3_start(name: str) -> HybridState:
    system = drill_string(1)
    n = system.n_disks
    sticking_twists = FIG3.ups / system.chain.link_stiffness
    if name == "rest":
        return HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)
    if name == "spun_up":  # a rigid rotation at 16 with the sticking twists
        return HybridState(system.make_state(sticking_twists, np.full(n, 16.0)),
                           Mode.SLIP_FORWARD)
    # Fig. 3(a): only the bit turns (at 3.5) on the sticking twists, then stops for good
    speeds = np.zeros(n)
    speeds[-1] = 3.5
    return HybridState(system.make_state(sticking_twists, speeds), Mode.SLIP_FORWARD)


@pytest.mark.parametrize(
    ("start", "regime"),
    [
        ("rest", Regime.STICK_SLIP),
        ("spun_up", Regime.CONSTANT_ROTATION),
        ("bit_spinning", Regime.BIT_STICKING),
    ],
)
def test_fig_3_attractors_from_three_starting_states(start: str, regime: Regime) -> None:
    system = drill_string(1)
    initial = _fig3_start(start)
    _, rotation, sticking = equilibria(system, FIG3)  # unstable rotation, stable, sticking
    assert rotation.stable
    assert sticking.stable
    attractor_states = [rotation.state.y, sticking.state.y]
    # a genuine starting state, far from either equilibrium
    for y in attractor_states:
        assert np.max(np.abs(system.reduced(initial.y - y))) > 1.0
    trajectory = simulate(system, initial, FIG3, 40.0, output_interval=DT)
    window = trajectory.t >= 30.0
    report = classify(trajectory.bit_speed[window], DT)
    assert report.regime == regime
    final = system.reduced(trajectory.final.y)
    if regime == Regime.STICK_SLIP:
        assert report.period == pytest.approx(1.0888, abs=0.01)
        assert 0.0 < report.stick_fraction < 0.5
        assert report.ssi > 0.5
        assert np.max(trajectory.bit_speed[window]) == pytest.approx(17.44, abs=0.05)
        assert report.mean_speed == pytest.approx(trajectory.mean_bit_speed(30.0), rel=0.02)
    elif regime == Regime.CONSTANT_ROTATION:
        np.testing.assert_allclose(final, system.reduced(rotation.state.y), atol=1e-4)
        assert report.ssi < 1e-4
        assert report.mean_speed == pytest.approx(rotation.speed, rel=1e-5)
    else:
        events = trajectory.events
        assert len(events) == 1
        assert events[0].time == pytest.approx(0.28, abs=0.005)
        np.testing.assert_allclose(final, system.reduced(sticking.state.y), atol=1e-6)
        assert report.mean_speed == 0.0


def test_rotation_label_has_hysteresis() -> None:
    """A window with SSI between rotation_ssi and rotation_release_ssi stays constant
    rotation only when the window before was constant rotation."""
    t = np.arange(0.0, 20.0, 0.01)
    window = 10.0 + 0.7 * np.sin(3.0 * t)  # SSI = 0.07
    assert classify(window, 0.01).regime == Regime.TRANSIENT
    held = classify(window, 0.01, previous=Regime.CONSTANT_ROTATION)
    assert held.regime == Regime.CONSTANT_ROTATION
    released = classify(10.0 + 1.2 * np.sin(3.0 * t), 0.01, previous=Regime.CONSTANT_ROTATION)
    assert released.regime == Regime.TRANSIENT
