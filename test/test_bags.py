"""The bag library without ROS traffic: writing, reading back, repair, info, plot, the
replay plan, the `bag` subcommands and the rule that bags/ imports no ROS.

Messages are serialized with rclpy's serializer (no context needed) and written with
explicit log times, so every expectation is computed from what the test wrote.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

import drillstring_twin.bags
from drillstring_twin.bag_cli import register_cli
from drillstring_twin.bags import BagError, BagWriter, TopicInfo, qos_profile
from drillstring_twin.bags.info import bag_info
from drillstring_twin.bags.metadata import INFINITE_NANOSECONDS
from drillstring_twin.bags.plot import plot_bag
from drillstring_twin.bags.reading import JointSeries, ScalarSeries, WrenchSeries
from drillstring_twin.bags.repair import repair_bag
from drillstring_twin.bags.replay import plan_replay, read_replay_plan
from drillstring_twin.bags.writer import message_definition
from drillstring_twin.model import disk_names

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


def _complete_chunk_messages(bag: Path) -> int:
    """Messages in the complete chunks of the bag's (possibly open) MCAP file, counted by
    the mcap library's stream reader."""
    count = 0
    for path in bag.glob("*.mcap"):
        with path.open("rb") as stream:
            try:
                for record in StreamReader(stream, validate_crcs=True).records:
                    count += isinstance(record, McapMessage)
            except Exception:  # the open end of the file
                pass
    return count


def test_chunks_are_written_out_after_chunk_interval(tmp_path: Path) -> None:
    """What a recorder killed now would leave: everything older than chunk_interval."""
    writer = BagWriter(tmp_path / "live", chunk_interval=0.1)
    handle = writer.add_topic(topic("/joint_states", "sensor_msgs/msg/JointState"))
    for seq in range(500):
        writer.write(handle, T0 + seq * MS, T0, joint_state(seq))
    # the writer thread flushes the chunk once it is chunk_interval old; wait for that
    # (a hang guard, not a timing requirement), then copy what a kill would leave
    give_up = time.monotonic() + 60.0
    while _complete_chunk_messages(tmp_path / "live") < 500:
        assert time.monotonic() < give_up, "the chunk was never written out"
        time.sleep(0.05)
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


def chunk_ends(storage: Path) -> list[tuple[int, int]]:
    """(end offset, last log time) of every chunk of a complete MCAP file."""
    with storage.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [
        (c.chunk_start_offset + c.chunk_length, c.message_end_time) for c in summary.chunk_indexes
    ]


def expected_after_cut(ends: list[tuple[int, int]], cut: int) -> int:
    """joint_states messages (1 ms apart from T0) in the chunks that end before ``cut``."""
    last = max((time for end, time in ends if end <= cut), default=T0 - 1)
    return (last - T0) // MS + 1


