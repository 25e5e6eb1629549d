"""The bag library without ROS traffic: writing, reading back, repair, info and plot.

Messages are serialized with rclpy's serializer (no context needed) and written with
explicit log times, so every expectation is computed from what the test wrote.
"""

from __future__ import annotations

import argparse
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from drillstring_twin.bag_cli import register_cli
from drillstring_twin.bags import BagError, BagWriter, TopicInfo, qos_profile
from drillstring_twin.bags.info import bag_info
from drillstring_twin.bags.metadata import INFINITE_NANOSECONDS
from drillstring_twin.bags.plot import plot_bag
from drillstring_twin.bags.repair import repair_bag
from drillstring_twin.bags.writer import message_definition

JOINTS = ["rotary_table", *(f"pipe_{i}" for i in range(1, 11)), "collar", "bit"]
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
RELIABLE = qos_profile(
    "unknown", 0, "reliable", "volatile", INFINITE_NANOSECONDS, INFINITE_NANOSECONDS,
    "automatic", INFINITE_NANOSECONDS, False,
)  # fmt: skip
LATCHED = {**RELIABLE, "durability": "transient_local"}


def topic(name: str, msgtype: str, qos: dict[str, object] = RELIABLE) -> TopicInfo:
    return TopicInfo(name, msgtype, message_definition(msgtype)[1], [qos])


def joint_state(seq: int, speed: float = 1.0) -> bytes:
    message = JointState(
        name=JOINTS, position=[0.01 * seq] * 13, velocity=[speed] * 13, effort=[2.0] * 13
    )
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(seq * MS, 1_000_000_000)
    message.header.frame_id = str(seq)
    return bytes(serialize_message(message))


def wrench(seq: int, wob: float = 1000.0) -> bytes:
    message = WrenchStamped()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(seq * MS, 1_000_000_000)
    message.wrench.force.z = wob
    message.wrench.torque.z = 50.0
    return bytes(serialize_message(message))


REGIMES = [(0, "transient"), (1000, "stick_slip"), (1500, "stick_slip"), (2500, "bit_sticking")]


def write_bag(path: Path, count: int = 3000, **options: object) -> None:
    """joint_states and bit_torque every ms, regime changes at REGIMES (ms), 1 s/chunk."""
    writer = BagWriter(path, **options)  # type: ignore[arg-type]
    joints = writer.add_topic(topic("/joint_states", "sensor_msgs/msg/JointState"))
    bit = writer.add_topic(topic("/bit_torque", "geometry_msgs/msg/WrenchStamped"))
    regime = writer.add_topic(topic("/regime", "std_msgs/msg/String", LATCHED))
    for seq in range(count):
        writer.write(joints, T0 + seq * MS, T0 + seq * MS, joint_state(seq), seq)
        writer.write(bit, T0 + seq * MS, T0 + seq * MS, wrench(seq))
        for at, value in REGIMES:
            if at == seq:
                data = bytes(serialize_message(String(data=value)))
                writer.write(regime, T0 + seq * MS, T0, data)
    writer.close()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bags") / "good"
    write_bag(path, chunk_size=64 * 1024)
    return path


def sequences(path: Path, topic_name: str = "/joint_states") -> list[int]:
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == topic_name]
        return [
            int(reader.deserialize(raw, c.msgtype).header.frame_id)
            for c, _, raw in reader.messages(connections=connections)
        ]


def run_bag_command(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    register_cli(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["bag", *argv])
    return int(args.func(args))


def test_bag_reads_back_with_rosbags_and_mcap(bag: Path) -> None:
    assert sequences(bag) == list(range(3000))
    storage = bag / "good_0.mcap"
    decoded = list(read_ros2_messages(str(storage), topics=["/joint_states"]))
    assert [int(m.ros_msg.header.frame_id) for m in decoded] == list(range(3000))
    assert decoded[5].ros_msg.name == JOINTS
    assert decoded[0].channel.metadata["topic_type_hash"].startswith("RIHS01_")
    with storage.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert summary.statistics.message_count == 6004
    assert len(summary.chunk_indexes) > 5  # 64 KiB chunks
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}


