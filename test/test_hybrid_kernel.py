"""The hybrid stick/slip kernel: eq. (5)-(8), event location, accuracy, energy, symmetry.

Reference solutions here are independent of the kernel: eq. (5) and (7) are written out
with the paper's matrices in numpy, the stick flow is solved exactly with a matrix
exponential and slip segments with ``scipy.integrate.solve_ivp`` at tight tolerances.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq

from drillstring_twin.model import (
    DEFAULT_STEP,
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    Stepper,
    ZenoError,
    advance_batch,
    drill_string,
    rotating_state,
    simulate,
    stable_rotation,
)

FloatArray = NDArray[np.float64]

# Table 1 and the friction decay rate of MODEL_NOTES.md
GP, GR, GB = 3.08, 0.82, 0.49
ZR, ZB, ZRT, ZRB = 1.27, 1.20, 2.73, 0.53
BP, BR, BB = 28.31, 43.68, 36.80
MU_C, MU_S, DECAY = 0.45, 0.8, 0.14

FIG3 = OperatingPoint(ups=129.42, eps=174.72)
FIG3_PERIOD = 1.0888  # stick-slip period of Fig. 3 at the default step (TEAM_BRIEF)
EVENT_TOL = 1e-10  # the issue asks for 1e-9 or better


# --- an independent implementation of eq. (3)-(8) --------------------------------------
def paper_matrices(n_pipes: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """J, C, K of eq. (3), filled row by row as printed in the paper."""
    n = n_pipes + 3
    j = np.diag([1.0, *([GP] * n_pipes), GR, GB])
    c = np.zeros((n, n))
    k = np.zeros((n, n))
    c[0, :2] = [1.0 + ZRT, -1.0]
    k[0, :2] = [BP, -BP]
    for i in range(1, n_pipes):
        c[i, i - 1 : i + 2] = [-1.0, 2.0, -1.0]
        k[i, i - 1 : i + 2] = [-BP, 2.0 * BP, -BP]
    last_pipe, collar, bit = n_pipes, n_pipes + 1, n_pipes + 2
    c[last_pipe, last_pipe - 1 : last_pipe + 2] = [-1.0, 1.0 + ZR, -ZR]
    k[last_pipe, last_pipe - 1 : last_pipe + 2] = [-BP, BP + BR, -BR]
    c[collar, collar - 1 : collar + 2] = [-ZR, ZR + ZB, -ZB]
    k[collar, collar - 1 : collar + 2] = [-BR, BR + BB, -BB]
    c[bit, bit - 1 :] = [-ZB, ZB + ZRB]
    k[bit, bit - 1 :] = [-BB, BB]
    return j, c, k


def angles_from_twists(twists: FloatArray, bit_angle: float) -> FloatArray:
    """theta_i = theta_b + sum of the twists below disk i."""
    return bit_angle + np.append(np.cumsum(twists[::-1])[::-1], 0.0)


def paper_field(
    n_pipes: int, y: FloatArray, mode: int, ups: float, eps: float
) -> FloatArray:
    """dy/dtau of eq. (5) (slip, mode +-1) or eq. (7) (stick), in the kernel's layout, with
    the drive power, the dissipated power theta'^T C theta' and the friction power."""
    j, c, k = paper_matrices(n_pipes)
    n = n_pipes + 3
    twists, speeds = y[: n - 1], y[n - 1 : 2 * n - 1]
    theta = angles_from_twists(twists, y[2 * n - 1])
    friction = 0.0
    if mode != 0:
        speed = abs(speeds[-1])
        friction = mode * (MU_C + (MU_S - MU_C) * math.exp(-DECAY * speed)) * eps
    drive = np.zeros(n)
    drive[0] = ups
    bit_load = np.zeros(n)
    bit_load[-1] = friction
    accel = np.linalg.solve(j, drive - c @ speeds - k @ theta - bit_load)
    if mode == 0:
        accel[-1] = 0.0  # eq. (7): theta_b'' = 0
    out = np.empty_like(y)
    out[: n - 1] = speeds[:-1] - speeds[1:]
    out[n - 1 : 2 * n - 1] = accel
    out[2 * n - 1] = speeds[-1]
    out[2 * n] = ups * speeds[0]
    out[2 * n + 1] = speeds @ c @ speeds
    out[2 * n + 2] = friction * speeds[-1]
    return out


def paper_energy(n_pipes: int, y: FloatArray) -> float:
    """1/2 theta'^T J theta' + 1/2 theta^T K theta."""
    j, _, k = paper_matrices(n_pipes)
    n = n_pipes + 3
    theta = angles_from_twists(y[: n - 1], y[2 * n - 1])
    speeds = y[n - 1 : 2 * n - 1]
    return float(0.5 * speeds @ j @ speeds + 0.5 * theta @ k @ theta)


def reaction(n_pipes: int, y: FloatArray) -> float:
    """Eq. (8) in stick (bit at rest): zeta_b theta_r' + beta_b (theta_r - theta_b)."""
    n = n_pipes + 3
    return ZB * y[2 * n - 3] + BB * y[n - 2]


