"""Subcommands ``boundaries``, ``region`` and ``basins`` of the ``drillstring-twin`` command.

``register_cli(subparsers)`` adds them to the main parser (``drillstring_twin/cli.py``).

- ``boundaries --n N [N ...] --eps-range A B --out FILE [--plot PNG]``: the Fig. 8 curves,
  one boundary file per pipe count. With several ``--n`` the ``--out`` (and ``--plot``) path
  must contain ``{n}``, replaced by each pipe count.
- ``region --file FILE [FILE ...] --n N --eps E --ups U [--verify] [--json [FILE]]``: region,
  coexisting attractors and margins (nondimensional and SI) at an operating point; files for other
  pipe counts are interpolated. ``--verify`` simulates from one proposed initial condition
  per attractor and prints the attractor each reaches. ``--json`` alone (or ``--json -``)
  prints the report as JSON (the summary then goes to standard error); ``--json FILE``
  writes it there.
- ``basins --n N --eps E --ups U [--grid NX NY] [--plot PNG] [--json FILE|-]``: basins of
  attraction on the slice of :mod:`.basins`.

With ``--drive speed`` the first two work on the closed loop's maps in the (setpoint, WOB)
plane of a rig and controller (:mod:`.cli_speed_regions`).

``boundaries`` and ``basins`` show their progress on standard error (a bar on a terminal,
plain lines elsewhere, nothing with ``--quiet``: :mod:`..progress_bar`). Ctrl-C stops
them, writes what was computed (marked as interrupted) and exits with 130. With
``--json -`` every human line goes to standard error.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..cli_args import (
    EXIT_INTERRUPTED,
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
from ..output import STDOUT, text_stream, write_json
from ..progress_bar import ProgressDisplay
from .basins import (
    BasinSettings,
    BasinSlice,
    compute_basins,
    default_slice,
    plot_basins,
    propose_initial_conditions,
    reached_attractor,
)
from .boundaries import (
    DEFAULT_SEARCH_FRACTIONS,
    DEFAULT_STICK_SLIP_SAMPLES,
    BoundaryOptions,
    compute_boundaries_for_pipes,
    interpolate_boundaries,
    plot_boundaries,
)
from .boundary_file import read_boundaries, write_boundaries
from .boundary_model import Boundaries
from .cli_speed_regions import add_speed_arguments, run_speed_boundaries, run_speed_region
from .families import DEFAULT_STARTS, FamilySettings
from .family_band_compute import (
    DEFAULT_CENSUS_FRACTIONS,
    compute_family_bands,
    default_census_eps,
)
from .family_bands import CensusPlan
from .parallel import Executor
from .progress import ProgressCallback


def _per_pipe_path(template: str, n: int, several: bool, option: str) -> Path:
    check(
        not several or "{n}" in template, option,
        f"with several --n it must contain '{{n}}', got {template!r}",
    )
    return Path(template.replace("{n}", str(n)))


def _executor(args: argparse.Namespace, local: str) -> Executor:
    return Executor(scheduler=args.scheduler, local=local, workers=args.workers)  # type: ignore[arg-type]


def _boundaries_command(args: argparse.Namespace) -> str:
    parts = ["drillstring-twin boundaries --n", *(str(n) for n in args.n)]
    parts += ["--eps-range", f"{args.eps_range[0]:g}", f"{args.eps_range[1]:g}"]
    parts += ["--samples", str(args.samples or DEFAULT_STICK_SLIP_SAMPLES), "--out", args.out]
    if args.closed_form_only:
        parts.append("--closed-form-only")
    if args.search_fractions and tuple(args.search_fractions) != DEFAULT_SEARCH_FRACTIONS:
        parts += ["--search-fractions", *(f"{f:g}" for f in args.search_fractions)]
    if args.plot:
        parts += ["--plot", args.plot]
    if args.families:
        parts += ["--families", "--family-starts", str(args.family_starts)]
        if args.census_eps:
            parts += ["--census-eps", *(f"{e:g}" for e in args.census_eps)]
        if args.census_fractions:
            parts += ["--census-fractions", *(f"{f:g}" for f in args.census_fractions)]
    return " ".join(parts)


def _with_families(
    boundaries: Boundaries, args: argparse.Namespace, progress: ProgressCallback
) -> Boundaries:
    """``boundaries`` with their stick-slip families (``--families``); on Ctrl-C without
    them (the file then says they were not computed) and marked as interrupted."""
    samples = boundaries.stick_slip
    check(samples is not None, "--families", "needs F2 and GR-SL (not --closed-form-only)")
    assert samples is not None
    census_eps = tuple(args.census_eps) if args.census_eps else default_census_eps(samples.eps)
    plan = CensusPlan(
        census_eps, tuple(args.census_fractions or DEFAULT_CENSUS_FRACTIONS),
        args.family_starts, FamilySettings().transient_periods,
    )
    try:
        bands = compute_family_bands(
            boundaries, plan, _executor(args, "processes"), progress, _boundaries_command(args)
        )
    except KeyboardInterrupt:
        provenance = replace(boundaries.provenance, interrupted=True)
        return replace(boundaries, provenance=provenance)
    return replace(boundaries, families=bands)


SPEED_ONLY_FLAGS = (
    ("--rig", "rig"), ("--controller", "controller"), ("--gain", "gain"),
    ("--setpoint-rpm", "setpoint_rpm"), ("--wob-range-n", "wob_range_n"),
    ("--speed-rad-s", "speed_rad_s"), ("--wob-n", "wob_n"),
)


def _torque_flags(args: argparse.Namespace, required: tuple[tuple[str, str], ...]) -> None:
    """With ``--drive torque``: the torque-mode flags given, no speed-mode flag."""
    for flag, name in SPEED_ONLY_FLAGS:
        check(getattr(args, name, None) is None, flag, "only with --drive speed")
    for flag, name in required:
        check(getattr(args, name) is not None, flag, "required with --drive torque")


def _run_boundaries(args: argparse.Namespace) -> int:
    if args.drive == "speed":
        check(not args.families, "--families", "only with --drive torque")
        return run_speed_boundaries(args)
    _torque_flags(args, (("--n", "n"), ("--eps-range", "eps_range")))
    eps_range = check_increasing("--eps-range", args.eps_range)
    fractions = check_increasing(
        "--search-fractions", args.search_fractions or DEFAULT_SEARCH_FRACTIONS
    )
    several = len(set(args.n)) > 1
    outputs = {n: _per_pipe_path(args.out, n, several, "--out") for n in args.n}
    plots = {}
    if args.plot:
        plots = {n: _per_pipe_path(args.plot, n, several, "--plot") for n in args.n}
    for flag, given in (("--census-eps", args.census_eps),
                        ("--census-fractions", args.census_fractions)):
        check(args.families or not given, flag, "only with --families")
    grid = np.linspace(*eps_range, args.samples or DEFAULT_STICK_SLIP_SAMPLES)
    for eps in args.census_eps or ():  # before the F2/GR-SL samples are computed
        check(eps in grid, "--census-eps", f"{eps:g} is not one of the eps samples "
              f"{grid[0]:g}, {grid[1]:g}, ..., {grid[-1]:g}")
    options = BoundaryOptions(
        stick_slip_samples=args.samples or DEFAULT_STICK_SLIP_SAMPLES,
        with_stick_slip=not args.closed_form_only,
        search_fractions=fractions,
    )
    started = time.perf_counter()
    with ProgressDisplay("boundaries", "samples", enabled=not args.quiet) as progress:
        found = compute_boundaries_for_pipes(
            ModelParameters(), args.n, eps_range, options,
            _executor(args, "processes"), progress, _boundaries_command(args),
        )
    if args.families:
        with ProgressDisplay("families", "tasks", enabled=not args.quiet) as progress:
            found = {
                n: _with_families(b, args, progress) if not b.provenance.interrupted else b
                for n, b in found.items()
            }
    interrupted = False
    for n, boundaries in found.items():
        path = write_boundaries(boundaries, outputs[n])
        interrupted |= boundaries.provenance.interrupted
        missing = ", ".join(boundaries.missing_curves) or "none"
        print(
            f"n = {n}: wrote {path} (complete: {boundaries.complete}, missing curves: {missing})"
        )
        if boundaries.families is not None:
            print(f"n = {n}: {len(boundaries.families.bands)} stick-slip families besides "
                  "the period-1 one")
        if n in plots:
            plot_boundaries(boundaries, plots[n], marks=[tuple(m) for m in args.mark])
            print(f"n = {n}: plot {plots[n]}")
    print(f"total time {time.perf_counter() - started:.1f} s")
    return EXIT_INTERRUPTED if interrupted else EXIT_OK


def _margin_rows(boundaries: Any, eps: float, ups: float) -> list[dict[str, Any]]:
    scale = boundaries.si_scale
    rows = []
    for margin in boundaries.margins(eps, ups):
        rows.append(
            {
                "curve": margin.curve,
                "ups_margin": _finite(margin.ups_margin),
                "eps_margin": _finite(margin.eps_margin),
                "torque_margin_nm": _finite(margin.torque_margin_nm(scale)),
                "wob_margin_n": _finite(margin.wob_margin_n(scale)),
            }
        )
    return rows


def _family_rows(boundaries: Boundaries, eps: float, ups: float) -> list[dict[str, Any]] | None:
    """The stable stick-slip families at the point (None: not computed for the file)."""
    families = boundaries.stick_slip_families(eps, ups)
    if families is None:
        return None
    scale = boundaries.si_scale
    return [
        {"index": f.index, "period": _finite(f.period),
         "period_s": _finite(scale.time_to_si(f.period))}
        for f in families
    ]


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _run_region(args: argparse.Namespace) -> int:
    if args.drive == "speed":
        return run_speed_region(args)
    _torque_flags(args, (("--file", "file"), ("--n", "n"), ("--eps", "eps"), ("--ups", "ups")))
    params = ModelParameters(n_pipes=args.n)
    sources = [read_boundaries(path, params, match_pipes=False) for path in args.file]
    boundaries = interpolate_boundaries(sources, args.n)
    region = boundaries.region(args.eps, args.ups)
    report: dict[str, Any] = {
        "n_pipes": args.n,
        "eps": args.eps,
        "ups": args.ups,
        "region": region.name,
        "coexisting_attractors": sorted(region.attractors),
        "stick_slip_families": _family_rows(boundaries, args.eps, args.ups),
        "monostable_rotation_ups": boundaries.monostable_rotation_torque(args.eps),
        "margins": _margin_rows(boundaries, args.eps, args.ups),
        "interpolation": None
        if boundaries.interpolation is None
        else {
            "from_pipes": list(boundaries.interpolation.from_pipes),
            "error_bound_ups": boundaries.interpolation.error_bound_ups,
            "note": boundaries.interpolation.error_bound_note,
        },
    }
    if args.verify:
        system = DrillString(params)
        point = OperatingPoint(ups=args.ups, eps=args.eps)
        proposals = propose_initial_conditions(system, point)
        report["verification"] = {
            label: reached_attractor(system, point, state) for label, state in proposals.items()
        }
    if args.json:
        write_json(report, args.json)
    _print_region(report, boundaries.interpolation, text_stream(args.json))
    return EXIT_OK


def _print_region(report: dict[str, Any], interpolation: Any, out: TextIO) -> None:
    print(
        f"n = {report['n_pipes']}, eps = {report['eps']:g}, ups = {report['ups']:g}: "
        f"{report['region']}",
        file=out,
    )
    print(
        f"  coexisting attractors: {', '.join(report['coexisting_attractors']) or 'none'}",
        file=out,
    )
    families = report["stick_slip_families"]
    if families is None:
        print("  stick-slip families: not computed for this file", file=out)
    elif families:
        listed = ", ".join(
            f"{row['index']} (period {row['period_s']:.4g} s)" if row["period_s"] is not None
            else f"{row['index']} (period unknown)" for row in families
        )
        print(f"  stick-slip families (0: the period-1 one): {listed}", file=out)
    print(f"  monostable rotation above ups = {report['monostable_rotation_ups']:.4f}", file=out)
    print("  margins (operating point minus curve): ups at this eps, eps at this ups", file=out)
    width = max((len(row["curve"]) for row in report["margins"]), default=5)
    for row in report["margins"]:
        cells = [
            "n/a" if row[key] is None else f"{row[key]:+.4f}{unit}"
            for key, unit in (
                ("ups_margin", ""), ("torque_margin_nm", " N m"),
                ("eps_margin", ""), ("wob_margin_n", " N"),
            )
        ]
        print(
            f"    {row['curve']:<{width}} ups {cells[0]:>10} ({cells[1]:>14})  "
            f"eps {cells[2]:>10} ({cells[3]:>14})",
            file=out,
        )
    if interpolation is not None:
        print(
            f"  interpolated from n = {interpolation.from_pipes}, "
            f"error bound {interpolation.error_bound_ups}",
            file=out,
        )
    for label, reached in report.get("verification", {}).items():
        print(f"  proposed start for {label} reaches {reached}", file=out)


def _run_basins(args: argparse.Namespace) -> int:
    params = ModelParameters(n_pipes=args.n)
    system = DrillString(params)
    point = OperatingPoint(ups=args.ups, eps=args.eps)
    check(min(args.grid) >= 2, "--grid", f"NX and NY must be >= 2, got {args.grid}")
    shape = (args.grid[0], args.grid[1])
    grid = default_slice(system, point, shape)
    if args.speed_range or args.twist_range:
        grid = BasinSlice(
            check_increasing("--speed-range", args.speed_range)
            if args.speed_range else grid.speed_range,
            check_increasing("--twist-range", args.twist_range)
            if args.twist_range else grid.twist_range,
            shape,
        )
    settings = BasinSettings(
        transient=args.transient, window=args.window, max_step=args.max_step,
        chunk_size=args.chunk,
    )
    with ProgressDisplay("basins", "cells", enabled=not args.quiet) as progress:
        result = compute_basins(params, point, grid, settings, _executor(args, "inline"), progress)
    out = text_stream(args.json)
    for label, fraction in result.fractions().items():
        print(f"{label:<18} {100.0 * fraction:6.2f} %", file=out)
    print(
        f"{result.computed_cells} cells in {result.seconds:.1f} s "
        f"({result.throughput():.0f} trajectory time units per second, {result.executor})",
        file=out,
    )
    if args.json:
        write_json(result.to_document(), args.json, indent=None)
    if args.plot:
        print(f"plot: {plot_basins(result, args.plot)}", file=out)
    return EXIT_INTERRUPTED if result.interrupted else EXIT_OK


def _add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers`` and ``--quiet`` of the long commands."""
    parser.add_argument(
        "--quiet", action="store_true",
        help="no progress on standard error (else a bar on a terminal, lines elsewhere)",
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="run on this Dask distributed scheduler (e.g. tcp://127.0.0.1:8786)",
    )
    parser.add_argument(
        "--workers", type=positive_int, help="local worker processes (default: all cores)"
    )


