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

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from drillstring_twin.bags import RecorderProcess, repair_bag
from drillstring_twin.bags.info import bag_info

RECORDER = str(Path(sys.prefix) / "bin" / "recorder")
REGIME_CYCLE = ("transient", "constant_rotation", "stick_slip", "bit_sticking")
STAMPED = ("/joint_states", "/bit_torque", "/diagnostics")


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
    assert "closed" in (tmp_path / "recorder.log").read_text()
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
    started_ns = read_line(publisher)["started_ns"]
    time.sleep(2.6)
    killed_ns = time.time_ns()
    recorder.send_signal(signal.SIGKILL)
    assert recorder.wait(10) == -signal.SIGKILL
    published = read_line(publisher, timeout=60.0)["counts"]
    assert publisher.wait(10) == 0
    assert not (bag / "metadata.yaml").exists()

    report = repair_bag(bag)
    assert report.action == "rewritten" and not report.scan.complete
    found, last = numbers(bag)
    for topic in ("/joint_states", "/bit_torque", "/clock"):
        count = len(found[topic])
        assert found[topic] == expected_numbers(topic, count), topic  # gap-free from 0
        assert count < published[topic]
        # lost: at most the open chunk (1 s) plus the writer's and DDS's delay
        assert last[topic] >= killed_ns - 1_500_000_000, topic
    elapsed_ms = (killed_ns - started_ns) / 1e6
    assert len(found["/joint_states"]) >= elapsed_ms - 1500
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
    recorder = subprocess.Popen([RECORDER, "--ros-args", "-p", f"output:={bag}"])
    read_line(publisher)
    published = read_line(publisher, timeout=60.0)["counts"]
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(20) == 0
    assert publisher.wait(10) == 0
    assert metadata(bag)["message_count"] == sum(published.values())

    for arguments, complaint in (
        (["-p", f"output:={bag}"], "exists already"),
        (["-p", f"output:={tmp_path / 'x'}", "-p", "compression:=lzma"], "compression"),
        (["-p", f"output:={tmp_path / 'y'}", "-p", "chunk_size:=10"], "chunk_size"),
    ):
        result = subprocess.run(
            [RECORDER, "--ros-args", *arguments],
            capture_output=True, text=True, timeout=30, check=False,
        )  # fmt: skip
        assert result.returncode == 2, result.stderr
        assert complaint in result.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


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
    from std_msgs.msg import Float64

    from drillstring_twin.nodes.interface import COMMAND_QOS
    from drillstring_twin.nodes.replay import replay_bag

    bag = tmp_path / "sim"
    simulator_script = str(Path(sys.prefix) / "bin" / "simulator")
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    node = rclpy.create_node("commander", context=context)
    wob = node.create_publisher(Float64, "cmd/wob", COMMAND_QOS)
    torque = node.create_publisher(Float64, "cmd/surface_torque", COMMAND_QOS)
    commands = [(wob, 32000.0), (torque, 3300.0), (wob, 29000.0), (torque, 3000.0), (wob, -1.0)]
    try:
        with RecorderProcess(bag, ros_args=["--log-level", "warn"]):
            simulator = subprocess.Popen(
                [simulator_script, "--ros-args", "-p", "n_pipes:=2", "--log-level", "error"]
            )
            deadline = time.monotonic() + 30
            # the recorder subscribes to the state topics once it has discovered the
            # simulator, which can take seconds on a loaded machine
            while (
                wob.get_subscription_count() < 2
                or torque.get_subscription_count() < 2
                or node.count_subscribers("/joint_states") < 1
                or node.count_subscribers("/bit_torque") < 1
            ):
                assert time.monotonic() < deadline, "simulator or recorder not subscribed"
                time.sleep(0.05)
            for publisher, value in commands:
                time.sleep(0.237)
                publisher.publish(Float64(data=value))
            time.sleep(0.3)
            simulator.send_signal(signal.SIGINT)
            assert simulator.wait(20) == 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    result = replay_bag(bag)
    assert result.commands_fed + result.commands_before_first_state == len(commands)
    assert result.commands_rejected == 1  # the negative WOB, refused as when recorded
    assert result.command_mismatch_steps == 0
    assert result.samples_compared > 100
    assert result.max_speed_error < 1e-9
    assert result.max_angle_error < 1e-9
