"""The multistability advisor node: live region, margins and a recommended command.

A thin adapter around :mod:`drillstring_twin.analysis.advice`. The node
(``multistability_advisor``) follows the commands on ``cmd/surface_torque`` and
``cmd/wob``, the twin's ``regime`` and its pipe count (``len(joint_states.name) - 3``),
and publishes ``advisory`` (diagnostic_msgs/DiagnosticArray, one status; keys in the
README) on every change of command, regime or pipe count (changes arriving together, or
faster than one per ``MIN_ADVISORY_INTERVAL_S``, are coalesced) and every second, plus the
recommendation on ``advisor/recommended_surface_torque`` and ``advisor/recommended_wob``.
At exit it prints the changes of its level and region (:func:`format_history`).
With ``auto_apply`` it publishes the recommendation on the command topics itself, moving
towards it at most at the configured rates (on the node's clock: simulated time with
``use_sim_time``).

The model parameters, SI scales, command limits and initial commands have the simulator's
names and defaults (:data:`~.simulator_settings.PARAMETER_SPECS`): load the same
``config/simulator.yaml`` with ``--params-file`` and both agree; the boundary files are
refused unless they were computed for those model parameters.
"""

from __future__ import annotations

import gc
import json
import math
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import try_shutdown
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from drillstring_twin.analysis.advice import (
    UNKNOWN,
    Advice,
    AdviceError,
    AdviceSettings,
    BoundaryLibrary,
    Command,
    Level,
    assess,
    rate_limited,
    unavailable,
)
from drillstring_twin.model import ModelParameters, ParameterError, Regime, SIScale

