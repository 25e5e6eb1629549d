"""The simulator node: steps the model in (scaled) real time and publishes its state in SI.

The node owns no physics; it is the ROS adapter of its parts. Each step it applies the
commands that arrived since the last step (:mod:`.simulator_inbox`, in arrival order),
advances the model by one publish interval (:mod:`.simulator_core`), classifies the bit
speed window (:mod:`.simulator_regime`) and publishes (:mod:`.simulator_messages`).
A dedicated thread paces the steps against absolute wall-clock deadlines
(:mod:`.simulator_pacing`); the executor serves commands, services, parameters and the
heartbeat (regime, /diagnostics from :mod:`.simulator_diagnostics`); one lock guards the
shared state. :meth:`SimulatorNode.step_once` is the step itself, so tests can drive the
node deterministically without the thread.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Mapping
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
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

from drillstring_twin.model import ParameterError, ZenoError

from .interface import (
    BIT_TORQUE_TOPIC,
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    REGIME_TOPIC,
    SIMULATOR_NODE_NAME,
    STATE_QOS,
    SURFACE_SPEED_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .parameter_spec import ParameterValue
from .parameters import ParameterGate
from .runtime import spin_until_shutdown
from .simulator_core import Simulation
from .simulator_diagnostics import DiagnosticsReport, Snapshot
from .simulator_graph import GraphCheck
from .simulator_inbox import Command, CommandInbox
from .simulator_messages import StateMessages, stamp
from .simulator_pacing import STATS_SAMPLES, Pace, PacedLoop, PacingClock, WallClock
from .simulator_settings import PARAMETER_SPECS, SimulatorSettings
from .simulator_window import SampleWindow

HEARTBEAT_PERIOD_S = 1.0
"""Wall-clock period of the regime heartbeat, the graph check and /diagnostics."""

GRAPH_WARNING_PERIOD_S = 10.0
"""The warning about a second simulator on the graph repeats at most this often."""


class SimulatorNode(Node):
    """The real-time twin (node name ``drillstring_simulator``); see the module docstring.

    ``wall_clock`` replaces the wall clock of the paced loop (tests pass a controlled one).
    """

    def __init__(self, wall_clock: PacingClock | None = None, **kwargs: Any) -> None:
        super().__init__(SIMULATOR_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        self._lock = threading.RLock()
        self._parameter_gate = ParameterGate(
            self, PARAMETER_SPECS, self._settings_refusal, self._accept_parameters,
            self._refuse_parameter,
        )
        settings = SimulatorSettings.from_values(self._parameter_gate.values)  # ParameterError
        self._simulation = Simulation(settings)
        self._inbox = CommandInbox()
        self._paused = settings.start_paused
        self._inbox.set_paused(self._paused)
        self._loop = PacedLoop(self, wall_clock or WallClock())
        self._wall = self._loop.clock.now
        self._latencies = SampleWindow(STATS_SAMPLES)
        self._rejected_parameters = 0
        self._last_rejection = ""
        self._graph = GraphCheck(1, 1)
        self._report = DiagnosticsReport(self.get_name(), self._wall())
        self._thread: threading.Thread | None = None
        self.failure: BaseException | None = None

        self._messages = StateMessages(settings.model.n_pipes)
        self._joint_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, STATE_QOS)
        self._bit_pub = self.create_publisher(WrenchStamped, BIT_TORQUE_TOPIC, STATE_QOS)
        self._regime_pub = self.create_publisher(String, REGIME_TOPIC, LATCHED_QOS)
        self._diag_pub = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS
        )
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self._command_subs = {
            kind: self.create_subscription(
                Float64, topic, self._command_callback(kind), COMMAND_QOS,
                event_callbacks=SubscriptionEventCallbacks(message_lost=self._lost_callback(kind)),
            )
            for kind, topic in (
                ("surface_torque", SURFACE_TORQUE_TOPIC),
                ("wob", WOB_TOPIC),
                ("surface_speed", SURFACE_SPEED_TOPIC),
            )
        }
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat)
        simulation = self._simulation
        if settings.top_drive is None:
            drive = f"{simulation.surface_torque_nm:g} N m"
        else:
            drive = (
                f"speed-driven ({settings.top_drive.controller}) at "
                f"{simulation.surface_speed_rad_s:g} rad/s"
            )
        self._logger.info(
            (f"rig '{settings.rig.name}', " if settings.rig is not None else "")
            + f"{settings.model.n_pipes} pipe(s), initial state "
            f"'{settings.initial_state.value}', {drive}, {simulation.wob_n:g} N, "
            f"publishing at {settings.publish_rate_hz:g} Hz (simulated), "
            f"real-time factor {settings.real_time_factor:g}"
            + (", paused" if self._paused else "")
        )

    # -- the paced loop ------------------------------------------------------------------
    def start(self) -> None:
        """Start the paced simulation thread (publishes the initial /clock first)."""
        with self._lock:
            if self._simulation.settings.publish_clock:
                self._clock_pub.publish(Clock(clock=stamp(self._simulation.clock_ns)))
            self._loop.schedule.reanchor(self._simulation.clock_ns)
        self._thread = threading.Thread(target=self._run, name="drillstring-sim", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the simulation thread (idempotent)."""
        self._loop.stop()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._thread = None

    def destroy_node(self) -> None:
        """Stop the loop, then destroy the node."""
        self.stop()
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _run(self) -> None:
        try:
            self._loop.run()
        except Exception as error:
            if not self.context.ok() or self._loop.stopped:
                return  # shutting down: the publishers are gone
            self.failure = error
            self._logger.fatal(f"simulation loop failed: {error!r}")
            self.context.try_shutdown()

    @property
    def pacing(self) -> PacedLoop:
        """The paced loop (its schedule counts overruns and resyncs)."""
        return self._loop

    def pace(self) -> Pace | None:
        """Where the simulation stands for the schedule (None while paused)."""
        with self._lock:
            self._switch_settings()
            if self._paused:
                return None
            settings = self._simulation.settings
            return Pace(
                self._simulation.clock_ns, settings.publish_period_ns, settings.real_time_factor
            )

    def paced_step(self) -> bool:
        """The paced loop's step: :meth:`step_once` unless paused since the loop planned it."""
        with self._lock:
            return not self._paused and self.step_once()

    def step_once(self) -> bool:
        """Apply queued commands and parameter changes, advance one publish interval, publish.

        Returns False when the model refused the step (a Zeno sequence: state unchanged).
        Ignores pause (it is what the paced loop calls when not paused).
        """
        with self._lock:
            self._switch_settings()
            commands = self._inbox.take()
            simulation = self._simulation
            simulation.apply(commands)
            try:
                regime_changed = simulation.step()
            except ZenoError as error:
                self._logger.error(
                    f"step refused by the model, state kept: {error}", throttle_duration_sec=1.0
                )
                return False
            if regime_changed and simulation.regime.report is not None:
                self._regime_pub.publish(String(data=simulation.regime.report.regime.value))
            self._publish_state()
            published = self._wall()
            for command in commands:
                self._latencies.append(published - command.arrival)
            return True

    def _publish_state(self) -> None:
        messages = self._messages
        messages.fill(self._simulation)
        if self._simulation.settings.publish_clock:
            self._clock_pub.publish(messages.clock)
        self._joint_pub.publish(messages.joints)
        self._bit_pub.publish(messages.wrench)

    # -- commands ------------------------------------------------------------------------
    def _command_callback(self, kind: str) -> Any:
        def on_command(message: Float64, info: Mapping[str, Any]) -> None:
            self._inbox.note_sequence(kind, info.get("publication_sequence_number"))
            value = message.data
            settings = self._simulation.accepted
            wrong_mode = settings.drive_mode_refusal(kind)
            refusal = wrong_mode or settings.command_refusal(kind, value)
            if self._inbox.offer(
                Command(kind, value, self._wall()), refusal, wrong_drive_mode=bool(wrong_mode)
            ):
                return
            with self._lock:
                self._last_rejection = str(refusal)
            self._logger.warning(
                f"command rejected: {refusal}; the last good command stays in force",
                throttle_duration_sec=1.0,
            )

        return on_command

    def _lost_callback(self, kind: str) -> Any:
        def on_message_lost(info: QoSMessageLostInfo) -> None:
            self._inbox.note_lost(kind, info.total_count_change)

        return on_message_lost

    @property
    def queued_commands(self) -> int:
        """Commands received and not yet applied (they apply at the next step)."""
        return len(self._inbox)

    # -- services ------------------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        with self._lock:
            self._switch_settings()
            simulation = self._simulation
            simulation.apply(self._inbox.take())  # commands that arrived before the reset
            try:
                simulation.reset()
            except ParameterError as error:
                response.success = False
                response.message = f"reset refused, state kept: {error}"
                self._logger.warning(response.message)
                return response
            response.success = True
            response.message = (
                f"reset to '{simulation.settings.initial_state.value}' at "
                f"t = {1e-9 * simulation.clock_ns:.3f} s with "
                + (
                    f"{simulation.surface_torque_nm:g} N m"
                    if simulation.system.loop is None
                    else f"the setpoint {simulation.surface_speed_rad_s:g} rad/s"
                )
                + f" and {simulation.wob_n:g} N"
            )
        self._logger.info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        with self._lock:
            was_paused = self._paused
            self.set_paused(bool(request.data))
            response.success = True
            now = f"t = {1e-9 * self._simulation.clock_ns:.3f} s"
            if self._paused:
                response.message = ("already paused at " if was_paused else "paused at ") + now
            else:
                response.message = ("running from " if was_paused else "already running at ") + now
        self._logger.info(response.message)
        return response

    def set_paused(self, paused: bool) -> None:
        """Pause or resume the paced loop (what ``~/pause`` does); resuming re-anchors."""
        with self._lock:
            if self._paused and not paused:
                self._loop.schedule.reanchor(self._simulation.clock_ns)
            self._paused = paused
            self._inbox.set_paused(paused)
        self._loop.wake()

    @property
    def paused(self) -> bool:
        """Whether the paced loop is paused."""
        with self._lock:
            return self._paused

    # -- parameters ----------------------------------------------------------------------
    def _settings_refusal(self, values: Mapping[str, ParameterValue]) -> str | None:
        """Why a full set of parameter values is inconsistent, or a change to it refused."""
        try:
            settings = SimulatorSettings.from_values(values)
        except ParameterError as error:
            return str(error)
        with self._lock:
            return self._simulation.accepted.change_refusal(settings)

    def _refuse_parameter(self, reason: str) -> None:
        with self._lock:
            self._rejected_parameters += 1
            self._last_rejection = reason
        self._logger.warning(f"parameter change refused: {reason}")

    def _accept_parameters(
        self, values: Mapping[str, ParameterValue], changed: list[Parameter]
    ) -> None:
        """Queue accepted changes for the next step."""
        with self._lock:
            self._simulation.accepted = SimulatorSettings.from_values(values)
        if changed:
            self._logger.info(
                "parameters accepted: " + ", ".join(f"{p.name} = {p.value!r}" for p in changed)
            )
        self._loop.wake()

    def _switch_settings(self) -> None:
        """Switch to the accepted settings (lock held)."""
        switch = self._simulation.switch_settings()
        if switch is None:
            return
        for change in (switch.pipe_change, switch.loop_change):
            if change is not None:
                self._logger.info(change)
        if switch.pacing_changed:
            self._loop.schedule.reanchor(self._simulation.clock_ns)

    # -- heartbeat: regime, graph check and diagnostics ----------------------------------
    def _check_graph(self) -> None:
        """Look for a second simulator: a node of the same name or another state publisher."""
        graph = GraphCheck.of(self, self._joint_pub.topic_name)
        for kind, subscription in self._command_subs.items():
            single = self.count_publishers(subscription.topic_name) <= 1
            self._inbox.set_single_publisher(kind, single)
        self._graph = graph
        if graph.problem is not None:
            self._logger.warning(
                f"another simulator on the graph? {graph.problem}",
                throttle_duration_sec=GRAPH_WARNING_PERIOD_S,
            )

    def _heartbeat(self) -> None:
        self._check_graph()
        with self._lock:
            simulation = self._simulation
            if simulation.regime.report is not None:
                self._regime_pub.publish(String(data=simulation.regime.report.regime.value))
            if self._paused and simulation.settings.publish_clock:
                self._clock_pub.publish(Clock(clock=stamp(simulation.clock_ns)))
            diagnostics = self.diagnostics()
        self._diag_pub.publish(diagnostics)

    def diagnostics(self) -> DiagnosticArray:
        """The /diagnostics message now (also starts the next rate interval)."""
        with self._lock:
            inbox, queued = self._inbox.snapshot()
            snapshot = Snapshot(
                wall=self._wall(),
                stamp=self.get_clock().now().to_msg(),
                simulation=self._simulation,
                paused=self._paused,
                schedule=self._loop.schedule,
                latencies=self._latencies.values(),
                inbox=inbox,
                queued_commands=queued,
                rejected_parameters=self._rejected_parameters,
                last_rejection=self._last_rejection,
                graph=self._graph,
            )
            return self._report.build(snapshot)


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
