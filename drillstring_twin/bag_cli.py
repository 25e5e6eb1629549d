"""The ``drillstring-twin bag`` subcommands: info, plot, repair and replay.

The storage work is in :mod:`drillstring_twin.bags` (no ROS); ``replay`` runs the simulator
node and so lives in :mod:`drillstring_twin.nodes.replay`, imported only when it runs.
This dispatcher sits above both layers, as the rest of the command line does.

Exit codes (each subcommand's ``--help`` lists its own): 0 success, 1 the bag is missing,
damaged or unusable, or nothing could be recovered (the message says why and what to do),
2 bad arguments, 3 ``replay --tolerance`` exceeded, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .bags import BagError
from .cli_args import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    non_negative_float,
    positive_int,
)
from .output import text_stream, write_json

EXIT_BAD_ARGUMENTS = EXIT_BAD_INPUT
EXIT_REPLAY_MISMATCH = 3

_COMMON_CODES = f"""  {EXIT_BAD_ARGUMENTS}    bad arguments
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)"""
INFO_CODES = f"""exit codes:
  {EXIT_OK}    the bag was read (an empty bag too: zero counts)
  {EXIT_FAILED}    the bag is missing, has no or a garbled metadata.yaml, or its MCAP file is
       truncated or corrupt (the message says to run `drillstring-twin bag repair`)
{_COMMON_CODES}"""
PLOT_CODES = f"""exit codes:
  {EXIT_OK}    the figure was written
  {EXIT_FAILED}    the bag cannot be read, lacks joint_states or bit_torque messages, or the
       figure cannot be written
{_COMMON_CODES}"""
REPAIR_CODES = f"""exit codes:
  {EXIT_OK}    the bag reads now: it was fine, its metadata.yaml was rebuilt, or its
       complete chunks were rewritten (the damaged file is kept as *.mcap.damaged,
       or *.mcap.damaged.1, .2, ... if that exists; nothing is overwritten)
  {EXIT_FAILED}    nothing was recovered (an empty or early-cut file: the bag is left as it
       was), or the directory is not a bag or its file is not MCAP
{_COMMON_CODES}"""
REPLAY_CODES = f"""exit codes:
  {EXIT_OK}    replayed (within --tolerance, if given)
  {EXIT_FAILED}    the bag cannot be read or replayed (missing topics, not one continuous run)
{_COMMON_CODES}
  {EXIT_REPLAY_MISMATCH}    the largest joint speed difference exceeds --tolerance"""


BAG_CODES = f"""exit codes (BAG_COMMAND --help tells each command's):
  {EXIT_OK}    success
  {EXIT_FAILED}    the bag is missing, damaged or unusable, or nothing could be recovered
       (the message says why and what to do)
{_COMMON_CODES}
  {EXIT_REPLAY_MISMATCH}    replay --tolerance exceeded"""


def _report(text: str, document: dict[str, Any], json_target: str | None) -> None:
    """Text to stdout, or to stderr when the JSON document goes to stdout (``--json -``)."""
    print(text, file=text_stream(json_target))
    if json_target is not None:
        write_json(document, json_target)


def _guarded(command: str, run: Callable[[argparse.Namespace], int]) -> Callable[..., int]:
    """``run`` with a BagError or an OS error printed as one line and exit code 1."""

    def handler(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except BagError as error:
            print(f"drillstring-twin bag {command}: error: {error}", file=sys.stderr)
        except OSError as error:
            where = f" ({error.filename})" if error.filename else ""
            print(
                f"drillstring-twin bag {command}: error: {error.strerror or error}{where}",
                file=sys.stderr,
            )
        return EXIT_FAILED

    return handler


def _info(args: argparse.Namespace) -> int:
    from .bags.info import bag_info

    info = bag_info(args.bag, verify=not args.no_verify)
    _report(info.describe(), info.as_dict(), args.json)
    return EXIT_OK


def _plot(args: argparse.Namespace) -> int:
    from .bags.plot import plot_bag

    target, level = plot_bag(args.bag, args.png, pipe=args.pipe, namespace=args.namespace)
    text = (
        f"plot: {target} (static friction level mu_sb = {level.mu_sb:g}, "
        f"R_b = {level.bit_radius:g} m from {level.source})"
    )
    document = {
        "bag": str(args.bag),
        "png": str(target),
        "mu_sb": level.mu_sb,
        "bit_radius_m": level.bit_radius,
        "friction_source": level.source,
    }
    _report(text, document, args.json)
    return EXIT_OK


def _repair(args: argparse.Namespace) -> int:
    from .bags.repair import repair_bag

    report = repair_bag(args.bag)
    _report(report.describe(), report.as_dict(), args.json)
    if not report.repaired:
        print(
            f"drillstring-twin bag repair: error: no message could be recovered from "
            f"{report.storage_path} ({report.scan.reason}); nothing was changed",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return EXIT_OK


def _replay(args: argparse.Namespace) -> int:
    from .nodes.replay import replay_bag

    result = replay_bag(args.bag, namespace=args.namespace)
    _report(result.describe(), result.as_dict(), args.json)
    if args.tolerance is not None and not result.max_speed_error <= args.tolerance:
        return EXIT_REPLAY_MISMATCH
    return EXIT_OK


def _add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="also write the result as JSON to FILE; '-' or no FILE: JSON alone on standard "
        "output, the text on standard error",
    )


def _subcommand(
    commands: argparse._SubParsersAction,  # type: ignore[type-arg]
    name: str,
    help_text: str,
    codes: str,
) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = commands.add_parser(
        name,
        help=help_text,
        description=help_text,
        epilog=codes,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("bag", type=Path, help="bag directory")
    return parser


def register_cli(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``bag`` with its ``info``, ``plot``, ``repair`` and ``replay`` subcommands."""
    bag = subparsers.add_parser(
        "bag",
        help="inspect, plot, repair and replay recorded bags (rosbag2, MCAP)",
        epilog=BAG_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = bag.add_subparsers(dest="bag_command", required=True, metavar="BAG_COMMAND")

    info = _subcommand(
        commands, "info", "topics, counts, duration and regimes of a bag", INFO_CODES
    )
    _add_json(info)
    info.add_argument(
        "--no-verify", action="store_true", help="trust the index; do not read every message"
    )
    info.set_defaults(func=_guarded("info", _info))

    plot = _subcommand(
        commands,
        "plot",
        "Fig. 3-style time responses with regime bands, the commands and the advisor's level",
        PLOT_CODES,
    )
    plot.add_argument("--png", type=Path, required=True, metavar="FILE", help="output image")
    plot.add_argument("--pipe", type=positive_int, default=1, help="pipe to show (default 1)")
    plot.add_argument("--namespace", help="namespace of the twin's topics, if several")
    _add_json(plot)
    plot.set_defaults(func=_guarded("plot", _plot))

    repair = _subcommand(
        commands,
        "repair",
        "recover a bag whose recorder was killed; rebuild metadata.yaml",
        REPAIR_CODES,
    )
    _add_json(repair)
    repair.set_defaults(func=_guarded("repair", _repair))

    replay = _subcommand(
        commands,
        "replay",
        "drive a fresh simulator with the recorded commands; compare the states",
        REPLAY_CODES,
    )
    replay.add_argument("--namespace", help="namespace of the twin's topics, if several")
    _add_json(replay)
    replay.add_argument(
        "--tolerance",
        type=non_negative_float,
        metavar="RAD_PER_S",
        help=f"exit with {EXIT_REPLAY_MISMATCH} if the largest speed difference exceeds this",
    )
    replay.set_defaults(func=_guarded("replay", _replay))
