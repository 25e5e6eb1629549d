"""Figures shared by the command line and the bag tools (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .model.parameters import RPM_PER_RAD_S
from .output import save_figure

REGIME_COLOURS = {
    "constant_rotation": "#cfe8cf",
    "stick_slip": "#f6d6b8",
    "bit_sticking": "#f4b6b6",
    "transient": "#e6e6e6",
}
CONTROLLER_COLOURS = {
    "stiff_pi": "tab:red",
    "soft_torque": "tab:blue",
    "z_torque": "tab:green",
}
CONTROLLER_MARKERS = {"stiff_pi": "o", "soft_torque": "s", "z_torque": "^"}
ADVISORY_COLOURS = {
    "OK": "#66bb6a",
    "WARN": "#ffd54f",
    "ERROR": "#e57373",
    "STALE": "#bdbdbd",
}
ADVISORY_MEANINGS = {
    "OK": "OK: only rotation possible",
    "WARN": "WARN: multistable, rotation possible",
    "ERROR": "ERROR: stick-slip/sticking seen or rotation impossible",
    "STALE": "STALE: not assessed",
}
WOB_COLOUR = "tab:blue"
DRIVE_COLOUR = "tab:red"
DISK_COLOURS = {
    "rotary_table": "black",
    "pipe": "tab:blue",
    "collar": "tab:red",
    "bit": "tab:green",
}


def _disk_colour(name: str) -> str:
    return DISK_COLOURS.get(name, DISK_COLOURS["pipe"] if name.startswith("pipe") else "grey")


@dataclass(frozen=True)
class StepLine:
    """A command held until its next change: ``value[i]`` from ``time[i]`` on (NaN: none)."""

    label: str
    time: ArrayLike
    value: ArrayLike
    recommended: bool = False  # the advisor's: dashed


@dataclass(frozen=True)
class CommandPanel:
    """The command panel: the WOB's lines on the left axis, the drive's on the right."""

    left_label: str
    right_label: str
    left: Sequence[StepLine] = field(default_factory=tuple)
    right: Sequence[StepLine] = field(default_factory=tuple)
    note: str = ""  # e.g. commands not drawn


AdvisoryBand = tuple[float, float, tuple[str, str]]
"""``(start, end, (level, region))`` of the advisor's assessment."""


def _step_lines(
    axis: Any, lines: Sequence[StepLine], colour: str, label: str, share: tuple[float, float]
) -> list[Any]:
    """``lines`` as steps on ``axis``, scaled to fill the ``share`` (bottom, top fractions)
    of its height, so that the two axes of the command panel do not draw over each other."""
    handles = []
    for line in lines:
        (handle,) = axis.plot(
            np.asarray(line.time, dtype=float),
            np.asarray(line.value, dtype=float),
            drawstyle="steps-post",
            color=colour,
            lw=1.0 if line.recommended else 1.5,
            ls="--" if line.recommended else "-",
            label=line.label,
        )
        handles.append(handle)
    values = np.concatenate([np.empty(0), *(np.asarray(line.value, float) for line in lines)])
    values = values[np.isfinite(values)]
    if values.size:
        low, high = float(values.min()), float(values.max())
        bottom, top = share
        full = max(high - low, 0.05 * max(abs(high), 1.0)) / (top - bottom)
        axis.set_ylim(low - bottom * full, high + (1.0 - top) * full)
    axis.set_ylabel(label, color=colour)
    axis.tick_params(axis="y", colors=colour)
    return handles


def _command_panel(axis: Any, panel: CommandPanel) -> None:
    """WOB on ``axis`` (upper part), the surface torque or speed setpoint on a twin y axis
    at its right (lower part); the legend above the panel."""
    handles = _step_lines(axis, panel.left, WOB_COLOUR, panel.left_label, (0.4, 0.95))
    handles += _step_lines(axis.twinx(), panel.right, DRIVE_COLOUR, panel.right_label, (0.05, 0.6))
    axis.grid(True, lw=0.4, alpha=0.5)
    if panel.note:
        axis.text(0.01, 0.03, panel.note, transform=axis.transAxes, fontsize="x-small")
    axis.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=4,
                fontsize="small", frameon=False, borderaxespad=0.1)


def _advisory_band(axis: Any, bands: Sequence[AdvisoryBand]) -> None:
    """The advisor's level as colour, its region written in each band wide enough for it
    (call last: the labels are measured against the final layout)."""
    import matplotlib

    for start, end, (level, _) in bands:
        axis.axvspan(start, end, color=ADVISORY_COLOURS.get(level, "#eeeeee"), lw=0)
        axis.axvline(start, color="white", lw=0.8)
    axis.set_yticks([])
    axis.set_ylabel("advisor", rotation=0, ha="right", va="center")
    levels = {level for _, _, (level, _) in bands}
    axis.legend(
        handles=[
            matplotlib.patches.Patch(color=colour, label=ADVISORY_MEANINGS[level])
            for level, colour in ADVISORY_COLOURS.items()
            if level in levels
        ],
        loc="upper center", bbox_to_anchor=(0.5, -0.9), ncol=2, fontsize="small", frameon=False,
    )
    figure = axis.figure
    figure.tight_layout()
    figure.canvas.draw()
    renderer = figure.canvas.get_renderer()
    height = axis.get_window_extent(renderer).height
    for start, end, (_, region) in bands:
        left, right = axis.transData.transform([(start, 0.0), (end, 0.0)])[:, 0]
        words = region.split("_")
        for label in (" ".join(words), "\n".join(words)):  # on one line, else one per line
            text = axis.text((start + end) / 2, 0.5, label, ha="center", va="center",
                             fontsize="x-small", transform=axis.get_xaxis_transform())
            extent = text.get_window_extent(renderer)
            if extent.width <= 0.95 * (right - left) and extent.height <= 0.95 * height:
                break
            text.remove()


