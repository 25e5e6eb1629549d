"""The main job (``./run.sh``): simulator, advisor, recorder and a scenario, as processes.

The recorder records every topic of the run to a bag (``--bag``), which is summarised and
plotted (Fig. 3 style, with the regime bands) once the run is over.

The advisor (advisory only) follows the twin and, when stopped, prints the changes of its
advisory's level and region at the twin's time (and writes them beside the scenario's
summary).
The simulator starts paused with the scenario's simulator parameters and initial commands;
the scenario resumes it, plays its profile on simulated time and prints the regimes the
twin passed through. The real-time factor is chosen so that the profile takes about
``--wall-time`` seconds; the simulator publishes at :data:`JOB_PUBLISH_RATE_HZ` and the
scenario commands at :data:`JOB_COMMAND_RATE_HZ` (simulated time), which keeps the job
well inside 2 cores (``bench/bench_main_job.py``). The job ends when every *finishing*
process (the scenario) has exited; the other processes (the simulator, and whatever is
added to :func:`job_processes`, e.g. an advisor or a recorder) then get SIGINT. Children's
output is forwarded, each line prefixed with the process name. Exit status 0 when every
process exited with 0.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from ..resources import config_file
from .scenario_profile import ProfileError, ScenarioProfile, resolve_profile

STOP_TIMEOUT_S = 15.0
"""Wall seconds a process gets to exit after SIGINT before it is terminated."""

JOB_PUBLISH_RATE_HZ = 20.0
"""The simulator's state rate in the job (Hz of simulated time; a profile's ``simulator:``
or ``-p publish_rate_hz:=...`` overrides it). At the job's real-time factor of about 17,
the simulator's 100 Hz default would be 1.7 kHz of /clock, joint_states and bit_torque
in wall time for the recorder, the advisor and the scenario, more than the 2 cores can
serve; 20 Hz gives the same regime sequence through the Fig. 4 window (to within 0.1 s
of the change times) and 20 samples per simulated second in the bag and its plot."""

JOB_COMMAND_RATE_HZ = 5.0
"""The scenario's command rate in the job (Hz of simulated time; its default is 10). Every
command pair wakes the simulator, the advisor and the recorder: at 5 Hz the WOB ramps of
the packaged profiles move 3 N per command, and the regime sequence is the same as at
10 Hz (to within 0.1 s)."""


@dataclass(frozen=True)
class JobProcess:
    """A process of the job; the job ends when every ``finishes`` process has exited."""

    name: str
    argv: list[str]
    finishes: bool = False


def _module(module: str, *ros_args: str) -> list[str]:
    """``python -P -m drillstring_twin.nodes.<module> --ros-args ...`` (-P: the installed
    package, not a source tree in the working directory)."""
    return [sys.executable, "-P", "-m", f"drillstring_twin.nodes.{module}", "--ros-args", *ros_args]


def _parameter(name: str, value: bool | int | float | str) -> list[str]:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = repr(value)  # keeps the decimal point: a double stays a double
    elif value == "":
        text = "''"  # YAML's empty string: `name:=` alone does not parse
    else:
        text = str(value)
    return ["-p", f"{name}:={text}"]


def simulator_arguments(
    profile: ScenarioProfile, real_time_factor: float, overrides: Sequence[str]
) -> list[str]:
    """``--ros-args`` of the simulator: the config file, the job's publish rate, the
    profile's parameters and initial commands, the pacing, and the user's ``name:=value``
    overrides (last wins)."""
    torque, wob = profile.commands_at(0.0)
    values: dict[str, bool | int | float | str] = {
        "publish_rate_hz": JOB_PUBLISH_RATE_HZ,
        **profile.simulator,
        "initial_surface_torque_nm": torque,
        "initial_wob_n": wob,
        "real_time_factor": real_time_factor,
        "start_paused": True,
        "publish_clock": True,
    }
    arguments = ["--params-file", str(config_file("simulator.yaml"))]
    for name, value in values.items():
        arguments += _parameter(name, value)
    for override in overrides:
        arguments += ["-p", override]
    return arguments


def advisor_arguments(
    profile: ScenarioProfile, overrides: Sequence[str], summary_json: str
) -> list[str]:
    """``--ros-args`` of the advisor: the simulator's config file, the profile's and the
    user's values of the parameters the two nodes share (model, SI scales, limits, initial
    commands), and where to write what it said. (No ``use_sim_time``: advisory only, and
    /clock at the job's real-time factor would cost it a large share of a core.)"""
    from .advisor_config import ADVISOR_SPECS

    torque, wob = profile.commands_at(0.0)
    shared = {k: v for k, v in profile.simulator.items() if k in ADVISOR_SPECS}
    values = {**shared, "initial_surface_torque_nm": torque, "initial_wob_n": wob,
              "summary_json": summary_json}
    arguments = ["--params-file", str(config_file("simulator.yaml"))]
    for name, value in values.items():
        arguments += _parameter(name, value)
    for override in overrides:
        if override.split(":=", 1)[0] in ADVISOR_SPECS:
            arguments += ["-p", override]
    return arguments


def _advisor_summary(summary_json: str) -> str:
    """Where the advisor writes what it said: beside the scenario's summary ('' for none)."""
    return str(Path(summary_json).with_name("advisor_summary.json")) if summary_json else ""


def job_processes(
    profile_path: Path,
    profile: ScenarioProfile,
    real_time_factor: float,
    summary_json: str,
    simulator_overrides: Sequence[str] = (),
    bag: Path | None = None,
    live_view_port: int | None = None,
) -> list[JobProcess]:
    """The processes of the main job (add new nodes here). With ``bag``, a recorder records
    every topic of the twin there, and the scenario starts only once the recorder and the
    advisor subscribe to the commands and the joint states. With ``live_view_port``, the
    live view serves the run to Foxglove on 127.0.0.1 at that port (the scenario does not
    wait for it)."""
    simulator = simulator_arguments(profile, real_time_factor, simulator_overrides)
    advisor = advisor_arguments(profile, simulator_overrides, _advisor_summary(summary_json))
    recorders = [] if bag is None else [
        JobProcess("recorder", _module("recorder", *_parameter("output", str(bag))))
    ]
    listeners = 1 + len(recorders)  # the advisor and the recorder, besides the simulator
    viewers = [] if live_view_port is None else [
        JobProcess("live_view", _module("live_view", *_parameter("port", live_view_port)))
    ]
    return [
        *recorders,
        *viewers,
        JobProcess("simulator", _module("simulator", *simulator)),
        JobProcess("advisor", _module("advisor", *advisor)),  # prints what it said at exit
        JobProcess(
            "scenario",
            _module(
                "scenario",
                *_parameter("use_sim_time", True),
                *_parameter("profile", str(profile_path)),
                *_parameter("command_rate_hz", JOB_COMMAND_RATE_HZ),
                *_parameter("summary_json", summary_json),
                *_parameter("min_command_subscribers", 1 + listeners),
                *_parameter("min_state_subscribers", listeners),
            ),
            finishes=True,
        ),
    ]


def _report_bag(bag: Path, out: IO[str]) -> int:
    """After the run: summarise the recorded bag and plot it beside it; 0, or 1 on failure."""
    from drillstring_twin.bags import BagError
    from drillstring_twin.bags.info import bag_info
    from drillstring_twin.bags.plot import plot_bag

    try:
        info = bag_info(bag)
        png, _ = plot_bag(bag, bag.with_suffix(".png"))
    except (BagError, OSError) as error:
        out.write(f"main job: the recorded bag is not usable: {error}\n")
        return 1
    counts = ", ".join(f"{topic.name} {topic.message_count}" for topic in info.topics)
    out.write(
        f"main job: recorded {info.message_count} messages over {info.duration_s:.1f} s "
        f"({counts})\nmain job: bag {bag}\nmain job: plot {png}\n"
    )
    return 0


def _forward(prefix: str, stream: IO[str], out: IO[str], lock: threading.Lock) -> None:
    for line in stream:
        with lock:
            out.write(prefix + line)
            out.flush()


def _wait_for_finishers(
    running: Sequence[tuple[JobProcess, subprocess.Popen[str]]], timeout_s: float, out: IO[str]
) -> int:
    """Wait until every finishing process has exited: 0, or 1 on a timeout or early exit."""
    deadline = time.monotonic() + timeout_s
    while any(spec.finishes and child.poll() is None for spec, child in running):
        early = [
            spec.name for spec, child in running if not spec.finishes and child.poll() is not None
        ]
        if early:
            out.write(f"main job: {', '.join(early)} exited early\n")
            return 1
        if time.monotonic() > deadline:
            out.write(f"main job: timed out after {timeout_s:.0f} s\n")
            return 1
        time.sleep(0.1)
    return 0


def run_job(processes: Sequence[JobProcess], timeout_s: float, out: IO[str] = sys.stdout) -> int:
    """Start the processes, wait for the finishing ones, stop the rest; the exit status."""
    lock = threading.Lock()
    running: list[tuple[JobProcess, subprocess.Popen[str]]] = []
    forwarders = []
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    try:
        for spec in processes:
            child = subprocess.Popen(
                spec.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
            )
            running.append((spec, child))
            # stdout (reports) as it is; stderr (the ROS log) prefixed with the process name
            for prefix, stream in (("", child.stdout), (f"[{spec.name}] ", child.stderr)):
                assert stream is not None
                forwarder = threading.Thread(
                    target=_forward, args=(prefix, stream, out, lock), daemon=True
                )
                forwarder.start()
                forwarders.append(forwarder)
        status = _wait_for_finishers(running, timeout_s, out)
    except KeyboardInterrupt:
        out.write("main job: interrupted\n")
        status = 130
    finally:
        for _, child in running:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for spec, child in running:
            try:
                child.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                out.write(f"main job: {spec.name} did not stop on SIGINT; terminating it\n")
                child.terminate()
                child.wait(timeout=STOP_TIMEOUT_S)
        for forwarder in forwarders:
            forwarder.join(timeout=2.0)
    for spec, child in running:
        if child.returncode != 0:
            out.write(f"main job: {spec.name} exited with status {child.returncode}\n")
            status = status or 1
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m drillstring_twin.nodes.main_job``: simulator + scenario, regime summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", default="default",
        help="profile file, or a name in config/scenarios (default: %(default)s)",
    )
    parser.add_argument(
        "--wall-time", type=float, default=60.0,
        help="aim for this many wall seconds (sets the real-time factor; default %(default)s)",
    )
    parser.add_argument(
        "--real-time-factor", type=float, default=None, help="override the real-time factor"
    )
    parser.add_argument(
        "--summary-json", default="out/scenario_summary.json",
        help="where the scenario writes its summary ('' for none; default %(default)s)",
    )
    parser.add_argument(
        "--bag", default=f"out/run_{time.strftime('%Y%m%d_%H%M%S')}",
        help="record the run to this bag directory, plotted to <bag>.png ('' for no "
        "recording; default out/run_<date>_<time>)",
    )
    parser.add_argument(
        "-p", "--sim-param", action="append", default=[], metavar="NAME:=VALUE",
        help="extra simulator parameter (repeatable), e.g. -p publish_rate_hz:=50.0",
    )
    parser.add_argument(
        "--live-view", action="store_true",
        help="serve the run live to Foxglove or Lichtblick (the live_view node, "
        "ws://127.0.0.1:PORT; layout config/foxglove/driller.json)",
    )
    parser.add_argument(
        "--live-view-port", type=int, default=8765, metavar="PORT",
        help="the live view's port (default %(default)s)",
    )
    options = parser.parse_args(argv)
    if not 0 < options.live_view_port < 65536:
        parser.error(f"--live-view-port must be in 1 ... 65535, got {options.live_view_port}")
    try:
        path = resolve_profile(options.scenario)
        profile = ScenarioProfile.load(path)
    except ProfileError as error:
        print(f"main job: {error}", file=sys.stderr)
        return 2
    if profile.drive_mode != "torque":
        print(
            f"main job: {path}: the profile commands the surface speed; the main job runs "
            "torque-driven profiles only: start the simulator, the scenario node and the "
            "advisor yourself, as the profile's comments say",
            file=sys.stderr,
        )
        return 2
    if options.real_time_factor is not None:
        rtf = options.real_time_factor
    elif options.wall_time > 0:
        rtf = profile.duration_s / options.wall_time
    else:
        parser.error("--wall-time must be > 0")
    if rtf <= 0:
        parser.error("the real-time factor must be > 0 (the scenario follows /clock)")
    print(
        f"main job: scenario '{profile.name}' ({path}), {profile.duration_s:g} s simulated "
        f"at real-time factor {rtf:.3g}",
        flush=True,
    )
    bag = Path(options.bag) if options.bag else None
    if bag is not None and bag.exists():
        print(f"main job: {bag} exists already; choose another --bag", file=sys.stderr)
        return 2
    port = options.live_view_port if options.live_view else None
    processes = job_processes(
        path, profile, rtf, options.summary_json, options.sim_param, bag, port
    )
    if port is not None:
        print(
            f"main job: live view on ws://127.0.0.1:{port} (Foxglove or Lichtblick: open "
            f"a connection, Foxglove WebSocket; layout {config_file('foxglove', 'driller.json')})",
            flush=True,
        )
    timeout = 3.0 * profile.duration_s / rtf + 120.0
    status = run_job(processes, timeout)
    if bag is not None and status == 0:
        status = _report_bag(bag, sys.stdout)
    return status


if __name__ == "__main__":
    sys.exit(main())
