"""Subcommands ``simulate`` and ``equilibria`` of the ``drillstring-twin`` command.

``simulate`` runs in bounded memory whatever ``--t-end`` (:mod:`.long_run`): the regime,
period and eq. (9) mean bit speed come from the last ``--window``, the plot from at most
``RunLimits.record_samples`` samples, the JSON lists the newest ``RunLimits.kept_events``
events (with the count of all). Handlers return an exit code; bad arguments raise
``ValueError`` (``ParameterError``, ``cli_args.ArgumentRangeError``), which the caller reports.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from . import model
from .cli_args import (
    EXIT_FAILED,
    EXIT_OK,
    add_sweep_arguments,
    check,
    check_sweep,
    finite_float,
    json_target,
    non_negative_float,
    positive_float,
    positive_int,
)
from .long_run import RunLimits, run_bounded, sample_bytes
from .model import (
    INITIAL_STATES,
    DrillString,
    ModelParameters,
    OperatingPoint,
    SIScale,
    classify,
    equilibrium_branch,
    initial_state,
)
from .output import ProgressLines, text_stream, write_json


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: undefined values are written as null."""
    return value if math.isfinite(value) else None


def _operating_point(args: argparse.Namespace, scale: SIScale) -> OperatingPoint:
    """The command from ``--eps/--ups`` or their SI forms ``--wob-n/--torque-nm``."""
    check(
        (args.eps is None) != (args.wob_n is None), "--eps",
        "give exactly one of --eps and --wob-n",
    )
    check(
        (args.ups is None) != (args.torque_nm is None), "--ups",
        "give exactly one of --ups and --torque-nm",
    )
    eps = args.eps if args.eps is not None else scale.wob_from_si(args.wob_n)
    ups = args.ups if args.ups is not None else scale.torque_from_si(args.torque_nm)
    return OperatingPoint(ups=ups, eps=eps)


def _memory_text(n_bytes: float) -> str:
    return f"{n_bytes / 2**20:.3g} MiB" if n_bytes < 2**30 else f"{n_bytes / 2**30:.3g} GiB"


def _regime_window(
    args: argparse.Namespace, system: DrillString, t_end: float, scale: SIScale, limits: RunLimits
) -> float:
    """The regime window (nondimensional): ``--window``, or a quarter of the run; refused
    (explicit) or shortened with a note (default) when its samples do not fit in memory."""
    time_unit = scale.time_unit if args.si else 1.0
    most = limits.window_samples(system)
    if args.window is not None:
        window = float(args.window) / time_unit
        check(
            window <= t_end, "--window",
            f"must be at most --t-end ({args.t_end:g}), got {args.window:g}",
        )
        needed = window / args.output_interval
        check(
            needed <= most, "--window",
            f"the last {args.window:g} at --output-interval {args.output_interval:g} keeps "
            f"{needed:.3g} samples ({_memory_text(needed * sample_bytes(system))}); at most "
            f"{most} samples ({_memory_text(limits.window_bytes)}) are kept: give a shorter "
            "--window or a larger --output-interval",
        )
        return window
    window = float(t_end) / 4.0
    if window / args.output_interval > most:
        window = most * args.output_interval
        print(
            f"simulate: note: the regime window is the last {window * time_unit:g} (the "
            f"{most} samples kept in {_memory_text(limits.window_bytes)}), not a quarter of "
            "the run; --window or --output-interval choose another",
            file=sys.stderr,
        )
    return window


def _run_simulate(args: argparse.Namespace) -> int:
    scale = SIScale()
    system = DrillString(ModelParameters(n_pipes=args.n))
    point = _operating_point(args, scale)
    t_end = scale.time_from_si(args.t_end) if args.si else args.t_end
    limits = RunLimits()
    window = _regime_window(args, system, t_end, scale, limits)
    start = initial_state(system, point, args.initial)
    out = text_stream(args.json)
    progress = ProgressLines(not args.quiet, prefix="simulate: ", interval=2.0)
    progress(
        f"started: tau 0 to {t_end:.6g} in output intervals of {args.output_interval:g}",
        force=True,
    )
    run = run_bounded(
        system, start, point, t_end, window, output_interval=args.output_interval,
        max_step=args.step, keep_record=bool(args.plot), limits=limits,
        progress=lambda tau: progress(f"tau = {tau:.6g} of {t_end:.6g} ({tau / t_end:.2%})"),
    )
    trajectory = run.window
    if trajectory.status != 0:
        print(f"simulate: stopped early: {trajectory.message}", file=sys.stderr)
    t_from = trajectory.t[-1] - window
    in_window = trajectory.t >= t_from
    report = classify(trajectory.bit_speed[in_window], args.output_interval)
    period = trajectory.stick_slip_period(t_from) if report.regime == "stick_slip" else math.nan
    mean_speed = trajectory.mean_bit_speed(t_from)
    time_unit = scale.time_unit if args.si else 1.0
    speed_unit = scale.speed_unit if args.si else 1.0
    units = ("s", "rad/s") if args.si else ("nondimensional", "nondimensional")
    shown_window = window * time_unit
    print(f"regime:          {report.regime.value}", file=out)
    print(f"SSI:             {report.ssi:.4f}", file=out)
    print(f"stick fraction:  {report.stick_fraction:.4f}", file=out)
    print(f"period:          {period * time_unit:.6g} ({units[0]})", file=out)
    print(
        f"mean bit speed:  {mean_speed * speed_unit:.6g} ({units[1]}, eq. (9), "
        f"last {shown_window:g})",
        file=out,
    )
    print(f"events:          {run.event_count}", file=out)
    if args.json:
        document: dict[str, Any] = {
            "regime": report.regime.value,
            "ssi": _finite_or_none(report.ssi),
            "stick_fraction": _finite_or_none(report.stick_fraction),
            "period": _finite_or_none(period * time_unit),
            "mean_bit_speed": mean_speed * speed_unit,
            "window": shown_window,
            "events": [
                {"time": e.time * time_unit, "kind": e.kind.name.lower()} for e in run.events
            ],
            "event_count": run.event_count,
            "events_omitted": run.events_omitted,
            "units": {"time": units[0], "speed": units[1]},
            "operating_point": {
                "eps": point.eps,
                "ups": point.ups,
                "wob_n": scale.wob_to_si(point.eps),
                "torque_nm": scale.torque_to_si(point.ups),
            },
            "n_pipes": args.n,
            "initial": args.initial,
            "t_end": args.t_end,
            "status": trajectory.message,
        }
        write_json(document, args.json)
    if args.plot and run.record is not None:
        _plot_simulation(args.plot, run.record, point, scale if args.si else None)
        thinned = f" (every {run.stride}th sample)" if run.stride > 1 else ""
        print(f"plot:            {args.plot}{thinned}", file=out)
    return EXIT_OK if trajectory.status == 0 else EXIT_FAILED


