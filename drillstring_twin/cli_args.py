"""Argument value types and exit codes of the ``drillstring-twin`` command, for every subcommand.

Each is an ``argparse`` ``type=``: it converts the text or raises
``argparse.ArgumentTypeError``, which argparse reports as
``drillstring-twin COMMAND: error: argument --FLAG: ...`` with exit code 2, so every message
names the flag. NaN and infinity are refused everywhere, as the model refuses them.
Checks between two arguments (``--window`` against ``--t-end``, ``A < B`` of a range) use
:func:`check`, which raises an :class:`ArgumentRangeError` naming the flag (exit code 2 as well).

Imports nothing of the package (the analysis layer uses it too) and nothing heavy, so that
the command can catch Ctrl-C while the model loads.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

EXIT_OK = 0
EXIT_FAILED = 1
"""The computation failed or missed its target, or an output could not be written."""
EXIT_BAD_INPUT = 2
"""Bad arguments or input files (the message names the flag or the file)."""
EXIT_INTERRUPTED = 130
"""Ctrl-C (SIGINT); commands that can write what was computed so far do so first."""

EXIT_CODES_HELP = """\
exit codes:
  0    done
  1    failed: the computation failed or missed its target (reproduce: a value off by
       more than 1 %), a damaged bag, an internal error, or standard output closed
       early (| head)
  2    bad arguments or input: the message names the flag or the file
  3    bag replay: the replay differs from the recording by more than --tolerance
  130  interrupted (Ctrl-C); bifurcation, boundaries and basins first write what was
       computed, marked as interrupted

With --json -, standard output carries only the JSON document; summaries, progress and
notes go to standard error."""


class ArgumentRangeError(ValueError):
    """An argument is out of range given the others; the message names the flag."""


def check(condition: bool, flag: str, problem: str) -> None:
    """Raise :class:`ArgumentRangeError` ``"argument FLAG: PROBLEM"`` unless ``condition``."""
    if not condition:
        raise ArgumentRangeError(f"argument {flag}: {problem}")


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """A finite number (no NaN, no infinity)."""
    return _number(text)


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def json_target(text: str) -> str:
    """A JSON output: a file path, or ``-`` for standard output."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a file name or '-' (standard output)")
    return text


def check_increasing(flag: str, pair: Sequence[float]) -> tuple[float, float]:
    """``(A, B)`` of a two-number flag, which must satisfy ``A < B``."""
    low, high = pair
    check(low < high, flag, f"A must be less than B, got {low:g} {high:g}")
    return low, high


def add_sweep_arguments(parser: argparse.ArgumentParser, json_help: str) -> None:
    """``--n``, ``--vary``, ``--fixed``, ``--range`` and ``--json`` of a one-parameter sweep
    (``equilibria``, ``bifurcation``); check the range with :func:`check_sweep`."""
    parser.add_argument("--n", type=positive_int, default=1, help="number of pipes (default 1)")
    parser.add_argument("--vary", choices=("eps", "ups"), required=True)
    parser.add_argument(
        "--fixed", type=positive_float, required=True, help="value of the other command"
    )
    parser.add_argument(
        "--range", type=non_negative_float, nargs=2, metavar=("A", "B"), required=True
    )
    parser.add_argument(
        "--json", type=json_target, metavar="FILE", help=f"{json_help} ('-': stdout)"
    )


def check_sweep(bounds: Sequence[float]) -> tuple[float, float]:
    """The ``--range A B`` of a sweep: two different numbers (either order)."""
    low, high = bounds
    check(low != high, "--range", f"A and B must differ, got {low:g} {high:g}")
    return low, high
