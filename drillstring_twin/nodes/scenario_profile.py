"""Scenario profiles: the files that say what the scenario node plays (no ROS here).

A profile (``config/scenarios/*.yaml``) gives, as piecewise-linear functions of simulated
time in SI units (a breakpoint time given twice is a step):

- the weight on bit ``wob_n`` and ONE drive command: the surface torque
  ``surface_torque_nm`` (N m, the simulator's torque mode) or the surface speed setpoint
  ``surface_speed_rad_s`` (rad/s, the simulator's speed mode);
- optionally ``parameters``: timed live changes of the simulator's parameters, e.g. a
  switch of the top drive's controller, each ``{time_s: T, set: {name: value, ...}}``,
  in increasing time before the end of the profile;
- optionally ``simulator``: the simulator parameters the scenario is meant for (the main
  job starts the simulator with them; the scenario node compares them with the running
  simulator and warns about differences).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..resources import config_file

SimulatorValue = bool | int | float | str
"""A simulator parameter value a profile may give (a ROS parameter's scalar types)."""

PROFILE_KEYS = ("name", "description", "simulator", "commands", "parameters", "duration_s")
"""The keys of a profile file (``commands`` is required)."""

DRIVE_COMMANDS = {"surface_torque_nm": "torque", "surface_speed_rad_s": "speed"}
"""The drive command a profile may give (exactly one) -> the simulator's drive mode."""

CHANGE_KEYS = ("time_s", "set")
"""The keys of one entry of a profile's ``parameters`` list."""


class ProfileError(ValueError):
    """A scenario profile is missing, unreadable, damaged or inconsistent.

    The one error the profile reader raises (:meth:`ScenarioProfile.load`,
    :meth:`ScenarioProfile.from_mapping`, :meth:`Breakpoints.parse`,
    :func:`resolve_profile`). ``path`` is the file (None for data not read from a file),
    ``field`` the offending entry, e.g. ``commands.wob_n[2].time`` (None when the file as
    a whole is bad: unreadable, not YAML, not a mapping), ``reason`` what is wrong; the
    message is ``path: field: reason``.
    """

    def __init__(self, reason: str, field: str | None = None, path: Path | None = None):
        self.reason = reason
        self.field = field
        self.path = path
        super().__init__(": ".join(str(p) for p in (path, field, reason) if p is not None))

    def in_file(self, path: Path) -> ProfileError:
        """The same error, attributed to the file ``path``."""
        return ProfileError(self.reason, self.field, path)


def _real(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f"must be a number, got {value!r}", field)
    try:
        real = float(value)
    except OverflowError:
        raise ProfileError(f"must be finite, got {value!r}", field) from None
    if not math.isfinite(real):
        raise ProfileError(f"must be finite, got {real}", field)
    return real


def _simulator_values(field: str, raw: Any) -> dict[str, SimulatorValue]:
    """A mapping of parameter names to finite scalars (``field`` names it in errors)."""
    if not isinstance(raw, Mapping):
        raise ProfileError("must map parameter names to scalar values", field)
    values: dict[str, SimulatorValue] = {}
    for key, value in raw.items():
        where = f"{field}.{key}"
        if not isinstance(key, str) or not key:
            raise ProfileError(f"parameter names must be text, got {key!r}", field)
        if not isinstance(value, (bool, int, float, str)):
            raise ProfileError(f"must map parameter names to scalar values, got {value!r}", where)
        if isinstance(value, float) and not math.isfinite(value):
            raise ProfileError(f"must be finite, got {value}", where)
        values[key] = value
    return values


@dataclass(frozen=True)
class Breakpoints:
    """A piecewise-linear function of time; a time given twice is a step at that time."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    @classmethod
    def parse(cls, name: str, raw: Any) -> Breakpoints:
        """Read ``[[time, value], ...]``: times from 0, non-decreasing, each at most twice.
        ``name`` is the field (e.g. ``commands.wob_n``) that errors name."""
        if not isinstance(raw, list) or not raw:
            raise ProfileError("must be a non-empty list of [time_s, value] pairs", name)
        times, values = [], []
        for index, pair in enumerate(raw):
            if not isinstance(pair, list) or len(pair) != 2:
                raise ProfileError(
                    f"must be a [time_s, value] pair, got {pair!r}", f"{name}[{index}]"
                )
            times.append(_real(f"{name}[{index}].time", pair[0]))
            values.append(_real(f"{name}[{index}].value", pair[1]))
        if times[0] != 0.0:
            raise ProfileError(f"must start at time 0, not {times[0]:g}", f"{name}[0].time")
        for index in range(1, len(times)):
            where = f"{name}[{index}].time"
            if times[index] < times[index - 1]:
                raise ProfileError("times must not decrease", where)
            if index >= 2 and times[index] == times[index - 2]:
                raise ProfileError(f"time {times[index]:g} appears more than twice", where)
        return cls(tuple(times), tuple(values))

    def value_at(self, t: float) -> float:
        """The value at time ``t`` (held before the first and after the last breakpoint)."""
        index = int(np.searchsorted(self.times, t, side="right"))
        if index == 0:
            return self.values[0]
        if index == len(self.times):
            return self.values[-1]
        t0, t1 = self.times[index - 1], self.times[index]
        v0, v1 = self.values[index - 1], self.values[index]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)

    def refuse_negative(self, name: str) -> None:
        """ProfileError naming the first smallest value if any value is negative."""
        if min(self.values) < 0.0:
            index = min(range(len(self.values)), key=lambda k: self.values[k])
            raise ProfileError("must not be negative", f"{name}[{index}].value")


@dataclass(frozen=True)
class ParameterChange:
    """Simulator parameters to set live at profile time ``time_s`` (simulated seconds)."""

    time_s: float
    values: dict[str, SimulatorValue]


def parse_parameter_changes(raw: Any, duration_s: float) -> tuple[ParameterChange, ...]:
    """Read a profile's ``parameters`` list: ``{time_s, set}`` entries, times in
    ``[0, duration_s)`` and strictly increasing (merge changes at one time into one set)."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ProfileError("must be a list of {time_s: T, set: {name: value}} entries",
                           "parameters")
    changes: list[ParameterChange] = []
    for index, entry in enumerate(raw):
        where = f"parameters[{index}]"
        if not isinstance(entry, Mapping) or set(map(str, entry)) != set(CHANGE_KEYS):
            raise ProfileError(f"must be a mapping of exactly time_s and set, got {entry!r}",
                               where)
        time_s = _real(f"{where}.time_s", entry["time_s"])
        if not 0.0 <= time_s < duration_s:
            raise ProfileError(
                f"{time_s:g} must be >= 0 and before the end of the profile ({duration_s:g})",
                f"{where}.time_s",
            )
        if changes and time_s <= changes[-1].time_s:
            raise ProfileError(
                f"{time_s:g} must be later than the entry before ({changes[-1].time_s:g}); "
                "give changes at the same time in one set",
                f"{where}.time_s",
            )
        values = _simulator_values(f"{where}.set", entry["set"])
        if not values:
            raise ProfileError("must set at least one parameter", f"{where}.set")
        changes.append(ParameterChange(time_s, values))
    return tuple(changes)


