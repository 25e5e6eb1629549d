"""Writing rosbag2 bags (MCAP storage, Jazzy metadata) from serialized messages.

Callers hand over serialized bytes; a background thread owns the MCAP file, so a caller
(a subscription callback) only enqueues. Chunks carry CRCs and are closed when they reach
``chunk_size`` bytes or ``chunk_interval`` seconds after their first message, whichever
comes first, and the file is flushed to the operating system then: a process killed with
SIGKILL loses at most the open chunk. ``drillstring-twin bag repair`` recovers the rest.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, Writer

from .metadata import (
    BagError,
    TopicCount,
    TopicInfo,
    bag_metadata,
    dump_metadata,
    write_metadata,
)

COMPRESSIONS = {"none": CompressionType.NONE, "zstd": CompressionType.ZSTD}
"""Chunk compressions: every MCAP reader (rosbag2, rosbags, mcap) decodes both."""

DEFAULT_CHUNK_SIZE = 1 << 20
DEFAULT_CHUNK_INTERVAL = 1.0
ROSBAG2_METADATA_RECORD = "rosbag2"


@cache
def jazzy_typestore() -> Any:
    """rosbags' type store of the Jazzy message types (definitions and RIHS01 hashes)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(msgtype: str) -> tuple[str, str]:
    """The ``ros2msg`` text (with its dependencies) and the RIHS01 hash of a Jazzy type."""
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        raise BagError(f"message type {msgtype!r} is not a known ROS 2 Jazzy type")
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return str(text), str(store.hash_rihs01(msgtype))


def _library_name() -> str:
    try:
        return f"drillstring_twin-{version('drillstring_twin')}"
    except PackageNotFoundError:
        return "drillstring_twin"