from .interface import (
    ADVISOR_NODE_NAME,
    ADVISORY_TOPIC,
    COMMAND_QOS,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    RECOMMENDED_SURFACE_TORQUE_TOPIC,
    RECOMMENDED_WOB_TOPIC,
    REGIME_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .parameter_spec import ParameterSpec, ParameterValue
from .resources import config_file
from .runtime import spin_until_shutdown
from .simulator_settings import PARAMETER_SPECS

HEARTBEAT_PERIOD_S = 1.0
"""Wall-clock period of the advisory heartbeat."""

MIN_ADVISORY_INTERVAL_S = 0.01
"""At most one advisory per this many wall seconds for changes (a command stream is
coalesced); the heartbeat comes on top."""

OWN_ECHOES = 1000
"""Commands this node published whose echo on the command topics is still expected."""

EXTRA_JOINTS = 3
"""joint_states names besides the pipes: rotary_table, collar, bit."""

PIPE_COUNT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""joint_states is read only for its names and stamp: the latest sample is enough (best
effort is served by the simulator's reliable publisher)."""

SAMPLE_PERIOD_S = 0.05
"""Wall seconds between reads of the latest joint_states sample. The subscription lives
on a helper node whose executor is only polled at this period, so the kHz stream (at high
real-time factors) wakes nothing in between: DDS keeps the latest sample."""

_MODEL_NAMES = tuple(f.name for f in fields(ModelParameters) if f.name != "n_pipes")
_SCALE_NAMES = tuple(f.name for f in fields(SIScale))
_LIMIT_NAMES = ("min_surface_torque_nm", "max_surface_torque_nm", "min_wob_n", "max_wob_n")
_INITIAL_NAMES = ("initial_surface_torque_nm", "initial_wob_n")
_SHARED_NAMES = _MODEL_NAMES + _SCALE_NAMES + _LIMIT_NAMES + _INITIAL_NAMES
_START_UP = ("auto_apply_rate_hz", "summary_json", *_INITIAL_NAMES)

ADVISOR_SPECS: dict[str, ParameterSpec] = {
    name: PARAMETER_SPECS[name] for name in _SHARED_NAMES
} | {
    spec.name: spec
    for spec in (
        ParameterSpec(
            "boundaries_path", str(config_file("boundaries")), "-",
            "boundary file, or a directory whose *.json files are used (one per pipe count)",
        ),
        ParameterSpec(
            "margin_torque_nm", 100.0, "N m",
            "torque margin the recommendation keeps above the monostable-rotation boundary",
            0.0, 1e5,
        ),
        ParameterSpec(
            "margin_wob_n", 1000.0, "N",
            "WOB margin the recommendation keeps from the monostable-rotation boundary",
            0.0, 1e6,
        ),
        ParameterSpec(
            "auto_apply", False, "-",
            "publish the recommendation on cmd/surface_torque and cmd/wob (rate limited)",
        ),
        ParameterSpec(
            "torque_rate_limit_nm_s", 50.0, "N m/s",
            "fastest change of the surface torque command with auto_apply", 1e-3, 1e6,
        ),
        ParameterSpec(
            "wob_rate_limit_n_s", 500.0, "N/s",
            "fastest change of the WOB command with auto_apply", 1e-3, 1e7,
        ),
        ParameterSpec(
            "auto_apply_rate_hz", 10.0, "Hz of the node's clock",
            "how often auto_apply publishes a step towards the recommendation", 0.1, 1000.0,
        ),
        ParameterSpec(
            "summary_json", "", "-",
            "at exit, also write the level/region changes to this JSON file ('' for none)",
        ),
    )
}
"""Every parameter of the advisor node: the simulator's model, scale, limit and
initial-command parameters (same specs) and the advisor's own."""


@dataclass(frozen=True)
class AdvisorConfig:
    """A validated set of advisor parameters."""

    params: ModelParameters  # n_pipes is a placeholder: the pipe count follows joint_states
    scale: SIScale
    settings: AdviceSettings
    boundaries_path: str
    initial_command: Command
    auto_apply: bool
    torque_rate_limit_nm_s: float
    wob_rate_limit_n_s: float
    auto_apply_rate_hz: float

    @classmethod
    def from_values(cls, values: dict[str, Any]) -> AdvisorConfig:
        """Validate a complete set of values; raise ParameterError with the reason."""
        for name, spec in ADVISOR_SPECS.items():
            reason = spec.refusal(values[name])
            if reason is not None:
                raise ParameterError(reason)
        settings = AdviceSettings(
            values["margin_torque_nm"], values["margin_wob_n"],
            *(values[name] for name in _LIMIT_NAMES),
        )
        initial = Command(values["initial_surface_torque_nm"], values["initial_wob_n"])
        reason = settings.command_refusal(initial.surface_torque_nm, initial.wob_n)
        if reason is not None:
            raise ParameterError(f"initial command: {reason}")
        if not str(values["boundaries_path"]).strip():
            raise ParameterError("boundaries_path must not be empty")
        return cls(
            ModelParameters(**{name: values[name] for name in _MODEL_NAMES}),
            SIScale(**{name: values[name] for name in _SCALE_NAMES}),
            settings, str(values["boundaries_path"]), initial, values["auto_apply"],
            values["torque_rate_limit_nm_s"], values["wob_rate_limit_n_s"],
            values["auto_apply_rate_hz"],
        )


@dataclass(frozen=True)
class AdvisoryChange:
    """A change of the advisory's level or region, at the twin's time (the stamp of the
    latest joint_states read; NaN before the first)."""

    time_s: float
    level: str
    region: str
    observed_regime: str
    surface_torque_nm: float
    wob_n: float
    message: str


def format_history(changes: list[AdvisoryChange]) -> str:
    """What the advisor said during a run: one line per change of level or region."""
    lines = [f"Advisor ({ADVISOR_NODE_NAME}): {len(changes)} changes of level or region "
             "(at the twin's simulated time, to within the joint_states sampling)"]
    for change in changes:
        when = f"{change.time_s:8.1f} s" if math.isfinite(change.time_s) else f"{'-':>8} s"
        lines.append(
            f"  {when}  {change.level:<5s} {change.region:<28s} "
            f"torque {change.surface_torque_nm:7.1f} N m, WOB {change.wob_n / 1e3:6.2f} kN: "
            f"{change.message}"
        )
    if changes:
        last = changes[-1]
        lines.append(f"Final advisory: {last.level} {last.region}")
    return "\n".join(lines)


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """ROS descriptor of an advisor parameter (type, range, read-only, documentation)."""
    start_up = spec.name in _START_UP
    descriptor = ParameterDescriptor(
        name=spec.name,
        description=f"{spec.description} [{spec.unit}]; "
        + ("start-up only" if start_up else "changes apply at the next advisory"),
        read_only=start_up,
    )
    if isinstance(spec.default, float) and spec.low is not None and spec.high is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.low, to_value=spec.high, step=0.0)
        ]
    return descriptor


