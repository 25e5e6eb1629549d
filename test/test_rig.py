"""Rigs (model.rig, model.rig_file) and the chain's natural frequencies (model.modes).

Truths used: Table 1 and the package's SI scale (paper.yaml), the closed form c / (4 L) of
a uniform fixed-free shaft, the continuous two-section string (drill pipe + BHA), and the
constant-rotation balance written in SI with the rig's own quantities.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from drillstring_twin.model import (
    DrillString,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Rig,
    RigFileError,
    SIScale,
    characteristic_impedance,
    first_natural_frequency,
    initial_state,
    load_rig,
    natural_frequencies,
    override_rig,
    rotation_speeds,
    simulate,
)
from drillstring_twin.model.modes import fixed_free_frequency
from drillstring_twin.model.rig import Damping, Friction, LumpedPart, Steel, Tube, TubeString
from drillstring_twin.model.rig_file import DERIVED_FROM, rig_as_mapping, rig_from_mapping


@pytest.fixture(scope="module")
def rigs(repo_root: Path) -> Path:
    return repo_root / "config" / "rigs"


@pytest.fixture(scope="module")
def land(rigs: Path) -> Rig:
    return load_rig(rigs / "land_3000m.yaml")


def test_paper_rig_is_table_1_and_the_default_scale(rigs: Path) -> None:
    rig = load_rig(rigs / "paper.yaml")
    derived, default = rig.model_parameters().as_dict(), ModelParameters().as_dict()
    assert derived.keys() == default.keys()
    for name, value in default.items():
        assert derived[name] == pytest.approx(value, rel=1e-12, abs=0.0), name
    scale, default_scale = rig.si_scale(), SIScale()
    for field in dataclasses.fields(SIScale):
        assert getattr(scale, field.name) == pytest.approx(
            getattr(default_scale, field.name), rel=1e-12, abs=0.0
        ), field.name


def test_every_model_parameter_names_the_rig_keys_it_comes_from() -> None:
    names = {f.name for f in (*dataclasses.fields(ModelParameters), *dataclasses.fields(SIScale))}
    assert set(DERIVED_FROM) == names


def test_packaged_rig_is_installed(rigs: Path) -> None:
    import sys

    installed = Path(sys.prefix) / "share" / "drillstring_twin" / "config" / "rigs"
    for source in rigs.glob("*.yaml"):
        assert (installed / source.name).read_bytes() == source.read_bytes()


def _uniform(n_elements: int, length: float = 3000.0) -> Rig:
    """A uniform 5" pipe: the BHA is the same tube, two elements long (one per half)."""
    element = length / (n_elements + 2)
    pipe = Tube(n_elements * element, 0.127, 0.1086)
    bha = Tube(2 * element, 0.127, 0.1086)
    return Rig(
        name="uniform",
        top_drive_inertia_kg_m2=2900.0,
        bit_diameter_m=0.2159,
        pipe_elements=n_elements,
        string=TubeString(pipe, bha, Steel()),
        damping=Damping(30.0),
        friction=Friction(0.8, 0.45, 0.86),
    )


def test_f1_of_a_uniform_pipe_converges_to_c_over_4l() -> None:
    expected = fixed_free_frequency(3000.0, Steel().wave_speed)
    assert expected == pytest.approx(0.26486, rel=1e-4)
    errors = []
    for n in (10, 40, 100):
        rig = _uniform(n)
        f1 = first_natural_frequency(rig.model_parameters(), rig.si_scale())
        errors.append(f1 / expected - 1.0)
    # inertia at each element's lower end: a chain of N = n + 2 equal disks, first order
    assert abs(errors[-1]) < 0.01
    assert errors[0] < errors[1] < errors[2] < 0.0
    assert errors[0] / errors[2] == pytest.approx(102 / 12, rel=0.1)


def test_higher_modes_of_a_uniform_pipe_are_odd_multiples() -> None:
    rig = _uniform(200)
    f = natural_frequencies(rig.model_parameters(), rig.si_scale())
    assert f[1:3] / f[0] == pytest.approx([3.0, 5.0], rel=0.01)


def test_f1_of_land_3000m_converges_to_the_two_section_string(land: Rig) -> None:
    assert isinstance(land.string, TubeString)
    pipe, bha = land.string.drill_pipe, land.string.bha
    c = land.string.steel.wave_speed
    ratio = pipe.polar_moment / bha.polar_moment

    def frequency_equation(omega: float) -> float:
        return math.tan(omega * pipe.length_m / c) * math.tan(omega * bha.length_m / c) - ratio

    exact = brentq(frequency_equation, 0.01, math.pi / 2 * c / pipe.length_m - 1e-9) / (2 * math.pi)
    assert exact == pytest.approx(0.2033, abs=1e-4)
    f1 = first_natural_frequency(land.model_parameters(), land.si_scale())
    assert 0.1 < f1 < 0.5
    assert f1 == pytest.approx(0.2002, abs=1e-4)
    fine = override_rig(land, {"pipe_elements": 200})
    assert first_natural_frequency(fine.model_parameters(), fine.si_scale()) == pytest.approx(
        exact, rel=3e-3
    )
    assert land.first_natural_frequency() == f1
    free = land.first_natural_frequency(top="free")
    assert f1 < free < 1.1 * f1  # the top drive is ten times the pipe's inertia


