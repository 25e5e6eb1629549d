"""What the live view shows in Foxglove: its channels, their JSON schemas, their payloads.

Every channel but the map is JSON with a JSON schema, so that Foxglove's panels (Plot,
State Transitions, Indicator, Raw Messages) know the fields; the map is a
``foxglove.CompressedImage`` (PNG). The payloads are built from plain values (no rclpy
here), in SI units as the twin publishes them, plus rpm beside every speed
(:data:`~drillstring_twin.model.parameters.RPM_PER_RAD_S`). Numbers that are not known
(NaN in the twin's messages and keys) are JSON ``null``: NaN is not JSON.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from drillstring_twin.model.parameters import RPM_PER_RAD_S

Payload = dict[str, Any]

SPEED_CHANNEL = "/drillstring/speed"
TORQUE_CHANNEL = "/drillstring/torque"
COMMANDS_CHANNEL = "/drillstring/commands"
REGIME_CHANNEL = "/drillstring/regime"
ADVISORY_CHANNEL = "/drillstring/advisory"
PREDICTION_CHANNEL = "/drillstring/prediction"
MAP_CHANNEL = "/drillstring/region_map"
STATUS_CHANNEL = "/drillstring/live_view"
MAP_FRAME = "region_map"
"""The ``frame_id`` of the map image."""

LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")
"""diagnostic_msgs/DiagnosticStatus levels 0-3 by name."""

_NUMBER = {"type": ["number", "null"]}
_TEXT = {"type": "string"}
_NUMBERS = {"type": "array", "items": _NUMBER}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}


@dataclass(frozen=True)
class ChannelSpec:
    """A JSON channel: its topic, schema name and schema."""

    topic: str
    schema_name: str
    description: str
    properties: Mapping[str, Any]

    def schema(self) -> bytes:
        """The JSON schema (every property listed, the time stamp first)."""
        document = {
            "title": self.schema_name,
            "description": self.description,
            "type": "object",
            "properties": {"timestamp": _TIME, **self.properties},
        }
        return json.dumps(document).encode()


def _speeds() -> dict[str, Any]:
    named = {}
    for disk in ("table", "collar", "bit"):
        named[f"{disk}_rad_s"] = _NUMBER
        named[f"{disk}_rpm"] = _NUMBER
    return {**named, "pipe_rad_s": _NUMBERS, "pipe_rpm": _NUMBERS}


JSON_CHANNELS = (
    ChannelSpec(
        SPEED_CHANNEL, "drillstring_twin.DiskSpeeds",
        "angular speeds of the rotary table, each pipe, the collar and the bit "
        "(joint_states), rad/s and rpm",
        _speeds(),
    ),
    ChannelSpec(
        TORQUE_CHANNEL, "drillstring_twin.Torques",
        "surface torque (the rotary table's effort: the command, or the top drive's motor "
        "torque) and torque on bit from joint_states, N m; the WOB of the latest bit_torque",
        {"surface_torque_nm": _NUMBER, "torque_on_bit_nm": _NUMBER, "wob_n": _NUMBER,
         "wob_kn": _NUMBER},
    ),
    ChannelSpec(
        COMMANDS_CHANNEL, "drillstring_twin.Commands",
        "the driller's commands in force: WOB, surface torque (torque mode) or speed "
        "setpoint (speed mode)",
        {"drive_mode": _TEXT, "wob_n": _NUMBER, "wob_kn": _NUMBER,
         "surface_torque_nm": _NUMBER, "speed_setpoint_rad_s": _NUMBER,
         "speed_setpoint_rpm": _NUMBER, "source": _TEXT},
    ),
    ChannelSpec(
        REGIME_CHANNEL, "drillstring_twin.Regime",
        "the twin's regime (constant_rotation, stick_slip, bit_sticking, transient)",
        {"regime": _TEXT},
    ),
    ChannelSpec(
        ADVISORY_CHANNEL, "drillstring_twin.Advisory",
        "the multistability advisor's advisory: level, region, margins, recommendation, "
        "maneuver; every key as text in values and, where numeric, in numbers",
        {"level": _TEXT, "level_value": {"type": "integer"}, "message": _TEXT,
         "region": _TEXT, "coexisting_attractors": _TEXT, "recommendation": _TEXT,
         "maneuver": _TEXT,
         "values": {"type": "object", "additionalProperties": _TEXT},
         "numbers": {"type": "object", "additionalProperties": _NUMBER}},
    ),
    ChannelSpec(
        PREDICTION_CHANNEL, "drillstring_twin.Prediction",
        "the advisor's look-ahead: the predicted attractor, the probabilities of each fate "
        "and the time to settle",
        {"predicted_attractor": _TEXT, "message": _TEXT,
         "values": {"type": "object", "additionalProperties": _TEXT},
         "numbers": {"type": "object", "additionalProperties": _NUMBER}},
    ),
    ChannelSpec(
        STATUS_CHANNEL, "drillstring_twin.LiveViewStatus",
        "the live view itself: what the map shows, or why it shows nothing",
        {"map": _TEXT, "n_pipes": {"type": ["integer", "null"]}, "drive_mode": _TEXT,
         "samples_forwarded": {"type": "integer"}},
    ),
)


def finite_or_none(value: float) -> float | None:
    """``value``, or None when it is not finite (JSON has no NaN)."""
    return value if math.isfinite(value) else None


def timestamp(time_ns: int) -> dict[str, int]:
    """A Foxglove time from nanoseconds."""
    return {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}


def rpm(speed_rad_s: float) -> float | None:
    """rad/s -> rpm (None when not finite)."""
    return finite_or_none(speed_rad_s * RPM_PER_RAD_S)


def speed_payload(time_ns: int, velocities: Sequence[float]) -> Payload:
    """Disk speeds, ordered as ``joint_states`` names them (table, pipes, collar, bit)."""
    speeds = [float(v) for v in velocities]
    table, pipes, collar, bit = speeds[0], speeds[1:-2], speeds[-2], speeds[-1]
    payload: Payload = {"timestamp": timestamp(time_ns)}
    for disk, value in (("table", table), ("collar", collar), ("bit", bit)):
        payload[f"{disk}_rad_s"] = finite_or_none(value)
        payload[f"{disk}_rpm"] = rpm(value)
    payload["pipe_rad_s"] = [finite_or_none(v) for v in pipes]
    payload["pipe_rpm"] = [rpm(v) for v in pipes]
    return payload


def torque_payload(time_ns: int, efforts: Sequence[float], wob_n: float) -> Payload:
    """Surface torque and torque on bit (``joint_states`` efforts of the table and the bit)
    and the WOB."""
    return {
        "timestamp": timestamp(time_ns),
        "surface_torque_nm": finite_or_none(float(efforts[0])),
        "torque_on_bit_nm": finite_or_none(float(efforts[-1])),
        "wob_n": finite_or_none(wob_n),
        "wob_kn": finite_or_none(wob_n / 1e3),
    }


@dataclass(frozen=True)
class Commands:
    """The commands in force as the live view knows them (NaN: not known yet)."""

    drive_mode: str = "torque"
    wob_n: float = math.nan
    surface_torque_nm: float = math.nan
    speed_setpoint_rad_s: float = math.nan
    source: str = "none yet"

    @property
    def drive_value(self) -> float:
        """The drive command of the map's plane: torque (N m) or setpoint (rad/s)."""
        if self.drive_mode == "speed":
            return self.speed_setpoint_rad_s
        return self.surface_torque_nm

    @property
    def point(self) -> tuple[float, float] | None:
        """The operating point ``(wob_n, drive value)``, None while either is unknown."""
        point = (self.wob_n, self.drive_value)
        return point if all(math.isfinite(v) for v in point) else None


