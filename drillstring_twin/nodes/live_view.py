"""The driller's live view: the twin in Foxglove (or Lichtblick), through the Foxglove SDK's
WebSocket server.

The node ``drillstring_live_view`` (executable ``live_view``) listens to the twin and the
advisor and serves what it hears on a Foxglove WebSocket server (``host``:``port``, default
127.0.0.1:8765): the disk speeds in rad/s and rpm, the surface torque, torque on bit and
WOB, the commands in force, the regime, the advisory, the prediction, and the region map
as a PNG image with the operating point, its trail and the recommended point (channels:
:mod:`.live_view_channels`; map: :mod:`.live_view_map`). The server has the time
capability: it broadcasts the twin's simulated time from ``/clock`` (or the joint_states
stamps without it), and every message is logged at simulated time, so plots have the
twin's time axis.

It owns no physics: it converts and forwards. ``joint_states``, ``bit_torque`` and
``/clock`` arrive at the twin's step rate (kHz at high real-time factors), so they are read
as the advisor reads ``joint_states``: a hidden helper node keeps the latest sample of each
(:mod:`.sampling`) and is polled ``state_rate_hz`` times per wall second; each sample
forwarded is one the twin published, unchanged.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import foxglove
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from foxglove.channels import CompressedImageChannel
from foxglove.messages import CompressedImage, Timestamp
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from drillstring_twin.model import ParameterError
from drillstring_twin.model.pipes import DiskNamesError, pipe_count
from drillstring_twin.resources import config_file

from . import live_view_channels as channels
from .interface import (
    ADVISORY_TOPIC,
    BIT_TORQUE_TOPIC,
    CLOCK_TOPIC,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    MODEL_STATUS_NAME,
    PREDICTION_TOPIC,
    REGIME_TOPIC,
    SIMULATOR_NODE_NAME,
    SURFACE_SPEED_TOPIC,
    SURFACE_TORQUE_TOPIC,
    TOP_DRIVE_STATUS_NAME,
    WOB_TOPIC,
)
from .live_view_map import LiveMap, MapSettings
from .parameter_spec import Apply, ParameterSpec, ParameterValue
from .parameters import ParameterGate
from .runtime import run_node
from .sampling import LatestSamples

LIVE_VIEW_NODE_NAME = "drillstring_live_view"
SERVER_NAME = "drillstring_twin"
HEARTBEAT_PERIOD_S = 1.0
"""Wall seconds between repeats of the slow channels (commands, status, the last map), so
that a viewer that connects late sees them."""
REGIME_STATUS_NAME = "regime"



def _start_up(name: str, default: ParameterValue, unit: str, description: str,
              low: float | None = None, high: float | None = None) -> ParameterSpec:
    return ParameterSpec(name, default, unit, description, low, high, apply=Apply.START_UP)


LIVE_VIEW_SPECS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in (
        _start_up("host", "127.0.0.1", "-", "address the WebSocket server binds to"),
        _start_up("port", 8765, "-", "TCP port of the WebSocket server (0: any free port)",
                  0, 65535),
        _start_up("state_rate_hz", 20.0, "Hz (wall)",
                  "samples of joint_states, bit_torque and /clock forwarded per second",
                  1.0, 1000.0),
        _start_up("map_rate_hz", 2.0, "Hz (wall)",
                  "most drawings of the region map per second (it is drawn when the "
                  "commands, the recommendation or the twin change)", 0.1, 20.0),
        _start_up("map_width", 800, "pixels", "width of the region map image", 640, 4000),
        _start_up("map_height", 600, "pixels", "height of the region map image", 480, 4000),
        _start_up("trail_s", 600.0, "s (simulated)",
                  "how much of the operating point's past the map's trail shows", 1.0, 1e7),
        _start_up("boundaries_path", "", "-",
                  "boundary files (a file or a directory); '' = the installed "
                  "config/boundaries"),
    )
}


@dataclass(frozen=True)
class LiveViewConfig:
    """The live view's settings, from its parameters."""

    host: str
    port: int
    state_period_s: float
    map_settings: MapSettings

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> LiveViewConfig:
        """Checked settings; ParameterError naming the parameter."""
        host = str(values["host"]).strip()
        if not host:
            raise ParameterError("host must not be empty")
        path = Path(values["boundaries_path"] or config_file("boundaries"))
        return cls(
            host=host,
            port=int(values["port"]),
            state_period_s=1.0 / float(values["state_rate_hz"]),
            map_settings=MapSettings(
                boundaries_path=path,
                width=int(values["map_width"]),
                height=int(values["map_height"]),
                trail_s=float(values["trail_s"]),
                min_interval_s=1.0 / float(values["map_rate_hz"]),
            ),
        )