def test_impedance_is_the_continuous_one_whatever_the_elements(land: Rig) -> None:
    assert isinstance(land.string, TubeString)
    continuous = land.string.drill_pipe.impedance(land.string.steel)
    assert continuous == pytest.approx(296.50, abs=0.01)
    for n in (1, 7, 50):
        rig = override_rig(land, {"pipe_elements": n})
        zeta = characteristic_impedance(rig.model_parameters(), rig.si_scale())
        assert zeta == pytest.approx(continuous, rel=1e-12)
        assert zeta == pytest.approx(math.sqrt(rig.element_inertia * rig.element_stiffness))
        assert rig.pipe_impedance == zeta


def test_land_3000m_derived_values(land: Rig) -> None:
    params, scale = land.model_parameters(), land.si_scale()
    assert params.n_pipes == 20
    # 5" 19.5 lb/ft: Ip = 1.188e-5 m^4, 0.0933 kg m^2 per metre
    assert land.parts.drill_pipe.inertia_kg_m2 == pytest.approx(261.2, abs=0.1)
    assert land.parts.drill_pipe.stiffness_nm_per_rad == pytest.approx(336.57, abs=0.01)
    assert land.parts.collar == land.parts.bit
    assert land.parts.collar.inertia_kg_m2 == pytest.approx(55.26, abs=0.01)
    assert scale.table_inertia == 2900.0
    assert scale.bit_radius == pytest.approx(0.10795)
    assert scale.pipe_damping == pytest.approx(20 * 31.75)
    assert params.zeta_rt == pytest.approx(2.73 / 20)
    assert params.friction_decay == pytest.approx(0.86 * scale.speed_unit)


def test_elements_do_not_change_the_physics(land: Rig) -> None:
    """The constant-rotation speed in rad/s is that of the SI balance, for any n (one root:
    the balance is convex in the speed and negative at rest)."""
    torque, wob = 8000.0, 80e3
    damping, friction = land.damping, land.friction
    ground = (damping.top_drive + damping.bit_ground) * damping.drill_pipe_nms_per_rad

    def si_balance(omega: float) -> float:
        mu = friction.kinetic + (friction.static - friction.kinetic) * math.exp(
            -friction.decay_s_per_rad * omega
        )
        return ground * omega + mu * wob * land.bit_diameter_m / 2 - torque

    expected = [brentq(si_balance, 0.0, 100.0)]
    for n in (1, 20):
        rig = override_rig(land, {"pipe_elements": n})
        scale = rig.si_scale()
        point = OperatingPoint(scale.torque_from_si(torque), scale.wob_from_si(wob))
        speeds = rotation_speeds(DrillString(rig.model_parameters()), point)
        assert [scale.speed_to_si(w) for w in speeds] == pytest.approx(expected, rel=1e-9)


def test_short_simulation_of_land_3000m(land: Rig) -> None:
    scale = land.si_scale()
    system = DrillString(land.model_parameters())
    point = OperatingPoint(scale.torque_from_si(10e3), scale.wob_from_si(100e3))
    trajectory = simulate(system, initial_state(system, point, "rest"), point, 3.0)
    assert trajectory.status == 0, trajectory.message
    assert np.all(np.isfinite(trajectory.y))
    # 10 kN m is above the break-away torque 0.8 * 100 kN * 0.108 m = 8.6 kN m
    assert trajectory.events and trajectory.events[0].kind.name == "BREAKAWAY_FORWARD"
    assert trajectory.bit_speed[-1] > 0.0


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Tube(-1.0, 0.127, 0.1), "length_m"),
        (lambda: Tube(10.0, math.nan, 0.1), "outer_diameter_m"),
        (lambda: Tube(10.0, 0.127, math.inf), "inner_diameter_m"),
        (lambda: Tube(10.0, 0.127, 0.127), "inner_diameter_m"),
        (lambda: Tube(10.0, "0.127", 0.1), "outer_diameter_m"),  # type: ignore[arg-type]
        (lambda: Steel(shear_modulus_pa=0.0), "shear_modulus_pa"),
        (lambda: Steel(density_kg_m3=True), "density_kg_m3"),
        (lambda: LumpedPart(-1.0, 1.0), "inertia_kg_m2"),
        (lambda: LumpedPart(1.0, math.nan), "stiffness_nm_per_rad"),
        (lambda: Damping(0.0), "drill_pipe_nms_per_rad"),
        (lambda: Damping(1.0, top_drive=-0.1), "top_drive"),
        (lambda: Friction(0.5, 0.6, 1.0), "kinetic"),
        (lambda: Friction(0.8, 0.4, -1.0), "decay_s_per_rad"),
    ],
)
def test_parts_name_the_bad_field(build: Any, field: str) -> None:
    with pytest.raises(ParameterError, match=field):
        build()


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"top_drive_inertia_kg_m2": -2900.0}, "top_drive_inertia_kg_m2"),
        ({"bit_diameter_m": math.inf}, "bit_diameter_m"),
        ({"pipe_elements": 0}, "pipe_elements"),
        ({"pipe_elements": 2.0}, "pipe_elements"),
        ({"name": 3}, "name"),
        ({"string": "tubes"}, "string"),
        ({"friction": None}, "friction"),
    ],
)
def test_rig_names_the_bad_field(land: Rig, changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ParameterError, match=field):
        dataclasses.replace(land, **changes)


