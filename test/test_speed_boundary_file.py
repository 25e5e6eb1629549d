"""The closed-loop map's data model and file (format version 2), on synthetic stick-slip
samples: region rules, margins, the monostable edges, and every refusal of a file made
for another drive mode, controller, gain or rig (naming the field)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drillstring_twin.analysis import boundary_file as bf
from drillstring_twin.analysis import speed_boundary_file as sbf
from drillstring_twin.analysis.boundary_model import BoundaryCoverageError
from drillstring_twin.analysis.provenance import Provenance
from drillstring_twin.analysis.speed_boundary_model import SpeedBoundaries, SpeedWindowSamples
from drillstring_twin.model import ParameterError, Regime, load_rig
from drillstring_twin.model.speed_equilibria import hopf_wob, motor_limit_wob, sticking_wob
from drillstring_twin.model.top_drive import TopDrive

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
ROTATION, STICK_SLIP = Regime.CONSTANT_ROTATION, Regime.STICK_SLIP


def _map(controller: str = "stiff_pi", top: float = math.nan) -> SpeedBoundaries:
    """land_3000m with a synthetic window: F2 rising linearly from 0.2 to 2.0 eps units over
    the setpoint grid, absent at the last sample."""
    rig = load_rig(RIGS / "land_3000m.yaml")
    scale = rig.si_scale()
    setpoints = np.linspace(scale.speed_from_si(1.0), scale.speed_from_si(15.0), 8)
    f2 = np.linspace(scale.wob_from_si(10e3), scale.wob_from_si(120e3), 8)
    f2[-1] = math.nan
    status = ("ok",) * 7 + ("absent",)
    samples = SpeedWindowSamples(
        setpoints, f2, f2 - 1e-3, np.where(np.isnan(f2), np.nan, top), status, ("",) * 8,
        "synthetic",
    )
    eps_range = (scale.wob_from_si(1e3), scale.wob_from_si(200e3))
    return SpeedBoundaries(
        rig.name, rig.model_parameters(), scale, rig.design_top_drive(controller),  # type: ignore[arg-type]
        (float(setpoints[0]), float(setpoints[-1])), eps_range, samples,
        Provenance.now("test", {}),
    )


@pytest.fixture(scope="module")
def speed_map() -> SpeedBoundaries:
    return _map()


def test_regions_follow_the_closed_forms_and_the_window(speed_map: SpeedBoundaries) -> None:
    system = speed_map.system
    w = float(np.mean(speed_map.stick_slip.setpoint[2:4]))  # type: ignore[union-attr]
    f2 = speed_map.curve_wob("F2", w)
    hopf = hopf_wob(system, w)
    assert speed_map.curve_wob("H", w) == pytest.approx(hopf, rel=1e-9)
    assert speed_map.curve_wob("ML", w) == motor_limit_wob(system, w)
    assert speed_map.curve_wob("SAT", w) == sticking_wob(system)
    assert f2 < hopf
    assert speed_map.attractors(w, 0.9 * f2) == {ROTATION}
    assert speed_map.attractors(w, 0.5 * (f2 + hopf)) == {ROTATION, STICK_SLIP}
    assert speed_map.region(w, 0.5 * (f2 + hopf)).name == "bistable_rotation_stick_slip"
    # the monostable edge in WOB is F2 (below H), and in speed the nearest setpoint where
    # F2 has risen above the WOB
    assert speed_map.monostable_rotation_wob(w) == pytest.approx(f2, rel=1e-9)
    eps = 1.2 * f2
    edge = speed_map.monostable_rotation_setpoint(w, eps)
    assert edge is not None and edge > w
    assert speed_map.curve_wob("F2", edge) == pytest.approx(eps, rel=1e-6)
    assert speed_map.monostable(edge, eps)
    margins = {m.curve: m for m in speed_map.margins(w, eps)}
    assert margins["F2"].wob_margin == pytest.approx(eps - f2)
    assert margins["F2"].speed_margin == pytest.approx(w - edge, rel=1e-3)
    assert margins["F2"].wob_margin_n(speed_map.si_scale) > 0.0
    assert math.isnan(margins["TOP"].wob_margin)  # stable to the top of the map


def test_the_top_of_the_window_bounds_stick_slip() -> None:
    capped = _map(top=50.0)
    w = float(capped.stick_slip.setpoint[1])  # type: ignore[union-attr]
    f2 = capped.curve_wob("F2", w)
    assert capped.curve_wob("TOP", w) == 50.0
    assert STICK_SLIP in capped.attractors(w, 0.5 * (f2 + 50.0))
    # above TOP and above H: neither attractor; the map says it cannot answer
    assert capped.curve_wob("H", w) < 51.0
    with pytest.raises(BoundaryCoverageError, match="no attractor this map knows"):
        capped.attractors(w, 51.0)
    assert not capped.monostable(w, 51.0)


def test_points_outside_the_map_or_bad_are_refused(speed_map: SpeedBoundaries) -> None:
    lo, hi = speed_map.setpoint_range
    with pytest.raises(BoundaryCoverageError, match="setpoint"):
        speed_map.region(2.0 * hi, 1.0)
    with pytest.raises(BoundaryCoverageError, match="eps"):
        speed_map.region(lo, 10.0 * speed_map.eps_range[1])
    for bad in (math.nan, math.inf):
        with pytest.raises(ParameterError):
            speed_map.region(bad, 1.0)
    with pytest.raises(ParameterError):
        speed_map.region(lo, -1.0)
    with pytest.raises(ParameterError, match="unknown curve"):
        speed_map.curve_wob("F9", lo)


def test_the_file_round_trips(speed_map: SpeedBoundaries, tmp_path: Path) -> None:
    path = sbf.write_speed_boundaries(speed_map, tmp_path / "map.json")
    document = json.loads(path.read_text())
    assert document["version"] == 2 and document["drive_mode"] == "speed"
    assert document["top_drive"]["controller"] == "stiff_pi"
    assert document["rig"] == {"name": "land_3000m"}
    rpm = document["curves"]["F2"]["setpoint_rpm"]
    assert rpm[0] == pytest.approx(60.0 / (2.0 * math.pi))
    back = sbf.read_speed_boundaries(path, _key(speed_map))
    w = float(np.mean(speed_map.setpoint_range))
    for wob in (5e3, 50e3, 150e3):
        eps = speed_map.si_scale.wob_from_si(wob)
        assert back.region(w, eps) == speed_map.region(w, eps)
    assert back.stick_slip is not None and back.stick_slip.status == speed_map.stick_slip.status  # type: ignore[union-attr]


def _key(boundaries: SpeedBoundaries, **changes: Any) -> sbf.SpeedBoundaryKey:
    fields = {
        "rig_name": boundaries.rig_name, "params": boundaries.params,
        "top_drive": boundaries.top_drive,
    }
    fields.update(changes)
    return sbf.SpeedBoundaryKey(**fields)


def test_files_for_another_twin_are_refused_naming_the_field(
    speed_map: SpeedBoundaries, tmp_path: Path
) -> None:
    path = sbf.write_speed_boundaries(speed_map, tmp_path / "map.json")
    soft = _map("soft_torque").top_drive
    top = speed_map.top_drive
    stiffer = TopDrive(top.controller, type(top.gains)(**{
        **top.gains.__dict__, "kp_nms_per_rad": 2.0 * top.gains.kp_nms_per_rad
    }), top.max_torque_nm, top.speed_ramp_rad_s2)
    weaker = TopDrive(top.controller, top.gains, 0.5 * top.max_torque_nm, top.speed_ramp_rad_s2)
    cases = [
        (_key(speed_map, top_drive=soft), "top_drive.controller"),
        (_key(speed_map, top_drive=stiffer), "top_drive.gains.kp_nms_per_rad"),
        (_key(speed_map, top_drive=weaker), "top_drive.max_torque_nm"),
        (_key(speed_map, rig_name="paper"), "rig.name"),
        (_key(speed_map, params=speed_map.params.with_pipes(5)), "n_pipes"),
    ]
    for key, field in cases:
        with pytest.raises(bf.BoundaryParameterMismatchError) as caught:
            sbf.read_speed_boundaries(path, key)
        assert caught.value.field == field
        assert field in str(caught.value)
    # the two drive modes refuse each other's files, naming drive_mode
    with pytest.raises(bf.BoundaryParameterMismatchError) as caught:
        bf.read_boundaries(path)
    assert caught.value.field == "drive_mode" and "speed-driven" in str(caught.value)
    torque_file = RIGS.parent / "boundaries" / "boundaries_n1.json"
    with pytest.raises(bf.BoundaryParameterMismatchError) as caught:
        sbf.read_speed_boundaries(torque_file)
    assert caught.value.field == "drive_mode" and "torque-driven" in str(caught.value)


def _move_sample(document: dict[str, Any], name: str, index: int, eps: float) -> None:
    """Move one sample of a curve, its SI copy with it."""
    record = document["curves"][name]
    record["eps"][index] = eps
    record["wob_n"][index] = eps * document["si_scale"]["wob_unit_n"]


def _rewrite(path: Path, change: Any) -> None:
    document = json.loads(path.read_text())
    change(document)
    document.pop("content_sha256")
    document["content_sha256"] = bf.sha256_of(document)
    path.write_text(json.dumps(document))


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: _move_sample(d, "H", 2, 1.0), "curves.H.eps"),
    (lambda d: d["curves"]["F2"]["wob_n"].__setitem__(0, 1.0), "curves.F2"),
    (lambda d: [d["curves"][c]["status"].__setitem__(0, "absent") for c in ("F2", "GR-SL", "TOP")],
     "curves.F2.status[0]"),
    (lambda d: d["curves"]["TOP"]["status"].__setitem__(1, "failed"), "curves.TOP.status"),
    (lambda d: d["top_drive"]["gains"].pop("ki_nm_per_rad"), "top_drive.gains"),
    (lambda d: d["top_drive"].__setitem__("controller", "pid"), "top_drive"),
    (lambda d: d["friction_slopes"]["stability"].__setitem__(0, 1.0), "friction_slopes.stability"),
    (lambda d: d["curves"].__setitem__("H2", d["curves"]["H"]), "curves"),
    (lambda d: d.__setitem__("complete", False), "complete"),
    (lambda d: d["curves"]["F2"]["setpoint"].reverse(), "curves.F2.setpoint"),
    (lambda d: d["curves"].pop("GR-SL"), "curves.F2"),
    (lambda d: d.__setitem__("drive_mode", "torque"), "drive_mode"),
])
def test_damaged_files_are_refused_naming_the_field(
    speed_map: SpeedBoundaries, tmp_path: Path, change: Any, field: str
) -> None:
    path = sbf.write_speed_boundaries(speed_map, tmp_path / "map.json")
    _rewrite(path, change)
    with pytest.raises(bf.BoundaryFileError) as caught:
        sbf.read_speed_boundaries(path)
    assert caught.value.field == field, caught.value


def test_a_truncated_file_is_refused(speed_map: SpeedBoundaries, tmp_path: Path) -> None:
    path = sbf.write_speed_boundaries(speed_map, tmp_path / "map.json")
    text = path.read_text()
    path.write_text(text[: len(text) // 3])
    with pytest.raises(bf.BoundaryFileCorruptError, match="not valid JSON"):
        sbf.read_speed_boundaries(path)
