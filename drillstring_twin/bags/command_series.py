"""A bag's commands, the advisor's recommendations and levels, on the plot's time axis.

Commands (``std_msgs/Float64``) and advisories are unstamped or stamped on the advisor's
clock (wall time in the main job), so their log times are mapped onto the plot's time
through ``joint_states``, as the regimes are. A command holds until the next one: the
series are step functions. Before the first command the value in force is the operating
point the simulator last reported in ``/diagnostics`` (its ``regime`` status: WOB and
surface torque; a speed-driven twin's setpoint in its ``top drive`` status), if it did.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .reading import (
    RECOMMENDED_SURFACE_SPEED,
    RECOMMENDED_SURFACE_TORQUE,
    RECOMMENDED_WOB,
    SURFACE_SPEED_COMMAND,
    SURFACE_TORQUE_COMMAND,
    WOB_COMMAND,
    Advisory,
    FloatArray,
    IntArray,
    ScalarSeries,
    read_diagnostic_statuses,
    read_scalars,
)

Value = TypeVar("Value")

REGIME_STATUS = ": regime"
TOP_DRIVE_STATUS = ": top drive"
WOB_KEY = "wob_n"
SURFACE_TORQUE_KEY = "surface_torque_nm"
SETPOINT_KEY = "setpoint_command_rad_s"
DRIVE_MODE_KEY = "drive_mode"
SCALAR_TOPICS = [
    WOB_COMMAND,
    SURFACE_TORQUE_COMMAND,
    SURFACE_SPEED_COMMAND,
    RECOMMENDED_WOB,
    RECOMMENDED_SURFACE_TORQUE,
    RECOMMENDED_SURFACE_SPEED,
]


@dataclass(frozen=True)
class Timeline:
    """The plot's time axis: ``time[i]`` (s) is the plot time of log time ``log_ns[i]``."""

    log_ns: IntArray
    time: FloatArray

    def at(self, log_ns: ArrayLike) -> FloatArray:
        """Plot times of log times (linear in between; the axis' ends outside it)."""
        return np.interp(
            np.asarray(log_ns, dtype=np.float64), self.log_ns.astype(np.float64), self.time
        )

    def bands(self, changes: Sequence[tuple[int, Value]]) -> list[tuple[float, float, Value]]:
        """``(start, end, value)`` of each change ``(log time, value)`` until the next one
        (the last until the axis' end); a change overtaken before the axis starts is dropped."""
        bands = []
        for index, (start_ns, value) in enumerate(changes):
            end_ns = changes[index + 1][0] if index + 1 < len(changes) else self.log_ns[-1]
            start, stop = self.at([start_ns, end_ns])
            if stop > start:
                bands.append((float(start), float(stop), value))
        return bands

    def steps(
        self, log_ns: ArrayLike, values: ArrayLike, initial: float = math.nan
    ) -> tuple[FloatArray, FloatArray]:
        """The step function of values set at ``log_ns``, over the whole axis, as corners
        ``(time, value)`` for ``drawstyle='steps-post'``: ``initial`` in force from the
        axis' start (NaN: not known, no line), of several values at one plot time the last,
        repeated values merged, and the last value held to the axis' end."""
        order = np.argsort(np.asarray(log_ns, dtype=np.int64), kind="stable")
        time = np.concatenate(([self.time[0]], self.at(np.asarray(log_ns)[order])))
        value = np.concatenate(([initial], np.asarray(values, dtype=np.float64)[order]))
        last_at_time = np.append(time[1:] != time[:-1], True)
        time, value = time[last_at_time], value[last_at_time]
        same = (value[1:] == value[:-1]) | (np.isnan(value[1:]) & np.isnan(value[:-1]))
        changed = np.concatenate(([True], ~same))
        time, value = time[changed], value[changed]
        return np.append(time, self.time[-1]), np.append(value, value[-1])


