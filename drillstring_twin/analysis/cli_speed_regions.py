"""``boundaries --drive speed`` and ``region --drive speed``: the closed loop's maps in the
driller's plane (setpoint, WOB) for a rig and its top drive's controller.

- ``boundaries --drive speed --rig R [--n N] --controller C [C ...] [--gain NAME=VALUE]
  [--setpoint-rpm A B] [--wob-range-n A B] [--samples K] --out FILE [--plot PNG]``: one
  file per controller (``{controller}`` in ``--out`` when several); the plane defaults to
  the shipped map's for that rig and pipe count. ``--plot`` draws the maps side by side.
- ``region --drive speed --rig R [--n N] --controller C [--gain ...] --speed-rad-s W
  --wob-n F [--file FILE] [--verify] [--json [FILE]]``: the region, the coexisting
  attractors, the margins in rad/s and N and the monostable edges, from ``--file`` or the
  shipped map for the rig, pipe count and controller; where there is none, from the closed
  forms and the stick-slip window computed at this setpoint alone.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..cli_args import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    ArgumentRangeError,
    check,
    check_increasing,
    non_negative_float,
    positive_float,
)
from ..cli_simulate import gain_argument, rig_argument
from ..model import CONTROLLERS, DRIVE_MODES, ParameterError, Rig, SpeedPoint, override_rig
from ..model.parameters import RPM_PER_RAD_S
from ..model.top_drive import TopDrive
from ..output import text_stream, write_json
from ..progress_bar import ProgressDisplay
from ..resources import config_file
from .boundary_file import BoundaryFileMissingError
from .parallel import Executor, run_tasks
from .periodic.speed_limits import speed_stick_slip_window
from .progress import ProgressCallback
from .provenance import Provenance
from .speed_boundary_compute import (
    SHIPPED_SPEED_MAPS,
    SpeedMapRange,
    compute_speed_boundaries,
    speed_boundary_name,
)
from .speed_boundary_file import SpeedBoundaryKey, read_speed_boundaries, write_speed_boundaries
from .speed_boundary_model import SpeedBoundaries, SpeedWindowSamples
from .speed_boundary_plot import plot_speed_maps
from .speed_verification import proposed_starts, reached_regime

TORQUE_ONLY_FLAGS = (("--eps", "eps"), ("--ups", "ups"), ("--eps-range", "eps_range"),
                     ("--search-fractions", "search_fractions"), ("--mark", "mark"))


def speed_rig(args: argparse.Namespace) -> Rig:
    """The ``--rig`` (required with ``--drive speed``), with ``--n`` as its pipe count; the
    torque drive's flags are refused, naming each."""
    for flag, name in TORQUE_ONLY_FLAGS:
        check(
            getattr(args, name, None) in (None, []), flag,
            "only with --drive torque (the speed map's commands are --speed-rad-s and --wob-n)",
        )
    check(args.rig is not None, "--rig", "required with --drive speed (a file or a name)")
    rig: Rig = args.rig
    if args.n is not None:
        counts = args.n if isinstance(args.n, list) else [args.n]
        check(len(counts) == 1, "--n", "one pipe count with --drive speed")
        rig = override_rig(rig, {"pipe_elements": counts[0]})
    return rig


def speed_top_drive(rig: Rig, controller: str, gains: list[tuple[str, float]] | None) -> TopDrive:
    """The rig's top drive under ``controller`` with the ``--gain`` overrides."""
    try:
        return rig.design_top_drive(controller, dict(gains or []))  # type: ignore[arg-type]
    except ParameterError as error:
        raise ArgumentRangeError(f"argument --gain: {error}") from None


def shipped_speed_map(rig: Rig, controller: str) -> Path:
    """Where the shipped map of this rig, pipe count and controller is installed."""
    n = rig.model_parameters().n_pipes
    return config_file("boundaries", speed_boundary_name(rig.name, n, controller))


