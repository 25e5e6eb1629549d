"""Two-parameter stability boundaries in the (eps, ups) plane and their regions (Fig. 8).

This module only gathers the public names of the modules that do the work:
:mod:`.boundary_closed_form` (H, F1, BEB), :mod:`.boundary_model` (the data model and its
queries), :mod:`.boundary_regions` (the region rules), :mod:`.boundary_compute` (F2 and
GR-SL from the periodic orbits), :mod:`.boundary_interpolation` (between pipe counts) and
:mod:`.boundary_plot` (the picture). The file format is in :mod:`.boundary_file`.
"""

from .boundary_closed_form import (
    CLOSED_FORM_CURVES,
    DEFAULT_CLOSED_FORM_SAMPLES,
    beb_torque,
    rotation_branch_torque,
    rotation_threshold,
    stability_slope,
    total_damping,
)
from .boundary_compute import (
    DEFAULT_STICK_SLIP_SAMPLES,
    BoundaryOptions,
    StickSlipOutcome,
    StickSlipTask,
    compute_boundaries,
    compute_boundaries_for_pipes,
    stick_slip_samples,
)
from .boundary_interpolation import (
    INTERPOLATION_VARIABLE,
    interpolate_boundaries,
    interpolation_error,
)
from .boundary_model import (
    CURVE_NAMES,
    DEFAULT_SEARCH_FRACTIONS,
    SAMPLE_ABSENT,
    SAMPLE_FAILED,
    SAMPLE_NOT_COMPUTED,
    SAMPLE_OK,
    SAMPLE_PARTIAL,
    SAMPLE_STATUSES,
    SAMPLE_UNCERTAIN,
    STICK_SLIP_CURVES,
    Boundaries,
    BoundaryCoverageError,
    Curve,
    Interpolation,
    Margin,
    Region,
    StickSlipSamples,
    closed_form_curves,
    region_at,
)
from .boundary_plot import CURVE_STYLES, REGION_COLOURS, plot_boundaries, region_grid
from .boundary_regions import ATTRACTORS, REGION_NAMES, ROTATION, STICK_SLIP, STICKING
from .progress import ProgressCallback
from .provenance import Provenance

__all__ = [
    "ATTRACTORS", "CLOSED_FORM_CURVES", "CURVE_NAMES", "CURVE_STYLES",
    "DEFAULT_CLOSED_FORM_SAMPLES", "DEFAULT_SEARCH_FRACTIONS", "DEFAULT_STICK_SLIP_SAMPLES",
    "INTERPOLATION_VARIABLE", "REGION_COLOURS", "REGION_NAMES", "ROTATION", "SAMPLE_ABSENT",
    "SAMPLE_FAILED", "SAMPLE_NOT_COMPUTED", "SAMPLE_OK", "SAMPLE_PARTIAL", "SAMPLE_STATUSES",
    "SAMPLE_UNCERTAIN", "STICKING", "STICK_SLIP", "STICK_SLIP_CURVES", "Boundaries",
    "BoundaryCoverageError", "BoundaryOptions", "Curve", "Interpolation", "Margin",
    "ProgressCallback", "Provenance", "Region", "StickSlipOutcome", "StickSlipSamples",
    "StickSlipTask", "beb_torque", "closed_form_curves", "compute_boundaries",
    "compute_boundaries_for_pipes", "interpolate_boundaries", "interpolation_error",
    "plot_boundaries", "region_at", "region_grid", "rotation_branch_torque",
    "rotation_threshold", "stability_slope", "stick_slip_samples", "total_damping",
]
