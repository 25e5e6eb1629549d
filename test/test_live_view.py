"""The live view with the real simulator, seen by an independent Foxglove client.

The client is the ``websockets`` package speaking the Foxglove WebSocket protocol
(subprotocol ``foxglove.sdk.v1``) over loopback, not our server code: it reads the
advertised channels, subscribes, and decodes what arrives (JSON, and the map's protobuf
with the schema the server advertised). The simulator is stepped with ``step_once`` (real-
time factor 0), so nothing here depends on how fast the machine is: every wait is for a
message, with a generous timeout.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import socket
import struct
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from PIL import Image
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import RosHarness
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from websockets.sync.client import ClientConnection, connect

from drillstring_twin.analysis.advice import BoundaryLibrary
from drillstring_twin.model import ModelParameters, SIScale
from drillstring_twin.nodes import live_view_channels as channels
from drillstring_twin.nodes.interface import COMMAND_QOS
from drillstring_twin.nodes.live_view import LiveViewNode
from drillstring_twin.nodes.simulator import SimulatorNode
from drillstring_twin.region_map import CURRENT_COLOUR, RegionMap
from drillstring_twin.resources import config_file

PUBLISH_RATE_HZ = 20.0
MAP_SIZE = (640, 480)
TORQUE_NM, WOB_N = 3191.2, 27692.2  # the simulator's initial commands
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, TIME = 0x01, 0x02  # the protocol's binary opcodes (server to client)


@dataclass
class FoxgloveClient:
    """A Foxglove WebSocket client on its own thread: channels, messages and times."""

    url: str
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    times: list[int] = field(default_factory=list)
    _subscribed: dict[int, str] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self._stack = contextlib.ExitStack()
        self.connection: ClientConnection = self._stack.enter_context(
            connect(self.url, subprotocols=[SUBPROTOCOL]))
        assert self.connection.subprotocol == SUBPROTOCOL
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        try:
            for frame in self.connection:
                self._handle(frame)
        except Exception:  # the connection closed at teardown
            return

    def _handle(self, frame: str | bytes) -> None:
        with self._lock:
            if isinstance(frame, str):
                document = json.loads(frame)
                if document["op"] == "advertise":
                    for channel in document["channels"]:
                        self.channels[channel["topic"]] = channel
                return
            if frame[0] == MESSAGE_DATA:
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                topic = self._subscribed[subscription]
                self.messages.setdefault(topic, []).append((log_time, frame[13:]))
            elif frame[0] == TIME:
                self.times.append(struct.unpack_from("<Q", frame, 1)[0])

    def subscribe_all(self) -> None:
        with self._lock:
            subscriptions = []
            for index, (topic, channel) in enumerate(sorted(self.channels.items()), start=1):
                self._subscribed[index] = topic
                subscriptions.append({"id": index, "channelId": channel["id"]})
        self.connection.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def json_messages(self, topic: str) -> list[dict[str, Any]]:
        with self._lock:
            return [json.loads(data) for _, data in self.messages.get(topic, [])]

    def raw_messages(self, topic: str) -> list[tuple[int, bytes]]:
        with self._lock:
            return list(self.messages.get(topic, []))

    def close(self) -> None:
        self._stack.close()
        self._thread.join(timeout=5.0)


def protobuf_class(channel: dict[str, Any]) -> Any:
    """The message class of a protobuf channel, from the schema the server advertised."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


class Harness(RosHarness):
    """The simulator (stepped), the live view, a probe that records what the twin sent, and
    a Foxglove client."""

    def __init__(self, domain_id: int, **twin: Any) -> None:
        super().__init__(domain_id)
        self.joint_states: dict[int, JointState] = {}
        self.clock_ns: list[int] = []
        self.probe.create_subscription(JointState, "joint_states", self._on_joints, RECORD_QOS)
        self.probe.create_subscription(ClockMsg, "/clock", self._on_clock, RECORD_QOS)
        self.wob_pub = self.probe.create_publisher(Float64, "cmd/wob", COMMAND_QOS)
        self.sim = SimulatorNode(context=self.context, parameter_overrides=[
            Parameter(k, value=v) for k, v in ({
                "publish_rate_hz": PUBLISH_RATE_HZ, "real_time_factor": 0.0,
                "initial_state": "rest", "publish_clock": True} | twin).items()
        ])
        self.executor.add_node(self.sim)
        self.view = LiveViewNode(context=self.context, parameter_overrides=[
            Parameter("port", value=0), Parameter("map_width", value=MAP_SIZE[0]),
            Parameter("map_height", value=MAP_SIZE[1]), Parameter("map_rate_hz", value=10.0),
            Parameter("state_rate_hz", value=50.0),
        ])
        self.executor.add_node(self.view)
        self.client = FoxgloveClient(f"ws://127.0.0.1:{self.view.server.port}")

    def _on_joints(self, message: JointState) -> None:
        stamp = message.header.stamp
        self.joint_states[stamp.sec * 1_000_000_000 + stamp.nanosec] = message

    def _on_clock(self, message: ClockMsg) -> None:
        self.clock_ns.append(message.clock.sec * 1_000_000_000 + message.clock.nanosec)

    def step(self, steps: int) -> None:
        for _ in range(steps):
            assert self.sim.step_once()
            for _ in range(5):
                self.executor.spin_once(timeout_sec=0.0)

    def wait(self, condition: Callable[[], bool]) -> None:
        self.spin_until(condition, timeout=60.0)

    def close(self) -> None:
        self.client.close()
        for node in (self.view, self.sim):
            self.executor.remove_node(node)
            node.destroy_node()
        self.shutdown()