def _land_mapping(rigs: Path) -> dict[str, Any]:
    data = yaml.safe_load((rigs / "land_3000m.yaml").read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


@pytest.mark.parametrize(
    ("edit", "field", "reason"),
    [
        (
            lambda d: d["drill_pipe"].update(inner_diameter_m=0.2),
            "drill_pipe.inner_diameter_m",
            "must be below outer_diameter_m",
        ),
        (lambda d: d["bha"].update(length_m=".nan"), "bha.length_m", "real number"),
        (lambda d: d["bha"].update(outer_diameter_m=math.nan), "bha.outer_diameter_m", "finite"),
        (lambda d: d["steel"].update(shear_modulus_pa="79.3e9"), "steel.shear_modulus_pa", "real"),
        (lambda d: d["friction"].pop("static"), "friction", "missing keys static"),
        (lambda d: d["damping"].update(extra=1), "damping", "unknown keys extra"),
        (lambda d: d.update(pipe_elements=-3), "pipe_elements", ">= 1"),
        (lambda d: d.update(top_drive_inertia_kg_m2=10**400), "top_drive_inertia_kg_m2", "finite"),
        (lambda d: d.update(collar={}), None, "not both"),
        (lambda d: d.pop("bit_diameter_m"), None, "missing keys bit_diameter_m"),
        (lambda d: d.update(gamma_p=3.0), None, "unknown keys gamma_p"),
        (lambda d: d.update(drill_pipe=[1, 2]), "drill_pipe", "mapping"),
        (lambda d: d["drill_pipe"].update(outer_diameter_m=1e200), None, "overflow"),
        (lambda d: d["top_drive"].update(max_torque_nm=-1.0), "top_drive.max_torque_nm", "> 0"),
        (lambda d: d["top_drive"].update(ramp=1.0), "top_drive", "unknown keys ramp"),
        (lambda d: d.update(top_drive=5), "top_drive", "mapping"),
    ],
)
def test_damaged_content_names_the_key(
    rigs: Path, tmp_path: Path, edit: Any, field: str | None, reason: str
) -> None:
    data = _land_mapping(rigs)
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(RigFileError, match=reason) as caught:
        load_rig(path)
    assert caught.value.field == field
    assert caught.value.path == path
    assert str(caught.value).startswith(f"{path}: ")


def test_top_drive_limits_are_optional(rigs: Path, tmp_path: Path) -> None:
    data = _land_mapping(rigs)
    assert data["top_drive"] == {"max_torque_nm": 60000.0, "speed_ramp_rad_s2": 2.0}
    data["top_drive"] = {"max_torque_nm": 45e3}
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    rig = load_rig(path)
    assert (rig.top_drive.max_torque_nm, rig.top_drive.speed_ramp_rad_s2) == (45e3, 2.0)
    assert rig.design_top_drive("stiff_pi").max_torque_nm == 45e3
    del data["top_drive"]
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert load_rig(path).top_drive == load_rig(rigs / "paper.yaml").top_drive


def test_unreadable_files(tmp_path: Path) -> None:
    for content in (b"", b"- 1\n- 2\n", b"\xff\xfe\x00", b"a: [1, 2", b"3.5"):
        path = tmp_path / "bad.yaml"
        path.write_bytes(content)
        with pytest.raises(RigFileError) as caught:
            load_rig(path)
        assert caught.value.path == path and caught.value.field is None
    with pytest.raises(RigFileError, match="cannot read"):
        load_rig(tmp_path / "missing.yaml")


@settings(max_examples=60, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), max_size=4),
)
def test_damaged_files_give_rig_file_errors_only(
    rigs: Path, tmp_path: Path, cut: float, flips: list[tuple[float, int]]
) -> None:
    data = bytearray((rigs / "land_3000m.yaml").read_bytes())
    data = data[: max(1, int(cut * len(data)))]
    for where, mask in flips:
        data[min(len(data) - 1, int(where * len(data)))] ^= mask
    path = tmp_path / "damaged.yaml"
    path.write_bytes(bytes(data))
    try:
        rig = load_rig(path)
    except RigFileError as error:
        assert str(error).startswith(str(path))
    else:
        assert math.isfinite(first_natural_frequency(rig.model_parameters(), rig.si_scale()))


