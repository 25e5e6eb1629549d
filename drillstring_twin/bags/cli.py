"""The ``drillstring-twin bag`` subcommands: info, plot, repair and replay.

Exit codes: 0 success, 1 the bag is damaged or unusable (the message says what to do),
2 bad arguments (argparse), 3 replay differs from the recording by more than --tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from .metadata import BagError

EXIT_BAG_ERROR = 1
EXIT_REPLAY_MISMATCH = 3


def _guarded(command: str, run: Callable[[argparse.Namespace], int]) -> Callable[..., int]:
    """``run`` with a BagError printed as one line and exit code 1."""

    def handler(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except BagError as error:
            print(f"drillstring-twin bag {command}: error: {error}", file=sys.stderr)
            return EXIT_BAG_ERROR

    return handler


def _info(args: argparse.Namespace) -> int:
    from .info import bag_info

    info = bag_info(args.bag, verify=not args.no_verify)
    if args.json:
        print(json.dumps(info.as_dict(), indent=2))
    else:
        print(info.describe())
    return 0


def _plot(args: argparse.Namespace) -> int:
    from .plot import plot_bag

    target, level = plot_bag(args.bag, args.png, pipe=args.pipe, namespace=args.namespace)
    print(
        f"plot: {target} (static friction level mu_sb = {level.mu_sb:g}, "
        f"R_b = {level.bit_radius:g} m from {level.source})"
    )
    return 0


def _repair(args: argparse.Namespace) -> int:
    from .repair import repair_bag

    print(repair_bag(args.bag).describe())
    return 0


def _replay(args: argparse.Namespace) -> int:
    from .replay import replay_bag

    result = replay_bag(args.bag, namespace=args.namespace)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        print(result.describe())
    if args.tolerance is not None and result.max_speed_error > args.tolerance:
        return EXIT_REPLAY_MISMATCH
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0.0:  # also rejects NaN
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def register_cli(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``bag`` with its ``info``, ``plot``, ``repair`` and ``replay`` subcommands."""
    bag = subparsers.add_parser(
        "bag", help="inspect, plot, repair and replay recorded bags (rosbag2, MCAP)"
    )
    commands = bag.add_subparsers(dest="bag_command", required=True, metavar="BAG_COMMAND")

    info = commands.add_parser("info", help="topics, counts, duration and regimes of a bag")
    info.add_argument("bag", type=Path, help="bag directory")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.add_argument(
        "--no-verify", action="store_true", help="trust the index; do not read every message"
    )
    info.set_defaults(func=_guarded("info", _info))

    plot = commands.add_parser("plot", help="Fig. 3-style time responses with regime bands")
    plot.add_argument("bag", type=Path, help="bag directory")
    plot.add_argument("--png", type=Path, required=True, metavar="FILE", help="output image")
    plot.add_argument("--pipe", type=_positive_int, default=1, help="pipe to show (default 1)")
    plot.add_argument("--namespace", help="namespace of the twin's topics, if several")
    plot.set_defaults(func=_guarded("plot", _plot))

    repair = commands.add_parser(
        "repair", help="recover a bag whose recorder was killed; rebuild metadata.yaml"
    )
    repair.add_argument("bag", type=Path, help="bag directory")
    repair.set_defaults(func=_guarded("repair", _repair))

    replay = commands.add_parser(
        "replay", help="drive a fresh simulator with the recorded commands; compare the states"
    )
    replay.add_argument("bag", type=Path, help="bag directory")
    replay.add_argument("--namespace", help="namespace of the twin's topics, if several")
    replay.add_argument("--json", action="store_true", help="print JSON instead of text")
    replay.add_argument(
        "--tolerance",
        type=_non_negative_float,
        metavar="RAD_PER_S",
        help=f"exit with {EXIT_REPLAY_MISMATCH} if the largest speed difference exceeds this",
    )
    replay.set_defaults(func=_guarded("replay", _replay))

