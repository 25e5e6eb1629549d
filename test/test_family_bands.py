"""The stick-slip families of a boundary file (analysis.family_bands, family_band_compute,
family_band_records): the bands' queries, the file record and its validation, and a small
real computation whose band is checked against a census at an eps it was only tracked to.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drillstring_twin.analysis import boundary_file as bf
from drillstring_twin.analysis.boundaries import (
    SAMPLE_OK,
    STICK_SLIP,
    Boundaries,
    BoundaryOptions,
    StickSlipSamples,
    compute_boundaries,
    region_grid,
)
from drillstring_twin.analysis.boundary_plot import REGION_COLOURS
from drillstring_twin.analysis.families import StickSlipCycle, stick_slip_families
from drillstring_twin.analysis.family_band_compute import (
    Candidate,
    _merged,
    _Track,
    compute_family_bands,
    default_census_eps,
)
from drillstring_twin.analysis.family_bands import (
    PRIMARY_FAMILY,
    CensusPlan,
    FamilyBand,
    FamilyBands,
)
from drillstring_twin.analysis.parallel import Executor
from drillstring_twin.analysis.provenance import Provenance
from drillstring_twin.cli import main
from drillstring_twin.model import DrillString, ModelParameters, OperatingPoint

NAN = math.nan


def _bands(eps: np.ndarray[Any, Any]) -> FamilyBands:
    """Two synthetic bands on ``eps`` (4 samples): the first found everywhere, the second
    only at the first two samples."""
    first = FamilyBand(
        1, float(eps[1]), 205.0, eps * 0.5 + 10.0, eps * 0.5 + 20.0, ("F",) * 4, ("PD",) * 4,
        np.full(4, 7.3),
    )
    second = FamilyBand(
        3, float(eps[0]), 100.0, np.array([95.0, 140.0, NAN, NAN]),
        np.array([110.0, 150.0, NAN, NAN]), ("F", "F", "", ""), ("F", "TR", "", ""),
        np.array([7.5, 7.6, NAN, NAN]),
    )
    return FamilyBands(
        eps.copy(), np.array([1.0, 1.1, NAN, 1.2]), (first, second),
        CensusPlan((float(eps[1]),), (0.1,), 16, 60.0), "synthetic",
        Provenance.now("test", {"census_wall": 1.0}),
    )


@pytest.fixture(scope="module")
def banded() -> Boundaries:
    """Closed-form n = 2 boundaries with a synthetic period-1 window and two bands."""
    options = BoundaryOptions(closed_form_samples=6, with_stick_slip=False)
    base = compute_boundaries(ModelParameters(n_pipes=2), (150.0, 400.0), options)
    eps = np.linspace(150.0, 400.0, 4)  # 150, 233.3, 316.7, 400
    samples = StickSlipSamples(
        eps, eps * 0.7, eps * 0.78, (SAMPLE_OK,) * 4, ("",) * 4, "synthetic window",
    )
    return replace(base, stick_slip=samples, families=_bands(eps))


# -- queries ------------------------------------------------------------------------------
def test_bands_are_linear_between_found_samples_and_nearest_elsewhere(banded: Boundaries) -> None:
    bands = banded.families
    assert bands is not None
    born, dies, period = bands.band_window(1, 200.0)  # type: ignore[misc]
    assert (born, dies, period) == pytest.approx((110.0, 120.0, 7.3))
    # band 2 is found at 150 and 233.3 only: between 233.3 and 316.7 the nearer decides
    assert bands.band_window(2, 250.0) == pytest.approx((140.0, 150.0, 7.6))
    assert bands.band_window(2, 300.0) is None
    assert bands.primary_period_at(190.0) == pytest.approx(1.0 + 0.1 * 40.0 / (250.0 / 3.0))
    assert math.isnan(bands.primary_period_at(316.0))  # nearer sample unknown
    assert [p.index for p in bands.bands_at(200.0, 115.0)] == [1]
    assert bands.bands_at(200.0, 120.0) == ()  # the ends are not inside
    assert bands.highest_death(240.0) == pytest.approx(max(240.0 * 0.5 + 20.0, 150.0))


def test_a_band_outside_the_period_one_window_is_stick_slip_there(banded: Boundaries) -> None:
    eps, ups = 200.0, 115.0  # band 1 (110-120); the period-1 window is 140-156
    assert banded.attractors(eps, ups) >= {STICK_SLIP}
    found = banded.stick_slip_families(eps, ups)
    assert found is not None and [f.index for f in found] == [1]
    inside = banded.stick_slip_families(250.0, 0.74 * 250.0)
    assert inside is not None and inside[0].index == PRIMARY_FAMILY
    # above every band and the window: the monostable torque is above the highest death
    assert banded.monostable_rotation_torque(390.0) >= 390.0 * 0.5 + 20.0
    assert replace(banded, families=None).stick_slip_families(eps, ups) is None
    assert STICK_SLIP not in replace(banded, families=None).attractors(eps, ups)


def test_region_grid_counts_the_bands_like_the_point_query(banded: Boundaries) -> None:
    names = list(REGION_COLOURS)
    eps = np.linspace(150.0, 400.0, 26)
    ups = np.linspace(60.0, 330.0, 28)
    codes = region_grid(banded, eps, ups)
    for j, e in enumerate(eps):
        for i, u in enumerate(ups):
            assert names[codes[i, j]] == banded.region(float(e), float(u)).name, (e, u)


def test_margins_reach_the_ends_of_every_band(banded: Boundaries) -> None:
    """Band k's ends are curves ``family<k>_born`` and ``family<k>_dies``: the ups margin to
    the band's end at this eps (NaN where the band is not found), the eps margin to the
    crossing of the end with this ups."""
    eps, ups = 200.0, 115.0  # inside band 1 (110-120); band 2 is found at 233.3, not 316.7
    margins = {m.curve: m for m in banded.margins(eps, ups)}
    assert {"family1_born", "family1_dies", "family2_born", "family2_dies"} <= set(margins)
    assert margins["family1_born"].ups_margin == pytest.approx(5.0)
    assert margins["family1_dies"].ups_margin == pytest.approx(-5.0)
    assert margins["family1_born"].eps_margin == pytest.approx(eps - (ups - 10.0) / 0.5)
    assert margins["family1_dies"].eps_margin == pytest.approx(eps - (ups - 20.0) / 0.5)
    band2 = margins["family2_born"]  # at 200 linear between 150 (95) and 233.3 (140)
    assert band2.ups_margin == pytest.approx(ups - (95.0 + 45.0 * 50.0 / (250.0 / 3.0)))
    assert eps - band2.eps_margin == pytest.approx(150.0 + 20.0 / 45.0 * (250.0 / 3.0))
    beyond = {m.curve: m for m in banded.margins(390.0, 215.0)}
    assert math.isnan(beyond["family2_born"].ups_margin)
    assert math.isnan(beyond["family2_dies"].eps_margin)  # 215 is above band 2 everywhere
    assert [m.curve for m in replace(banded, families=None).margins(eps, ups)] == [
        "H", "F1", "BEB", "F2", "GR-SL",
    ]


# -- the file record ----------------------------------------------------------------------
def test_families_survive_the_file_round_trip(tmp_path: Path, banded: Boundaries) -> None:
    path = bf.write_boundaries(banded, tmp_path / "b.json")
    back = bf.read_boundaries(path)
    assert back.families is not None and banded.families is not None
    for mine, theirs in zip(back.families.bands, banded.families.bands, strict=True):
        np.testing.assert_array_equal(mine.born, theirs.born)
        np.testing.assert_array_equal(mine.period, theirs.period)
        assert mine.dies_kind == theirs.dies_kind and mine.stick_phases == theirs.stick_phases
    np.testing.assert_array_equal(back.families.primary_period, banded.families.primary_period)
    assert back.families.census == banded.families.census
    assert back.families.provenance == banded.families.provenance
    record = json.loads(path.read_text())["stick_slip_families"]
    scale = banded.si_scale
    assert record["families"][0]["period_s"][0] == pytest.approx(7.3 * scale.time_unit)
    assert record["families"][1]["born_ups"][2] is None  # not found: null


def test_a_file_without_the_record_has_no_families(tmp_path: Path, banded: Boundaries) -> None:
    path = bf.write_boundaries(replace(banded, families=None), tmp_path / "b.json")
    document = json.loads(path.read_text())
    assert document["stick_slip_families"] is None
    document.pop("stick_slip_families")  # a file written before the record existed
    document.pop("content_sha256")
    document["content_sha256"] = bf.sha256_of(document)
    path.write_text(json.dumps(document))
    assert bf.read_boundaries(path).families is None


def _damage(path: Path, change: Any) -> None:
    document = json.loads(path.read_text())
    change(document["stick_slip_families"])
    document.pop("content_sha256")
    document["content_sha256"] = bf.sha256_of(document)
    path.write_text(json.dumps(document))


def _band_item(key: str, index: int, value: Any) -> Any:
    return lambda r: r["families"][0][key].__setitem__(index, value)


@pytest.mark.parametrize(("change", "field", "message"), [
    (_band_item("born_ups", 0, 500.0), "stick_slip_families.families[0]", "born_ups < dies_ups"),
    (_band_item("dies_ups", 1, None), "stick_slip_families.families[0]", "null at the same eps"),
    (_band_item("period_s", 0, 1.0), "stick_slip_families.families[0].period_s", "SI copy"),
    (_band_item("born_kind", 0, ""), "stick_slip_families.families[0].born_kind", "empty"),
    (lambda r: r["eps"].__setitem__(0, 151.0), "stick_slip_families.eps", "eps samples"),
    (lambda r: r["primary_period"].pop(), "stick_slip_families.primary_period", "one entry"),
    (lambda r: r["families"][0].__setitem__("stick_phases", 0),
     "stick_slip_families.families[0].stick_phases", "integer"),
    (lambda r: r.__setitem__("families", {}), "stick_slip_families.families", "list"),
])
def test_a_damaged_record_names_its_field(
    tmp_path: Path, banded: Boundaries, change: Any, field: str, message: str
) -> None:
    path = bf.write_boundaries(banded, tmp_path / "b.json")
    _damage(path, change)
    with pytest.raises(bf.BoundaryFileCorruptError, match=message) as caught:
        bf.read_boundaries(path)
    assert caught.value.field == field


def test_no_damage_to_the_record_lets_an_internal_exception_escape(
    tmp_path: Path, banded: Boundaries
) -> None:
    path = bf.write_boundaries(banded, tmp_path / "b.json")
    text = path.read_text()
    record = json.loads(text)["stick_slip_families"]
    places = [(key,) for key in record] + [("families", 0, key) for key in record["families"][0]]
    rejected = 0
    for place in places:
        for bad in (None, "x", True, -1, 1e300, [], {}, [1, 2]):
            path.write_text(text)

            def change(r: Any, place: tuple[Any, ...] = place, bad: Any = bad) -> None:
                parent = r
                for key in place[:-1]:
                    parent = parent[key]
                parent[place[-1]] = bad

            _damage(path, change)
            try:
                bf.read_boundaries(path)
            except bf.BoundaryFileError as error:
                assert str(path) in str(error)
                rejected += 1
    assert rejected > 0.8 * 8 * len(places)


# -- a real computation -------------------------------------------------------------------
@pytest.fixture(scope="module")
def ten_pipe_samples(repo_root: Path) -> Boundaries:
    """The shipped n = 10 boundaries cut to the F2/GR-SL samples at eps 340, 350, 360."""
    shipped = bf.read_boundaries(repo_root / "config" / "boundaries" / "boundaries_n10.json")
    samples = shipped.stick_slip
    assert samples is not None
    rows = np.nonzero((samples.eps >= 340.0) & (samples.eps <= 360.0))[0]
    cut = StickSlipSamples(
        samples.eps[rows], samples.f2[rows], samples.grsl[rows],
        tuple(samples.status[i] for i in rows), tuple(samples.messages[i] for i in rows),
        samples.method,
    )
    return replace(shipped, stick_slip=cut, families=None)


@pytest.fixture(scope="module")
def small_bands(ten_pipe_samples: Boundaries) -> FamilyBands:
    """One census point (eps 350, 15 % up the period-1 window), 16 starts."""
    plan = CensusPlan((350.0,), (0.15,), 16, 60.0)
    return compute_family_bands(ten_pipe_samples, plan, Executor(local="inline"))


def test_the_whole_string_family_is_found_and_tracked(small_bands: FamilyBands) -> None:
    np.testing.assert_array_equal(small_bands.eps, [340.0, 350.0, 360.0])
    assert np.all((small_bands.primary_period > 1.0) & (small_bands.primary_period < 1.1))
    whole_string = [b for b in small_bands.bands if np.all(b.period > 7.0)]
    assert len(whole_string) >= 1
    band = whole_string[0]
    assert np.all(band.born < band.dies) and np.all(band.dies - band.born < 10.0)
    assert band.born[1] < band.census_ups < band.dies[1]
    assert np.all(np.diff(band.born) > 0.0)  # the band moves up with eps, as at P3
    assert small_bands.provenance.computation_time_s["census_wall"] > 0.0


def test_a_tracked_band_holds_an_attractor_simulation_finds(
    ten_pipe_samples: Boundaries, small_bands: FamilyBands
) -> None:
    """At eps 360, where the band was only tracked to, simulation from the middle of the
    band settles on a cycle with the band's period there."""
    band = next(b for b in small_bands.bands if np.all(b.period > 7.0))
    middle = 0.5 * (band.born[2] + band.dies[2])
    system = DrillString(ten_pipe_samples.params)
    census = stick_slip_families(system, OperatingPoint(ups=middle, eps=360.0), 16)
    periods = [f.period for f in census.families]
    assert any(abs(p - band.period[2]) < 1e-3 * band.period[2] for p in periods), periods
    found = replace(ten_pipe_samples, families=small_bands).stick_slip_families(360.0, middle)
    assert found is not None and len(found) >= 2  # with the period-1 family


