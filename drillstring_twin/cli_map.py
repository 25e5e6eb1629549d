"""Subcommand ``map`` of the ``drillstring-twin`` command: the region map of a pipe count
as a PNG (:mod:`.region_map`), with a recorded run's path through the command plane.

``map --n N --png FILE [--boundaries PATH] [--bag BAG [--namespace NS]] [--size W H]
[--wob-range-n A B] [--torque-range-nm A B]`` draws the torque plane (Fig. 8 in SI) from
the boundary files at ``--boundaries`` (default: the shipped ones; pipe counts without a
file are interpolated). ``--drive speed --rig R [--controller C] [--gain NAME=VALUE]`` draws
the closed loop's (setpoint, WOB) plane of that rig and controller from its map there.

With ``--bag`` the commands in force over the recording are the path: the first operating
point from the simulator's ``/diagnostics`` (when it precedes the first command), then a
point after every ``cmd/wob`` and ``cmd/surface_torque`` (or ``cmd/surface_speed``)
message; the start is a hollow square, the end the operating point's disc, and the
advisor's last recommendation, if recorded, the star. ``--n`` may then be left out: the
bag's pipe count (its first ``joint_states`` names) is used. A bag of another pipe count
than ``--n`` is drawn on the ``--n`` map, with a warning. A speed-driven bag (it holds
``cmd/surface_speed``) selects ``--drive speed``; without ``--rig`` its twin (rig, string,
top drive) comes from its ``/diagnostics``. Non-finite commands (which the simulator
refuses) are left out, with a warning. A missing or damaged bag, or one without commands,
is a one-line error with exit code 2; messages go to standard error.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .cli_args import (
    EXIT_OK,
    ArgumentRangeError,
    check,
    check_increasing,
    non_negative_float,
    positive_int,
)

Point = tuple[float, float]
TORQUE, SPEED = "torque", "speed"
START_KEYS = {TORQUE: ("wob_n", "surface_torque_nm"), SPEED: ("wob_n", "setpoint_command_rad_s")}
"""The /diagnostics keys of the operating point in force (the simulator's regime and top
drive statuses)."""
RECOMMENDED_TOPICS = {TORQUE: "advisor/recommended_surface_torque",
                      SPEED: "advisor/recommended_surface_speed"}
RECOMMENDED_WOB_TOPIC = "advisor/recommended_wob"


class BagInputError(ValueError):
    """The bag holds nothing to draw (exit code 2; a bag that cannot be read is a
    BagError, exit code 1, as for the ``bag`` subcommands)."""


@dataclass
class RunPath:
    """What a bag tells about a run in the command plane."""

    drive: str
    points: list[Point]  # (WOB in N, surface torque in N m or setpoint in rad/s)
    n_pipes: int | None  # from the first joint_states names; None without joint_states
    recommended: Point | None
    published: dict[str, str] = field(default_factory=dict)  # the twin's model status
    notes: list[str] = field(default_factory=list)


def _first_values(reader: Any, path: Path, keys: Sequence[str]) -> tuple[int, dict[str, float]]:
    """The log time and the values of the first /diagnostics message holding every key."""
    from .bags.reading import DIAGNOSTICS, deserialize, find_connections, iterate

    for connection, log_ns, raw in iterate(reader, path, find_connections(reader, DIAGNOSTICS)):
        found = {item.key: item.value for status in deserialize(
            reader, path, connection, raw).status for item in status.values if item.key in keys}
        if len(found) == len(keys):
            try:
                values = {key: float(text) for key, text in found.items()}
            except ValueError:
                continue
            if all(math.isfinite(v) for v in values.values()):
                return log_ns, values
    return -1, {}


def _pipe_count(reader: Any, path: Path, namespace: str | None) -> int | None:
    """The pipe count of the first joint_states message (None if there is none)."""
    from .bags.reading import JOINT_STATES, deserialize, find_connections, iterate
    from .model.pipes import pipe_count

    for connection, _, raw in iterate(reader, path, find_connections(reader, JOINT_STATES,
                                                                       namespace)):
        return pipe_count(list(deserialize(reader, path, connection, raw).name))
    return None


def _path(events: list[tuple[int, int, float]], start: tuple[int, dict[str, float]],
          keys: tuple[str, str], notes: list[str]) -> list[Point]:
    """The commands in force after each event ``(log time, axis, value)`` (axis 0: WOB, 1:
    the drive), from the start values where they precede the axis's first command."""
    start_ns, values = start
    state: list[float | None] = [None, None]
    for axis in (0, 1):
        first = min((t for t, a, _ in events if a == axis), default=None)
        if values and (first is None or start_ns < first):
            state[axis] = values[keys[axis]]
    points: list[Point] = []
    if state[0] is not None and state[1] is not None:
        points.append((state[0], state[1]))
    skipped = 0
    for _, axis, value in sorted(events):
        if not math.isfinite(value):
            skipped += 1
            continue
        state[axis] = value
        if state[0] is not None and state[1] is not None:
            points.append((state[0], state[1]))
    if skipped:
        notes.append(f"{skipped} non-finite command(s) left out (the simulator refuses them)")
    return points


