"""Look-ahead prediction (analysis.lookahead): the truth check of issue 13 and unit tests.

Truth check: starts whose fate simulation knows (rest, ``x_c``, ``x_bs`` and the starts
of the basin figure's slice) at P1-P3 of Fig. 8 (10 pipes) and on the Fig. 4 sweep (1
pipe). The prediction made from the state after the first simulated second must name the
attractor that the regime classifier confirms after 60 slowest stick periods ``T_slow``
(:func:`~drillstring_twin.analysis.basins.slowest_stick_period`), for at least 95 % of
the starts (those still transient then are left out).

Truths of the unit tests: the Lyapunov level sets are invariant (the stuck string's flow
is linear, eq. (7), so its ellipsoid is exact up to the break-away of eq. (8)), the
ellipsoids exist only around stable equilibria, and the ensemble's statistics are those
of the noise it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from drillstring_twin.analysis.basins import slice_states, slowest_stick_period
from drillstring_twin.analysis.boundaries import ROTATION, STICK_SLIP, STICKING
from drillstring_twin.analysis.boundary_file import read_boundaries
from drillstring_twin.analysis.lookahead import (
    FATES,
    ROTATION_SPEED_MARGIN,
    UNRESOLVED,
    Ellipsoid,
    PredictionSettings,
    certificates,
    certified_ellipsoid,
    ensemble,
    predict,
)
from drillstring_twin.model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    Regime,
    SIScale,
    SpeedPoint,
    advance_batch,
    classify,
    drill_string,
    held_rotation,
    held_sticking,
    initial_state,
    load_rig,
    override_rig,
    simulate,
    stable_rotation,
    sticking_state,
)
from drillstring_twin.model.equilibria import sticking_exists
from drillstring_twin.resources import config_file

SCALE = SIScale()
TRUTH_SETTINGS = PredictionSettings(
    horizon=SCALE.time_from_si(60.0), horizon_limit=SCALE.time_from_si(600.0),
    twist_noise=1e-3, speed_noise=1e-2,
)
FIRST_SECOND = SCALE.time_from_si(1.0)
SETTLE_PERIODS = 60.0  # T_slow advanced before the truth is judged
WINDOW_PERIODS = 6.0  # T_slow of bit speed the classifier judges
SAMPLES_PER_PERIOD = 300
SLICE_SPEEDS = (0.3, 0.7, 1.0, 1.3)  # times the stable rotation's speed w_c
SLICE_TWISTS = (0.3, 0.8)
FALLBACK_SPEED = 5.0  # w_c where there is no stable rotation
FIG8 = [(10, 235.0, 168.0), (10, 300.0, 215.0), (10, 368.0, 246.0)]  # P1-P3: (n, eps, ups)
FIG4 = [(1, eps, 129.42) for eps in (163.0, 170.0, 178.0, 182.5)]
REQUIRED_HIT_RATE = 0.95
REQUIRED_STARTS = 40
P1 = OperatingPoint(ups=168.0, eps=235.0)


def claimed_attractors(system: DrillString, point: OperatingPoint) -> frozenset[str]:
    """The attractors the shipped boundary file claims at ``point``."""
    path = config_file("boundaries", f"boundaries_n{system.params.n_pipes}.json")
    boundaries = read_boundaries(path, system.params, match_pipes=False)
    return frozenset(str(a) for a in boundaries.attractors(point.eps, point.ups))


def truth_starts(system: DrillString, point: OperatingPoint) -> list[tuple[str, HybridState]]:
    """Rest, ``x_c`` and ``x_bs`` where they exist, and the basin slice's starts."""
    starts = [("rest", initial_state(system, point, "rest"))]
    rotation = stable_rotation(system, point)
    if rotation is not None:
        starts.append(("x_c", rotation.state))
    if sticking_exists(system, point):
        starts.append(("x_bs", sticking_state(system, point.ups)))
    w_c = rotation.speed if rotation is not None else FALLBACK_SPEED
    speeds = np.repeat(np.array(SLICE_SPEEDS) * w_c, len(SLICE_TWISTS))
    twists = np.tile(np.array(SLICE_TWISTS), len(SLICE_SPEEDS))
    states, modes = slice_states(system, point, speeds, twists)
    starts += [
        (f"slice w={w:.2f} s={s}", HybridState(y, Mode(int(m))))
        for w, s, y, m in zip(speeds, twists, states, modes, strict=True)
    ]
    return starts


