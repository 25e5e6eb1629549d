"""Reading the twin's bags back with rosbags, with errors that say what to do.

Topics are found by their relative name (``joint_states``) so that a run recorded in a
namespace (``/rig1/joint_states``) is read the same way; ``namespace`` picks one when a bag
holds several.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .metadata import METADATA_FILE, BagError, read_metadata
from .writer import jazzy_typestore

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

JOINT_STATES = "joint_states"
BIT_TORQUE = "bit_torque"
REGIME = "regime"
SURFACE_TORQUE_COMMAND = "cmd/surface_torque"
SURFACE_SPEED_COMMAND = "cmd/surface_speed"
WOB_COMMAND = "cmd/wob"
DIAGNOSTICS = "/diagnostics"
ADVISORY = "advisory"
RECOMMENDED_SURFACE_TORQUE = "advisor/recommended_surface_torque"
RECOMMENDED_SURFACE_SPEED = "advisor/recommended_surface_speed"
RECOMMENDED_WOB = "advisor/recommended_wob"
TOPIC_TYPES = {
    JOINT_STATES: "sensor_msgs/msg/JointState",
    BIT_TORQUE: "geometry_msgs/msg/WrenchStamped",
    REGIME: "std_msgs/msg/String",
    SURFACE_TORQUE_COMMAND: "std_msgs/msg/Float64",
    SURFACE_SPEED_COMMAND: "std_msgs/msg/Float64",
    WOB_COMMAND: "std_msgs/msg/Float64",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    ADVISORY: "diagnostic_msgs/msg/DiagnosticArray",
    RECOMMENDED_SURFACE_TORQUE: "std_msgs/msg/Float64",
    RECOMMENDED_SURFACE_SPEED: "std_msgs/msg/Float64",
    RECOMMENDED_WOB: "std_msgs/msg/Float64",
}
"""The message type the bag tools expect on each topic of the twin."""


def _damaged(path: Path, error: BaseException) -> BagError:
    return BagError(
        f"{path}: cannot read the bag: {error}. The file is truncated or corrupt; if the "
        f"recorder was killed, `drillstring-twin bag repair {path}` recovers every complete "
        "chunk"
    )


@contextmanager
def open_bag(path: Path) -> Iterator[Any]:
    """An open rosbags ``AnyReader`` on a bag directory; BagError if it cannot be read."""
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise BagError(f"{path} does not exist")
    if path.is_dir() and not (path / METADATA_FILE).is_file():
        raise BagError(
            f"{path} has no {METADATA_FILE}: the recording did not end cleanly (was the "
            f"recorder killed?). `drillstring-twin bag repair {path}` recovers it"
        )
    if path.is_dir():
        try:
            read_metadata(path)
        except BagError as error:
            raise BagError(
                f"{error}; `drillstring-twin bag repair {path}` rebuilds it from the MCAP file"
            ) from error
    try:
        reader = AnyReader([path], default_typestore=jazzy_typestore())
        reader.open()
    except Exception as error:  # rosbags raises several types for damaged files
        raise _damaged(path, error) from error
    try:
        yield reader
    finally:
        reader.close()


def mcap_summary(storage: Path) -> Any:
    """The summary section of an MCAP file (``mcap`` reader; None if the file has none)."""
    from mcap.reader import make_reader

    try:
        with storage.open("rb") as stream:
            return make_reader(stream).get_summary()
    except Exception as error:  # the mcap reader raises several types for damaged files
        raise BagError(f"{storage}: the MCAP summary cannot be read: {error}") from error


def iterate(reader: Any, path: Path, connections: list[Any] | None = None) -> Iterator[Any]:
    """``reader.messages`` (of ``connections``, default all) with damage reported as BagError."""
    if connections is not None and not connections:
        return
    messages = reader.messages(connections=connections or ())
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        except Exception as error:  # rosbags raises several types for damaged chunks
            raise _damaged(path, error) from error
        yield item


def deserialize(reader: Any, path: Path, connection: Any, raw: bytes) -> Any:
    """One message of ``connection``, with undecodable bytes reported as BagError."""
    try:
        return reader.deserialize(raw, connection.msgtype)
    except Exception as error:  # rosbags raises several types for malformed messages
        raise BagError(
            f"{path}: a message on {connection.topic} cannot be decoded as "
            f"{connection.msgtype} ({type(error).__name__}: {error}); the bag is corrupt"
        ) from error


def find_connections(reader: Any, name: str, namespace: str | None = None) -> list[Any]:
    """The connections of topic ``name`` (relative, or absolute when it starts with '/').

    BagError if they do not carry the type of :data:`TOPIC_TYPES` (for the twin's topics).
    """
    if name.startswith("/"):
        wanted = {name}
    elif namespace is not None:
        wanted = {f"{namespace.rstrip('/')}/{name}"}
    else:
        wanted = {c.topic for c in reader.connections if c.topic.endswith(f"/{name}")}
    if len(wanted) > 1:
        raise BagError(
            f"the bag holds several {name} topics ({', '.join(sorted(wanted))}); "
            "choose one with --namespace"
        )
    found = [c for c in reader.connections if c.topic in wanted]
    expected = TOPIC_TYPES.get(name)
    for connection in found:
        if expected is not None and connection.msgtype != expected:
            raise BagError(
                f"{connection.topic} carries {connection.msgtype}, not {expected}; "
                "the bag tools read the twin's topics only"
            )
    return found


def _stamp_seconds(message: Any) -> float:
    return float(message.header.stamp.sec) + 1e-9 * float(message.header.stamp.nanosec)


@dataclass
class JointSeries:
    """``sensor_msgs/JointState`` samples: log time, header stamp and per-joint values."""

    log_ns: IntArray
    stamp_s: FloatArray
    names: list[str]
    position: FloatArray  # (T, joints)
    velocity: FloatArray
    effort: FloatArray

    def tail(self, start: int) -> JointSeries:
        """The samples from index ``start`` on."""
        return JointSeries(
            self.log_ns[start:],
            self.stamp_s[start:],
            self.names,
            self.position[start:],
            self.velocity[start:],
            self.effort[start:],
        )

    def column(self, joint: str) -> int:
        if joint not in self.names:
            raise BagError(f"joint_states has no joint {joint!r} (joints: {', '.join(self.names)})")
        return self.names.index(joint)


@dataclass
class WrenchSeries:
    """``geometry_msgs/WrenchStamped`` samples of ``bit_torque``."""

    log_ns: IntArray
    stamp_s: FloatArray
    torque_z: FloatArray  # N m
    force_z: FloatArray  # N (the WOB)


@dataclass
class ScalarSeries:
    """``std_msgs/Float64`` samples (a command) at their log times."""

    log_ns: IntArray
    value: FloatArray


def read_joint_states(reader: Any, path: Path, namespace: str | None = None) -> JointSeries:
    """Every joint_states message; the joint names must stay the same throughout."""
    connections = find_connections(reader, JOINT_STATES, namespace)
    if not connections:
        raise BagError(f"{path} has no {JOINT_STATES} topic")
    log, stamps, rows = [], [], []
    names: list[str] | None = None
    for connection, log_ns, raw in iterate(reader, path, connections):
        message = deserialize(reader, path, connection, raw)
        if names is None:
            names = list(message.name)
        elif list(message.name) != names:
            raise BagError(
                f"the joints of {connection.topic} change during the bag (a pipe was added or "
                "removed); this is not supported by the bag tools yet"
            )
        if not len(message.position) == len(message.velocity) == len(message.effort) == len(
            names
        ):
            raise BagError(
                f"{path}: a {connection.topic} message has {len(names)} names but "
                f"{len(message.position)} positions, {len(message.velocity)} velocities and "
                f"{len(message.effort)} efforts; the bag tools need one of each per joint"
            )
        log.append(log_ns)
        stamps.append(_stamp_seconds(message))
        rows.append((message.position, message.velocity, message.effort))
    if names is None:
        raise BagError(f"{path}: {JOINT_STATES} has no messages")
    return JointSeries(
        log_ns=np.asarray(log, dtype=np.int64),
        stamp_s=np.asarray(stamps, dtype=float),
        names=names,
        position=np.asarray([row[0] for row in rows], dtype=float),
        velocity=np.asarray([row[1] for row in rows], dtype=float),
        effort=np.asarray([row[2] for row in rows], dtype=float),
    )


def read_bit_torque(reader: Any, path: Path, namespace: str | None = None) -> WrenchSeries:
    """Every bit_torque message."""
    connections = find_connections(reader, BIT_TORQUE, namespace)
    if not connections:
        raise BagError(f"{path} has no {BIT_TORQUE} topic")
    log, stamps, torque, force = [], [], [], []
    for connection, log_ns, raw in iterate(reader, path, connections):
        message = deserialize(reader, path, connection, raw)
        log.append(log_ns)
        stamps.append(_stamp_seconds(message))
        torque.append(message.wrench.torque.z)
        force.append(message.wrench.force.z)
    return WrenchSeries(
        log_ns=np.asarray(log, dtype=np.int64),
        stamp_s=np.asarray(stamps, dtype=float),
        torque_z=np.asarray(torque, dtype=float),
        force_z=np.asarray(force, dtype=float),
    )


def read_scalar(reader: Any, path: Path, name: str, namespace: str | None = None) -> ScalarSeries:
    """Every ``std_msgs/Float64`` message of topic ``name`` (empty if the topic is absent)."""
    return read_scalars(reader, path, [name], namespace)[name]


def read_scalars(
    reader: Any, path: Path, names: list[str], namespace: str | None = None
) -> dict[str, ScalarSeries]:
    """:func:`read_scalar` of each of ``names``, in one pass through the bag."""
    topics = {c.topic: name for name in names for c in find_connections(reader, name, namespace)}
    found: dict[str, tuple[list[int], list[float]]] = {name: ([], []) for name in names}
    connections = [c for c in reader.connections if c.topic in topics]
    for connection, log_ns, raw in iterate(reader, path, connections):
        log, values = found[topics[connection.topic]]
        log.append(log_ns)
        values.append(deserialize(reader, path, connection, raw).data)
    return {
        name: ScalarSeries(np.asarray(log, dtype=np.int64), np.asarray(values, dtype=float))
        for name, (log, values) in found.items()
    }


def read_regimes(reader: Any, path: Path, namespace: str | None = None) -> list[tuple[int, str]]:
    """Regime changes ``(log time, regime)``: repeated values (the 1 Hz refresh) dropped."""
    changes: list[tuple[int, str]] = []
    connections = find_connections(reader, REGIME, namespace)
    for connection, log_ns, raw in iterate(reader, path, connections):
        value = str(deserialize(reader, path, connection, raw).data)
        if not changes or changes[-1][1] != value:
            changes.append((log_ns, value))
    return changes


def read_diagnostic_values(reader: Any, path: Path, keys: set[str]) -> dict[str, str]:
    """The last value of each of ``keys`` found in any status of ``/diagnostics``."""
    found: dict[str, str] = {}
    for connection, _, raw in iterate(reader, path, find_connections(reader, DIAGNOSTICS)):
        for status in deserialize(reader, path, connection, raw).status:
            for item in status.values:
                if item.key in keys:
                    found[item.key] = item.value
    return found


def read_diagnostic_statuses(
    reader: Any, path: Path, name_suffixes: list[str]
) -> dict[str, list[tuple[int, dict[str, str]]]]:
    """For each of ``name_suffixes``, ``(log time, key -> value)`` of every ``/diagnostics``
    status whose name ends with it."""
    found: dict[str, list[tuple[int, dict[str, str]]]] = {suffix: [] for suffix in name_suffixes}
    for connection, log_ns, raw in iterate(reader, path, find_connections(reader, DIAGNOSTICS)):
        for status in deserialize(reader, path, connection, raw).status:
            for suffix in name_suffixes:
                if str(status.name).endswith(suffix):
                    found[suffix].append((log_ns, {item.key: item.value for item in status.values}))
    return found


ADVISORY_LEVELS = ("OK", "WARN", "ERROR", "STALE")
"""``diagnostic_msgs/DiagnosticStatus`` levels 0 ... 3 by name."""

ADVISORY_STATUS_SUFFIX = ": advisory"


@dataclass(frozen=True)
class Advisory:
    """One ``advisory`` message of the multistability advisor."""

    log_ns: int
    level: str  # one of ADVISORY_LEVELS
    region: str  # "unknown" when the advisory has none
    message: str
    recommendation: str  # "hold", "raise_torque", ...; "none" when there is none


def _level_name(level: int | bytes) -> str | None:
    value = int.from_bytes(level, "little") if isinstance(level, bytes) else int(level)
    return ADVISORY_LEVELS[value] if 0 <= value < len(ADVISORY_LEVELS) else None


def read_advisories(reader: Any, path: Path, namespace: str | None = None) -> list[Advisory]:
    """Every ``advisory`` message (empty if the topic is absent); BagError unless each holds
    one ``...: advisory`` status with a level of :data:`ADVISORY_LEVELS`."""
    advisories = []
    for connection, log_ns, raw in iterate(
        reader, path, find_connections(reader, ADVISORY, namespace)
    ):
        statuses = [
            status
            for status in deserialize(reader, path, connection, raw).status
            if str(status.name).endswith(ADVISORY_STATUS_SUFFIX)
        ]
        if len(statuses) != 1:
            raise BagError(
                f"{path}: a {connection.topic} message holds {len(statuses)} "
                f"'...{ADVISORY_STATUS_SUFFIX}' statuses, not one; it is not the advisor's"
            )
        status = statuses[0]
        level = _level_name(status.level)
        if level is None:
            raise BagError(
                f"{path}: a {connection.topic} message has level {status.level!r}, not one "
                f"of {'/'.join(ADVISORY_LEVELS)} (0-3)"
            )
        values = {item.key: item.value for item in status.values}
        advisories.append(
            Advisory(
                log_ns=log_ns,
                level=level,
                region=str(values.get("region", "unknown")),
                message=str(status.message),
                recommendation=str(values.get("recommendation", "none")),
            )
        )
    return advisories
