"""Refusals and edge paths of the model API not exercised elsewhere: state checks, stepper
and batch arguments, named initial states, regime thresholds, a Zeno stop in simulate."""

from __future__ import annotations

import numpy as np
import pytest

from drillstring_twin.model import (
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    ParameterError,
    RegimeThresholds,
    Stepper,
    ZenoError,
    advance_batch,
    drill_string,
    initial_state,
    simulate,
)
from drillstring_twin.model import stepper as stepper_module

FIG3 = OperatingPoint(ups=129.42, eps=174.72)


def test_release_threshold_below_the_rotation_threshold_is_refused() -> None:
    with pytest.raises(ParameterError, match="rotation_release_ssi must be >= rotation_ssi"):
        RegimeThresholds(rotation_ssi=0.2, rotation_release_ssi=0.1)
    assert RegimeThresholds(rotation_ssi=0.2, rotation_release_ssi=0.2).rotation_release_ssi == 0.2


def test_state_of_the_wrong_size_is_refused() -> None:
    system = drill_string(1)
    rest = initial_state(system, FIG3, "rest")
    with pytest.raises(ValueError, match=r"state has shape \(4,\)"):
        system.check_state(rest.y[:4], Mode.STICK)
    with pytest.raises(ValueError, match="shape"):
        Stepper(system, HybridState(np.zeros(system.state_size + 1), Mode.STICK))


@pytest.mark.parametrize("limit", [0, -3, True, 2.5, "10"])
def test_event_limit_must_be_a_positive_integer(limit: object) -> None:
    system = drill_string(1)
    with pytest.raises(ParameterError, match="event_limit must be an integer >= 1"):
        Stepper(system, initial_state(system, FIG3, "rest"), event_limit=limit)  # type: ignore[arg-type]


def test_batch_of_the_wrong_shape_is_refused() -> None:
    system = drill_string(1)
    rest = initial_state(system, FIG3, "rest").y
    with pytest.raises(ParameterError, match=r"expected states of shape \(B, 11\)"):
        advance_batch(system, np.stack([rest, rest]), np.array([1]), FIG3, 1.0)
    with pytest.raises(ParameterError, match="expected states"):
        advance_batch(system, rest, np.array([1]), FIG3, 1.0)  # one state, not a batch


def test_named_initial_states_that_do_not_exist_are_refused() -> None:
    system = drill_string(1)
    beyond_fold = OperatingPoint(ups=129.42, eps=190.0)  # past F1 (183.4): no rotation
    with pytest.raises(ParameterError, match="no stable constant rotation"):
        initial_state(system, beyond_fold, "rotating")
    below_beb = OperatingPoint(ups=129.42, eps=150.0)  # ups > mu_sb eps = 120
    with pytest.raises(ParameterError, match="no sticking equilibrium"):
        initial_state(system, below_beb, "sticking")
    with pytest.raises(ParameterError, match="initial state must be one of"):
        initial_state(system, FIG3, "spinning")  # type: ignore[arg-type]
    # each of the three exists where it should, consistent with its mode
    assert initial_state(system, below_beb, "rotating").mode == Mode.SLIP_FORWARD
    stuck = initial_state(system, beyond_fold, "sticking")
    assert stuck.mode == Mode.STICK
    assert float(system.bit_speed(stuck.y)) == 0.0


def test_simulate_stops_at_a_zeno_error_with_status_1(monkeypatch: pytest.MonkeyPatch) -> None:
    """A Zeno sequence in the third interval ends the run there: status 1, the message, the
    samples and events before it."""
    real_advance = stepper_module.Stepper.advance
    calls = {"n": 0}

    def advance(
        self: Stepper, interval: float, point: OperatingPoint
    ) -> list[stepper_module.Event]:
        calls["n"] += 1
        if calls["n"] == 3:
            raise ZenoError("chatter at the test's request")
        return real_advance(self, interval, point)

    monkeypatch.setattr(stepper_module.Stepper, "advance", advance)
    system = drill_string(1)
    result = simulate(system, initial_state(system, FIG3, "rest"), FIG3, 10.0, output_interval=1.0)
    assert result.status == 1
    assert result.message == "chatter at the test's request"
    assert result.t.tolist() == [0.0, 1.0, 2.0]
    assert result.y.shape == (3, system.state_size)
    assert result.final.time == pytest.approx(2.0)
    assert all(isinstance(e.kind, EventKind) for e in result.events)