def _batch(starts: list[tuple[str, HybridState]]) -> tuple[np.ndarray, np.ndarray]:
    states = np.array([state.y for _, state in starts])
    modes = np.array([int(state.mode) for _, state in starts], dtype=np.int64)
    return states, modes


def known_fates(
    system: DrillString, point: OperatingPoint, starts: list[tuple[str, HybridState]]
) -> list[Regime]:
    """What the classifier says of each start's bit speed after 60 ``T_slow``."""
    period = slowest_stick_period(system)
    states, modes = _batch(starts)
    settled = advance_batch(system, states, modes, point, SETTLE_PERIODS * period)
    dt = period / SAMPLES_PER_PERIOD
    fates = []
    for y, mode in zip(settled.y, settled.mode, strict=True):
        run = simulate(system, HybridState(y, Mode(int(mode))), point, WINDOW_PERIODS * period, dt)
        fates.append(classify(run.bit_speed, dt).regime)
    return fates


@dataclass(frozen=True)
class Outcome:
    """One start of the truth check: where, which, what was predicted and what happened."""

    where: str
    start: str
    predicted: str
    probability: float
    truth: Regime


@pytest.fixture(scope="module")
def truth_outcomes() -> list[Outcome]:
    outcomes = []
    for n, eps, ups in FIG8 + FIG4:
        system, point = drill_string(n), OperatingPoint(ups=ups, eps=eps)
        attractors = claimed_attractors(system, point)
        starts = truth_starts(system, point)
        states, modes = _batch(starts)
        after = advance_batch(system, states, modes, point, FIRST_SECOND)
        fates = known_fates(system, point, starts)
        for (name, _), y, mode, truth in zip(starts, after.y, after.mode, fates, strict=True):
            state = HybridState(y, Mode(int(mode)), FIRST_SECOND)
            prediction = predict(system, state, point, TRUTH_SETTINGS, attractors)
            label = str(prediction.predicted_attractor)
            outcomes.append(Outcome(
                f"n={n} eps={eps:g} ups={ups:g}", name, label,
                prediction.probabilities[prediction.predicted_attractor], truth,
            ))
    return outcomes


def test_the_first_seconds_prediction_names_the_attractor_reached(
    truth_outcomes: list[Outcome],
) -> None:
    judged = [o for o in truth_outcomes if o.truth != Regime.TRANSIENT]
    misses = [o for o in judged if o.predicted != o.truth.value]
    rate = 1.0 - len(misses) / len(judged)
    print(f"\nlook-ahead truth check: {len(judged) - len(misses)} of {len(judged)} starts "
          f"({100 * rate:.1f} %), {len(truth_outcomes) - len(judged)} still transient")
    print(f"{'point':<28}{'start':<22}{'predicted':<20}{'p':>6}  truth")
    for o in misses:
        print(f"{o.where:<28}{o.start:<22}{o.predicted:<20}{o.probability:6.2f}  {o.truth.value}")
    assert len(judged) >= REQUIRED_STARTS
    assert rate >= REQUIRED_HIT_RATE
    # every attractor is among the truths, so the rate is not a single label's frequency
    assert {o.truth for o in judged} == {
        Regime.CONSTANT_ROTATION, Regime.STICK_SLIP, Regime.BIT_STICKING
    }


def test_the_equilibria_are_predicted_with_certainty(truth_outcomes: list[Outcome]) -> None:
    for o in truth_outcomes:
        if o.start == "x_c":
            assert (o.predicted, o.probability) == (ROTATION, 1.0), o
        if o.start == "x_bs":
            assert (o.predicted, o.probability) == (STICKING, 1.0), o