class AdvisorNode(Node):
    """The advisor (node name ``multistability_advisor``); see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ADVISOR_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        for spec in ADVISOR_SPECS.values():
            self.declare_parameter(spec.name, spec.default, _descriptor(spec))
        self._values: dict[str, ParameterValue] = {
            name: self.get_parameter(name).value for name in ADVISOR_SPECS
        }
        self._config = AdvisorConfig.from_values(self._values)  # raises ParameterError
        self._library = self._load_library(self._config)
        self._command = self._config.initial_command
        self._command_source = "initial parameters"
        self._rejected: str | None = None
        self._observed = UNKNOWN
        self._n_pipes: int | None = None
        self._advice: Advice | None = None
        self._dirty = False
        self._last_change_wall = -math.inf  # the last advisory made for a change
        self._last_apply_ns: int | None = None
        self._own: dict[str, deque[float]] = {
            axis: deque(maxlen=OWN_ECHOES) for axis in ("surface_torque", "wob")
        }
        self.advisories = 0
        self.history: list[AdvisoryChange] = []
        self._received = 0
        self._twin_time_s = math.nan
        self._rejections = 0

        self._advisory_pub = self.create_publisher(DiagnosticArray, ADVISORY_TOPIC, LATCHED_QOS)
        self._rec_torque_pub = self.create_publisher(
            Float64, RECOMMENDED_SURFACE_TORQUE_TOPIC, LATCHED_QOS
        )
        self._rec_wob_pub = self.create_publisher(Float64, RECOMMENDED_WOB_TOPIC, LATCHED_QOS)
        self._torque_pub = self.create_publisher(Float64, SURFACE_TORQUE_TOPIC, COMMAND_QOS)
        self._wob_pub = self.create_publisher(Float64, WOB_TOPIC, COMMAND_QOS)
        self.create_subscription(Float64, SURFACE_TORQUE_TOPIC, self._on_torque, COMMAND_QOS)
        self.create_subscription(Float64, WOB_TOPIC, self._on_wob, COMMAND_QOS)
        self.create_subscription(String, REGIME_TOPIC, self._on_regime, LATCHED_QOS)
        self._sampler = Node(
            f"_{self.get_name()}_joint_states", context=self.context,
            namespace=self.get_namespace(), start_parameter_services=False,
        )
        self._sampler.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_joint_states, PIPE_COUNT_QOS
        )
        self._sampler_executor = SingleThreadedExecutor(context=self.context)
        self._sampler_executor.add_node(self._sampler)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(SAMPLE_PERIOD_S, self._read_joint_states, clock=steady)
        self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat, clock=steady)
        # a change is assessed when the executor next wakes, after the messages that are
        # ready then (a torque and a WOB command sent together make one advisory) ...
        self._batch = self.create_guard_condition(self._flush)
        # ... or, when the last advisory is too recent, once the interval has passed
        self._cap_timer = self.create_timer(MIN_ADVISORY_INTERVAL_S, self._flush, clock=steady)
        self._cap_timer.cancel()  # one-shot: armed while a change waits
        self.create_timer(1.0 / self._config.auto_apply_rate_hz, self._auto_apply_step)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._accept_parameters)
        self._logger.info(
            f"boundaries from {self._config.boundaries_path} (pipe counts "
            f"{self._library.pipe_counts or 'none'}), auto_apply {self._config.auto_apply}"
        )
        self.publish_advisory()

    # -- inputs --------------------------------------------------------------------------
    def _load_library(self, config: AdvisorConfig) -> BoundaryLibrary:
        library = BoundaryLibrary(config.boundaries_path, config.params)
        for problem in library.problems:
            self._logger.error(problem)
        return library

    def _on_command(self, candidate: Command) -> None:
        self._received += 1
        reason = self._config.settings.command_refusal(candidate.surface_torque_nm, candidate.wob_n)
        if reason is not None:
            self._rejected = reason
            self._rejections += 1
            self._logger.warning(
                f"command rejected: {reason}; assessing the last good command",
                throttle_duration_sec=1.0,
            )
        elif candidate == self._command and self._rejected is None:
            return
        else:
            self._command, self._rejected = candidate, None
            self._command_source = "cmd topics"
        self._changed()

    def _own_echo(self, axis: str, value: float) -> bool:
        """Whether ``value`` is the echo of a command this node published (its effect is
        already in ``_command``; echoes arrive in publishing order)."""
        pending = self._own[axis]
        if value not in pending:
            return False
        while pending.popleft() != value:
            pass
        return True

    def _on_torque(self, message: Float64) -> None:
        if not self._own_echo("surface_torque", message.data):
            self._on_command(replace(self._command, surface_torque_nm=message.data))

    def _on_wob(self, message: Float64) -> None:
        if not self._own_echo("wob", message.data):
            self._on_command(replace(self._command, wob_n=message.data))

    def _on_regime(self, message: String) -> None:
        if message.data not in {r.value for r in Regime}:
            self._logger.warning(f"unknown regime {message.data!r} ignored",
                                 throttle_duration_sec=1.0)
            return
        if message.data != self._observed:
            self._observed = message.data
            self._changed()

    def _read_joint_states(self) -> None:
        self._sampler_executor.spin_once(timeout_sec=0.0)

    def destroy_node(self) -> None:
        """Destroy the joint_states helper node too."""
        self._sampler_executor.shutdown(timeout_sec=1.0)
        self._sampler.destroy_node()
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _on_joint_states(self, message: JointState) -> None:
        stamp = message.header.stamp
        self._twin_time_s = stamp.sec + 1e-9 * stamp.nanosec
        n_pipes = len(message.name) - EXTRA_JOINTS
        if n_pipes < 1:
            self._logger.warning(
                f"joint_states with {len(message.name)} names: not a drill string",
                throttle_duration_sec=1.0,
            )
            return
        if n_pipes != self._n_pipes:
            if self._n_pipes is not None:
                self._logger.info(f"pipe count {self._n_pipes} -> {n_pipes}")
            self._n_pipes = n_pipes
            self._changed()

    def _changed(self) -> None:
        """Schedule an advisory (see the constructor)."""
        if self._dirty:
            return
        self._dirty = True
        if time.perf_counter() - self._last_change_wall < MIN_ADVISORY_INTERVAL_S:
            self._cap_timer.reset()
        else:
            self._batch.trigger()

    def _flush(self) -> None:
        self._cap_timer.cancel()
        if self._dirty:
            self.publish_advisory()

    # -- assessment and output -----------------------------------------------------------
    def _assess(self) -> Advice:
        problems = tuple(self._library.problems)
        if self._n_pipes is None:
            waiting = f"waiting for {JOINT_STATES_TOPIC} to learn the pipe count"
            return unavailable(
                "; ".join([*problems, waiting]), self._command, self._observed,
                problems=problems, level=Level.ERROR if problems else Level.STALE,
            )
        try:
            selection = self._library.select(self._n_pipes)
            return assess(
                selection, self._config.scale, self._config.settings, self._command,
                self._observed, problems, self._rejected,
            )
        except (AdviceError, ValueError, ArithmeticError, RuntimeError) as error:
            return unavailable(str(error), self._command, self._observed, self._n_pipes,
                               problems)

    @property
    def advice(self) -> Advice | None:
        """The latest advice published."""
        return self._advice

    def _heartbeat(self) -> None:
        """The 1 Hz advisory: the last assessment again (a pending change has its own)."""
        self.publish_advisory(reassess=False)

    def publish_advisory(self, reassess: bool = True) -> None:
        """Assess the current inputs and publish the advisory and the recommendation."""
        if reassess:
            self._dirty = False
        advice = self._assess() if reassess or self._advice is None else self._advice
        if self._advice is None or (advice.level, advice.region) != (
            self._advice.level, self._advice.region
        ):
            text = f"advisory {advice.level.name}: {advice.message}"
            if advice.level <= Level.WARN:
                self._logger.info(text)
            else:
                self._logger.warning(text)
            self.history.append(AdvisoryChange(
                self._twin_time_s, advice.level.name, advice.region,
                advice.observed_regime, advice.command.surface_torque_nm, advice.command.wob_n,
                advice.message,
            ))
        self._advice = advice
        values = advice.key_values()
        values["command_source"] = self._command_source
        values["commands_received"] = str(self._received)
        values["commands_rejected"] = str(self._rejections)
        values["auto_apply"] = "true" if self._config.auto_apply else "false"
        status = DiagnosticStatus(
            level=bytes([int(advice.level)]), name=f"{self.get_name()}: advisory",
            message=advice.message, hardware_id="drillstring",
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        message = DiagnosticArray(status=[status])
        message.header.stamp = self.get_clock().now().to_msg()
        self._advisory_pub.publish(message)
        if reassess:
            self._last_change_wall = time.perf_counter()
        self.advisories += 1
        if advice.recommendation is not None:
            target = advice.recommendation.command
            self._rec_torque_pub.publish(Float64(data=target.surface_torque_nm))
            self._rec_wob_pub.publish(Float64(data=target.wob_n))

    def report(self) -> str:
        """Print what the advisor said (and write ``summary_json`` if set); the text."""
        text = format_history(self.history) + (
            f"\nCommands received: {self._received} ({self._rejections} rejected)"
        )
        print(text, flush=True)
        target = str(self.get_parameter("summary_json").value)
        if target:
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            changes = [asdict(change) for change in self.history]
            for change in changes:  # JSON has no NaN
                if math.isnan(change["time_s"]):
                    change["time_s"] = None
            record = {"changes": changes}
            Path(target).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
        return text

    def _auto_apply_step(self) -> None:
        """With auto_apply, one rate-limited step of the commands towards the recommendation."""
        now_ns = self.get_clock().now().nanoseconds
        last, self._last_apply_ns = self._last_apply_ns, now_ns
        config = self._config
        advice = self._advice
        if not config.auto_apply or advice is None or advice.recommendation is None:
            return
        period = 1.0 / config.auto_apply_rate_hz
        elapsed = period if last is None else 1e-9 * (now_ns - last)
        dt = min(max(elapsed, 0.0), 2.0 * period)  # a pause or clock jump is not a licence
        step = rate_limited(
            self._command, advice.recommendation.command,
            config.torque_rate_limit_nm_s * dt, config.wob_rate_limit_n_s * dt,
        )
        if step == self._command:
            return
        if step.surface_torque_nm != self._command.surface_torque_nm:
            self._own["surface_torque"].append(step.surface_torque_nm)
            self._torque_pub.publish(Float64(data=step.surface_torque_nm))
        if step.wob_n != self._command.wob_n:
            self._own["wob"].append(step.wob_n)
            self._wob_pub.publish(Float64(data=step.wob_n))
        self._command, self._rejected = step, None
        self._command_source = "advisor (auto_apply)"
        self._changed()

    # -- parameters ----------------------------------------------------------------------
    def _candidate(self, parameters: list[Parameter]) -> dict[str, Any]:
        values: dict[str, Any] = dict(self._values)
        values.update({p.name: p.value for p in parameters if p.name in ADVISOR_SPECS})
        return values

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            AdvisorConfig.from_values(self._candidate(parameters))
        except ParameterError as error:
            self._logger.warning(f"parameter change refused: {error}")
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _accept_parameters(self, parameters: list[Parameter]) -> None:
        self._values = self._candidate(parameters)
        old, new = self._config, AdvisorConfig.from_values(self._values)
        self._config = new
        if (new.params, new.boundaries_path) != (old.params, old.boundaries_path):
            self._library = self._load_library(new)
        if new.auto_apply != old.auto_apply:
            self._last_apply_ns = None
            self._logger.info(f"auto_apply {'on' if new.auto_apply else 'off'}")
        self._changed()


def main(args: list[str] | None = None) -> int:
    """Console script ``advisor``: run the node until SIGINT; 0 on a clean exit."""
    rclpy.init(args=args)
    try:
        node = AdvisorNode()
    except (
        ParameterError, InvalidParameterValueException, InvalidParameterTypeException
    ) as error:
        print(f"{ADVISOR_NODE_NAME}: invalid parameters: {error}", file=sys.stderr)
        try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    gc.freeze()  # what start-up made lives on: later collections need not scan it
    try:
        spin_until_shutdown(executor, node)
    finally:
        node.report()
        node.destroy_node()
        try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
