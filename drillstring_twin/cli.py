"""The ``drillstring-twin`` command line: simulation, equilibria, bifurcation analysis, bags.

Every subcommand keeps the forms documented in the README, since others script them.
Exit codes: 0 success, 1 computation failed, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from . import bag_cli, model
from .analysis import cli as analysis_cli
from .analysis import cli_regions
from .model import (
    INITIAL_STATES,
    DrillString,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    SIScale,
    classify,
    equilibrium_branch,
    initial_state,
    simulate,
)
from .output import write_json


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: undefined values are written as null."""
    return value if math.isfinite(value) else None


def _operating_point(args: argparse.Namespace, scale: SIScale) -> OperatingPoint:
    """The command from ``--eps/--ups`` or their SI forms ``--wob-n/--torque-nm``."""
    if (args.eps is None) == (args.wob_n is None):
        raise ParameterError("give exactly one of --eps and --wob-n")
    if (args.ups is None) == (args.torque_nm is None):
        raise ParameterError("give exactly one of --ups and --torque-nm")
    eps = args.eps if args.eps is not None else scale.wob_from_si(args.wob_n)
    ups = args.ups if args.ups is not None else scale.torque_from_si(args.torque_nm)
    if eps < 0.0:
        raise ParameterError(f"the weight on bit must be >= 0, got eps = {eps}")
    return OperatingPoint(ups=ups, eps=eps)


def _run_simulate(args: argparse.Namespace) -> int:
    scale = SIScale()
    system = DrillString(ModelParameters(n_pipes=args.n))
    point = _operating_point(args, scale)
    to_tau = scale.time_from_si if args.si else float
    t_end = to_tau(args.t_end)
    window = to_tau(args.window) if args.window is not None else t_end / 4.0
    if not 0.0 < window <= t_end:
        raise ParameterError(f"the regime window must be in (0, t_end], got {args.window}")
    start = initial_state(system, point, args.initial)
    trajectory = simulate(system, start, point, t_end, args.output_interval, args.step)
    if trajectory.status != 0:
        print(f"simulation stopped early: {trajectory.message}", file=sys.stderr)
    t_from = trajectory.t[-1] - window
    in_window = trajectory.t >= t_from
    report = classify(trajectory.bit_speed[in_window], args.output_interval)
    period = trajectory.stick_slip_period(t_from) if report.regime == "stick_slip" else math.nan
    mean_speed = trajectory.mean_bit_speed(t_from)
    time_unit = scale.time_unit if args.si else 1.0
    speed_unit = scale.speed_unit if args.si else 1.0
    units = ("s", "rad/s") if args.si else ("nondimensional", "nondimensional")
    print(f"regime:          {report.regime.value}")
    print(f"SSI:             {report.ssi:.4f}")
    print(f"stick fraction:  {report.stick_fraction:.4f}")
    print(f"period:          {period * time_unit:.6g} ({units[0]})")
    print(f"mean bit speed:  {mean_speed * speed_unit:.6g} ({units[1]}, eq. (9), last {window:g})")
    print(f"events:          {len(trajectory.events)}")
    if args.json:
        write_json(
            {
                "regime": report.regime.value,
                "ssi": _finite_or_none(report.ssi),
                "stick_fraction": _finite_or_none(report.stick_fraction),
                "period": _finite_or_none(period * time_unit),
                "mean_bit_speed": mean_speed * speed_unit,
                "events": [
                    {"time": e.time * time_unit, "kind": e.kind.name.lower()}
                    for e in trajectory.events
                ],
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
            },
            args.json,
        )
    if args.plot:
        _plot_simulation(args.plot, trajectory, point, scale if args.si else None)
        print(f"plot:            {args.plot}")
    return 0 if trajectory.status == 0 else 1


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
    system = DrillString(ModelParameters(n_pipes=args.n))
    branch = equilibrium_branch(system, args.vary, args.fixed, (args.range[0], args.range[1]))
    points = [{"type": s.type, "param": s.param, "value": s.value} for s in branch.special_points]
    fixed_name = "ups" if args.vary == "eps" else "eps"
    if args.json != "-":
        print(f"n = {args.n}, {fixed_name} = {args.fixed:g}, {args.vary} in {args.range}")
        for special in branch.special_points:
            print(
                f"  {special.type:<4} {special.param} = {special.value:.6f}"
                f"  (w = {special.speed:.6f})"
            )
        if not points:
            print("  no H, F1 or BEB point in the range")
    if args.json:
        write_json({"points": points}, args.json)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="drillstring-twin",
        description="Digital twin of drill-string torsional stick-slip (Liu et al. 2019).",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = commands.add_parser("simulate", help="simulate one run and classify its regime")
    sim.add_argument("--n", type=int, default=1, help="number of pipes (default 1)")
    sim.add_argument("--eps", type=float, help="weight on bit, nondimensional")
    sim.add_argument("--wob-n", type=float, help="weight on bit in N (instead of --eps)")
    sim.add_argument("--ups", type=float, help="surface torque, nondimensional")
    sim.add_argument("--torque-nm", type=float, help="surface torque in N m (instead of --ups)")
    sim.add_argument("--t-end", type=float, required=True, help="duration")
    sim.add_argument("--initial", choices=INITIAL_STATES, default="rest")
    sim.add_argument("--si", action="store_true", help="times in s and speeds in rad/s")
    sim.add_argument("--window", type=float, help="regime window at the end (default t_end/4)")
    sim.add_argument("--output-interval", type=float, default=0.01, help="nondimensional")
    sim.add_argument("--step", type=float, default=model.DEFAULT_STEP, help="nondimensional")
    sim.add_argument("--json", metavar="FILE", help="write the result as JSON ('-': stdout)")
    sim.add_argument("--plot", metavar="PNG", help="write the Fig. 3-style time response")
    sim.set_defaults(func=_run_simulate)

    eq = commands.add_parser("equilibria", help="sweep the equilibria; print H, F1 and BEB")
    eq.add_argument("--n", type=int, default=1, help="number of pipes (default 1)")
    eq.add_argument("--vary", choices=("eps", "ups"), required=True)
    eq.add_argument("--fixed", type=float, required=True, help="value of the other parameter")
    eq.add_argument("--range", type=float, nargs=2, metavar=("A", "B"), required=True)
    eq.add_argument("--json", metavar="FILE", help="write the points as JSON ('-': stdout)")
    eq.set_defaults(func=_run_equilibria)

    analysis_cli.register_cli(commands)  # bifurcation, reproduce
    cli_regions.register_cli(commands)  # boundaries, basins
    bag_cli.register_cli(commands)  # bag info|plot|repair|replay
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``drillstring-twin`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ParameterError, ValueError) as error:
        print(f"drillstring-twin {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"drillstring-twin {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
