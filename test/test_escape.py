"""Escape maneuvers (analysis/escape): from stick-slip at P1 of Fig. 8 (n = 10) and from the
sticking equilibrium on the Fig. 4 sweep (n = 1, tristable at eps = 170), each family finds
a temporary change that the stepper, run here independently from the state and from other
phases of the motion, takes into constant rotation (the regime classifier) with the
commands back exactly at the original ones; the cost is the least of the grid searched;
bad input is refused with a clear message; tight bounds give None. A speed-driven string
(land_3000m, stiff PI) escapes stick-slip with a step of the setpoint."""

from __future__ import annotations

import math
from dataclasses import replace

import numba
import numpy as np
import pytest

from drillstring_twin.analysis import escape
from drillstring_twin.analysis.basins import slice_states, slowest_stick_period
from drillstring_twin.analysis.escape import (
    EscapeSettings,
    Maneuver,
    ManeuverKind,
    ManeuverLimits,
    plan_escape,
    search_escape,
)
from drillstring_twin.analysis.lookahead import PredictionSettings
from drillstring_twin.model import (
    Commands,
    DrillString,
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    Regime,
    SIScale,
    SpeedPoint,
    Stepper,
    advance_batch,
    classify,
    drill_string,
    initial_state,
    load_rig,
    simulate,
    sticking_state,
)
from drillstring_twin.resources import config_file

P1 = OperatingPoint(ups=168.0, eps=235.0)
FIG4 = OperatingPoint(ups=129.42, eps=170.0)
RAD_S_PER_RPM = 2.0 * math.pi / 60.0
SCALE = SIScale()


def _limits(system: DrillString, point: OperatingPoint) -> ManeuverLimits:
    period = slowest_stick_period(system)
    return ManeuverLimits(max_ups=2.0 * point.ups, min_eps=0.0, max_setpoint=0.0,
                          max_duration=2.0 * period)


def _regime_after(system: DrillString, state: HybridState, point: Commands,
                  maneuver: Maneuver, offset: float) -> tuple[Regime, Commands]:
    """Run the stepper from ``state`` (after ``offset`` at ``point``): the schedule, then a
    final window of one T_slow classified; the commands in force at the end."""
    period = slowest_stick_period(system)
    stepper = Stepper(system, state)
    if offset > 0.0:
        stepper.advance(offset, point)
    (duration, pulse), (forever, after) = maneuver.schedule(point)
    assert forever == math.inf
    stepper.advance(duration, pulse)
    stepper.advance(8.0 * period, after)
    window = simulate(system, stepper.state, after, stepper.state.time + period, period / 400)
    return classify(window.bit_speed, period / 400).regime, after


@pytest.fixture(scope="module")
def p1() -> tuple[DrillString, HybridState]:
    """Stick-slip at P1: a slice start advanced five T_slow (checked to be stick-slip)."""
    system = drill_string(10)
    period = slowest_stick_period(system)
    states, modes = slice_states(system, P1, np.array([2.0]), np.array([0.3]))
    result = advance_batch(system, states, modes, P1, 5.0 * period)
    state = HybridState(result.y[0], Mode(int(result.mode[0])))
    window = simulate(system, state, P1, 2.0 * period, period / 400)
    assert classify(window.bit_speed, period / 400).regime == Regime.STICK_SLIP
    return system, state


@pytest.fixture(scope="module")
def fig4() -> tuple[DrillString, HybridState]:
    system = drill_string(1)
    return system, sticking_state(system, FIG4.ups)


@pytest.mark.parametrize("kind", escape.TORQUE_FAMILIES)
@pytest.mark.parametrize("case", ["p1", "fig4"])
def test_each_torque_family_escapes_into_rotation_from_every_phase(
    case: str, kind: ManeuverKind, request: pytest.FixtureRequest
) -> None:
    system, state = request.getfixturevalue(case)
    point = P1 if case == "p1" else FIG4
    limits = _limits(system, point)
    maneuver = plan_escape(system, state, point, limits, EscapeSettings(families=(kind,)))
    assert maneuver is not None and maneuver.kind == kind and maneuver.confirmed
    pulse = maneuver.pulse(point)
    assert isinstance(pulse, OperatingPoint)
    assert limits.min_eps <= pulse.eps <= point.eps and point.ups <= pulse.ups <= limits.max_ups
    assert (maneuver.torque_change > 0) == (kind != "wob_relief")
    assert (maneuver.wob_change > 0) == (kind != "torque_pulse")
    assert 0.0 < maneuver.duration <= limits.max_duration
    period = slowest_stick_period(system)
    for offset in (0.0, 0.3 * period, 0.55 * period):
        regime, after = _regime_after(system, state, point, maneuver, offset)
        assert regime == Regime.CONSTANT_ROTATION, (offset, maneuver)
        assert after == point and after.ups == point.ups and after.eps == point.eps
    # the pulse alone is needed: at the original commands the string stays where it was
    stepper = Stepper(system, state)
    stepper.advance(9.0 * period, point)
    window = simulate(system, stepper.state, point, stepper.state.time + period, period / 400)
    assert classify(window.bit_speed, period / 400).regime != Regime.CONSTANT_ROTATION