def _plane(args: argparse.Namespace, rig: Rig) -> SpeedMapRange:
    n = rig.model_parameters().n_pipes
    shipped = SHIPPED_SPEED_MAPS.get((rig.name, n))
    if shipped is None:
        check(
            args.setpoint_rpm is not None and args.wob_range_n is not None, "--setpoint-rpm",
            f"no shipped map for rig {rig.name!r} with n = {n}: give --setpoint-rpm and "
            "--wob-range-n",
        )
    speeds = args.setpoint_rpm or shipped.setpoint_rpm  # type: ignore[union-attr]
    wobs = args.wob_range_n or shipped.wob_n  # type: ignore[union-attr]
    samples = args.samples or (shipped.samples if shipped is not None else 16)
    try:
        return SpeedMapRange(
            check_increasing("--setpoint-rpm", speeds), check_increasing("--wob-range-n", wobs),
            samples,
        )
    except ParameterError as error:
        raise ArgumentRangeError(f"argument --setpoint-rpm/--wob-range-n: {error}") from None


MapTask = tuple[Rig, TopDrive, SpeedMapRange, bool, str]
"""The rig, its top drive, the plane, whether with the stick-slip windows, the command."""


def _map_task(task: MapTask, progress: ProgressCallback | None = None) -> SpeedBoundaries:
    """One controller's map (a task for :func:`.parallel.run_tasks`)."""
    rig, top_drive, plane, with_stick_slip, command = task
    return compute_speed_boundaries(
        rig, top_drive, plane, with_stick_slip=with_stick_slip, progress=progress,
        command=command,
    )


def _compute_maps(
    tasks: list[MapTask], workers: int, progress: ProgressCallback
) -> dict[int, SpeedBoundaries]:
    """The maps by task index. One map is computed here, its setpoints counted as they are
    done; several run on ``workers`` processes, each map's setpoints counted when it
    arrives (in this process). Ctrl-C keeps the maps that are complete."""
    if len(tasks) == 1:
        return {0: _map_task(tasks[0], progress)}
    executor = Executor(local="processes", workers=workers)
    counted = [task[2].samples if task[3] else 0 for task in tasks]
    total, done = sum(counted), 0
    maps: dict[int, SpeedBoundaries] = {}
    if total:
        progress(0, total, f"{len(tasks)} maps on {executor.describe()}")
    try:
        for index, boundaries in run_tasks(_map_task, tasks, executor):
            maps[index] = boundaries
            done += counted[index]
            if total:
                progress(done, total, f"{tasks[index][1].controller}: map done")
    except KeyboardInterrupt:
        pass  # the caller says which maps are missing
    return maps


def run_speed_boundaries(args: argparse.Namespace) -> int:
    """``boundaries --drive speed``."""
    rig = speed_rig(args)
    controllers = list(dict.fromkeys(args.controller or ["stiff_pi"]))
    several = len(controllers) > 1
    check(
        not several or "{controller}" in args.out, "--out",
        f"with several --controller it must contain '{{controller}}', got {args.out!r}",
    )
    plane = _plane(args, rig)
    command = " ".join(["drillstring-twin", *sys.argv[1:]]) if sys.argv else ""
    tasks = [
        (rig, speed_top_drive(rig, c, args.gain), plane, not args.closed_form_only, command)
        for c in controllers
    ]
    started = time.perf_counter()
    with ProgressDisplay("boundaries", "setpoints", enabled=not args.quiet) as progress:
        found = _compute_maps(tasks, args.workers or min(len(tasks), 2), progress)
    maps = {controllers[index]: boundaries for index, boundaries in found.items()}
    interrupted = len(maps) < len(controllers)
    if interrupted:
        print("interrupted: writing the maps that are complete", file=sys.stderr)
    for controller in controllers:
        if controller not in maps:
            continue
        boundaries = maps[controller]
        path = write_speed_boundaries(boundaries, args.out.replace("{controller}", controller))
        interrupted |= boundaries.provenance.interrupted
        print(f"{controller}: wrote {path} (complete: {boundaries.complete})", file=sys.stderr)
    if args.plot and maps:
        shown = [maps[c] for c in controllers if c in maps]
        print(f"plot: {plot_speed_maps(shown, args.plot)}", file=sys.stderr)
    print(f"total time {time.perf_counter() - started:.1f} s", file=sys.stderr)
    return EXIT_INTERRUPTED if interrupted else EXIT_OK


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _direct_map(rig: Rig, top_drive: TopDrive, point: SpeedPoint) -> SpeedBoundaries:
    """The closed forms and the stick-slip window at this setpoint alone (no map)."""
    scale = rig.si_scale()
    params = rig.model_parameters()
    eps_range = (0.0, 4.0 * point.eps)
    bare = SpeedBoundaries(
        rig.name, params, scale, top_drive, (point.setpoint, point.setpoint), eps_range,
        None, Provenance.now("region --drive speed", {}),
    )
    bounds = (max(0.02 * point.eps, 1e-6), eps_range[1])
    window = speed_stick_slip_window(bare.system, point.setpoint, bounds)
    grid = np.array([point.setpoint])

    def value(found: float | None) -> np.ndarray:
        return np.array([math.nan if found is None else found])

    samples = SpeedWindowSamples(
        grid, value(window.f2), value(window.grsl), value(window.top), (window.status,),
        (window.message,), "analysis.periodic.speed_stick_slip_window at this setpoint",
    )
    return SpeedBoundaries(
        rig.name, params, scale, top_drive, bare.setpoint_range, eps_range, samples,
        bare.provenance,
    )


