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
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool

from drillstring_twin.output import write_json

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
from .parameter_spec import Apply, ParameterSpec, ParameterValue
from .parameters import ParameterGate
from .resources import config_file
from .runtime import spin_until_shutdown

SimulatorValue = bool | int | float | str
PROFILE_KEYS = ("name", "description", "simulator", "commands", "duration_s")
"""The keys of a profile file (``commands`` is required)."""


class ProfileError(ValueError):
    """A scenario profile is missing, unreadable, damaged or inconsistent.

    The one error the profile reader raises (:meth:`ScenarioProfile.load`,
    :meth:`ScenarioProfile.from_mapping`, :meth:`Breakpoints.parse`,
    :func:`resolve_profile`). ``path`` is the file (None for data not read from a file),
    ``field`` the offending entry, e.g. ``commands.wob_n[2].time`` (None when the file as
    a whole is bad: unreadable, not YAML, not a mapping), ``reason`` what is wrong; the
    message is ``path: field: reason``.
    """

    def __init__(self, reason: str, field: str | None = None, path: Path | None = None):
        self.reason = reason
        self.field = field
        self.path = path
        super().__init__(": ".join(str(p) for p in (path, field, reason) if p is not None))

    def in_file(self, path: Path) -> ProfileError:
        """The same error, attributed to the file ``path``."""
        return ProfileError(self.reason, self.field, path)


def _real(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f"must be a number, got {value!r}", field)
    try:
        real = float(value)
    except OverflowError:
        raise ProfileError(f"must be finite, got {value!r}", field) from None
    if not math.isfinite(real):
        raise ProfileError(f"must be finite, got {real}", field)
    return real