def read_run_path(path: Path, namespace: str | None = None) -> RunPath:
    """The run's path through its command plane; BagInputError if there is none,
    BagError if the bag cannot be read."""
    from .analysis.twin_inputs import RIG_FIELD, TOP_DRIVE_LIMITS, TOP_DRIVE_PREFIX
    from .bags.reading import (
        SURFACE_SPEED_COMMAND,
        SURFACE_TORQUE_COMMAND,
        WOB_COMMAND,
        open_bag,
        read_diagnostic_values,
        read_scalar,
    )
    from .model import ModelParameters, SIScale
    from .model.top_drive import GAIN_NAMES

    twin_keys = {  # what the simulator's model parameters status publishes (speed_twin)
        *(f.name for group in (ModelParameters, SIScale) for f in fields(group)), RIG_FIELD,
        *(TOP_DRIVE_PREFIX + name for name in (*GAIN_NAMES, "controller", *TOP_DRIVE_LIMITS)),
    }
    with open_bag(path) as reader:  # BagError if it cannot be read
        speed = read_scalar(reader, path, SURFACE_SPEED_COMMAND, namespace)
        drive = SPEED if speed.value.size else TORQUE
        series = {0: read_scalar(reader, path, WOB_COMMAND, namespace),
                  1: speed if drive == SPEED else read_scalar(
                      reader, path, SURFACE_TORQUE_COMMAND, namespace)}
        recommended = [read_scalar(reader, path, name, namespace).value
                       for name in (RECOMMENDED_WOB_TOPIC, RECOMMENDED_TOPICS[drive])]
        start = _first_values(reader, path, START_KEYS[drive])
        n_pipes = _pipe_count(reader, path, namespace)
        published = read_diagnostic_values(reader, path, twin_keys)
    events = [(int(t), axis, float(v)) for axis, s in series.items()
              for t, v in zip(s.log_ns, s.value, strict=True)]
    if not events:
        raise BagInputError(
            f"{path} holds no commands ({WOB_COMMAND}, {SURFACE_TORQUE_COMMAND} or "
            f"{SURFACE_SPEED_COMMAND}): no path to draw"
        )
    notes: list[str] = []
    points = _path(events, start, START_KEYS[drive], notes)
    if not points:
        raise BagInputError(
            f"{path}: the commands never give both the WOB and the "
            f"{'setpoint' if drive == SPEED else 'surface torque'} (and /diagnostics has no "
            "operating point): no path to draw"
        )
    last = (float(recommended[0][-1]), float(recommended[1][-1])) if all(
        r.size for r in recommended) else None
    if last is not None and not all(math.isfinite(v) for v in last):
        last = None
    return RunPath(drive, points, n_pipes, last, published, notes)


