"""The scenario node: plays a command profile to the simulator and reports the regimes.

A profile (``config/scenarios/*.yaml``) gives the surface torque and the weight on bit as
piecewise-linear functions of simulated time (SI units; a breakpoint time given twice is a
step). The node (``drillstring_scenario``) waits until the simulator's command topics are
matched, publishes the commands at time 0, resumes the simulator if it started paused
(``~/pause`` false), then publishes ``cmd/surface_torque`` and ``cmd/wob`` at
``command_rate_hz`` on its clock: simulated time with ``use_sim_time`` (following
``/clock``), its own wall clock otherwise. It listens to ``regime`` and, when the profile
ends, prints which regimes the twin passed through and when, and exits.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool

from .interface import (
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_QOS,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    REGIME_TOPIC,
    SCENARIO_NODE_NAME,
    SIMULATOR_NODE_NAME,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .resources import config_file

SimulatorValue = bool | int | float | str


class ProfileError(ValueError):
    """A scenario profile is missing, unreadable or inconsistent."""


def _real(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f"{where} must be a number, got {value!r}")
    try:
        real = float(value)
    except OverflowError:
        raise ProfileError(f"{where} must be finite, got an integer beyond a float") from None
    if not math.isfinite(real):
        raise ProfileError(f"{where} must be finite, got {real}")
    return real


@dataclass(frozen=True)
class Breakpoints:
    """A piecewise-linear function of time; a time given twice is a step at that time."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    @classmethod
    def parse(cls, name: str, raw: Any) -> Breakpoints:
        """Read ``[[time, value], ...]``: times from 0, non-decreasing, each at most twice."""
        if not isinstance(raw, list) or not raw:
            raise ProfileError(f"{name} must be a non-empty list of [time_s, value] pairs")
        times, values = [], []
        for index, pair in enumerate(raw):
            if not isinstance(pair, list) or len(pair) != 2:
                raise ProfileError(f"{name}[{index}] must be a [time_s, value] pair, got {pair!r}")
            times.append(_real(f"{name}[{index}] time", pair[0]))
            values.append(_real(f"{name}[{index}] value", pair[1]))
        if times[0] != 0.0:
            raise ProfileError(f"{name} must start at time 0, not {times[0]:g}")
        for index in range(1, len(times)):
            if times[index] < times[index - 1]:
                raise ProfileError(f"{name}: times must not decrease (at index {index})")
            if index >= 2 and times[index] == times[index - 2]:
                raise ProfileError(f"{name}: time {times[index]:g} appears more than twice")
        return cls(tuple(times), tuple(values))

    def value_at(self, t: float) -> float:
        """The value at time ``t`` (held before the first and after the last breakpoint)."""
        index = int(np.searchsorted(self.times, t, side="right"))
        if index == 0:
            return self.values[0]
        if index == len(self.times):
            return self.values[-1]
        t0, t1 = self.times[index - 1], self.times[index]
        v0, v1 = self.values[index - 1], self.values[index]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)