def _drive_command(commands: Any) -> tuple[str, Mapping[str, Any]]:
    """The one drive command key of a profile's ``commands`` and the commands
    (ProfileError otherwise)."""
    expected = "must give wob_n and either surface_torque_nm or surface_speed_rad_s"
    if not isinstance(commands, Mapping):
        raise ProfileError(expected, "commands")
    keys = set(map(str, commands))
    drives = sorted(keys & set(DRIVE_COMMANDS))
    if len(drives) > 1:
        raise ProfileError(
            "gives both surface_torque_nm and surface_speed_rad_s; a profile drives the top "
            "in one mode: give one of them", "commands"
        )
    unknown = keys - set(DRIVE_COMMANDS) - {"wob_n"}
    if unknown:
        raise ProfileError(f"unknown commands {', '.join(sorted(unknown))}; {expected}",
                           "commands")
    if not drives or "wob_n" not in keys:
        raise ProfileError(expected, "commands")
    return drives[0], commands


@dataclass(frozen=True)
class ScenarioProfile:
    """A scenario: command profiles, its duration, timed simulator parameter changes and
    the simulator parameters it is meant for."""

    name: str
    description: str
    duration_s: float
    drive_command: str
    """``surface_torque_nm`` or ``surface_speed_rad_s`` (a key of :data:`DRIVE_COMMANDS`)."""
    drive: Breakpoints
    """The drive command: surface torque (N m) or surface speed setpoint (rad/s)."""
    wob_n: Breakpoints
    simulator: dict[str, SimulatorValue] = field(default_factory=dict)
    parameter_changes: tuple[ParameterChange, ...] = ()

    @property
    def drive_mode(self) -> str:
        """The simulator's drive mode the profile commands: ``torque`` or ``speed``."""
        return DRIVE_COMMANDS[self.drive_command]

    @classmethod
    def from_mapping(cls, data: Any, default_name: str = "scenario") -> ScenarioProfile:
        """Validate the content of a profile file (ProfileError names the field)."""
        if not isinstance(data, Mapping):
            raise ProfileError(
                f"a profile must be a mapping (name, commands, duration_s), got "
                f"{type(data).__name__}"
            )
        unknown = set(map(str, data)) - set(PROFILE_KEYS)
        if unknown:
            raise ProfileError(f"unknown profile keys: {', '.join(sorted(unknown))}")
        drive_command, commands = _drive_command(data.get("commands"))
        drive = Breakpoints.parse(f"commands.{drive_command}", commands[drive_command])
        if drive_command == "surface_speed_rad_s":
            drive.refuse_negative(f"commands.{drive_command}")
        wob = Breakpoints.parse("commands.wob_n", commands["wob_n"])
        wob.refuse_negative("commands.wob_n")
        last = max(drive.times[-1], wob.times[-1])
        duration = _real("duration_s", data.get("duration_s", last))
        if duration <= 0.0 or duration < last:
            raise ProfileError(
                f"{duration:g} must be > 0 and cover every breakpoint ({last:g})", "duration_s"
            )
        simulator = _simulator_values("simulator", data.get("simulator", {}) or {})
        changes = parse_parameter_changes(data.get("parameters"), duration)
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], (str, int, float)):
                raise ProfileError(f"must be text, got {data[key]!r}", key)
        return cls(
            name=str(data.get("name", default_name)),
            description=str(data.get("description", "")),
            duration_s=duration,
            drive_command=drive_command,
            drive=drive,
            wob_n=wob,
            simulator=simulator,
            parameter_changes=changes,
        )

    @classmethod
    def load(cls, path: Path) -> ScenarioProfile:
        """Read and validate a profile file; ProfileError (with the file, and the field
        when one is at fault) for a missing, unreadable, damaged or inconsistent file."""
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, yaml.YAMLError, RecursionError) as error:
            # ValueError: not UTF-8, or an integer of more digits than Python converts
            reason = " ".join(str(error).split()) or type(error).__name__
            raise ProfileError(f"cannot read the profile: {reason}", path=path) from error
        try:
            return cls.from_mapping(data, default_name=path.stem)
        except ProfileError as error:
            raise error.in_file(path) from error

    def commands_at(self, t: float) -> tuple[float, float]:
        """(drive command, WOB in N) at profile time ``t``; the drive command is the surface
        torque in N m or the surface speed in rad/s (see :attr:`drive_command`)."""
        return self.drive.value_at(t), self.wob_n.value_at(t)


def resolve_profile(name_or_path: str) -> Path:
    """A profile path: an existing file, else ``config/scenarios/<name>.yaml``."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    packaged = config_file("scenarios", f"{name_or_path}.yaml")
    if packaged.is_file():
        return packaged
    raise ProfileError(f"no profile {name_or_path!r} (not a file, not {packaged})", path=path)
