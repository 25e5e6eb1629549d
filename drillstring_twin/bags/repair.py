"""Recovering a bag whose recorder died (SIGKILL, power loss): ``drillstring-twin bag repair``.

The MCAP file of such a bag ends in the middle of a record and has no summary, and the bag
has no ``metadata.yaml``. The scan below frames records itself (opcode, length, payload),
takes every record that is whole and valid (a chunk must decompress to its stated size,
match its CRC and refer only to known schemas and channels), stops at the first that is
not, and the messages found are rewritten into a valid MCAP file, one chunk for each chunk
recovered (so a later cut loses one chunk, not everything); then ``metadata.yaml`` is
rebuilt from the channels and counts.

Nothing is ever overwritten: the damaged file is kept next to the repaired one as
``<name>.mcap.damaged`` or, if that exists (an earlier repair), the first free
``<name>.mcap.damaged.<k>`` (k = 1, 2, ...); a ``metadata.yaml`` that is replaced is kept
the same way. A damaged file from which no message can be recovered is left as it is.
"""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Header, Message, Schema
from mcap.stream_reader import get_chunk_data_stream
from mcap.writer import Writer

from .metadata import (
    METADATA_FILE,
    BagError,
    TopicCount,
    TopicInfo,
    bag_metadata,
    load_qos_profiles,
    read_metadata,
    write_metadata,
)
from .reading import mcap_summary, open_bag
from .writer import DEFAULT_CHUNK_SIZE, close_mcap, message_definition, start_mcap

MCAP_MAGIC = b"\x89MCAP0\r\n"
DAMAGED_SUFFIX = ".damaged"
_RECORD_HEAD = struct.Struct("<BQ")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length (20), summary start, offsets start, CRC
Record = Schema | Channel | Message


@dataclass
class ScanResult:
    """What a sequential scan of an MCAP file found."""

    complete: bool = False  # the data section ends with a valid DataEnd record
    summary_intact: bool = False  # ... and is followed by a summary and footer that check out
    chunks: int = 0  # complete, valid chunks
    valid_bytes: int = 0  # bytes up to the end of the last valid record
    file_bytes: int = 0
    reason: str = ""  # why the scan stopped before the data section's end, if it did


def _chunk_records(chunk: Chunk) -> list[Record]:
    """The schema, channel and message records of a chunk, after checking size and CRC."""
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    if size != chunk.uncompressed_size:
        raise BagError(f"chunk decompresses to {size} bytes, not {chunk.uncompressed_size}")
    records: list[Record] = []
    while stream.count < size:
        opcode = stream.read1()
        length = stream.read8()
        if stream.count + length > size:
            raise BagError("a record runs past the end of its chunk")
        payload = ReadDataStream(BytesIO(stream.read(length)))
        if opcode == Opcode.SCHEMA:
            records.append(Schema.read(payload))
        elif opcode == Opcode.CHANNEL:
            records.append(Channel.read(payload))
        elif opcode == Opcode.MESSAGE:
            records.append(Message.read(payload, length))
    return records


