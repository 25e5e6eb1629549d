"""Subcommands ``simulate`` and ``equilibria`` of the ``drillstring-twin`` command.

``simulate`` runs in bounded memory whatever ``--t-end`` (:mod:`.long_run`): the regime,
period and eq. (9) mean bit speed come from the last ``--window``, the plot from at most
``RunLimits.record_samples`` samples, the JSON lists the newest ``RunLimits.kept_events``
events (with the count of all). Handlers return an exit code; bad arguments raise
``ValueError`` (``ParameterError``, ``cli_args.ArgumentRangeError``), which the caller reports.

The string is the paper's (``--n`` pipes, the default SI scale) or a rig's (``--rig``). The
drive is a torque command (``--drive torque``, the default: ``--ups``/``--torque-nm``) or the
top drive's speed loop (``--drive speed``: ``--speed-rad-s``, ``--controller``, ``--gain``).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from . import model
from .cli_args import (
    EXIT_FAILED,
    EXIT_OK,
    ArgumentRangeError,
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
    CONTROLLERS,
    DRIVE_MODES,
    INITIAL_STATES,
    Commands,
    DrillString,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Rig,
    RigFileError,
    SIScale,
    SpeedPoint,
    TopDrive,
    classify,
    design_top_drive,
    equilibrium_branch,
    first_natural_frequency,
    initial_state,
    load_rig,
    override_rig,
)
from .model.parameters import RPM_PER_RAD_S
from .model.top_drive import GAIN_NAMES
from .output import ProgressLines, text_stream, write_json
from .resources import config_file


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: undefined values are written as null."""
    return value if math.isfinite(value) else None


def shipped_rigs() -> list[str]:
    """Names of the rigs installed with the package (``config/rigs/NAME.yaml``)."""
    return sorted(path.stem for path in config_file("rigs").glob("*.yaml"))


def rig_argument(text: str) -> Rig:
    """``--rig``: a rig file's path, or the name of a shipped rig (``land_3000m``)."""
    path = Path(text)
    if not path.exists() and path.suffix == "" and path.name == text:
        path = config_file("rigs", text + ".yaml")
        if not path.exists():
            raise argparse.ArgumentTypeError(
                f"no rig file {text!r} and no shipped rig of that name "
                f"(shipped: {', '.join(shipped_rigs()) or 'none'})"
            )
    try:
        return load_rig(path)
    except RigFileError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def gain_argument(text: str) -> tuple[str, float]:
    """``--gain NAME=VALUE``: one gain of the speed loop (``model.top_drive.GAIN_NAMES``)."""
    name, equals, value = text.partition("=")
    name = name.strip()
    if not equals:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    if name not in GAIN_NAMES:
        raise argparse.ArgumentTypeError(
            f"unknown gain {name!r} (known: {', '.join(GAIN_NAMES)})"
        )
    try:
        return name, finite_float(value)
    except argparse.ArgumentTypeError as error:
        raise argparse.ArgumentTypeError(f"{name}: {error}") from None


def string_from_args(args: argparse.Namespace) -> tuple[ModelParameters, SIScale, Rig | None]:
    """The model parameters and SI scale: the paper's string of ``--n`` pipes, or the
    ``--rig`` (with ``--n`` overriding its ``pipe_elements``)."""
    if args.rig is None:
        return ModelParameters(n_pipes=args.n or 1), SIScale(), None
    rig = args.rig if args.n is None else override_rig(args.rig, {"pipe_elements": args.n})
    return rig.model_parameters(), rig.si_scale(), rig


def _check_drive_flags(args: argparse.Namespace) -> None:
    """Refuse the flags of the other drive, naming each."""
    if args.drive == "speed":
        for flag, value in (("--ups", args.ups), ("--torque-nm", args.torque_nm)):
            check(
                value is None, flag,
                "not with --drive speed (the speed loop sets the torque); give --speed-rad-s",
            )
        check(args.speed_rad_s is not None, "--speed-rad-s", "required with --drive speed")
        return
    for flag, value in (
        ("--speed-rad-s", args.speed_rad_s), ("--controller", args.controller),
        ("--gain", args.gain),
    ):
        check(
            value is None, flag,
            "only with --drive speed (the torque drive has no speed loop)",
        )


def top_drive_from_args(
    controller: str, params: ModelParameters, scale: SIScale, rig: Rig | None,
    gains: list[tuple[str, float]] | None,
) -> TopDrive:
    """The top drive of ``controller`` for the string, any ``--gain`` overrides applied
    (an out-of-range gain is refused naming ``--gain``)."""
    overrides = dict(gains or [])
    name = model.top_drive.check_controller(controller)
    try:
        if rig is not None:
            return rig.design_top_drive(name, overrides)
        return design_top_drive(name, params, scale, overrides)
    except ParameterError as error:
        if not overrides:
            raise
        raise ArgumentRangeError(f"argument --gain: {error}") from None


def _commands(args: argparse.Namespace, scale: SIScale) -> Commands:
    """The commands: ``--eps/--wob-n`` with ``--ups/--torque-nm`` (torque drive) or with
    ``--speed-rad-s`` (speed drive)."""
    check(
        (args.eps is None) != (args.wob_n is None), "--eps",
        "give exactly one of --eps and --wob-n",
    )
    eps = args.eps if args.eps is not None else scale.wob_from_si(args.wob_n)
    if args.drive == "speed":
        return SpeedPoint(setpoint=scale.speed_from_si(args.speed_rad_s), eps=eps)
    check(
        (args.ups is None) != (args.torque_nm is None), "--ups",
        "give exactly one of --ups and --torque-nm",
    )
    ups = args.ups if args.ups is not None else scale.torque_from_si(args.torque_nm)
    return OperatingPoint(ups=ups, eps=eps)