def slip_stop_time(n_pipes: int, y0: FloatArray, point: OperatingPoint, t_max: float) -> float:
    """First time the bit stops in forward slip from y0 (solve_ivp, DOP853, 1e-13)."""
    n = n_pipes + 3

    def field(_t: float, z: FloatArray) -> FloatArray:
        y = np.zeros(2 * n + 3)
        y[: 2 * n - 1] = z
        return paper_field(n_pipes, y, 1, point.ups, point.eps)[: 2 * n - 1]

    def stop(_t: float, z: FloatArray) -> float:
        return float(z[2 * n - 2])

    stop.terminal = True  # type: ignore[attr-defined]
    stop.direction = -1  # type: ignore[attr-defined]
    sol = solve_ivp(
        field, (0.0, t_max), y0[: 2 * n - 1], method="DOP853", rtol=1e-13, atol=1e-13,
        events=stop,
    )
    assert sol.t_events[0].size == 1, "the reference trajectory does not stop"
    return float(sol.t_events[0][0])


def stick_breakaway_time(
    n_pipes: int, y0: FloatArray, point: OperatingPoint, t_max: float
) -> float:
    """First time tau_r reaches mu_sb eps on the linear stick flow of eq. (7), solved
    exactly (matrix exponential of the augmented system) and refined by brentq."""
    n = n_pipes + 3
    m = 2 * n - 2  # twists and the speeds of every disk but the bit
    probe = np.zeros(2 * n + 3)
    a = np.zeros((m + 1, m + 1))
    for col in range(m + 1):  # the columns of A, then the constant drive term
        probe[:] = 0.0
        if col < m:
            probe[col] = 1.0
        column = paper_field(n_pipes, probe, 0, point.ups if col == m else 0.0, point.eps)
        a[:m, col] = column[:m]
    z0 = np.append(y0[:m], 1.0)

    def margin(t: float) -> float:
        z = expm(a * t) @ z0
        y = np.zeros(2 * n + 3)
        y[:m] = z[:m]
        return reaction(n_pipes, y) - MU_S * point.eps

    grid = np.linspace(0.0, t_max, int(t_max / 0.01) + 1)
    values = np.array([margin(t) for t in grid])
    assert values[0] < 0.0
    first = int(np.argmax(values >= 0.0))
    assert values[first] >= 0.0, "no break-away in the search window"
    return float(brentq(margin, grid[first - 1], grid[first], xtol=1e-15, rtol=1e-15))


# --- helpers ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def string1() -> DrillString:
    return drill_string(1)


def rest(system: DrillString) -> HybridState:
    n = system.n_disks
    return HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)


def run(
    system: DrillString, state: HybridState, point: OperatingPoint, duration: float,
    max_step: float = DEFAULT_STEP,
) -> tuple[HybridState, list[float], list[EventKind]]:
    stepper = Stepper(system, state, max_step=max_step)
    events = stepper.advance(duration, point)
    return stepper.state, [e.time for e in events], [e.kind for e in events]


def observed_order(errors: list[float]) -> list[float]:
    return [math.log2(a / b) for a, b in itertools.pairwise(errors)]


def breakaway_times(times: list[float], kinds: list[EventKind]) -> FloatArray:
    return np.array(
        [t for t, k in zip(times, kinds, strict=True) if k == EventKind.BREAKAWAY_FORWARD]
    )


# --- eq. (5)-(8) -----------------------------------------------------------------------
@pytest.mark.parametrize("n_pipes", [1, 3])
@pytest.mark.parametrize("mode", [Mode.SLIP_FORWARD, Mode.SLIP_BACKWARD, Mode.STICK])
def test_vector_field_is_eq_5_and_7(n_pipes: int, mode: Mode) -> None:
    system = drill_string(n_pipes)
    rng = np.random.default_rng(10 * n_pipes + int(mode))
    n = system.n_disks
    point = OperatingPoint(ups=rng.uniform(-150, 150), eps=rng.uniform(0, 250))
    for _ in range(5):
        speeds = rng.uniform(-15, 15, n)
        if mode == Mode.STICK:
            speeds[-1] = 0.0
        else:
            speeds[-1] = int(mode) * abs(speeds[-1])
        y = system.make_state(rng.uniform(-5, 5, n - 1), speeds, bit_angle=rng.uniform(-9, 9))
        y[2 * n :] = rng.uniform(0, 100, 3)  # the work integrals do not feed back
        expected = paper_field(n_pipes, y, int(mode), point.ups, point.eps)
        np.testing.assert_allclose(
            system.vector_field(y, mode, point), expected, rtol=1e-12, atol=1e-10
        )
        assert system.stored_energy(y) == pytest.approx(paper_energy(n_pipes, y), rel=1e-12)
        if mode == Mode.STICK:
            assert system.reaction_torque(y) == pytest.approx(reaction(n_pipes, y), rel=1e-12)
            assert system.bit_torque(y, mode, point.eps) == system.reaction_torque(y)
        else:
            assert system.bit_torque(y, mode, point.eps) == pytest.approx(
                expected[2 * n + 2] / speeds[-1], rel=1e-12
            )


