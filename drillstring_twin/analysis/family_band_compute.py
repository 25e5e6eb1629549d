"""Computation of a boundary file's stick-slip families (:mod:`.family_bands`).

1. A census by simulation (:func:`.families.stick_slip_families`) at every point of the
   plan: each eps of ``CensusPlan.eps`` with ups at ``ups_fractions`` of the period-1
   window there (F2 to GR-SL; a fraction below 0 or above 1 lies outside it). Every family
   found is continued along ups at its census eps (:func:`.family_windows.family_window`).
2. The family whose window starts at F2 with one stick phase is the period-1 one; among
   the others, windows at one eps whose two ends agree to :data:`SAME_END` are one family.
3. Every remaining family, and one period-1 cycle (for its period), is tracked over the
   stick-slip samples' eps, up and down from its census eps as two tasks
   (:func:`.family_windows.family_curve`).
4. Where a tracked window is the period-1 window (the tracking slipped onto that family)
   the row is dropped. Two tracks that agree at some eps and differ at others are two
   families, and one of them slipped onto the other's: the rows where they agree stay
   with the track whose census eps is nearer. Tracks that agree wherever both found a
   family, and somewhere, are one band.

The census is a lower bound: a family no start reaches is not found.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model import DrillString, ModelParameters, OperatingPoint, ParameterError
from .boundary_model import Boundaries, StickSlipSamples
from .families import FamilySettings, StickSlipCycle, stick_slip_families
from .family_bands import CensusPlan, FamilyBand, FamilyBands
from .family_windows import family_curve, family_window
from .parallel import Executor, run_tasks
from .progress import ProgressCallback
from .provenance import Provenance

SAME_END = 1e-4
"""Relative agreement of two windows' ends (and of a window's lower end with F2) that
makes them one family's."""

DEFAULT_CENSUS_FRACTIONS = (-0.1, 0.1, 0.25, 0.45, 0.7)
"""ups of the census points, as fractions of the period-1 window at their eps: the
whole-string families lie in its lower half and can reach below F2."""


CENSUS_EVERY = 5
"""Default census: at every 5th eps sample of F2 and GR-SL."""


def default_census_eps(samples_eps: np.ndarray[Any, Any]) -> tuple[float, ...]:
    """Every :data:`CENSUS_EVERY`-th eps sample, the last one included."""
    chosen = list(samples_eps[::CENSUS_EVERY])
    if chosen[-1] != samples_eps[-1]:
        chosen.append(samples_eps[-1])
    return tuple(float(e) for e in chosen)


@dataclass(frozen=True)
class CensusPointTask:
    """The census at one point and the window along ups of every family found."""

    params: ModelParameters
    point: OperatingPoint
    starts: int
    settings: FamilySettings
    ups_bounds: tuple[float, float]


@dataclass(frozen=True)
class Candidate:
    """A family found at a census point, with its window along ups there."""

    cycle: StickSlipCycle
    born: float
    dies: float


def census_candidates(task: CensusPointTask) -> tuple[list[Candidate], list[str]]:
    """The families of the census at ``task.point`` that could be continued, and the
    reasons of those that could not."""
    system = DrillString(task.params)
    census = stick_slip_families(system, task.point, task.starts, task.settings)
    found, failures = [], []
    for cycle in census.families:
        result = family_window(system, cycle, "ups", task.ups_bounds)
        if result.window is None:
            failures.append(f"eps {task.point.eps:g}, ups {task.point.ups:g}, period "
                            f"{cycle.period:.5g}: {result.error}")
        else:
            found.append(Candidate(cycle, result.window.low.value, result.window.high.value))
    return found, failures


@dataclass(frozen=True)
class TrackTask:
    """A family tracked from its census eps to ``eps_values`` (all on one side of it)."""

    params: ModelParameters
    candidate: Candidate
    eps_values: tuple[float, ...]
    ups_bounds: tuple[float, float]


TrackedRow = tuple[float, float, str, float, str, float]
"""``(eps, born, born_kind, dies, dies_kind, period)`` of a tracked family; NaN and "" where
it was not found."""
EMPTY_ROW: TrackedRow = (math.nan, math.nan, "", math.nan, "", math.nan)


def tracked_rows(task: TrackTask) -> list[TrackedRow]:
    """The family's window at its census eps and at every eps of the task."""
    system = DrillString(task.params)
    start = family_window(system, task.candidate.cycle, "ups", task.ups_bounds)
    rows = []
    for row in family_curve(system, start, task.eps_values, task.ups_bounds):
        window = row.window
        if window is None:
            rows.append((row.eps, *EMPTY_ROW[1:]))
        else:
            rows.append((row.eps, window.low.value, window.low.kind, window.high.value,
                         window.high.kind, row.middle_period))
    return rows


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= SAME_END * max(abs(a), abs(b))


