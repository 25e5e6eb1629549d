"""The advisor's look-ahead: the prediction from the live state, and the escape maneuver.

:class:`LookAhead` gives the advisor (:mod:`.advisor`) three outputs:

- ``advisor/prediction`` (diagnostic_msgs/DiagnosticArray, one status, at
  ``prediction_rate_hz`` of wall time): where the ensemble of
  :func:`~drillstring_twin.analysis.lookahead.predict` goes from the latest
  ``joint_states`` sample at the commands in force; keys ``predicted_attractor``,
  ``probability_<label>``, ``time_to_settle_s``, ``horizon_s``, ``followed_s`` (how far
  the last undecided members were followed), ``members``, ``compute_ms``,
  ``state_time_s`` (the twin time of the state predicted from), ``predictions`` and
  ``failures`` (counters). A prediction that takes longer than the period is
  published again until the next one is ready (``state_time_s`` tells).
- the advisory's ``maneuver`` keys (``maneuver``, ``maneuver_kind``, ``maneuver_amount``
  in ``maneuver_amount_unit``, ``maneuver_duration_s``, ``maneuver_confirmed``): inside a
  multistable region with constant rotation, when the twin is in stick-slip or sticking
  or is predicted to go there, the least temporary maneuver
  (:func:`~drillstring_twin.analysis.escape.plan_escape`) for the commands in force;
- the service ``advisor/escape`` (std_srvs/Trigger): carry out the offered maneuver on the
  command topics, then restore the commands exactly. The response says what was started;
  ``escape_state`` on the advisory then says ``executing``, ``watching``, and
  ``succeeded`` when the regime is ``constant_rotation`` ``escape_confirm_s`` after the
  restore, or ``failed`` when it is not within ``escape_watch_s``; a command from the
  topics meanwhile ``aborted`` it (no restore: that command is in force).

The pulse is timed on the node's clock: simulated time under ``use_sim_time``. The
computations run in :class:`~.lookahead_worker.LookAheadWorker`'s thread.
"""

from __future__ import annotations

import math
import time
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from drillstring_twin.analysis.advice import Command, Level
from drillstring_twin.analysis.boundaries import ROTATION, STICK_SLIP, STICKING
from drillstring_twin.analysis.escape import Maneuver, ManeuverLimits
from drillstring_twin.analysis.lookahead import FATES, Prediction, PredictionSettings
from drillstring_twin.analysis.speed_advice import SpeedCommand
from drillstring_twin.model import (
    DrillString,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    SIScale,
    SpeedLoop,
    SpeedPoint,
    measured_state,
)

from .interface import DIAGNOSTICS_QOS, ESCAPE_SERVICE, PREDICTION_TOPIC
from .lookahead_worker import Job, LookAheadWorker, Results
from .parameter_spec import Apply, ParameterSpec
from .simulator_diagnostics import diagnostic_text

if TYPE_CHECKING:
    from .advisor import AdvisorNode

NOT_WANTED = ("offered only inside a multistable region with constant rotation, when the twin "
              "is in (or heading for) stick-slip or sticking, with auto_apply off and "
              "escape_planning on")
STEADY_COMMANDS_S = 1.0
"""Wall seconds the commands must stay unchanged before an escape is planned: a maneuver
is for a fixed operating point, and a command stream (a ramp, auto_apply) must not keep
the worker planning instead of predicting."""
ESCAPE_TICK_S = 0.05
"""Period (node clock) at which a running escape is checked."""

