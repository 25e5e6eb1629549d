"""The scenario node: plays a command profile to the simulator and reports the regimes.

A profile (``config/scenarios/*.yaml``, read by :mod:`.scenario_profile`) gives the weight
on bit and either the surface torque or the surface speed setpoint as piecewise-linear
functions of simulated time, and may change simulator parameters live at given times.
The node (``drillstring_scenario``) waits until the simulator's command topics are
matched (and its parameter services, when the profile needs them), publishes the commands
at time 0, resumes the simulator if it started paused (``~/pause`` false), then publishes
``cmd/wob`` and ``cmd/surface_torque`` or ``cmd/surface_speed`` at ``command_rate_hz`` on
its clock: simulated time with ``use_sim_time`` (following ``/clock``), its own wall clock
otherwise. A timed parameter change is sent (``<simulator>/set_parameters``, without
waiting) at the first command tick at or after its time. The node listens to ``regime``
and, when the profile ends, prints which regimes the twin passed through and when, and
what became of the parameter changes, and exits.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import rclpy
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    NameValidationException,
)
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
    SURFACE_SPEED_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .parameter_spec import Apply, ParameterSpec, ParameterValue
from .parameters import ParameterGate
from .runtime import spin_until_shutdown
from .scenario_parameters import (
    APPLIED,
    REFUSED,
    UNANSWERED,
    ParameterOutcome,
    SimulatorParameters,
)
from .scenario_profile import ProfileError, ScenarioProfile, resolve_profile

__all__ = [  # the profile reader's names stay importable from here
    "DRIVE_TOPICS", "SCENARIO_SPECS", "ProfileError", "RegimeVisit", "ScenarioNode",
    "ScenarioProfile", "format_summary", "main", "regime_visits", "resolve_profile",
]

DRIVE_TOPICS = {"torque": SURFACE_TORQUE_TOPIC, "speed": SURFACE_SPEED_TOPIC}
"""The command topic of each drive mode."""


@dataclass(frozen=True)
class RegimeVisit:
    """One stay in a regime, in profile time, with the commands at its start and end (the
    drive command of the other drive mode is None)."""

    regime: str
    start_s: float
    end_s: float
    wob_n_start: float
    wob_n_end: float
    surface_torque_nm_start: float | None
    surface_torque_nm_end: float | None
    surface_speed_rad_s_start: float | None = None
    surface_speed_rad_s_end: float | None = None


def regime_visits(
    profile: ScenarioProfile, changes: Sequence[tuple[float, str]], end_s: float
) -> list[RegimeVisit]:
    """Turn (time, regime) reports into visits, merging repeats of the same regime."""
    merged: list[tuple[float, str]] = []
    for when, regime in changes:
        if not merged or merged[-1][1] != regime:
            merged.append((max(0.0, when), regime))
    speed = profile.drive_mode == "speed"
    visits = []
    for index, (start, regime) in enumerate(merged):
        end = merged[index + 1][0] if index + 1 < len(merged) else end_s
        drive0, wob0 = profile.commands_at(start)
        drive1, wob1 = profile.commands_at(end)
        drives = (None, None, drive0, drive1) if speed else (drive0, drive1, None, None)
        visits.append(RegimeVisit(regime, start, end, wob0, wob1, *drives))
    return visits


def _drive_text(visit: RegimeVisit) -> str:
    if visit.surface_speed_rad_s_start is not None and visit.surface_speed_rad_s_end is not None:
        return (
            f"speed {visit.surface_speed_rad_s_start:6.3f} -> "
            f"{visit.surface_speed_rad_s_end:6.3f} rad/s"
        )
    return f"torque {visit.surface_torque_nm_start:7.1f} -> {visit.surface_torque_nm_end:7.1f} N m"


def _parameter_lines(outcomes: Sequence[ParameterOutcome]) -> list[str]:
    if not outcomes:
        return []
    settled: dict[str, int] = {}
    for outcome in outcomes:
        settled[outcome.status] = settled.get(outcome.status, 0) + 1
    lines = [
        "Parameter changes of the simulator (profile seconds; sent at the first command "
        "tick at or after their time): "
        + ", ".join(f"{count} {status}" for status, count in settled.items())
    ]
    for outcome in outcomes:
        verdict = outcome.status if outcome.status == APPLIED else (
            f"{outcome.status}: {outcome.reason}"
        )
        lines.append(
            f"  {outcome.time_s:8.1f} s (sent {outcome.sent_s:8.2f} s)  "
            f"{outcome.name} = {outcome.value!r}  {verdict}"
        )
    return lines


def format_summary(
    profile: ScenarioProfile,
    visits: Sequence[RegimeVisit],
    wall_s: float,
    outcomes: Sequence[ParameterOutcome] = (),
    differences: Sequence[str] = (),
) -> str:
    """The human-readable report printed at the end of a scenario: the regimes, the
    parameter changes and how the simulator differs from the profile's settings."""
    rtf = profile.duration_s / wall_s if wall_s > 0 else math.nan
    lines = [
        f"Scenario '{profile.name}': {profile.duration_s:g} s simulated in {wall_s:.1f} s "
        f"(real-time factor {rtf:.3g})",
    ]
    lines += [f"Warning: {difference}" for difference in differences]
    lines += _parameter_lines(outcomes)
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
            + _drive_text(visit)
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
            "simulator_node", SIMULATOR_NODE_NAME, "node name",
            "the simulator node whose parameter services the profile's parameter changes "
            "and simulator section use", apply=Apply.START_UP,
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
    if not values["simulator_node"]:
        return "simulator_node must name the simulator node"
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

        drive_topic = DRIVE_TOPICS[self.profile.drive_mode]
        self._drive_pub = self.create_publisher(Float64, drive_topic, COMMAND_QOS)
        self._wob_pub = self.create_publisher(Float64, WOB_TOPIC, COMMAND_QOS)
        self.create_subscription(String, REGIME_TOPIC, self._on_regime, LATCHED_QOS)
        self._pause_client = (
            self.create_client(SetBool, self._pause_service) if self._pause_service else None
        )
        self.simulator_parameters = SimulatorParameters(
            self, str(values["simulator_node"]), self.profile.parameter_changes,
            self.profile.simulator,
        )
        """The profile's parameter changes and what became of them (``outcomes``)."""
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
            f", {drive_topic}, {len(self.profile.parameter_changes)} parameter changes"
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
            and self._drive_pub.get_subscription_count() >= self._min_command_subscribers
            and self._wob_pub.get_subscription_count() >= self._min_command_subscribers
            and self.count_subscribers(JOINT_STATES_TOPIC) >= self._min_state_subscribers
            and (self._pause_client is None or self._pause_client.service_is_ready())
            and self.simulator_parameters.ready()
        )

    def _check_startup(self) -> None:
        if self._start_ns is not None or self.finished:
            return
        if not self._ready():
            if time.monotonic() - self._created > self._startup_timeout:
                services = ", ".join(
                    [self._pause_service, *self.simulator_parameters.services()]
                )
                self._logger.error(
                    f"no simulator within {self._startup_timeout:g} s (command subscribers, "
                    f"/clock with use_sim_time, services {services})"
                )
                self._finish(exit_code=1)
            return
        self._startup_timer.cancel()
        self._start_ns = self.get_clock().now().nanoseconds
        self._start_wall = time.monotonic()
        self.simulator_parameters.check_settings()
        self.simulator_parameters.apply_due(0.0)
        self._publish_commands(0.0)
        if self._pause_client is not None:
            self._pause_client.call_async(SetBool.Request(data=False))
        self._logger.info("simulator found: scenario started")

    # -- running ---------------------------------------------------------------------------
    def _profile_time(self) -> float:
        assert self._start_ns is not None
        return 1e-9 * (self.get_clock().now().nanoseconds - self._start_ns)

    def _publish_commands(self, t: float) -> None:
        drive, wob = self.profile.commands_at(t)
        self._drive_pub.publish(Float64(data=drive))
        self._wob_pub.publish(Float64(data=wob))

    def _tick(self) -> None:
        if self._start_ns is None or self.finished:
            return
        t = self._profile_time()
        self.simulator_parameters.apply_due(t)
        if t >= self.profile.duration_s:
            self._publish_commands(self.profile.duration_s)
            self._finish(exit_code=0)
            return
        self._publish_commands(t)

    @property
    def regime_changes(self) -> list[tuple[float, str]]:
        """The regimes reported so far, with the profile time each arrived (a copy)."""
        return list(self._changes)

    def _on_regime(self, message: String) -> None:
        if self.finished or message.data == self._latest_regime:
            return
        self._latest_regime = message.data
        when = 0.0 if self._start_ns is None else self._profile_time()
        self._changes.append((when, message.data))

    def _finish(self, exit_code: int) -> None:
        """Print (and optionally write) the summary and mark the node finished. A refused
        or unanswered parameter change, or no regime reported, makes the exit code 1."""
        if self.finished:
            return
        self.finished = True
        started = self._start_ns is not None
        end_s = min(self._profile_time(), self.profile.duration_s) if started else 0.0
        wall = time.monotonic() - self._start_wall if started else 0.0
        visits = regime_visits(self.profile, self._changes, end_s)
        parameters = self.simulator_parameters
        parameters.close()
        counts = parameters.counts()
        if exit_code == 0 and (not visits or counts[REFUSED] or counts[UNANSWERED]):
            exit_code = 1
        self.exit_code = exit_code
        self.summary = format_summary(
            self.profile, visits, wall, parameters.outcomes, parameters.differences
        )
        print(self.summary, flush=True)
        target = self._summary_json
        if target:
            record = {
                "scenario": self.profile.name,
                "profile": str(self.profile_path),
                "drive_mode": self.profile.drive_mode,
                "duration_s": self.profile.duration_s,
                "simulated_s": end_s,
                "wall_s": wall,
                "regimes": [asdict(visit) for visit in visits],
                "final_regime": visits[-1].regime if visits else None,
                "parameter_changes": [asdict(outcome) for outcome in parameters.outcomes],
                "parameter_change_counts": counts,
                "simulator_differences": list(parameters.differences),
                "exit_code": exit_code,
            }
            write_json(record, target)

    def interrupt(self) -> None:
        """Report what was seen so far (on SIGINT)."""
        self._finish(exit_code=130)


def main(args: list[str] | None = None) -> int:
    """Console script ``scenario``: play the profile, print the regime summary, exit
    (0 done, 1 no simulator, no regime reported, or a parameter change refused or
    unanswered, 2 bad profile or parameters, 130 interrupted)."""
    try:
        rclpy.init(args=args)
    except RuntimeError as error:  # rclpy's RCLError: the ROS arguments do not parse
        print(
            f"{SCENARIO_NODE_NAME}: invalid arguments: {error}\n(every -p NAME:=VALUE needs "
            "a value; see --ros-args --help)", file=sys.stderr,
        )
        return 2
    try:
        node = ScenarioNode()
    except (
        ProfileError,
        InvalidParameterValueException,
        InvalidParameterTypeException,
        NameValidationException,  # a service name of the simulator that ROS refuses
    ) as error:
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
