"""Model parameters (Table 1), their validation, and the SI scaling of MODEL_NOTES.md."""

from __future__ import annotations

import math
from typing import Any

import pytest

from drillstring_twin.model import ModelParameters, ParameterError, SIScale
from drillstring_twin.model.parameters import command_refusal

TABLE_1 = {
    "gamma_p": 3.08,
    "gamma_r": 0.82,
    "gamma_b": 0.49,
    "zeta_r": 1.27,
    "zeta_b": 1.20,
    "zeta_rt": 2.73,
    "zeta_rb": 0.53,
    "beta_p": 28.31,
    "beta_r": 43.68,
    "beta_b": 36.80,
    "mu_cb": 0.45,
    "mu_sb": 0.8,
}


def test_defaults_are_table_1() -> None:
    params = ModelParameters()
    for name, value in TABLE_1.items():
        assert getattr(params, name) == value, name
    assert params.n_pipes == 1
    assert params.n_disks == 4
    assert params.friction_decay == 0.14  # the rate the paper's numbers need (MODEL_NOTES)
    assert params.as_dict() == {**TABLE_1, "n_pipes": 1, "friction_decay": 0.14}


def test_with_pipes_keeps_everything_else() -> None:
    params = ModelParameters(gamma_b=0.5).with_pipes(10)
    assert params.n_pipes == 10
    assert params.n_disks == 13
    assert params.gamma_b == 0.5


def test_friction_law_of_eq_4() -> None:
    params = ModelParameters()
    eps = 174.72
    assert params.break_away_torque(eps) == pytest.approx(0.8 * eps, rel=1e-15)
    expected = (0.45 + 0.35 * math.exp(-0.14 * 3.0)) * eps
    assert params.friction_torque(3.0, eps) == pytest.approx(expected, rel=1e-15)
    assert params.friction_torque(-3.0, eps) == pytest.approx(-expected, rel=1e-15)
    # just off zero the friction is the static one, far away the Coulomb level
    assert params.friction_torque(1e-12, eps) == pytest.approx(0.8 * eps, rel=1e-12)
    assert params.friction_torque(1e4, eps) == pytest.approx(0.45 * eps, rel=1e-12)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"gamma_p": -3.08}, "gamma_p must be > 0"),
        ({"gamma_b": 0.0}, "gamma_b must be > 0"),
        ({"gamma_r": math.nan}, "gamma_r must be finite"),
        ({"beta_p": math.inf}, "beta_p must be finite"),
        ({"zeta_rb": -math.inf}, "zeta_rb must be finite"),
        ({"zeta_b": -0.1}, "zeta_b must be >= 0"),
        ({"friction_decay": -0.14}, "friction_decay must be >= 0"),
        ({"n_pipes": 0}, "n_pipes must be >= 1"),
        ({"n_pipes": -2}, "n_pipes must be >= 1"),
        ({"n_pipes": 1.5}, "n_pipes must be an integer"),
        ({"n_pipes": 2.0}, "n_pipes must be an integer"),
        ({"n_pipes": True}, "n_pipes must be an integer"),
        ({"n_pipes": "3"}, "n_pipes must be an integer"),
        ({"gamma_p": True}, "gamma_p must be a real number"),
        ({"beta_b": "36.8"}, "beta_b must be a real number"),
        ({"mu_sb": None}, "mu_sb must be a real number"),
        ({"mu_cb": 0.9}, "must not exceed mu_sb"),
    ],
)
def test_bad_parameters_raise_clear_errors(overrides: dict[str, Any], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        ModelParameters(**overrides)


def test_parameter_error_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="gamma_p"):
        ModelParameters(gamma_p=-1.0)


def test_integers_are_accepted_as_reals_and_stored_as_floats() -> None:
    params = ModelParameters(n_pipes=3, beta_p=28, mu_cb=0)
    assert params.beta_p == 28.0
    assert isinstance(params.beta_p, float)
    assert params.mu_cb == 0.0
    assert ModelParameters(mu_cb=0.8).mu_cb == 0.8  # equal coefficients: plain Coulomb