@dataclass(frozen=True)
class ScenarioProfile:
    """A scenario: command profiles, its duration and optional simulator parameters."""

    name: str
    description: str
    duration_s: float
    surface_torque_nm: Breakpoints
    wob_n: Breakpoints
    simulator: dict[str, SimulatorValue] = field(default_factory=dict)

    @classmethod
    def from_mapping(cls, data: Any, default_name: str = "scenario") -> ScenarioProfile:
        """Validate the content of a profile file."""
        if not isinstance(data, Mapping):
            raise ProfileError("a profile must be a mapping (name, commands, duration_s)")
        unknown = set(data) - {"name", "description", "simulator", "commands", "duration_s"}
        if unknown:
            raise ProfileError(f"unknown profile keys: {', '.join(sorted(map(str, unknown)))}")
        commands = data.get("commands")
        if not isinstance(commands, Mapping) or set(commands) != {"surface_torque_nm", "wob_n"}:
            raise ProfileError("commands must give exactly surface_torque_nm and wob_n")
        torque = Breakpoints.parse("surface_torque_nm", commands["surface_torque_nm"])
        wob = Breakpoints.parse("wob_n", commands["wob_n"])
        if min(wob.values) < 0.0:
            raise ProfileError("wob_n must not be negative")
        last = max(torque.times[-1], wob.times[-1])
        duration = _real("duration_s", data.get("duration_s", last))
        if duration <= 0.0 or duration < last:
            raise ProfileError(
                f"duration_s ({duration:g}) must be > 0 and cover every breakpoint ({last:g})"
            )
        simulator = data.get("simulator", {}) or {}
        if not isinstance(simulator, Mapping) or not all(
            isinstance(name, str) and isinstance(value, (bool, int, float, str))
            for name, value in simulator.items()
        ):
            raise ProfileError("simulator must map parameter names to scalar values")
        return cls(
            name=str(data.get("name", default_name)),
            description=str(data.get("description", "")),
            duration_s=duration,
            surface_torque_nm=torque,
            wob_n=wob,
            simulator=dict(simulator),
        )

    @classmethod
    def load(cls, path: Path) -> ScenarioProfile:
        """Read and validate a profile file."""
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError, yaml.YAMLError) as error:
            # ValueError: not UTF-8, or an integer of more digits than Python converts
            raise ProfileError(f"cannot read the profile {path}: {error}") from error
        try:
            return cls.from_mapping(data, default_name=path.stem)
        except ProfileError as error:
            raise ProfileError(f"{path}: {error}") from error

    def commands_at(self, t: float) -> tuple[float, float]:
        """(surface torque in N m, WOB in N) at profile time ``t``."""
        return self.surface_torque_nm.value_at(t), self.wob_n.value_at(t)