def test_metadata_is_jazzy_version_9(bag: Path) -> None:
    information = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert information["version"] == 9
    assert information["storage_identifier"] == "mcap"
    assert information["relative_file_paths"] == ["good_0.mcap"]
    assert information["message_count"] == 6004
    assert information["duration"]["nanoseconds"] == 2999 * MS
    assert information["starting_time"]["nanoseconds_since_epoch"] == T0
    topics = {t["topic_metadata"]["name"]: t for t in information["topics_with_message_count"]}
    assert topics["/joint_states"]["message_count"] == 3000
    assert topics["/regime"]["message_count"] == 4
    qos = topics["/regime"]["topic_metadata"]["offered_qos_profiles"]
    assert isinstance(qos, list)
    assert qos[0]["durability"] == "transient_local"
    assert qos[0]["reliability"] == "reliable"
    assert qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert topics["/joint_states"]["topic_metadata"]["type_description_hash"] == (
        message_definition("sensor_msgs/msg/JointState")[1]
    )
    assert "&id" not in (bag / "metadata.yaml").read_text()  # no YAML anchors


def test_info_lists_topics_counts_and_regimes(bag: Path) -> None:
    info = bag_info(bag)
    counts = {t.name: t.message_count for t in info.topics}
    assert counts == {"/bit_torque": 3000, "/joint_states": 3000, "/regime": 4}
    assert info.duration_s == pytest.approx(2.999, abs=1e-6)
    assert [(r.regime, r.start_s) for r in info.regimes] == [
        ("transient", 0.0), ("stick_slip", 1.0), ("bit_sticking", 2.5),
    ]  # fmt: skip
    assert info.regimes[1].duration_s == pytest.approx(1.5)
    assert info.verified
    assert "transient_local" in {t.qos for t in info.topics if t.name == "/regime"}.pop()


def test_chunks_are_written_out_after_chunk_interval(tmp_path: Path) -> None:
    """What a recorder killed now would leave: everything older than chunk_interval."""
    writer = BagWriter(tmp_path / "live", chunk_interval=0.1)
    handle = writer.add_topic(topic("/joint_states", "sensor_msgs/msg/JointState"))
    for seq in range(500):
        writer.write(handle, T0 + seq * MS, T0, joint_state(seq))
    time.sleep(0.5)
    killed = tmp_path / "killed"
    shutil.copytree(tmp_path / "live", killed)
    writer.close()
    report = repair_bag(killed)
    assert report.action == "rewritten"
    assert report.message_count == 500
    assert sequences(killed) == list(range(500))


@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.77, 0.999])
def test_repair_recovers_every_complete_chunk(bag: Path, tmp_path: Path, fraction: float) -> None:
    damaged = tmp_path / "good"
    shutil.copytree(bag, damaged)
    storage = damaged / "good_0.mcap"
    with storage.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    cut = int(storage.stat().st_size * fraction)
    os.truncate(storage, cut)
    (damaged / "metadata.yaml").unlink()
    complete = [c for c in summary.chunk_indexes if c.chunk_start_offset + c.chunk_length <= cut]
    last_time = max((c.message_end_time for c in complete), default=T0 - 1)
    expected = (last_time - T0) // MS + 1  # messages are 1 ms apart in both state topics

    assert run_bag_command("info", str(damaged)) == 1
    report = repair_bag(damaged)
    assert report.scan.chunks == len(complete)
    assert report.topics.get("/joint_states", 0) == expected
    if not expected:  # nothing to recover: a failure, and nothing is touched
        assert report.action == "unrecoverable" and not report.repaired
        assert sorted(p.name for p in damaged.iterdir()) == ["good_0.mcap"]
        assert storage.stat().st_size == cut
        return
    assert sequences(damaged) == list(range(expected))
    assert bag_info(damaged).message_count == report.message_count
    assert (damaged / "good_0.mcap.damaged").stat().st_size == cut
    again = repair_bag(damaged)
    assert again.action == "none"