def _speed_map_for(
    args: argparse.Namespace, rig: Rig, top_drive: TopDrive, point: SpeedPoint
) -> tuple[SpeedBoundaries, str]:
    """The map to answer from, and where it came from."""
    key = SpeedBoundaryKey(rig.name, rig.model_parameters(), top_drive)
    if args.file:
        check(len(args.file) == 1, "--file", "one closed-loop map with --drive speed")
    path = Path(args.file[0]) if args.file else shipped_speed_map(rig, top_drive.controller)
    try:
        return read_speed_boundaries(path, key), str(path)
    except BoundaryFileMissingError:
        if args.file:
            raise
    return _direct_map(rig, top_drive, point), "computed at this setpoint (no shipped map)"


def _margin_rows(boundaries: SpeedBoundaries, point: SpeedPoint) -> list[dict[str, Any]]:
    scale = boundaries.si_scale
    rows = []
    for margin in boundaries.margins(point.setpoint, point.eps):
        speed = margin.speed_margin_rad_s(scale)
        rows.append({
            "curve": margin.curve,
            "wob_margin": _finite(margin.wob_margin),
            "speed_margin": _finite(margin.speed_margin),
            "wob_margin_n": _finite(margin.wob_margin_n(scale)),
            "speed_margin_rad_s": _finite(speed),
            "speed_margin_rpm": _finite(speed * RPM_PER_RAD_S),
        })
    return rows


def run_speed_region(args: argparse.Namespace) -> int:
    """``region --drive speed``."""
    rig = speed_rig(args)
    check(args.speed_rad_s is not None, "--speed-rad-s", "required with --drive speed")
    check(args.wob_n is not None, "--wob-n", "required with --drive speed")
    controller = (args.controller or ["stiff_pi"])
    check(len(controller) == 1, "--controller", "one controller for region")
    top_drive = speed_top_drive(rig, controller[0], args.gain)
    scale = rig.si_scale()
    point = SpeedPoint(scale.speed_from_si(args.speed_rad_s), scale.wob_from_si(args.wob_n))
    boundaries, source = _speed_map_for(args, rig, top_drive, point)
    region = boundaries.region(point.setpoint, point.eps)
    edge_wob = boundaries.monostable_rotation_wob(point.setpoint)
    try:
        edge_speed = boundaries.monostable_rotation_setpoint(point.setpoint, point.eps)
    except ParameterError:
        edge_speed = None
    report: dict[str, Any] = {
        "drive_mode": "speed",
        "rig": rig.name,
        "n_pipes": boundaries.n_pipes,
        "controller": top_drive.controller,
        "speed_rad_s": args.speed_rad_s,
        "speed_rpm": args.speed_rad_s * RPM_PER_RAD_S,
        "wob_n": args.wob_n,
        "source": source,
        "region": region.name,
        "coexisting_attractors": sorted(region.attractors),
        "monostable_rotation_wob_n": None if edge_wob is None else scale.wob_to_si(edge_wob),
        "monostable_rotation_speed_rad_s": None
        if edge_speed is None else scale.speed_to_si(edge_speed),
        "margins": _margin_rows(boundaries, point),
    }
    if args.verify:
        starts = proposed_starts(boundaries.system, point, region.attractors, scale)
        report["verification"] = {
            label: reached_regime(boundaries.system, point, start, scale).value
            for label, start in starts.items()
        }
    if args.json:
        write_json(report, args.json)
    _print_region(report, text_stream(args.json))
    return EXIT_OK


