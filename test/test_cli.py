"""The drillstring-twin command line, run as a user runs it (the installed console script)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.long_run import LongRun, RunLimits, run_bounded, sample_bytes
from drillstring_twin.model import (
    DrillString,
    ModelParameters,
    OperatingPoint,
    SIScale,
    classify,
    initial_state,
    simulate,
)

SCRIPT = str(Path(sys.prefix) / "bin" / "drillstring-twin")
BOUNDARY_FILE = str(
    Path(sys.prefix) / "share" / "drillstring_twin" / "config" / "boundaries" / "boundaries_n1.json"
)
FIG3 = ("--eps", "174.72", "--ups", "129.42")  # the stick-slip run of Fig. 3
HANG_GUARD = 120  # seconds; only so that a hanging command fails instead of blocking


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [SCRIPT, *args], capture_output=True, text=True, timeout=HANG_GUARD, check=False
    )


def _with_default_sigint(command: list[str]) -> list[str]:
    """``command`` run with SIGINT at its default (a parent, such as a shell running us in
    the background, may have set it to ignored, which a child would inherit)."""
    launcher = "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    launcher += "os.execv(sys.argv[1], sys.argv[1:])"
    return [sys.executable, "-c", launcher, *command]


def test_simulate_writes_json_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    png = tmp_path / "run.png"
    result = run_cli(
        "simulate", "--n", "1", *FIG3, "--t-end", "40",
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
    assert document["event_count"] == len(document["events"])
    assert document["events_omitted"] == 0
    assert document["window"] == pytest.approx(10.0)
    assert png.stat().st_size > 10_000


def test_simulate_si_forms_match_nondimensional() -> None:
    scale = SIScale()
    result = run_cli(
        "simulate", "--n", "1", "--wob-n", str(scale.wob_to_si(174.72)),
        "--torque-nm", str(scale.torque_to_si(129.42)), "--t-end", "60", "--si",
        "--initial", "rotating", "--json", "-",
    )
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert document["regime"] == "constant_rotation"
    assert document["units"] == {"time": "s", "speed": "rad/s"}
    # the stable rotation x_c: w = 12.166 nondimensional = 1.981 rad/s
    assert document["mean_bit_speed"] == pytest.approx(12.1657 * scale.speed_unit, rel=1e-4)
    assert "regime:          constant_rotation" in result.stderr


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
    assert "H" in result.stderr  # the human summary, on standard error


@pytest.mark.parametrize(
    ("args", "key"),
    [
        (["simulate", *FIG3, "--t-end", "20", "--plot", "{tmp}/run.png"], "regime"),
        (["simulate", "--rig", "land_3000m", "--drive", "speed", "--speed-rad-s", "5",
          "--wob-n", "50000", "--t-end", "10", "--plot", "{tmp}/speed.png"],
         "peak_motor_torque_nm"),
        (["equilibria", "--vary", "ups", "--fixed", "175", "--range", "100", "200"], "points"),
        (
            ["bifurcation", "--vary", "eps", "--fixed", "129.42", "--range", "150", "195"],
            "branches",
        ),
        (["region", "--file", BOUNDARY_FILE, "--n", "1", "--eps", "175", "--ups", "129.42"],
         "region"),
        (
            ["basins", "--eps", "182", "--ups", "129.42", "--grid", "2", "2",
             "--transient", "10", "--window", "5", "--plot", "{tmp}/basins.png"],
            "fractions",
        ),
        (
            ["controllers", "--rig", "land_3000m", "--speeds-rpm", "50", "60", "2",
             "--controllers", "z_torque", "--duration", "10", "--plot", "{tmp}/map.png"],
            "rows",
        ),
    ],
    ids=["simulate", "simulate-speed", "equilibria", "bifurcation", "region", "basins",
         "controllers"],
)
def test_json_dash_writes_only_json_to_stdout(args: list[str], key: str, tmp_path: Path) -> None:
    """Summaries, progress and notes go to standard error; stdout parses as one document."""
    result = run_cli(*(a.replace("{tmp}", str(tmp_path)) for a in args), "--json", "-")
    assert result.returncode == 0, result.stderr
    assert key in json.loads(result.stdout)
    assert result.stderr.strip()  # the human text is there, on the other stream


def test_region_json_flag_alone_and_to_a_file(tmp_path: Path) -> None:
    base = ["region", "--file", BOUNDARY_FILE, "--n", "1", "--eps", "175", "--ups", "129.42"]
    alone = run_cli(*base, "--json")
    assert alone.returncode == 0, alone.stderr
    report = json.loads(alone.stdout)
    out = tmp_path / "region.json"
    to_file = run_cli(*base, "--json", str(out))
    assert to_file.returncode == 0, to_file.stderr
    assert json.loads(out.read_text()) == report
    assert report["region"] in to_file.stdout  # the summary, since stdout is free


def test_help_documents_the_exit_codes() -> None:
    for args in ([], ["simulate"], ["region"], ["controllers"]):
        result = run_cli(*args, "--help")
        assert result.returncode == 0
        assert "exit codes:" in result.stdout
        assert "130" in result.stdout and "bad arguments" in result.stdout


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["simulate", *FIG3, "--t-end", "-1"], "--t-end"),
        (["simulate", *FIG3, "--t-end", "nan"], "--t-end"),
        (["simulate", *FIG3, "--t-end", "10", "--window", "20"], "--window"),
        (["simulate", *FIG3, "--t-end", "10", "--output-interval", "0"], "--output-interval"),
        (["simulate", *FIG3, "--t-end", "10", "--step", "inf"], "--step"),
        (["simulate", "--wob-n", "-3", "--ups", "100", "--t-end", "1"], "--wob-n"),
        (["simulate", "--eps", "100", "--torque-nm", "nan", "--t-end", "1"], "--torque-nm"),
        (["equilibria", "--vary", "eps", "--fixed", "nan", "--range", "150", "200"], "--fixed"),
        (["equilibria", "--vary", "eps", "--fixed", "-1", "--range", "150", "200"], "--fixed"),
        (["equilibria", "--vary", "eps", "--fixed", "129", "--range", "150", "150"], "--range"),
        (["equilibria", "--vary", "eps", "--fixed", "129", "--range", "inf", "150"], "--range"),
        (["bifurcation", "--vary", "eps", "--fixed", "inf", "--range", "150", "200"], "--fixed"),
        (["bifurcation", "--n", "0", "--vary", "eps", "--fixed", "129", "--range", "1", "2"],
         "--n"),
        (["boundaries", "--n", "1", "--eps-range", "200", "100", "--out", "x.json"],
         "--eps-range"),
        (["boundaries", "--n", "1", "--eps-range", "100", "200", "--out", "x.json",
          "--samples", "0"], "--samples"),
        (["boundaries", "--n", "1", "2", "--eps-range", "100", "200", "--out", "x.json"],
         "--out"),
        (["region", "--file", "x.json", "--n", "1", "--eps", "-1", "--ups", "130"], "--eps"),
        (["region", "--file", "x.json", "--n", "1", "--eps", "170", "--ups", "nan"], "--ups"),
        (["basins", "--eps", "182", "--ups", "129.42", "--grid", "1", "4"], "--grid"),
        (["basins", "--eps", "182", "--ups", "129.42", "--speed-range", "2", "1"],
         "--speed-range"),
        (["basins", "--eps", "182", "--ups", "129.42", "--max-step", "nan"], "--max-step"),
        (["basins", "--eps", "182", "--ups", "129.42", "--workers", "0"], "--workers"),
    ],
)
def test_bad_arguments_name_the_flag(args: list[str], flag: str) -> None:
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    assert f"argument {flag}:" in result.stderr
    assert "Traceback" not in result.stderr
    assert result.stdout == ""


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--eps", "-5", "--ups", "100"], "must be >= 0"),
        (["--eps", "nan", "--ups", "100"], "finite"),
        (["--ups", "100"], "exactly one of --eps and --wob-n"),
        (["--eps", "100", "--ups", "200", "--initial", "sticking"], "no sticking equilibrium"),
        (["--n", "0", "--eps", "100", "--ups", "100"], "argument --n: must be >= 1"),
    ],
)
def test_bad_arguments_give_clear_errors(args: list[str], message: str) -> None:
    result = run_cli("simulate", "--t-end", "1", *args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_simulate_refuses_a_window_that_does_not_fit_in_memory() -> None:
    result = run_cli("simulate", *FIG3, "--t-end", "1e7", "--window", "1e6")
    assert result.returncode == 2
    assert "argument --window:" in result.stderr
    assert "1e+08 samples" in result.stderr and "GiB" in result.stderr


@pytest.mark.parametrize(
    ("content", "message"),
    [(None, "no such file"), ("{not json", "not valid JSON"), ('{"format": "x"}', "not a")],
    ids=["missing", "corrupt", "foreign"],
)
def test_unreadable_boundary_file_is_a_clear_error(
    tmp_path: Path, content: str | None, message: str
) -> None:
    path = tmp_path / "boundaries.json"
    if content is not None:
        path.write_text(content)
    result = run_cli("region", "--file", str(path), "--n", "1", "--eps", "170", "--ups", "130")
    assert result.returncode == 2
    assert f"boundary file {path}: {message}" in result.stderr
    assert "Traceback" not in result.stderr


def test_unwritable_output_is_a_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = run_cli(
        "equilibria", "--vary", "eps", "--fixed", "129.42", "--range", "150", "200",
        "--json", str(blocker / "out.json"),
    )
    assert result.returncode == 2
    assert str(blocker) in result.stderr
    assert "Traceback" not in result.stderr


def test_closed_standard_output_is_a_clear_error() -> None:
    """As with ``| head`` that has exited: a one-line message and exit code 1."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        result = subprocess.run(
            [SCRIPT, "equilibria", "--vary", "eps", "--fixed", "129.42", "--range", "150",
             "200", "--json", "-"],
            stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=HANG_GUARD,
            check=False,
        )
    finally:
        os.close(write_end)
    assert result.returncode == 1
    assert "standard output was closed" in result.stderr
    assert "Traceback" not in result.stderr
    assert "Exception ignored" not in result.stderr