def test_repair_stops_at_a_corrupt_chunk(bag: Path, tmp_path: Path) -> None:
    damaged = tmp_path / "good"
    shutil.copytree(bag, damaged)
    storage = damaged / "good_0.mcap"
    with storage.open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    target = chunks[3]
    data = bytearray(storage.read_bytes())
    data[target.chunk_start_offset + target.chunk_length - 100] ^= 0xFF
    storage.write_bytes(bytes(data))
    with pytest.raises(BagError, match="bag repair"):
        bag_info(damaged)
    report = repair_bag(damaged)
    assert "corrupt" in report.scan.reason
    assert report.scan.chunks == 3
    assert sequences(damaged) == list(range((chunks[2].message_end_time - T0) // MS + 1))


def test_info_reports_damage_clearly(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    truncated = tmp_path / "good"
    shutil.copytree(bag, truncated)
    os.truncate(truncated / "good_0.mcap", 100_000)
    assert run_bag_command("info", str(truncated)) == 1
    error = capsys.readouterr().err
    assert "truncated or corrupt" in error and "bag repair" in error
    (truncated / "metadata.yaml").unlink()
    assert run_bag_command("info", str(truncated)) == 1
    assert "did not end cleanly" in capsys.readouterr().err
    assert run_bag_command("info", str(tmp_path / "missing")) == 1
    assert "does not exist" in capsys.readouterr().err
    not_mcap = tmp_path / "not_mcap"
    not_mcap.mkdir()
    (not_mcap / "x.mcap").write_bytes(b"hello, world" * 10)
    with pytest.raises(BagError, match="not an MCAP file"):
        repair_bag(not_mcap)


def test_writer_refuses_bad_options_and_types(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "a", compression="lzma")
    with pytest.raises(BagError, match="chunk_size"):
        BagWriter(tmp_path / "b", chunk_size=0)
    with pytest.raises(BagError, match="chunk_interval"):
        BagWriter(tmp_path / "c", chunk_interval=float("nan"))
    assert not any(tmp_path.iterdir())  # nothing created for refused options
    writer = BagWriter(tmp_path / "d")
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "d")
    with pytest.raises(BagError, match="hash"):
        writer.add_topic(TopicInfo("/x", "std_msgs/msg/String", "RIHS01_" + "0" * 64))
    with pytest.raises(BagError, match="not a known"):
        writer.add_topic(TopicInfo("/y", "my_msgs/msg/Thing", "RIHS01_" + "0" * 64))
    writer.add_topic(topic("/z", "std_msgs/msg/String"))
    with pytest.raises(BagError, match="already recorded"):
        writer.add_topic(topic("/z", "std_msgs/msg/String"))
    assert writer.close().message_count == 0


def test_zstd_bag_is_smaller_and_equal(bag: Path, tmp_path: Path) -> None:
    write_bag(tmp_path / "packed", compression="zstd", chunk_size=64 * 1024)
    assert sequences(tmp_path / "packed") == list(range(3000))
    packed = (tmp_path / "packed" / "packed_0.mcap").stat().st_size
    assert packed < 0.5 * (bag / "good_0.mcap").stat().st_size
    assert bag_info(tmp_path / "packed").compression == ["zstd"]


def test_plot_uses_diagnostics_friction_when_recorded(bag: Path, tmp_path: Path) -> None:
    png, level = plot_bag(bag, tmp_path / "plain.png")
    assert level.source == "model defaults" and level.mu_sb == 0.8
    assert png.stat().st_size > 20_000
    writer = BagWriter(tmp_path / "diag")
    joints = writer.add_topic(topic("/rig/joint_states", "sensor_msgs/msg/JointState"))
    bit = writer.add_topic(topic("/rig/bit_torque", "geometry_msgs/msg/WrenchStamped"))
    diag = writer.add_topic(topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"))
    status = DiagnosticStatus(
        values=[KeyValue(key="mu_sb", value="0.7"), KeyValue(key="bit_radius", value="0.2")]
    )
    writer.write(diag, T0, T0, bytes(serialize_message(DiagnosticArray(status=[status]))))
    for seq in range(1, 200):
        writer.write(joints, T0 + seq * MS, T0, joint_state(seq, speed=np.sin(seq / 20)))
        writer.write(bit, T0 + seq * MS, T0, wrench(seq))
    writer.close()
    png, level = plot_bag(tmp_path / "diag", tmp_path / "diag.png", pipe=5)
    assert (level.mu_sb, level.bit_radius, level.source) == (0.7, 0.2, "diagnostics")
    assert run_bag_command("plot", str(tmp_path / "diag"), "--png", str(tmp_path / "p.png")) == 0
    assert (tmp_path / "p.png").stat().st_size > 20_000
    with pytest.raises(BagError, match="no joint 'pipe_11'"):
        plot_bag(tmp_path / "diag", tmp_path / "x.png", pipe=11)
