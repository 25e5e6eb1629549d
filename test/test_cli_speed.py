"""``drillstring-twin simulate`` with the top drive's speed loop (``--drive speed``), a rig
(``--rig``) and gain overrides (``--gain``).

One run goes through the installed console script, as a user runs it; the argument checks
call the command's entry point in this process (the same code, without a process start).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from drillstring_twin import cli
from drillstring_twin.analysis.controllers import rad_s
from drillstring_twin.model import (
    DrillString,
    SpeedPoint,
    held_rotation,
    load_rig,
    override_rig,
)

SCRIPT = str(Path(sys.prefix) / "bin" / "drillstring-twin")
HANG_GUARD = 120  # seconds; only so that a hanging command fails instead of blocking
SETPOINT = rad_s(50.0)
LAND = ("--rig", "land_3000m", "--wob-n", "50000")
SPEED = (*LAND, "--drive", "speed", "--speed-rad-s", str(SETPOINT), "--si")


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = cli.main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _json_run(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    code, out, err = _main(capsys, "simulate", "--quiet", "--json", "-", *args)
    assert code == 0, err
    document: dict[str, Any] = json.loads(out)
    return document


def test_speed_drive_holds_the_setpoint_end_to_end(tmp_path: Path, repo_root: Path) -> None:
    """SoftTorque started in its held rotation at 50 rpm keeps the bit there; the JSON has
    the speed drive's keys and the peak motor torque is the torque that holds it."""
    png = tmp_path / "speed.png"
    result = subprocess.run(
        [SCRIPT, "simulate", *SPEED, "--controller", "soft_torque", "--initial", "rotating",
         "--t-end", "30", "--json", "-", "--plot", str(png)],
        capture_output=True, text=True, timeout=HANG_GUARD, check=False,
    )
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)  # only JSON on standard output
    assert document["drive"] == "speed" and document["controller"] == "soft_torque"
    assert document["rig"] == "land_3000m" and document["n_pipes"] == 20
    assert document["regime"] == "constant_rotation"
    assert document["setpoint_rad_s"] == pytest.approx(SETPOINT)
    assert document["mean_bit_speed"] == pytest.approx(SETPOINT, rel=1e-6)
    assert document["operating_point"]["wob_n"] == pytest.approx(50e3)
    assert document["f1_hz"] == pytest.approx(0.2002, abs=1e-4)  # the rig file's comment
    rig = load_rig(repo_root / "config" / "rigs" / "land_3000m.yaml")
    scale = rig.si_scale()
    drive = rig.design_top_drive("soft_torque")
    system = DrillString(rig.model_parameters(), drive.speed_loop(scale))
    point = SpeedPoint(scale.speed_from_si(SETPOINT), scale.wob_from_si(50e3))
    held = system.motor_torque(held_rotation(system, point).state.y) * scale.torque_unit
    assert document["peak_motor_torque_nm"] == pytest.approx(held, rel=1e-6)
    assert held > 0.0
    assert document["gains"] == pytest.approx(vars(drive.gains))
    assert "controller:      soft_torque" in result.stderr
    assert "setpoint:        5.23599 rad/s (50 rpm)" in result.stderr
    assert "motor torque:" in result.stderr
    assert png.stat().st_size > 10_000


def test_stiff_pi_from_rest_sticks_and_slips(capsys: pytest.CaptureFixture[str]) -> None:
    """From rest the setpoint ramps up from 0 and stiff PI settles into stick-slip (the
    controllers map's point, computed by another path in test_controllers)."""
    document = _json_run(capsys, *SPEED, "--t-end", "120")
    assert document["controller"] == "stiff_pi"  # the default
    assert document["regime"] == "stick_slip"
    assert document["ssi"] > 1.0
    assert document["mean_bit_speed"] == pytest.approx(SETPOINT, rel=0.05)
    assert document["peak_motor_torque_nm"] > 0.0
    assert document["period"] > 0.0


def test_rig_by_path_and_n_overriding_its_pipe_elements(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, repo_root: Path
) -> None:
    copy = tmp_path / "my_rig.yaml"
    shutil.copy(repo_root / "config" / "rigs" / "land_3000m.yaml", copy)
    by_path = _json_run(capsys, "--rig", str(copy), "--wob-n", "50000", "--torque-nm", "3000",
                        "--t-end", "1")
    assert by_path["rig"] == "land_3000m" and by_path["n_pipes"] == 20
    assert by_path["drive"] == "torque" and "controller" not in by_path
    five = _json_run(capsys, *SPEED, "--n", "5", "--t-end", "1")
    assert five["n_pipes"] == 5
    rig5 = override_rig(load_rig(copy), {"pipe_elements": 5})
    assert five["f1_hz"] == pytest.approx(rig5.first_natural_frequency())
    assert five["f1_hz"] != pytest.approx(0.2002, abs=1e-4)  # 5 elements lump it coarser
    # the WOB in N goes through the rig's scale, not the paper's
    assert five["operating_point"]["eps"] == pytest.approx(rig5.si_scale().wob_from_si(50e3))


