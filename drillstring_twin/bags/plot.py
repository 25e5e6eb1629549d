"""``drillstring-twin bag plot``: the Fig. 3 time responses of a recorded run.

Speeds of the rotary table, one pipe, the collar and the bit (joint_states), the torque on
bit (bit_torque.torque.z) with the static friction level ``mu_sb R_b W`` dashed, where the
WOB ``W`` is bit_torque.force.z, and the regime bands shaded. ``mu_sb`` and ``R_b`` are the
values the simulator reported in ``/diagnostics`` if the bag has them, else the model's
defaults. Time is the simulated time of the header stamps (log times of the unstamped
regime topic are mapped onto it through joint_states).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drillstring_twin.model import ModelParameters, SIScale

from .metadata import BagError
from .reading import (
    JointSeries,
    open_bag,
    read_bit_torque,
    read_diagnostic_values,
    read_joint_states,
    read_regimes,
)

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
    bands = []
    for index, (start_ns, regime) in enumerate(regimes):
        end_ns = regimes[index + 1][0] if index + 1 < len(regimes) else log_ns[-1]
        start, stop = np.interp([start_ns, end_ns], log_ns, time)  # log time -> plot time
        if stop > start:
            bands.append((float(start), float(stop), regime))
    target = time_response(
        png,
        time,
        speeds,
        torque,
        static,
        time_label=label,
        speed_label="angular speed [rad/s]",
        torque_label="torque on bit [N m]",
        regimes=bands,
        title=f"{path.name}\nstatic friction mu_sb R_b WOB with mu_sb = {level.mu_sb:g}, "
        f"R_b = {level.bit_radius:g} m ({level.source})",
    )
    return target, level