def _is_primary(candidate: Candidate, samples: StickSlipSamples) -> bool:
    window = samples.window(candidate.cycle.point.eps)
    return (
        window is not None and candidate.cycle.stick_phases == 1
        and _same(candidate.born, window[0])
    )


def census_points(samples: StickSlipSamples, plan: CensusPlan) -> list[OperatingPoint]:
    """The census points of ``plan`` (eps without a period-1 window are skipped)."""
    points = []
    for eps in plan.eps:
        window = samples.window(eps)
        if window is None:
            continue
        low, high = window
        points += [OperatingPoint(ups=low + f * (high - low), eps=eps) for f in plan.ups_fractions]
    return points


def _distinct(candidates: Iterable[Candidate]) -> list[Candidate]:
    """One candidate per family among candidates of one eps (the one most starts reached)."""
    kept: list[Candidate] = []
    for candidate in sorted(candidates, key=lambda c: -c.cycle.starts):
        if not any(
            k.cycle.point.eps == candidate.cycle.point.eps and _same(k.born, candidate.born)
            and _same(k.dies, candidate.dies) for k in kept
        ):
            kept.append(candidate)
    return kept


@dataclass(eq=False)
class _Track:
    """The rows of one tracked family, by eps."""

    candidate: Candidate
    rows: dict[float, TrackedRow]

    def comparison(self, other: _Track) -> tuple[list[float], list[float]]:
        """The eps where both tracks found a family: where they agree, where they do not."""
        agree: list[float] = []
        differ: list[float] = []
        for eps, row in self.rows.items():
            theirs = other.rows.get(eps)
            if theirs is None or math.isnan(row[1]) or math.isnan(theirs[1]):
                continue
            same = _same(row[1], theirs[1]) and _same(row[3], theirs[3])
            (agree if same else differ).append(eps)
        return agree, differ

    def distance(self, eps: float) -> float:
        """How far ``eps`` is from this track's census eps."""
        return abs(self.candidate.cycle.point.eps - eps)


def _without_jumps(tracks: list[_Track]) -> list[_Track]:
    """The tracks without the rows where one has stepped onto another's family.

    Two tracks that agree at some eps and differ at others are two families, one of which
    the tracking followed onto the other (a family that moves fast or ends between two eps
    samples): where they agree, the row stays with the track whose census eps is nearer
    (the one with more starts where both are as near) and the other loses it.
    """
    kept = [_Track(t.candidate, dict(t.rows)) for t in tracks]
    for i, first in enumerate(kept):
        for second in kept[i + 1 :]:
            agree, differ = first.comparison(second)
            if not (agree and differ):
                continue
            for eps in agree:
                ranks = [(t.distance(eps), -t.candidate.cycle.starts) for t in (first, second)]
                del (second if ranks[0] <= ranks[1] else first).rows[eps]
    return kept


def _merged(tracks: list[_Track], grid: list[float]) -> list[_Track]:
    """Tracks of one family (they agree wherever both found one, and somewhere) are one
    band, after :func:`_without_jumps`: at each eps the row of the member whose census eps
    is nearest (among those that found the family there)."""
    tracks = _without_jumps(tracks)
    groups: list[list[_Track]] = []
    for track in tracks:
        joined = [g for g in groups if any(track.comparison(m)[0] for m in g)]
        groups = [g for g in groups if not any(g is j for j in joined)]  # by identity
        groups.append([track] + [m for g in joined for m in g])
    merged = []
    for group in groups:
        rows = {}
        for eps in grid:
            found = [m for m in group if eps in m.rows and not math.isnan(m.rows[eps][1])]
            if found:
                rows[eps] = min(found, key=lambda m: m.distance(eps)).rows[eps]
        best = max(group, key=lambda m: m.candidate.cycle.starts)
        merged.append(_Track(best.candidate, rows))
    return merged


def _band(track: _Track, grid: list[float]) -> FamilyBand:
    rows = [track.rows.get(eps, EMPTY_ROW) for eps in grid]
    cycle = track.candidate.cycle
    return FamilyBand(
        cycle.stick_phases, cycle.point.eps, cycle.point.ups,
        np.array([r[1] for r in rows]), np.array([r[3] for r in rows]),
        tuple(r[2] for r in rows), tuple(r[4] for r in rows), np.array([r[5] for r in rows]),
    )


def _off_primary(track: _Track, samples: StickSlipSamples) -> _Track:
    """``track`` without the rows where its window is the period-1 one."""
    kept = {}
    for eps, row in track.rows.items():
        window = samples.window(eps)
        if not (window is not None and _same(row[1], window[0])):
            kept[eps] = row
    return _Track(track.candidate, kept)