@pytest.fixture
def ros(ros_domain_id: int) -> Iterator[Harness]:
    harness = Harness(ros_domain_id)
    try:
        yield harness
    finally:
        harness.close()


def _speeds_match(sample: dict[str, Any], message: JointState) -> None:
    velocity = list(message.velocity)
    to_rpm = 60.0 / (2.0 * math.pi)
    assert sample["table_rad_s"] == pytest.approx(velocity[0], rel=1e-12, abs=1e-12)
    assert sample["bit_rad_s"] == pytest.approx(velocity[-1], rel=1e-12, abs=1e-12)
    assert sample["collar_rad_s"] == pytest.approx(velocity[-2], rel=1e-12, abs=1e-12)
    assert sample["pipe_rad_s"] == pytest.approx(velocity[1:-2], rel=1e-12, abs=1e-12)
    assert sample["bit_rpm"] == pytest.approx(velocity[-1] * to_rpm, rel=1e-12, abs=1e-12)
    assert sample["table_rpm"] == pytest.approx(velocity[0] * to_rpm, rel=1e-12, abs=1e-12)


def _map_image(ros: Harness, index: int) -> Image.Image:
    image_class = protobuf_class(ros.client.channels[channels.MAP_CHANNEL])
    _, data = ros.client.raw_messages(channels.MAP_CHANNEL)[index]
    decoded = image_class.FromString(data)
    assert decoded.format == "png" and decoded.frame_id == channels.MAP_FRAME
    return Image.open(io.BytesIO(decoded.data)).convert("RGB")


def _marker_at(image: Image.Image, pixel: tuple[int, int]) -> bool:
    column, row = pixel
    return any(image.getpixel((column + dc, row + dr)) == CURRENT_COLOUR
               for dc in (-1, 0, 1) for dr in (-1, 0, 1))


def test_the_channels_carry_what_the_twin_published_on_its_time_axis(ros: Harness) -> None:
    ros.wait(lambda: len(ros.client.channels) >= 8)
    expected = {spec.topic for spec in channels.JSON_CHANNELS} | {channels.MAP_CHANNEL}
    assert expected <= set(ros.client.channels)
    assert ros.client.channels[channels.MAP_CHANNEL]["schemaName"] == "foxglove.CompressedImage"
    assert ros.client.channels[channels.SPEED_CHANNEL]["encoding"] == "json"
    ros.client.subscribe_all()
    ros.wait(lambda: ros.view.viewed(channels.SPEED_CHANNEL)
             and ros.view.viewed(channels.TORQUE_CHANNEL))  # (samples only go to viewers)
    for _ in range(4):  # step, then let the view forward the sample the twin stands in
        ros.step(10)
        last = max(ros.joint_states)
        ros.wait(lambda last=last: any(  # type: ignore[misc]
            channels_stamp(s) == last for s in ros.client.json_messages(channels.SPEED_CHANNEL)))
    samples = ros.client.json_messages(channels.SPEED_CHANNEL)
    assert len(samples) >= 4
    for sample in samples:
        stamp = channels_stamp(sample)
        assert stamp in ros.joint_states, "a forwarded sample the twin never published"
        _speeds_match(sample, ros.joint_states[stamp])
    for (log_time, data) in ros.client.raw_messages(channels.TORQUE_CHANNEL):
        torque = json.loads(data)
        message = ros.joint_states[channels_stamp(torque)]
        assert log_time == channels_stamp(torque)  # logged at simulated time
        assert torque["surface_torque_nm"] == pytest.approx(message.effort[0], rel=1e-12)
        assert torque["torque_on_bit_nm"] == pytest.approx(message.effort[-1], rel=1e-12,
                                                             abs=1e-9)
    # the time messages follow /clock: each is a time the twin published, never going back
    ros.wait(lambda: bool(ros.client.times) and ros.client.times[-1] == max(ros.clock_ns))
    times = list(ros.client.times)
    assert set(times) <= set(ros.clock_ns) and times == sorted(times)


def channels_stamp(payload: dict[str, Any]) -> int:
    stamp = payload["timestamp"]
    return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nsec"])