class McapScanner:
    """Sequential reader of an MCAP data section that stops at the first damaged record."""

    def __init__(self, stream: BinaryIO, file_bytes: int) -> None:
        self._stream = stream
        self.result = ScanResult(file_bytes=file_bytes)
        self._schemas: set[int] = set()
        self._channels: set[int] = set()

    def units(self) -> Iterator[tuple[str | None, list[Record]]]:
        """Valid units in file order: (chunk compression or None outside chunks, records)."""
        result = self.result
        magic = self._stream.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            if len(magic) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(magic):
                result.reason = f"the file ends at byte {len(magic)}, before its first record"
                return
            raise BagError("not an MCAP file (the magic bytes at its start are wrong)")
        offset = len(MCAP_MAGIC)
        data_crc = zlib.crc32(MCAP_MAGIC)
        while True:
            result.valid_bytes = offset
            head = self._stream.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                result.reason = f"the file ends at byte {result.file_bytes} without a summary"
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            end = offset + _RECORD_HEAD.size + length
            if end > result.file_bytes:
                result.reason = (
                    f"the record at byte {offset} ({length} bytes) is cut off at byte "
                    f"{result.file_bytes}: the file is truncated"
                )
                return
            payload = self._stream.read(length)
            try:
                if opcode == Opcode.DATA_END:
                    expected = DataEnd.read(ReadDataStream(BytesIO(payload))).data_section_crc
                    if expected not in (0, data_crc):
                        raise BagError("the data section CRC does not match")
                    result.complete = True
                    result.valid_bytes = end
                    result.reason = self._summary_problem(end)
                    result.summary_intact = not result.reason
                    return
                unit = self._unit(opcode, payload)
            except Exception as error:  # any failure to parse means the bytes are damaged
                result.reason = f"the record at byte {offset} is corrupt: {error}"
                return
            if unit is not None:
                yield unit
            data_crc = zlib.crc32(payload, zlib.crc32(head, data_crc))
            offset = end

    def _summary_problem(self, data_end: int) -> str:
        """Why the summary and footer after the data section are unusable ("" if they are fine)."""
        footer_start = self.result.file_bytes - len(MCAP_MAGIC) - _FOOTER.size
        if footer_start < data_end:
            return "the file ends after its data section without a footer"
        summary_and_footer = self._stream.read()
        if summary_and_footer[-len(MCAP_MAGIC) :] != MCAP_MAGIC:
            return "the magic bytes at the end of the file are wrong"
        footer_at = footer_start - data_end
        opcode, length, summary_start, _, crc = _FOOTER.unpack_from(summary_and_footer, footer_at)
        if opcode != Opcode.FOOTER or length != _FOOTER.size - _RECORD_HEAD.size:
            return "the footer record is damaged"
        if summary_start and not data_end <= summary_start <= footer_start:
            return "the footer points outside the summary section"
        if crc:
            covered = summary_and_footer[
                (summary_start or footer_start) - data_end : footer_at + _FOOTER.size - 4
            ]
            if zlib.crc32(covered) != crc:
                return "the summary section CRC does not match"
        return ""

    def _unit(self, opcode: int, payload: bytes) -> tuple[str | None, list[Record]] | None:
        stream = ReadDataStream(BytesIO(payload))
        compression: str | None = None
        if opcode == Opcode.HEADER:
            profile = Header.read(stream).profile
            if profile != "ros2":
                raise BagError(f"the MCAP profile is {profile!r}, not 'ros2'")
            return None
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            records = _chunk_records(chunk)
            compression = chunk.compression
            self.result.chunks += 1
        elif opcode == Opcode.SCHEMA:
            records = [Schema.read(stream)]
        elif opcode == Opcode.CHANNEL:
            records = [Channel.read(stream)]
        elif opcode == Opcode.MESSAGE:
            records = [Message.read(stream, len(payload))]
        else:
            return None
        self._check_references(records)
        return compression, records

    def _check_references(self, records: list[Record]) -> None:
        """Raise unless every channel's schema and every message's channel is known."""
        schemas, channels = set(self._schemas), set(self._channels)
        for record in records:
            if isinstance(record, Schema):
                schemas.add(record.id)
            elif isinstance(record, Channel):
                if record.schema_id not in schemas:
                    raise BagError(f"channel {record.topic} has unknown schema {record.schema_id}")
                channels.add(record.id)
            elif record.channel_id not in channels:
                raise BagError(f"a message has unknown channel {record.channel_id}")
        self._schemas, self._channels = schemas, channels


def _topic_info(schema: Schema, channel: Channel) -> TopicInfo:
    type_hash = channel.metadata.get("topic_type_hash") or message_definition(schema.name)[1]
    return TopicInfo(
        name=channel.topic,
        type=schema.name,
        type_hash=type_hash,
        offered_qos_profiles=load_qos_profiles(channel.metadata.get("offered_qos_profiles", "")),
        serialization_format=channel.message_encoding,
    )


class _Rewriter:
    """Copies valid records into a new MCAP file, started at the first record.

    Each recovered chunk becomes a chunk of its own (smaller ones if it held more than
    DEFAULT_CHUNK_SIZE bytes); records found outside chunks are gathered into chunks of
    up to that size.
    """

    def __init__(self, bag_dir: Path, storage_name: str) -> None:
        handle, name = tempfile.mkstemp(prefix=f".{storage_name}.", suffix=".repair", dir=bag_dir)
        os.close(handle)
        self.path = Path(name)
        self.stream: BinaryIO | None = None
        self.writer: Writer | None = None
        self.schemas: dict[int, tuple[int, Schema]] = {}
        self.channels: dict[int, tuple[int, TopicCount]] = {}
        self.start_ns = 2**63 - 1
        self.end_ns = 0

    def take(self, compression: str | None, records: list[Record]) -> None:
        writer = self.open_writer("zstd" if compression else "none")
        for record in records:
            if isinstance(record, Schema):
                new_id = writer.register_schema(record.name, record.encoding, record.data)
                self.schemas[record.id] = (new_id, record)
            elif isinstance(record, Channel):
                schema_id, schema = self.schemas[record.schema_id]
                new_id = writer.register_channel(
                    record.topic, record.message_encoding, schema_id, record.metadata
                )
                self.channels[record.id] = (new_id, TopicCount(_topic_info(schema, record)))
            else:
                channel_id, count = self.channels[record.channel_id]
                writer.add_message(
                    channel_id, record.log_time, record.data, record.publish_time, record.sequence
                )
                count.message_count += 1
                self.start_ns = min(self.start_ns, record.log_time)
                self.end_ns = max(self.end_ns, record.log_time)
        if compression is not None:
            writer.flush()  # type: ignore[no-untyped-call]  # closes the chunk

    def open_writer(self, compression: str) -> Writer:
        """The writer, started with ``compression`` if this is the first use."""
        if self.writer is None:
            self.stream = self.path.open("wb")
            self.writer = start_mcap(self.stream, compression, DEFAULT_CHUNK_SIZE)
        return self.writer

    @property
    def counts(self) -> list[TopicCount]:
        return [count for _, count in self.channels.values()]

    @property
    def message_count(self) -> int:
        return sum(count.message_count for count in self.counts)

    def finish(self, storage_name: str) -> dict[str, Any]:
        """Close the new MCAP file; its ``metadata.yaml`` content."""
        writer = self.open_writer("none")
        assert self.stream is not None
        information = bag_metadata(storage_name, self.counts, self.start_ns, self.end_ns)
        close_mcap(writer, self.stream, information)
        return information

    def discard(self) -> None:
        if self.stream is not None:
            self.stream.close()
        self.path.unlink(missing_ok=True)