def stamp_ns(stamp: TimeMsg) -> int:
    """A ROS time stamp in nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _level(status: Any) -> int:
    """A DiagnosticStatus level as a number (rclpy gives it as one byte)."""
    level = status.level
    return int.from_bytes(level, "little") if isinstance(level, bytes) else int(level)


def _status_values(message: DiagnosticArray, name: str) -> tuple[int, str, dict[str, str]] | None:
    """Level, message and keys of the simulator's status ``name`` in ``message``, if there."""
    for status in message.status:
        if status.name == f"{SIMULATOR_NODE_NAME}: {name}" or status.name.endswith(
            f"/{SIMULATOR_NODE_NAME}: {name}"
        ):
            return _level(status), status.message, {kv.key: kv.value for kv in status.values}
    return None


def _only_status(message: DiagnosticArray) -> tuple[int, str, dict[str, str]] | None:
    """The single status of an advisory or prediction array."""
    if not message.status:
        return None
    status = message.status[0]
    return _level(status), status.message, {kv.key: kv.value for kv in status.values}


class LiveViewNode(Node):
    """The live view (node name ``drillstring_live_view``); see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(LIVE_VIEW_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        self._gate = ParameterGate(self, LIVE_VIEW_SPECS, lambda _values: None,
                                   lambda _values, _changed: None, self._logger.warning)
        self.config = LiveViewConfig.from_values(self._gate.values)  # raises ParameterError
        self.map = LiveMap(self.config.map_settings)
        self.commands = channels.Commands()
        self.time_ns = 0
        self.forwarded = 0
        self.rejected = 0
        self._wob_n = math.nan  # of the latest bit_torque
        self._last_png: bytes | None = None
        self._broadcast_ns = 0  # the last time sent to viewers (the twin starts at 0)
        self._pending: dict[str, Callable[[], channels.Payload]] = {}
        self._commands_changed = False
        self._heard: set[str] = set()  # command topics heard from (else: the twin's report)

        self._foxglove = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name=SERVER_NAME, host=self.config.host, port=self.config.port,
                capabilities=[foxglove.Capability.Time], context=self._foxglove,
            )
        except RuntimeError as error:  # FoxgloveError: the address or port is not usable
            raise ParameterError(
                f"cannot start the WebSocket server on {self.config.host}:{self.config.port}: "
                f"{error}"
            ) from None
        self._json = {
            spec.topic: foxglove.Channel(
                spec.topic, context=self._foxglove, message_encoding="json",
                schema=foxglove.Schema(name=spec.schema_name, encoding="jsonschema",
                                       data=spec.schema()),
            )
            for spec in channels.JSON_CHANNELS
        }
        self._map_channel = CompressedImageChannel(channels.MAP_CHANNEL, context=self._foxglove)

        self.create_subscription(Float64, WOB_TOPIC, self._on_wob, COMMAND_QOS)
        self.create_subscription(Float64, SURFACE_TORQUE_TOPIC, self._on_torque, COMMAND_QOS)
        self.create_subscription(Float64, SURFACE_SPEED_TOPIC, self._on_speed, COMMAND_QOS)
        self.create_subscription(String, REGIME_TOPIC, self._on_regime, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, ADVISORY_TOPIC, self._on_advisory, LATCHED_QOS)
        self.create_subscription(
            DiagnosticArray, PREDICTION_TOPIC, self._on_prediction, DIAGNOSTICS_QOS
        )
        self.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, DIAGNOSTICS_QOS
        )
        self._samples = LatestSamples(self, "samples")
        self._samples.subscribe(JointState, JOINT_STATES_TOPIC, self._on_joint_states)
        self._samples.subscribe(WrenchStamped, BIT_TORQUE_TOPIC, self._on_bit_torque)
        self._samples.subscribe(ClockMsg, CLOCK_TOPIC, self._on_clock)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.config.state_period_s, self._read_samples, clock=steady)
        self.create_timer(self.config.map_settings.min_interval_s, self._draw_map, clock=steady)
        self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat, clock=steady)
        self._logger.info(
            f"Foxglove WebSocket server on ws://{self.config.host}:{self.server.port} "
            f"(open it in Foxglove or Lichtblick: 'Open connection', Foxglove WebSocket)"
        )

    def viewed(self, topic: str) -> bool:
        """Whether a viewer subscribes to the channel ``topic``."""
        channel = self._map_channel if topic == channels.MAP_CHANNEL else self._json[topic]
        return bool(channel.has_sinks())

    def _log(self, topic: str, payload: Callable[[], channels.Payload],
             time_ns: int | None = None) -> bool:
        """Log on a JSON channel at ``time_ns`` (default: the twin's latest time); the
        payload is built only when a viewer subscribes to the channel. Whether it was."""
        channel = self._json[topic]
        if not channel.has_sinks():
            return False
        channel.log(payload(), log_time=self.time_ns if time_ns is None else time_ns)
        return True

    # -- the fast streams ----------------------------------------------------------------
    def _read_samples(self) -> None:
        """Take the newest sample of each fast stream, then send the time, the commands and
        what the slow streams left waiting (at most once per tick: a command stream of 80 a
        second is shown at this rate, its latest value always)."""
        self._samples.poll()
        if self.time_ns > self._broadcast_ns:
            self._broadcast_ns = self.time_ns
            self.server.broadcast_time(self.time_ns)
        if self._commands_changed:  # (a ramp of 80 commands a second adds at most
            self._commands_changed = False  # state_rate_hz points to the trail)
            point = self.commands.point
            if point is not None:
                self.map.move(self.time_ns / 1e9, point)
            self._log(channels.COMMANDS_CHANNEL,
                      lambda: channels.commands_payload(self.time_ns, self.commands))
        pending, self._pending = self._pending, {}
        for topic, payload in pending.items():
            self._log(topic, payload)

    def _later(self, topic: str, payload: Callable[[], channels.Payload]) -> None:
        """Log on the next sampling tick, unless a newer payload replaces this one."""
        self._pending[topic] = payload

    def _advance_time(self, time_ns: int) -> None:
        self.time_ns = max(self.time_ns, time_ns)

    def _on_clock(self, message: ClockMsg) -> None:
        self._advance_time(stamp_ns(message.clock))

    def _on_joint_states(self, message: JointState) -> None:
        names, speeds, efforts = list(message.name), list(message.velocity), list(message.effort)
        try:
            n_pipes = pipe_count(names)
        except DiskNamesError as error:
            self._reject(f"{JOINT_STATES_TOPIC} ignored: {error}")
            return
        if len(speeds) != len(names) or len(efforts) != len(names):
            self._reject(f"{JOINT_STATES_TOPIC} ignored: {len(names)} names, "
                         f"{len(speeds)} velocities, {len(efforts)} efforts")
            return
        time_ns = stamp_ns(message.header.stamp)
        self._advance_time(time_ns)
        self.map.set_pipe_count(n_pipes)
        if self._log(channels.SPEED_CHANNEL, lambda: channels.speed_payload(time_ns, speeds),
                     time_ns):
            self.forwarded += 1
        self._log(channels.TORQUE_CHANNEL,
                  lambda: channels.torque_payload(time_ns, efforts, self._wob_n), time_ns)

    def _on_bit_torque(self, message: WrenchStamped) -> None:
        self._wob_n = float(message.wrench.force.z)

    # -- commands ------------------------------------------------------------------------
    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self._logger.warning(reason, throttle_duration_sec=1.0)

    def _command(self, topic: str, value: float, **change: Any) -> None:
        """A command heard on ``topic``: shown if the twin can accept it (finite, WOB and
        setpoint not negative), else logged and left out (the twin refuses it too)."""
        if not math.isfinite(value) or (topic != SURFACE_TORQUE_TOPIC and value < 0.0):
            self._reject(f"{topic} {value!r} not shown: the twin refuses it")
            return
        self._heard.add(topic)
        self._set_commands(replace(replace(self.commands, **change), source=topic))

    def _set_commands(self, commands: channels.Commands) -> None:
        if commands == self.commands:
            return
        self.commands = commands
        self._commands_changed = True

    def _on_wob(self, message: Float64) -> None:
        self._command(WOB_TOPIC, float(message.data), wob_n=float(message.data))

    def _on_torque(self, message: Float64) -> None:
        self._command(SURFACE_TORQUE_TOPIC, float(message.data),
                      surface_torque_nm=float(message.data))

    def _on_speed(self, message: Float64) -> None:
        self._command(SURFACE_SPEED_TOPIC, float(message.data),
                      speed_setpoint_rad_s=float(message.data))

    # -- the slow streams ----------------------------------------------------------------
    def _on_regime(self, message: String) -> None:
        self._log(channels.REGIME_CHANNEL,
                  lambda: channels.regime_payload(self.time_ns, message.data))

    def _on_advisory(self, message: DiagnosticArray) -> None:
        status = _only_status(message)
        if status is None:
            return
        level, text, values = status
        self._later(channels.ADVISORY_CHANNEL,
                    lambda: channels.advisory_payload(self.time_ns, level, text, values))
        self.map.recommend(channels.recommended_point(self.map.drive_mode, values))

    def _on_prediction(self, message: DiagnosticArray) -> None:
        status = _only_status(message)
        if status is not None:
            _, text, values = status
            self._log(channels.PREDICTION_CHANNEL,
                      lambda: channels.prediction_payload(self.time_ns, text, values))

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        """The twin's model (which map), and the commands it reports in force, for the
        command topics not heard yet (the initial commands)."""
        model = _status_values(message, MODEL_STATUS_NAME)
        if model is not None:
            self.map.observe_twin(model[2])
        regime = _status_values(message, REGIME_STATUS_NAME)
        drive = _status_values(message, TOP_DRIVE_STATUS_NAME)
        reported = {
            WOB_TOPIC: ("wob_n", regime, "wob_n"),
            SURFACE_TORQUE_TOPIC: ("surface_torque_nm", regime, "surface_torque_nm"),
            SURFACE_SPEED_TOPIC: ("speed_setpoint_rad_s", drive, "setpoint_command_rad_s"),
        }
        if self.map.drive_mode == "speed":
            del reported[SURFACE_TORQUE_TOPIC]  # the regime status then has the motor torque
        change: dict[str, Any] = {}
        for topic, (field, status, key) in reported.items():
            if topic not in self._heard and status is not None:
                value = _number(status[2].get(key))
                if math.isfinite(value):
                    change[field] = value
        before = replace(self.commands, drive_mode=self.map.drive_mode)
        updated = replace(before, **change)
        if updated != before:
            updated = replace(updated, source="the twin's /diagnostics")
        self._set_commands(updated)

    # -- map and heartbeat ---------------------------------------------------------------
    def _draw_map(self) -> None:
        """Draw the map if it changed, a viewer subscribes, and the last drawing is old
        enough (``map_rate_hz``)."""
        wall = time.monotonic()
        if not self.map.due(wall) or not self._map_channel.has_sinks():
            return
        png = self.map.draw(wall)
        if png is not None:
            self._last_png = png
            self._publish_map()

    def _publish_map(self) -> None:
        """Send the last drawing (again), if a viewer subscribes to the map."""
        if self._last_png is None or not self._map_channel.has_sinks():
            return
        sec, nsec = divmod(self.time_ns, 1_000_000_000)
        self._map_channel.log(
            CompressedImage(timestamp=Timestamp(sec=sec, nsec=nsec), frame_id=channels.MAP_FRAME,
                            data=self._last_png, format="png"),
            log_time=self.time_ns,
        )

    def _heartbeat(self) -> None:
        self._log(channels.COMMANDS_CHANNEL,
                  lambda: channels.commands_payload(self.time_ns, self.commands))
        self._log(channels.STATUS_CHANNEL, lambda: channels.status_payload(
            self.time_ns, self.map.status, self.map.n_pipes, self.map.drive_mode,
            self.forwarded))
        self._publish_map()

    def report(self) -> str:
        """One line for the exit: what was forwarded."""
        text = (f"{LIVE_VIEW_NODE_NAME}: {self.forwarded} samples forwarded, "
                f"{self.map.drawings} maps drawn, {self.rejected} inputs not shown; "
                f"map: {self.map.status}")
        print(text, file=sys.stderr, flush=True)
        return text

    def destroy_node(self) -> None:
        """Stop the server and the helper node too."""
        self.server.stop()
        self._samples.destroy()
        super().destroy_node()  # type: ignore[no-untyped-call]


def _number(text: str | None) -> float:
    """A status value as a float (NaN when missing or not a number)."""
    if text is None:
        return math.nan
    try:
        return float(text)
    except ValueError:
        return math.nan


def main(args: list[str] | None = None) -> int:
    """Console script ``live_view``: run the node until SIGINT (exit codes:
    :func:`~.runtime.run_node`; a server that cannot start is a refused parameter)."""
    return run_node(LIVE_VIEW_NODE_NAME, args, LiveViewNode)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