def test_default_census_eps_takes_every_fifth_sample_and_the_last() -> None:
    assert default_census_eps(np.linspace(100.0, 500.0, 41)) == tuple(
        float(e) for e in range(100, 501, 50)
    )
    assert default_census_eps(np.linspace(0.0, 6.0, 7)) == (0.0, 5.0, 6.0)


def test_region_command_lists_the_families(
    tmp_path: Path, banded: Boundaries, capsys: pytest.CaptureFixture[str]
) -> None:
    path = bf.write_boundaries(banded, tmp_path / "b.json")
    argv = ["region", "--file", str(path), "--n", "2", "--eps", "200", "--ups", "115"]
    assert main([*argv, "--json", "-"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["coexisting_attractors"] == sorted(banded.attractors(200.0, 115.0))
    (row,) = report["stick_slip_families"]
    assert row["index"] == 1 and row["period"] == pytest.approx(7.3)
    assert row["period_s"] == pytest.approx(banded.si_scale.time_to_si(7.3))
    assert "stick-slip families (0: the period-1 one): 1 (period" in captured.err
    bare = bf.write_boundaries(replace(banded, families=None), tmp_path / "bare.json")
    assert main(["region", "--file", str(bare), "--n", "2", "--eps", "200", "--ups", "115"]) == 0
    assert "stick-slip families: not computed for this file" in capsys.readouterr().out


def test_tracks_of_cycles_with_other_stick_phases_merge_where_they_agree() -> None:
    """Three tracked families, two of them one family (they agree at eps 2), the third found
    at the same census point with another number of stick phases (groups are told apart by
    identity: comparing their cycles' arrays would fail): two bands, each row from the
    track whose census is nearest."""
    layout = DrillString(ModelParameters(n_pipes=2)).layout

    def track(eps0: float, phases: int, rows: dict[float, tuple[float, float]]) -> _Track:
        cycle = StickSlipCycle(
            OperatingPoint(ups=1.0, eps=eps0), layout, np.ones(2 * phases),
            np.zeros((phases, layout.reduced_size)), 1.0, 0.0,
        )
        return _Track(Candidate(cycle, 0.0, 1.0), {
            e: (e, lo, "F", hi, "F", 7.0) for e, (lo, hi) in rows.items()
        })

    first = track(1.0, 5, {1.0: (10.0, 11.0), 2.0: (12.0, 13.0)})
    second = track(3.0, 4, {2.0: (12.0, 13.0), 3.0: (14.0, 15.5)})
    other = track(1.0, 4, {2.0: (20.0, 21.0)})
    bands = _merged([other, first, second], [1.0, 2.0, 3.0])
    assert len(bands) == 2
    merged = next(b for b in bands if 1.0 in b.rows)
    assert sorted(merged.rows) == [1.0, 2.0, 3.0] and merged.rows[3.0][3] == 15.5


def test_a_track_that_slipped_onto_another_family_is_not_merged_with_it() -> None:
    """Two families found at the same census eps 5 (different windows there); tracked
    down, the second slipped onto the first's family at eps 3 and 2. They are two bands,
    not one: the first keeps eps 2-5; the second keeps only the rows where it differs, and
    a third track of the first family (census eps 1, agreeing wherever both are found)
    joins the first's band."""
    layout = DrillString(ModelParameters(n_pipes=2)).layout

    def track(eps0: float, starts: int, rows: dict[float, tuple[float, float]]) -> _Track:
        cycle = StickSlipCycle(
            OperatingPoint(ups=1.0, eps=eps0), layout, np.ones(2),
            np.zeros((1, layout.reduced_size)), 1.0, 0.0, starts,
        )
        return _Track(Candidate(cycle, 0.0, 1.0), {
            e: (e, lo, "F", hi, "F", 4.0) for e, (lo, hi) in rows.items()
        })

    first = track(5.0, 9, {2.0: (12.0, 13.0), 3.0: (14.0, 15.0), 5.0: (18.0, 19.0)})
    jumped = track(5.0, 3, {2.0: (12.0, 13.0), 3.0: (14.0, 15.0), 4.0: (17.0, 21.0),
                            5.0: (18.5, 23.0)})
    third = track(1.0, 1, {1.0: (10.0, 11.0), 2.0: (12.0, 13.0)})
    bands = _merged([jumped, first, third], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert len(bands) == 2
    kept = next(b for b in bands if 2.0 in b.rows)
    assert sorted(kept.rows) == [1.0, 2.0, 3.0, 5.0] and kept.rows[5.0][3] == 19.0
    assert kept.candidate.cycle.starts == 9
    other = next(b for b in bands if 2.0 not in b.rows)
    assert sorted(other.rows) == [4.0, 5.0] and other.rows[5.0][3] == 23.0


def test_boundaries_command_records_the_families(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b.json"
    base = ["boundaries", "--n", "1", "--eps-range", "160", "190", "--samples", "4",
            "--out", str(out), "--workers", "1", "--quiet", "--families"]
    assert main([*base, "--census-eps", "165"]) == 2  # not an eps sample
    assert "--census-eps" in capsys.readouterr().err and not out.exists()
    assert main([*base[:-1], "--census-fractions", "0.5"]) == 2  # without --families
    assert "only with --families" in capsys.readouterr().err
    assert main([*base, "--family-starts", "8", "--census-fractions", "0.5"]) == 0
    back = bf.read_boundaries(out)
    assert back.families is not None
    assert back.families.census == CensusPlan((160.0, 190.0), (0.5,), 8, 60.0)
    assert np.all(np.isfinite(back.families.primary_period))  # the period-1 family tracked
    assert "--families --family-starts 8" in back.families.provenance.command
    assert "stick-slip families besides the period-1 one" in capsys.readouterr().out


# -- the shipped files ----------------------------------------------------------------------
def _shipped(repo_root: Path, n_pipes: int) -> Boundaries:
    return bf.read_boundaries(repo_root / "config" / "boundaries" / f"boundaries_n{n_pipes}.json")


def test_the_shipped_files_up_to_twenty_pipes_have_the_families_where_their_census_found_them(
    repo_root: Path,
) -> None:
    """n = 1, 2, 5, 10 and 20 have the record, computed with the current merge rule, and
    every band is listed at its own census point; the n = 40 file has none."""
    for n_pipes in (1, 2, 5, 10, 20):
        shipped = _shipped(repo_root, n_pipes)
        families = shipped.families
        assert families is not None, n_pipes
        assert "where they agree at some eps and differ at others" in families.method
        assert families.census.starts == (32 if n_pipes == 20 else 64), n_pipes
        assert (not families.bands) == (n_pipes == 1), n_pipes
        for index, band in enumerate(families.bands, start=1):
            listed = shipped.stick_slip_families(band.census_eps, band.census_ups)
            assert listed is not None and index in [p.index for p in listed], (n_pipes, index)
    assert _shipped(repo_root, 40).families is None


def test_the_two_pipe_band_holds_a_cycle_simulation_finds(repo_root: Path) -> None:
    """At the middle eps sample of the n = 2 band, at the middle of its window (far from its
    census point at eps 500), the query lists it and a 32-start census finds a cycle with
    its period (1 %; the only other family is the period-1 one)."""
    shipped = _shipped(repo_root, 2)
    assert shipped.families is not None
    (band,) = shipped.families.bands
    rows = np.nonzero(~np.isnan(band.born))[0]
    row = int(rows[len(rows) // 2])
    eps = float(shipped.families.eps[row])
    ups = 0.5 * float(band.born[row] + band.dies[row])
    listed = shipped.stick_slip_families(eps, ups)
    assert listed is not None and 1 in [p.index for p in listed]
    census = stick_slip_families(DrillString(shipped.params), OperatingPoint(ups=ups, eps=eps), 32)
    periods = [f.period for f in census.families]
    assert any(abs(p - band.period[row]) < 0.01 * band.period[row] for p in periods), periods
