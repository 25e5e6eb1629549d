"""The text of ``bag info`` and its refusal of an unreadable MCAP summary."""

from __future__ import annotations

from pathlib import Path

import pytest

from drillstring_twin.bags.info import BagInfo, RegimeSpan, TopicSummary, _chunk_summary
from drillstring_twin.bags.metadata import BagError


def _info(**changes: object) -> BagInfo:
    info = BagInfo(
        path="/data/run1", storage_file="run1_0.mcap", size_bytes=3 * 2**20, chunks=4,
        compression=["zstd"], start_ns=0, duration_s=2.5, message_count=1251, verified=True,
        topics=[
            TopicSummary("/joint_states", "sensor_msgs/msg/JointState", 1250, 499.6,
                         "reliable/volatile"),
            TopicSummary("/regime", "std_msgs/msg/String", 1, 0.0, "reliable/transient_local"),
        ],
        regimes=[RegimeSpan("constant_rotation", 0.0, 1.0), RegimeSpan("stick_slip", 1.0, 1.5)],
    )
    for name, value in changes.items():
        setattr(info, name, value)
    return info


def test_describe_lists_storage_topics_and_regimes() -> None:
    lines = _info().describe().splitlines()
    assert lines[0] == "bag:         /data/run1"
    assert lines[1] == "storage:     run1_0.mcap (3.00 MiB, mcap, 4 chunks, compression zstd)"
    assert lines[2] == "duration:    2.500 s"
    assert lines[3] == "messages:    1251  (all read back, CRCs checked)"
    assert lines[4] == "topics:"
    # names and types padded to the longest, so the columns line up
    assert lines[5].split() == [
        "/joint_states", "sensor_msgs/msg/JointState", "1250", "499.60", "Hz", "reliable/volatile"
    ]
    assert lines[5].index("sensor_msgs") == lines[6].index("std_msgs")
    assert lines[5].index(" Hz") == lines[6].index(" Hz")
    assert lines[7] == "regimes:"
    assert lines[8].split() == ["constant_rotation", "from", "0.000", "s", "for", "1.000", "s"]
    assert lines[9].split() == ["stick_slip", "from", "1.000", "s", "for", "1.500", "s"]
    assert len(lines) == 10


def test_describe_of_an_unverified_bag_without_regimes() -> None:
    text = _info(verified=False, regimes=[], compression=[], topics=[]).describe()
    assert "messages:    1251\n" in text
    assert "CRCs" not in text
    assert "compression none)" in text
    assert text.endswith("regimes:     none recorded (no regime topic or no messages on it)")
    assert _info().as_dict()["topics"][1]["qos"] == "reliable/transient_local"


def test_an_unreadable_mcap_summary_is_a_bag_error(tmp_path: Path) -> None:
    storage = tmp_path / "broken_0.mcap"
    storage.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)  # the magic, then garbage
    with pytest.raises(BagError, match="the MCAP summary cannot be read"):
        _chunk_summary(storage)