def test_a_second_repair_keeps_both_backups_and_every_complete_chunk(
    bag: Path, tmp_path: Path
) -> None:
    """Regression: the second repair of a re-cut bag overwrote the first backup and, the
    repaired file being one chunk, recovered nothing."""
    damaged = tmp_path / "good"
    shutil.copytree(bag, damaged)
    storage = damaged / "good_0.mcap"
    original_ends = chunk_ends(storage)
    first_cut = int(storage.stat().st_size * 0.8)
    os.truncate(storage, first_cut)
    (damaged / "metadata.yaml").unlink()
    first_bytes = storage.read_bytes()
    first = repair_bag(damaged)
    assert first.action == "rewritten"
    recovered = expected_after_cut(original_ends, first_cut)
    assert sequences(damaged) == list(range(recovered))

    # the repaired file has one chunk per recovered chunk, not one chunk for everything
    repaired_ends = chunk_ends(storage)
    assert storage.stat().st_mode == (bag / "good_0.mcap").stat().st_mode
    assert len(repaired_ends) == first.scan.chunks == sum(e <= first_cut for e, _ in original_ends)
    assert len(repaired_ends) > 5

    second_cut = int(storage.stat().st_size * 0.5)
    os.truncate(storage, second_cut)
    second_bytes = storage.read_bytes()
    second = repair_bag(damaged)
    assert second.action == "rewritten"
    assert second.damaged_copy == damaged / "good_0.mcap.damaged.1"
    assert (damaged / "good_0.mcap.damaged").read_bytes() == first_bytes
    assert (damaged / "good_0.mcap.damaged.1").read_bytes() == second_bytes
    survivors = expected_after_cut(repaired_ends, second_cut)
    assert 0 < survivors < recovered
    assert sequences(damaged) == list(range(survivors))
    assert second.topics["/joint_states"] == survivors
    assert bag_info(damaged).message_count == second.message_count

    # a third cut inside the first chunk: nothing to recover, nothing touched, exit code 1
    os.truncate(storage, repaired_ends[0][0] - 10)
    third_bytes = storage.read_bytes()
    metadata_bytes = (damaged / "metadata.yaml").read_bytes()
    assert run_bag_command("repair", str(damaged)) == 1
    assert storage.read_bytes() == third_bytes
    assert (damaged / "metadata.yaml").read_bytes() == metadata_bytes
    assert (damaged / "good_0.mcap.damaged").read_bytes() == first_bytes
    assert not (damaged / "good_0.mcap.damaged.2").exists()


@pytest.mark.parametrize("size", [0, 8, 100])
def test_repair_that_recovers_nothing_fails_and_changes_nothing(
    bag: Path, tmp_path: Path, size: int, capsys: pytest.CaptureFixture[str]
) -> None:
    """Regression: an empty or early-cut file 'repaired' with exit code 0 and 0 messages."""
    damaged = tmp_path / "good"
    shutil.copytree(bag, damaged)
    os.truncate(damaged / "good_0.mcap", size)
    (damaged / "metadata.yaml").unlink()
    assert run_bag_command("repair", str(damaged)) == 1
    captured = capsys.readouterr()
    assert "drillstring-twin bag repair: error: no message could be recovered" in captured.err
    assert "nothing was changed" in captured.err
    assert sorted(p.name for p in damaged.iterdir()) == ["good_0.mcap"]
    assert (damaged / "good_0.mcap").stat().st_size == size
    report = repair_bag(damaged)
    assert (report.action, report.repaired, report.message_count) == ("unrecoverable", False, 0)