def _operating_point_json(point: Commands, scale: SIScale) -> dict[str, float]:
    if isinstance(point, SpeedPoint):
        return {
            "eps": point.eps,
            "setpoint": point.setpoint,
            "wob_n": scale.wob_to_si(point.eps),
            "setpoint_rad_s": scale.speed_to_si(point.setpoint),
        }
    return {
        "eps": point.eps,
        "ups": point.ups,
        "wob_n": scale.wob_to_si(point.eps),
        "torque_nm": scale.torque_to_si(point.ups),
    }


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
    _check_drive_flags(args)
    params, scale, rig = string_from_args(args)
    drive = None
    if args.drive == "speed":
        drive = top_drive_from_args(args.controller or "stiff_pi", params, scale, rig, args.gain)
    system = DrillString(params, None if drive is None else drive.speed_loop(scale))
    point = _commands(args, scale)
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
    speed_drive: dict[str, Any] = {}
    if drive is not None:
        assert isinstance(point, SpeedPoint)
        peak = scale.torque_to_si(float(trajectory.motor_torque()[in_window].max()))
        setpoint = scale.speed_to_si(point.setpoint)
        speed_drive = {
            "controller": drive.controller,
            "setpoint_rad_s": setpoint,
            "peak_motor_torque_nm": peak,
            "max_motor_torque_nm": drive.max_torque_nm,
            "gains": asdict(drive.gains),
            "f1_hz": first_natural_frequency(params, scale, "fixed"),
        }
        print(f"controller:      {drive.controller}", file=out)
        print(
            f"setpoint:        {setpoint:.6g} rad/s ({setpoint * RPM_PER_RAD_S:.4g} rpm)",
            file=out,
        )
        window_unit = " s" if args.si else ""
        print(
            f"motor torque:    {peak:.6g} N m (peak over the last {shown_window:g}{window_unit}; "
            f"limit {drive.max_torque_nm:.6g})",
            file=out,
        )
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
            "operating_point": _operating_point_json(point, scale),
            "n_pipes": params.n_pipes,
            "initial": args.initial,
            "t_end": args.t_end,
            "status": trajectory.message,
            "drive": args.drive,
            **speed_drive,
            **({} if rig is None else {"rig": rig.name}),
        }
        write_json(document, args.json)
    if args.plot and run.record is not None:
        _plot_simulation(args.plot, run.record, point, scale if args.si else None)
        thinned = f" (every {run.stride}th sample)" if run.stride > 1 else ""
        print(f"plot:            {args.plot}{thinned}", file=out)
    return EXIT_OK if trajectory.status == 0 else EXIT_FAILED


def _plot_simulation(
    path: str, trajectory: model.Trajectory, point: Commands, scale: SIScale | None
) -> None:
    from .plots import time_response

    names = trajectory.system.chain.names
    speeds = trajectory.speeds
    shown = {
        name: speeds[:, names.index(name)] for name in ("rotary_table", "pipe_1", "collar", "bit")
    }
    torque = trajectory.bit_torque()
    motor = trajectory.motor_torque() if isinstance(point, SpeedPoint) else None
    static = trajectory.system.params.break_away_torque(point.eps)
    time = trajectory.t
    torque_name = "torque" if motor is not None else "torque on bit"
    labels = ("nondimensional time", "angular speed", torque_name)
    if scale is not None:
        time = time * scale.time_unit
        shown = {name: values * scale.speed_unit for name, values in shown.items()}
        torque, static = torque * scale.torque_unit, static * scale.torque_unit
        motor = None if motor is None else motor * scale.torque_unit
        labels = ("time [s]", "angular speed [rad/s]", f"{torque_name} [N m]")
    if isinstance(point, SpeedPoint):
        assert trajectory.system.loop is not None
        command = f"{trajectory.system.loop.controller}, setpoint = {point.setpoint:g}"
    else:
        command = f"ups = {point.ups:g}"
    time_response(
        path, time, shown, torque, static, time_label=labels[0], speed_label=labels[1],
        torque_label=labels[2], motor_torque=motor,
        title=f"n = {trajectory.system.params.n_pipes}, eps = {point.eps:g}, {command}",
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
    sim.add_argument(
        "--rig", type=rig_argument, metavar="FILE|NAME",
        help="the string of a rig file, or of a shipped rig by name (land_3000m, paper); "
        "default: the paper's string with --n pipes",
    )
    sim.add_argument(
        "--n", type=positive_int,
        help="number of pipes (default 1; with --rig: overrides its pipe_elements)",
    )
    sim.add_argument("--eps", type=non_negative_float, help="weight on bit, nondimensional")
    sim.add_argument(
        "--wob-n", type=non_negative_float, help="weight on bit in N (instead of --eps)"
    )
    sim.add_argument("--ups", type=finite_float, help="surface torque, nondimensional")
    sim.add_argument(
        "--torque-nm", type=finite_float, help="surface torque in N m (instead of --ups)"
    )
    sim.add_argument(
        "--drive", choices=DRIVE_MODES, default="torque",
        help="torque (default): a torque command, --ups/--torque-nm; speed: the top "
        "drive's speed loop holds --speed-rad-s",
    )
    sim.add_argument(
        "--speed-rad-s", type=non_negative_float, metavar="W",
        help="speed setpoint in rad/s (--drive speed; ramped up from 0 when --initial rest)",
    )
    sim.add_argument(
        "--controller", choices=CONTROLLERS,
        help="speed loop (--drive speed; default stiff_pi)",
    )
    sim.add_argument(
        "--gain", type=gain_argument, action="append", metavar="NAME=VALUE",
        help=f"override one gain of the speed loop (repeatable; {', '.join(GAIN_NAMES)})",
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