@dataclass(frozen=True)
class RecordedCommands:
    """What a bag holds of the commands: the topics, the advisor's recommendations and the
    operating point the simulator reported (SI: N, N m, rad/s)."""

    drive_mode: str  # "torque" or "speed"
    wob: ScalarSeries
    drive: ScalarSeries  # cmd/surface_torque, or a speed-driven twin's cmd/surface_speed
    wob_recommended: ScalarSeries
    drive_recommended: ScalarSeries
    reported: list[tuple[int, float, float]]  # (log time, WOB, drive command) in force

    @property
    def recorded(self) -> bool:
        """Whether the bag has any command or recommendation."""
        series = (self.wob, self.drive, self.wob_recommended, self.drive_recommended)
        return any(item.log_ns.size for item in series)

    def reported_before(self, log_ns: int) -> tuple[float, float]:
        """(WOB, drive command) the simulator last reported before ``log_ns`` (NaN: none)."""
        earlier = [(wob, drive) for at, wob, drive in self.reported if at < log_ns]
        return earlier[-1] if earlier else (math.nan, math.nan)


def _number(values: dict[str, str], key: str) -> float:
    try:
        number = float(values[key])
    except (KeyError, ValueError):
        return math.nan
    return number if math.isfinite(number) else math.nan


def _drive_mode(statuses: list[tuple[int, dict[str, str]]], torque: int, speed: int) -> str:
    """The ``/diagnostics`` drive mode, else ``speed`` if only setpoints were commanded."""
    modes = [values[DRIVE_MODE_KEY] for _, values in statuses if DRIVE_MODE_KEY in values]
    if modes:
        return "speed" if modes[-1] == "speed" else "torque"
    return "speed" if speed and not torque else "torque"


def read_commands(reader: Any, path: Path, namespace: str | None = None) -> RecordedCommands:
    """The commands, recommendations and reported operating points of a bag."""
    scalars = read_scalars(reader, path, SCALAR_TOPICS, namespace)
    statuses = read_diagnostic_statuses(reader, path, [REGIME_STATUS, TOP_DRIVE_STATUS])
    regime, top_drive = statuses[REGIME_STATUS], statuses[TOP_DRIVE_STATUS]
    torque, speed = scalars[SURFACE_TORQUE_COMMAND], scalars[SURFACE_SPEED_COMMAND]
    mode = _drive_mode(top_drive, torque.log_ns.size, speed.log_ns.size)
    if mode == "speed":
        setpoints = {at: _number(values, SETPOINT_KEY) for at, values in top_drive}
        reported = [
            (at, _number(values, WOB_KEY), setpoints.get(at, math.nan)) for at, values in regime
        ]
    else:
        reported = [
            (at, _number(values, WOB_KEY), _number(values, SURFACE_TORQUE_KEY))
            for at, values in regime
        ]
    recommended_drive = RECOMMENDED_SURFACE_SPEED if mode == "speed" else RECOMMENDED_SURFACE_TORQUE
    return RecordedCommands(
        drive_mode=mode,
        wob=scalars[WOB_COMMAND],
        drive=speed if mode == "speed" else torque,
        wob_recommended=scalars[RECOMMENDED_WOB],
        drive_recommended=scalars[recommended_drive],
        reported=reported,
    )


def refused(series: ScalarSeries, negative_allowed: bool = False) -> NDArray[np.bool_]:
    """Which commands the twin refuses whatever its limits: non-finite ones, and negative
    ones unless ``negative_allowed`` (a surface torque may be negative; a WOB or setpoint
    may not)."""
    bad = ~np.isfinite(series.value)
    return bad if negative_allowed else bad | (series.value < 0)


def with_gaps(recommended: ScalarSeries, advisories: Sequence[Advisory]) -> ScalarSeries:
    """The recommendations with NaN from each advisory without one (the line breaks there)."""
    gaps = [item.log_ns for item in advisories if item.recommendation == "none"]
    log_ns = np.concatenate((np.asarray(gaps, dtype=np.int64), recommended.log_ns))
    value = np.concatenate((np.full(len(gaps), math.nan), recommended.value))
    order = np.argsort(log_ns, kind="stable")
    return ScalarSeries(log_ns[order], value[order])


def level_changes(advisories: Sequence[Advisory]) -> list[tuple[int, tuple[str, str]]]:
    """``(log time, (level, region))`` where the advisor's level or region changed."""
    changes: list[tuple[int, tuple[str, str]]] = []
    for item in advisories:
        if not changes or changes[-1][1] != (item.level, item.region):
            changes.append((item.log_ns, (item.level, item.region)))
    return changes