LOOKAHEAD_SPECS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in (
        ParameterSpec("lookahead", True, "-", "predict from the live state and offer escape "
                      "maneuvers", apply=Apply.START_UP),
        ParameterSpec("prediction_horizon_s", 60.0, "s of simulated time",
                      "every member of the ensemble is followed this far", 0.1, 3600.0,
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("prediction_horizon_limit_s", 600.0, "s of simulated time",
                      "members not yet decided are followed up to this", 0.1, 36000.0,
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("prediction_members", 64, "members", "ensemble size", 1, 4096,
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("prediction_noise_angle_rad", 1e-3, "rad",
                      "measurement noise of each twist (standard deviation)", 0.0, 1.0,
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("prediction_noise_speed_rad_s", 2e-3, "rad/s",
                      "measurement noise of each speed (standard deviation)", 0.0, 10.0,
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("prediction_rate_hz", 5.0, "Hz of wall time",
                      "how often advisor/prediction is published", 0.1, 100.0,
                      apply=Apply.START_UP),
        ParameterSpec("escape_planning", True, "-",
                      "plan escape maneuvers (off: the prediction only)",
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("escape_max_duration_s", 60.0, "s of simulated time",
                      "longest pulse an escape maneuver may use", 0.1, 3600.0,
                      apply=Apply.NEXT_ADVISORY),
        ParameterSpec("escape_confirm_s", 30.0, "s of simulated time",
                      "after the restore, the regime must say constant_rotation this late",
                      0.0, 3600.0, apply=Apply.NEXT_ADVISORY),
        ParameterSpec("escape_watch_s", 600.0, "s of simulated time",
                      "an escape whose twin is not in constant rotation this long after the "
                      "restore has failed", 1.0, 36000.0, apply=Apply.NEXT_ADVISORY),
    )
}
"""The advisor's parameters of the look-ahead."""


@dataclass(frozen=True)
class LookAheadConfig:
    """The validated look-ahead parameters (SI)."""

    enabled: bool
    horizon_s: float
    horizon_limit_s: float
    members: int
    noise_angle_rad: float
    noise_speed_rad_s: float
    rate_hz: float
    planning: bool
    max_duration_s: float
    confirm_s: float
    watch_s: float

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> LookAheadConfig:
        """Validate them (after the specs' own checks); ParameterError with the reason."""
        config = cls(*(values[name] for name in LOOKAHEAD_SPECS))
        if config.horizon_limit_s < config.horizon_s:
            raise ParameterError(
                f"prediction_horizon_limit_s {config.horizon_limit_s:g} is below "
                f"prediction_horizon_s {config.horizon_s:g}"
            )
        if config.watch_s < config.confirm_s:
            raise ParameterError(
                f"escape_watch_s {config.watch_s:g} is below escape_confirm_s {config.confirm_s:g}"
            )
        return config

    def prediction_settings(self, scale: SIScale) -> PredictionSettings:
        """The ensemble in model units."""
        return PredictionSettings(
            scale.time_from_si(self.horizon_s), scale.time_from_si(self.horizon_limit_s),
            self.members, self.noise_angle_rad, scale.speed_from_si(self.noise_speed_rad_s),
        )


@lru_cache(maxsize=16)
def _string(params: ModelParameters, loop: SpeedLoop | None) -> DrillString:
    return DrillString(params, loop)


def _status(name: str, level: Level, message: str, values: Mapping[str, object]) -> DiagnosticArray:
    status = DiagnosticStatus(
        level=bytes([int(level)]), name=name, message=message, hardware_id="drillstring",
        values=[KeyValue(key=k, value=diagnostic_text(v)) for k, v in values.items()],
    )
    return DiagnosticArray(status=[status])


@dataclass
class EscapeRun:
    """An escape under way: the commands to restore, and when (node clock, ns) they are
    restored and the outcome is judged."""

    original: Command | SpeedCommand
    restore_ns: int
    judge_ns: int = 0
    give_up_ns: int = 0
    state: str = "executing"
    message: str = ""


class LookAhead:
    """The advisor's look-ahead outputs (module docstring)."""

    def __init__(self, node: AdvisorNode) -> None:
        self._node = node
        self._worker = LookAheadWorker()
        self._joints: JointState | None = None
        self._why_not = "no joint_states sample yet"
        self._run: EscapeRun | None = None
        self._last_run: EscapeRun | None = None
        self._key: Hashable = None  # the commands (and string) of the latest job
        self._key_since = time.monotonic()
        self._publisher = node.create_publisher(DiagnosticArray, PREDICTION_TOPIC, DIAGNOSTICS_QOS)
        node.create_service(Trigger, ESCAPE_SERVICE, self._on_escape)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        node.create_timer(1.0 / node.config.lookahead.rate_hz, self._tick, clock=steady)
        node.create_timer(ESCAPE_TICK_S, self._escape_tick)

    def stop(self) -> None:
        """Stop the worker thread."""
        self._worker.stop()

    def on_joint_states(self, message: JointState) -> None:
        """Keep the latest sample (the state predicted from)."""
        self._joints = message

    @property
    def escape_active(self) -> bool:
        """Whether an escape holds the commands (auto_apply waits)."""
        return self._run is not None and self._run.state == "executing"

    # -- jobs ----------------------------------------------------------------------------
    def _job(self) -> Job | None:
        """The job for the current inputs, or None (the reason in ``_why_not``)."""
        node = self._node
        advice, joints = node.advice, self._joints
        if joints is None or advice is None:
            return None
        speed = node.speed_mode
        try:
            if speed is None:
                if not node.twin_model_matches:
                    self._why_not = "the twin's model parameters are unknown or differ"
                    return None
                n_pipes = node.pipes.pipe_count
                if n_pipes is None or len(joints.name) != n_pipes + 3:
                    self._why_not = "the pipe count is not known yet"
                    return None
                config = node.config
                scale = config.scale
                system = _string(replace(config.params, n_pipes=n_pipes), None)
                command = node.command
                point: OperatingPoint | SpeedPoint = OperatingPoint(
                    scale.torque_from_si(command.surface_torque_nm),
                    scale.wob_from_si(command.wob_n),
                )
                velocities = [scale.speed_from_si(v) for v in joints.velocity]
                state = measured_state(system, joints.position, velocities)
                limits = ManeuverLimits(
                    scale.torque_from_si(config.settings.max_surface_torque_nm),
                    scale.wob_from_si(config.settings.min_wob_n), 0.0,
                    scale.time_from_si(config.lookahead.max_duration_s),
                )
            else:
                twin = speed.twin
                if twin is None:
                    self._why_not = "the speed-driven twin's status is not known yet"
                    return None
                scale = twin.scale
                system = _string(twin.params, twin.top_drive.speed_loop(scale))
                speed_command = speed.command
                point = SpeedPoint(
                    scale.speed_from_si(speed_command.surface_speed_rad_s),
                    scale.wob_from_si(speed_command.wob_n),
                )
                velocities = [scale.speed_from_si(v) for v in joints.velocity]
                state = measured_state(
                    system, joints.position, velocities,
                    scale.torque_from_si(joints.effort[0]), point.setpoint,
                )
                settings = node.config.speed.settings
                limits = ManeuverLimits(
                    0.0, scale.wob_from_si(settings.min_wob_n),
                    scale.speed_from_si(settings.max_surface_speed_rad_s),
                    scale.time_from_si(node.config.lookahead.max_duration_s),
                )
        except (ParameterError, ValueError, IndexError) as error:
            self._why_not = f"the live state is unusable: {error}"
            return None
        known = advice.region != "unknown" and bool(advice.attractors)
        attractors = frozenset(advice.attractors) if known else None
        stamp = joints.header.stamp
        key = (system.params, system.loop, point)
        now = time.monotonic()
        if key != self._key:
            self._key, self._key_since = key, now
        steady = now - self._key_since >= STEADY_COMMANDS_S
        return Job(
            system, state, point, attractors,
            node.config.lookahead.prediction_settings(scale), limits,
            steady and self._plan_wanted(attractors, node.observed_regime),
            key, stamp.sec + 1e-9 * stamp.nanosec,
        )

    def _plan_wanted(self, attractors: frozenset[str] | None, observed: str) -> bool:
        """Inside a multistable region with rotation, when the twin is (or is predicted to
        be) in stick-slip or sticking, no escape is under way and ``auto_apply`` is off (it
        makes the permanent change; every step of it would ask for a new plan) and
        ``escape_planning`` on."""
        if attractors is None or ROTATION not in attractors or len(attractors) < 2:
            return False
        if self._run is not None and self._run.state in ("executing", "watching"):
            return False
        if self._node.config.auto_apply or not self._node.config.lookahead.planning:
            return False
        predicted = self._worker.results().prediction
        heading = predicted.predicted_attractor if predicted is not None else ""
        return observed in (STICK_SLIP, STICKING) or heading in (STICK_SLIP, STICKING)

    def _tick(self) -> None:
        """Submit the newest job and publish the latest prediction."""
        job = self._job()
        if job is not None:
            self._worker.submit(job)
        results = self._worker.results()
        name = f"{self._node.get_name()}: prediction"
        prediction, source = results.prediction, results.prediction_job
        if prediction is None or source is None:
            message = self._why_not if job is None else "the first prediction is being made"
            self._publisher.publish(_status(name, Level.STALE, message, {
                "predicted_attractor": "unknown", "predictions": 0,
                "failures": results.failures,
            }))
            return
        self._publisher.publish(self._prediction_message(name, prediction, source, results))

    def _prediction_message(
        self, name: str, prediction: Prediction, job: Job, results: Results
    ) -> DiagnosticArray:
        scale = self._scale()
        predicted = prediction.predicted_attractor
        level = Level.OK if predicted == ROTATION else Level.WARN
        values: dict[str, object] = {"predicted_attractor": predicted}
        for label in FATES:
            values[f"probability_{label}"] = prediction.probabilities[label]
        values.update({
            "time_to_settle_s": scale.time_to_si(prediction.time_to_settle),
            "horizon_s": scale.time_to_si(prediction.horizon),
            "followed_s": scale.time_to_si(prediction.followed),
            "members": prediction.members,
            "compute_ms": 1e3 * prediction.compute_s,
            "state_time_s": job.state_time_s,
            "predictions": results.predictions,
            "failures": results.failures,
        })
        message = (f"heading for {predicted} "
                   f"(p = {prediction.probabilities[predicted]:.2f}, {prediction.members} members)")
        return _status(name, level, message, values)

    def _scale(self) -> SIScale:
        speed = self._node.speed_mode
        if speed is not None and speed.twin is not None:
            return speed.twin.scale
        return self._node.config.scale

    # -- the advisory's keys ---------------------------------------------------------------
    def advisory_values(self) -> dict[str, str]:
        """The maneuver and escape keys of the advisory."""
        results = self._worker.results()
        plan = results.plan
        job = self._job()
        values: dict[str, object] = {
            "maneuver": "none", "maneuver_kind": "none", "maneuver_amount": math.nan,
            "maneuver_amount_unit": "", "maneuver_duration_s": math.nan,
            "maneuver_confirmed": "false",
        }
        if job is None or not job.plan:
            values["maneuver"] = f"none: {NOT_WANTED if job is not None else self._why_not}"
            if job is not None and self._plan_wanted(job.attractors, self._node.observed_regime):
                values["maneuver"] = "none yet: waiting for the commands to hold still"
        elif results.planning:
            values["maneuver"] = "planning"
        elif plan is not None and plan.key == job.key:
            if plan.maneuver is None:
                values["maneuver"] = f"none: {plan.reason}"
            else:
                values.update(self._maneuver_values(plan.maneuver))
        run = self._run or self._last_run
        values["escape_state"] = "idle" if run is None else run.state
        values["escape_message"] = "" if run is None else run.message
        return {k: diagnostic_text(v) for k, v in values.items()}

    def _maneuver_values(self, maneuver: Maneuver) -> dict[str, object]:
        scale = self._scale()
        unit = {"torque_pulse": "N m", "wob_relief": "N", "combined": "N m",
                "speed_pulse": "rad/s"}[maneuver.kind]
        return {
            "maneuver": maneuver.describe(scale), "maneuver_kind": maneuver.kind,
            "maneuver_amount": maneuver.amount_si(scale), "maneuver_amount_unit": unit,
            "maneuver_duration_s": scale.time_to_si(maneuver.duration),
            "maneuver_confirmed": "true" if maneuver.confirmed else "false",
        }

    # -- the escape ------------------------------------------------------------------------
    def _on_escape(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self._start_escape()
        return response

    def _start_escape(self) -> tuple[bool, str]:
        node = self._node
        if self._run is not None and self._run.state in ("executing", "watching"):
            return False, f"an escape is already {self._run.state}: {self._run.message}"
        results, job = self._worker.results(), self._job()
        if job is None:
            return False, f"no escape: {self._why_not}"
        if not job.plan:
            if self._plan_wanted(job.attractors, node.observed_regime):
                return False, "no maneuver ready yet (the commands just changed); call again"
            return False, f"no escape needed or possible: {NOT_WANTED}"
        plan = results.plan
        if results.planning or plan is None or plan.key != job.key:
            return False, "no maneuver ready yet (planning); call again"
        if plan.maneuver is None:
            return False, f"no escape: {plan.reason}"
        maneuver = plan.maneuver
        scale = self._scale()
        original, pulse = self._pulse_commands(maneuver, scale)
        refusal = self._refusal(pulse)
        if refusal is not None:
            return False, f"no escape: the pulse would be refused: {refusal}"
        now = node.get_clock().now().nanoseconds
        duration_ns = round(1e9 * scale.time_to_si(maneuver.duration))
        text = maneuver.describe(scale)
        self._run = EscapeRun(original, now + duration_ns,
                              message=f"{text}, then back to the commands in force")
        node.apply_own_command(pulse, "advisor (escape)")
        node.get_logger().info(f"escape: {text}")  # type: ignore[no-untyped-call]
        node.changed()
        return True, (f"started: {text}; then the commands return exactly to what they were. "
                      "The advisory's escape_state reports the outcome.")

    def _pulse_commands(
        self, maneuver: Maneuver, scale: SIScale
    ) -> tuple[Command | SpeedCommand, Command | SpeedCommand]:
        """The commands in force, and those during the pulse (SI)."""
        relief = scale.wob_to_si(maneuver.wob_change)
        speed = self._node.speed_mode
        if speed is None:
            now = self._node.command
            torque = now.surface_torque_nm + scale.torque_to_si(maneuver.torque_change)
            return now, Command(torque, now.wob_n - relief)
        held = speed.command
        setpoint = held.surface_speed_rad_s + scale.speed_to_si(maneuver.speed_change)
        return held, SpeedCommand(setpoint, held.wob_n - relief)

    def _refusal(self, command: Command | SpeedCommand) -> str | None:
        config = self._node.config
        if isinstance(command, SpeedCommand):
            return config.speed.settings.command_refusal(
                command.surface_speed_rad_s, command.wob_n
            )
        return config.settings.command_refusal(command.surface_torque_nm, command.wob_n)

    def on_foreign_command(self) -> None:
        """A command from the topics while an escape runs: it is aborted (not restored)."""
        run = self._run
        if run is not None and run.state in ("executing", "watching"):
            run.state = "aborted"
            run.message = "a command arrived on the command topics; it stays in force"
            self._finish()

    def _escape_tick(self) -> None:
        run, node = self._run, self._node
        if run is None:
            return
        now = node.get_clock().now().nanoseconds
        config = node.config.lookahead
        if run.state == "executing" and now >= run.restore_ns:
            node.apply_own_command(run.original, "advisor (escape: restored)")
            run.state = "watching"
            run.judge_ns = now + round(1e9 * config.confirm_s)
            run.give_up_ns = now + round(1e9 * config.watch_s)
            run.message = "commands restored; waiting for constant rotation"
            node.changed()
        elif run.state == "watching" and now >= run.judge_ns:
            if node.observed_regime == ROTATION:
                run.state, run.message = "succeeded", "the twin is in constant rotation"
                self._finish()
            elif now >= run.give_up_ns:
                run.state = "failed"
                run.message = f"the regime is still {node.observed_regime}"
                self._worker.forget_plan()
                self._finish()

    def _finish(self) -> None:
        self._last_run, self._run = self._run, None
        node = self._node
        assert self._last_run is not None
        node.get_logger().info(  # type: ignore[no-untyped-call]
            f"escape {self._last_run.state}: {self._last_run.message}"
        )
        node.changed()