REPAIRED = ("none", "metadata", "rewritten")
"""Actions after which the bag reads; "unrecoverable" (nothing recovered) is a failure."""


@dataclass
class RepairReport:
    """What ``repair_bag`` found and did."""

    bag: Path
    storage_path: Path
    scan: ScanResult
    # "none" (bag and metadata.yaml fine), "metadata" (rebuilt metadata.yaml only),
    # "rewritten" (recovered chunks written anew) or "unrecoverable" (no message recovered;
    # nothing was changed)
    action: str
    damaged_copy: Path | None  # where the damaged MCAP file is kept (action "rewritten")
    metadata_copy: Path | None  # where a replaced metadata.yaml is kept
    message_count: int
    duration_ns: int
    topics: dict[str, int] = field(default_factory=dict)

    @property
    def repaired(self) -> bool:
        """True if the bag can be read now (the command's exit code 0)."""
        return self.action in REPAIRED

    def as_dict(self) -> dict[str, Any]:
        """The report as JSON-ready values."""
        return {
            "bag": str(self.bag),
            "storage_file": str(self.storage_path),
            "action": self.action,
            "repaired": self.repaired,
            "file_bytes": self.scan.file_bytes,
            "valid_bytes": self.scan.valid_bytes,
            "complete_chunks": self.scan.chunks,
            "file_intact": self.scan.summary_intact,
            "damage": self.scan.reason or None,
            "damaged_copy": None if self.damaged_copy is None else str(self.damaged_copy),
            "metadata_copy": None if self.metadata_copy is None else str(self.metadata_copy),
            "message_count": self.message_count,
            "duration_s": self.duration_ns / 1e9,
            "topics": dict(self.topics),
        }

    def describe(self) -> str:
        """A few lines for the command line."""
        scan = self.scan
        lines = [f"bag {self.bag}: {self.storage_path.name}, {scan.file_bytes} bytes"]
        if scan.summary_intact:
            lines.append("  the MCAP file is complete and valid")
        else:
            lines.append(f"  damaged: {scan.reason}")
            lines.append(
                f"  recovered {scan.chunks} complete chunks ({scan.valid_bytes} of "
                f"{scan.file_bytes} bytes valid)"
            )
        lines.append(
            f"  {self.message_count} messages, {self.duration_ns / 1e9:.3f} s, "
            f"{len(self.topics)} topics"
        )
        for topic, count in self.topics.items():
            lines.append(f"    {topic}: {count}")
        if self.action == "none":
            lines.append("  metadata.yaml agrees with the file: nothing to repair")
        elif self.action == "metadata":
            lines.append(f"  rebuilt {METADATA_FILE}")
        elif self.action == "rewritten":
            lines.append(f"  rewrote {self.storage_path.name} and {METADATA_FILE}")
            lines.append(f"  the damaged original is kept as {self.damaged_copy}")
        else:
            lines.append(
                "  no message could be recovered; the bag is left as it was (nothing written)"
            )
        if self.metadata_copy is not None:
            lines.append(f"  the previous {METADATA_FILE} is kept as {self.metadata_copy}")
        return "\n".join(lines)


