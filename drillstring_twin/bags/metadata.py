"""The rosbag2 ``metadata.yaml`` of ROS 2 Jazzy (bag format version 9) and topic descriptions.

Jazzy writes ``offered_qos_profiles`` as a YAML list of maps with policy names as strings
(``keep_last``, ``reliable``, ``transient_local``, ``automatic``) and durations as
``{sec, nsec}``; the infinite duration is ``{sec: 9223372036, nsec: 854775807}``. The MCAP
channel of each topic carries the same list, dumped to a YAML string, under
``offered_qos_profiles``, and the type hash under ``topic_type_hash``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

BAG_FORMAT_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
ROS_DISTRO = "jazzy"
METADATA_FILE = "metadata.yaml"
INFINITE_NANOSECONDS = 2**63 - 1
"""``RMW_DURATION_INFINITE`` in nanoseconds (rclpy's ``Infinite``)."""

QosProfile = dict[str, Any]
"""One offered QoS profile in Jazzy's metadata layout."""


class _Dumper(yaml.SafeDumper):
    """Plain YAML: shared objects are written out again, not as anchors and aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(data: Any) -> str:
    return str(yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False))


class BagError(Exception):
    """A bag cannot be written, read or repaired; the message says why and what to do."""


def duration_dict(nanoseconds: int) -> dict[str, int]:
    """A QoS duration in rosbag2's ``{sec, nsec}`` form (infinite stays infinite)."""
    sec, nsec = divmod(min(int(nanoseconds), INFINITE_NANOSECONDS), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def qos_profile(
    history: str,
    depth: int,
    reliability: str,
    durability: str,
    deadline_ns: int,
    lifespan_ns: int,
    liveliness: str,
    liveliness_lease_ns: int,
    avoid_ros_namespace_conventions: bool,
) -> QosProfile:
    """One QoS profile in Jazzy's layout; policies are rmw's lower-case names."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": duration_dict(deadline_ns),
        "lifespan": duration_dict(lifespan_ns),
        "liveliness": liveliness,
        "liveliness_lease_duration": duration_dict(liveliness_lease_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


@dataclass(frozen=True)
class TopicInfo:
    """What a bag records about a topic."""

    name: str
    type: str
    type_hash: str
    offered_qos_profiles: list[QosProfile] = field(default_factory=list)
    serialization_format: str = "cdr"

    def channel_metadata(self) -> dict[str, str]:
        """The MCAP channel metadata rosbag2 writes for this topic."""
        return {
            "offered_qos_profiles": dump_qos_profiles(self.offered_qos_profiles),
            "topic_type_hash": self.type_hash,
        }


def dump_qos_profiles(profiles: list[QosProfile]) -> str:
    """The QoS list as the YAML string stored in an MCAP channel ("" when empty)."""
    if not profiles:
        return ""
    return _dump(profiles).strip()


def load_qos_profiles(text: str) -> list[QosProfile]:
    """Inverse of :func:`dump_qos_profiles`."""
    if not text.strip():
        return []
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise BagError(f"offered_qos_profiles is not valid YAML: {text[:80]!r}") from error
    if not isinstance(loaded, list) or not all(isinstance(item, dict) for item in loaded):
        raise BagError(f"offered_qos_profiles is not a list of profiles: {text[:80]!r}")
    return loaded


@dataclass
class TopicCount:
    """A topic and how many messages the bag holds on it."""

    topic: TopicInfo
    message_count: int = 0


def bag_metadata(
    file_name: str,
    topics: list[TopicCount],
    start_ns: int,
    end_ns: int,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The content of ``rosbag2_bagfile_information`` for a one-file MCAP bag.

    ``start_ns`` and ``end_ns`` are the first and last log times (ignored without messages);
    ``custom_data``: rosbag2's map of the recorder's own key-value strings.
    """
    count = sum(item.message_count for item in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {
        "version": BAG_FORMAT_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": item.topic.name,
                    "type": item.topic.type,
                    "serialization_format": item.topic.serialization_format,
                    "offered_qos_profiles": item.topic.offered_qos_profiles,
                    "type_description_hash": item.topic.type_hash,
                },
                "message_count": item.message_count,
            }
            for item in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


def dump_metadata(information: dict[str, Any]) -> str:
    """``information`` as the YAML text of rosbag2's metadata record (no top-level key)."""
    return _dump(information)


def write_metadata(bag_dir: Path, information: dict[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, then rename)."""
    path = bag_dir / METADATA_FILE
    temporary = path.with_suffix(".yaml.tmp")
    temporary.write_text(_dump({"rosbag2_bagfile_information": information}), encoding="utf-8")
    temporary.replace(path)
    return path


def read_metadata(bag_dir: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` map of a bag directory."""
    path = bag_dir / METADATA_FILE
    try:
        loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise BagError(f"cannot read {path}: {error.strerror}") from error
    except UnicodeDecodeError as error:
        raise BagError(f"{path} is not UTF-8 text (byte {error.start}: {error.reason})") from error
    except yaml.YAMLError as error:
        raise BagError(f"{path} is not valid YAML: {error}") from error
    if not isinstance(loaded, dict) or not isinstance(
        loaded.get("rosbag2_bagfile_information"), dict
    ):
        raise BagError(f"{path} has no rosbag2_bagfile_information map")
    information: dict[str, Any] = loaded["rosbag2_bagfile_information"]
    return information
