"""Two-parameter boundaries: closed forms against the equilibria, the boundary file format,
regions and margins, interpolation between pipe counts, and the shipped files."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drillstring_twin.analysis import boundary_file as bf
from drillstring_twin.analysis.basins import propose_initial_conditions, reached_attractor
from drillstring_twin.analysis.boundaries import (
    ROTATION,
    SAMPLE_ABSENT,
    SAMPLE_FAILED,
    SAMPLE_OK,
    STICK_SLIP,
    STICKING,
    Boundaries,
    BoundaryCoverageError,
    BoundaryOptions,
    StickSlipSamples,
    compute_boundaries,
    interpolate_boundaries,
    region_at,
    region_grid,
    rotation_branch_torque,
)
from drillstring_twin.analysis.boundary_plot import REGION_COLOURS
from drillstring_twin.analysis.boundary_regions import REGION_NAMES, AttractorMasks, region_codes
from drillstring_twin.model import (
    DrillString,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Regime,
    equilibria,
    equilibrium_branch,
    hopf_friction_slope,
    rotation_speeds,
    stable_rotation,
)
from drillstring_twin.model.equilibria import hopf_test, sticking_exists

FIG4_UPS = 129.42
PAPER_POINTS = ((235.0, 168.0), (300.0, 215.0), (368.0, 246.0))  # P1-P3 of Fig. 8, n = 10
SHIPPED_PIPES = (1, 2, 5, 10, 20, 40, 100)


def _closed_only(n: int, eps_range: tuple[float, float] = (150.0, 400.0)) -> Boundaries:
    options = BoundaryOptions(closed_form_samples=126, with_stick_slip=False)
    return compute_boundaries(ModelParameters(n_pipes=n), eps_range, options)


# -- closed forms against direct equilibrium computations --------------------------------
@pytest.mark.parametrize("n", [1, 10])
def test_hopf_curve_is_where_the_rotation_loses_stability(n: int) -> None:
    boundaries = _closed_only(n)
    system = DrillString(boundaries.params)
    for eps in (150.0, 200.0, 275.0, 368.0):
        ups_h = boundaries.curve_torque("H", eps)
        point = OperatingPoint(ups=ups_h, eps=eps)
        upper = max(rotation_speeds(system, point))
        slope = system.friction_slope(upper, eps)
        assert slope == pytest.approx(hopf_friction_slope(system), rel=1e-9)
        assert abs(hopf_test(system, slope)) < 1e-7
        above = stable_rotation(system, OperatingPoint(ups=ups_h + 0.05, eps=eps))
        assert above is not None
        below = equilibria(system, OperatingPoint(ups=ups_h - 0.05, eps=eps))
        assert not any(e.kind == "rotation" and e.stable for e in below)


@pytest.mark.parametrize(("n", "vary", "fixed", "bounds"), [
    (1, "eps", FIG4_UPS, (150.0, 200.0)),
    (10, "eps", 140.0, (160.0, 220.0)),
    (10, "ups", 180.0, (110.0, 160.0)),
])
def test_closed_forms_equal_the_one_parameter_special_points(
    n: int, vary: str, fixed: float, bounds: tuple[float, float]
) -> None:
    boundaries = _closed_only(n, (150.0, 250.0))
    branch = equilibrium_branch(DrillString(boundaries.params), vary, fixed, bounds)  # type: ignore[arg-type]
    points = {s.type: s.value for s in branch.special_points}
    assert set(points) == {"H", "F1", "BEB"}
    for name, value in points.items():
        if vary == "ups":
            assert boundaries.curve_torque(name, fixed) == pytest.approx(value, rel=1e-9)
        else:
            # the curve crosses ups = fixed at eps = value: the eps margin there is zero
            margin = {m.curve: m for m in boundaries.margins(value, fixed)}[name]
            assert margin.ups_margin == pytest.approx(0.0, abs=1e-7)
            assert margin.eps_margin == pytest.approx(0.0, abs=1e-7)


def test_fold_curve_bounds_the_rotating_equilibria_and_beb_the_sticking_one() -> None:
    boundaries = _closed_only(10)
    system = DrillString(boundaries.params)
    for eps in (160.0, 240.0, 390.0):
        fold = boundaries.curve_torque("F1", eps)
        assert len(rotation_speeds(system, OperatingPoint(ups=fold + 1e-3, eps=eps))) == 2
        assert rotation_speeds(system, OperatingPoint(ups=fold - 1e-3, eps=eps)) == []
        beb = boundaries.curve_torque("BEB", eps)
        assert sticking_exists(system, OperatingPoint(ups=beb, eps=eps))
        assert not sticking_exists(system, OperatingPoint(ups=beb + 1e-9, eps=eps))


def test_hopf_curve_starts_on_beb_where_every_rotation_is_stable() -> None:
    params = ModelParameters(n_pipes=1)
    q_hopf = hopf_friction_slope(DrillString(params))
    start = q_hopf / ((params.mu_sb - params.mu_cb) * params.friction_decay)
    low, high = rotation_branch_torque(params, [start * 0.999, start * (1.0 + 1e-7)], q_hopf)
    assert math.isnan(low)
    assert abs(high - params.mu_sb * start) < 1e-5  # continuous with BEB where it starts


# -- the boundary file -------------------------------------------------------------------
@pytest.fixture(scope="module")
def stick_slip_boundaries() -> Boundaries:
    """n = 10 boundaries with a stick-slip window attached (the region rules under test)."""
    base = _closed_only(10)
    grid = np.linspace(150.0, 400.0, 6)
    # a window inside [H, BEB] for eps >= 200, none at 150: F2 below H near 200, above later
    f2 = np.array([np.nan, 180.0, 0.0, 0.0, 0.0, 0.0])
    grsl = np.array([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0])
    for i, e in enumerate(grid[1:], start=1):
        h = base.curve_torque("H", e)
        beb = base.curve_torque("BEB", e)
        f2[i] = h - 3.0 if i < 3 else h + 3.0
        grsl[i] = beb - 10.0
    samples = StickSlipSamples(
        grid, f2, grsl, (SAMPLE_ABSENT,) + (SAMPLE_OK,) * 5, ("",) * 6, "synthetic window",
    )
    return replace(base, stick_slip=samples)


def test_file_round_trip_keeps_everything(
    tmp_path: Path, stick_slip_boundaries: Boundaries
) -> None:
    path = bf.write_boundaries(stick_slip_boundaries, tmp_path / "b.json")
    back = bf.read_boundaries(path, ModelParameters(n_pipes=10))
    assert back.params == stick_slip_boundaries.params
    assert back.q_hopf == stick_slip_boundaries.q_hopf
    assert back.eps_range == stick_slip_boundaries.eps_range
    for name, curve in stick_slip_boundaries.curves().items():
        np.testing.assert_array_equal(back.curves()[name].eps, curve.eps)
        np.testing.assert_array_equal(back.curves()[name].ups, curve.ups)
    assert back.stick_slip is not None and stick_slip_boundaries.stick_slip is not None
    assert back.stick_slip.status == stick_slip_boundaries.stick_slip.status
    assert back.provenance == stick_slip_boundaries.provenance
    assert back.complete and back.missing_curves == ()
    document = json.loads(path.read_text())
    assert document["format"] == bf.FORMAT_NAME and document["version"] == bf.FORMAT_VERSION
    assert document["model_parameters_sha256"] == bf.sha256_of(document["model_parameters"])
    assert "n_pipes" not in document["model_parameters"]
    scale = stick_slip_boundaries.si_scale
    h = document["curves"]["H"]
    assert h["torque_nm"][-1] == pytest.approx(h["ups"][-1] * scale.torque_unit, rel=1e-12)
    assert document["curves"]["F2"]["ups"][0] is None  # absent sample: null, not NaN


def test_incomplete_file_says_what_is_missing(tmp_path: Path) -> None:
    path = bf.write_boundaries(_closed_only(2), tmp_path / "b.json")
    document = json.loads(path.read_text())
    assert document["missing_curves"] == ["F2", "GR-SL"] and document["complete"] is False
    back = bf.read_boundaries(path)
    with pytest.raises(BoundaryCoverageError, match="no F2/GR-SL"):
        back.region(200.0, 150.0)


def _move_sample(curve: dict[str, Any], index: int, ups: float, scale: dict[str, float]) -> None:
    """Change one ``ups`` value and its SI copy consistently."""
    curve["ups"][index] = ups
    curve["torque_nm"][index] = ups * scale["torque_unit_n_m"]


def _rewrite(path: Path, change: Any, rehash: bool = True) -> None:
    document = json.loads(path.read_text())
    change(document)
    if rehash:
        document.pop("content_sha256")
        document["content_sha256"] = bf.sha256_of(document)
    path.write_text(json.dumps(document))


@pytest.mark.parametrize(("change", "rehash", "error", "message"), [
    (lambda d: d["curves"]["BEB"]["ups"].__setitem__(3, 1.0), False, bf.BoundaryFileCorruptError,
     "content hash"),
    (lambda d: d.__setitem__("version", 3), False, bf.BoundaryFormatError, "version 3"),
    (lambda d: d.__setitem__("version", 2), False, bf.BoundaryParameterMismatchError,
     "speed-driven string"),
    (lambda d: d.__setitem__("format", "something.else"), False, bf.BoundaryFormatError, "not a"),
    (lambda d: d["model_parameters"].__setitem__("mu_sb", 0.81), True, bf.BoundaryHashError,
     "sha256"),
    (lambda d: d["friction_slopes"].__setitem__("hopf", 2.2), True,
     bf.BoundaryParameterMismatchError, "another model"),
    (lambda d: _move_sample(d["curves"]["H"], 5, 1.0, d["si_scale"]), True,
     bf.BoundaryFileCorruptError, "closed form"),
    (lambda d: d["curves"]["F1"].__setitem__("eps", d["curves"]["F1"]["eps"][::-1]), True,
     bf.BoundaryFileCorruptError, "increasing"),
    (lambda d: d["curves"]["BEB"]["torque_nm"].__setitem__(0, 7.0), True,
     bf.BoundaryFileCorruptError, "SI copies"),
    (lambda d: d["model_parameters"].pop("gamma_p"), True, bf.BoundaryHashError, "sha256"),
    (lambda d: d.__setitem__("complete", True), True, bf.BoundaryFileCorruptError, "complete"),
])
def test_damaged_or_mismatched_files_are_rejected(
    tmp_path: Path, change: Any, rehash: bool, error: type[Exception], message: str
) -> None:
    path = bf.write_boundaries(_closed_only(1, (150.0, 200.0)), tmp_path / "b.json")
    _rewrite(path, change, rehash)
    with pytest.raises(error, match=message):
        bf.read_boundaries(path)


def test_missing_truncated_and_foreign_files_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(bf.BoundaryFileMissingError, match="no such file"):
        bf.read_boundaries(tmp_path / "absent.json")
    path = bf.write_boundaries(_closed_only(1, (150.0, 200.0)), tmp_path / "b.json")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(bf.BoundaryFileCorruptError, match="not valid JSON"):
        bf.read_boundaries(path)
    path.write_text("[1, 2, 3]")
    with pytest.raises(bf.BoundaryFormatError):
        bf.read_boundaries(path)


def test_parameters_must_match_the_callers_model(tmp_path: Path) -> None:
    path = bf.write_boundaries(_closed_only(5, (150.0, 200.0)), tmp_path / "b.json")
    assert bf.read_boundaries(path, ModelParameters(n_pipes=5)).n_pipes == 5
    mismatch = r"mu_sb: file 0\.8, expected 0\.81"
    with pytest.raises(bf.BoundaryParameterMismatchError, match=mismatch):
        bf.read_boundaries(path, ModelParameters(n_pipes=5, mu_sb=0.81))
    with pytest.raises(bf.BoundaryParameterMismatchError, match="n_pipes"):
        bf.read_boundaries(path, ModelParameters(n_pipes=6))
    assert bf.read_boundaries(path, ModelParameters(n_pipes=6), match_pipes=False).n_pipes == 5


# -- regions and margins -----------------------------------------------------------------
def test_regions_follow_the_curves(stick_slip_boundaries: Boundaries) -> None:
    b = stick_slip_boundaries
    eps = 350.0
    h, beb = b.curve_torque("H", eps), b.curve_torque("BEB", eps)
    f2, grsl = b.curve_torque("F2", eps), b.curve_torque("GR-SL", eps)
    assert h < f2 < grsl < beb
    expected = [
        (h - 5.0, "monostable_sticking", {STICKING}),
        (0.5 * (h + f2), "bistable_rotation_sticking", {ROTATION, STICKING}),
        (0.5 * (f2 + grsl), "tristable", {ROTATION, STICK_SLIP, STICKING}),
        (0.5 * (grsl + beb), "bistable_rotation_sticking", {ROTATION, STICKING}),
        (beb + 1.0, "monostable_rotation", {ROTATION}),
    ]
    for ups, name, attractors in expected:
        assert region_at(b, eps, ups) == (name, frozenset(attractors))
    # below eps = 200 the synthetic F2 lies below H: stick-slip + sticking without rotation
    e = 200.0
    ups = 0.5 * (b.curve_torque("F2", e) + b.curve_torque("H", e))
    assert region_at(b, e, ups).name == "bistable_stick_slip_sticking"
    assert b.monostable_rotation_torque(eps) == pytest.approx(beb)


def test_margins_are_signed_distances_to_each_curve(stick_slip_boundaries: Boundaries) -> None:
    b = stick_slip_boundaries
    eps, ups = 300.0, 230.0
    margins = {m.curve: m for m in b.margins(eps, ups)}
    assert set(margins) == {"H", "F1", "BEB", "F2", "GR-SL"}
    beb = margins["BEB"]
    assert beb.ups_margin == pytest.approx(ups - 0.8 * eps)
    assert beb.eps_margin == pytest.approx(eps - ups / 0.8)
    assert beb.torque_margin_nm(b.si_scale) == pytest.approx(beb.ups_margin * 24.6578, rel=1e-4)
    assert beb.wob_margin_n(b.si_scale) == pytest.approx(beb.eps_margin * 158.495, rel=1e-4)
    for name in ("H", "F2", "GR-SL"):
        m = margins[name]
        on_curve = b.curve_torque(name, eps - m.eps_margin)
        assert on_curve == pytest.approx(ups, abs=1e-6)
        assert m.ups_margin == pytest.approx(ups - b.curve_torque(name, eps))


def test_bad_points_and_unknown_samples_give_clear_errors(
    stick_slip_boundaries: Boundaries,
) -> None:
    b = stick_slip_boundaries
    with pytest.raises(BoundaryCoverageError, match="outside the range"):
        b.region(100.0, 100.0)
    with pytest.raises(ParameterError, match="finite"):
        b.region(math.nan, 100.0)
    with pytest.raises(ParameterError, match="forward"):
        b.region(200.0, -1.0)
    assert b.stick_slip is not None
    failed = replace(
        b.stick_slip, status=(SAMPLE_ABSENT, SAMPLE_OK, SAMPLE_FAILED, *b.stick_slip.status[3:])
    )
    broken = replace(b, stick_slip=failed)
    with pytest.raises(BoundaryCoverageError, match="'failed'"):
        broken.region(270.0, 200.0)
    assert broken.region(320.0, 600.0).name == "monostable_rotation"


# -- interpolation between pipe counts ---------------------------------------------------
def test_interpolation_is_exact_for_the_closed_forms_and_refuses_extrapolation(
    stick_slip_boundaries: Boundaries,
) -> None:
    high = stick_slip_boundaries
    assert high.stick_slip is not None
    shifted = replace(high.stick_slip, f2=high.stick_slip.f2 + 1.0)
    low = replace(high, params=high.params.with_pipes(5), stick_slip=shifted)
    low = replace(low, q_hopf=hopf_friction_slope(DrillString(low.params)))
    middle = interpolate_boundaries([low, high], 7)
    assert middle.n_pipes == 7
    assert middle.interpolation is not None and middle.interpolation.from_pipes == (5, 10)
    assert middle.interpolation.error_bound_ups == pytest.approx(1.0)  # the files' spread
    weight_of_10 = (1 / 7 - 1 / 5) / (1 / 10 - 1 / 5)  # linear in 1/n
    assert middle.curve_torque("F2", 350.0) == pytest.approx(
        high.curve_torque("F2", 350.0) + (1.0 - weight_of_10)
    )
    assert middle.curve_torque("GR-SL", 350.0) == pytest.approx(high.curve_torque("GR-SL", 350.0))
    assert middle.q_hopf == hopf_friction_slope(DrillString(ModelParameters(n_pipes=7)))
    assert middle.curve_torque("H", 350.0) == pytest.approx(
        _closed_only(7).curve_torque("H", 350.0), rel=1e-12
    )
    with pytest.raises(BoundaryCoverageError, match="no extrapolation"):
        interpolate_boundaries([low, stick_slip_boundaries], 12)
    with pytest.raises(ParameterError, match="different model parameters"):
        other = replace(low, params=replace(low.params, mu_cb=0.44))
        interpolate_boundaries([other, stick_slip_boundaries], 7)


# -- the shipped files -------------------------------------------------------------------
@pytest.fixture(scope="module")
def shipped(repo_root: Path) -> dict[int, Boundaries]:
    folder = repo_root / "config" / "boundaries"
    return {
        n: bf.read_boundaries(folder / f"boundaries_n{n}.json", ModelParameters(n_pipes=n))
        for n in SHIPPED_PIPES
    }


def test_shipped_files_are_complete_and_produced_by_the_command(
    shipped: dict[int, Boundaries],
) -> None:
    for n, boundaries in shipped.items():
        assert boundaries.complete, f"n = {n}: {boundaries.missing_curves}"
        assert boundaries.provenance.command.startswith("drillstring-twin boundaries --n")
        assert boundaries.provenance.computation_time_s["total_wall_all_pipe_counts"] > 0.0


def test_fig4_sweep_regions_in_the_paper_order(shipped: dict[int, Boundaries]) -> None:
    b = shipped[1]
    names = [region_at(b, e, FIG4_UPS).name for e in np.arange(150.0, 190.0, 0.25)]
    sequence = [name for k, name in enumerate(names) if k == 0 or name != names[k - 1]]
    assert sequence == [
        "monostable_rotation", "bistable_rotation_sticking", "tristable",
        "bistable_stick_slip_sticking", "monostable_sticking",
    ]
    # the region changes where the one-parameter values of Fig. 4 put them (within 1 %)
    changes = [150.0 + 0.25 * k for k in range(1, len(names)) if names[k] != names[k - 1]]
    for found, paper in zip(changes, (161.98, 165.62, 181.39, 183.82), strict=True):
        assert found == pytest.approx(paper, rel=0.01)


def test_paper_points_are_tristable_and_each_attractor_is_reached(
    shipped: dict[int, Boundaries],
) -> None:
    system = DrillString(ModelParameters(n_pipes=10))
    for eps, ups in PAPER_POINTS:
        region = region_at(shipped[10], eps, ups)
        assert region.name == "tristable"
        point = OperatingPoint(ups=ups, eps=eps)
        proposals = propose_initial_conditions(system, point, search_shape=(6, 4))
        assert set(proposals) == set(region.attractors)
        for label, state in proposals.items():
            assert reached_attractor(system, point, state) == label


@pytest.mark.parametrize("left_out", [10, 40])
def test_interpolation_error_against_a_directly_computed_file(
    shipped: dict[int, Boundaries], left_out: int
) -> None:
    from drillstring_twin.analysis.boundaries import interpolation_error

    others = [shipped[n] for n in SHIPPED_PIPES if n != left_out]
    estimate = interpolate_boundaries(others, left_out)
    assert estimate.interpolation is not None
    bound = estimate.interpolation.error_bound_ups
    measured = interpolation_error(estimate, shipped[left_out])
    assert bound is not None and np.isfinite(measured)
    assert measured <= bound


# -- one set of region rules for a point and for a grid -----------------------------------
def test_region_grid_agrees_with_the_region_of_every_point(
    stick_slip_boundaries: Boundaries,
) -> None:
    b = stick_slip_boundaries
    assert b.stick_slip is not None
    failed = replace(b.stick_slip, status=(SAMPLE_FAILED, *b.stick_slip.status[1:]))
    broken = replace(b, stick_slip=failed)  # the columns next to the failed sample: unknown
    names = list(REGION_COLOURS)
    eps = np.linspace(*b.eps_range, 41)
    ups = np.linspace(0.0, 1.1 * b.params.mu_sb * b.eps_range[1], 37)
    for boundaries in (b, broken):
        codes = region_grid(boundaries, eps, ups)
        for j, e in enumerate(eps):
            for i, u in enumerate(ups):
                try:
                    expected = boundaries.region(float(e), float(u)).name
                except BoundaryCoverageError:
                    expected = "unknown"
                assert names[codes[i, j]] == expected, (e, u)
    assert "unknown" in {names[c] for c in region_grid(broken, eps, ups).ravel()}
    assert len({names[c] for c in region_grid(b, eps, ups).ravel()}) >= 4


def test_region_codes_name_every_set_of_attractors() -> None:
    names = list(REGION_COLOURS)
    combos = np.array(list(itertools.product((False, True), repeat=3)))  # rotation, cycle, stick
    masks = AttractorMasks(combos[:, 0], combos[:, 1], combos[:, 2])
    codes = region_codes(masks, names)
    for k in range(len(combos)):
        assert names[codes[k]] == REGION_NAMES[masks.at((k,))]
    assert {names[c] for c in codes} == set(REGION_NAMES.values())


def test_attractors_are_the_models_regime_labels(stick_slip_boundaries: Boundaries) -> None:
    b = stick_slip_boundaries
    inside = 0.5 * (b.curve_torque("F2", 350.0) + b.curve_torque("GR-SL", 350.0))
    region = b.region(350.0, inside)
    assert region.name == "tristable"
    assert all(isinstance(a, Regime) for a in region.attractors)
    assert region.attractors == {Regime.BIT_STICKING, Regime.CONSTANT_ROTATION, Regime.STICK_SLIP}
    assert json.dumps(sorted(region.attractors)) == (
        '["bit_sticking", "constant_rotation", "stick_slip"]'
    )


# -- damaged files: always a BoundaryFileError naming the file and the field --------------
def _small_file(tmp_path: Path) -> Path:
    """A closed-form file with a synthetic stick-slip sample of every stored status."""
    options = BoundaryOptions(closed_form_samples=6, with_stick_slip=False)
    base = compute_boundaries(ModelParameters(n_pipes=2), (150.0, 400.0), options)
    eps = np.linspace(150.0, 400.0, 4)
    samples = StickSlipSamples(
        eps, np.array([120.0, math.nan, math.nan, 250.0]),
        np.array([140.0, math.nan, math.nan, 300.0]),
        (SAMPLE_OK, SAMPLE_ABSENT, SAMPLE_FAILED, SAMPLE_OK), ("", "none", "boom", ""), "synthetic",
    )
    return bf.write_boundaries(replace(base, stick_slip=samples), tmp_path / "small.json")


def _set_parameter(document: dict[str, Any], key: str, value: Any) -> None:
    """Change one model parameter and its hash consistently."""
    document["model_parameters"][key] = value
    document["model_parameters_sha256"] = bf.sha256_of(document["model_parameters"])


@pytest.mark.parametrize(("change", "field", "message"), [
    (lambda d: d.pop("eps_range"), "eps_range", "missing"),
    (lambda d: d.__setitem__("n_pipes", "2"), "n_pipes", "integer"),
    (lambda d: d.__setitem__("n_pipes", 10**6), "n_pipes", "integer in"),
    (lambda d: d["curves"]["F2"]["status"].__setitem__(0, 7), "curves.F2.status[0]", "text"),
    (lambda d: d["curves"]["H"].pop("wob_n"), "curves.H.wob_n", "missing"),
    (lambda d: d["curves"]["BEB"]["eps"].__setitem__(1, "x"), "curves.BEB.eps[1]", "finite"),
    (lambda d: d["curves"]["BEB"]["eps"].__setitem__(1, 10**400), "curves.BEB.eps[1]", "finite"),
    (lambda d: d["si_scale"].__setitem__("bit_radius_m", -1.0), "si_scale", "SI scale"),
    (lambda d: _set_parameter(d, "mu_sb", [1]), "model_parameters.mu_sb", "finite"),
    (lambda d: _set_parameter(d, "mu_sb", 0.0), "model_parameters", "invalid parameters"),
    (lambda d: d["provenance"].__setitem__("interrupted", "no"), "provenance.interrupted",
     "true or false"),
    (lambda d: d["provenance"]["computation_time_s"].__setitem__("x", None),
     "provenance.computation_time_s.x", "finite"),
    (lambda d: d.__setitem__("interpolation", {"from_pipes": [1]}), "interpolation.from_pipes",
     "2 entries"),
    (lambda d: d.__setitem__("stick_slip_search_fractions", [1.2, 0.6]),
     "stick_slip_search_fractions", "0 < a < b"),
    (lambda d: d.__setitem__("curves", []), "curves", "object"),
])
def test_damaged_values_name_the_field(
    tmp_path: Path, change: Any, field: str, message: str
) -> None:
    path = _small_file(tmp_path)
    _rewrite(path, change, rehash=True)
    with pytest.raises(bf.BoundaryFileCorruptError, match=message) as caught:
        bf.read_boundaries(path)
    assert caught.value.field == field
    assert caught.value.path == str(path) and str(path) in str(caught.value)


def test_nan_in_a_file_names_its_field(tmp_path: Path) -> None:
    path = _small_file(tmp_path)
    path.write_text(path.read_text().replace('"hopf": ', '"hopf": NaN, "was": ', 1))
    with pytest.raises(bf.BoundaryFileCorruptError, match="cannot be hashed") as caught:
        bf.read_boundaries(path)
    assert caught.value.field == "friction_slopes.hopf"


def _leaf_paths(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every object key and the first element of every list, recursively."""
    found = [path] if path else []
    if isinstance(value, dict):
        for key, child in value.items():
            found += _leaf_paths(child, (*path, key))
    elif isinstance(value, list) and value:
        found += _leaf_paths(value[0], (*path, 0))
    return found


