"""The simulator node: steps the model in (scaled) real time and publishes its state in SI.

The node owns no physics. Each step it applies the commands that arrived since the last
step (in arrival order), advances :class:`~drillstring_twin.model.Stepper` by one publish
interval, classifies the bit speed window with :func:`~drillstring_twin.model.classify`
and publishes. A dedicated thread paces the steps against absolute wall-clock deadlines
(``time.perf_counter``); the executor serves commands, services and parameters; one lock
guards the shared state. :meth:`SimulatorNode.step_once` is the step itself, so tests
can drive the node deterministically without the thread.

Effort in ``joint_states`` (N m): ``rotary_table`` the applied surface torque; ``pipe_i``
and ``collar`` the torque transmitted by the link below the disk (stiffness times twist
plus damping times speed difference); ``bit`` the torque on bit (friction in slip, eq. (4);
reaction in stick, eq. (8)). Stamps are simulated time, the same as ``/clock``.
"""

from __future__ import annotations

import array
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from numpy.typing import NDArray
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger

from drillstring_twin.model import (
    DrillString,
    HybridState,
    ParameterError,
    Regime,
    RegimeReport,
    Stepper,
    ZenoError,
    change_pipe_count,
    classify,
    disk_names,
)

from .interface import (
    BIT_TORQUE_TOPIC,
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    MODEL_STATUS_NAME,
    REGIME_TOPIC,
    SIMULATOR_NODE_NAME,
    STATE_QOS,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .parameter_spec import ParameterValue
from .parameters import ParameterGate
from .runtime import spin_until_shutdown
from .simulator_settings import PARAMETER_SPECS, SimulatorSettings

FloatArray = NDArray[np.float64]

HEARTBEAT_PERIOD_S = 1.0
"""Wall-clock period of the regime heartbeat and /diagnostics."""

MAX_LAG_S = 0.5
"""When the loop falls this far (wall seconds) behind its deadlines it stops catching up
and re-anchors the schedule (counted as a resync)."""

SPIN_S = 1e-3
"""The loop sleeps until this long (at most a quarter of the period) before a deadline,
then spins to it: wake-ups from sleeps of several ms came up to 5 ms late on the reference
machine."""

STATS_SAMPLES = 2000
"""Recent latency and lateness samples kept for the percentiles in /diagnostics."""

_WARN_REGIMES = (Regime.STICK_SLIP, Regime.BIT_STICKING)


class SampleWindow:
    """A fixed-capacity sliding window of floats with a contiguous, ordered view."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._buffer = np.zeros(2 * capacity)
        self._next = 0
        self._count = 0

    def append(self, value: float) -> None:
        """Add a sample, dropping the oldest when full."""
        self._buffer[self._next] = value
        self._buffer[self._next + self.capacity] = value
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def __len__(self) -> int:
        return self._count

    def values(self) -> FloatArray:
        """The samples, oldest first (a view)."""
        if self._count < self.capacity:
            return self._buffer[: self._count]
        return self._buffer[self._next : self._next + self.capacity]

    def resized(self, capacity: int) -> SampleWindow:
        """A window of another capacity holding the latest samples of this one."""
        window = SampleWindow(capacity)
        for value in self.values()[-capacity:]:
            window.append(float(value))
        return window


@dataclass
class _Counters:
    """What /diagnostics reports about input and timing."""

    steps: int = 0
    applied_commands: int = 0
    rejected_commands: dict[str, int] = field(
        default_factory=lambda: {"surface_torque": 0, "wob": 0}
    )
    rejected_parameters: int = 0
    last_rejection: str = ""
    overruns: int = 0
    resyncs: int = 0
    zeno_errors: int = 0
    pipe_changes: int = 0
    last_pipe_change: str = ""


def _settings_refusal(values: Mapping[str, ParameterValue]) -> str | None:
    """Why a full set of simulator parameter values is inconsistent, or None."""
    try:
        SimulatorSettings.from_values(values)
    except ParameterError as error:
        return str(error)
    return None


def _text(value: object) -> str:
    """A diagnostic value as text (floats to 9 significant digits)."""
    return f"{value:.9g}" if isinstance(value, float) else str(value)


def _stamp(nanoseconds: int) -> TimeMsg:
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def _percentiles_ms(samples: Iterable[float]) -> tuple[float, float, float]:
    """(p50, p99, max) of samples in seconds, in milliseconds; NaN when there are none."""
    values = np.fromiter(samples, dtype=np.float64)
    if values.size == 0:
        return math.nan, math.nan, math.nan
    p50, p99 = np.percentile(values, [50.0, 99.0])
    return 1e3 * float(p50), 1e3 * float(p99), 1e3 * float(values.max())


class SimulatorNode(Node):
    """The real-time twin (node name ``drillstring_simulator``); see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(SIMULATOR_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        self._lock = threading.RLock()
        self._parameter_gate = ParameterGate(
            self, PARAMETER_SPECS, _settings_refusal, self._accept_parameters,
            self._refuse_parameter,
        )
        settings = SimulatorSettings.from_values(self._parameter_gate.values)  # ParameterError
        self._settings = settings
        self._accepted = settings
        self._system = DrillString(settings.model)
        self._stepper = Stepper(
            self._system, settings.initial_hybrid_state(self._system), settings.integration_step
        )
        self._surface_torque_nm = settings.initial_surface_torque_nm
        self._wob_n = settings.initial_wob_n
        self._point = settings.operating_point(self._surface_torque_nm, self._wob_n)
        # load the compiled kernels now, not in the first paced step (on a throwaway copy)
        Stepper(self._system, self._stepper.state, settings.integration_step).advance(
            1e-6, self._point
        )
        self._commands: deque[tuple[str, float, float]] = deque()
        self._clock_ns = 0
        self._window = SampleWindow(settings.regime_samples)
        self._since_classified = 0
        self._report: RegimeReport | None = None
        self._counters = _Counters()
        self._latencies: deque[float] = deque(maxlen=STATS_SAMPLES)
        self._lateness: deque[float] = deque(maxlen=STATS_SAMPLES)
        self._paused = settings.start_paused
        self._anchor_wall = time.perf_counter()
        self._anchor_ns = 0
        self._last_report = (time.perf_counter(), 0, 0, 0)  # wall, clock ns, steps, overruns
        self._last_rejections = 0
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.failure: BaseException | None = None

        self._joints_msg = JointState(name=disk_names(settings.model.n_pipes))
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = "bit"
        self._clock_msg = Clock()
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, STATE_QOS)
        self._bit_pub = self.create_publisher(WrenchStamped, BIT_TORQUE_TOPIC, STATE_QOS)
        self._regime_pub = self.create_publisher(String, REGIME_TOPIC, LATCHED_QOS)
        self._diag_pub = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS
        )
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self.create_subscription(
            Float64, SURFACE_TORQUE_TOPIC, self._on_surface_torque, COMMAND_QOS
        )
        self.create_subscription(Float64, WOB_TOPIC, self._on_wob, COMMAND_QOS)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat)
        self._logger.info(
            f"{settings.model.n_pipes} pipe(s), initial state '{settings.initial_state.value}', "
            f"{self._surface_torque_nm:g} N m, {self._wob_n:g} N, "
            f"publishing at {settings.publish_rate_hz:g} Hz (simulated), "
            f"real-time factor {settings.real_time_factor:g}"
            + (", paused" if self._paused else "")
        )

    # -- the simulation loop -------------------------------------------------------------
    def start(self) -> None:
        """Start the paced simulation thread (publishes the initial /clock first)."""
        with self._lock:
            if self._settings.publish_clock:
                self._clock_pub.publish(Clock(clock=_stamp(self._clock_ns)))
            self._reanchor()
        self._thread = threading.Thread(target=self._run, name="drillstring-sim", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the simulation thread (idempotent)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._thread = None

    def destroy_node(self) -> None:
        """Stop the loop, then destroy the node."""
        self.stop()
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                deadline = self._next_deadline()
                if deadline is None:  # paused
                    self._wake.wait(0.1)
                    self._wake.clear()
                    continue
                spin = min(SPIN_S, 0.25 * self._wall_period())
                remaining = deadline - time.perf_counter()
                if remaining > spin and self._wake.wait(remaining - spin):
                    self._wake.clear()  # pause, stop or a pacing change: re-plan
                    continue
                while time.perf_counter() < deadline:
                    pass  # the last stretch spun: waking from a long sleep is late on a VM
                if self.step_once() and deadline > -math.inf:
                    self._record_lateness(time.perf_counter() - deadline)
        except Exception as error:
            if not self.context.ok() or self._stop.is_set():
                return  # shutting down: the publishers are gone
            self.failure = error
            self._logger.fatal(f"simulation loop failed: {error!r}")
            self.context.try_shutdown()

    def _next_deadline(self) -> float | None:
        """Wall time at which the next state is due; None while paused, -inf at factor 0."""
        with self._lock:
            self._apply_pending_settings()
            if self._paused:
                return None
            rtf = self._settings.real_time_factor
            if rtf == 0.0:
                return -math.inf
            due_ns = self._clock_ns + self._settings.publish_period_ns - self._anchor_ns
            return self._anchor_wall + 1e-9 * due_ns / rtf

    def _wall_period(self) -> float:
        """Wall seconds between published states (0 at real-time factor 0)."""
        settings = self._settings
        rtf = settings.real_time_factor
        return 1e-9 * settings.publish_period_ns / rtf if rtf > 0.0 else 0.0

    def _record_lateness(self, lateness: float) -> None:
        with self._lock:
            self._lateness.append(lateness)
            rtf = self._settings.real_time_factor
            if rtf > 0.0 and lateness > 1e-9 * self._settings.publish_period_ns / rtf:
                self._counters.overruns += 1
            if lateness > MAX_LAG_S:
                self._counters.resyncs += 1
                self._reanchor()

    def _reanchor(self) -> None:
        """Restart the deadline schedule from now (after a pause, resync or pacing change)."""
        self._anchor_wall = time.perf_counter()
        self._anchor_ns = self._clock_ns

    def step_once(self) -> bool:
        """Apply queued commands and parameter changes, advance one publish interval, publish.

        Returns False when the model refused the step (a Zeno sequence: state unchanged).
        Ignores pause (it is what the paced loop calls when not paused).
        """
        with self._lock:
            self._apply_pending_settings()
            arrivals = self._apply_commands()
            settings = self._settings
            interval = settings.scale.time_from_si(1e-9 * settings.publish_period_ns)
            try:
                self._stepper.advance(interval, self._point)
            except ZenoError as error:
                self._counters.zeno_errors += 1
                self._logger.error(
                    f"step refused by the model, state kept: {error}", throttle_duration_sec=1.0
                )
                return False
            self._clock_ns += settings.publish_period_ns
            self._counters.steps += 1
            self._sample_regime()
            self._publish_state()
            published = time.perf_counter()
            self._latencies.extend(published - arrival for arrival in arrivals)
            return True

    # -- state and commands (call with the lock held) ------------------------------------
    def _apply_commands(self) -> list[float]:
        """Apply every queued command in arrival order; return their arrival times."""
        arrivals = []
        while self._commands:
            kind, value, arrival = self._commands.popleft()
            if kind == "surface_torque":
                self._surface_torque_nm = value
            else:
                self._wob_n = value
            arrivals.append(arrival)
        if arrivals:
            self._counters.applied_commands += len(arrivals)
            self._point = self._settings.operating_point(self._surface_torque_nm, self._wob_n)
        return arrivals

    def _sample_regime(self) -> None:
        state = self._stepper.state
        self._window.append(
            self._settings.scale.speed_to_si(float(self._system.bit_speed(state.y)))
        )
        self._since_classified += 1
        if self._since_classified < self._settings.regime_stride or len(self._window) < 2:
            return  # (one sample says nothing about a regime)
        self._since_classified = 0
        previous = self._report.regime if self._report is not None else None
        self._report = classify(
            self._window.values(),
            1.0 / self._settings.publish_rate_hz,
            previous=previous,
        )
        if self._report.regime != previous:
            self._regime_pub.publish(String(data=self._report.regime.value))

    def _publish_state(self) -> None:
        """Publish /clock, joint_states and bit_torque (messages reused: no allocation)."""
        settings = self._settings
        scale = settings.scale
        system = self._system
        state = self._stepper.state
        sec, nanosec = divmod(self._clock_ns, 1_000_000_000)
        if settings.publish_clock:
            self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = sec, nanosec
            self._clock_pub.publish(self._clock_msg)
        bit_torque = scale.torque_to_si(system.bit_torque(state.y, state.mode, self._point.eps))
        effort = np.empty(system.n_disks)
        effort[0] = self._surface_torque_nm
        effort[1:-1] = system.link_torques(state.y)[1:] * scale.torque_unit
        effort[-1] = bit_torque
        joints = self._joints_msg
        joints.header.stamp.sec, joints.header.stamp.nanosec = sec, nanosec
        joints.position = array.array("d", system.angles(state.y).tobytes())
        joints.velocity = array.array("d", (system.speeds(state.y) * scale.speed_unit).tobytes())
        joints.effort = array.array("d", effort.tobytes())
        self._joint_pub.publish(joints)
        wrench = self._wrench_msg
        wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, nanosec
        wrench.wrench.force.z = self._wob_n
        wrench.wrench.torque.z = bit_torque
        self._bit_pub.publish(wrench)

    def _enqueue(self, kind: str, value: float) -> None:
        arrival = time.perf_counter()
        with self._lock:
            reason = self._accepted.command_refusal(kind, value)
            if reason is None:
                self._commands.append((kind, value, arrival))
                return
            self._counters.rejected_commands[kind] += 1
            self._counters.last_rejection = reason
        self._logger.warning(
            f"command rejected: {reason}; the last good command stays in force",
            throttle_duration_sec=1.0,
        )

    def _on_surface_torque(self, message: Float64) -> None:
        self._enqueue("surface_torque", message.data)

    def _on_wob(self, message: Float64) -> None:
        self._enqueue("wob", message.data)

    @property
    def queued_commands(self) -> int:
        """Commands received and not yet applied (they apply at the next step)."""
        with self._lock:
            return len(self._commands)

    # -- services ------------------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        with self._lock:
            self._apply_pending_settings()
            self._apply_commands()  # commands that arrived before the reset, in order
            settings = self._settings
            try:
                initial = settings.initial_hybrid_state(self._system)
            except ParameterError as error:
                response.success = False
                response.message = f"reset refused, state kept: {error}"
                self._logger.warning(response.message)
                return response
            time_now = self._stepper.state.time
            self._stepper = Stepper(
                self._system, HybridState(initial.y, initial.mode, time_now),
                settings.integration_step,
            )
            self._surface_torque_nm = settings.initial_surface_torque_nm
            self._wob_n = settings.initial_wob_n
            self._point = settings.operating_point(self._surface_torque_nm, self._wob_n)
            self._window = SampleWindow(settings.regime_samples)
            self._since_classified = 0
            response.success = True
            response.message = (
                f"reset to '{settings.initial_state.value}' at t = {1e-9 * self._clock_ns:.3f} s"
                f" with {self._surface_torque_nm:g} N m and {self._wob_n:g} N"
            )
        self._logger.info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        with self._lock:
            was_paused = self._paused
            self._paused = bool(request.data)
            if was_paused and not self._paused:
                self._reanchor()
            response.success = True
            now = f"t = {1e-9 * self._clock_ns:.3f} s"
            if self._paused:
                response.message = ("already paused at " if was_paused else "paused at ") + now
            else:
                response.message = ("running from " if was_paused else "already running at ") + now
        self._wake.set()
        self._logger.info(response.message)
        return response

    @property
    def paused(self) -> bool:
        """Whether the paced loop is paused."""
        with self._lock:
            return self._paused

    # -- parameters ----------------------------------------------------------------------
    def _refuse_parameter(self, reason: str) -> None:
        with self._lock:
            self._counters.rejected_parameters += 1
            self._counters.last_rejection = reason
        self._logger.warning(f"parameter change refused: {reason}")

    def _accept_parameters(
        self, values: Mapping[str, ParameterValue], changed: list[Parameter]
    ) -> None:
        """Queue accepted changes for the next step."""
        with self._lock:
            self._accepted = SimulatorSettings.from_values(values)
        if changed:
            self._logger.info(
                "parameters accepted: " + ", ".join(f"{p.name} = {p.value!r}" for p in changed)
            )
        self._wake.set()

    def _apply_pending_settings(self) -> None:
        """Switch to the accepted settings (lock held): rebuild what they change."""
        new, old = self._accepted, self._settings
        if new is old:
            return
        state = self._stepper.state
        if new.model != old.model:
            system = DrillString(new.model)
            if new.model.n_pipes != old.model.n_pipes:
                state = change_pipe_count(self._system, state, system)
                self._record_pipe_change(old.model.n_pipes, new.model.n_pipes, state, system)
                self._joints_msg.name = disk_names(new.model.n_pipes)
            self._system = system
        if new.model != old.model or new.integration_step != old.integration_step:
            self._stepper = Stepper(self._system, state, new.integration_step)
        if new.scale != old.scale or new.publish_rate_hz != old.publish_rate_hz:
            self._window = SampleWindow(new.regime_samples)  # samples would mix units/spacing
            self._since_classified = 0
        elif new.regime_samples != old.regime_samples:
            self._window = self._window.resized(new.regime_samples)
        self._settings = new
        self._point = new.operating_point(self._surface_torque_nm, self._wob_n)
        if (
            new.real_time_factor != old.real_time_factor
            or new.publish_rate_hz != old.publish_rate_hz
        ):
            self._reanchor()

    def _record_pipe_change(
        self, old_n: int, new_n: int, state: HybridState, system: DrillString
    ) -> None:
        speed = self._settings.scale.speed_to_si(float(system.speeds(state.y)[0]))
        when = f"t = {1e-9 * self._clock_ns:.3f} s"
        if new_n > old_n:
            what = (
                f"{new_n - old_n} pipe(s) inserted below the rotary table with zero twist at "
                f"the table's speed {speed:.4g} rad/s"
            )
        else:
            what = (
                f"{old_n - new_n} top pipe(s) removed; their twist was merged into the "
                "table's link (the other disks keep their angles)"
            )
        message = f"n_pipes {old_n} -> {new_n} at {when}: {what}"
        self._counters.pipe_changes += 1
        self._counters.last_pipe_change = message
        self._logger.info(message)

    # -- heartbeat: regime and diagnostics -----------------------------------------------
    def _heartbeat(self) -> None:
        with self._lock:
            if self._report is not None:
                self._regime_pub.publish(String(data=self._report.regime.value))
            if self._paused and self._settings.publish_clock:
                self._clock_pub.publish(Clock(clock=_stamp(self._clock_ns)))
            diagnostics = self._diagnostics()
        self._diag_pub.publish(diagnostics)

    def _diagnostics(self) -> DiagnosticArray:
        """The /diagnostics message (lock held): regime, real time, input."""
        settings, counters, report = self._settings, self._counters, self._report
        wall, clock_ns, steps = time.perf_counter(), self._clock_ns, counters.steps
        overruns = counters.overruns
        last_wall, last_ns, last_steps, last_overruns = self._last_report
        elapsed = max(wall - last_wall, 1e-9)
        achieved_rtf = 1e-9 * (clock_ns - last_ns) / elapsed
        achieved_rate = (steps - last_steps) / elapsed
        self._last_report = (wall, clock_ns, steps, overruns)
        stamp = self.get_clock().now().to_msg()
        prefix = self.get_name()

        def status(name: str, level: bytes, message: str, values: dict[str, Any]) -> Any:
            return DiagnosticStatus(
                level=level, name=f"{prefix}: {name}", message=message, hardware_id="drillstring",
                values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()],
            )

        regime = report.regime if report is not None else Regime.TRANSIENT
        regime_status = status(
            "regime",
            DiagnosticStatus.WARN if regime in _WARN_REGIMES else DiagnosticStatus.OK,
            regime.value,
            {
                "regime": regime.value,
                "ssi": report.ssi if report else math.nan,
                "stick_fraction": report.stick_fraction if report else math.nan,
                "period_s": report.period if report else math.nan,
                "mean_bit_speed_rad_s": report.mean_speed if report else math.nan,
                "surface_torque_nm": self._surface_torque_nm,
                "wob_n": self._wob_n,
                "ups": self._point.ups,
                "eps": self._point.eps,
                "n_pipes": settings.model.n_pipes,
                "sim_time_s": 1e-9 * clock_ns,
                "paused": self._paused,
                "pipe_changes": counters.pipe_changes,
                "last_pipe_change": counters.last_pipe_change,
            },
        )
        requested = settings.real_time_factor
        slow = requested > 0.0 and not self._paused and achieved_rtf < 0.95 * requested
        late = overruns > last_overruns
        lateness = _percentiles_ms(self._lateness)
        latency = _percentiles_ms(self._latencies)
        timing_status = status(
            "real time",
            DiagnosticStatus.WARN if (slow or late) else DiagnosticStatus.OK,
            f"achieved real-time factor {achieved_rtf:.3g} (requested {requested:g})",
            {
                "requested_real_time_factor": requested,
                "achieved_real_time_factor": achieved_rtf,
                "requested_publish_rate_hz_wall": settings.publish_rate_hz * requested,
                "achieved_publish_rate_hz_wall": achieved_rate,
                "steps": steps,
                "step_overruns": overruns,
                "resyncs": counters.resyncs,
                "zeno_errors": counters.zeno_errors,
                "lateness_p50_ms": lateness[0],
                "lateness_p99_ms": lateness[1],
                "lateness_max_ms": lateness[2],
                "command_latency_p50_ms": latency[0],
                "command_latency_p99_ms": latency[1],
                "command_latency_max_ms": latency[2],
            },
        )
        rejected = sum(counters.rejected_commands.values())
        input_status = status(
            "input",
            DiagnosticStatus.WARN if rejected > self._last_rejections else DiagnosticStatus.OK,
            f"{counters.applied_commands} commands applied, {rejected} rejected",
            {
                "applied_commands": counters.applied_commands,
                "queued_commands": len(self._commands),
                "rejected_commands": rejected,
                "rejected_surface_torque": counters.rejected_commands["surface_torque"],
                "rejected_wob": counters.rejected_commands["wob"],
                "rejected_parameters": counters.rejected_parameters,
                "last_rejection": counters.last_rejection,
            },
        )
        self._last_rejections = rejected
        if counters.zeno_errors:
            timing_status.level = DiagnosticStatus.ERROR
        model_status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f"{prefix}: {MODEL_STATUS_NAME}",
            message="model and SI-scale parameters in force", hardware_id="drillstring",
            values=[KeyValue(key=k, value=repr(v)) for k, v in settings.model_values().items()],
        )
        message = DiagnosticArray(
            status=[regime_status, timing_status, input_status, model_status]
        )
        message.header.stamp = stamp
        return message


def main(args: list[str] | None = None) -> int:
    """Console script ``simulator``: run the node until SIGINT; 0 on a clean exit."""
    rclpy.init(args=args)
    try:
        node = SimulatorNode()
    except (
        ParameterError,
        InvalidParameterValueException,
        InvalidParameterTypeException,
    ) as error:
        print(f"{SIMULATOR_NODE_NAME}: invalid parameters: {error}", file=sys.stderr)
        try_shutdown()
        return 2
    sys.setswitchinterval(5e-4)  # let the paced thread take the GIL promptly
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.start()
    try:
        spin_until_shutdown(executor, node)
    finally:
        node.stop()
        failure = node.failure
        node.destroy_node()
        try_shutdown()
    return 1 if failure is not None else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
