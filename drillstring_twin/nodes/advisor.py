"""The multistability advisor node: live region, margins and a recommended command.

A thin adapter around :mod:`drillstring_twin.analysis.advice` (:func:`~.advice.advise`):
it converts messages to SI values, validates them and publishes what the analysis says.
The node (``multistability_advisor``) follows the commands on ``cmd/surface_torque`` and
``cmd/wob``, the twin's ``regime``, its pipe count (from the ``joint_states`` names,
:func:`~drillstring_twin.model.pipes.pipe_count`; names alternating between pipe counts,
as from two twins on one topic, hold the count and give an ERROR) and its model
parameters (the simulator's ``model parameters`` status on ``/diagnostics``: any field
that differs from the advisor's or its boundary files' gives an ERROR naming it; until
they are known the advice is at best a WARN saying so). It publishes ``advisory``
(diagnostic_msgs/DiagnosticArray, one status; keys in the README) on every change of these
inputs (changes arriving together, or faster than one per ``MIN_ADVISORY_INTERVAL_S``, are
coalesced) and every second, plus the recommendation on
``advisor/recommended_surface_torque`` and ``advisor/recommended_wob``. At exit it prints
the changes of its level and region (:func:`~.advice_history.format_history`; bounded by
``history_limit``, the dropped ones counted). With ``auto_apply`` it publishes the
recommendation on the command topics itself, moving towards it at most at the configured
rates (on the node's clock: simulated time with ``use_sim_time``).

A twin whose status says ``drive_mode`` ``'speed'`` is advised from its closed-loop map
(:mod:`.advisor_speed`, on ``cmd/surface_speed`` and ``advisor/recommended_surface_speed``).

The model parameters, SI scales, command limits and initial commands have the simulator's
names and defaults (:data:`~.simulator_settings.PARAMETER_SPECS`): load the same
``config/simulator.yaml`` with ``--params-file`` and both agree; the boundary files are
refused unless they were computed for those model parameters. Parameters are declared and
checked by :class:`~.parameters.ParameterGate`.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from drillstring_twin.analysis.advice import (
    UNKNOWN,
    Advice,
    BoundaryLibrary,
    Command,
    Level,
    advise,
    auto_apply_step,
    twin_model_check,
)
from drillstring_twin.analysis.advice_history import ChangeHistory, format_history
from drillstring_twin.analysis.speed_advice import SpeedAdvice, SpeedCommand, history_view
from drillstring_twin.analysis.twin_inputs import (
    UNKNOWN_TWIN_MODEL,
    PipeCountTracker,
    published_drive_mode,
)
from drillstring_twin.model import Regime
from drillstring_twin.model.pipes import DiskNamesError
from drillstring_twin.output import write_json

from .advisor_config import ADVISOR_SPECS, AdvisorConfig, config_refusal
from .advisor_lookahead import LookAhead
from .advisor_speed import SpeedMode
from .interface import (
    ADVISOR_NODE_NAME,
    ADVISORY_TOPIC,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    MODEL_STATUS_NAME,
    RECOMMENDED_SURFACE_TORQUE_TOPIC,
    RECOMMENDED_WOB_TOPIC,
    REGIME_TOPIC,
    SURFACE_SPEED_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .parameter_spec import ParameterValue
from .parameters import ParameterGate
from .runtime import run_node
from .sampling import LatestSamples

HEARTBEAT_PERIOD_S = 1.0
"""Wall-clock period of the advisory heartbeat."""

MIN_ADVISORY_INTERVAL_S = 0.01
"""At most one advisory per this many wall seconds for changes (a command stream is
coalesced); the heartbeat comes on top."""

OWN_ECHOES = 1000
"""Commands this node published whose echo on the command topics is still expected."""

PIPE_COUNT_WINDOW = 20
"""joint_states samples within which a return to the previous pipe count means the names
alternate (two twins on one topic), and that must agree to end it (:class:`PipeCountTracker`)."""

SAMPLE_PERIOD_S = 0.05
"""Wall seconds between reads of the latest joint_states sample (:mod:`.sampling`): the
names and stamp, and the state for the look-ahead; the latest sample is enough."""

def model_status_values(message: DiagnosticArray) -> tuple[dict[str, str], str] | None:
    """The last ``<simulator>: model parameters`` status of a /diagnostics message, as
    (values by key, status name); None if it has none."""
    suffix = f": {MODEL_STATUS_NAME}"
    found = None
    for status in message.status:
        if status.name.endswith(suffix):
            found = ({kv.key: kv.value for kv in status.values}, status.name)
    return found


class AdvisorNode(Node):
    """The advisor (node name ``multistability_advisor``); see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ADVISOR_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        self._parameters_rejected = 0
        self._gate = ParameterGate(
            self, ADVISOR_SPECS, config_refusal, self._accept_parameters, self._refuse_parameter
        )
        self._config = AdvisorConfig.from_values(self._gate.values)  # raises ParameterError
        self._library = self._load_library(self._config)
        self._command = self._config.initial_command
        self._command_source = "initial parameters"
        self._rejected: str | None = None
        self._observed = UNKNOWN
        self.pipes = PipeCountTracker(PIPE_COUNT_WINDOW)
        self._twin_published: tuple[dict[str, str], str] | None = None
        self._twin_model = UNKNOWN_TWIN_MODEL
        self._advice: Advice | SpeedAdvice | None = None
        self._speed: SpeedMode | None = None  # set while the twin is speed-driven
        self._speed_seen: float | None = None  # the last cmd/surface_speed in torque mode
        self._dirty = False
        self._last_change_wall = -math.inf  # the last advisory made for a change
        self._last_apply_ns: int | None = None
        self._own: dict[str, deque[float]] = {
            axis: deque(maxlen=OWN_ECHOES) for axis in ("surface_torque", "wob")
        }
        self.advisories = 0
        self.history = ChangeHistory(self._config.history_limit)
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
        self.create_subscription(Float64, SURFACE_SPEED_TOPIC, self._on_speed, COMMAND_QOS)
        self.create_subscription(String, REGIME_TOPIC, self._on_regime, LATCHED_QOS)
        self.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, DIAGNOSTICS_QOS
        )
        self._samples = LatestSamples(self, "joint_states")
        self._samples.subscribe(JointState, JOINT_STATES_TOPIC, self._on_joint_states)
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
        self._lookahead = LookAhead(self) if self._config.lookahead.enabled else None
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
        reason = self._config.settings.command_refusal(candidate.surface_torque_nm, candidate.wob_n)
        self.note_command(reason)
        if reason is not None:
            self._rejected = reason
        elif candidate == self._command and self._rejected is None:
            return
        else:
            self._command, self._rejected = candidate, None
            self._command_source = "cmd topics"
            self.foreign_command()
        self.changed()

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
        if self._own_echo("wob", message.data):
            return
        if self._speed is not None:
            self._speed.on_command(replace(self._speed.command, wob_n=message.data))
        else:
            self._on_command(replace(self._command, wob_n=message.data))

    def _on_speed(self, message: Float64) -> None:
        self._speed_seen = message.data  # the setpoint if the twin turns out speed-driven
        if self._speed is not None:
            self._speed.on_speed(message.data)

    def _on_regime(self, message: String) -> None:
        if message.data not in {r.value for r in Regime}:
            self._logger.warning(f"unknown regime {message.data!r} ignored",
                                 throttle_duration_sec=1.0)
            return
        if message.data != self._observed:
            self._observed = message.data
            self.changed()

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        found = model_status_values(message)
        if found is not None:
            self._twin_published = found
            self._check_twin_model()

    def _check_twin_model(self) -> None:
        """Compare the twin's model parameters (if known) with the advisor's and its files'
        (a speed-driven twin: hand it to the speed mode)."""
        if self._twin_published is None:
            return
        if published_drive_mode(self._twin_published[0]) == "speed":
            if self._speed is None:
                self._logger.info("the twin is speed-driven: closed-loop advice")
                self._speed = SpeedMode(self, self._command, self._command_source,
                                        self._speed_seen)
            if self._speed.observe_twin(*self._twin_published):
                self.changed()
            return
        if self._speed is not None:
            self._logger.info("the twin is torque-driven again")
            self._speed = None
        check = twin_model_check(*self._twin_published, self._config.scale, self._library)
        if check == self._twin_model:
            return
        self._twin_model = check
        if check.matches:
            self._logger.info(f"the twin's model parameters ({check.source}) match")
        else:
            self._logger.error(
                f"the twin's model parameters ({check.source}) differ: {check.summary()}"
            )
        self.changed()

    def _read_joint_states(self) -> None:
        self._samples.poll()
        publishers = self._samples.node.count_publishers(JOINT_STATES_TOPIC)
        if self.pipes.set_publishers(publishers):
            if publishers > 1:
                self._logger.warning(f"{publishers} publishers on {JOINT_STATES_TOPIC}")
            self.changed()

    def destroy_node(self) -> None:
        """Destroy the joint_states helper node too (and stop the look-ahead's worker)."""
        if self._lookahead is not None:
            self._lookahead.stop()
        self._samples.destroy()
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _on_joint_states(self, message: JointState) -> None:
        stamp = message.header.stamp
        self._twin_time_s = stamp.sec + 1e-9 * stamp.nanosec
        before = self.pipes.pipe_count
        try:
            changed = self.pipes.observe(message.name)
        except DiskNamesError as error:
            self._logger.warning(f"{JOINT_STATES_TOPIC} ignored: {error}",
                                 throttle_duration_sec=1.0)
            return
        if self._lookahead is not None and self.pipes.pipe_count == len(message.name) - 3:
            self._lookahead.on_joint_states(message)
        if not changed:
            return
        for conflict in self.pipes.errors():
            self._logger.warning(conflict, throttle_duration_sec=10.0)
        if before is not None and self.pipes.pipe_count != before:
            self._logger.info(f"pipe count {before} -> {self.pipes.pipe_count}")
        self.changed()

    def changed(self) -> None:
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
    @property
    def advice(self) -> Advice | SpeedAdvice | None:
        """The latest advice published."""
        return self._advice

    # -- what the speed mode uses (:mod:`.advisor_speed`) ---------------------------------
    @property
    def config(self) -> AdvisorConfig:
        """The parameters in force."""
        return self._config

    @property
    def speed_mode(self) -> SpeedMode | None:
        """The speed mode, while the twin is speed-driven."""
        return self._speed

    @property
    def command(self) -> Command:
        """The torque-mode command in force."""
        return self._command

    @property
    def observed_regime(self) -> str:
        """The twin's latest regime."""
        return self._observed

    @property
    def twin_model_matches(self) -> bool:
        """Whether the torque-driven twin's model parameters are known and match."""
        return self._twin_model.matches

    def foreign_command(self) -> None:
        """A new command from the topics (not this node's): a running escape stops."""
        if self._lookahead is not None:
            self._lookahead.on_foreign_command()

    def apply_own_command(self, command: Command | SpeedCommand, source: str) -> None:
        """Publish a command of this node's on the command topics (the axes that change;
        their echoes are ignored) and assess it."""
        if isinstance(command, SpeedCommand):
            if self._speed is not None:
                self._speed.apply_own_command(command, source)
            return
        if command.surface_torque_nm != self._command.surface_torque_nm:
            self._own["surface_torque"].append(command.surface_torque_nm)
            self._torque_pub.publish(Float64(data=command.surface_torque_nm))
        if command.wob_n != self._command.wob_n:
            self.publish_wob(command.wob_n)
        self._command, self._rejected = command, None
        self._command_source = source
        self.changed()

    def note_command(self, refusal: str | None) -> None:
        """Count a command received, and a refused one (logged)."""
        self._received += 1
        if refusal is not None:
            self._rejections += 1
            self._logger.warning(f"command rejected: {refusal}; assessing the last good "
                                 "command", throttle_duration_sec=1.0)

    def publish_wob(self, wob_n: float) -> None:
        """Publish a WOB command of this node's (its echo is ignored)."""
        self._own["wob"].append(wob_n)
        self._wob_pub.publish(Float64(data=wob_n))

    def _heartbeat(self) -> None:
        """The 1 Hz advisory: the last assessment again (a pending change has its own)."""
        self.publish_advisory(reassess=False)

    def publish_advisory(self, reassess: bool = True) -> None:
        """Assess the current inputs and publish the advisory and the recommendation."""
        if reassess:
            self._dirty = False
        config = self._config
        advice = self._advice
        speed = self._speed
        stale = reassess or not isinstance(advice, Advice if speed is None else SpeedAdvice)
        if stale and speed is not None:
            advice = speed.advise(self._observed)
        elif stale or advice is None:
            advice = advise(
                self._library, self._twin_model, self.pipes, config.scale, config.settings,
                self._command, self._observed, self._rejected,
            )
        if isinstance(advice, SpeedAdvice):
            recorded, speed_rad_s = history_view(advice), advice.command.surface_speed_rad_s
        else:
            recorded, speed_rad_s = advice, math.nan
        if self.history.observe(recorded, self._twin_time_s, speed_rad_s):
            text = f"advisory {advice.level.name}: {advice.message}"
            if advice.level <= Level.WARN:
                self._logger.info(text)
            else:
                self._logger.warning(text)
        self._advice = advice
        values = advice.key_values()
        values.update({
            "command_source": self._command_source if speed is None else speed.command_source,
            "commands_received": str(self._received),
            "commands_rejected": str(self._rejections),
            "parameters_rejected": str(self._parameters_rejected),
            "auto_apply": "true" if config.auto_apply else "false",
            "twin_model_parameters": (speed or self._twin_model).summary(),
            "joint_states_publishers": str(self.pipes.publishers),
            "joint_states_rejected": str(self.pipes.rejected),
            "pipe_count_conflicts": str(self.pipes.conflicts),
            "history_changes": str(self.history.total),
            "history_dropped": str(self.history.dropped),
        })
        if self._lookahead is not None:
            values.update(self._lookahead.advisory_values())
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
        target = None if advice.recommendation is None else advice.recommendation.command
        if isinstance(target, SpeedCommand):
            assert speed is not None
            speed.publish_setpoint(target.surface_speed_rad_s)
        elif target is not None:
            self._rec_torque_pub.publish(Float64(data=target.surface_torque_nm))
        if target is not None:
            self._rec_wob_pub.publish(Float64(data=target.wob_n))

    def report(self) -> str:
        """Print what the advisor said (and write ``summary_json`` if set); the text.

        The text goes to standard output, or to standard error when the JSON does."""
        target = self._config.summary_json
        text = format_history(self.history, ADVISOR_NODE_NAME) + (
            f"\nCommands received: {self._received} ({self._rejections} rejected)"
        )
        print(text, file=sys.stderr if target == "-" else sys.stdout, flush=True)
        if target:
            write_json(self.history.record(), target)
        return text

    def _auto_apply_step(self) -> None:
        """With auto_apply, one rate-limited step of the commands towards the recommendation."""
        now_ns = self.get_clock().now().nanoseconds
        last, self._last_apply_ns = self._last_apply_ns, now_ns
        config = self._config
        advice = self._advice
        if not config.auto_apply or advice is None or advice.recommendation is None:
            return
        if self._lookahead is not None and self._lookahead.escape_active:
            return
        period = 1.0 / config.auto_apply_rate_hz
        if isinstance(advice, SpeedAdvice):
            if self._speed is not None:
                self._speed.auto_apply_step(
                    advice, period if last is None else 1e-9 * (now_ns - last), period
                )
            return
        step = auto_apply_step(
            self._command, advice.recommendation.command,
            period if last is None else 1e-9 * (now_ns - last), period,
            config.torque_rate_limit_nm_s, config.wob_rate_limit_n_s,
        )
        if step != self._command:
            self.apply_own_command(step, "advisor (auto_apply)")

    # -- parameters ----------------------------------------------------------------------
    def _refuse_parameter(self, reason: str) -> None:
        self._parameters_rejected += 1
        self._logger.warning(f"parameter change refused: {reason}")

    def _accept_parameters(
        self, values: Mapping[str, ParameterValue], changed: list[Parameter]
    ) -> None:
        old, new = self._config, AdvisorConfig.from_values(values)
        self._config = new
        if (new.params, new.boundaries_path) != (old.params, old.boundaries_path):
            self._library = self._load_library(new)
        if new.boundaries_path != old.boundaries_path and self._speed is not None:
            self._speed.load_library()
        if new.auto_apply != old.auto_apply:
            self._last_apply_ns = None
            self._logger.info(f"auto_apply {'on' if new.auto_apply else 'off'}")
        self._check_twin_model()
        self.changed()


def main(args: list[str] | None = None) -> int:
    """Console script ``advisor``: run the node until SIGINT (exit codes:
    :func:`~.runtime.run_node`)."""
    return run_node(ADVISOR_NODE_NAME, args, AdvisorNode)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
