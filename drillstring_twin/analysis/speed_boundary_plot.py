"""The closed-loop region maps in the driller's plane (setpoint in rpm, WOB in kN), one
panel per controller, side by side."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..model.parameters import RPM_PER_RAD_S
from ..output import save_figure
from .boundary_model import BoundaryCoverageError
from .boundary_plot import REGION_COLOURS, UNKNOWN
from .boundary_regions import region_name
from .speed_boundary_model import SpeedBoundaries

SPEED_CURVE_STYLES = {  # (colour, line style)
    "H": ("tab:blue", "-"),
    "ML": ("tab:purple", ":"),
    "SAT": ("tab:green", "-"),
    "F2": ("black", "-"),
    "TOP": ("tab:orange", "--"),
}


def speed_region_grid(
    boundaries: SpeedBoundaries, setpoints: NDArray[np.float64], eps: NDArray[np.float64]
) -> NDArray[np.int64]:
    """Region codes (indices into ``REGION_COLOURS``) on the grid ``eps x setpoints``."""
    names = list(REGION_COLOURS)
    codes = np.empty((eps.size, setpoints.size), dtype=np.int64)
    for j, w in enumerate(setpoints):
        for i, e in enumerate(eps):
            try:
                codes[i, j] = names.index(region_name(boundaries.attractors(float(w), float(e))))
            except BoundaryCoverageError:
                codes[i, j] = names.index(UNKNOWN)
    return codes


def region_areas(
    boundaries: SpeedBoundaries, shape: tuple[int, int] = (120, 120)
) -> dict[str, float]:
    """The fraction of the map each region covers, on a grid of ``shape`` points."""
    codes = speed_region_grid(
        boundaries, np.linspace(*boundaries.setpoint_range, shape[0]),
        np.linspace(*boundaries.eps_range, shape[1]),
    )
    names = list(REGION_COLOURS)
    counts = np.bincount(codes.ravel(), minlength=len(names))
    return {names[k]: float(c) / codes.size for k, c in enumerate(counts) if c}


def plot_speed_maps(
    maps: Sequence[SpeedBoundaries],
    path: str | Path,
    marks: Sequence[tuple[float, float]] = (),
    resolution: int = 160,
) -> Path:
    """One panel per map: regions shaded, the curves drawn, ``marks`` (rpm, kN) starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    names = list(REGION_COLOURS)
    figure, axes_row = plt.subplots(
        1, len(maps), figsize=(4.6 * len(maps), 4.8), squeeze=False, sharey=True
    )
    shown: set[int] = set()
    for axes, boundaries in zip(axes_row[0], maps, strict=True):
        scale = boundaries.si_scale
        setpoints = np.linspace(*boundaries.setpoint_range, resolution)
        eps = np.linspace(*boundaries.eps_range, resolution)
        rpm = setpoints * scale.speed_unit * RPM_PER_RAD_S
        kn = eps * scale.wob_unit / 1e3
        codes = speed_region_grid(boundaries, setpoints, eps)
        shown |= set(codes.ravel().tolist())
        axes.imshow(
            codes, origin="lower", aspect="auto", interpolation="nearest",
            cmap=ListedColormap([REGION_COLOURS[name] for name in names]),
            vmin=0, vmax=len(names) - 1, extent=(rpm[0], rpm[-1], kn[0], kn[-1]),
        )
        for name, (colour, style) in SPEED_CURVE_STYLES.items():
            values = np.array([boundaries.curve_or_nan(name, float(w)) for w in setpoints])
            kn_values = values * scale.wob_unit / 1e3
            inside = np.isfinite(kn_values) & (kn_values >= kn[0]) & (kn_values <= kn[-1])
            if inside.any():
                axes.plot(rpm, kn_values, color=colour, linestyle=style, linewidth=1.5,
                          label=name)
        for k, (mark_rpm, mark_kn) in enumerate(marks, start=1):
            axes.plot(mark_rpm, mark_kn, "k*", markersize=10)
            axes.annotate(f"P{k}", (mark_rpm, mark_kn), textcoords="offset points",
                          xytext=(5, 5))
        axes.set_xlim(rpm[0], rpm[-1])
        axes.set_ylim(kn[0], kn[-1])
        axes.set_xlabel("speed setpoint (rpm)")
        axes.set_title(f"{boundaries.controller} ({boundaries.rig_name}, n = "
                       f"{boundaries.n_pipes})", fontsize=10)
        axes.legend(loc="upper left", fontsize=7)
    axes_row[0][0].set_ylabel("weight on bit (kN)")
    regions = [Patch(facecolor=REGION_COLOURS[names[c]], edgecolor="grey", label=names[c])
               for c in sorted(shown)]
    last = axes_row[0][-1]
    last.add_artist(last.get_legend())
    last.legend(handles=regions, loc="lower right", fontsize=7)
    return save_figure(figure, path)