def test_state_layout_helpers(string1: DrillString) -> None:
    y = string1.make_state(np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0, 7.0]), 0.5)
    np.testing.assert_array_equal(string1.angles(y), [6.5, 5.5, 3.5, 0.5])
    np.testing.assert_array_equal(string1.to_paper_state(y), [4, 1, 5, 2, 6, 3, 7])
    assert string1.bit_speed(y) == 7.0
    np.testing.assert_allclose(
        string1.link_torques(y), [BP * 1 - 1.0, BR * 2 - ZR, BB * 3 - ZB], rtol=1e-14
    )
    with pytest.raises(ValueError, match="expected 3 twists and 4 speeds"):
        string1.make_state(np.zeros(2), np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        string1.make_state(np.array([0.0, math.nan, 0.0]), np.zeros(4))


@pytest.mark.parametrize("n_pipes", [1, 4])
def test_state_layout_partitions_the_state(n_pipes: int) -> None:
    system = drill_string(n_pipes)
    layout = system.layout
    n = system.n_disks
    parts = [
        np.arange(layout.size)[layout.twist_slice], np.arange(layout.size)[layout.speed_slice],
        [layout.bit_angle], np.arange(layout.size)[layout.work_slice],
    ]
    assert [len(part) for part in parts] == [n - 1, n, 1, 3]
    np.testing.assert_array_equal(np.concatenate(parts), np.arange(layout.size))
    assert layout.reduced_size == 2 * n - 1 == layout.speed_slice.stop
    assert layout.bit_speed == layout.speed_slice.stop - 1
    x = np.arange(1.0, layout.reduced_size + 1)
    z = layout.stick_part(x)
    assert z.size == layout.stick_size and x[layout.bit_speed] not in z
    np.testing.assert_array_equal(z, x[layout.stick_indices])
    back = layout.with_bit_speed(z)
    assert back[layout.bit_speed] == 0.0
    np.testing.assert_array_equal(layout.stick_part(back), z)
    y = layout.kernel_state(x)
    np.testing.assert_array_equal(system.reduced(y), x)
    assert not np.any(y[layout.reduced_size :])


def test_reaction_gradient_is_the_gradient_of_the_reaction_torque() -> None:
    rng = np.random.default_rng(3)
    for n_pipes in (1, 3):
        system = drill_string(n_pipes)
        gradient = system.reaction_gradient()
        for _ in range(5):
            y = system.layout.kernel_state(rng.uniform(-4, 4, system.layout.reduced_size))
            assert float(gradient @ system.reduced(y)) == pytest.approx(
                system.reaction_torque(y), rel=1e-13, abs=1e-12
            )
            y[system.layout.bit_speed] = 0.0  # the stick form of eq. (8)
            assert float(gradient @ system.reduced(y)) == pytest.approx(
                reaction(n_pipes, y), rel=1e-13, abs=1e-12
            )


# --- event times -----------------------------------------------------------------------
def _stick_initial_states(system: DrillString) -> list[tuple[str, FloatArray, OperatingPoint]]:
    n = system.n_disks
    k = system.chain.link_stiffness
    break_away = MU_S * FIG3.eps
    # tau_r just below break-away and rising (the collar winds the last link up)
    near_speeds = np.zeros(n)
    near_speeds[-2] = 0.05
    near = np.full(n - 1, break_away) / k
    near[-1] = (break_away - 1e-4 - ZB * near_speeds[-2]) / BB
    # the drive above break-away (eps = 160) but the string first turning backwards
    low_eps = OperatingPoint(ups=FIG3.ups, eps=160.0)
    backwards = np.array([-2.0, -2.0, -2.0, 0.0])
    return [
        ("rest", system.make_state(np.zeros(n - 1), np.zeros(n)), FIG3),
        ("near", system.make_state(near, near_speeds), FIG3),
        ("backwards", system.make_state(np.full(n - 1, FIG3.ups) / k, backwards), low_eps),
    ]


def test_breakaway_time_is_that_of_the_exact_stick_flow(string1: DrillString) -> None:
    durations = []
    for name, y0, point in _stick_initial_states(string1):
        exact = stick_breakaway_time(1, y0, point, t_max=5.0)
        _, times, kinds = run(string1, HybridState(y0, Mode.STICK), point, exact + 0.1)
        assert kinds[0] == EventKind.BREAKAWAY_FORWARD, name
        assert abs(times[0] - exact) < EVENT_TOL, (name, times[0] - exact)
        durations.append(exact)
    # stick phases shorter than one step and longer than one time unit
    assert min(durations) < DEFAULT_STEP
    assert max(durations) > 1.0


def _slip_initial_states(system: DrillString, count: int) -> list[FloatArray]:
    rng = np.random.default_rng(2019)
    n = system.n_disks
    return [
        system.make_state(rng.uniform(0, 2, n - 1), np.full(n, rng.uniform(3, 12)))
        for _ in range(count)
    ]


def test_stop_time_is_that_of_solve_ivp_and_converges_at_the_method_order(
    string1: DrillString,
) -> None:
    """The bit-stop event to 1e-10 at the default step, and its error shrinking at the
    Runge-Kutta order as the step halves (a kink of the slip field at w_b = 0 inside the
    step that holds the event would spoil this)."""
    steps = (0.02, 0.01, 0.005)
    errors = np.zeros((len(steps) + 1, 6))
    for col, y0 in enumerate(_slip_initial_states(string1, 6)):
        exact = slip_stop_time(1, y0, FIG3, t_max=5.0)
        for row, step in enumerate((*steps, DEFAULT_STEP)):
            state = HybridState(y0.copy(), Mode.SLIP_FORWARD)
            _, times, kinds = run(string1, state, FIG3, exact + 0.05, max_step=step)
            assert kinds[0] == EventKind.STOP
            errors[row, col] = abs(times[0] - exact)
    assert np.max(errors[-1]) < EVENT_TOL, errors[-1]
    worst = [float(np.max(row)) for row in errors[:-1]]
    assert min(observed_order(worst)) > 4.0, (worst, observed_order(worst))


# --- order, period, energy -------------------------------------------------------------
def test_order_on_a_smooth_slip_segment(string1: DrillString) -> None:
    """Halving the step divides the error by about 2^5 (Dormand-Prince, 5th order)."""
    n = string1.n_disks
    equilibrium = stable_rotation(string1, FIG3)
    assert equilibrium is not None
    y0 = equilibrium.state.y.copy()
    y0[: n - 1] *= 1.3
    y0[n - 1] += 2.0
    start = HybridState(y0, Mode.SLIP_FORWARD)
    reference, _, kinds = run(string1, start, FIG3, 2.0, max_step=0.025 / 32)
    assert kinds == []  # the bit keeps slipping: a smooth segment
    errors = []
    for step in (0.025, 0.0125, 0.00625):
        final, _, _ = run(string1, start, FIG3, 2.0, max_step=step)
        errors.append(float(np.max(np.abs(string1.reduced(final.y - reference.y)))))
    orders = observed_order(errors)
    assert all(4.6 < p < 5.6 for p in orders), (errors, orders)


def test_order_over_stick_slip_with_events(string1: DrillString) -> None:
    """Over five stick-slip cycles with ten events, the state and every event time keep
    the method's order."""
    reference, ref_times, ref_kinds = run(string1, rest(string1), FIG3, 6.0, max_step=0.005 / 8)
    assert len(ref_kinds) == 9
    state_errors, time_errors = [], []
    for step in (0.02, 0.01, 0.005):
        final, times, kinds = run(string1, rest(string1), FIG3, 6.0, max_step=step)
        assert kinds == ref_kinds
        state_errors.append(float(np.max(np.abs(string1.reduced(final.y - reference.y)))))
        time_errors.append(float(np.max(np.abs(np.array(times) - ref_times))))
    assert all(4.5 < p < 6.0 for p in observed_order(state_errors)), state_errors
    assert min(observed_order(time_errors)) > 4.0, time_errors


@pytest.fixture(scope="module")
def on_cycle(string1: DrillString) -> HybridState:
    """A state on the Fig. 3 stick-slip cycle: 60 time units after rest."""
    state, _, _ = run(string1, rest(string1), FIG3, 60.0, max_step=1e-3)
    state.time = 0.0
    return state


def test_stick_slip_period_converges_with_the_step(
    string1: DrillString, on_cycle: HybridState
) -> None:
    def period(step: float) -> float:
        _, times, kinds = run(string1, on_cycle, FIG3, 8.0, max_step=step)
        onsets = breakaway_times(times, kinds)
        assert onsets.size >= 6
        return float((onsets[-1] - onsets[0]) / (onsets.size - 1))

    reference = period(DEFAULT_STEP / 8)
    errors = [abs(period(step) - reference) for step in (0.04, 0.02, 0.01)]
    assert min(observed_order(errors)) > 4.0, errors
    at_default = period(DEFAULT_STEP)
    assert abs(at_default - reference) < 1e-9
    assert at_default == pytest.approx(FIG3_PERIOD, abs=5e-5)


@pytest.mark.parametrize(
    ("n_pipes", "point"), [(1, FIG3), (10, OperatingPoint(ups=140.0, eps=190.0))]
)
def test_energy_balance_closes_over_stick_slip(n_pipes: int, point: OperatingPoint) -> None:
    """Drive work = viscous dissipation + friction work + change of stored energy."""
    system = drill_string(n_pipes)
    start = rest(system)
    final, _, kinds = run(system, start, point, 30.0)
    assert kinds.count(EventKind.STOP) >= 10  # a stick-slip run
    drive, dissipated, friction = system.work_integrals(final.y)
    stored = system.stored_energy(final.y) - system.stored_energy(start.y)
    assert dissipated > 0.0
    assert friction > 0.0
    assert abs(drive - dissipated - friction - stored) < 1e-6 * drive
    # the drive work is ups times the table's angle (the table starts at angle 0)
    assert drive == pytest.approx(point.ups * system.angles(final.y)[0], rel=1e-9)


# --- symmetry, grazing, chattering -----------------------------------------------------
MIRRORED = {
    EventKind.STOP: EventKind.STOP,
    EventKind.BREAKAWAY_FORWARD: EventKind.BREAKAWAY_BACKWARD,
    EventKind.BREAKAWAY_BACKWARD: EventKind.BREAKAWAY_FORWARD,
    EventKind.REVERSAL: EventKind.REVERSAL,
    EventKind.GRAZE: EventKind.GRAZE,
    EventKind.FAILED_BREAKAWAY: EventKind.FAILED_BREAKAWAY,
}


@pytest.mark.parametrize("start", ["rest", "rotating"])
def test_reversing_the_drive_mirrors_the_motion(string1: DrillString, start: str) -> None:
    n = string1.n_disks
    forward = rest(string1) if start == "rest" else rotating_state(string1, 8.0, FIG3.ups)
    mirror_y = forward.y.copy()
    mirror_y[: 2 * n] *= -1.0  # twists, speeds and bit angle; not the work integrals
    backward = HybridState(mirror_y, Mode(-int(forward.mode)))
    reverse = OperatingPoint(ups=-FIG3.ups, eps=FIG3.eps)
    a = simulate(string1, forward, FIG3, 6.0, output_interval=0.05)
    b = simulate(string1, backward, reverse, 6.0, output_interval=0.05)
    np.testing.assert_allclose(b.y[:, : 2 * n], -a.y[:, : 2 * n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.y[:, 2 * n :], a.y[:, 2 * n :], rtol=1e-13)
    np.testing.assert_array_equal(b.mode, -a.mode)
    assert [e.kind for e in b.events] == [MIRRORED[e.kind] for e in a.events]
    np.testing.assert_allclose([e.time for e in b.events], [e.time for e in a.events], atol=1e-13)
    assert np.all(b.bit_speed <= 0.0)
    assert b.mean_bit_speed() < -1.0  # the bit turns backwards
    assert b.mean_bit_speed() == pytest.approx(-a.mean_bit_speed(), rel=1e-12)
    assert b.y[-1, 2 * n + 2] > 0.0  # friction still takes energy out


def test_grazing_family_has_stick_phases_down_to_zero_length(string1: DrillString) -> None:
    """A family of slip states whose bit just touches w = 0 (s = 0), misses it (s > 0) or
    sticks for a moment (s < 0): no chatter, the stick shrinks to nothing and the state
    after the touch depends continuously on s."""
    n = string1.n_disks
    k = string1.chain.link_stiffness
    break_away = MU_S * FIG3.eps
    # a point on the switching manifold at break-away, with the reaction torque rising
    touch = string1.make_state(
        np.array([1.15 * break_away / k[0], 1.15 * break_away / k[1], break_away / k[2]]),
        np.zeros(n),
    )
    assert reaction(1, touch) == pytest.approx(break_away, rel=1e-15)
    back = 0.05  # the slip flow run backwards from it keeps w_b > 0
    sol = solve_ivp(
        lambda _t, z: paper_field(1, np.append(z, np.zeros(4)), 1, FIG3.ups, FIG3.eps)[
            : 2 * n - 1
        ],
        (0.0, -back), string1.reduced(touch), method="DOP853", rtol=1e-13, atol=1e-13,
        dense_output=True,
    )
    assert np.min(sol.sol(np.linspace(-back, 0.0, 200)[:-1])[2 * n - 2]) > 0.0
    grazing = string1.make_state(sol.y[: n - 1, -1], sol.y[n - 1 :, -1])

    def after_touch(s: float) -> tuple[FloatArray, list[float], list[EventKind]]:
        y = grazing.copy()
        y[2 * n - 2] += s
        state, times, kinds = run(string1, HybridState(y, Mode.SLIP_FORWARD), FIG3, back + 0.3)
        return string1.reduced(state.y), times, kinds

    base, _, base_kinds = after_touch(0.0)
    assert set(base_kinds) <= {EventKind.GRAZE, EventKind.STOP, EventKind.BREAKAWAY_FORWARD}
    assert len(base_kinds) <= 2
    sticks = []
    for s in (-1e-2, -1e-4, -1e-6, -1e-8, -1e-10, -1e-12):
        final, times, kinds = after_touch(s)
        assert kinds == [EventKind.STOP, EventKind.BREAKAWAY_FORWARD], s
        assert times[1] == pytest.approx(back, abs=10 * math.sqrt(-s))
        sticks.append(times[1] - times[0])
        assert np.max(np.abs(final - base)) < 100 * math.sqrt(-s) + 1e-9
    assert all(a > b > 0.0 for a, b in itertools.pairwise(sticks))
    assert sticks[-1] < 1e-5
    for s in (1e-12, 1e-8, 1e-4):
        final, _, kinds = after_touch(s)
        assert set(kinds) <= {EventKind.GRAZE}, s
        assert np.max(np.abs(final - base)) < 100 * s + 1e-9


def test_zero_length_stick_on_the_boundary(string1: DrillString) -> None:
    """Stuck exactly at break-away: released at once when tau_r rises, kept when it falls."""
    n = string1.n_disks
    k = string1.chain.link_stiffness
    break_away = MU_S * FIG3.eps
    twists = np.array([1.15 * break_away / k[0], 1.15 * break_away / k[1], break_away / k[2]])
    rising = HybridState(string1.make_state(twists, np.zeros(n)), Mode.STICK)
    state, times, kinds = run(string1, rising, FIG3, 0.2)
    assert kinds[0] == EventKind.BREAKAWAY_FORWARD
    assert times[0] < 1e-12
    assert EventKind.FAILED_BREAKAWAY not in kinds
    assert float(string1.bit_speed(state.y)) > 0.0
    speeds = np.zeros(n)
    speeds[-2] = -2.0  # the collar unwinds the last link: tau_r falls from break-away
    twists = np.array([break_away / k[0], break_away / k[1], (break_away + 2.0 * ZB) / k[2]])
    falling = HybridState(string1.make_state(twists, speeds), Mode.STICK)
    assert reaction(1, falling.y) == pytest.approx(break_away, rel=1e-15)
    state, times, kinds = run(string1, falling, FIG3, 0.2)
    assert kinds == []
    assert state.mode == Mode.STICK
    assert float(string1.bit_speed(state.y)) == 0.0


def test_a_bit_without_weight_or_torque_stays_at_rest(string1: DrillString) -> None:
    """eps = 0 and ups = 0: |tau_r| = 0 = mu_sb eps sits on the limit of eq. (8), which
    keeps the bit stuck (the inequality is not strict); a torque above 0 releases it."""
    idle = OperatingPoint(0.0, 0.0)
    state, times, kinds = run(string1, rest(string1), idle, 1.0)
    assert kinds == [] and state.mode == Mode.STICK
    assert np.all(state.y == 0.0)
    state, times, kinds = run(string1, rest(string1), OperatingPoint(1e-9, 0.0), 1.0)
    assert kinds == [EventKind.BREAKAWAY_FORWARD] and times[0] < 1e-12


def test_permanent_sticking_has_no_chatter(string1: DrillString) -> None:
    """Fig. 3(a): the bit stops once and stays stuck, with its speed exactly zero."""
    n = string1.n_disks
    speeds = np.zeros(n)
    speeds[-1] = 3.5
    start = HybridState(
        string1.make_state(FIG3.ups / string1.chain.link_stiffness, speeds), Mode.SLIP_FORWARD
    )
    trajectory = simulate(string1, start, FIG3, 40.0, output_interval=0.05)
    assert [e.kind for e in trajectory.events] == [EventKind.STOP]
    assert trajectory.events[0].time == pytest.approx(0.28, abs=0.005)
    stuck = trajectory.t > trajectory.events[0].time
    assert np.all(trajectory.bit_speed[stuck] == 0.0)
    assert np.all(trajectory.mode[stuck] == Mode.STICK)


# --- the stepper -----------------------------------------------------------------------
def test_zeno_guard_raises_and_leaves_the_state_untouched(string1: DrillString) -> None:
    stepper = Stepper(string1, rest(string1), event_limit=3)
    stepper.advance(0.5, FIG3)  # no event yet (break-away at 0.89)
    before = stepper.state.copy()
    with pytest.raises(ZenoError, match="more than 3 mode switches"):
        stepper.advance(5.0, FIG3)
    np.testing.assert_array_equal(stepper.state.y, before.y)
    assert stepper.state.mode == before.mode
    assert stepper.state.time == before.time
    assert len(stepper.advance(2.0, FIG3)) == 3  # still usable with shorter intervals


def test_simulate_samples_every_output_interval_to_t_end(string1: DrillString) -> None:
    trajectory = simulate(string1, rest(string1), FIG3, 3.0, output_interval=0.4)
    assert trajectory.status == 0
    np.testing.assert_allclose(trajectory.t, np.linspace(0.0, 3.0, 9), atol=1e-12)
    assert trajectory.y.shape == (9, string1.state_size)
    assert trajectory.mode.tolist()[:3] == [Mode.STICK] * 3  # break-away at 0.89
    np.testing.assert_array_equal(trajectory.final.y, trajectory.y[-1])
    assert [e.kind for e in trajectory.events] == [
        EventKind.BREAKAWAY_FORWARD, EventKind.STOP
    ] * 2  # break-away at 0.89 and 1.96, stops at 1.76 and 2.83


_SUBPROCESS_RUN = """
import json, sys
import numpy as np
from drillstring_twin.model import (HybridState, Mode, OperatingPoint, Stepper, advance_batch,
    drill_string)
from drillstring_twin.model import _jit
out = {"jit": _jit.JIT_ENABLED}
for n_pipes, ups, eps, duration in ((1, 129.42, 174.72, 3.0), (3, 140.0, 185.0, 3.0)):
    system = drill_string(n_pipes)
    n = system.n_disks
    start = HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)
    stepper = Stepper(system, start)
    events = []
    for _ in range(4):
        events += stepper.advance(duration / 4, OperatingPoint(ups, eps))
    batch = np.array([start.y, start.y + 0.3, start.y - 0.2])
    result = advance_batch(system, batch, np.array([0, 1, -1]), OperatingPoint(ups, eps), 1.5)
    out[str(n_pipes)] = {
        "y": stepper.state.y.tolist(), "mode": int(stepper.state.mode),
        "events": [[e.time, int(e.kind)] for e in events],
        "batch": result.y.tolist(), "batch_modes": result.mode.tolist(),
    }
json.dump(out, sys.stdout)
"""


def _run_in_subprocess(no_jit: bool) -> dict[str, object]:
    env = dict(os.environ)
    env.pop("DRILLSTRING_TWIN_NO_JIT", None)
    if no_jit:
        env["DRILLSTRING_TWIN_NO_JIT"] = "1"
    done = subprocess.run(
        [sys.executable, "-c", _SUBPROCESS_RUN], capture_output=True, text=True, env=env,
        timeout=300, check=True,
    )
    result: dict[str, object] = json.loads(done.stdout)
    return result


def test_numba_and_pure_python_give_identical_results() -> None:
    compiled = _run_in_subprocess(no_jit=False)
    interpreted = _run_in_subprocess(no_jit=True)
    assert compiled["jit"] is True
    assert interpreted["jit"] is False
    for key in ("1", "3"):
        a, b = compiled[key], interpreted[key]
        assert isinstance(a, dict)
        assert isinstance(b, dict)
        assert len(a["events"]) >= 2
        assert a["mode"] == b["mode"]
        assert a["batch_modes"] == b["batch_modes"]
        assert [e[1] for e in a["events"]] == [e[1] for e in b["events"]]
        np.testing.assert_allclose(
            [e[0] for e in a["events"]], [e[0] for e in b["events"]], rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(a["y"], b["y"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a["batch"], b["batch"], rtol=1e-12, atol=1e-12)


def test_advance_batch_equals_the_stepper_per_trajectory(string1: DrillString) -> None:
    rng = np.random.default_rng(7)
    n = string1.n_disks
    starts = [rest(string1), rotating_state(string1, 16.0, FIG3.ups)]
    for _ in range(4):
        starts.append(
            HybridState(
                string1.make_state(rng.uniform(0, 5, n - 1), rng.uniform(0, 15, n)),
                Mode.SLIP_FORWARD,
            )
        )
    result = advance_batch(
        string1, np.array([s.y for s in starts]), np.array([int(s.mode) for s in starts]),
        FIG3, 4.0,
    )
    assert np.all(result.status == 0)
    for i, start in enumerate(starts):
        stepper = Stepper(string1, start)
        events = stepper.advance(4.0, FIG3)
        np.testing.assert_allclose(result.y[i], stepper.state.y, rtol=1e-13, atol=1e-13)
        assert result.mode[i] == int(stepper.state.mode)
        for kind in EventKind:
            assert result.event_counts[i, int(kind)] == sum(e.kind == kind for e in events)
    assert result.event_counts.sum() > 0


def test_stepper_with_changing_commands_equals_simulate_piecewise(
    string1: DrillString,
) -> None:
    schedule = [
        (FIG3, 2.0),
        (OperatingPoint(ups=160.0, eps=150.0), 1.5),
        (OperatingPoint(ups=110.0, eps=200.0), 2.5),
    ]
    interval = 0.05
    stepper = Stepper(string1, rest(string1))
    pieces_state = rest(string1)
    for point, duration in schedule:
        stepper_events = []
        samples = []
        for _ in range(round(duration / interval)):
            stepper_events += stepper.advance(interval, point)
            samples.append(stepper.state.y.copy())
        piece = simulate(
            string1, pieces_state, point, pieces_state.time + duration, output_interval=interval
        )
        pieces_state = piece.final
        np.testing.assert_allclose(piece.y[1:], samples, rtol=1e-13, atol=1e-12)
        assert [e.kind for e in piece.events] == [e.kind for e in stepper_events]
        np.testing.assert_allclose(
            [e.time for e in piece.events], [e.time for e in stepper_events], atol=1e-12
        )
        assert piece.final.mode == stepper.state.mode
    assert stepper.state.time == pytest.approx(6.0, abs=1e-12)


def test_lowering_the_weight_on_bit_releases_a_stuck_bit_at_once(string1: DrillString) -> None:
    """Commands change between intervals: stuck with tau_r = ups below break-away, then eps
    drops so that mu_sb eps < ups: the bit breaks away at the start of the next interval."""
    stuck = HybridState(
        string1.make_state(FIG3.ups / string1.chain.link_stiffness, np.zeros(string1.n_disks)),
        Mode.STICK,
    )
    stepper = Stepper(string1, stuck)
    assert stepper.advance(1.0, FIG3) == []
    lighter = OperatingPoint(ups=FIG3.ups, eps=0.95 * FIG3.ups / MU_S)
    events = stepper.advance(0.1, lighter)
    assert events[0].kind == EventKind.BREAKAWAY_FORWARD
    assert events[0].time == pytest.approx(1.0, abs=1e-12)
    assert stepper.state.mode == Mode.SLIP_FORWARD


# --- bad input -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("mode", "bit_speed", "bad"),
    [
        (Mode.STICK, 1.0, None),
        (Mode.SLIP_FORWARD, -1.0, None),
        (Mode.SLIP_BACKWARD, 1.0, None),
        (Mode.SLIP_FORWARD, 1.0, math.nan),
        (Mode.SLIP_FORWARD, 1.0, math.inf),
    ],
)
def test_stepper_rejects_inconsistent_or_non_finite_states(
    string1: DrillString, mode: Mode, bit_speed: float, bad: float | None
) -> None:
    """A stuck bit that moves, a bit slipping against its mode, or a NaN in the state are
    bad input: a clear error, not a silent reset of the bit speed or a NaN trajectory."""
    n = string1.n_disks
    speeds = np.full(n, 5.0)
    speeds[-1] = bit_speed
    y = string1.make_state(np.ones(n - 1), speeds)
    if bad is not None:
        y[0] = bad
    with pytest.raises(ValueError, match=r"bit|finite"):
        Stepper(string1, HybridState(y, mode))


def test_stepper_rejects_bad_intervals_and_commands(string1: DrillString) -> None:
    stepper = Stepper(string1, rest(string1))
    for interval in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="interval"):
            stepper.advance(interval, FIG3)
    with pytest.raises(ValueError, match="eps"):
        OperatingPoint(ups=100.0, eps=-1.0)
    with pytest.raises(ValueError, match="ups"):
        OperatingPoint(ups=math.nan, eps=100.0)
    with pytest.raises(ValueError, match="max_step"):
        Stepper(string1, rest(string1), max_step=0.0)
    assert stepper.state.time == 0.0


def test_model_imports_no_ros() -> None:
    code = (
        "import sys, drillstring_twin.model, drillstring_twin.model.kernel;"
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'rosbags', 'mcap')"
        " or m.startswith('drillstring_twin.nodes')];"
        "print(','.join(bad))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert done.stdout.strip() == ""
