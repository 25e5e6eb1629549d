"""Boundaries for a pipe count between those of the files: F2 and GR-SL interpolated linearly
in ``1/n``, with an error bound estimated from the files themselves."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..model import DrillString, ParameterError, hopf_friction_slope
from .boundary_closed_form import DEFAULT_CLOSED_FORM_SAMPLES
from .boundary_file import read_boundaries
from .boundary_model import (
    SAMPLE_ABSENT,
    SAMPLE_OK,
    SAMPLE_UNCERTAIN,
    STICK_SLIP_CURVES,
    Boundaries,
    BoundaryCoverageError,
    Interpolation,
    StickSlipSamples,
    closed_form_curves,
)
from .provenance import Provenance

INTERPOLATION_VARIABLE = "1/n"


def _weight(n: int, n_lo: int, n_hi: int) -> float:
    """Weight of the upper file, linear in ``1/n``."""
    return (1.0 / n - 1.0 / n_lo) / (1.0 / n_hi - 1.0 / n_lo)


def _mixed_sample(
    low: Boundaries, high: Boundaries, e: float, weight: float
) -> tuple[str, str, float, float]:
    """``(status, message, F2, GR-SL)`` at ``e`` interpolated between ``low`` and ``high``."""
    windows = []
    for source in (low, high):
        try:
            ends = (source.curve_torque("F2", e), source.curve_torque("GR-SL", e))
            windows.append(("ok", *ends))
        except BoundaryCoverageError as error:
            windows.append((str(error), math.nan, math.nan))
    reasons = [w[0] for w in windows if w[0] != "ok"]
    values = np.array([[w[1], w[2]] for w in windows])
    if reasons:
        return SAMPLE_UNCERTAIN, "; ".join(reasons), math.nan, math.nan
    if np.all(np.isnan(values)):
        return SAMPLE_ABSENT, "absent in both files", math.nan, math.nan
    if np.any(np.isnan(values)):
        message = f"stick-slip exists for only one of n = {low.n_pipes}, {high.n_pipes}"
        return SAMPLE_UNCERTAIN, message, math.nan, math.nan
    mixed = (1.0 - weight) * values[0] + weight * values[1]
    return SAMPLE_OK, "", float(mixed[0]), float(mixed[1])


def _interpolated_samples(
    low: Boundaries, high: Boundaries, n: int, eps_range: tuple[float, float]
) -> StickSlipSamples | None:
    if low.stick_slip is None or high.stick_slip is None:
        return None
    weight = _weight(n, low.n_pipes, high.n_pipes)
    base = low.stick_slip
    keep = (base.eps >= eps_range[0]) & (base.eps <= eps_range[1])
    grid = base.eps[keep]
    rows = [_mixed_sample(low, high, e, weight) for e in grid]
    return StickSlipSamples(
        grid, np.array([r[2] for r in rows]), np.array([r[3] for r in rows]),
        tuple(r[0] for r in rows), tuple(r[1] for r in rows),
        f"interpolated linearly in {INTERPOLATION_VARIABLE} between n = {low.n_pipes} and "
        f"n = {high.n_pipes}",
    )


def _interpolate_pair(low: Boundaries, high: Boundaries, n: int) -> Boundaries:
    eps_range = (max(low.eps_range[0], high.eps_range[0]), min(low.eps_range[1], high.eps_range[1]))
    if not eps_range[0] < eps_range[1]:
        raise BoundaryCoverageError(
            f"the files for n = {low.n_pipes} and n = {high.n_pipes} share no eps range"
        )
    params = low.params.with_pipes(n)
    q_hopf = hopf_friction_slope(DrillString(params))
    dense = np.linspace(*eps_range, DEFAULT_CLOSED_FORM_SAMPLES)
    return Boundaries(
        params, eps_range, q_hopf, closed_form_curves(params, q_hopf, dense),
        _interpolated_samples(low, high, n, eps_range), low.si_scale,
        Provenance.now(
            f"interpolate_boundaries(n = {n}) from n = {low.n_pipes}, {high.n_pipes}", {}
        ),
        Interpolation((low.n_pipes, high.n_pipes), INTERPOLATION_VARIABLE, None, ""),
        low.search_fractions,
    )


def interpolation_error(estimate: Boundaries, direct: Boundaries) -> float:
    """Largest ``|ups|`` difference of F2 and GR-SL between two sets of boundaries for the
    same pipe count, over the samples of ``direct`` where both know the stick-slip window
    (NaN if there are none)."""
    if direct.stick_slip is None or estimate.stick_slip is None:
        return math.nan
    worst = math.nan
    for e in direct.stick_slip.eps:
        if not estimate.eps_range[0] <= e <= estimate.eps_range[1]:
            continue
        for name in STICK_SLIP_CURVES:
            try:
                gap = abs(estimate.curve_torque(name, e) - direct.curve_torque(name, e))
            except BoundaryCoverageError:
                continue
            if np.isfinite(gap):
                worst = gap if math.isnan(worst) else max(worst, gap)
    return worst


def interpolate_boundaries(
    sources: Iterable[Boundaries | str | Path], n: int
) -> Boundaries:
    """Boundaries for ``n`` pipes from files computed for other pipe counts.

    H, F1 and BEB are computed exactly for ``n``; F2 and GR-SL are interpolated linearly in
    ``1/n`` between the two files that bracket ``n``. The error bound (in ``ups``) is the
    largest of the spread between the two bracketing files and the leave-one-out errors:
    each bracketing file with neighbours on both sides interpolated from them and compared
    with itself. It is an estimate measured on the files, not a proof (below n = 5 the
    curves are not monotone in ``n``: n = 3 lies outside the n = 2 and n = 5 curves). A
    file for ``n`` itself is returned as it is. No extrapolation.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"the pipe count must be an integer >= 1, got {n!r}")
    loaded = [s if isinstance(s, Boundaries) else read_boundaries(s) for s in sources]
    if not loaded:
        raise ParameterError("give at least one boundary file")
    reference = loaded[0].params
    for other in loaded[1:]:
        if replace(other.params, n_pipes=reference.n_pipes) != reference:
            raise ParameterError(
                f"the files for n = {reference.n_pipes} and n = {other.n_pipes} were computed "
                "with different model parameters"
            )
    by_pipes = {b.n_pipes: b for b in loaded}
    if n in by_pipes:
        return by_pipes[n]
    counts = sorted(by_pipes)
    if not counts[0] < n < counts[-1]:
        raise BoundaryCoverageError(
            f"n = {n} is outside the pipe counts of the files {counts} (no extrapolation)"
        )
    k = int(np.searchsorted(counts, n))
    n_lo, n_hi = counts[k - 1], counts[k]
    result = _interpolate_pair(by_pipes[n_lo], by_pipes[n_hi], n)
    spread = interpolation_error(by_pipes[n_lo], by_pipes[n_hi])
    errors = [f"spread between n = {n_lo} and {n_hi}: {spread:.4g}"]
    worst = spread
    for j in (k - 1, k):
        if 0 < j < len(counts) - 1:
            left, middle, right = (by_pipes[counts[i]] for i in (j - 1, j, j + 1))
            gap = interpolation_error(_interpolate_pair(left, right, middle.n_pipes), middle)
            errors.append(f"n = {middle.n_pipes} from {left.n_pipes}, {right.n_pipes}: {gap:.4g}")
            if np.isfinite(gap):
                worst = gap if math.isnan(worst) else max(worst, gap)
    note = "largest of: " + "; ".join(errors)
    info = Interpolation(
        (n_lo, n_hi), INTERPOLATION_VARIABLE, None if math.isnan(worst) else worst, note
    )
    return replace(result, interpolation=info)