def register_cli(subparsers: Any, epilog: str = "") -> None:
    """Add ``boundaries``, ``region`` and ``basins`` to the ``drillstring-twin`` parser."""
    formatter = argparse.RawDescriptionHelpFormatter
    bound = subparsers.add_parser(
        "boundaries", help="Fig. 8 curves H, F1, BEB, F2, GR-SL in the (eps, ups) plane",
        epilog=epilog, formatter_class=formatter,
    )
    bound.add_argument("--n", type=positive_int, nargs="+", help="pipe counts")
    bound.add_argument("--eps-range", type=non_negative_float, nargs=2, metavar=("A", "B"),
                       help="--drive torque: the eps range (required)")
    bound.add_argument(
        "--out", required=True, metavar="FILE",
        help="boundary file (JSON); with several --n it must contain {n} (with several "
        "--controller, {controller})",
    )
    bound.add_argument(
        "--plot", metavar="PNG", help="Fig. 8 with the regions shaded ({n} as for --out)"
    )
    bound.add_argument(
        "--samples", type=positive_int,
        help=f"eps samples of F2 and GR-SL (default {DEFAULT_STICK_SLIP_SAMPLES}); with "
        "--drive speed, setpoint samples (default: the shipped map's)",
    )
    bound.add_argument(
        "--search-fractions", type=positive_float, nargs=2, metavar=("A", "B"),
        help="search F2/GR-SL for ups in [A, B] x mu_sb eps (default 0.6 1.2)",
    )
    bound.add_argument(
        "--closed-form-only", action="store_true",
        help="only H, F1 and BEB (the file lists F2 and GR-SL as missing)",
    )
    bound.add_argument(
        "--mark", type=finite_float, nargs=2, action="append", default=[],
        metavar=("EPS", "UPS"),
        help="mark a test point on the plot (repeatable)",
    )
    bound.add_argument(
        "--families", action="store_true",
        help="also find every stable stick-slip family by simulation at census points and "
        "record the band where each is stable (minutes to an hour per pipe count)",
    )
    bound.add_argument("--family-starts", type=positive_int, default=DEFAULT_STARTS,
                       help=f"starts per census point (default {DEFAULT_STARTS})")
    bound.add_argument(
        "--census-eps", type=non_negative_float, nargs="+", metavar="EPS",
        help="eps of the census points, among the F2/GR-SL samples (default every 5th)",
    )
    bound.add_argument(
        "--census-fractions", type=finite_float, nargs="+", metavar="F",
        help="ups of the census points as fractions of the period-1 window (default "
        + " ".join(f"{f:g}" for f in DEFAULT_CENSUS_FRACTIONS) + ")",
    )
    _add_parallel_options(bound)
    add_speed_arguments(bound, region=False)
    bound.set_defaults(func=_run_boundaries)

    region = subparsers.add_parser(
        "region", help="region, coexisting attractors and margins at an operating point",
        epilog=epilog, formatter_class=formatter,
    )
    region.add_argument("--file", nargs="+", help="boundary files (--drive speed: one map; "
                        "default the shipped one)")
    region.add_argument("--n", type=positive_int, help="pipe count (interpolated)")
    region.add_argument("--eps", type=non_negative_float, help="--drive torque: WOB")
    region.add_argument("--ups", type=finite_float, help="--drive torque: surface torque")
    region.add_argument(
        "--verify", action="store_true",
        help="simulate from a proposed start for each attractor and report what it reaches",
    )
    region.add_argument(
        "--json", type=json_target, nargs="?", const=STDOUT, metavar="FILE",
        help="the report as JSON: alone or '-' on standard output (only JSON), or to FILE",
    )
    add_speed_arguments(region, region=True)
    region.set_defaults(func=_run_region)

    basins = subparsers.add_parser(
        "basins", help="basins of attraction (Fig. 5)", epilog=epilog, formatter_class=formatter
    )
    basins.add_argument("--n", type=positive_int, default=1, help="number of pipes (default 1)")
    basins.add_argument("--eps", type=non_negative_float, required=True)
    basins.add_argument("--ups", type=finite_float, required=True)
    basins.add_argument("--grid", type=positive_int, nargs=2, default=[60, 40],
                        metavar=("NX", "NY"),
                        help="cells along speed and twist scale (default 60 40)")
    basins.add_argument("--speed-range", type=non_negative_float, nargs=2, metavar=("A", "B"),
                        help="initial rigid-rotation speeds (default 0 to 2 w_c)")
    basins.add_argument("--twist-range", type=finite_float, nargs=2, metavar=("A", "B"),
                        help="initial twist scales (default 0 to 1.5)")
    basins.add_argument("--transient", type=positive_float, help="default 20 T_slow")
    basins.add_argument("--window", type=positive_float,
                        help="each of the two windows, default 3 T_slow")
    basins.add_argument("--max-step", type=positive_float, default=BasinSettings().max_step)
    basins.add_argument("--chunk", type=positive_int, default=BasinSettings().chunk_size,
                        help="cells per task")
    basins.add_argument("--json", type=json_target, metavar="FILE",
                        help="write labels and fractions as JSON ('-': stdout)")
    basins.add_argument("--plot", metavar="PNG", help="write the Fig. 5-style picture")
    _add_parallel_options(basins)
    basins.set_defaults(func=_run_basins)
