"""Figures shared by the command line and the bag tools (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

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
DISK_COLOURS = {
    "rotary_table": "black",
    "pipe": "tab:blue",
    "collar": "tab:red",
    "bit": "tab:green",
}


def _disk_colour(name: str) -> str:
    return DISK_COLOURS.get(name, DISK_COLOURS["pipe"] if name.startswith("pipe") else "grey")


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
) -> Path:
    """Fig. 3-style time responses: disk speeds above, torque on bit and the static friction
    level (dashed) below, with the top drive's ``motor_torque`` when given; optional regime
    bands ``(start, end, label)`` shaded behind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(time, dtype=float)
    figure, (upper, lower) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for start, end, label in regimes:
        for axis in (upper, lower):
            axis.axvspan(start, end, color=REGIME_COLOURS.get(label, "#eeeeee"), lw=0)
    for name, values in speeds.items():
        upper.plot(t, np.asarray(values, dtype=float), color=_disk_colour(name), lw=1.0, label=name)
    upper.set_ylabel(speed_label)
    upper.legend(loc="upper right", fontsize="small", ncol=len(speeds))
    torque = np.asarray(bit_torque, dtype=float)
    lower.plot(t, torque, color="tab:green", lw=1.0, label="torque on bit")
    static = np.broadcast_to(np.asarray(static_torque, dtype=float), t.shape)
    lower.plot(t, static, "k--", lw=0.8, label="static friction (break-away)")
    if motor_torque is not None:
        lower.plot(t, np.asarray(motor_torque, dtype=float), color="tab:purple", lw=1.0,
                   label="motor torque")
    lower.set_ylabel(torque_label)
    lower.set_xlabel(time_label)
    lower.legend(loc="upper right", fontsize="small")
    if regimes:
        handles = [
            matplotlib.patches.Patch(color=REGIME_COLOURS.get(label, "#eeeeee"), label=label)
            for label in dict.fromkeys(label for _, _, label in regimes)
        ]
        upper.legend(handles=[*upper.get_legend_handles_labels()[0], *handles], fontsize="small")
    if title:
        upper.set_title(title)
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