@pytest.mark.timeout(4 * HANG_GUARD)
def test_ctrl_c_stops_a_long_simulation() -> None:
    """SIGINT once the run has started: exit 130, one line, no traceback."""
    process = subprocess.Popen(
        _with_default_sigint([SCRIPT, "simulate", *FIG3, "--t-end", "1e7", "--json", "-"]),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert process.stderr is not None
        for line in process.stderr:
            if "started" in line:
                break
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=HANG_GUARD)
    finally:
        process.kill()
    assert process.returncode == 130
    lines = err.strip().splitlines()
    assert lines[-1] == "drillstring-twin simulate: interrupted"
    assert all(line.startswith("simulate: ") for line in lines[:-1])  # progress, if any
    assert "Traceback" not in err
    assert out == ""


def _fig3_run(t_end: float, limits: RunLimits) -> LongRun:
    """The Fig. 3 run to ``t_end`` in bounded memory, with a regime window of 2."""
    system = DrillString(ModelParameters(n_pipes=1))
    point = OperatingPoint(ups=129.42, eps=174.72)
    start = initial_state(system, point, "rest")
    return run_bounded(
        system, start, point, t_end, 2.0, output_interval=0.05, keep_record=True, limits=limits
    )


def test_bounded_run_matches_the_whole_run() -> None:
    """Regime, period and eq. (9) speed from the kept window equal those of ``simulate``."""
    system = DrillString(ModelParameters(n_pipes=1))
    point = OperatingPoint(ups=129.42, eps=174.72)
    start = initial_state(system, point, "rest")
    limits = RunLimits(piece_intervals=37, record_samples=100, kept_events=5)
    window = 10.0
    run = run_bounded(system, start, point, 40.0, window, keep_record=True, limits=limits)
    whole = simulate(system, start, point, 40.0)
    t_from = whole.t[-1] - window
    kept = run.window
    assert kept.t.size < whole.t.size
    np.testing.assert_array_equal(kept.t[kept.t >= t_from], whole.t[whole.t >= t_from])
    np.testing.assert_array_equal(kept.y[kept.t >= t_from], whole.y[whole.t >= t_from])
    assert kept.mean_bit_speed(t_from) == whole.mean_bit_speed(t_from)
    assert kept.stick_slip_period(t_from) == whole.stick_slip_period(t_from)
    assert classify(kept.bit_speed[kept.t >= t_from], 0.01) == classify(
        whole.bit_speed[whole.t >= t_from], 0.01
    )
    assert run.event_count == len(whole.events)
    assert run.events == whole.events[-5:]
    # the record: every stride-th sample of the whole run, from the first
    assert run.record is not None
    assert run.record.t.size <= 100
    np.testing.assert_array_equal(run.record.t, whole.t[:: run.stride][: run.record.t.size])
    assert run.record.t.size == whole.t[:: run.stride].size