def test_the_maneuver_is_described_in_si() -> None:
    torque = Maneuver("torque_pulse", 14.2, 0.0, 0.0, 1.3, 0.1, True)
    assert torque.amount_si(SCALE) == pytest.approx(14.2 * SCALE.torque_unit)
    assert torque.describe(SCALE) == (
        f"raise the surface torque by {14.2 * SCALE.torque_unit:.0f} N m for "
        f"{1.3 * SCALE.time_unit:.1f} s"
    )
    both = Maneuver("combined", 14.2, 26.5, 0.0, 1.3, 0.3, False)
    assert "N m and lift WOB by 4.2 kN for 8.0 s" in both.describe(SCALE)
    assert both.pulse(P1) == OperatingPoint(168.0 + 14.2, 235.0 - 26.5)
    speed = Maneuver(
        "speed_pulse", 0.0, 0.0, SCALE.speed_from_si(10 * RAD_S_PER_RPM), 0.8, 0.1, True
    )
    assert speed.describe(SCALE) == "raise the speed by 10.0 rpm for 4.9 s"
    assert speed.pulse(SpeedPoint(20.0, 50.0)).setpoint == pytest.approx(
        20.0 + SCALE.speed_from_si(10 * RAD_S_PER_RPM))
    with pytest.raises(ParameterError, match="SpeedPoint"):
        speed.pulse(P1)


def test_the_least_cost_of_the_grid_is_returned(fig4: tuple[DrillString, HybridState]) -> None:
    system, state = fig4
    limits = _limits(system, FIG4)
    settings = EscapeSettings(sizes=6, durations=6)
    grid = search_escape(system, state, FIG4, limits, settings, exhaustive=True)
    assert len(grid) == 3 * 6 * 6
    accepted = [c for c in grid if c.accepted]
    assert accepted and not all(c.accepted for c in grid)
    # accepted: succeeded with the grid's next smaller size and next shorter duration
    table = {(c.kind, c.size, c.duration): c.succeeded for c in grid}
    for c in accepted:
        sizes = sorted({g.size for g in grid if g.kind == c.kind})
        durations = sorted({g.duration for g in grid})
        smaller = sizes[sizes.index(c.size) - 1]
        shorter = durations[durations.index(c.duration) - 1]
        assert c.succeeded and table[(c.kind, smaller, c.duration)]
        assert table[(c.kind, c.size, shorter)]
    least = min(c.cost for c in accepted)
    waves = search_escape(system, state, FIG4, limits, settings, exhaustive=False)
    assert len(waves) < len(grid)
    assert min(c.cost for c in waves if c.accepted) == least
    maneuver = plan_escape(system, state, FIG4, limits, settings)
    assert maneuver is not None and maneuver.cost <= least * (1 + 1e-12)
    relative = maneuver.torque_change / FIG4.ups + maneuver.wob_change / FIG4.eps
    assert maneuver.cost == pytest.approx(relative * maneuver.duration, rel=1e-9)


def test_tight_bounds_give_none(fig4: tuple[DrillString, HybridState]) -> None:
    system, state = fig4
    tight = ManeuverLimits(max_ups=1.01 * FIG4.ups, min_eps=0.99 * FIG4.eps, max_setpoint=0.0,
                           max_duration=0.5)
    threads = numba.get_num_threads()
    assert plan_escape(system, state, FIG4, tight) is None
    assert numba.get_num_threads() == threads  # the serial search gave its threads back
    # no room at all for a family: nothing searched
    none = replace(tight, max_ups=FIG4.ups, min_eps=FIG4.eps)
    assert search_escape(system, state, FIG4, none) == []


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"max_ups": math.nan}, "max_ups"),
        ({"max_ups": math.inf}, "max_ups"),
        ({"min_eps": -1.0}, "min_eps must be >= 0"),
        ({"max_setpoint": math.inf}, "max_setpoint"),
        ({"max_duration": 0.0}, "max_duration must be > 0"),
        ({"max_duration": -math.inf}, "max_duration"),
    ],
)
def test_bad_limits_are_refused(values: dict[str, float], message: str) -> None:
    good = {"max_ups": 200.0, "min_eps": 0.0, "max_setpoint": 0.0, "max_duration": 5.0}
    with pytest.raises(ParameterError, match=message):
        ManeuverLimits(**(good | values))


