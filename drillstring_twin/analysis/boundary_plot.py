"""The Fig. 8-style picture of a set of boundaries: the curves over ``eps``, regions shaded."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..output import save_figure
from .boundary_model import Boundaries, BoundaryCoverageError, FloatArray
from .boundary_regions import StickSlipWindow, attractor_masks, region_codes

REGION_COLOURS = {
    "monostable_rotation": "#ffffff",
    "bistable_rotation_sticking": "#fff3a0",
    "tristable": "#c8c8c8",
    "bistable_stick_slip_sticking": "#f7c9a6",
    "monostable_sticking": "#cfe8cf",
    "bistable_rotation_stick_slip": "#c9dcf5",
    "monostable_stick_slip": "#f2a7a7",
    "no_attractor": "#000000",
    "unknown": "#ededed",
}
CURVE_STYLES = {  # (colour, line style), the colours of Fig. 8
    "H": ("tab:blue", "-"),
    "GR-SL": ("tab:red", "-"),
    "F2": ("black", "-"),
    "BEB": ("tab:green", "-"),
    "F1": ("grey", "--"),
}
UNKNOWN = "unknown"  # a column where the stick-slip window is not known


def _windows(boundaries: Boundaries, eps: FloatArray) -> tuple[StickSlipWindow, NDArray[np.bool_]]:
    """The stick-slip window at every ``eps`` (NaN: none, or not assessed without F2/GR-SL)
    and where it is known."""
    lower = np.full(eps.size, np.nan)
    upper = np.full(eps.size, np.nan)
    known = np.ones(eps.size, dtype=bool)
    samples = boundaries.stick_slip
    if samples is not None:
        for j, e in enumerate(eps):
            try:
                window = samples.window(float(e))
            except BoundaryCoverageError:
                known[j] = False
                continue
            if window is not None:
                lower[j], upper[j] = window
    return StickSlipWindow(lower, upper), known


def region_grid(
    boundaries: Boundaries, eps: FloatArray, ups: FloatArray
) -> NDArray[np.int64]:
    """Region codes (indices into ``REGION_COLOURS``) on the grid ``ups x eps``; without
    F2/GR-SL the stick-slip attractor is left out (not assessed); stick-slip includes the
    bands of the boundaries' other families."""
    names = list(REGION_COLOURS)
    window, known = _windows(boundaries, eps)
    masks = attractor_masks(boundaries.params, boundaries.q_hopf, eps, ups[:, np.newaxis], window)
    if boundaries.families is not None:
        masks = replace(masks, stick_slip=masks.stick_slip | boundaries.families.mask(eps, ups))
    codes = region_codes(masks, names)
    return np.where(known, codes, names.index(UNKNOWN))


def plot_boundaries(
    boundaries: Boundaries,
    path: str | Path,
    marks: Sequence[tuple[float, float]] = (),
    ups_range: tuple[float, float] | None = None,
) -> Path:
    """Fig. 8-style picture: the curves over ``eps`` with the regions shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    lo, hi = boundaries.eps_range
    curves = boundaries.curves()
    if ups_range is None:
        values = np.concatenate([c.ups[np.isfinite(c.ups)] for c in curves.values()])
        ups_range = (0.9 * float(values.min()), 1.05 * float(values.max()))
    eps = np.linspace(lo, hi, 300)
    ups = np.linspace(*ups_range, 300)
    codes = region_grid(boundaries, eps, ups)
    names = list(REGION_COLOURS)
    figure, axes = plt.subplots(figsize=(7.5, 5.5))
    axes.imshow(
        codes, origin="lower", aspect="auto", interpolation="nearest",
        cmap=ListedColormap([REGION_COLOURS[name] for name in names]),
        vmin=0, vmax=len(names) - 1, extent=(lo, hi, ups_range[0], ups_range[1]),
    )
    for name, curve in curves.items():
        colour, style = CURVE_STYLES[name]
        axes.plot(curve.eps, curve.ups, label=name, linewidth=1.6, color=colour, linestyle=style)
    if boundaries.families is not None:
        label: str | None = "other stick-slip families"
        for band in boundaries.families.bands:
            for edge in (band.born, band.dies):
                axes.plot(boundaries.families.eps, edge, color="black", linewidth=0.6, label=label)
                label = None
    for k, (e, u) in enumerate(marks, start=1):
        axes.plot(e, u, "k*", markersize=10)
        axes.annotate(f"P{k}", (e, u), textcoords="offset points", xytext=(5, 5))
    shown = sorted(set(codes.ravel().tolist()))
    legend = [Patch(facecolor=REGION_COLOURS[names[c]], edgecolor="grey", label=names[c])
              for c in shown]
    handles, _ = axes.get_legend_handles_labels()
    axes.legend(handles=handles + legend, loc="upper left", fontsize=7)
    axes.set_xlim(lo, hi)
    axes.set_ylim(*ups_range)
    axes.set_xlabel(r"weight on bit $\varepsilon$ (nondimensional)")
    axes.set_ylabel(r"surface torque $\upsilon$ (nondimensional)")
    missing = boundaries.missing_curves
    note = f" (stick-slip not assessed: {', '.join(missing)} missing)" if missing else ""
    axes.set_title(f"Stability boundaries, n = {boundaries.n_pipes}{note}")
    return save_figure(figure, path)
