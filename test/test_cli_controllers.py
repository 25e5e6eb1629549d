"""``drillstring-twin controllers``: the stick-slip map of the top drive's controllers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from drillstring_twin import cli
from drillstring_twin.analysis.controllers import rad_s

SCRIPT = str(Path(sys.prefix) / "bin" / "drillstring-twin")
HANG_GUARD = 120  # seconds; only so that a hanging command fails instead of blocking
ROW_KEYS = {
    "controller", "speed_rad_s", "wob_n", "regime", "ssi", "mean_bit_speed_rad_s",
    "peak_motor_torque_nm",
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_map_to_json_on_stdout_and_a_plot(tmp_path: Path) -> None:
    """stdout is the JSON document only; the table and progress go to standard error."""
    png = tmp_path / "map.png"
    result = subprocess.run(
        [SCRIPT, "controllers", "--rig", "land_3000m", "--speeds-rpm", "50", "110", "2",
         "--controllers", "stiff_pi", "z_torque", "--duration", "120", "--json", "-",
         "--plot", str(png)],
        capture_output=True, text=True, timeout=HANG_GUARD, check=False,
    )
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert document["rig"] == "land_3000m"
    assert document["duration_s"] == 120.0 and document["window_s"] == 30.0
    rows = document["rows"]
    assert all(set(row) == ROW_KEYS for row in rows)
    assert [(r["controller"], r["speed_rad_s"]) for r in rows] == [
        ("stiff_pi", pytest.approx(rad_s(50))), ("stiff_pi", pytest.approx(rad_s(110))),
        ("z_torque", pytest.approx(rad_s(50))), ("z_torque", pytest.approx(rad_s(110))),
    ]
    assert {r["wob_n"] for r in rows} == {50e3}  # the default WOB
    regimes = [r["regime"] for r in rows]
    assert regimes == ["stick_slip", "constant_rotation", "constant_rotation",
                       "constant_rotation"]
    assert all(r["peak_motor_torque_nm"] > 0.0 for r in rows)
    assert "WOB 50 kN" in result.stderr and "stiff_pi" in result.stderr
    assert "[4/4]" in result.stderr  # the last progress line
    assert png.read_bytes().startswith(PNG_MAGIC) and png.stat().st_size > 10_000


def test_table_on_stdout_when_json_goes_to_a_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "map.json"
    code = cli.main([
        "controllers", "--rig", "land_3000m", "--speeds-rpm", "60", "70", "2",
        "--controllers", "soft_torque", "soft_torque", "--wob-n", "40000", "--wob-n", "60000",
        "--duration", "20", "--window", "10", "--json", str(out), "--quiet",
    ])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err == ""  # --quiet
    table = captured.out.splitlines()
    assert "last 10 s of 20 s" in table[0]
    assert "WOB 40 kN" in captured.out and "WOB 60 kN" in captured.out
    assert sum(line.startswith("soft_torque") for line in table) == 2  # once per WOB
    rows = json.loads(out.read_text())["rows"]
    assert [(r["wob_n"], round(r["speed_rad_s"], 6)) for r in rows] == [
        (40e3, round(rad_s(60), 6)), (40e3, round(rad_s(70), 6)),
        (60e3, round(rad_s(60), 6)), (60e3, round(rad_s(70), 6)),
    ]


@pytest.mark.parametrize(
    ("args", "flag", "reason"),
    [
        (["--speeds-rpm", "30", "150", "1"], "--speeds-rpm", "K must be a whole number >= 2"),
        (["--speeds-rpm", "30", "150", "2.5"], "--speeds-rpm", "K must be a whole number"),
        (["--speeds-rpm", "150", "30", "9"], "--speeds-rpm", "A must be less than B"),
        (["--speeds-rpm", "0", "30", "9"], "--speeds-rpm", "A must be > 0"),
        (["--speeds-rpm", "nan", "30", "9"], "--speeds-rpm", "must be finite"),
        (["--wob-n", "-5"], "--wob-n", "must be >= 0"),
        (["--wob-n", "50000", "inf"], "--wob-n", "must be finite"),
        (["--duration", "0"], "--duration", "must be > 0"),
        (["--duration", "10", "--window", "20"], "--window", "at most --duration"),
        (["--controllers", "pid"], "--controllers", "invalid choice"),
        (["--workers", "0"], "--workers", "must be >= 1"),
        (["--rig", "nowhere.yaml"], "--rig", "cannot read the rig file"),
    ],
)
def test_bad_input_exits_2_naming_the_flag(
    capsys: pytest.CaptureFixture[str], args: list[str], flag: str, reason: str
) -> None:
    code = cli.main(["controllers", "--rig", "land_3000m", *args])
    captured = capsys.readouterr()
    assert code == 2
    assert f"argument {flag}:" in captured.err and reason in captured.err
    assert captured.out == "" and "Traceback" not in captured.err


def test_the_rig_is_required(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["controllers"]) == 2
    assert "--rig" in capsys.readouterr().err


def test_the_map_has_a_panel_per_wob_and_a_line_per_controller(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from drillstring_twin import output, plots

    seen: dict[str, Any] = {}

    def record(figure: Any, path: str | Path) -> Path:
        seen["titles"] = [axis.get_title() for axis in figure.axes]
        seen["xlabel"] = figure.axes[0].get_xlabel()
        seen["lines"] = {
            line.get_label(): list(line.get_xdata())
            for line in figure.axes[1].get_lines() if not line.get_label().startswith("_")
        }
        return output.save_figure(figure, path)

    monkeypatch.setattr(plots, "save_figure", record)
    code = cli.main([
        "controllers", "--rig", "land_3000m", "--speeds-rpm", "60", "70", "2", "--quiet",
        "--controllers", "z_torque", "stiff_pi", "--wob-n", "40000", "60000",
        "--duration", "10", "--plot", str(tmp_path / "map.png"),
    ])
    assert code == 0, capsys.readouterr().err
    assert seen["titles"] == ["land_3000m, WOB 40 kN", "land_3000m, WOB 60 kN"]
    assert seen["xlabel"] == "speed setpoint [rpm]"
    assert seen["lines"] == {
        "z_torque": pytest.approx([60.0, 70.0]), "stiff_pi": pytest.approx([60.0, 70.0])
    }
    assert (tmp_path / "map.png").read_bytes().startswith(PNG_MAGIC)