def _print_region(report: dict[str, Any], out: TextIO) -> None:
    print(
        f"{report['rig']} (n = {report['n_pipes']}), {report['controller']}, "
        f"{report['speed_rpm']:.1f} rpm, {report['wob_n'] / 1e3:.2f} kN: {report['region']}",
        file=out,
    )
    print(f"  map: {report['source']}", file=out)
    print(
        f"  coexisting attractors: {', '.join(report['coexisting_attractors']) or 'none'}",
        file=out,
    )
    for key, text, factor, unit in (
        ("monostable_rotation_wob_n", "only rotation at WOB up to", 1e-3, "kN"),
        ("monostable_rotation_speed_rad_s", "only rotation from the setpoint",
         RPM_PER_RAD_S, "rpm"),
    ):
        value = report[key]
        shown = "none in the map" if value is None else f"{value * factor:.2f} {unit}"
        print(f"  {text}: {shown}", file=out)
    print("  margins (commands minus curve): WOB at this setpoint, setpoint at this WOB", file=out)
    for row in report["margins"]:
        wob = "n/a" if row["wob_margin_n"] is None else f"{row['wob_margin_n'] / 1e3:+.2f} kN"
        speed = "n/a" if row["speed_margin_rpm"] is None else f"{row['speed_margin_rpm']:+.2f} rpm"
        print(f"    {row['curve']:<5} WOB {wob:>12}  speed {speed:>12}", file=out)
    for label, reached in report.get("verification", {}).items():
        print(f"  proposed start for {label} reaches {reached}", file=out)


def add_speed_arguments(parser: argparse.ArgumentParser, region: bool) -> None:
    """The ``--drive speed`` options of ``boundaries`` (``region=False``) or ``region``."""
    parser.add_argument(
        "--drive", choices=DRIVE_MODES, default="torque",
        help="torque: the paper's maps in (eps, ups) (default); speed: the top drive's "
        "speed loop, maps in (setpoint, WOB) for --rig and --controller",
    )
    parser.add_argument("--rig", type=rig_argument, help="--drive speed: a rig file or name")
    parser.add_argument(
        "--controller", choices=CONTROLLERS, nargs="+",
        help="--drive speed: the speed loop, default stiff_pi"
        + ("" if region else " (several: one file each)"),
    )
    parser.add_argument(
        "--gain", type=gain_argument, action="append", metavar="NAME=VALUE",
        help="--drive speed: override one gain of the controller",
    )
    if region:
        parser.add_argument("--speed-rad-s", type=non_negative_float, metavar="W",
                            help="--drive speed: the speed setpoint in rad/s")
        parser.add_argument("--wob-n", type=non_negative_float, metavar="F",
                            help="--drive speed: the weight on bit in N")
        return
    parser.add_argument(
        "--setpoint-rpm", type=positive_float, nargs=2, metavar=("A", "B"),
        help="--drive speed: setpoints of the map in rpm (default: the shipped map's)",
    )
    parser.add_argument(
        "--wob-range-n", type=positive_float, nargs=2, metavar=("A", "B"),
        help="--drive speed: WOB range of the map in N (default: the shipped map's)",
    )
