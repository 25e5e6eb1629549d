"""Command-line front end of the bifurcation analysis: ``bifurcation`` and ``reproduce``.

``bifurcation`` draws the torque-driven string's diagram (``--drive torque``, the default:
``--vary eps|ups``, nondimensional) or the diagram of a string under the top drive's speed
loop (``--drive speed --controller NAME [--gain NAME=VALUE] [--rig FILE|NAME]``: ``--vary
wob`` with ``--range`` in N and ``--fixed`` the setpoint in rad/s, or ``--vary speed`` with
``--range`` in rad/s and ``--fixed`` the WOB in N; :mod:`.speed_bifurcation`).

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
    check,
    check_sweep,
    json_target,
    non_negative_float,
    positive_float,
    positive_int,
)
from ..cli_simulate import gain_argument, rig_argument, string_from_args, top_drive_from_args
from ..model import CONTROLLERS, DRIVE_MODES, DrillString, ModelParameters
from ..model.parameters import RPM_PER_RAD_S
from ..model.top_drive import GAIN_NAMES
from ..output import text_stream, write_json
from ..progress_bar import ProgressDisplay
from .bifurcation import (
    MATCH_WINDOW,
    PAPER_CASES,
    BifurcationDiagram,
    Match,
    PaperCase,
    absence_evidence,
    bifurcation_diagram,
    branch_through,
    checked_value,
    matched_points,
    plot_diagram,
)
from .periodic import SpeedPath
from .progress import ProgressCallback, part_of
from .speed_bifurcation import SpeedBifurcationDiagram, speed_bifurcation_diagram

TORQUE_VARY = ("eps", "ups")
SPEED_VARY = ("wob", "speed")
"""``--vary`` of ``bifurcation`` for each ``--drive``."""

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


def _speed_summary(diagram: SpeedBifurcationDiagram, out: Any) -> None:
    low, high = diagram.bounds
    fixed = ", ".join(f"{key} = {value:.6g}" for key, value in diagram.fixed_si().items())
    si_low, si_high = diagram.param_to_si(low), diagram.param_to_si(high)
    unit = "N" if diagram.vary == "eps" else "rad/s"
    print(
        f"{diagram.rig}, n = {diagram.n_pipes}, {diagram.controller}, {fixed}; "
        f"{diagram.vary} in [{si_low:g}, {si_high:g}] {unit} (nondimensional [{low:g}, {high:g}])",
        file=out,
    )
    to_rpm = diagram.scale.speed_unit * RPM_PER_RAD_S
    for point in diagram.points:
        value = diagram.param_to_si(point.value)
        where = (
            f"WOB {value / 1e3:10.4f} kN" if diagram.vary == "eps"
            else f"setpoint {value * RPM_PER_RAD_S:8.3f} rpm = {value:8.4f} rad/s"
        )
        peak = "" if point.peak is None else f"   peak {point.peak * to_rpm:7.2f} rpm"
        note = "" if point.refined else "  (not refined: closest converged point)"
        print(
            f"  {point.type:<6} {where}   ({point.param} = {point.value:.6g})"
            f"   mean bit speed {point.measure * to_rpm:7.2f} rpm{peak}   on {point.branch}{note}",
            file=out,
        )
    for message in diagram.messages:
        print(f"  note: {message}", file=out)


def _speed_diagram(
    args: argparse.Namespace, bounds: tuple[float, float], progress: ProgressCallback
) -> SpeedBifurcationDiagram:
    """The diagram of ``--drive speed``: SI arguments converted to the model's units."""
    params, scale, rig = string_from_args(args)
    drive = top_drive_from_args(args.controller or "stiff_pi", params, scale, rig, args.gain)
    system = DrillString(params, drive.speed_loop(scale))
    if args.vary == "wob":
        path = SpeedPath("eps", scale.speed_from_si(args.fixed))
        window = (scale.wob_from_si(bounds[0]), scale.wob_from_si(bounds[1]))
    else:
        path = SpeedPath("setpoint", scale.wob_from_si(args.fixed))
        window = (scale.speed_from_si(bounds[0]), scale.speed_from_si(bounds[1]))
    return speed_bifurcation_diagram(
        system, path, window, scale, rig="paper string" if rig is None else rig.name,
        progress=progress,
    )


def _display(command: str, quiet: bool) -> ProgressDisplay:
    """The progress of ``command`` over the diagrams' stages (none with ``--quiet``)."""
    return ProgressDisplay(command, "stages", enabled=not quiet, estimate=False)


