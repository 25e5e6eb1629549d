"""``drillstring-twin boundaries --drive speed`` and ``region --drive speed``: the closed
loop's maps in the (setpoint, WOB) plane from the command line.

The region answers are checked against the map's own queries (SpeedBoundaries) and, for a
shipped map, against simulation (``--verify``); refusals exit 2 naming the flag or field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from drillstring_twin import cli
from drillstring_twin.analysis.speed_boundary_file import read_speed_boundaries
from drillstring_twin.model import load_rig

ROOT = Path(__file__).resolve().parents[1]
RPM = 2.0 * math.pi / 60.0


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = cli.main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_closed_form_maps_for_several_controllers(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "map_{controller}.json"
    code, stdout, err = _main(
        capsys, "boundaries", "--drive", "speed", "--rig", "paper", "--controller", "stiff_pi",
        "soft_torque", "--closed-form-only", "--out", str(out), "--workers", "1",
        "--plot", str(tmp_path / "maps.png"),
    )
    assert code == 0, err
    assert stdout == ""
    rig = load_rig(ROOT / "config" / "rigs" / "paper.yaml")
    for controller in ("stiff_pi", "soft_torque"):
        boundaries = read_speed_boundaries(tmp_path / f"map_{controller}.json")
        assert boundaries.controller == controller
        assert boundaries.top_drive == rig.design_top_drive(controller)
        assert boundaries.stick_slip is None
        low, high = boundaries.setpoint_range
        assert boundaries.si_scale.speed_to_si(low) == pytest.approx(5.0 * RPM)
        assert boundaries.si_scale.speed_to_si(high) == pytest.approx(60.0 * RPM)
    assert (tmp_path / "maps.png").stat().st_size > 10_000


@pytest.mark.parametrize(("args", "flag"), [
    (("--controller", "stiff_pi", "soft_torque", "--out", "one.json"), "--out"),
    (("--controller", "stiff_pi", "--out", "x.json", "--eps-range", "1", "2"), "--eps-range"),
    (("--controller", "stiff_pi", "--out", "x.json", "--n", "3"), "--setpoint-rpm"),
    (("--controller", "stiff_pi", "--out", "x.json", "--setpoint-rpm", "50", "10"),
     "--setpoint-rpm"),
    (("--controller", "stiff_pi", "--out", "x.json", "--gain", "kp_nms_per_rad=-1"), "--gain"),
])
def test_bad_map_requests_exit_2_naming_the_flag(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: tuple[str, ...], flag: str
) -> None:
    code, _, err = _main(capsys, "boundaries", "--drive", "speed", "--rig", "paper", *args)
    assert code == 2
    assert flag in err
    assert "Traceback" not in err


def test_torque_mode_refuses_speed_flags(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _main(capsys, "region", "--rig", "paper", "--n", "1", "--eps", "1",
                         "--ups", "1", "--file", "x.json")
    assert code == 2 and "--rig" in err and "--drive speed" in err
    code, _, err = _main(capsys, "region", "--drive", "torque", "--n", "1", "--eps", "1")
    assert code == 2 and "--file" in err


def _shipped(rig: str, n: int, controller: str) -> Path:
    return ROOT / "config" / "boundaries" / f"speed_{rig}_n{n}_{controller}.json"


def test_region_from_the_shipped_map_with_verification(
    capsys: pytest.CaptureFixture[str]
) -> None:
    """land_3000m, stiff_pi, 50 rpm, 50 kN: the string sticks and slips from rest, and the
    held rotation is stable too (bistable); both starts reach what the map claims."""
    code, stdout, err = _main(
        capsys, "region", "--drive", "speed", "--rig", "land_3000m", "--controller",
        "stiff_pi", "--speed-rad-s", str(50.0 * RPM), "--wob-n", "50000", "--verify",
        "--json", "-",
    )
    assert code == 0, err
    report = json.loads(stdout)
    boundaries = read_speed_boundaries(_shipped("land_3000m", 20, "stiff_pi"))
    scale = boundaries.si_scale
    w, eps = scale.speed_from_si(50.0 * RPM), scale.wob_from_si(50e3)
    assert report["source"].endswith("speed_land_3000m_n20_stiff_pi.json")
    assert report["region"] == boundaries.region(w, eps).name == "bistable_rotation_stick_slip"
    assert report["coexisting_attractors"] == ["constant_rotation", "stick_slip"]
    assert report["verification"] == {
        "constant_rotation": "constant_rotation", "stick_slip": "stick_slip"
    }
    margins = {row["curve"]: row for row in report["margins"]}
    f2 = boundaries.curve_wob("F2", w)
    assert margins["F2"]["wob_margin_n"] == pytest.approx(50e3 - scale.wob_to_si(f2))
    assert margins["F2"]["speed_margin_rpm"] < 0.0  # stick-slip ends at a higher setpoint
    edge = report["monostable_rotation_speed_rad_s"]
    assert edge > 50.0 * RPM
    assert margins["F2"]["speed_margin_rad_s"] == pytest.approx(50.0 * RPM - edge, rel=0.02)
    assert report["monostable_rotation_wob_n"] == pytest.approx(scale.wob_to_si(f2), rel=1e-6)
    assert "bistable_rotation_stick_slip" in err


def test_region_refuses_a_map_for_another_controller(
    capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _main(
        capsys, "region", "--drive", "speed", "--rig", "land_3000m", "--controller",
        "soft_torque", "--speed-rad-s", "5", "--wob-n", "50000", "--file",
        str(_shipped("land_3000m", 20, "stiff_pi")),
    )
    assert code == 2
    assert "top_drive.controller" in err and "Traceback" not in err


def test_region_without_a_map_computes_the_point(capsys: pytest.CaptureFixture[str]) -> None:
    """The paper's string with 2 pipes has no shipped map: the closed forms and the window
    at this setpoint decide (stick-slip from rest at 20 rpm, 25 kN under stiff_pi)."""
    code, stdout, err = _main(
        capsys, "region", "--drive", "speed", "--rig", "paper", "--n", "2", "--controller",
        "stiff_pi", "--speed-rad-s", str(20.0 * RPM), "--wob-n", "25000", "--json", "-",
    )
    assert code == 0, err
    report = json.loads(stdout)
    assert report["source"].startswith("computed at this setpoint")
    assert "stick_slip" in report["coexisting_attractors"]
