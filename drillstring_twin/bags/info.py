"""``drillstring-twin bag info``: what a bag holds, checked message by message."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .metadata import BagError
from .reading import REGIME, deserialize, find_connections, iterate, mcap_summary, open_bag
from .repair import find_storage_file


@dataclass
class TopicSummary:
    """One topic of a bag."""

    name: str
    type: str
    message_count: int
    rate_hz: float
    qos: str


@dataclass
class RegimeSpan:
    """A stretch of the bag in one regime (times in s from the bag's start)."""

    regime: str
    start_s: float
    duration_s: float


@dataclass
class BagInfo:
    """Summary of a bag (``verified``: every message was read and every chunk CRC checked)."""

    path: str
    storage_file: str
    size_bytes: int
    chunks: int
    compression: list[str]
    start_ns: int
    duration_s: float
    message_count: int
    verified: bool
    topics: list[TopicSummary] = field(default_factory=list)
    regimes: list[RegimeSpan] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def describe(self) -> str:
        """The text ``bag info`` prints."""
        lines = [
            f"bag:         {self.path}",
            f"storage:     {self.storage_file} ({self.size_bytes / 2**20:.2f} MiB, mcap, "
            f"{self.chunks} chunks, compression {', '.join(self.compression) or 'none'})",
            f"duration:    {self.duration_s:.3f} s",
            f"messages:    {self.message_count}"
            + ("  (all read back, CRCs checked)" if self.verified else ""),
            "topics:",
        ]
        width = max((len(t.name) for t in self.topics), default=0)
        type_width = max((len(t.type) for t in self.topics), default=0)
        for topic in self.topics:
            lines.append(
                f"  {topic.name:<{width}}  {topic.type:<{type_width}}  {topic.message_count:>8}"
                f"  {topic.rate_hz:>9.2f} Hz  {topic.qos}"
            )
        if self.regimes:
            lines.append("regimes:")
            for span in self.regimes:
                lines.append(
                    f"  {span.regime:<18} from {span.start_s:9.3f} s for {span.duration_s:9.3f} s"
                )
        else:
            lines.append("regimes:     none recorded (no regime topic or no messages on it)")
        return "\n".join(lines)


def _qos_text(connection: Any) -> str:
    profiles = getattr(connection.ext, "offered_qos_profiles", []) or []
    texts = sorted(
        {f"{q.reliability.name.lower()}/{q.durability.name.lower()}" for q in profiles}
    )
    return ", ".join(texts) or "qos unknown"


def _chunk_summary(storage: Path) -> tuple[int, list[str]]:
    summary = mcap_summary(storage)
    if summary is None:
        return 0, []
    names = {index.compression or "none" for index in summary.chunk_indexes}
    return len(summary.chunk_indexes), sorted(names)


def bag_info(path: Path, verify: bool = True) -> BagInfo:
    """Topics, counts, duration and the regimes seen; ``verify`` reads every message."""
    with open_bag(path) as reader:
        regime_connections = {c.id for c in find_connections(reader, REGIME)}
        counts: Counter[int] = Counter()
        changes: list[tuple[int, str]] = []
        selected = None if verify else [c for c in reader.connections if c.id in regime_connections]
        for connection, log_ns, raw in iterate(reader, path, selected):
            counts[connection.id] += 1
            if connection.id in regime_connections:
                value = str(deserialize(reader, path, connection, raw).data)
                if not changes or changes[-1][1] != value:
                    changes.append((log_ns, value))
        if verify:
            for connection in reader.connections:
                if counts[connection.id] != connection.msgcount:
                    raise BagError(
                        f"{path}: {connection.topic} holds {counts[connection.id]} messages but "
                        f"the bag's index says {connection.msgcount}; run "
                        f"`drillstring-twin bag repair {path}`"
                    )
        message_count = int(reader.message_count)
        # without messages rosbags reports an empty time range (start after end)
        start_ns, end_ns = (
            (int(reader.start_time), int(reader.end_time)) if message_count else (0, 0)
        )
        duration_s = max(0.0, (end_ns - start_ns) / 1e9)
        topics = [
            TopicSummary(
                name=c.topic,
                type=c.msgtype,
                message_count=int(c.msgcount),
                rate_hz=(c.msgcount - 1) / duration_s if duration_s > 0 and c.msgcount > 1 else 0.0,
                qos=_qos_text(c),
            )
            for c in sorted(reader.connections, key=lambda c: c.topic)
        ]
    storage = find_storage_file(path) if path.is_dir() else path
    chunks, compression = _chunk_summary(storage)
    ends = [t for t, _ in changes[1:]] + [end_ns] if changes else []
    regimes = [
        RegimeSpan(value, (t - start_ns) / 1e9, (stop - t) / 1e9)
        for (t, value), stop in zip(changes, ends, strict=True)
    ]
    return BagInfo(
        path=str(path),
        storage_file=storage.name,
        size_bytes=storage.stat().st_size,
        chunks=chunks,
        compression=compression,
        start_ns=start_ns,
        duration_s=duration_s,
        message_count=message_count,
        verified=verify,
        topics=topics,
        regimes=regimes,
    )