def test_gain_overrides_replace_single_gains(capsys: pytest.CaptureFixture[str]) -> None:
    base = _json_run(capsys, *SPEED, "--t-end", "1")["gains"]
    changed = _json_run(
        capsys, *SPEED, "--t-end", "1", "--gain", "kp_nms_per_rad=1000",
        "--gain", "impedance_gain=0.5",
    )["gains"]
    assert changed["kp_nms_per_rad"] == 1000.0 and changed["impedance_gain"] == 0.5
    assert {k: v for k, v in changed.items() if k not in ("kp_nms_per_rad", "impedance_gain")} \
        == {k: v for k, v in base.items() if k not in ("kp_nms_per_rad", "impedance_gain")}


def test_paper_string_in_speed_drive_without_a_rig(capsys: pytest.CaptureFixture[str]) -> None:
    document = _json_run(
        capsys, "--drive", "speed", "--eps", "100", "--speed-rad-s", "2", "--n", "2",
        "--initial", "rotating", "--t-end", "20", "--si",
    )
    assert "rig" not in document and document["n_pipes"] == 2
    assert document["mean_bit_speed"] == pytest.approx(2.0, rel=1e-6)


@pytest.mark.parametrize(
    ("args", "flag", "reason"),
    [
        (["--drive", "speed", "--eps", "1", "--speed-rad-s", "1", "--ups", "3"], "--ups",
         "not with --drive speed"),
        (["--drive", "speed", "--eps", "1", "--speed-rad-s", "1", "--torque-nm", "3"],
         "--torque-nm", "not with --drive speed"),
        (["--drive", "speed", "--eps", "1"], "--speed-rad-s", "required with --drive speed"),
        (["--eps", "1", "--ups", "3", "--speed-rad-s", "1"], "--speed-rad-s",
         "only with --drive speed"),
        (["--eps", "1", "--ups", "3", "--controller", "z_torque"], "--controller",
         "only with --drive speed"),
        (["--eps", "1", "--ups", "3", "--gain", "kp_nms_per_rad=1"], "--gain",
         "only with --drive speed"),
        ([*SPEED, "--gain", "kp=1"], "--gain", "unknown gain 'kp' (known: kp_nms_per_rad"),
        ([*SPEED, "--gain", "kp_nms_per_rad"], "--gain", "expected NAME=VALUE"),
        ([*SPEED, "--gain", "kp_nms_per_rad=-5"], "--gain", "kp_nms_per_rad must be > 0"),
        ([*SPEED, "--gain", "low_pass_s=nan"], "--gain", "must be finite"),
        ([*SPEED, "--speed-rad-s", "-1"], "--speed-rad-s", "must be >= 0"),
        ([*SPEED, "--speed-rad-s", "inf"], "--speed-rad-s", "must be finite"),
        (["--rig", "no_such_rig", "--eps", "1", "--ups", "1"], "--rig",
         "shipped: land_3000m, paper"),
        ([*SPEED, "--controller", "pid"], "--controller", "invalid choice"),
        ([*SPEED, "--n", "0"], "--n", "must be >= 1"),
    ],
)
def test_conflicting_or_bad_flags_are_refused_naming_the_flag(
    capsys: pytest.CaptureFixture[str], args: list[str], flag: str, reason: str
) -> None:
    code, out, err = _main(capsys, "simulate", "--t-end", "1", *args)
    assert code == 2, err
    assert f"argument {flag}:" in err and reason in err
    assert out == "" and "Traceback" not in err


def test_a_damaged_rig_file_is_refused_naming_the_flag(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\npipe_elements: [\n")
    code, _, err = _main(capsys, "simulate", "--t-end", "1", "--rig", str(bad), "--eps", "1",
                         "--ups", "1")
    assert code == 2
    assert "argument --rig:" in err and "bad.yaml" in err


def test_sticking_start_is_refused_in_speed_drive(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _main(capsys, "simulate", *SPEED, "--t-end", "1", "--initial", "sticking")
    assert code == 2
    assert "no sticking equilibrium" in err and "start from rest" in err
