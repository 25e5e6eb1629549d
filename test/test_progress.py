"""Progress of the long commands: the analyses' callbacks, the bar and the plain lines.

The analyses report ``(done, total, note)`` in the caller's process (also when the work
runs on other processes); the command line shows a tqdm bar on a terminal, whole lines
elsewhere, and keeps standard output for the JSON. Every timing rule is checked with a
fake clock: nothing here depends on how fast the machine is.
"""

from __future__ import annotations

import fcntl
import io
import itertools
import json
import os
import pty
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from drillstring_twin.analysis.basins import BasinSettings, compute_basins, default_slice
from drillstring_twin.analysis.bifurcation import DIAGRAM_STAGES, bifurcation_diagram
from drillstring_twin.analysis.boundaries import BoundaryOptions, compute_boundaries
from drillstring_twin.analysis.parallel import Executor
from drillstring_twin.analysis.progress import Stages, part_of
from drillstring_twin.cli import main as cli_main
from drillstring_twin.model import DrillString, ModelParameters, OperatingPoint
from drillstring_twin.progress_bar import LINE_INTERVAL, ProgressDisplay

N1 = ModelParameters(n_pipes=1)
FIG3 = OperatingPoint(ups=129.42, eps=174.72)
BASINS = ["basins", "--eps", "182", "--ups", "129.42", "--grid", "4", "2", "--chunk", "2",
          "--transient", "10", "--window", "5"]
HANG_GUARD = 120  # seconds; only so that a hanging command fails instead of blocking

Call = tuple[int, int, str]


class Recorder:
    """A progress callback that keeps every call."""

    def __init__(self) -> None:
        self.calls: list[Call] = []

    def __call__(self, done: int, total: int, note: str) -> None:
        self.calls.append((done, total, note))

    def assert_counts_up_to_the_end(self, total: int) -> None:
        done = [call[0] for call in self.calls]
        assert {call[1] for call in self.calls} == {total}
        assert done[0] == 0 and done[-1] == total
        assert all(a <= b for a, b in itertools.pairwise(done)), done


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class FakeTerminal(io.StringIO):
    """A text stream that says it is a terminal (and has no size, like a bare pty)."""

    def isatty(self) -> bool:
        return True


# ---------------------------------------------------------------------------------------
# The analyses' callbacks
# ---------------------------------------------------------------------------------------
def test_basins_count_their_cells_from_zero_to_the_grid() -> None:
    grid = default_slice(DrillString(N1), FIG3, (3, 2))
    progress = Recorder()
    settings = BasinSettings(transient=10.0, window=5.0, chunk_size=2)
    compute_basins(N1, FIG3, grid, settings, Executor(local="inline"), progress)
    progress.assert_counts_up_to_the_end(6)
    assert [call[0] for call in progress.calls] == [0, 2, 4, 6]


def test_boundaries_on_two_processes_are_counted_in_this_process() -> None:
    options = BoundaryOptions(stick_slip_samples=2, samples_per_task=1)
    progress = Recorder()
    compute_boundaries(N1, (170.0, 180.0), options, Executor(workers=2), progress)
    progress.assert_counts_up_to_the_end(2)
    assert "2 local processes" in progress.calls[0][2]
    assert {call[2].split(":")[0] for call in progress.calls[1:]} == {
        "n = 1, eps = 170", "n = 1, eps = 180"
    }


def test_a_diagram_counts_its_stages_with_the_continuation_as_notes() -> None:
    progress = Recorder()
    bifurcation_diagram(DrillString(N1), "eps", 129.42, (150.0, 195.0), progress=progress)
    progress.assert_counts_up_to_the_end(DIAGRAM_STAGES)
    assert any("step" in note for _, _, note in progress.calls)  # continuation steps