def find_storage_file(bag_dir: Path) -> Path:
    """The MCAP file of a one-file bag (named in metadata.yaml, else the only ``*.mcap``)."""
    if not bag_dir.is_dir():
        raise BagError(f"{bag_dir} is not a bag directory")
    try:
        names = read_metadata(bag_dir).get("relative_file_paths")
    except BagError:
        names = None
    if not isinstance(names, list):
        names = []  # missing or garbled: fall back to the directory listing
    candidates = [
        bag_dir / name for name in names if isinstance(name, str) and (bag_dir / name).is_file()
    ]
    if not candidates:
        candidates = sorted(path for path in bag_dir.glob("*.mcap") if path.is_file())
    if not candidates:
        raise BagError(f"{bag_dir} holds no .mcap file")
    if len(candidates) > 1:
        raise BagError(f"{bag_dir} holds several storage files; split bags are not supported")
    return candidates[0]


def keep_copy(path: Path, suffix: str = DAMAGED_SUFFIX) -> Path:
    """Hard-link ``path`` to the first free ``<path><suffix>[.k]``; never overwrites a file."""
    for index in range(10_000):
        backup = path.with_name(path.name + suffix + (f".{index}" if index else ""))
        try:
            os.link(path, backup)  # fails if backup exists
        except FileExistsError:
            continue
        except OSError as error:
            raise BagError(f"cannot keep a copy of {path} as {backup}: {error.strerror}") from error
        return backup
    raise BagError(f"{path}: {suffix} copies 1 to 9999 all exist; move some away")


def _metadata_agrees(bag_dir: Path, storage_name: str, topics: dict[str, int]) -> bool:
    """Whether metadata.yaml names the file, reads (rosbags) and has the file's counts."""
    try:
        if read_metadata(bag_dir).get("relative_file_paths") != [storage_name]:
            return False
        with open_bag(bag_dir) as reader:
            listed: dict[str, int] = {}
            for connection in reader.connections:
                listed[connection.topic] = listed.get(connection.topic, 0) + connection.msgcount
            return listed == topics and int(reader.message_count) == sum(topics.values())
    except (BagError, TypeError, ValueError):
        return False


def _replace_metadata(bag_dir: Path, information: dict[str, Any]) -> Path | None:
    """Write metadata.yaml, first keeping any existing one; the copy's path, if any."""
    existing = bag_dir / METADATA_FILE
    kept = keep_copy(existing) if existing.is_file() else None
    write_metadata(bag_dir, information)
    return kept


def _silent_topics(storage: Path, seen: set[str]) -> list[TopicCount]:
    """The topics in the summary of an intact MCAP file that no message of ``seen`` has."""
    summary = mcap_summary(storage)
    if summary is None:
        return []
    return [
        TopicCount(_topic_info(summary.schemas[channel.schema_id], channel))
        for channel in summary.channels.values()
        if channel.topic not in seen and channel.schema_id in summary.schemas
    ]


def _scan(storage: Path, rewriter: _Rewriter) -> ScanResult:
    with storage.open("rb") as stream:
        scanner = McapScanner(stream, storage.stat().st_size)
        for compression, records in scanner.units():
            rewriter.take(compression, records)
    return scanner.result


def repair_bag(bag_dir: Path) -> RepairReport:
    """Recover every complete chunk of a bag's MCAP file and rebuild its ``metadata.yaml``.

    BagError if the directory is not a bag or its file is not MCAP; a report with action
    "unrecoverable" (and nothing changed) if no message can be recovered.
    """
    storage = find_storage_file(bag_dir)
    rewriter = _Rewriter(bag_dir, storage.name)
    try:
        scan = _scan(storage, rewriter)
        counts = rewriter.counts
        if scan.summary_intact:
            counts += _silent_topics(storage, {count.topic.name for count in counts})
        topics = {count.topic.name: count.message_count for count in counts}
        damaged: Path | None = None
        metadata_copy: Path | None = None
        if scan.summary_intact:
            rewriter.discard()
            if _metadata_agrees(bag_dir, storage.name, topics):
                action = "none"
            else:
                action = "metadata"
                information = bag_metadata(storage.name, counts, rewriter.start_ns, rewriter.end_ns)
                metadata_copy = _replace_metadata(bag_dir, information)
        elif rewriter.message_count == 0:
            rewriter.discard()
            action = "unrecoverable"
        else:
            action = "rewritten"
            information = rewriter.finish(storage.name)
            damaged = keep_copy(storage)
            shutil.copymode(storage, rewriter.path)  # not the temporary file's 0600
            rewriter.path.replace(storage)  # atomic; the original lives on as `damaged`
            metadata_copy = _replace_metadata(bag_dir, information)
    except BaseException:
        rewriter.discard()
        raise
    message_count = rewriter.message_count
    return RepairReport(
        bag=bag_dir,
        storage_path=storage,
        scan=scan,
        action=action,
        damaged_copy=damaged,
        metadata_copy=metadata_copy,
        message_count=message_count,
        duration_ns=max(0, rewriter.end_ns - rewriter.start_ns) if message_count else 0,
        topics=topics,
    )