def test_repair_rebuilds_a_garbled_metadata_file_and_keeps_the_old_one(
    bag: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "good"
    shutil.copytree(bag, copy)
    garbled = b"rosbag2_bagfile_information: {version: 9, message_count: [\n"
    (copy / "metadata.yaml").write_bytes(garbled)
    assert run_bag_command("info", str(copy)) == 1
    report = repair_bag(copy)
    assert report.action == "metadata"
    assert report.metadata_copy == copy / "metadata.yaml.damaged"
    assert (copy / "metadata.yaml.damaged").read_bytes() == garbled
    assert bag_info(copy).message_count == 6004
    assert repair_bag(copy).action == "none"


def test_info_of_an_empty_bag_reports_zero_counts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Regression: `bag info` of a bag with no messages failed with an internal zip() error
    and exit code 2."""
    writer = BagWriter(tmp_path / "empty")
    writer.add_topic(topic("/joint_states", "sensor_msgs/msg/JointState"))
    writer.add_topic(topic("/regime", "std_msgs/msg/String", LATCHED))
    writer.close()
    info = bag_info(tmp_path / "empty")
    assert (info.message_count, info.duration_s, info.start_ns, info.regimes) == (0, 0.0, 0, [])
    assert {t.name: t.message_count for t in info.topics} == {"/joint_states": 0, "/regime": 0}
    assert run_bag_command("info", str(tmp_path / "empty"), "--json", "-") == 0
    captured = capsys.readouterr()
    document = json.loads(captured.out)
    assert document["message_count"] == 0 and document["regimes"] == []
    assert "messages:    0" in captured.err
    assert repair_bag(tmp_path / "empty").action == "none"  # a complete empty bag is fine
    (tmp_path / "empty" / "metadata.yaml").unlink()
    assert repair_bag(tmp_path / "empty").action == "metadata"  # topics from the summary
    assert {t.name for t in bag_info(tmp_path / "empty").topics} == {"/joint_states", "/regime"}


def test_json_goes_alone_to_stdout_with_dash_and_to_a_file_otherwise(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run_bag_command("info", str(bag), "--json", "-") == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["message_count"] == 6004
    assert captured.err.startswith("bag:")
    assert run_bag_command("info", str(bag), "--json") == 0  # bare --json means '-'
    assert json.loads(capsys.readouterr().out)["message_count"] == 6004
    target = tmp_path / "out" / "info.json"
    assert run_bag_command("info", str(bag), "--json", str(target)) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("bag:") and not captured.err
    assert json.loads(target.read_text())["topics"][0]["name"] == "/bit_torque"

    assert run_bag_command("repair", str(bag), "--json", "-") == 0
    document = json.loads(capsys.readouterr().out)
    assert (document["action"], document["repaired"], document["damage"]) == ("none", True, None)
    png = tmp_path / "plot.png"
    assert run_bag_command("plot", str(bag), "--png", str(png), "--json", "-") == 0
    document = json.loads(capsys.readouterr().out)
    assert document["png"] == str(png) and document["friction_source"] == "model defaults"


def test_every_bag_subcommand_documents_its_exit_codes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    for command in ("info", "plot", "repair", "replay"):
        with pytest.raises(SystemExit) as exit_info:
            run_bag_command(command, "--help")
        assert exit_info.value.code == 0
        text = capsys.readouterr().out
        assert "exit codes:" in text
        for code in ("0", "1", "2", "130"):
            assert f"\n  {code} " in text, (command, code)
    assert "\n  3 " in text  # replay --tolerance


BAG_SOURCES = Path(drillstring_twin.bags.__file__).parent
FORBIDDEN_ROOTS = {"rclpy", "rosidl_runtime_py", "rmw", "rcl"}
MESSAGE_PACKAGE_SUFFIXES = ("_msgs", "_srvs", "_interfaces", "_actions")


def imported_modules(tree: ast.AST, package: str) -> set[str]:
    """Every module an AST imports (relative imports resolved against ``package``)."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")
            if node.level:
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def forbidden(module: str) -> bool:
    root = module.split(".", maxsplit=1)[0]
    return (
        root in FORBIDDEN_ROOTS
        or root.endswith(MESSAGE_PACKAGE_SUFFIXES)
        or module == "drillstring_twin.nodes"
        or module.startswith("drillstring_twin.nodes.")
    )


def test_bags_import_no_ros_and_no_nodes() -> None:
    """bags/ is storage: no rclpy, no ROS message package, no drillstring_twin.nodes."""
    sources = sorted(BAG_SOURCES.glob("*.py"))
    assert len(sources) >= 8
    offenders = {}
    for source in sources:
        modules = imported_modules(ast.parse(source.read_text()), "drillstring_twin.bags")
        assert modules, source
        bad = sorted(m for m in modules if forbidden(m))
        if bad:
            offenders[source.name] = bad
    assert offenders == {}
    # the scan itself sees what it must refuse
    sample = "import rclpy\nfrom ..nodes import simulator\nfrom std_msgs.msg import String\n"
    assert sorted(filter(forbidden, imported_modules(ast.parse(sample), "drillstring_twin.bags")))
    # and at run time: importing every bags module loads neither rclpy nor the nodes
    modules = ", ".join(
        f"drillstring_twin.bags.{source.stem}" for source in sources if source.stem != "__init__"
    )
    loaded = subprocess.run(
        [sys.executable, "-c", f"import sys, {modules}; print(' '.join(sys.modules))"],
        capture_output=True, text=True, check=True, timeout=120,
    ).stdout.split()  # fmt: skip
    assert "drillstring_twin.bags.repair" in loaded
    assert [m for m in loaded if forbidden(m)] == []