def test_parts_and_stages_add_up() -> None:
    progress = Recorder()
    for part in range(2):
        stages = Stages(part_of(progress, part, 2, f"Fig. {part}"), 3)
        stages.note("working")
        stages.finish("first")
        stages.finish("rest", through=3)
    assert progress.calls[:4] == [
        (0, 6, "Fig. 0"), (0, 6, "Fig. 0: working"), (1, 6, "Fig. 0: first"),
        (3, 6, "Fig. 0: rest"),
    ]
    assert progress.calls[-1] == (6, 6, "Fig. 1: rest")


# ---------------------------------------------------------------------------------------
# The display: lines when not on a terminal, a bar on one
# ---------------------------------------------------------------------------------------
def test_lines_come_every_ten_percent_and_the_last_always() -> None:
    stream, clock = io.StringIO(), FakeClock()
    with ProgressDisplay("boundaries", "samples", stream=stream, clock=clock) as display:
        for done in range(0, 101):
            clock.now += 0.01
            display(done, 100, f"sample {done}")
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert [line.split()[1] for line in lines] == [f"{k}/100" for k in range(0, 101, 10)]
    assert lines[3] == "boundaries: 30/100 samples (30 %), 0 s, 00:00 left; sample 30"
    assert lines[-1] == "boundaries: 100/100 samples (100 %), 1 s; sample 100"


def test_lines_come_every_few_seconds_between_steps() -> None:
    stream, clock = io.StringIO(), FakeClock()
    display = ProgressDisplay("bifurcation", "stages", estimate=False, stream=stream, clock=clock)
    display(0, 3, "")
    for step in range(8):  # notes while the stage does not change
        clock.now += LINE_INTERVAL / 2
        display(0, 3, f"torsional: step {step}")
    clock.now += 1.0
    display(1, 3, "torsional oscillations")  # stages differ in size: no time left shown
    lines = stream.getvalue().splitlines()
    assert lines == [
        "bifurcation: 0/3 stages (0 %), 0 s",
        "bifurcation: 0/3 stages (0 %), 5 s; torsional: step 1",
        "bifurcation: 0/3 stages (0 %), 10 s; torsional: step 3",
        "bifurcation: 0/3 stages (0 %), 15 s; torsional: step 5",
        "bifurcation: 0/3 stages (0 %), 20 s; torsional: step 7",
        "bifurcation: 1/3 stages (33 %), 21 s; torsional oscillations",
    ]


def test_an_interrupted_run_says_where_it_stopped() -> None:
    stream, clock = io.StringIO(), FakeClock()
    display = ProgressDisplay("basins", "cells", stream=stream, clock=clock)
    with pytest.raises(KeyboardInterrupt), display:
        display(0, 1000, "")
        clock.now += 1.0
        display(7, 1000, "chunk 1")
        raise KeyboardInterrupt
    assert stream.getvalue().splitlines()[-1].startswith("basins: 7/1000 cells (1 %), 1 s")


def test_a_terminal_gets_a_tqdm_bar() -> None:
    stream = FakeTerminal()
    with ProgressDisplay("reproduce", "stages", stream=stream) as display:
        for done in range(4):
            display(done, 3, "Fig. 4: equilibria")
            if done == 1:
                with display.paused():  # a table printed above the bar
                    stream.write("Fig. 4 table\n")
    text = stream.getvalue()
    assert "\rFig. 4 table\n\rreproduce:" in text  # the bar cleared, then drawn again
    assert "\r" in text and text.endswith("\n")
    last = text.rstrip("\n").split("\r")[-1]
    assert last.startswith("reproduce: 100%|")
    assert "3/3 stages" in last and "Fig. 4: equilibria" in last
    assert len(last) <= 80  # the fallback width of a terminal that tells none