def _warn(message: str) -> None:
    print(f"drillstring-twin map: {message}", file=sys.stderr)


def _torque_map(args: argparse.Namespace, run: RunPath | None, size: tuple[int, int]) -> Any:
    """The torque plane's RegionMap for ``--n`` (or the bag's pipe count)."""
    from .analysis.advice import BoundaryLibrary
    from .analysis.twin_inputs import check_twin_model, model_values
    from .model import ModelParameters
    from .region_map import RegionMap

    for flag, value in (("--rig", args.rig), ("--controller", args.controller),
                        ("--gain", args.gain)):
        check(value is None, flag, "only with --drive speed")
    n: int | None = args.n if args.n is not None else (run.n_pipes if run is not None else None)
    if n is None:
        raise ArgumentRangeError("argument --n: " + (
            "required (the bag has no joint_states to tell the pipe count)"
            if run is not None else "required without --bag"))
    boundaries = BoundaryLibrary(args.boundaries, ModelParameters(n_pipes=n)).select(n).boundaries
    interpolation = boundaries.interpolation
    notes = [] if interpolation is None else [
        f"interpolated between n = {interpolation.from_pipes[0]} and "
        f"{interpolation.from_pipes[1]}"]
    reference = model_values(boundaries.params, boundaries.si_scale)
    published = {k: v for k, v in (run.published if run else {}).items() if k in reference}
    if published:  # the bag holds the simulator's model parameters status
        found = check_twin_model(published, "the bag's /diagnostics",
                                 {"boundary files": reference})
        if found.differences:
            _warn(f"warning: the bag's twin differs from the boundary files: {found.summary()}")
    ranges = {name: check_increasing(flag, value) for name, flag, value in (
        ("wob_range_n", "--wob-range-n", args.wob_range_n),
        ("torque_range_nm", "--torque-range-nm", args.torque_range_nm)) if value is not None}
    return RegionMap.for_torque(boundaries, boundaries.si_scale, size=size, **ranges,
                                note="; ".join(notes + _bag_notes(args, run)))


def _speed_twin(args: argparse.Namespace, run: RunPath | None) -> Any:
    """The speed-driven twin whose map is drawn: ``--rig`` (``--n``, ``--controller``,
    ``--gain``), else the bag's."""
    from .analysis.cli_speed_regions import speed_rig, speed_top_drive
    from .analysis.twin_inputs import RIG_FIELD, SpeedTwin, speed_twin
    from .model import ParameterError

    if args.rig is None and run is not None and RIG_FIELD in run.published:
        check(args.n is None and args.controller is None and not args.gain, "--rig",
              "required with --n, --controller or --gain (the bag's twin is used without)")
        try:
            return speed_twin(run.published)
        except ParameterError as error:
            raise ArgumentRangeError(
                f"argument --rig: required, the bag's /diagnostics does not give its twin: "
                f"{error}") from None
    if args.n is None and run is not None and run.n_pipes is not None:
        args = argparse.Namespace(**{**vars(args), "n": run.n_pipes})  # the bag's string
    rig = speed_rig(args)
    top_drive = speed_top_drive(rig, args.controller or "stiff_pi", args.gain)
    return SpeedTwin(rig.name, rig.model_parameters(), rig.si_scale(), top_drive)


def _speed_map(args: argparse.Namespace, run: RunPath | None, size: tuple[int, int]) -> Any:
    """The closed-loop plane's RegionMap of the twin of :func:`_speed_twin`."""
    from .analysis.speed_advice import SpeedBoundaryLibrary
    from .analysis.speed_boundary_compute import speed_boundary_path
    from .region_map import RegionMap

    for flag, value in (("--wob-range-n", args.wob_range_n),
                        ("--torque-range-nm", args.torque_range_nm)):
        check(value is None, flag, "only with --drive torque (the speed map's own ranges)")
    twin = _speed_twin(args, run)
    path = Path(args.boundaries)
    named = speed_boundary_path(path, twin.rig_name, twin.params.n_pipes,
                                twin.top_drive.controller)
    selection = SpeedBoundaryLibrary(named if named.is_file() else path).select(twin)
    return RegionMap.for_speed(selection.boundaries, size=size, note="; ".join(
        _bag_notes(args, run)))