def test_the_map_decodes_and_its_operating_point_follows_the_commands(ros: Harness) -> None:
    ros.wait(lambda: channels.MAP_CHANNEL in ros.client.channels)
    ros.client.subscribe_all()
    ros.step(2)
    ros.wait(lambda: bool(ros.client.raw_messages(channels.MAP_CHANNEL)))  # the twin's model
    first = _map_image(ros, -1)  # status arrives at 1 Hz wall: then the map is drawn
    assert first.size == MAP_SIZE
    boundaries = BoundaryLibrary(config_file("boundaries"), ModelParameters()).select(1)
    picture = RegionMap.for_torque(boundaries.boundaries, SIScale(), size=MAP_SIZE)
    start, moved = picture.pixel((WOB_N, TORQUE_NM)), picture.pixel((WOB_N + 8000.0, TORQUE_NM))
    assert start is not None and moved is not None and start != moved
    assert _marker_at(first, start) and not _marker_at(first, moved)
    drawn = len(ros.client.raw_messages(channels.MAP_CHANNEL))
    ros.wob_pub.publish(Float64(data=WOB_N + 8000.0))
    ros.wait(lambda: any(c["wob_n"] == WOB_N + 8000.0
                         for c in ros.client.json_messages(channels.COMMANDS_CHANNEL)))
    ros.wait(lambda: len(ros.client.raw_messages(channels.MAP_CHANNEL)) > drawn + 1)
    latest = _map_image(ros, -1)
    assert _marker_at(latest, moved)


def test_commands_the_twin_refuses_are_not_shown_and_the_view_goes_on(ros: Harness) -> None:
    ros.wait(lambda: channels.COMMANDS_CHANNEL in ros.client.channels)
    ros.client.subscribe_all()
    ros.step(2)
    ros.wait(lambda: math.isfinite(ros.view.commands.wob_n))  # from the twin's /diagnostics
    before = ros.view.commands
    for bad in (math.nan, math.inf, -5.0):
        ros.wob_pub.publish(Float64(data=bad))
    ros.wait(lambda: ros.view.rejected == 3)
    assert ros.view.commands == before
    ros.wob_pub.publish(Float64(data=30e3))
    ros.wait(lambda: ros.view.commands.wob_n == 30e3)
    assert ros.view.commands.source == "cmd/wob"


def test_bad_parameters_or_a_taken_port_end_the_start_with_one_message(
    ros_domain_id: int,
) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        for arguments, reason in (
            (["-p", "port:=70000"], "invalid parameters"),
            (["-p", "map_rate_hz:=nan"], "invalid parameters"),
            (["-p", f"port:={port}"], "cannot start the WebSocket server"),
        ):
            result = subprocess.run(
                [sys.executable, "-P", "-m", "drillstring_twin.nodes.live_view", "--ros-args",
                 *arguments], capture_output=True, text=True, timeout=120, check=False,
            )
            assert result.returncode == 2, result.stderr
            assert reason in result.stderr and "Traceback" not in result.stderr


def test_the_main_job_starts_the_live_view_only_when_asked() -> None:
    from drillstring_twin.nodes.main_job import job_processes
    from drillstring_twin.nodes.scenario_profile import ScenarioProfile, resolve_profile

    path = resolve_profile("default")
    profile = ScenarioProfile.load(path)
    assert "live_view" not in [p.name for p in job_processes(path, profile, 16.7, "", [])]
    [view] = [p for p in job_processes(path, profile, 16.7, "", [], None, 9001)
              if p.name == "live_view"]
    assert view.argv[-2:] == ["-p", "port:=9001"] and not view.finishes


def test_a_speed_driven_twin_gets_its_closed_loop_map_and_its_setpoint_in_rpm(
    ros_domain_id: int,
) -> None:
    """land_3000m under the stiff PI loop at 50 rpm and 50 kN: the map is the shipped
    closed-loop map of that rig, pipe count and controller; the setpoint is shown in rpm."""
    setpoint = 50.0 * 2.0 * math.pi / 60.0
    ros = Harness(ros_domain_id, drive_mode="speed", rig="land_3000m",
                  initial_surface_speed_rad_s=setpoint, initial_wob_n=50e3)
    try:
        ros.wait(lambda: channels.MAP_CHANNEL in ros.client.channels)
        ros.client.subscribe_all()
        ros.step(2)
        ros.wait(lambda: bool(ros.client.raw_messages(channels.MAP_CHANNEL)))
        assert _map_image(ros, -1).size == MAP_SIZE
        assert ros.view.map.status.startswith("speed-driven twin, n = 20")
        assert "stiff_pi" in ros.view.map.status
        ros.wait(lambda: any(
            c["drive_mode"] == "speed" and c["speed_setpoint_rpm"] is not None
            for c in ros.client.json_messages(channels.COMMANDS_CHANNEL)))
        shown = [c for c in ros.client.json_messages(channels.COMMANDS_CHANNEL)
                 if c["speed_setpoint_rpm"] is not None][-1]
        assert shown["speed_setpoint_rpm"] == pytest.approx(50.0, rel=1e-9)
        assert shown["surface_torque_nm"] is None  # the motor's torque is not a command
        assert ros.view.commands.point == pytest.approx((50e3, setpoint))
    finally:
        ros.close()