# ---------------------------------------------------------------------------------------
# Certificates
# ---------------------------------------------------------------------------------------
def _lyapunov_ratio(ellipsoid: Ellipsoid, states: np.ndarray) -> np.ndarray:
    """``(x - x*)^T P (x - x*) / level`` of kernel states (rows)."""
    offset = states[:, ellipsoid.indices] - ellipsoid.centre
    values = np.einsum("bi,ij,bj->b", offset, ellipsoid.matrix, offset)
    return np.asarray(values / ellipsoid.level)


def _on_level(matrix: np.ndarray, level: float, direction: np.ndarray, ratio: float) -> np.ndarray:
    """``direction`` scaled onto the level set ``ratio * level``."""
    return direction * math.sqrt(ratio * level / float(direction @ matrix @ direction))


@pytest.mark.parametrize(("n", "point"), [(10, P1), (1, OperatingPoint(ups=129.42, eps=163.0))])
def test_the_rotation_ellipsoid_is_invariant_and_converges(n: int, point: OperatingPoint) -> None:
    system = drill_string(n)
    rotation = stable_rotation(system, point)
    ellipsoid = certificates(system, point).rotation
    assert rotation is not None and ellipsoid is not None
    assert ellipsoid.contains(rotation.state.y[None, :])[0]
    rng = np.random.default_rng(5)
    fastest = np.linalg.solve(ellipsoid.matrix, np.eye(ellipsoid.indices.size)[
        system.layout.bit_speed])  # the point of the ellipsoid with the largest bit speed
    top = _on_level(ellipsoid.matrix, ellipsoid.level, fastest, 1.0)
    bit = int(np.flatnonzero(ellipsoid.indices == system.layout.bit_speed)[0])
    assert top[bit] == pytest.approx(ROTATION_SPEED_MARGIN * rotation.speed, rel=1e-9)
    directions = [fastest, -fastest] + [
        rng.standard_normal(ellipsoid.indices.size) for _ in range(4)
    ]
    for direction in directions:
        y = rotation.state.y.copy()
        y[ellipsoid.indices] += _on_level(ellipsoid.matrix, ellipsoid.level, direction, 0.99)
        assert ellipsoid.contains(y[None, :])[0]
        run = simulate(system, HybridState(y, Mode.SLIP_FORWARD), point, 40.0 * math.pi, 0.02)
        ratio = _lyapunov_ratio(ellipsoid, run.y)
        assert not run.events  # never stops: the bit speed stays near w_c
        assert np.all(ratio <= 0.99 + 1e-9)
        assert ratio[-1] < 1e-6


@pytest.mark.parametrize(("n", "point"), [(10, P1), (1, OperatingPoint(ups=129.42, eps=182.5))])
def test_the_sticking_ellipsoid_is_the_largest_that_holds_the_bit(
    n: int, point: OperatingPoint
) -> None:
    system = drill_string(n)
    ellipsoid = certificates(system, point).sticking
    assert ellipsoid is not None
    stuck = sticking_state(system, point.ups).y
    assert ellipsoid.contains(stuck[None, :])[0]
    static = system.params.mu_sb * point.eps
    gradient = system.reaction_gradient()[ellipsoid.indices]
    tangent = np.linalg.solve(ellipsoid.matrix, gradient)  # toward the break-away plane
    rng = np.random.default_rng(11)
    directions = [tangent] + [rng.standard_normal(ellipsoid.indices.size) for _ in range(6)]
    inside, outside = [], []  # outside: 1.02 and 25 times the level, in turn
    for direction in directions:
        for ratio, into in ((0.98, inside), (1.02, outside), (25.0, outside)):
            y = stuck.copy()
            y[ellipsoid.indices] += _on_level(ellipsoid.matrix, ellipsoid.level, direction, ratio)
            into.append(y)
    duration = 50.0 * slowest_stick_period(system)
    held = advance_batch(system, np.array(inside), np.full(len(inside), int(Mode.STICK)),
                         point, duration)
    assert not np.any(_broke_away(held.event_counts))  # inside: stuck for ever
    assert np.all(held.mode == int(Mode.STICK))
    left = advance_batch(system, np.array(outside), np.full(len(outside), int(Mode.STICK)),
                         point, duration)
    broken = _broke_away(left.event_counts)
    # just past the tangent point on the break-away side: over the break-away torque
    assert system.reaction_torque(outside[0]) > static and broken[0]
    # far outside in some directions whose reaction torque starts within break-away,
    # the stuck flow itself carries the string over
    assert any(abs(system.reaction_torque(outside[k])) < static and broken[k]
               for k in range(3, len(outside), 2))