def test_parameters_are_immutable() -> None:
    params = ModelParameters()
    with pytest.raises(AttributeError):
        params.gamma_p = 1.0  # type: ignore[misc]


def test_si_units_of_the_notes() -> None:
    scale = SIScale()
    assert scale.table_inertia == 930.0
    assert scale.pipe_damping == pytest.approx(151.43, abs=5e-3)
    assert scale.bit_radius == 0.155575
    assert scale.time_unit == pytest.approx(6.1414, abs=5e-5)
    assert scale.speed_unit == pytest.approx(0.16283, abs=5e-6)
    assert scale.torque_unit == pytest.approx(24.658, abs=5e-4)
    assert scale.wob_unit == pytest.approx(158.49, abs=5e-3)


def test_si_values_of_the_fig_3_operating_point() -> None:
    scale = SIScale()
    assert scale.torque_to_si(129.42) == pytest.approx(3191.0, abs=0.5)
    assert scale.wob_to_si(174.72) == pytest.approx(27.69e3, abs=5.0)
    assert scale.speed_to_si(12.12) == pytest.approx(1.97, abs=5e-3)
    assert scale.time_to_si(1.0888) == pytest.approx(1.0888 * 6.1414, rel=1e-4)


def test_si_definitions_of_section_2_2() -> None:
    """tau = (c_p / J0) t, w = (J0 / c_p) phi', ups = J0 u / c_p^2, eps = J0 R_b W_b / c_p^2."""
    scale = SIScale(table_inertia=500.0, pipe_damping=100.0, bit_radius=0.1)
    assert scale.time_from_si(10.0) == pytest.approx(100.0 / 500.0 * 10.0, rel=1e-15)
    assert scale.speed_from_si(2.0) == pytest.approx(500.0 / 100.0 * 2.0, rel=1e-15)
    assert scale.torque_from_si(3.0) == pytest.approx(500.0 * 3.0 / 100.0**2, rel=1e-15)
    assert scale.wob_from_si(4.0) == pytest.approx(500.0 * 0.1 * 4.0 / 100.0**2, rel=1e-15)


@pytest.mark.parametrize("quantity", ["time", "speed", "torque", "wob"])
@pytest.mark.parametrize("value", [0.0, 1e-9, 0.5, 129.42, -174.72, 3.2e5])
def test_si_round_trips_both_ways(quantity: str, value: float) -> None:
    scale = SIScale()
    to_si = getattr(scale, f"{quantity}_to_si")
    from_si = getattr(scale, f"{quantity}_from_si")
    assert from_si(to_si(value)) == pytest.approx(value, rel=1e-14, abs=1e-300)
    assert to_si(from_si(value)) == pytest.approx(value, rel=1e-14, abs=1e-300)
    if value != 0.0:
        assert to_si(value) != pytest.approx(value)  # the units are not 1


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"table_inertia": -930.0}, "table_inertia must be > 0"),
        ({"pipe_damping": 0.0}, "pipe_damping must be > 0"),
        ({"bit_radius": math.nan}, "bit_radius must be finite"),
        ({"table_inertia": math.inf}, "table_inertia must be finite"),
        ({"bit_radius": "0.15"}, "bit_radius must be a real number"),
    ],
)
def test_bad_si_scale_raises(overrides: dict[str, Any], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        SIScale(**overrides)


@pytest.mark.parametrize(
    ("value", "reason"),
    [
        (True, "is not a number"),
        ("5", "is not a number"),
        (math.nan, "is not finite"),
        (math.inf, "is not finite"),
        (-1.0, "is negative"),
        (5.0, "is below the limit 10 N"),
        (2e5, "is above the limit 100000 N"),
    ],
)
def test_command_refusal_names_the_reason(value: object, reason: str) -> None:
    refusal = command_refusal("wob", value, "N", 10.0, 1e5, non_negative=True)
    assert refusal is not None and reason in refusal


def test_command_refusal_accepts_values_in_range() -> None:
    assert command_refusal("wob", 5e4, "N", 10.0, 1e5, non_negative=True) is None
    assert command_refusal("surface torque", -20.0, "N m", -100.0, 100.0) is None