@dataclass(frozen=True)
class Breakpoints:
    """A piecewise-linear function of time; a time given twice is a step at that time."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    @classmethod
    def parse(cls, name: str, raw: Any) -> Breakpoints:
        """Read ``[[time, value], ...]``: times from 0, non-decreasing, each at most twice.
        ``name`` is the field (e.g. ``commands.wob_n``) that errors name."""
        if not isinstance(raw, list) or not raw:
            raise ProfileError("must be a non-empty list of [time_s, value] pairs", name)
        times, values = [], []
        for index, pair in enumerate(raw):
            if not isinstance(pair, list) or len(pair) != 2:
                raise ProfileError(
                    f"must be a [time_s, value] pair, got {pair!r}", f"{name}[{index}]"
                )
            times.append(_real(f"{name}[{index}].time", pair[0]))
            values.append(_real(f"{name}[{index}].value", pair[1]))
        if times[0] != 0.0:
            raise ProfileError(f"must start at time 0, not {times[0]:g}", f"{name}[0].time")
        for index in range(1, len(times)):
            where = f"{name}[{index}].time"
            if times[index] < times[index - 1]:
                raise ProfileError("times must not decrease", where)
            if index >= 2 and times[index] == times[index - 2]:
                raise ProfileError(f"time {times[index]:g} appears more than twice", where)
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
        """Validate the content of a profile file (ProfileError names the field)."""
        if not isinstance(data, Mapping):
            raise ProfileError(
                f"a profile must be a mapping (name, commands, duration_s), got "
                f"{type(data).__name__}"
            )
        unknown = set(map(str, data)) - set(PROFILE_KEYS)
        if unknown:
            raise ProfileError(f"unknown profile keys: {', '.join(sorted(unknown))}")
        commands = data.get("commands")
        if not isinstance(commands, Mapping) or set(commands) != {"surface_torque_nm", "wob_n"}:
            raise ProfileError("must give exactly surface_torque_nm and wob_n", "commands")
        torque = Breakpoints.parse(
            "commands.surface_torque_nm", commands["surface_torque_nm"]
        )
        wob = Breakpoints.parse("commands.wob_n", commands["wob_n"])
        if min(wob.values) < 0.0:
            index = min(range(len(wob.values)), key=lambda k: wob.values[k])
            raise ProfileError("must not be negative", f"commands.wob_n[{index}].value")
        last = max(torque.times[-1], wob.times[-1])
        duration = _real("duration_s", data.get("duration_s", last))
        if duration <= 0.0 or duration < last:
            raise ProfileError(
                f"{duration:g} must be > 0 and cover every breakpoint ({last:g})", "duration_s"
            )
        simulator = data.get("simulator", {}) or {}
        if not isinstance(simulator, Mapping):
            raise ProfileError("must map parameter names to scalar values", "simulator")
        for key, value in simulator.items():
            if not isinstance(key, str) or not isinstance(value, (bool, int, float, str)):
                raise ProfileError(
                    f"must map parameter names to scalar values, got {value!r}",
                    f"simulator.{key}",
                )
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], (str, int, float)):
                raise ProfileError(f"must be text, got {data[key]!r}", key)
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
        """Read and validate a profile file; ProfileError (with the file, and the field
        when one is at fault) for a missing, unreadable, damaged or inconsistent file."""
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, yaml.YAMLError, RecursionError) as error:
            # ValueError: not UTF-8, or an integer of more digits than Python converts
            reason = " ".join(str(error).split()) or type(error).__name__
            raise ProfileError(f"cannot read the profile: {reason}", path=path) from error
        try:
            return cls.from_mapping(data, default_name=path.stem)
        except ProfileError as error:
            raise error.in_file(path) from error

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
    raise ProfileError(f"no profile {name_or_path!r} (not a file, not {packaged})", path=path)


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


SCENARIO_SPECS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in (
        ParameterSpec(
            "profile", "default", "-", "profile file, or a name in config/scenarios",
            apply=Apply.START_UP,
        ),
        ParameterSpec(
            "command_rate_hz", 10.0, "Hz of the node's clock", "command publishing rate",
            0.1, 1000.0, apply=Apply.START_UP,
        ),
        ParameterSpec(
            "simulator_pause_service", f"{SIMULATOR_NODE_NAME}/pause", "-",
            "SetBool service called with false to start the simulator; empty: do not call",
            apply=Apply.START_UP,
        ),
        ParameterSpec(
            "startup_timeout_s", 60.0, "s (wall clock)", "how long to wait for the simulator",
            0.1, 3600.0, apply=Apply.START_UP,
        ),
        ParameterSpec(
            "min_command_subscribers", 1, "subscribers",
            "start only when each command topic has this many subscribers (the simulator, "
            "plus e.g. an advisor and a recorder)", 1, 100, apply=Apply.START_UP,
        ),
        ParameterSpec(
            "min_state_subscribers", 0, "subscribers",
            "start only when joint_states has this many subscribers", 0, 100,
            apply=Apply.START_UP,
        ),
        ParameterSpec(
            "summary_json", "", "path",
            "also write the summary to this JSON file when the scenario ends ('' for none)",
        ),
    )
}
"""Every parameter of the scenario node (besides rclpy's ``use_sim_time``)."""


def _refusal(values: Mapping[str, ParameterValue]) -> str | None:
    """Why a set of scenario parameter values is refused, or None."""
    for name, spec in SCENARIO_SPECS.items():
        reason = spec.refusal(values[name])
        if reason is not None:
            return reason
    return None


class ScenarioNode(Node):
    """Plays a profile (parameter ``profile``) and reports the regimes; see the module doc."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(SCENARIO_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        self._parameter_gate = ParameterGate(
            self, SCENARIO_SPECS, _refusal, self._accept_parameters, self._refuse_parameter
        )
        values: Mapping[str, Any] = self._parameter_gate.values
        reason = _refusal(values)
        if reason is not None:
            raise ProfileError(reason, "parameters")
        self._summary_json = str(values["summary_json"])
        self.profile_path = resolve_profile(str(values["profile"]))
        self.profile = ScenarioProfile.load(self.profile_path)
        self._pause_service = str(values["simulator_pause_service"])
        self._startup_timeout = float(values["startup_timeout_s"])
        self._min_command_subscribers = int(values["min_command_subscribers"])
        self._min_state_subscribers = int(values["min_state_subscribers"])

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
        period = 1.0 / float(values["command_rate_hz"])
        self.create_timer(period, self._tick)
        self._logger.info(
            f"profile '{self.profile.name}' ({self.profile_path}), {self.profile.duration_s:g} s"
            + (" on simulated time" if self._uses_sim_time else " on wall-clock time")
        )

    # -- parameters ------------------------------------------------------------------------
    def _accept_parameters(
        self, values: Mapping[str, ParameterValue], changed: list[Parameter]
    ) -> None:
        self._summary_json = str(values["summary_json"])

    def _refuse_parameter(self, reason: str) -> None:
        self._logger.warning(f"parameter change refused: {reason}")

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
        target = self._summary_json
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
            write_json(record, target)

    def interrupt(self) -> None:
        """Report what was seen so far (on SIGINT)."""
        self._finish(exit_code=130)


def main(args: list[str] | None = None) -> int:
    """Console script ``scenario``: play the profile, print the regime summary, exit
    (0 done, 1 no simulator or no regime reported, 2 bad profile or parameters, 130
    interrupted)."""
    rclpy.init(args=args)
    try:
        node = ScenarioNode()
    except (ProfileError, InvalidParameterValueException, InvalidParameterTypeException) as error:
        print(f"{SCENARIO_NODE_NAME}: {error}", file=sys.stderr)
        try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        spin_until_shutdown(executor, node, done=lambda: node.finished)
        if not node.finished:
            node.interrupt()
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown()
    return node.exit_code


if __name__ == "__main__":
    sys.exit(main(sys.argv))
