"""The coverage measurement of ./test.sh counts the processes that tests start.

These tests check the set-up in .coveragerc (``patch = subprocess``, data written at a
normal exit, also after SIGINT/SIGTERM reach an rclpy node), by reading the data file
that one child process wrote. They need a run under coverage (./test.sh, or pytest --cov)
and are skipped otherwise.
"""

from __future__ import annotations

import inspect
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import coverage
import pytest

import drillstring_twin
from drillstring_twin.model import regime
from drillstring_twin.nodes import runtime


def _data_files() -> set[Path]:
    """The data files of this run so far (parallel mode: ``<data file>.<suffix>``)."""
    current = coverage.Coverage.current()
    if current is None:
        pytest.skip("not running under coverage (run ./test.sh or pytest --cov)")
    data_file = Path(current.config.data_file).resolve()
    return set(data_file.parent.glob(f"{data_file.name}.*"))


def _lines_run_in_child(before: set[Path], source_file: str) -> set[int]:
    """Lines of ``source_file`` in the data files written since ``before`` was taken (the
    tests run one at a time, so these come from the child the test started)."""
    written = _data_files() - before
    assert written, "the child process wrote no coverage data"
    # the same module under any root (installed copy, source tree), as [paths] maps it
    module = Path(source_file).resolve().relative_to(Path(drillstring_twin.__file__).parents[1])
    lines: set[int] = set()
    for path in written:
        data = coverage.CoverageData(basename=str(path))
        data.read()
        for measured in data.measured_files():
            if Path(measured).as_posix().endswith("/" + module.as_posix()):
                lines |= set(data.lines(measured) or ())
    return lines


def _line_of(function: object, text: str) -> int:
    """Line number (in its file) of the first line of ``function`` that contains ``text``."""
    source, first = inspect.getsourcelines(function)  # type: ignore[arg-type]
    return next(first + k for k, line in enumerate(source) if text in line)


def test_a_child_process_is_measured(tmp_path: Path) -> None:
    """A function run only in a child process shows as covered in the child's data."""
    before = _data_files()
    child = subprocess.Popen(
        [sys.executable, "-c",
         "from drillstring_twin.model import regime\n"
         "print(regime.stick_slip_severity([1.0, 3.0]))"],
        stdout=subprocess.PIPE, text=True, cwd=tmp_path,  # not the source tree: installed copy
    )
    out, _ = child.communicate(timeout=120)
    assert child.returncode == 0
    assert float(out) == pytest.approx(0.5)  # (3 - 1) / (2 * 2)
    run = _lines_run_in_child(before, inspect.getfile(regime))
    function = regime.stick_slip_severity
    ran = {_line_of(function, "spread = "), _line_of(function, "return spread / ")}
    not_ran = _line_of(function, "return 0.0 if mean")  # the zero-spread branch
    assert ran <= run, (sorted(run), ran)
    assert not_ran not in run


_NODE = textwrap.dedent(
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from drillstring_twin.nodes.runtime import spin_until_shutdown

    rclpy.init()
    node = Node("coverage_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    ready = node.create_timer(0.01, lambda: (print("ready", flush=True), ready.cancel()))
    spin_until_shutdown(executor, node)
    # package code that runs only after the signal: its lines must be in the data
    from drillstring_twin.model.regime import stick_slip_severity
    print("stopped", stick_slip_severity([1.0, 3.0]), flush=True)
    """
)


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_node_stopped_by_a_signal_writes_its_data(
    ros_domain_id: int, stop: signal.Signals, tmp_path: Path
) -> None:
    """rclpy turns SIGINT/SIGTERM into a normal return from spin: the node's shutdown path
    runs and coverage writes its data at exit."""
    before = _data_files()
    child = subprocess.Popen(
        [sys.executable, "-c", _NODE], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=tmp_path,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        child.send_signal(stop)
        out, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == 0, err
    assert out.split() == ["stopped", "0.5"]
    spun = _lines_run_in_child(before, inspect.getfile(runtime))
    assert _line_of(runtime.spin_until_shutdown, "executor.spin()") in spun
    # spin ends by an exception or by returning once rclpy has shut the context down;
    # either way the child went on, and what it ran after the signal was recorded
    after = _lines_run_in_child(before, inspect.getfile(regime))
    assert _line_of(regime.stick_slip_severity, "return spread / ") in after, sorted(after)