def joint_series(names: list[str], samples: int, first_step: int = 1) -> JointSeries:
    steps = np.arange(first_step, first_step + samples)
    effort = np.full((samples, len(names)), 3000.0)
    effort[samples // 2 :, 0] = 3300.0  # the torque command took effect at samples // 2
    return JointSeries(
        log_ns=T0 + steps * 10 * MS,
        stamp_s=steps * 0.01,
        names=names,
        position=np.zeros((samples, len(names))),
        velocity=np.ones((samples, len(names))),
        effort=effort,
    )


def test_a_speed_driven_run_is_refused_by_the_replay(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "speed")
    joints = writer.add_topic(topic("/joint_states", "sensor_msgs/msg/JointState"))
    speed = writer.add_topic(topic("/cmd/surface_speed", "std_msgs/msg/Float64"))
    writer.write(speed, T0, T0, bytes(serialize_message(Float64(data=5.0))))
    for seq in range(1, 20):
        writer.write(joints, T0 + seq * MS, T0 + seq * MS, joint_state(seq), seq)
    writer.close()
    with pytest.raises(BagError, match="1 cmd/surface_speed commands: it records a speed"):
        read_replay_plan(tmp_path / "speed")


def test_replay_plan_places_commands_on_steps_without_ros() -> None:
    joints = joint_series(disk_names(2), 40)
    wrench = WrenchSeries(
        joints.log_ns, joints.stamp_s, np.zeros(40), np.full(40, 30000.0)
    )
    torque = ScalarSeries(np.array([joints.log_ns[19] + MS]), np.array([3300.0]))
    no_wob = ScalarSeries(np.array([], dtype=np.int64), np.array([]))
    plan = plan_replay(joints, wrench, torque, no_wob)
    assert (plan.n_pipes, plan.period_ns, plan.publish_rate_hz) == (2, 10 * MS, 100.0)
    assert plan.steps.tolist() == list(range(1, 41))
    assert plan.commands == {21: [("surface_torque", 3300.0)]}  # sample 20 is step 21
    assert (plan.initial_torque, plan.initial_wob) == (3000.0, 30000.0)

    for names in (["rotary_table", "collar", "bit"], ["rotary_table", "pipe_2", "collar", "bit"]):
        with pytest.raises(BagError, match="drill string"):
            plan_replay(joint_series(names, 40), wrench, torque, no_wob)


@pytest.mark.parametrize("logged_at", [14, 19, 25])
def test_replay_plan_finds_a_command_applied_steps_away_from_its_log_time(logged_at: int) -> None:
    """On a loaded machine the states and the commands reach the recorder by different
    topics, several steps apart; the step comes from the applied value the simulator
    published (the table effort changes at sample 20, step 21), wherever the log time is.
    A rejected and a repeated command change nothing visible and keep their guesses."""
    joints = joint_series(disk_names(2), 40)
    wrench = WrenchSeries(joints.log_ns, joints.stamp_s, np.zeros(40), np.full(40, 30000.0))
    log_ns = joints.log_ns[[logged_at, 30, 33]] + MS
    torque = ScalarSeries(log_ns, np.array([3300.0, -1.0, 3300.0]))
    no_wob = ScalarSeries(np.array([], dtype=np.int64), np.array([]))
    plan = plan_replay(joints, wrench, torque, no_wob)
    assert plan.commands == {
        21: [("surface_torque", 3300.0)],
        32: [("surface_torque", -1.0)],
        35: [("surface_torque", 3300.0)],
    }
