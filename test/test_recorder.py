"""The recorder node as users run it: a separate process recording another process's topics.

The load is bench/load_publisher.py: joint_states for n = 10 (13 joints) at 1 kHz plus every
other topic of the twin, each message numbered. The bag must hold every number published
(clean stop) or a gap-free prefix missing at most the last open chunk (SIGKILL + repair).
"""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from drillstring_twin.bags import RecorderProcess, repair_bag
from drillstring_twin.bags.info import bag_info

RECORDER = str(Path(sys.prefix) / "bin" / "recorder")
REGIME_CYCLE = ("transient", "constant_rotation", "stick_slip", "bit_sticking")
STAMPED = ("/joint_states", "/bit_torque", "/diagnostics")
ROSOUT_NOISE = "Failed to publish log message to rosout"


def start_publisher(repo_root: Path, duration: float) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(repo_root / "bench" / "load_publisher.py"), "--rate", "1000",
         "--n-pipes", "10", "--twin-topics", "--duration", str(duration)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip


def read_line(process: subprocess.Popen[str], timeout: float = 30.0) -> dict[str, Any]:
    assert process.stdout is not None
    ready, _, _ = select.select([process.stdout], [], [], timeout)
    assert ready, "the load publisher printed nothing"
    document: dict[str, Any] = json.loads(process.stdout.readline())
    return document


def numbers(bag: Path) -> tuple[dict[str, list[Any]], dict[str, int]]:
    """Per topic the sequence numbers in the bag (rosbags), and the log time of the last."""
    found: dict[str, list[Any]] = {}
    last: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for connection, log_ns, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            topic = connection.topic
            if topic in STAMPED:
                value: Any = int(message.header.frame_id)
            elif topic == "/clock":
                value = message.clock.sec * 1000 + message.clock.nanosec // 1_000_000
            elif topic == "/regime":
                value = message.data
            else:
                value = int(message.data)
            found.setdefault(topic, []).append(value)
            last[topic] = log_ns
    return found, last


def expected_numbers(topic: str, count: int) -> list[Any]:
    if topic == "/regime":
        return [REGIME_CYCLE[i % len(REGIME_CYCLE)] for i in range(count)]
    return list(range(count))


def complete_chunk_messages(path: Path) -> int:
    """Messages in the complete, CRC-valid chunks of a possibly cut MCAP file, counted by
    the mcap library's stream reader (it yields a chunk's messages only once the whole
    chunk has been read)."""
    count = 0
    with path.open("rb") as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                count += isinstance(record, McapMessage)
        except Exception:  # the cut: the open chunk or a torn record
            pass
    return count


def wait_for_complete_messages(bag: Path, count: int, timeout: float = 120.0) -> list[Path]:
    """Wait until the bag's MCAP file holds ``count`` messages in complete chunks (the
    recorder flushes a chunk at least every second); returns the file (hang guard only)."""
    give_up = time.monotonic() + timeout
    while True:
        files = sorted(bag.glob("*.mcap"))
        if files and complete_chunk_messages(files[0]) >= count:
            return files
        assert time.monotonic() < give_up, f"fewer than {count} messages flushed to {bag}"
        time.sleep(0.1)


def metadata(bag: Path) -> dict[str, Any]:
    information: dict[str, Any] = yaml.safe_load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    return information