def _broke_away(event_counts: np.ndarray) -> np.ndarray:
    kinds = [int(EventKind.BREAKAWAY_FORWARD), int(EventKind.BREAKAWAY_BACKWARD)]
    return np.asarray(event_counts[:, kinds].sum(axis=1) > 0)


def test_no_certificate_where_the_equilibrium_is_unstable_or_absent() -> None:
    system = drill_string(1)
    past_hopf = OperatingPoint(ups=129.42, eps=182.5)  # stick-slip or sticking only
    assert stable_rotation(system, past_hopf) is None
    assert certificates(system, past_hopf).rotation is None
    assert certificates(system, past_hopf).sticking is not None
    no_sticking = OperatingPoint(ups=129.42, eps=150.0)  # ups > mu_sb eps
    assert not sticking_exists(system, no_sticking)
    assert certificates(system, no_sticking).sticking is None
    assert certificates(system, no_sticking).rotation is not None
    # the unstable rotation (the middle branch, past the fold) has an unstable slip matrix
    indices = np.arange(system.layout.reduced_size)
    centre = np.zeros(indices.size)
    bit = np.zeros(indices.size)
    bit[system.layout.bit_speed] = 1.0
    unstable = system.slip_matrix(system.friction_slope(0.5, 182.5))
    assert np.max(np.linalg.eigvals(unstable).real) > 0.0
    assert certified_ellipsoid(unstable, centre, indices, [(bit, 1.0)]) is None
    stable = system.slip_matrix(system.friction_slope(15.0, 163.0))
    assert certified_ellipsoid(stable, centre, indices, [(bit, 1.0)]) is not None
    assert certified_ellipsoid(stable, centre, indices, [(bit, 0.0)]) is None


def test_certificates_reject_bad_commands() -> None:
    with pytest.raises(ParameterError):
        certificates(drill_string(1), SpeedPoint(10.0, 100.0))  # a torque-driven string


# ---------------------------------------------------------------------------------------
# Settings and ensemble
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("changes", [
    {"horizon": math.nan}, {"horizon": -1.0}, {"horizon": 0.0}, {"horizon": math.inf},
    {"horizon": True}, {"horizon": "60"},
    {"horizon_limit": 5.0}, {"horizon_limit": math.nan}, {"horizon_limit": -20.0},
    {"members": 0}, {"members": 64.0}, {"members": True}, {"members": "64"},
    {"chunks": 0}, {"chunks": 2.5}, {"seed": -1}, {"seed": False},
    {"twist_noise": -1e-3}, {"twist_noise": math.nan}, {"speed_noise": -1e-2},
    {"speed_noise": math.inf}, {"max_step": 0.0}, {"max_step": math.nan},
])
def test_bad_settings_are_refused(changes: dict[str, object]) -> None:
    values: dict[str, object] = {"horizon": 10.0, "horizon_limit": 20.0} | changes
    with pytest.raises(ParameterError):
        PredictionSettings(**values)  # type: ignore[arg-type]


def test_the_limit_defaults_to_the_horizon() -> None:
    assert PredictionSettings(horizon=10.0).limit == 10.0
    assert PredictionSettings(horizon=10.0, horizon_limit=10.0).limit == 10.0
    assert PredictionSettings(horizon=10.0, horizon_limit=30.0).limit == 30.0


