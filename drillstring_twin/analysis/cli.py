"""Command-line front end of the bifurcation analysis: ``bifurcation`` and ``reproduce``.

:func:`register_cli` adds both subcommands to the ``drillstring-twin`` parser; each sets
``func`` to a handler ``(args) -> exit code`` (0 done, 1 a target missed or nothing
computed, 130 interrupted; bad arguments raise ``ParameterError``/``ValueError``).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ..cli_args import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    add_sweep_arguments,
    check_sweep,
)
from ..model import DrillString, ModelParameters
from ..output import ProgressLines, text_stream, write_json
from .bifurcation import (
    PAPER_CASES,
    BifurcationDiagram,
    PaperCase,
    bifurcation_diagram,
    checked_value,
    plot_diagram,
)

TOLERANCE_PERCENT = 1.0
"""Largest allowed difference from the paper for H, F1, BEB, F2 and GR-SL."""


def _summary(diagram: BifurcationDiagram, out: Any) -> None:
    fixed_name = "ups" if diagram.vary == "eps" else "eps"
    low, high = diagram.bounds
    print(
        f"n = {diagram.n_pipes}, {fixed_name} = {diagram.fixed:g}, "
        f"{diagram.vary} in [{low:g}, {high:g}]",
        file=out,
    )
    for point in diagram.points:
        note = "" if point.refined else "  (not refined: closest converged point)"
        print(
            f"  {point.type:<6} {point.param} = {point.value:12.6f}   M = {point.measure:9.5f}"
            f"   on {point.branch}{note}",
            file=out,
        )
    for message in diagram.messages:
        print(f"  note: {message}", file=out)


def _progress(quiet: bool) -> ProgressLines:
    return ProgressLines(not quiet, prefix="  ... ")


def _run_bifurcation(args: argparse.Namespace) -> int:
    bounds = check_sweep(args.range)
    system = DrillString(ModelParameters(n_pipes=args.n))
    diagram = bifurcation_diagram(
        system, args.vary, args.fixed, bounds, progress=_progress(args.quiet)
    )
    _summary(diagram, text_stream(args.json))
    if args.json:
        write_json(diagram.to_json(), args.json)
    if args.plot:
        plot_diagram(diagram, args.plot)
    if diagram.interrupted:
        print("bifurcation: interrupted; wrote what was computed", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _reproduce_case(case: PaperCase, quiet: bool) -> tuple[bool, BifurcationDiagram]:
    start = time.perf_counter()
    system = DrillString(ModelParameters(n_pipes=case.n_pipes))
    diagram = bifurcation_diagram(
        system, case.vary, case.fixed, case.bounds, progress=_progress(quiet)
    )
    elapsed = time.perf_counter() - start
    fixed_name = "ups" if case.vary == "eps" else "eps"
    print(f"{case.figure}: n = {case.n_pipes}, {fixed_name} = {case.fixed:g}, vary {case.vary}")
    print(f"  {'point':<6} {'paper':>10} {'computed':>12} {'difference':>11}")
    passed = True
    for kind, paper in case.checked.items():
        computed = checked_value(diagram, kind)
        if computed is None:
            passed = False
            print(f"  {kind:<6} {paper:>10.2f} {'not found':>12} {'':>11}   FAIL")
            continue
        difference = 100.0 * (computed - paper) / paper
        ok = abs(difference) <= TOLERANCE_PERCENT
        passed = passed and ok
        print(
            f"  {kind:<6} {paper:>10.2f} {computed:>12.4f} {difference:>+10.2f} %"
            f"   {'ok' if ok else 'FAIL'}"
        )
    print("  on unstable branches (reported, not checked):")
    for kind, values in case.reported.items():
        paper_text = ", ".join(f"{v:.2f}" for v in values) or "none"
        found = [
            p.value for p in diagram.points
            if p.type == kind
        ]
        found_text = ", ".join(f"{v:.3f}" for v in sorted(set(found))) or "none"
        print(f"  {kind:<6} paper: {paper_text}")
        print(f"  {'':<6} found: {found_text}")
    pd = [p.value for p in diagram.points if p.type == "PD"]
    if pd:
        print(f"  PD     paper: none; found: {', '.join(f'{v:.3f}' for v in pd)}")
    print(f"  ({elapsed:.1f} s)")
    return passed, diagram


def _run_reproduce(args: argparse.Namespace) -> int:
    wanted = {f"Fig. {f}" for f in args.figures}
    all_passed = True
    for case in PAPER_CASES:
        if case.figure not in wanted:
            continue
        passed, diagram = _reproduce_case(case, args.quiet)
        all_passed = all_passed and passed
        if diagram.interrupted:
            print("reproduce: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
    verdict = "all within" if all_passed else "NOT all within"
    print(f"H, F1, BEB, F2, GR-SL: {verdict} {TOLERANCE_PERCENT:g} % of the paper")
    return EXIT_OK if all_passed else EXIT_FAILED


def register_cli(subparsers: Any, epilog: str = "") -> None:
    """Add the ``bifurcation`` and ``reproduce`` subcommands to ``subparsers``."""
    formatter = argparse.RawDescriptionHelpFormatter
    bif = subparsers.add_parser(
        "bifurcation",
        help="one-parameter bifurcation diagram: equilibria, stick-slip and torsional cycles",
        epilog=epilog, formatter_class=formatter,
    )
    add_sweep_arguments(bif, "write branches and points")
    bif.add_argument("--plot", metavar="PNG", help="write the Fig. 4-style diagram")
    bif.add_argument("--quiet", action="store_true", help="no progress on standard error")
    bif.set_defaults(func=_run_bifurcation)

    rep = subparsers.add_parser(
        "reproduce", help="compare H, F1, BEB, F2, GR-SL of Fig. 4, 6, 7 with the paper",
        epilog=epilog, formatter_class=formatter,
    )
    rep.add_argument(
        "--figures", nargs="+", choices=("4", "6", "7"), default=["4", "6", "7"],
        help="which diagrams (default all three)",
    )
    rep.add_argument("--quiet", action="store_true", help="no progress on standard error")
    rep.set_defaults(func=_run_reproduce)