def time_response(
    path: str | Path,
    time: ArrayLike,
    speeds: Mapping[str, ArrayLike],
    bit_torque: ArrayLike,
    static_torque: float | ArrayLike,
    *,
    time_label: str = "nondimensional time",
    speed_label: str = "angular speed",
    torque_label: str = "torque on bit",
    regimes: Sequence[tuple[float, float, str]] = (),
    title: str = "",
    motor_torque: ArrayLike | None = None,
    commands: CommandPanel | None = None,
    advisory: Sequence[AdvisoryBand] = (),
    rpm_axis: bool = False,
) -> Path:
    """Fig. 3-style time responses: disk speeds above, torque on bit and the static friction
    level (dashed) below, with the top drive's ``motor_torque`` when given; optional regime
    bands ``(start, end, label)`` shaded behind. Below them, when given, the commands over
    time and a band of the advisor's level and region. ``rpm_axis``: the speeds are in rad/s;
    show them in rpm on the right too."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(time, dtype=float)
    heights = [3.0, 3.0] + [2.4] * (commands is not None) + [0.6] * bool(advisory)
    figure, axes = plt.subplots(
        len(heights), 1, sharex=True,
        figsize=(9, sum(heights) + 0.3 * (commands is not None) + 0.9 * bool(advisory)),
        height_ratios=heights,
    )
    upper, lower = axes[0], axes[1]
    for start, end, label in regimes:
        for axis in (upper, lower):
            axis.axvspan(start, end, color=REGIME_COLOURS.get(label, "#eeeeee"), lw=0)
    for name, values in speeds.items():
        upper.plot(t, np.asarray(values, dtype=float), color=_disk_colour(name), lw=1.0, label=name)
    upper.set_ylabel(speed_label)
    if rpm_axis:
        rpm = upper.secondary_yaxis("right", functions=(
            lambda speed: speed * RPM_PER_RAD_S, lambda rpm: rpm / RPM_PER_RAD_S))
        rpm.set_ylabel("[rpm]")
    upper.legend(loc="upper right", fontsize="small", ncol=len(speeds))
    torque = np.asarray(bit_torque, dtype=float)
    lower.plot(t, torque, color="tab:green", lw=1.0, label="torque on bit")
    static = np.broadcast_to(np.asarray(static_torque, dtype=float), t.shape)
    lower.plot(t, static, "k--", lw=0.8, label="static friction (break-away)")
    if motor_torque is not None:
        lower.plot(t, np.asarray(motor_torque, dtype=float), color="tab:purple", lw=1.0,
                   label="motor torque")
    lower.set_ylabel(torque_label)
    lower.legend(loc="upper right", fontsize="small")
    if commands is not None:
        _command_panel(axes[2], commands)
    axes[-1].set_xlabel(time_label)
    if regimes:
        handles = [
            matplotlib.patches.Patch(color=REGIME_COLOURS.get(label, "#eeeeee"), label=label)
            for label in dict.fromkeys(label for _, _, label in regimes)
        ]
        upper.legend(handles=[*upper.get_legend_handles_labels()[0], *handles], fontsize="small")
    if title:
        upper.set_title(title)
    if advisory:
        _advisory_band(axes[-1], advisory)
    return save_figure(figure, path)


MapCurve = tuple[Sequence[float], Sequence[float], Sequence[bool]]
"""One controller's line of a stick-slip map: setpoints, SSI, and which points stick-slip."""


def stick_slip_map(
    path: str | Path,
    panels: Sequence[tuple[str, Mapping[str, MapCurve]]],
    *,
    speed_label: str = "speed setpoint",
) -> Path:
    """The stick-slip map: SSI against the speed setpoint, one line per controller and one
    panel per ``(title, curves)``; filled markers stick-slip, open ones do not."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(
        1, len(panels), sharey=True, squeeze=False, figsize=(4.2 * len(panels) + 1.0, 3.6)
    )
    for axis, (title, curves) in zip(axes[0], panels, strict=True):
        for name, (speeds, ssi, sticks) in curves.items():
            colour = CONTROLLER_COLOURS.get(name, "grey")
            marker = CONTROLLER_MARKERS.get(name, "o")
            x = np.asarray(speeds, dtype=float)
            y = np.asarray(ssi, dtype=float)
            filled = np.asarray(sticks, dtype=bool)
            axis.plot(x, y, color=colour, lw=1.2, marker=marker, ms=6, mfc="white", label=name)
            axis.plot(x[filled], y[filled], marker, color=colour, ms=6)
        axis.set_title(title, fontsize="medium")
        axis.set_xlabel(speed_label)
        axis.grid(True, lw=0.4, alpha=0.5)
    axes[0][0].set_ylabel("SSI = (max - min) / (2 mean) of bit speed")
    axes[0][0].legend(fontsize="small", title="filled: stick-slip", title_fontsize="small")
    return save_figure(figure, path)