def test_the_ensemble_is_the_state_and_its_noisy_copies() -> None:
    system = drill_string(10)
    layout = system.layout
    state = stable_rotation(system, P1)
    assert state is not None
    settings = PredictionSettings(horizon=1.0, members=4000, twist_noise=1e-3, speed_noise=1e-2)
    states, modes = ensemble(system, state.state, settings)
    assert states.shape == (4000, layout.size) and modes.shape == (4000,)
    np.testing.assert_array_equal(states[0], state.state.y)
    offsets = states[1:] - state.state.y
    assert np.std(offsets[:, layout.twist_slice]) == pytest.approx(1e-3, rel=0.02)
    assert np.std(offsets[:, layout.speed_slice]) == pytest.approx(1e-2, rel=0.02)
    assert np.all(offsets[:, layout.bit_angle] == 0.0)
    assert np.all(offsets[:, layout.work_slice] == 0.0)
    assert np.all(modes == int(Mode.SLIP_FORWARD))
    again, _ = ensemble(system, state.state, settings)
    np.testing.assert_array_equal(again, states)  # the seed fixes the draw
    other, _ = ensemble(system, state.state, PredictionSettings(
        horizon=1.0, members=4000, twist_noise=1e-3, speed_noise=1e-2, seed=1))
    assert not np.array_equal(other[1:], states[1:])


def test_a_stuck_bit_stays_stuck_in_every_member() -> None:
    system = drill_string(10)
    stuck = sticking_state(system, P1.ups)
    settings = PredictionSettings(horizon=1.0, members=500, twist_noise=1e-3, speed_noise=1e-2)
    states, modes = ensemble(system, stuck, settings)
    assert np.all(states[:, system.layout.bit_speed] == 0.0)
    assert np.all(modes == int(Mode.STICK))
    others = system.speeds(states[1:])[:, :-1]
    assert np.all(others != 0.0)  # the disks above the bit are perturbed


@pytest.mark.parametrize("mode", [Mode.SLIP_FORWARD, Mode.SLIP_BACKWARD])
def test_members_whose_bit_speed_would_reverse_start_stuck(mode: Mode) -> None:
    system = drill_string(1)
    y = sticking_state(system, 100.0).y.copy()
    y[system.layout.speed_slice] = int(mode) * 2e-3
    settings = PredictionSettings(horizon=1.0, members=2000, speed_noise=1e-2)
    states, modes = ensemble(system, HybridState(y, mode), settings)
    bit = states[:, system.layout.bit_speed]
    stuck = modes == int(Mode.STICK)
    assert 0.3 < np.mean(stuck) < 0.5  # P(N(2e-3, 1e-2) < 0) = 0.42
    assert np.all(bit[stuck] == 0.0)
    assert np.all(bit[~stuck] * int(mode) > 0.0)
    assert np.all(modes[~stuck] == int(mode))
    for row, m in zip(states, modes, strict=True):
        system.check_state(row, Mode(int(m)))  # each member is a state of the string


# ---------------------------------------------------------------------------------------
# Predictions
# ---------------------------------------------------------------------------------------
QUICK = PredictionSettings(
    horizon=SCALE.time_from_si(60.0), horizon_limit=SCALE.time_from_si(600.0),
    members=16, twist_noise=1e-3, speed_noise=1e-2,
)


def test_from_the_rotation_the_prediction_is_constant_rotation() -> None:
    system = drill_string(10)
    rotation = stable_rotation(system, P1)
    assert rotation is not None
    prediction = predict(system, rotation.state, P1, QUICK)
    assert prediction.predicted_attractor == ROTATION
    assert prediction.probabilities[ROTATION] == 1.0
    assert 0.0 < prediction.time_to_settle <= QUICK.horizon
    assert prediction.members == 16 and prediction.compute_s > 0.0
    assert sum(prediction.probabilities.values()) == pytest.approx(1.0)
    assert set(prediction.probabilities) == set(FATES)


def test_from_the_stuck_string_the_prediction_is_bit_sticking() -> None:
    system = drill_string(10)
    prediction = predict(system, sticking_state(system, P1.ups), P1, QUICK)
    assert prediction.predicted_attractor == STICKING
    assert prediction.probabilities[STICKING] == 1.0
    assert math.isfinite(prediction.time_to_settle)


