"""The ``drillstring-twin`` command line: simulation, equilibria, bifurcation analysis, bags.

Every subcommand keeps the forms documented in the README, since others script them.
This module only dispatches and turns every failure into a one-line message and an exit
code (:data:`cli_args.EXIT_CODES_HELP`): no traceback reaches the user. The subcommands
live in :mod:`.cli_simulate`, :mod:`.cli_controllers`, :mod:`.analysis.cli`,
:mod:`.analysis.cli_regions` and :mod:`.bag_cli`; they are imported inside :func:`main`, so
that Ctrl-C while the model loads is caught as well.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Sequence

from .cli_args import (
    EXIT_BAD_INPUT,
    EXIT_CODES_HELP,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
)

PROGRAM = "drillstring-twin"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from . import bag_cli, cli_controllers, cli_map, cli_simulate
    from .analysis import cli as analysis_cli
    from .analysis import cli_families, cli_regions

    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Digital twin of drill-string torsional stick-slip (Liu et al. 2019).",
        epilog=EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    cli_simulate.register_cli(commands, EXIT_CODES_HELP)  # simulate, equilibria
    cli_controllers.register_cli(commands, EXIT_CODES_HELP)  # controllers
    analysis_cli.register_cli(commands, EXIT_CODES_HELP)  # bifurcation, reproduce
    cli_regions.register_cli(commands, EXIT_CODES_HELP)  # boundaries, region, basins
    cli_families.register_cli(commands, EXIT_CODES_HELP)  # families
    bag_cli.register_cli(commands)  # bag info|plot|repair|replay
    cli_map.register_cli(commands, EXIT_CODES_HELP)  # map
    return parser


def _say(message: str) -> None:
    """One line on standard error, even when standard error is a closed pipe."""
    with contextlib.suppress(OSError):
        print(message, file=sys.stderr, flush=True)


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so that the interpreter's final flush of a
    closed pipe raises nothing more."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _failure(command: str, error: Exception) -> int:
    """The message and exit code for an exception a subcommand raised."""
    from .bags import BagError

    if isinstance(error, BagError):  # a damaged bag, as for the bag subcommands
        _say(f"{command}: error: {error}")
        return EXIT_FAILED
    if isinstance(error, ValueError):  # ParameterError, ArgumentRangeError, BoundaryFileError, ...
        _say(f"{command}: error: {error}")
        return EXIT_BAD_INPUT
    if isinstance(error, OSError):
        name = f": {error.filename}" if error.filename else ""
        _say(f"{command}: error: {error.strerror or error}{name}")
        return EXIT_BAD_INPUT
    if isinstance(error, MemoryError):
        _say(f"{command}: failed: out of memory")
        return EXIT_FAILED
    _say(f"{command}: failed: {type(error).__name__}: {error}")
    return EXIT_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``drillstring-twin`` console script; returns the exit code."""
    command = PROGRAM
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as done:  # --help, or bad arguments (argparse printed why)
            if done.code is None or isinstance(done.code, int):
                return done.code or 0
            return EXIT_BAD_INPUT
        command = f"{PROGRAM} {args.command}"
        return int(args.func(args))
    except KeyboardInterrupt:
        _say(f"{command}: interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        _say(f"{command}: standard output was closed; stopped")
        return EXIT_FAILED
    except Exception as error:  # the one place that keeps tracebacks from users
        return _failure(command, error)


if __name__ == "__main__":
    sys.exit(main())
