"""``drillstring-twin bag plot``: the Fig. 3 time responses of a recorded run.

Speeds of the rotary table, one pipe, the collar and the bit (joint_states), the torque on
bit (bit_torque.torque.z) with the static friction level ``mu_sb R_b W`` dashed, where the
WOB ``W`` is bit_torque.force.z, and the regime bands shaded. ``mu_sb`` and ``R_b`` are the
values the simulator reported in ``/diagnostics`` if the bag has them, else the model's
defaults. If the bag has them, a panel of the commands (WOB in kN, the surface torque in
N m or a speed-driven twin's setpoint in rpm; the advisor's recommendation dashed) and a
band of the advisor's level and region follow. Time is the simulated time of the header
stamps (log times of the unstamped topics are mapped onto it through joint_states).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from drillstring_twin.model import ModelParameters, SIScale

from .command_series import (
    RecordedCommands,
    Timeline,
    level_changes,
    read_commands,
    refused,
    with_gaps,
)
from .metadata import BagError
from .reading import (
    Advisory,
    JointSeries,
    ScalarSeries,
    open_bag,
    read_advisories,
    read_bit_torque,
    read_diagnostic_values,
    read_joint_states,
    read_regimes,
)

if TYPE_CHECKING:
    from drillstring_twin.plots import CommandPanel, StepLine


MU_SB_KEY = "mu_sb"
BIT_RADIUS_KEY = "bit_radius"


@dataclass(frozen=True)
class FrictionLevel:
    """The static friction coefficient and bit radius used for the dashed level."""

    mu_sb: float
    bit_radius: float
    source: str  # "diagnostics" or "model defaults"


def _friction_level(values: dict[str, str]) -> FrictionLevel:
    try:
        mu_sb, radius = float(values[MU_SB_KEY]), float(values[BIT_RADIUS_KEY])
    except (KeyError, ValueError):
        return FrictionLevel(ModelParameters().mu_sb, SIScale().bit_radius, "model defaults")
    if not (math.isfinite(mu_sb) and math.isfinite(radius) and mu_sb > 0 and radius > 0):
        return FrictionLevel(ModelParameters().mu_sb, SIScale().bit_radius, "model defaults")
    return FrictionLevel(mu_sb, radius, "diagnostics")


def _time_axis(joints: JointSeries) -> tuple[np.ndarray, str]:
    """Header stamps when they advance (simulated time), else log times from the first."""
    stamps = joints.stamp_s
    if stamps.size > 1 and np.all(np.diff(stamps) >= 0) and stamps[-1] > stamps[0]:
        return stamps, "simulated time [s]"
    return (joints.log_ns - joints.log_ns[0]) / 1e9, "bag time [s]"


def _commanded(
    commands: RecordedCommands, drive: bool, timeline: Timeline, scale: float, label: str
) -> tuple[list[StepLine], int]:
    """The line of the WOB commands (or the drive's, if ``drive``) times ``scale``, from
    the value reported in force before the first; and how many commands were refused."""
    from drillstring_twin.plots import StepLine

    series = commands.drive if drive else commands.wob
    bad = refused(series, negative_allowed=drive and commands.drive_mode == "torque")
    log_ns, value = series.log_ns[~bad], series.value[~bad]
    if not log_ns.size:
        return [], int(bad.sum())
    initial = commands.reported_before(int(log_ns[0]))[1 if drive else 0]
    time, steps = timeline.steps(log_ns, scale * value, scale * initial)
    return [StepLine(f"{label} command", time, steps)], int(bad.sum())


def _advised(
    series: ScalarSeries,
    advisories: list[Advisory],
    timeline: Timeline,
    scale: float,
    label: str,
) -> list[StepLine]:
    """The advisor's recommendation (dashed), broken where an advisory had none."""
    from drillstring_twin.plots import StepLine

    if not series.log_ns.size:
        return []
    gapped = with_gaps(series, advisories)
    time, steps = timeline.steps(gapped.log_ns, scale * gapped.value)
    return [StepLine(f"{label} advised", time, steps, recommended=True)]


def command_panel(
    commands: RecordedCommands, advisories: list[Advisory], timeline: Timeline
) -> CommandPanel | None:
    """The panel of the commands on ``timeline`` (None if the bag has none): WOB in kN; the
    surface torque in N m or the speed setpoint in rpm; recommendations dashed. Commands the
    twin refuses whatever its limits are not drawn (the legend counts them)."""
    from drillstring_twin.model.parameters import RPM_PER_RAD_S
    from drillstring_twin.plots import CommandPanel

    if not commands.recorded:
        return None
    speed = commands.drive_mode == "speed"
    drive_scale = RPM_PER_RAD_S if speed else 1.0
    drive_name = "speed setpoint" if speed else "surface torque"
    wob, wob_refused = _commanded(commands, False, timeline, 1e-3, "WOB")
    drive, drive_refused = _commanded(commands, True, timeline, drive_scale, drive_name)
    wob += _advised(commands.wob_recommended, advisories, timeline, 1e-3, "WOB")
    drive += _advised(commands.drive_recommended, advisories, timeline, drive_scale, drive_name)
    refused_count = wob_refused + drive_refused
    return CommandPanel(
        left_label="WOB [kN]",
        right_label=f"{drive_name} [{'rpm' if speed else 'N m'}]",
        left=wob,
        right=drive,
        note=f"{refused_count} refused commands (NaN, inf or negative) not drawn"
        if refused_count
        else "",
    )


def plot_bag(
    path: Path, png: Path, pipe: int = 1, namespace: str | None = None
) -> tuple[Path, FrictionLevel]:
    """Write the figure of bag ``path`` to ``png``; returns the file and the friction used."""
    from drillstring_twin.plots import time_response

    with open_bag(path) as reader:
        joints = read_joint_states(reader, path, namespace)
        wrench = read_bit_torque(reader, path, namespace)
        regimes = read_regimes(reader, path, namespace)
        level = _friction_level(read_diagnostic_values(reader, path, {MU_SB_KEY, BIT_RADIUS_KEY}))
        commands = read_commands(reader, path, namespace)
        advisories = read_advisories(reader, path, namespace)
    if wrench.log_ns.size == 0:
        raise BagError(f"{path}: bit_torque has no messages")
    time, label = _time_axis(joints)
    # bit_torque on the same axis: its stamps if the axis is simulated time, else log times
    if label.startswith("simulated"):
        torque_time = wrench.stamp_s
    else:
        torque_time = (wrench.log_ns - joints.log_ns[0]) / 1e9
    both = (time >= torque_time[0]) & (time <= torque_time[-1])  # no extrapolated torque
    if not both.any():
        raise BagError(f"{path}: joint_states and bit_torque do not overlap in time")
    time, log_ns = time[both], joints.log_ns[both]
    shown = ["rotary_table", f"pipe_{pipe}", "collar", "bit"]
    speeds = {name: joints.velocity[both, joints.column(name)] for name in shown}
    torque = np.interp(time, torque_time, wrench.torque_z)
    static = level.mu_sb * level.bit_radius * np.interp(time, torque_time, wrench.force_z)
    timeline = Timeline(log_ns, time)
    target = time_response(
        png,
        time,
        speeds,
        torque,
        static,
        time_label=label,
        speed_label="angular speed [rad/s]",
        torque_label="torque on bit [N m]",
        regimes=timeline.bands(regimes),
        commands=command_panel(commands, advisories, timeline),
        advisory=timeline.bands(level_changes(advisories)),
        rpm_axis=True,
        title=f"{path.name}\nstatic friction mu_sb R_b WOB with mu_sb = {level.mu_sb:g}, "
        f"R_b = {level.bit_radius:g} m ({level.source})",
    )
    return target, level
