"""Subcommand ``controllers`` of the ``drillstring-twin`` command: the stick-slip map.

Compares the top drive's controllers on one rig over a sweep of speed setpoints and weights
on bit (:mod:`.analysis.controllers`): each run from rest, judged over its final window.
Prints a table of SSI per controller and setpoint, writes the rows as JSON and plots SSI
against the setpoint, one line per controller and one panel per WOB.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from .analysis.controllers import (
    DEFAULT_DURATION_S,
    DEFAULT_WINDOW_FRACTION,
    ControllerRow,
    SweepSettings,
    compare_controllers,
    rad_s,
    rpm,
    sweep_runs,
)
from .analysis.parallel import Executor
from .cli_args import (
    EXIT_OK,
    check,
    check_increasing,
    json_target,
    non_negative_float,
    positive_float,
    positive_int,
)
from .cli_simulate import rig_argument
from .model import CONTROLLERS, ControllerName, Regime, Rig
from .output import ProgressLines, text_stream, write_json

DEFAULT_SPEEDS_RPM = (30.0, 150.0, 9)
DEFAULT_WOB_N = 50e3
REGIME_MARKS = {
    Regime.STICK_SLIP: "*",
    Regime.TRANSIENT: "~",
    Regime.BIT_STICKING: "!",
    Regime.CONSTANT_ROTATION: "",
}
"""The mark after an SSI in the table: stick-slip, transient, bit sticking, rotation."""


def _speeds_rad_s(values: list[float]) -> list[float]:
    """``--speeds-rpm A B K``: K setpoints from A to B rpm, evenly spaced, in rad/s."""
    low, high, count = values
    check(low > 0.0, "--speeds-rpm", f"A must be > 0 (SSI needs a moving bit), got {low:g}")
    check_increasing("--speeds-rpm", (low, high))
    check(
        count == int(count) and count >= 2, "--speeds-rpm",
        f"K must be a whole number >= 2, got {count:g}",
    )
    return [rad_s(float(speed)) for speed in np.linspace(low, high, int(count))]


def _settings(args: argparse.Namespace) -> SweepSettings:
    window = args.window if args.window is not None else args.duration * DEFAULT_WINDOW_FRACTION
    check(
        window <= args.duration, "--window",
        f"must be at most --duration ({args.duration:g} s), got {window:g}",
    )
    return SweepSettings(duration_s=args.duration, window_s=window)


def _ssi_text(row: ControllerRow) -> str:
    ssi = "nan" if not math.isfinite(row.ssi) else f"{row.ssi:.3f}"
    return ssi + REGIME_MARKS[row.regime]


def print_table(rows: list[ControllerRow], rig: Rig, settings: SweepSettings, out: Any) -> None:
    """SSI per controller (rows) and setpoint (columns), one table per WOB."""
    print(
        f"rig {rig.name}: SSI of the bit speed over the last {settings.window_s:g} s of "
        f"{settings.duration_s:g} s from rest (* stick-slip, ~ transient, ! bit sticking, "
        "else constant rotation)",
        file=out,
    )
    speeds = list(dict.fromkeys(row.speed_rad_s for row in rows))
    for wob in dict.fromkeys(row.wob_n for row in rows):
        print(f"\nWOB {wob / 1e3:g} kN", file=out)
        header = "".join(f"{rpm(speed):>9.4g}" for speed in speeds)
        print(f"{'setpoint [rpm]':<15}{header}", file=out)
        for controller in dict.fromkeys(row.controller for row in rows):
            cells = {r.speed_rad_s: _ssi_text(r) for r in rows if r.wob_n == wob
                     and r.controller == controller}
            line = "".join(f"{cells.get(speed, '-'):>9}" for speed in speeds)
            print(f"{controller:<15}{line}", file=out)


def _plot(path: str, rows: list[ControllerRow], rig: Rig) -> None:
    from .plots import MapCurve, stick_slip_map

    panels: list[tuple[str, dict[str, MapCurve]]] = []
    for wob in dict.fromkeys(row.wob_n for row in rows):
        curves: dict[str, MapCurve] = {}
        for controller in dict.fromkeys(row.controller for row in rows):
            mine = [r for r in rows if r.wob_n == wob and r.controller == controller]
            curves[controller] = (
                [rpm(r.speed_rad_s) for r in mine],
                [r.ssi for r in mine],
                [r.regime == Regime.STICK_SLIP for r in mine],
            )
        panels.append((f"{rig.name}, WOB {wob / 1e3:g} kN", curves))
    stick_slip_map(path, panels, speed_label="speed setpoint [rpm]")


def _run_controllers(args: argparse.Namespace) -> int:
    speeds = _speeds_rad_s(args.speeds_rpm)
    settings = _settings(args)
    wobs = list(dict.fromkeys(args.wob_n or [DEFAULT_WOB_N]))
    controllers: list[ControllerName] = list(dict.fromkeys(args.controllers or CONTROLLERS))
    runs = sweep_runs(controllers, speeds, wobs)
    executor = Executor(local="inline") if args.workers == 1 else Executor(workers=args.workers)
    where = "one after the other" if args.workers == 1 else f"in {args.workers} processes"
    progress = ProgressLines(not args.quiet, prefix="controllers: ", interval=2.0)
    progress(
        f"{len(runs)} runs of {settings.duration_s:g} s from rest on {args.rig.name}, {where}",
        force=True,
    )

    def report(done: int, total: int, row: ControllerRow) -> None:
        progress.counted(
            done, total,
            f"{row.controller} at {rpm(row.speed_rad_s):.4g} rpm, {row.wob_n / 1e3:g} kN: "
            f"{row.regime.value}, SSI {row.ssi:.3f}",
        )

    rows = compare_controllers(args.rig, runs, settings, executor, report)
    out = text_stream(args.json)
    print_table(rows, args.rig, settings, out)
    if args.json:
        write_json(
            {
                "rig": args.rig.name,
                "duration_s": settings.duration_s,
                "window_s": settings.window_s,
                "output_interval_s": settings.output_interval_s,
                "rows": [row.as_json() for row in rows],
            },
            args.json,
        )
    if args.plot:
        _plot(args.plot, rows, args.rig)
        print(f"\nplot: {args.plot}", file=out)
    return EXIT_OK


def register_cli(subparsers: Any, epilog: str) -> None:
    """Add ``controllers`` to the ``drillstring-twin`` parser."""
    parser = subparsers.add_parser(
        "controllers",
        help="compare the top drive's controllers: the stick-slip map of a rig",
        description="Simulate each controller from rest at each speed setpoint and WOB on\n"
        "the rig and judge the final window: regime, SSI = (max - min) / (2 mean) of the\n"
        "bit speed, mean bit speed and peak motor torque. The table marks stick-slip *.",
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--rig", type=rig_argument, required=True, metavar="FILE|NAME",
        help="a rig file, or a shipped rig by name (land_3000m, paper)",
    )
    parser.add_argument(
        "--speeds-rpm", type=non_negative_float, nargs=3, metavar=("A", "B", "K"),
        default=list(DEFAULT_SPEEDS_RPM),
        help="K setpoints from A to B rpm, evenly spaced (default 30 150 9)",
    )
    parser.add_argument(
        "--wob-n", type=non_negative_float, nargs="+", action="extend", metavar="W",
        help=f"weights on bit in N (repeatable; default {DEFAULT_WOB_N:g})",
    )
    parser.add_argument(
        "--controllers", choices=CONTROLLERS, nargs="+", metavar="NAME",
        help=f"the controllers to compare (default all: {', '.join(CONTROLLERS)})",
    )
    parser.add_argument(
        "--duration", type=positive_float, default=DEFAULT_DURATION_S, metavar="S",
        help=f"simulated seconds per run (default {DEFAULT_DURATION_S:g})",
    )
    parser.add_argument(
        "--window", type=positive_float, metavar="S",
        help="the final window judged, in s (default a quarter of --duration)",
    )
    parser.add_argument(
        "--workers", type=positive_int, default=1, metavar="N",
        help="local processes for the runs (default 1: one after the other here)",
    )
    parser.add_argument(
        "--json", type=json_target, metavar="FILE", help="write the rows as JSON ('-': stdout)"
    )
    parser.add_argument("--plot", metavar="PNG", help="write the stick-slip map")
    parser.add_argument("--quiet", action="store_true", help="no progress on standard error")
    parser.set_defaults(func=_run_controllers)