def test_no_damage_lets_an_internal_exception_escape(tmp_path: Path) -> None:
    """Every field, replaced by values of the wrong kind (and the hash made to fit), and
    the file cut at many places: the reader raises a BoundaryFileError or reads a file."""
    path = _small_file(tmp_path)
    original = json.loads(path.read_text())
    text = path.read_text()
    rejected = 0
    for place in (*_leaf_paths(original), ("version",), ("content_sha256",)):
        for bad in (None, "x", True, -1, 10**400, 1e300, [], {}, [1, 2]):
            document = json.loads(text)
            parent = document
            for key in place[:-1]:
                parent = parent[key]
            parent[place[-1]] = bad
            if place != ("content_sha256",):
                document.pop("content_sha256")
                document["content_sha256"] = bf.sha256_of(document)
            path.write_text(json.dumps(document))
            try:
                bf.read_boundaries(path)
            except bf.BoundaryFileError as error:
                assert str(path) in str(error)
                rejected += 1
    assert rejected > 100
    # every proper prefix of the JSON text (without the trailing newline, whose removal
    # leaves a valid file: the file's length varies with its provenance times)
    content = text.rstrip()
    for cut in range(0, len(content), max(1, len(content) // 97)):
        path.write_text(text[:cut])
        with pytest.raises(bf.BoundaryFileError):
            bf.read_boundaries(path)