def _check_drive_flags(args: argparse.Namespace) -> None:
    """``--vary`` must suit ``--drive``; the speed loop's flags only with ``--drive speed``."""
    if args.drive == "speed":
        check(
            args.vary in SPEED_VARY, "--vary",
            f"with --drive speed choose {' or '.join(SPEED_VARY)}, got {args.vary!r}",
        )
        check(not args.period_doubling, "--period-doubling", "only with --drive torque")
        return
    check(
        args.vary in TORQUE_VARY, "--vary",
        f"with --drive torque choose {' or '.join(TORQUE_VARY)} (speed and wob need "
        f"--drive speed), got {args.vary!r}",
    )
    for flag, value in (("--rig", args.rig), ("--controller", args.controller),
                        ("--gain", args.gain)):
        check(value is None, flag, "only with --drive speed")


def _run_bifurcation(args: argparse.Namespace) -> int:
    _check_drive_flags(args)
    bounds = check_sweep(args.range)
    diagram: BifurcationDiagram
    if args.drive == "speed":
        with _display("bifurcation", args.quiet) as progress:
            speed_diagram = _speed_diagram(args, bounds, progress)
        _speed_summary(speed_diagram, text_stream(args.json))
        diagram = speed_diagram
    else:
        system = DrillString(ModelParameters(n_pipes=args.n or 1))
        with _display("bifurcation", args.quiet) as progress:
            diagram = bifurcation_diagram(
                system, args.vary, args.fixed, bounds, progress=progress,
                period_doubling=args.period_doubling,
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


def _print_case(
    case: PaperCase, diagram: BifurcationDiagram, elapsed: float
) -> tuple[bool, list[str]]:
    """The table of one paper case on standard output; whether every checked point is
    within the tolerance, and the paper's values that pass as absent or not in this model
    (``"Fig. 6 F 177.78 (absent)"``)."""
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
    print("  on unstable branches:" if any(case.unstable.values()) else
          "  on unstable branches: none reported")
    matches = {kind: matched_points(diagram, kind, found) for kind, found in case.unstable.items()}
    every = [match for found in matches.values() for match in found]
    exempt: list[str] = []
    for kind, found in matches.items():
        for match in found:
            ok, note = _print_unstable(case, diagram, kind, match, every)
            passed = passed and ok
            if ok and note:
                exempt.append(f"{case.figure} {kind} {match.paper:g} ({note})")
    pd = [p.value for p in diagram.points if p.type == "PD"]
    if pd:
        print(f"  PD     paper: none; found: {', '.join(f'{v:.3f}' for v in pd)}")
    print(f"  ({elapsed:.1f} s)")
    return passed, exempt


def _print_unstable(
    case: PaperCase, diagram: BifurcationDiagram, kind: str, match: Match,
    every: list[Match],
) -> tuple[bool, str]:
    """One row of the unstable-branch table; whether it passes (within the tolerance, or
    shown absent where the paper's value may be absent, or shown not in this model with
    the evidence, which must hold, where it is not; ``every`` holds all the case's
    matches), and how it passes without a point ("absent", "not in this model" or "")."""
    paper, point = match
    if point is None and paper in case.not_in_model:
        return _print_not_in_model(diagram, kind, paper, every), "not in this model"
    if point is None:
        if paper in case.may_be_absent:
            passes = branch_through(diagram, paper)
            where = "; ".join(
                f"{name} at M = {level:.4g} ({'stable' if stable else 'unstable'})"
                for name, level, stable in passes
            ) or "no stick-slip branch"
            print(f"  {kind:<6} {paper:>10.2f} {'absent':>12} {'':>11}   ok: no {kind} there; "
                  f"passing: {where}")
            return True, "absent"
        print(f"  {kind:<6} {paper:>10.2f} {'not found':>12} {'':>11}   FAIL")
        return False, ""
    difference = 100.0 * (point.value - paper) / paper
    ok = abs(difference) <= TOLERANCE_PERCENT
    print(
        f"  {kind:<6} {paper:>10.2f} {point.value:>12.4f} {difference:>+10.2f} %"
        f"   {'ok' if ok else 'FAIL'}  ({point.branch}, M = {point.measure:.4g})"
    )
    return ok, ""


def _print_not_in_model(
    diagram: BifurcationDiagram, kind: str, paper: float, every: list[Match]
) -> bool:
    """The row of a paper value with no point of its type in this model, and the evidence
    (:func:`~.bifurcation.absence_evidence`) below it; whether the evidence holds."""
    evidence = absence_evidence(diagram, paper, every)
    verdict = f"ok: no {kind} of this model there" if evidence.holds else "FAIL: evidence lacking"
    print(f"  {kind:<6} {paper:>10.2f} {'not in model':>12} {'':>11}   {verdict}")
    for p in evidence.passings:
        print(
            f"{'':9}through it: {p.branch} at M = {p.measure:.4g} "
            f"({'stable' if p.stable else 'unstable'}): {p.outside[0]} | {p.outside[1]} "
            f"multipliers outside the unit circle on either side, the nearest to it at "
            f"|mu| = {p.nearest:.4f}"
        )
    nearest = ", ".join(
        f"{point.type} {point.value:.4f} ({100.0 * (point.value - paper) / paper:+.2f} %"
        + ("" if to is None else f", matched to {to:.2f}") + ")"
        for point, to in evidence.nearest
    )
    print(f"{'':9}nearest points within {100.0 * MATCH_WINDOW:g} %: {nearest or 'none'}")
    return evidence.holds


def _run_reproduce(args: argparse.Namespace) -> int:
    wanted = {f"Fig. {f}" for f in args.figures}
    cases = [case for case in PAPER_CASES if case.figure in wanted]
    all_passed, interrupted = True, False
    exempt: list[str] = []
    with _display("reproduce", args.quiet) as display:
        for part, case in enumerate(cases):
            start = time.perf_counter()
            system = DrillString(ModelParameters(n_pipes=case.n_pipes))
            diagram = bifurcation_diagram(
                system, case.vary, case.fixed, case.bounds,
                progress=part_of(display, part, len(cases), case.figure),
            )
            with display.paused():  # the table above the bar
                passed, without_point = _print_case(case, diagram, time.perf_counter() - start)
            all_passed, exempt = all_passed and passed, exempt + without_point
            interrupted = diagram.interrupted
            if interrupted:
                break
    if interrupted:
        print("reproduce: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    verdict = "all within" if all_passed else "NOT all within"
    print(f"the paper's points: {verdict} {TOLERANCE_PERCENT:g} %"
          + ("" if all_passed else " (see the FAIL rows)")
          + ("" if not exempt else f"{', except' if all_passed else ';'} those shown without a "
             f"computed point: {', '.join(exempt)}"))
    return EXIT_OK if all_passed else EXIT_FAILED


def register_cli(subparsers: Any, epilog: str = "") -> None:
    """Add the ``bifurcation`` and ``reproduce`` subcommands to ``subparsers``."""
    formatter = argparse.RawDescriptionHelpFormatter
    bif = subparsers.add_parser(
        "bifurcation",
        help="one-parameter bifurcation diagram: equilibria, stick-slip and torsional cycles",
        epilog=epilog, formatter_class=formatter,
    )
    bif.add_argument(
        "--drive", choices=DRIVE_MODES, default="torque",
        help="torque (default): the paper's torque-driven string, --vary eps|ups, all values "
        "nondimensional; speed: the top drive's speed loop holds a setpoint, --vary wob|speed "
        "in SI",
    )
    bif.add_argument(
        "--rig", type=rig_argument, metavar="FILE|NAME",
        help="--drive speed: the string of a rig file, or of a shipped rig by name "
        "(land_3000m, paper); default: the paper's string with --n pipes",
    )
    bif.add_argument(
        "--n", type=positive_int,
        help="number of pipes (default 1; with --rig: overrides its pipe_elements)",
    )
    bif.add_argument(
        "--controller", choices=CONTROLLERS, help="--drive speed: the speed loop (default stiff_pi)"
    )
    bif.add_argument(
        "--gain", type=gain_argument, action="append", metavar="NAME=VALUE",
        help=f"--drive speed: override one gain of the loop (repeatable; {', '.join(GAIN_NAMES)})",
    )
    bif.add_argument(
        "--vary", choices=TORQUE_VARY + SPEED_VARY, required=True,
        help="torque drive: eps or ups; speed drive: wob (--range in N, --fixed the setpoint "
        "in rad/s) or speed (--range in rad/s, as simulate --speed-rad-s; --fixed the WOB in N)",
    )
    bif.add_argument(
        "--fixed", type=positive_float, required=True,
        help="value of the other command (speed drive: rad/s or N, see --vary)",
    )
    bif.add_argument(
        "--range", type=non_negative_float, nargs=2, metavar=("A", "B"), required=True,
        help="range of the swept command (speed drive: N or rad/s, see --vary)",
    )
    bif.add_argument(
        "--json", type=json_target, metavar="FILE",
        help="write branches and points ('-': stdout; speed drive: with SI values)",
    )
    bif.add_argument(
        "--plot", metavar="PNG",
        help="write the Fig. 4-style diagram (speed drive: peak bit speed in rpm)",
    )
    bif.add_argument(
        "--period-doubling", action="store_true",
        help="also follow the period-doubled branch from every PD point (torque drive; "
        "named <branch>_pd1, ...)",
    )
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