def test_the_bar_shows_a_new_note_at_most_twice_a_second() -> None:
    stream, clock = FakeTerminal(), FakeClock()
    display = ProgressDisplay("bifurcation", "stages", stream=stream, clock=clock)
    display(0, 3, "")
    clock.now += 0.1
    display(0, 3, "torsional: step 1")
    assert "step 1" not in stream.getvalue()
    clock.now += 1.0
    display(0, 3, "torsional: step 2 and a note too long to show all of it")
    last = stream.getvalue().split("\r")[-1]
    assert "torsional: step 2 and a...]" in last and "0/3 stages" in last  # a third of 80
    assert len(last.split("|")[1]) >= 10  # the note leaves the bar its room
    display.close()


def test_quiet_shows_nothing_and_silence_shows_nothing() -> None:
    quiet, unused = FakeTerminal(), io.StringIO()
    with ProgressDisplay("basins", "cells", enabled=False, stream=quiet) as display:
        display(0, 4, "")
        display(4, 4, "")
    with ProgressDisplay("boundaries", "samples", stream=unused):
        pass  # --closed-form-only: nothing is counted
    assert quiet.getvalue() == "" and unused.getvalue() == ""


# ---------------------------------------------------------------------------------------
# The commands
# ---------------------------------------------------------------------------------------
def _command(repo_root: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "drillstring_twin.cli", *args]


def _environment(repo_root: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(repo_root)}  # this tree's package


def test_basins_off_a_terminal_write_lines_and_pure_json(repo_root: Path) -> None:
    result = subprocess.run(
        _command(repo_root, *BASINS, "--json", "-"), capture_output=True, text=True,
        env=_environment(repo_root), timeout=HANG_GUARD, check=False,
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["computed_cells"] == 8
    progress = [line for line in result.stderr.splitlines() if line.startswith("basins: ")]
    assert progress[0].startswith("basins: 0/8 cells (0 %)")
    assert progress[-1].startswith("basins: 8/8 cells (100 %)")
    assert "\r" not in result.stderr


def test_basins_on_a_terminal_draw_the_bar_on_standard_error(repo_root: Path) -> None:
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    with subprocess.Popen(
        _command(repo_root, *BASINS, "--json", "-"), stdout=subprocess.PIPE, stderr=follower,
        env=_environment(repo_root),
    ) as process:
        os.close(follower)
        assert process.stdout is not None
        stdout = process.stdout.read()
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the command closed the terminal's other end
                break
            if not chunk:
                break
            chunks.append(chunk)
        assert process.wait(timeout=HANG_GUARD) == 0
    os.close(leader)
    terminal = b"".join(chunks).decode()
    assert json.loads(stdout)["computed_cells"] == 8
    assert "basins: 100%|" in terminal and "8/8 cells" in terminal
    assert "\r" in terminal  # redrawn in place


def test_boundaries_and_bifurcation_name_themselves(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code = cli_main(["boundaries", "--n", "1", "--eps-range", "170", "180", "--samples", "2",
                     "--workers", "1", "--out", str(tmp_path / "b.json")])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "boundaries: 2/2 samples (100 %)" in captured.err
    assert "boundaries:" not in captured.out

    code = cli_main(["bifurcation", "--vary", "eps", "--fixed", "129.42", "--range", "150",
                     "195", "--json", "-"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "branches" in json.loads(captured.out)
    assert f"bifurcation: {DIAGRAM_STAGES}/{DIAGRAM_STAGES} stages (100 %)" in captured.err

    code = cli_main(["bifurcation", "--vary", "eps", "--fixed", "129.42", "--range", "150",
                     "195", "--quiet"])
    captured = capsys.readouterr()
    assert code == 0 and "bifurcation:" not in captured.err


def test_reproduce_counts_the_stages_of_its_diagrams(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli_main(["reproduce", "--figures", "4"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "Fig. 4: n = 1" in captured.out and "reproduce:" not in captured.out
    lines = [line for line in captured.err.splitlines() if line.startswith("reproduce: ")]
    assert lines[-1].startswith(f"reproduce: {DIAGRAM_STAGES}/{DIAGRAM_STAGES} stages (100 %)")
    assert lines[-1].endswith("Fig. 4: stick-slip cycles")