def test_recorder_keeps_every_message_and_closes_on_sigint(
    ros_domain_id: int, repo_root: Path, tmp_path: Path
) -> None:
    bag = tmp_path / "run"
    publisher = start_publisher(repo_root, duration=3.0)
    with (
        (tmp_path / "recorder.log").open("wb") as log,
        RecorderProcess(bag, compression="zstd", log=log),
    ):
        read_line(publisher)
        published = read_line(publisher, timeout=60.0)["counts"]
        assert publisher.wait(10) == 0
    log_text = (tmp_path / "recorder.log").read_text()
    assert "closed" in log_text and "nothing dropped" in log_text
    assert ROSOUT_NOISE not in log_text
    assert published["/joint_states"] > 2500

    found, _ = numbers(bag)
    assert set(found) == set(published)
    for topic, count in published.items():
        assert found[topic] == expected_numbers(topic, count), topic

    decoded: dict[str, int] = {}
    with (bag / "run_0.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, message in reader.iter_decoded_messages():
            decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
            if channel.topic == "/joint_states":
                assert len(message.name) == 13 and len(message.velocity) == 13
        chunk_compressions = {c.compression for c in reader.get_summary().chunk_indexes}
    assert decoded == published
    assert chunk_compressions == {"zstd"}

    information = metadata(bag)
    assert (information["version"], information["storage_identifier"]) == (9, "mcap")
    assert information["message_count"] == sum(published.values())
    topics = {t["topic_metadata"]["name"]: t for t in information["topics_with_message_count"]}
    assert {name: t["message_count"] for name, t in topics.items()} == published
    regime_qos = topics["/regime"]["topic_metadata"]["offered_qos_profiles"]
    assert [(q["reliability"], q["durability"]) for q in regime_qos] == [
        ("reliable", "transient_local")
    ]
    state_qos = topics["/joint_states"]["topic_metadata"]["offered_qos_profiles"]
    assert [(q["reliability"], q["durability"]) for q in state_qos] == [("reliable", "volatile")]
    assert topics["/joint_states"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert [r.regime for r in bag_info(bag).regimes] == expected_numbers("/regime", 3)[:3]


def test_sigkill_then_repair_recovers_all_but_the_open_chunk(
    ros_domain_id: int, repo_root: Path, tmp_path: Path
) -> None:
    bag = tmp_path / "killed"
    publisher = start_publisher(repo_root, duration=4.0)
    recorder = subprocess.Popen(
        [RECORDER, "--ros-args", "-p", f"output:={bag}", "--log-level", "warn"]
    )
    read_line(publisher)  # publishing has started
    wait_for_complete_messages(bag, 1000)
    recorder.send_signal(signal.SIGKILL)
    assert recorder.wait(10) == -signal.SIGKILL
    published = read_line(publisher, timeout=60.0)["counts"]
    assert publisher.wait(10) == 0
    assert not (bag / "metadata.yaml").exists()

    report = repair_bag(bag)
    assert report.action == "rewritten" and not report.scan.complete
    found, _ = numbers(bag)
    for topic in ("/joint_states", "/bit_torque", "/clock"):
        count = len(found[topic])
        assert found[topic] == expected_numbers(topic, count), topic  # gap-free from 0
        assert count <= published[topic]
    # lost: only the open chunk; every message of a complete chunk of the killed file
    # (counted by the mcap library's own reader) is in the repaired bag
    (damaged,) = bag.glob("*.mcap.damaged")
    assert sum(map(len, found.values())) == complete_chunk_messages(damaged) >= 1000
    information = metadata(bag)
    assert information["version"] == 9
    assert information["message_count"] == report.message_count == sum(map(len, found.values()))
    topics = {t["topic_metadata"]["name"]: t for t in information["topics_with_message_count"]}
    assert topics["/regime"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == (
        "transient_local"
    )


def test_sigterm_closes_the_bag_and_bad_parameters_are_refused(
    ros_domain_id: int, repo_root: Path, tmp_path: Path
) -> None:
    bag = tmp_path / "term"
    publisher = start_publisher(repo_root, duration=1.0)
    recorder = subprocess.Popen(
        [RECORDER, "--ros-args", "-p", f"output:={bag}"], stderr=subprocess.PIPE, text=True
    )
    read_line(publisher)
    published = read_line(publisher, timeout=60.0)["counts"]
    recorder.send_signal(signal.SIGTERM)
    _, stderr = recorder.communicate(timeout=20)
    assert recorder.returncode == 0, stderr
    assert "closed" in stderr and ROSOUT_NOISE not in stderr
    assert publisher.wait(10) == 0
    information = metadata(bag)
    assert information["message_count"] == sum(published.values())
    assert information["custom_data"]["drillstring_recorder.dropped_messages"] == "0"

    for arguments, complaint in (
        (["-p", f"output:={bag}"], "exists already"),
        (["-p", f"output:={tmp_path / 'x'}", "-p", "compression:=lzma"], "compression"),
        (["-p", f"output:={tmp_path / 'y'}", "-p", "chunk_size:=10"], "chunk_size"),
        (["-p", f"output:={tmp_path / 'z'}", "-p", "max_backlog:=-1"], "max_backlog"),
        (["-p", f"output:={tmp_path / 'w'}", "-p", "topics:=[]"], "topics"),
    ):
        result = subprocess.run(
            [RECORDER, "--ros-args", *arguments],
            capture_output=True, text=True, timeout=30, check=False,
        )  # fmt: skip
        assert result.returncode == 2, result.stderr
        assert complaint in result.stderr
    assert not any((tmp_path / name).exists() for name in "xyzw")


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_recorder_without_rosout_noise(
    ros_domain_id: int, tmp_path: Path, stop: signal.Signals
) -> None:
    """Closing after SIGINT/SIGTERM logs the summary and nothing about /rosout; exit 0."""
    from ros_harness import RosHarness
    from std_msgs.msg import Float64

    from drillstring_twin.nodes.interface import COMMAND_QOS

    bag = tmp_path / "quiet"
    recorder = subprocess.Popen(
        [RECORDER, "--ros-args", "-p", f"output:={bag}", "-p", "topics:=[quiet]"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert recorder.stderr is not None
    assert "recording to" in recorder.stderr.readline()
    harness = RosHarness(ros_domain_id)
    try:
        publisher = harness.probe.create_publisher(Float64, "quiet", COMMAND_QOS)
        # found by the discovery timer: the recorder is spinning
        harness.spin_until(lambda: publisher.get_subscription_count() > 0, timeout=60.0)
        publisher.publish(Float64(data=0.0))
        assert "recording /quiet" in recorder.stderr.readline()
        recorder.send_signal(stop)
        _, stderr = recorder.communicate(timeout=30)
    finally:
        harness.shutdown()
    assert recorder.returncode == 0, stderr
    assert "closed" in stderr
    assert ROSOUT_NOISE not in stderr and "Traceback" not in stderr
    assert metadata(bag)["message_count"] <= 1


class FakeWriter:
    """A bag writer that never writes: its backlog grows with every message."""

    def __init__(self) -> None:
        self.written: list[bytes] = []

    @property
    def backlog(self) -> int:
        return len(self.written)

    def write(self, topic: int, log_ns: int, publish_ns: int, data: bytes, seq: int) -> None:
        self.written.append(data)


def test_a_topic_drops_and_counts_what_arrives_beyond_the_backlog_limit() -> None:
    from drillstring_twin.nodes.recorder import TopicRecorder

    writer = FakeWriter()
    queue = [(bytes([k]), {"received_timestamp": k + 1}) for k in range(25)]
    recorder = TopicRecorder(writer, 0, max_backlog=10)  # type: ignore[arg-type]
    recorder.take = lambda: queue.pop(0) if queue else None
    recorder(b"first", {})
    recorder.drain()
    assert recorder.received == 26
    assert writer.written == [b"first", *(bytes([k]) for k in range(9))]  # the oldest kept
    assert recorder.dropped == 16
    assert not queue


def _publish_and_record(
    ros_domain_id: int, bag: Path, batches: list[int], clog: list[bool], monkeypatch: Any
) -> tuple[Any, dict[str, Any]]:
    """An in-process recorder of topic ``numbers``; publish each batch, wait until the
    recorder has received it, then switch the writer's clog for the next batch. Returns
    the recorder's counts, closing report and the metadata."""
    from rclpy.parameter import Parameter
    from ros_harness import RosHarness
    from std_msgs.msg import Float64

    from drillstring_twin.bags import BagWriter
    from drillstring_twin.nodes.interface import COMMAND_QOS
    from drillstring_twin.nodes.recorder import Recorder

    clogged = [False]
    real_backlog = BagWriter.backlog.fget  # type: ignore[attr-defined]
    monkeypatch.setattr(
        BagWriter, "backlog",
        property(lambda self: 10**9 if clogged[0] else real_backlog(self)),
    )  # fmt: skip
    harness = RosHarness(ros_domain_id)
    try:
        publisher = harness.probe.create_publisher(Float64, "numbers", COMMAND_QOS)
        recorder = Recorder(
            context=harness.context,
            parameter_overrides=[
                Parameter("output", value=str(bag)), Parameter("topics", value=["numbers"]),
            ],
        )  # fmt: skip
        harness.executor.add_node(recorder)
        if not recorder.drains_queues:
            harness.executor.add_node(recorder.receiver_node)
        harness.spin_until(lambda: "/numbers" in recorder.topic_counts, timeout=30.0)
        harness.spin_until(lambda: publisher.get_subscription_count() > 0, timeout=30.0)
        sent = 0
        for batch, clog_it in zip(batches, clog, strict=True):
            clogged[0] = clog_it
            for _ in range(batch):
                publisher.publish(Float64(data=float(sent)))
                sent += 1
            harness.spin_until(
                lambda total=sent: recorder.topic_counts["/numbers"][0] == total, 30.0
            )
        clogged[0] = False
        counts = recorder.topic_counts["/numbers"]
        summary = recorder.close()
        report = recorder.closing_report(summary)
        harness.executor.remove_node(recorder)
        recorder.destroy_node()
    finally:
        harness.shutdown()
    return (counts, report, recorder.drains_queues), metadata(bag)


def test_a_clogged_writer_drops_counts_and_notes_it_in_the_metadata(
    ros_domain_id: int, tmp_path: Path, monkeypatch: Any
) -> None:
    (counts, report, drained), information = _publish_and_record(
        ros_domain_id, tmp_path / "clogged", [30, 20, 10], [False, True, False], monkeypatch
    )
    assert drained  # the internal path is what this rclpy offers
    assert counts == (60, 20)
    assert information["message_count"] == 40
    assert information["custom_data"] == {
        "drillstring_recorder.dropped_messages": "20",
        "drillstring_recorder.dropped_messages./numbers": "20",
    }
    assert "DROPPED 20" in report
    found, _ = numbers(tmp_path / "clogged")
    assert found["/numbers"] == [*range(30), *range(50, 60)]  # the clogged stretch is missing


def test_without_rclpys_take_message_the_recorder_falls_back_to_callbacks(
    ros_domain_id: int, tmp_path: Path, monkeypatch: Any
) -> None:
    """If rclpy's semi-internal call changes (here: a TypeError at the start-up probe), the
    recorder records through the executor's callbacks (public API), losing nothing."""
    from drillstring_twin.nodes import recorder as recorder_module

    def changed_take(subscription: Any) -> Any:
        def take() -> None:
            raise TypeError("take_message() takes 1 positional argument but 2 were given")

        return take

    monkeypatch.setattr(recorder_module, "queued_taker", changed_take)
    (counts, _, drained), information = _publish_and_record(
        ros_domain_id, tmp_path / "public", [50], [False], monkeypatch
    )
    assert not drained
    assert counts == (50, 0)
    assert information["message_count"] == 50
    found, _ = numbers(tmp_path / "public")
    assert found["/numbers"] == list(range(50))


def test_relative_topics_resolve_in_the_namespace(ros_domain_id: int, tmp_path: Path) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    from drillstring_twin.nodes.recorder import Recorder

    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        recorder = Recorder(
            context=context,
            namespace="/rig1",
            parameter_overrides=[Parameter("output", value=str(tmp_path / "ns"))],
        )
        wanted = recorder.wanted_topics
        assert wanted[:3] == ["/rig1/joint_states", "/rig1/bit_torque", "/rig1/regime"]
        assert "/clock" in wanted and "/diagnostics" in wanted and "/rig1/cmd/wob" in wanted
        assert recorder.close().message_count == 0
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert metadata(tmp_path / "ns")["message_count"] == 0


def test_replay_of_a_recorded_simulator_run_reproduces_it(
    ros_domain_id: int, tmp_path: Path
) -> None:
    """Record the real simulator (real time, n = 2) while commands arrive at odd times; the
    deterministic replay must land on the recorded states exactly."""
    import rclpy
    import rclpy.executors
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from drillstring_twin.nodes.interface import COMMAND_QOS, STATE_QOS
    from drillstring_twin.nodes.replay import replay_bag

    bag = tmp_path / "sim"
    simulator_script = str(Path(sys.prefix) / "bin" / "simulator")
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = rclpy.create_node("commander", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    states: list[object] = []
    node.create_subscription(JointState, "joint_states", states.append, STATE_QOS)

    def wait_for_states(count: int) -> None:
        """Spin until ``count`` more joint states have arrived (hang guard: 120 s)."""
        target, give_up = len(states) + count, time.monotonic() + 120.0
        while len(states) < target:
            assert time.monotonic() < give_up, f"{len(states)} joint states, want {target}"
            executor.spin_once(timeout_sec=0.05)

    wob = node.create_publisher(Float64, "cmd/wob", COMMAND_QOS)
    torque = node.create_publisher(Float64, "cmd/surface_torque", COMMAND_QOS)
    commands = [(wob, 32000.0), (torque, 3300.0), (wob, 29000.0), (torque, 3000.0), (wob, -1.0)]
    try:
        with RecorderProcess(bag, ros_args=["--log-level", "warn"]):
            simulator = subprocess.Popen(
                [simulator_script, "--ros-args", "-p", "n_pipes:=2", "--log-level", "error"]
            )
            deadline = time.monotonic() + 120
            # the recorder subscribes to the state topics once it has discovered the
            # simulator, which can take seconds on a loaded machine
            while (
                wob.get_subscription_count() < 2
                or torque.get_subscription_count() < 2
                or node.count_subscribers("/joint_states") < 2  # the recorder and this node
                or node.count_subscribers("/bit_torque") < 1
            ):
                assert time.monotonic() < deadline, "simulator or recorder not subscribed"
                executor.spin_once(timeout_sec=0.05)  # (drains the states that arrive)
            states.clear()  # count only what the recorder can have recorded too
            # commands between counted states (not wall-clock sleeps), so that the run
            # has the same shape however busy the machine is
            for publisher, value in commands:
                wait_for_states(23)
                publisher.publish(Float64(data=value))
            wait_for_states(30)
            simulator.send_signal(signal.SIGINT)
            assert simulator.wait(20) == 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    result = replay_bag(bag)
    assert result.commands_fed + result.commands_before_first_state == len(commands)
    assert result.commands_rejected == 1  # the negative WOB, refused as when recorded
    assert result.command_mismatch_steps == 0
    assert result.samples_compared > 100
    assert result.max_speed_error < 1e-9
    assert result.max_angle_error < 1e-9