def _plot_simulation(
    path: str, trajectory: model.Trajectory, point: OperatingPoint, scale: SIScale | None
) -> None:
    from .plots import time_response

    names = trajectory.system.chain.names
    speeds = trajectory.speeds
    shown = {
        name: speeds[:, names.index(name)] for name in ("rotary_table", "pipe_1", "collar", "bit")
    }
    torque = trajectory.bit_torque()
    static = trajectory.system.params.break_away_torque(point.eps)
    time = trajectory.t
    labels = ("nondimensional time", "angular speed", "torque on bit")
    if scale is not None:
        time = time * scale.time_unit
        shown = {name: values * scale.speed_unit for name, values in shown.items()}
        torque, static = torque * scale.torque_unit, static * scale.torque_unit
        labels = ("time [s]", "angular speed [rad/s]", "torque on bit [N m]")
    time_response(
        path, time, shown, torque, static, time_label=labels[0], speed_label=labels[1],
        torque_label=labels[2],
        title=f"n = {trajectory.system.params.n_pipes}, eps = {point.eps:g}, ups = {point.ups:g}",
    )


def _run_equilibria(args: argparse.Namespace) -> int:
    bounds = check_sweep(args.range)
    system = DrillString(ModelParameters(n_pipes=args.n))
    branch = equilibrium_branch(system, args.vary, args.fixed, bounds)
    points = [{"type": s.type, "param": s.param, "value": s.value} for s in branch.special_points]
    fixed_name = "ups" if args.vary == "eps" else "eps"
    out = text_stream(args.json)
    print(f"n = {args.n}, {fixed_name} = {args.fixed:g}, {args.vary} in {args.range}", file=out)
    for special in branch.special_points:
        print(
            f"  {special.type:<4} {special.param} = {special.value:.6f}"
            f"  (w = {special.speed:.6f})",
            file=out,
        )
    if not points:
        print("  no H, F1 or BEB point in the range", file=out)
    if args.json:
        write_json({"points": points}, args.json)
    return EXIT_OK


def register_cli(subparsers: Any, epilog: str) -> None:
    """Add ``simulate`` and ``equilibria`` to the ``drillstring-twin`` parser."""
    formatter = argparse.RawDescriptionHelpFormatter
    sim = subparsers.add_parser(
        "simulate", help="simulate one run and classify its regime", epilog=epilog,
        formatter_class=formatter,
    )
    sim.add_argument("--n", type=positive_int, default=1, help="number of pipes (default 1)")
    sim.add_argument("--eps", type=non_negative_float, help="weight on bit, nondimensional")
    sim.add_argument(
        "--wob-n", type=non_negative_float, help="weight on bit in N (instead of --eps)"
    )
    sim.add_argument("--ups", type=finite_float, help="surface torque, nondimensional")
    sim.add_argument(
        "--torque-nm", type=finite_float, help="surface torque in N m (instead of --ups)"
    )
    sim.add_argument("--t-end", type=positive_float, required=True, help="duration")
    sim.add_argument("--initial", choices=INITIAL_STATES, default="rest")
    sim.add_argument("--si", action="store_true", help="times in s and speeds in rad/s")
    sim.add_argument(
        "--window", type=positive_float,
        help="regime window at the end (default t_end/4, or what fits in memory)",
    )
    sim.add_argument(
        "--output-interval", type=positive_float, default=0.01, help="nondimensional"
    )
    sim.add_argument(
        "--step", type=positive_float, default=model.DEFAULT_STEP, help="nondimensional"
    )
    sim.add_argument(
        "--json", type=json_target, metavar="FILE", help="write the result as JSON ('-': stdout)"
    )
    sim.add_argument("--plot", metavar="PNG", help="write the Fig. 3-style time response")
    sim.add_argument("--quiet", action="store_true", help="no progress on standard error")
    sim.set_defaults(func=_run_simulate)

    eq = subparsers.add_parser(
        "equilibria", help="sweep the equilibria; print H, F1 and BEB", epilog=epilog,
        formatter_class=formatter,
    )
    add_sweep_arguments(eq, "write the points as JSON")
    eq.set_defaults(func=_run_equilibria)