def resolve_profile(name_or_path: str) -> Path:
    """A profile path: an existing file, else ``config/scenarios/<name>.yaml``."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    packaged = config_file("scenarios", f"{name_or_path}.yaml")
    if packaged.is_file():
        return packaged
    raise ProfileError(f"no profile {name_or_path!r} (not a file, not {packaged})")


@dataclass(frozen=True)
class RegimeVisit:
    """One stay in a regime, in profile time, with the commands at its start and end."""

    regime: str
    start_s: float
    end_s: float
    wob_n_start: float
    wob_n_end: float
    surface_torque_nm_start: float
    surface_torque_nm_end: float


def regime_visits(
    profile: ScenarioProfile, changes: Sequence[tuple[float, str]], end_s: float
) -> list[RegimeVisit]:
    """Turn (time, regime) reports into visits, merging repeats of the same regime."""
    merged: list[tuple[float, str]] = []
    for when, regime in changes:
        if not merged or merged[-1][1] != regime:
            merged.append((max(0.0, when), regime))
    visits = []
    for index, (start, regime) in enumerate(merged):
        end = merged[index + 1][0] if index + 1 < len(merged) else end_s
        torque0, wob0 = profile.commands_at(start)
        torque1, wob1 = profile.commands_at(end)
        visits.append(RegimeVisit(regime, start, end, wob0, wob1, torque0, torque1))
    return visits


def format_summary(
    profile: ScenarioProfile, visits: Sequence[RegimeVisit], wall_s: float
) -> str:
    """The human-readable report printed at the end of a scenario."""
    rtf = profile.duration_s / wall_s if wall_s > 0 else math.nan
    lines = [
        f"Scenario '{profile.name}': {profile.duration_s:g} s simulated in {wall_s:.1f} s "
        f"(real-time factor {rtf:.3g})",
    ]
    if not visits:
        lines.append("No regime was reported (is the simulator running and publishing?).")
        return "\n".join(lines)
    lines.append(
        "Regimes the twin passed through (simulated seconds from the scenario start; "
        "commands at the start -> end of each stay; labels lag by the regime window):"
    )
    for visit in visits:
        lines.append(
            f"  {visit.start_s:8.1f} s - {visit.end_s:8.1f} s  {visit.regime:<18s} "
            f"WOB {visit.wob_n_start / 1e3:6.2f} -> {visit.wob_n_end / 1e3:6.2f} kN, "
            f"torque {visit.surface_torque_nm_start:7.1f} -> "
            f"{visit.surface_torque_nm_end:7.1f} N m"
        )
    totals: dict[str, float] = {}
    for visit in visits:
        totals[visit.regime] = totals.get(visit.regime, 0.0) + visit.end_s - visit.start_s
    lines.append(
        "Time in each regime: "
        + ", ".join(f"{regime} {seconds:.1f} s" for regime, seconds in totals.items())
    )
    lines.append(f"Final regime: {visits[-1].regime}")
    return "\n".join(lines)


class ScenarioNode(Node):
    """Plays a profile (parameter ``profile``) and reports the regimes; see the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(SCENARIO_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        self.declare_parameter(
            "profile", "default",
            ParameterDescriptor(description="profile file, or a name in config/scenarios"),
        )
        self.declare_parameter(
            "command_rate_hz", 10.0,
            ParameterDescriptor(
                description="command publishing rate [Hz of the node's clock]",
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=1000.0)],
                read_only=True,
            ),
        )
        self.declare_parameter(
            "simulator_pause_service", f"{SIMULATOR_NODE_NAME}/pause",
            ParameterDescriptor(
                description="SetBool service called with false to start the simulator; "
                "empty: do not call",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "startup_timeout_s", 60.0,
            ParameterDescriptor(
                description="wall seconds to wait for the simulator", read_only=True,
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0)],
            ),
        )
        self.declare_parameter(
            "min_command_subscribers", 1,
            ParameterDescriptor(
                description="start only when each command topic has this many subscribers "
                "(the simulator, plus e.g. an advisor and a recorder)",
                integer_range=[IntegerRange(from_value=1, to_value=100, step=1)],
                read_only=True,
            ),
        )
        self.declare_parameter(
            "min_state_subscribers", 0,
            ParameterDescriptor(
                description="start only when joint_states has this many subscribers",
                integer_range=[IntegerRange(from_value=0, to_value=100, step=1)],
                read_only=True,
            ),
        )
        self.declare_parameter(
            "summary_json", "",
            ParameterDescriptor(description="also write the summary to this JSON file"),
        )
        self.profile_path = resolve_profile(str(self.get_parameter("profile").value))
        self.profile = ScenarioProfile.load(self.profile_path)
        self._pause_service = str(self.get_parameter("simulator_pause_service").value)
        self._startup_timeout = float(self.get_parameter("startup_timeout_s").value)
        self._min_command_subscribers = int(self.get_parameter("min_command_subscribers").value)
        self._min_state_subscribers = int(self.get_parameter("min_state_subscribers").value)

        self._torque_pub = self.create_publisher(Float64, SURFACE_TORQUE_TOPIC, COMMAND_QOS)
        self._wob_pub = self.create_publisher(Float64, WOB_TOPIC, COMMAND_QOS)
        self.create_subscription(String, REGIME_TOPIC, self._on_regime, LATCHED_QOS)
        self._pause_client = (
            self.create_client(SetBool, self._pause_service) if self._pause_service else None
        )
        self._uses_sim_time = bool(self.get_parameter("use_sim_time").value)
        self._clock_seen = not self._uses_sim_time
        self._clock_sub = (
            self.create_subscription(ClockMsg, CLOCK_TOPIC, self._on_first_clock, CLOCK_QOS)
            if self._uses_sim_time
            else None
        )
        self._created = time.monotonic()
        self._start_ns: int | None = None
        self._start_wall = math.nan
        self._changes: list[tuple[float, str]] = []
        self._latest_regime: str | None = None
        self.finished = False
        self.exit_code = 0
        self.summary = ""
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._startup_timer = self.create_timer(0.05, self._check_startup, clock=steady)
        period = 1.0 / float(self.get_parameter("command_rate_hz").value)
        self.create_timer(period, self._tick)
        self._logger.info(
            f"profile '{self.profile.name}' ({self.profile_path}), {self.profile.duration_s:g} s"
            + (" on simulated time" if self._uses_sim_time else " on wall-clock time")
        )

    # -- start-up --------------------------------------------------------------------------
    def _on_first_clock(self, message: ClockMsg) -> None:
        self._clock_seen = True
        if self._clock_sub is not None:
            self.destroy_subscription(self._clock_sub)
            self._clock_sub = None

    def _ready(self) -> bool:
        return (
            self._clock_seen
            and self._torque_pub.get_subscription_count() >= self._min_command_subscribers
            and self._wob_pub.get_subscription_count() >= self._min_command_subscribers
            and self.count_subscribers(JOINT_STATES_TOPIC) >= self._min_state_subscribers
            and (self._pause_client is None or self._pause_client.service_is_ready())
        )

    def _check_startup(self) -> None:
        if self._start_ns is not None or self.finished:
            return
        if not self._ready():
            if time.monotonic() - self._created > self._startup_timeout:
                self._logger.error(
                    f"no simulator within {self._startup_timeout:g} s (command subscribers, "
                    f"/clock with use_sim_time, service '{self._pause_service}')"
                )
                self._finish(exit_code=1)
            return
        self._startup_timer.cancel()
        self._start_ns = self.get_clock().now().nanoseconds
        self._start_wall = time.monotonic()
        self._publish_commands(0.0)
        if self._pause_client is not None:
            self._pause_client.call_async(SetBool.Request(data=False))
        self._logger.info("simulator found: scenario started")

    # -- running ---------------------------------------------------------------------------
    def _profile_time(self) -> float:
        assert self._start_ns is not None
        return 1e-9 * (self.get_clock().now().nanoseconds - self._start_ns)

    def _publish_commands(self, t: float) -> None:
        torque, wob = self.profile.commands_at(t)
        self._torque_pub.publish(Float64(data=torque))
        self._wob_pub.publish(Float64(data=wob))

    def _tick(self) -> None:
        if self._start_ns is None or self.finished:
            return
        t = self._profile_time()
        if t >= self.profile.duration_s:
            self._publish_commands(self.profile.duration_s)
            self._finish(exit_code=0)
            return
        self._publish_commands(t)

    def _on_regime(self, message: String) -> None:
        if self.finished or message.data == self._latest_regime:
            return
        self._latest_regime = message.data
        when = 0.0 if self._start_ns is None else self._profile_time()
        self._changes.append((when, message.data))

    def _finish(self, exit_code: int) -> None:
        """Print (and optionally write) the summary and mark the node finished."""
        if self.finished:
            return
        self.finished = True
        started = self._start_ns is not None
        end_s = min(self._profile_time(), self.profile.duration_s) if started else 0.0
        wall = time.monotonic() - self._start_wall if started else 0.0
        visits = regime_visits(self.profile, self._changes, end_s)
        if started and not visits:
            exit_code = 1
        self.exit_code = exit_code
        self.summary = format_summary(self.profile, visits, wall)
        print(self.summary, flush=True)
        target = str(self.get_parameter("summary_json").value)
        if target:
            record = {
                "scenario": self.profile.name,
                "profile": str(self.profile_path),
                "duration_s": self.profile.duration_s,
                "simulated_s": end_s,
                "wall_s": wall,
                "regimes": [asdict(visit) for visit in visits],
                "final_regime": visits[-1].regime if visits else None,
                "exit_code": exit_code,
            }
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            Path(target).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")

    def interrupt(self) -> None:
        """Report what was seen so far (on SIGINT)."""
        self._finish(exit_code=130)


def main(args: list[str] | None = None) -> int:
    """Console script ``scenario``: play the profile, print the regime summary, exit."""
    rclpy.init(args=args)
    try:
        node = ScenarioNode()
    except ProfileError as error:
        print(f"{SCENARIO_NODE_NAME}: {error}", file=sys.stderr)
        try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not node.finished:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        node.interrupt()
    except RuntimeError:
        # SIGINT may shut the context down while the executor builds its wait set: rclpy
        # then raises RCLError (a RuntimeError) instead of ExternalShutdownException
        if node.context.ok():
            raise
        node.interrupt()
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return node.exit_code


if __name__ == "__main__":
    sys.exit(main(sys.argv))