def check_storage_options(compression: str, chunk_size: int) -> None:
    """Raise BagError unless the compression is known and the chunk size a positive int."""
    if compression not in COMPRESSIONS:
        raise BagError(f"compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise BagError(f"chunk_size must be a positive number of bytes, got {chunk_size!r}")


def start_mcap(stream: BinaryIO, compression: str, chunk_size: int) -> Writer:
    """An MCAP writer (ros2 profile, chunked, chunk and data CRCs) started on ``stream``."""
    check_storage_options(compression, chunk_size)
    writer = Writer(
        stream,
        chunk_size=chunk_size,
        compression=COMPRESSIONS[compression],
        enable_crcs=True,
        enable_data_crcs=True,
    )
    writer.start(profile="ros2", library=_library_name())
    return writer


def close_mcap(writer: Writer, stream: BinaryIO, information: dict[str, Any]) -> None:
    """Close the MCAP file with rosbag2's metadata record (``information``) in it."""
    writer.add_metadata(
        ROSBAG2_METADATA_RECORD, {"serialized_metadata": dump_metadata(information)}
    )
    writer.finish()  # type: ignore[no-untyped-call]
    stream.close()


def finish_bag(
    writer: Writer,
    stream: BinaryIO,
    bag_dir: Path,
    storage_name: str,
    counts: list[TopicCount],
    start_ns: int,
    end_ns: int,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """Close the MCAP file (with rosbag2's metadata record) and write ``metadata.yaml``."""
    information = bag_metadata(storage_name, counts, start_ns, end_ns, custom_data)
    close_mcap(writer, stream, information)
    write_metadata(bag_dir, information)
    return information


@dataclass(frozen=True)
class _AddTopic:
    index: int
    topic: TopicInfo
    definition: str


@dataclass(frozen=True)
class _Stop:
    pass


@dataclass
class BagSummary:
    """What a closed bag holds."""

    path: Path
    storage_path: Path
    message_count: int
    duration_ns: int
    topics: dict[str, int] = field(default_factory=dict)


class BagWriter:
    """A rosbag2 bag directory being written; thread-safe ``add_topic`` and ``write``."""

    def __init__(
        self,
        path: Path,
        compression: str = "none",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        chunk_interval: float = DEFAULT_CHUNK_INTERVAL,
    ) -> None:
        if not (isinstance(chunk_interval, (int, float)) and math.isfinite(chunk_interval)) or (
            chunk_interval <= 0
        ):
            raise BagError(f"chunk_interval must be > 0 seconds, got {chunk_interval!r}")
        check_storage_options(compression, chunk_size)
        jazzy_typestore()  # load it now, not when the first topic arrives
        if path.exists():
            raise BagError(f"{path} exists already; not overwriting it")
        path.mkdir(parents=True)
        self.path = path
        self.storage_path = path / f"{path.name}_0.mcap"
        self.chunk_interval = float(chunk_interval)
        self._stream: BinaryIO = self.storage_path.open("xb")
        self._mcap = start_mcap(self._stream, compression, chunk_size)
        self._queue: queue.SimpleQueue[tuple[int, int, int, bytes, int] | _AddTopic | _Stop] = (
            queue.SimpleQueue()
        )
        self._lock = threading.Lock()
        self._topics: list[TopicInfo] = []
        self._error: BaseException | None = None
        self._summary: BagSummary | None = None
        # Owned by the writer thread:
        self._channels: dict[int, int] = {}
        self._schemas: dict[str, int] = {}
        self._counts: list[int] = []
        self._start_ns = 2**63 - 1
        self._end_ns = 0
        self._thread = threading.Thread(target=self._run, name=f"bag {path.name}", daemon=True)
        self._thread.start()

    @property
    def error(self) -> BaseException | None:
        """The exception that stopped the writer thread, if any."""
        return self._error

    @property
    def backlog(self) -> int:
        """Messages handed over but not yet written (approximate)."""
        return self._queue.qsize()

    def add_topic(self, topic: TopicInfo) -> int:
        """Register a topic; returns the handle to pass to :meth:`write`."""
        definition, known_hash = message_definition(topic.type)
        if topic.type_hash != known_hash:
            raise BagError(
                f"topic {topic.name}: type {topic.type} has hash {topic.type_hash} on the wire "
                f"but {known_hash} in ROS 2 Jazzy; refusing to record a mismatched type"
            )
        with self._lock:
            if any(existing.name == topic.name for existing in self._topics):
                raise BagError(f"topic {topic.name} is already recorded")
            index = len(self._topics)
            self._topics.append(topic)
            self._queue.put(_AddTopic(index, topic, definition))
        return index

    def write(
        self, topic: int, log_time_ns: int, publish_time_ns: int, data: bytes, sequence: int = 0
    ) -> None:
        """Hand over one serialized message (cheap: the writer thread does the work)."""
        self._queue.put((topic, log_time_ns, publish_time_ns, data, sequence & 0xFFFFFFFF))

    def close(self, custom_data: Mapping[str, str] | None = None) -> BagSummary:
        """Write everything handed over, the MCAP summary and ``metadata.yaml`` (with
        ``custom_data``, rosbag2's map of key-value strings, if given)."""
        if self._summary is None:
            self._queue.put(_Stop())
            self._thread.join()
            if self._error is not None:
                raise BagError(f"writing {self.storage_path} failed: {self._error}") from (
                    self._error
                )
            self._summary = self._finish(custom_data)
        return self._summary

    def _run(self) -> None:
        pending_since: float | None = None
        try:
            while True:
                timeout = (
                    None
                    if pending_since is None
                    else max(0.0, pending_since + self.chunk_interval - time.monotonic())
                )
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                while item is not None:
                    if isinstance(item, tuple):
                        self._write_message(*item)
                        if pending_since is None:
                            pending_since = time.monotonic()
                    elif isinstance(item, _AddTopic):
                        self._add_channel(item)
                    else:
                        return
                    if pending_since is not None and (
                        time.monotonic() - pending_since >= self.chunk_interval
                    ):
                        break
                    try:
                        item = self._queue.get_nowait()
                    except queue.Empty:
                        item = None
                if pending_since is not None and (
                    time.monotonic() - pending_since >= self.chunk_interval
                ):
                    self._mcap.flush()  # type: ignore[no-untyped-call]
                    pending_since = None
        except BaseException as error:  # reported by close() and the error property
            self._error = error

    def _add_channel(self, item: _AddTopic) -> None:
        schema = self._schemas.get(item.topic.type)
        if schema is None:
            schema = self._mcap.register_schema(
                name=item.topic.type, encoding="ros2msg", data=item.definition.encode()
            )
            self._schemas[item.topic.type] = schema
        self._channels[item.index] = self._mcap.register_channel(
            topic=item.topic.name,
            message_encoding=item.topic.serialization_format,
            schema_id=schema,
            metadata=item.topic.channel_metadata(),
        )
        self._counts.append(0)

    def _write_message(
        self, topic: int, log_time_ns: int, publish_time_ns: int, data: bytes, sequence: int
    ) -> None:
        self._mcap.add_message(
            self._channels[topic], log_time_ns, data, publish_time_ns, sequence
        )
        self._counts[topic] += 1
        self._start_ns = min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)

    def _finish(self, custom_data: Mapping[str, str] | None) -> BagSummary:
        counts = [
            TopicCount(topic, count)
            for topic, count in zip(self._topics, self._counts, strict=True)
        ]
        information = finish_bag(
            self._mcap,
            self._stream,
            self.path,
            self.storage_path.name,
            counts,
            self._start_ns,
            self._end_ns,
            custom_data,
        )
        return BagSummary(
            path=self.path,
            storage_path=self.storage_path,
            message_count=int(information["message_count"]),
            duration_ns=int(information["duration"]["nanoseconds"]),
            topics={item.topic.name: item.message_count for item in counts},
        )