def _bag_notes(args: argparse.Namespace, run: RunPath | None) -> list[str]:
    if run is None:
        return []
    note = f"path of {Path(args.bag).name}: start (square) to end (disc)"
    return [note if run.n_pipes is None or args.n in (None, run.n_pipes)
            else f"{note}, a run with n = {run.n_pipes}"]


def _run_map(args: argparse.Namespace) -> int:
    from .resources import config_file

    size = (args.size[0], args.size[1])
    run = read_run_path(Path(args.bag), args.namespace) if args.bag else None
    drive = args.drive or (run.drive if run is not None else TORQUE)
    if run is not None:
        check(run.drive == drive, "--drive", f"the bag is a {run.drive}-driven run "
              f"({'cmd/surface_speed' if run.drive == SPEED else 'cmd/surface_torque'})")
        if args.n is not None and run.n_pipes is not None and run.n_pipes != args.n:
            _warn(f"warning: the bag's run has n = {run.n_pipes} pipes (joint_states); "
                  f"drawing its path on the map of --n {args.n}")
        for note in run.notes:
            _warn(f"warning: {note}")
    if args.boundaries is None:
        args.boundaries = config_file("boundaries")
    region_map = (_speed_map if drive == SPEED else _torque_map)(args, run, size)
    if run is None:
        picture = region_map.png()
    else:
        picture = region_map.png(run.points, current=run.points[-1],
                                 recommended=run.recommended, start=run.points[0])
    out = Path(args.png)
    out.write_bytes(picture)
    path_text = "" if run is None else f", the path of {len(run.points)} commands"
    _warn(f"wrote {out} ({region_map.title}{path_text})")
    return EXIT_OK


def register_cli(subparsers: Any, epilog: str = "") -> None:
    """Add ``map`` to the ``drillstring-twin`` parser."""
    from .cli_simulate import gain_argument, rig_argument
    from .model import CONTROLLERS, DRIVE_MODES

    parser = subparsers.add_parser(
        "map", help="the region map of a pipe count as a PNG, with a bag's path overlaid",
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--n", type=positive_int,
                        help="pipe count (default with --bag: the bag's)")
    parser.add_argument("--png", required=True, metavar="FILE", help="the picture to write")
    parser.add_argument("--bag", metavar="BAG", help="overlay this recorded run's path")
    parser.add_argument("--namespace", help="namespace of the twin's topics in the bag")
    parser.add_argument("--boundaries", type=Path, metavar="PATH",
                        help="boundary file or directory (default: the shipped ones)")
    parser.add_argument("--size", type=positive_int, nargs=2, default=[800, 600],
                        metavar=("W", "H"), help="picture size in pixels (default 800 600)")
    parser.add_argument("--wob-range-n", type=non_negative_float, nargs=2, metavar=("A", "B"),
                        help="--drive torque: WOB axis in N (default: the files' range)")
    parser.add_argument("--torque-range-nm", type=non_negative_float, nargs=2,
                        metavar=("A", "B"), help="--drive torque: torque axis in N m")
    parser.add_argument(
        "--drive", choices=DRIVE_MODES,
        help="torque: the (WOB, surface torque) plane (default); speed: the speed loop's "
        "(setpoint, WOB) plane of --rig and --controller (default with --bag: the bag's)",
    )
    parser.add_argument("--rig", type=rig_argument,
                        help="--drive speed: a rig file or name (default with --bag: the bag's)")
    parser.add_argument("--controller", choices=CONTROLLERS,
                        help="--drive speed: the speed loop, default stiff_pi")
    parser.add_argument("--gain", type=gain_argument, action="append", metavar="NAME=VALUE",
                        help="--drive speed: override one gain of the controller")
    parser.set_defaults(func=_run_map)