def test_inconsistent_input_is_refused(fig4: tuple[DrillString, HybridState]) -> None:
    system, state = fig4
    limits = _limits(system, FIG4)
    with pytest.raises(ParameterError, match="above the limit max_ups"):
        plan_escape(system, state, FIG4, replace(limits, max_ups=FIG4.ups - 1.0))
    with pytest.raises(ParameterError, match="below the limit min_eps"):
        plan_escape(system, state, FIG4, replace(limits, min_eps=FIG4.eps + 1.0))
    with pytest.raises(ParameterError, match="OperatingPoint commands"):
        plan_escape(system, state, SpeedPoint(10.0, FIG4.eps), limits)
    other = drill_string(10)
    with pytest.raises(ParameterError, match="not a state of this string: state has shape"):
        plan_escape(other, state, FIG4, limits)
    broken = state.copy()
    broken.y[0] = math.nan
    with pytest.raises(ParameterError, match="NaN"):
        plan_escape(system, broken, FIG4, limits)
    moving = state.copy()
    moving.y[system.layout.bit_speed] = 1.0
    with pytest.raises(ParameterError, match="stuck bit has zero speed"):
        plan_escape(system, moving, FIG4, limits)
    with pytest.raises(ParameterError, match="HybridState"):
        plan_escape(system, state.y, FIG4, limits)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="speed_pulse needs the other drive"):
        plan_escape(system, state, FIG4, limits, EscapeSettings(families=("speed_pulse",)))


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"sizes": 1}, "sizes must be an integer >= 2"),
        ({"phases": 0}, "phases must be an integer >= 1"),
        ({"ratio": 1.0}, "ratio must be > 1"),
        ({"largest_size": math.nan}, "largest_size"),
        ({"families": ()}, "families"),
        ({"families": ("lift",)}, "families"),
    ],
)
def test_bad_settings_are_refused(values: dict[str, object], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        EscapeSettings(**values)  # type: ignore[arg-type]


def test_a_speed_driven_string_escapes_stick_slip_with_a_step_of_the_setpoint() -> None:
    """land_3000m under stiff PI at 50 rpm and 50 kN (rotation and stick-slip coexist): the
    stick-slip period (5.3 s) is three T_slow of the closed loop and the certified ellipsoid
    is reached only about 90 s after an escape, so the grid, phases and judge are longer
    than the defaults (made for the torque-driven string)."""
    rig = load_rig(config_file("rigs", "land_3000m.yaml"))
    scale = rig.si_scale()
    system = DrillString(rig.model_parameters(), rig.design_top_drive("stiff_pi").speed_loop(scale))
    point = SpeedPoint(scale.speed_from_si(50.0 * RAD_S_PER_RPM), scale.wob_from_si(50e3))
    rest = initial_state(system, point, "rest")
    rest.y[system.layout.setpoint] = point.setpoint
    result = advance_batch(system, rest.y[None, :], np.array([int(rest.mode)]), point,
                           scale.time_from_si(60.0))
    state = HybridState(result.y[0], Mode(int(result.mode[0])))
    limits = ManeuverLimits(max_ups=0.0, min_eps=0.0,
                            max_setpoint=scale.speed_from_si(150.0 * RAD_S_PER_RPM),
                            max_duration=scale.time_from_si(60.0))
    judge = PredictionSettings(horizon=scale.time_from_si(30.0),
                               horizon_limit=scale.time_from_si(120.0), chunks=15)
    settings = EscapeSettings(sizes=5, durations=5, ratio=1.4, largest_size=2.0,
                              longest_duration=12.0, phases=4, phase_span=3.0, judge=judge,
                              confirm_periods=80.0)
    maneuver = plan_escape(system, state, point, limits, settings)
    assert maneuver is not None and maneuver.confirmed
    assert maneuver.kind in ("speed_pulse", "wob_relief") and maneuver.torque_change == 0.0
    pulse = maneuver.pulse(point)
    assert isinstance(pulse, SpeedPoint) and pulse.setpoint <= limits.max_setpoint
    for offset_s in (0.0, 2.9):
        stepper = Stepper(system, state)
        if offset_s:
            stepper.advance(scale.time_from_si(offset_s), point)
        stepper.state.y[system.layout.setpoint] = pulse.setpoint  # a step, as planned
        stepper.advance(maneuver.duration, pulse)
        stepper.state.y[system.layout.setpoint] = point.setpoint
        stepper.advance(scale.time_from_si(120.0), point)
        window = simulate(system, stepper.state, point,
                          stepper.state.time + scale.time_from_si(20.0), 0.01)
        assert classify(window.bit_speed, 0.01).regime == Regime.CONSTANT_ROTATION
        assert system.setpoint(stepper.state.y) == point.setpoint
    untouched = simulate(system, state, point, scale.time_from_si(140.0), 0.01)
    assert classify(untouched.bit_speed[-2000:], 0.01).regime == Regime.STICK_SLIP
    with pytest.raises(ParameterError, match="holds the setpoint"):
        plan_escape(system, _with_setpoint(system, state, 1.0), point, limits, settings)
    with pytest.raises(ParameterError, match="above the limit max_setpoint"):
        plan_escape(system, state, point, replace(limits, max_setpoint=point.setpoint / 2),
                    settings)


def _with_setpoint(system: DrillString, state: HybridState, setpoint: float) -> HybridState:
    moved = state.copy()
    moved.y[system.layout.setpoint] = setpoint
    return moved
