"""Subcommand ``families`` of the ``drillstring-twin`` command: every stable stick-slip
family at an operating point, found by simulation (:mod:`.families`).

``families --n N --eps E --ups U [--starts K] [--window eps|ups --range A B]
[--json FILE|-]`` prints, for each family, its stick phases per period, period, eq. (9)
measure, the starts that reached it and its return error, and where the other starts
went; with ``--window`` also where each family is born and dies along that command
(:mod:`.family_windows`: shot and continued through its segment-sequence changes).
``--json -`` writes only the JSON document to standard output (the summary then goes to
standard error).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ..cli_args import (
    EXIT_OK,
    check,
    check_increasing,
    finite_float,
    json_target,
    non_negative_float,
    positive_float,
    positive_int,
)
from ..model import DrillString, ModelParameters, OperatingPoint
from ..output import text_stream, write_json
from ..progress_bar import ProgressDisplay
from .families import DEFAULT_STARTS, FamilySettings, stick_slip_families
from .family_windows import CurveRow, FamilyWindow, family_curve, family_windows
from .progress import Stages


def _run_families(args: argparse.Namespace) -> int:
    check((args.window is None) == (args.range is None), "--window",
          "give --window and --range together")
    check(args.curves is None or args.window == "ups", "--curves", "needs --window ups")
    if args.curves:
        check_increasing("--curves", args.curves[:2])
        count = args.curves[2]
        check(count >= 2 and count == int(count), "--curves",
              f"K must be an integer >= 2, got {count:g}")
    if args.window:
        held = args.eps if args.window == "eps" else args.ups
        low, high = check_increasing("--range", args.range)
        check(low <= held <= high, "--range", f"must hold --{args.window} {held:g}")
    system = DrillString(ModelParameters(n_pipes=args.n))
    point = OperatingPoint(ups=args.ups, eps=args.eps)
    settings = FamilySettings(
        transient_periods=args.transient_periods, max_stick_phases=args.max_stick_phases
    )
    with ProgressDisplay("families", "starts", enabled=not args.quiet) as progress:
        census = stick_slip_families(system, point, args.starts, settings, progress)
    windows: list[FamilyWindow] = []
    curves: list[list[CurveRow]] = []
    if args.window:
        with ProgressDisplay("families", "families", enabled=not args.quiet) as progress:
            windows = family_windows(system, census, args.window, (low, high), progress)
    if args.curves:
        first, last, count = args.curves
        eps_values = list(np.linspace(first, last, int(count)))
        with ProgressDisplay("families", "families", enabled=not args.quiet) as progress:
            stages = Stages(progress, len(windows))
            for number, found in enumerate(windows, start=1):
                curves.append(family_curve(system, found, eps_values, (low, high)))
                stages.finish(f"family {number} tracked")
    out = text_stream(args.json)
    print(
        f"n = {args.n}, eps = {args.eps:g}, ups = {args.ups:g}: {census.starts} starts, "
        f"{len(census.families)} stick-slip families",
        file=out,
    )
    for index, family in enumerate(census.families, start=1):
        print(
            f"  family {index}: s = {family.stick_phases}, period {family.period:.8g}, "
            f"measure {family.measure:.6g}, {family.starts} starts, "
            f"return error {family.return_error:.2g}",
            file=out,
        )
        if windows:
            print(f"    {_window_text(args.window, windows[index - 1])}", file=out)
        for row in curves[index - 1] if curves else []:
            print(f"    eps {row.eps:9.4g}: {_curve_text(row)}", file=out)
    for label, count in census.counts.items():
        print(f"  {label:<20} {count} starts", file=out)
    for reason in census.reasons:
        print(f"  unclosed: {reason}", file=out)
    if args.json:
        document = census.to_document()
        for entry, found in zip(document["families"], windows, strict=False):
            entry.update(found.to_document())
        for entry, rows in zip(document["families"], curves, strict=False):
            entry["curve"] = [_curve_document(row) for row in rows]
        if args.window:
            document["window_along"] = args.window
        write_json(document, args.json)
    return EXIT_OK


def _curve_text(row: CurveRow) -> str:
    """One row of a family's tracked curve."""
    if row.window is None:
        return "not found"
    low, high = row.window.low, row.window.high
    return f"ups in [{low.value:.6g} ({low.kind}), {high.value:.6g} ({high.kind})]"


def _curve_document(row: CurveRow) -> dict[str, Any]:
    """JSON of one row of a family's tracked curve (null ends where it was not found)."""
    if row.window is None:
        return {"eps": row.eps, "low": None, "high": None}
    return {
        "eps": row.eps,
        "low": {"value": row.window.low.value, "kind": row.window.low.kind},
        "high": {"value": row.window.high.value, "kind": row.window.high.kind},
    }


def _window_text(vary: str, found: FamilyWindow) -> str:
    """One line: the stable window of a family along ``vary``, or why there is none."""
    if found.window is None:
        return f"not continued: {found.error}"
    low, high = found.window.low, found.window.high
    return (
        f"stable for {vary} in [{low.value:.6g} ({low.kind}), {high.value:.6g} ({high.kind})]"
        f", shot period {found.window.period:.8g}"
    )


def register_cli(subparsers: Any, epilog: str = "") -> None:
    """Add ``families`` to the ``drillstring-twin`` parser."""
    parser = subparsers.add_parser(
        "families", help="every stable stick-slip family at a point, by simulation",
        epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--n", type=positive_int, default=1, help="number of pipes (default 1)")
    parser.add_argument("--eps", type=non_negative_float, required=True, help="weight on bit")
    parser.add_argument("--ups", type=finite_float, required=True, help="surface torque")
    parser.add_argument(
        "--starts", type=positive_int, default=DEFAULT_STARTS,
        help=f"starts spread over the basin slice (default {DEFAULT_STARTS})",
    )
    parser.add_argument(
        "--transient-periods", type=positive_float,
        default=FamilySettings().transient_periods,
        help="transient in slowest stick periods T_slow (default 60)",
    )
    parser.add_argument(
        "--max-stick-phases", type=positive_int, default=FamilySettings().max_stick_phases,
        help="most stick phases per period looked for (default 12)",
    )
    parser.add_argument(
        "--window", choices=("eps", "ups"),
        help="also continue every family along this command (the other fixed) to where it "
        "is born and dies within --range",
    )
    parser.add_argument(
        "--range", type=non_negative_float, nargs=2, metavar=("A", "B"),
        help="with --window: the range of the continued command (must hold the point)",
    )
    parser.add_argument(
        "--curves", type=non_negative_float, nargs=3, metavar=("E1", "E2", "K"),
        help="with --window ups: track every family's window at K eps values from E1 to E2 "
        "(its birth and death curves)",
    )
    parser.add_argument(
        "--json", type=json_target, metavar="FILE",
        help="write the census as JSON ('-': standard output, only JSON)",
    )
    parser.add_argument(
        "--quiet", action="store_true",
        help="no progress on standard error (else a bar on a terminal, lines elsewhere)",
    )
    parser.set_defaults(func=_run_families)