def test_bounded_run_keeps_the_same_memory_whatever_its_length() -> None:
    """Counted samples and events kept, and the tracemalloc peak, do not grow with t_end."""
    limits = RunLimits(piece_intervals=50, record_samples=64, kept_events=16)
    _fig3_run(2.0, limits)  # compile and warm up outside the measurement
    kept, peaks = [], []
    for t_end in (40.0, 400.0):
        tracemalloc.start()
        run = _fig3_run(t_end, limits)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert run.record is not None
        kept.append((run.window.t.size, run.record.t.size, len(run.events)))
        assert run.event_count > 10 * t_end / 40.0
        assert run.events_omitted == run.event_count - limits.kept_events
    window_samples = 2.0 / 0.05 + 1
    for window_size, record_size, event_size in kept:
        assert window_size <= window_samples + limits.piece_intervals
        assert record_size <= limits.record_samples
        assert event_size == limits.kept_events
    # ten times longer, about the same peak (allocator noise, not 10x)
    assert peaks[1] < 1.25 * peaks[0]


def test_window_memory_budget_counts_every_kept_value() -> None:
    system = DrillString(ModelParameters(n_pipes=3))
    assert sample_bytes(system) == 8 * (system.state_size + 2)
    limits = RunLimits(window_bytes=10 * sample_bytes(system) + 1)
    assert limits.window_samples(system) == 10