def _stick_slip_start(system: DrillString) -> HybridState:
    """The slice start ``(0.3 w_c, 0.3)`` at P1, which simulation takes into stick-slip."""
    rotation = stable_rotation(system, P1)
    assert rotation is not None
    states, modes = slice_states(system, P1, np.array([0.3 * rotation.speed]), np.array([0.3]))
    return HybridState(states[0], Mode(int(modes[0])))


def test_without_a_stable_cycle_no_member_is_called_stick_slip() -> None:
    system = drill_string(10)
    start = _stick_slip_start(system)
    limit = 6.0 * slowest_stick_period(system)
    settings = PredictionSettings(horizon=limit / 2, horizon_limit=limit, members=8,
                                  twist_noise=1e-3, speed_noise=1e-2)
    free = predict(system, start, P1, settings)
    assert free.predicted_attractor == STICK_SLIP  # so the restriction has work to do
    ruled_out = predict(system, start, P1, settings, frozenset({ROTATION, STICKING}))
    assert ruled_out.probabilities[STICK_SLIP] == 0.0
    assert ruled_out.predicted_attractor == UNRESOLVED  # still stopping: in transit
    assert math.isnan(ruled_out.time_to_settle)
    assert ruled_out.horizon == pytest.approx(limit / 2)  # asked for
    assert ruled_out.followed == pytest.approx(limit)  # the undecided went on to the limit


def test_a_horizon_limit_equal_to_the_horizon_stops_there() -> None:
    system = drill_string(10)
    start = _stick_slip_start(system)
    settings = PredictionSettings(horizon=5.0, members=4)
    prediction = predict(system, start, P1, settings)
    assert prediction.horizon == pytest.approx(5.0)
    assert prediction.followed == pytest.approx(5.0)
    assert prediction.predicted_attractor == UNRESOLVED  # < T_slow: not yet decided


@pytest.fixture(scope="module")
def paper_rig_n1() -> object:
    return override_rig(load_rig(config_file("rigs", "paper.yaml")), {"pipe_elements": 1})


def _speed_string(rig: object, controller: str) -> DrillString:
    top = rig.design_top_drive(controller)  # type: ignore[attr-defined]
    return DrillString(rig.model_parameters(), top.speed_loop(rig.si_scale()))  # type: ignore[attr-defined]


@pytest.mark.parametrize("controller", ["stiff_pi", "soft_torque", "z_torque"])
def test_a_speed_driven_string_is_predicted_to_hold_its_equilibria(
    paper_rig_n1: object, controller: str
) -> None:
    system = _speed_string(paper_rig_n1, controller)
    setpoint = SCALE.speed_from_si(2.0 * math.pi)  # 60 rpm
    point = SpeedPoint(setpoint, 4000.0)  # a stable held rotation and a held sticking
    rotation, stuck = held_rotation(system, point), held_sticking(system, point)
    assert rotation.stable and stuck is not None and stuck.stable
    found = certificates(system, point)
    assert found.rotation is not None and found.sticking is not None
    settings = PredictionSettings(horizon=10.0, horizon_limit=60.0, members=16,
                                  twist_noise=1e-4, speed_noise=1e-3)
    held = predict(system, rotation.state, point, settings)
    assert (held.predicted_attractor, held.probabilities[ROTATION]) == (ROTATION, 1.0)
    kept = predict(system, stuck.state, point, settings)
    assert (kept.predicted_attractor, kept.probabilities[STICKING]) == (STICKING, 1.0)


def test_a_speed_driven_state_must_hold_the_commanded_setpoint(paper_rig_n1: object) -> None:
    system = _speed_string(paper_rig_n1, "soft_torque")
    setpoint = SCALE.speed_from_si(2.0 * math.pi)
    rotation = held_rotation(system, SpeedPoint(setpoint, 4000.0))
    settings = PredictionSettings(horizon=1.0, members=2)
    with pytest.raises(ParameterError, match="setpoint"):
        predict(system, rotation.state, SpeedPoint(1.1 * setpoint, 4000.0), settings)


def test_a_state_of_another_string_is_refused() -> None:
    state = sticking_state(drill_string(1), 100.0)
    with pytest.raises(ValueError, match="shape"):
        predict(drill_string(10), state, P1, PredictionSettings(horizon=1.0, members=2))