@settings(max_examples=40, derandomize=True, deadline=None)
@given(
    value=st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5)
    | st.lists(st.integers(), max_size=2),
    key=st.sampled_from(
        ["top_drive_inertia_kg_m2", "pipe_elements", "drill_pipe", "bha", "steel", "damping",
         "friction", "name"]
    ),
)
def test_any_value_anywhere_gives_a_rig_or_a_rig_file_error(value: Any, key: str) -> None:
    data = rig_as_mapping(_uniform(3))
    data[key] = value
    with contextlib.suppress(RigFileError):
        rig_from_mapping(data)


def test_mapping_round_trip(land: Rig) -> None:
    assert rig_from_mapping(rig_as_mapping(land)) == land


def test_overrides_set_rig_keys_and_derive_again(land: Rig) -> None:
    shorter = override_rig(land, {"drill_pipe.length_m": 1400.0, "friction.static": 0.7})
    assert shorter.parts.drill_pipe.inertia_kg_m2 == pytest.approx(
        land.parts.drill_pipe.inertia_kg_m2 / 2
    )
    assert shorter.model_parameters().mu_sb == 0.7
    f_short = first_natural_frequency(shorter.model_parameters(), shorter.si_scale())
    assert f_short > first_natural_frequency(land.model_parameters(), land.si_scale())
    assert isinstance(land.string, TubeString) and land.string.drill_pipe.length_m == 2800.0


@pytest.mark.parametrize(
    ("key", "reason"),
    [
        ("gamma_p", "derived from the rig 'land_3000m'; override drill_pipe"),
        ("n_pipes", "override pipe_elements instead"),
        ("friction_decay", "friction.decay_s_per_rad"),
        ("table_inertia", "top_drive_inertia_kg_m2"),
        ("collar.inertia_kg_m2", "given as tubes"),
        ("drill_pipe.inertia_kg_m2", "not a key"),
        ("friction.static.x", "not a key"),
    ],
)
def test_conflicting_overrides_are_refused(land: Rig, key: str, reason: str) -> None:
    with pytest.raises(RigFileError, match=reason) as caught:
        override_rig(land, {key: 1.0})
    assert caught.value.field == key


def test_bad_override_values_are_refused(land: Rig) -> None:
    with pytest.raises(RigFileError, match="inner_diameter_m"):
        override_rig(land, {"drill_pipe.inner_diameter_m": 0.2})
    with pytest.raises(RigFileError, match="pipe_elements"):
        override_rig(land, {"pipe_elements": "ten"})


def test_top_end_must_be_fixed_or_free() -> None:
    with pytest.raises(ValueError, match="fixed"):
        natural_frequencies(ModelParameters(), SIScale(), top="pinned")  # type: ignore[arg-type]


def test_f1_of_the_paper_rig_from_hand_written_si_matrices(rigs: Path) -> None:
    """Top fixed: pipe, collar and bit disks, SI inertias and stiffnesses of paper.yaml."""
    rig = load_rig(rigs / "paper.yaml")
    parts = rig.parts
    k_p, k_r, k_b = (p.stiffness_nm_per_rad for p in (parts.drill_pipe, parts.collar, parts.bit))
    stiffness = np.array([[k_p + k_r, -k_r, 0.0], [-k_r, k_r + k_b, -k_b], [0.0, -k_b, k_b]])
    inertia = np.diag([p.inertia_kg_m2 for p in (parts.drill_pipe, parts.collar, parts.bit)])
    omega = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(inertia, stiffness)).real))
    expected = omega / (2 * math.pi)
    assert natural_frequencies(rig.model_parameters(), rig.si_scale()) == pytest.approx(
        expected, rel=1e-10
    )
    assert rig.first_natural_frequency() == pytest.approx(0.06334, abs=1e-5)
    assert rig.pipe_impedance == pytest.approx(math.sqrt(698.063 * 2864.4), rel=1e-12)
