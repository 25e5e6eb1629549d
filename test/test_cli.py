"""The drillstring-twin command line, run as a user runs it (the installed console script)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from drillstring_twin.model import SIScale

SCRIPT = str(Path(sys.prefix) / "bin" / "drillstring-twin")


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [SCRIPT, *args], capture_output=True, text=True, timeout=120, check=False
    )


def test_simulate_writes_json_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    png = tmp_path / "run.png"
    result = run_cli(
        "simulate", "--n", "1", "--eps", "174.72", "--ups", "129.42", "--t-end", "40",
        "--initial", "rest", "--json", str(out), "--plot", str(png),
    )
    assert result.returncode == 0, result.stderr
    assert "regime:          stick_slip" in result.stdout
    document = json.loads(out.read_text())
    assert {"regime", "ssi", "period", "mean_bit_speed", "events"} <= document.keys()
    assert document["regime"] == "stick_slip"
    assert document["period"] == pytest.approx(1.0888, rel=1e-3)
    assert 0.0 < document["mean_bit_speed"] < 12.0
    kinds = {event["kind"] for event in document["events"]}
    assert kinds == {"stop", "breakaway_forward"}
    assert png.stat().st_size > 10_000


def test_simulate_si_forms_match_nondimensional(tmp_path: Path) -> None:
    scale = SIScale()
    result = run_cli(
        "simulate", "--n", "1", "--wob-n", str(scale.wob_to_si(174.72)),
        "--torque-nm", str(scale.torque_to_si(129.42)), "--t-end", "60", "--si",
        "--initial", "rotating", "--json", "-",
    )
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout[result.stdout.index("{"):])
    assert document["regime"] == "constant_rotation"
    assert document["units"] == {"time": "s", "speed": "rad/s"}
    # the stable rotation x_c: w = 12.166 nondimensional = 1.981 rad/s
    assert document["mean_bit_speed"] == pytest.approx(12.1657 * scale.speed_unit, rel=1e-4)


def test_equilibria_json_to_stdout() -> None:
    result = run_cli(
        "equilibria", "--n", "1", "--vary", "eps", "--fixed", "129.42", "--range", "150", "200",
        "--json", "-",
    )
    assert result.returncode == 0, result.stderr
    points = json.loads(result.stdout)["points"]
    by_type = {p["type"]: p["value"] for p in points}
    assert set(by_type) == {"H", "F1", "BEB"}
    assert all(p["param"] == "eps" for p in points)
    assert by_type["BEB"] < by_type["H"] < by_type["F1"]
    assert by_type["H"] == pytest.approx(181.39, rel=0.01)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--eps", "-5", "--ups", "100"], "must be >= 0"),
        (["--eps", "nan", "--ups", "100"], "finite"),
        (["--ups", "100"], "exactly one of --eps and --wob-n"),
        (["--eps", "100", "--ups", "200", "--initial", "sticking"], "no sticking equilibrium"),
        (["--n", "0", "--eps", "100", "--ups", "100"], "n_pipes must be >= 1"),
    ],
)
def test_bad_arguments_give_clear_errors(args: list[str], message: str) -> None:
    result = run_cli("simulate", "--t-end", "1", *args)
    assert result.returncode == 2
    assert message in result.stderr