def _run_census(
    tasks: list[CensusPointTask], runner: Executor, progress: ProgressCallback | None
) -> tuple[list[Candidate], list[str]]:
    """Every candidate of the census tasks, and why families could not be continued."""
    candidates: list[Candidate] = []
    failures: list[str] = []
    for done, (_, (found, failed)) in enumerate(run_tasks(census_candidates, tasks, runner), 1):
        candidates += found
        failures += failed
        if progress is not None:  # the census is the first half of the bar
            progress(done, 2 * len(tasks), f"census {done}/{len(tasks)}: {len(found)} families")
    return candidates, failures


def _run_tracking(
    chosen: list[Candidate], params: ModelParameters, grid: list[float],
    ups_bounds: tuple[float, float], runner: Executor, progress: ProgressCallback | None,
    census_count: int,
) -> list[_Track]:
    """Each chosen candidate tracked over ``grid``, up and down from its census eps (two
    tasks), in the order of ``chosen``."""
    tasks = [
        TrackTask(params, candidate, tuple(side), ups_bounds)
        for candidate in chosen
        for side in ([e for e in grid if e > candidate.cycle.point.eps],
                     [e for e in grid if e < candidate.cycle.point.eps])
    ]
    tracks = [_Track(c, {}) for c in chosen]
    for done, (index, rows) in enumerate(run_tasks(tracked_rows, tasks, runner), start=1):
        tracks[index // 2].rows.update({row[0]: row for row in rows})
        if progress is not None:  # the second half of the bar
            progress(census_count + done * census_count // len(tasks), 2 * census_count,
                     f"tracked {done}/{len(tasks)}")
    return tracks


def compute_family_bands(
    boundaries: Boundaries,
    plan: CensusPlan,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
    command: str = "",
) -> FamilyBands:
    """The stick-slip families of ``boundaries`` (which must have their F2/GR-SL samples)
    found at the census points of ``plan`` (module docstring)."""
    samples = boundaries.stick_slip
    if samples is None:
        raise ParameterError("the families need the F2/GR-SL samples of the boundaries")
    unknown = [e for e in plan.eps if e not in samples.eps]
    if unknown:
        raise ParameterError(f"census eps {unknown} are not stick-slip samples of the file")
    runner = executor or Executor()
    started = time.perf_counter()
    where = f"{runner.describe()}; load average {os.getloadavg()[0]:.2f} at the start"
    grid = [float(e) for e in samples.eps]
    mu, fractions = boundaries.params.mu_sb, boundaries.search_fractions
    ups_bounds = (fractions[0] * mu * grid[0], fractions[1] * mu * grid[-1])
    settings = FamilySettings(transient_periods=plan.transient_periods)
    census_tasks = [
        CensusPointTask(boundaries.params, point, plan.starts, settings, ups_bounds)
        for point in census_points(samples, plan)
    ]
    candidates, failures = _run_census(census_tasks, runner, progress)
    census_seconds = time.perf_counter() - started

    primary = [c for c in candidates if _is_primary(c, samples)]
    chosen = _distinct(c for c in candidates if not _is_primary(c, samples))
    if primary:  # the period-1 cycle nearest the middle of the eps range, for its period
        middle = 0.5 * (grid[0] + grid[-1])
        chosen.append(min(primary, key=lambda c: abs(c.cycle.point.eps - middle)))
    tracks = _run_tracking(
        chosen, boundaries.params, grid, ups_bounds, runner, progress, len(census_tasks)
    )
    primary_rows = tracks.pop().rows if primary else {}  # appended last to chosen
    bands = [
        _band(track, grid)
        for track in _merged([_off_primary(t, samples) for t in tracks], grid)
        if track.rows
    ]
    bands.sort(key=lambda b: (float(np.nanmedian(b.period)), b.census_eps, b.census_ups))
    primary_period = np.array([primary_rows.get(e, EMPTY_ROW)[5] for e in grid])
    timing = {
        "census_wall": census_seconds,
        "tracking_wall": time.perf_counter() - started - census_seconds,
    }
    method = (
        "analysis.families.stick_slip_families at the census points, each family continued "
        "along ups (analysis.family_windows.family_window) and tracked over the eps samples "
        "(family_curve); tracks that agree to 1e-4 wherever both found a family merged, where "
        "they agree at some eps and differ at others the track with the nearer census eps "
        "keeps the agreeing rows"
        + (f"; not continued: {'; '.join(failures)}" if failures else "")
    )
    return FamilyBands(
        np.array(grid), primary_period, tuple(bands), plan, method,
        Provenance.now(command, timing, where),
    )