def commands_payload(time_ns: int, commands: Commands) -> Payload:
    """The commands in force."""
    return {
        "timestamp": timestamp(time_ns),
        "drive_mode": commands.drive_mode,
        "wob_n": finite_or_none(commands.wob_n),
        "wob_kn": finite_or_none(commands.wob_n / 1e3),
        "surface_torque_nm": finite_or_none(commands.surface_torque_nm),
        "speed_setpoint_rad_s": finite_or_none(commands.speed_setpoint_rad_s),
        "speed_setpoint_rpm": rpm(commands.speed_setpoint_rad_s),
        "source": commands.source,
    }


def regime_payload(time_ns: int, regime: str) -> Payload:
    """The regime as the twin names it."""
    return {"timestamp": timestamp(time_ns), "regime": regime}


def parse_number(text: str) -> float | None:
    """A key's value as a finite number, or None (text, ``nan``, ``inf``)."""
    try:
        return finite_or_none(float(text))
    except ValueError:
        return None


def _keyed(values: Mapping[str, str]) -> Payload:
    """Every key as text, and as a number (None for NaN) where its text is one."""
    numbers: dict[str, float | None] = {}
    for key, text in values.items():
        try:
            numbers[key] = finite_or_none(float(text))
        except ValueError:
            continue
    return {"values": dict(values), "numbers": numbers}


def level_name(level: int) -> str:
    """OK/WARN/ERROR/STALE, or the number for another level."""
    return LEVEL_NAMES[level] if 0 <= level < len(LEVEL_NAMES) else str(level)


def advisory_payload(time_ns: int, level: int, message: str, values: Mapping[str, str]) -> Payload:
    """The advisory status: level, message and every key (text, and number where it is one)."""
    return {
        "timestamp": timestamp(time_ns),
        "level": level_name(level),
        "level_value": level,
        "message": message,
        "region": values.get("region", "unknown"),
        "coexisting_attractors": values.get("coexisting_attractors", ""),
        "recommendation": values.get("recommendation", "none"),
        "maneuver": values.get("maneuver", "none"),
        **_keyed(values),
    }


def prediction_payload(time_ns: int, message: str, values: Mapping[str, str]) -> Payload:
    """The look-ahead's prediction status."""
    return {
        "timestamp": timestamp(time_ns),
        "predicted_attractor": values.get("predicted_attractor", "unknown"),
        "message": message,
        **_keyed(values),
    }


def recommended_point(drive_mode: str, values: Mapping[str, str]) -> tuple[float, float] | None:
    """The advisory's recommended ``(wob_n, drive value)``, None without a recommendation."""
    drive_key = ("recommended_surface_speed_rad_s" if drive_mode == "speed"
                 else "recommended_surface_torque_nm")
    wob, drive = parse_number(values.get("recommended_wob_n", "nan")), parse_number(
        values.get(drive_key, "nan"))
    if wob is None or drive is None:
        return None
    return wob, drive


def status_payload(time_ns: int, map_status: str, n_pipes: int | None, drive_mode: str,
                   forwarded: int) -> Payload:
    """What the live view is showing."""
    return {
        "timestamp": timestamp(time_ns),
        "map": map_status,
        "n_pipes": n_pipes,
        "drive_mode": drive_mode,
        "samples_forwarded": forwarded,
    }
