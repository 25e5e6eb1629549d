"""Computation of the Fig. 8 curves: H, F1 and BEB from their closed forms, F2 and GR-SL by
continuing the periodic orbits across ``eps`` samples, as independent parallel tasks.

F2 (fold of cycles) and GR-SL (grazing-sliding) are the ends of the stable stick-slip
window at fixed ``eps``, from the periodic-orbit machinery
(:func:`drillstring_twin.analysis.periodic.stick_slip_limits`, issue 4a).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model import DrillString, ModelParameters, ParameterError, SIScale, hopf_friction_slope
from ..model.parameters import check_non_negative
from . import periodic
from .boundary_closed_form import DEFAULT_CLOSED_FORM_SAMPLES
from .boundary_model import (
    DEFAULT_SEARCH_FRACTIONS,
    SAMPLE_ABSENT,
    SAMPLE_FAILED,
    SAMPLE_NOT_COMPUTED,
    SAMPLE_OK,
    SAMPLE_PARTIAL,
    Boundaries,
    Curve,
    FloatArray,
    StickSlipSamples,
    closed_form_curves,
)
from .parallel import Executor, run_tasks
from .progress import ProgressCallback
from .provenance import Provenance

DEFAULT_STICK_SLIP_SAMPLES = 26

_NUMERICAL_FAILURES = (ArithmeticError, RuntimeError, ValueError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class StickSlipTask:
    """A run of consecutive ``eps`` samples of one pipe count: at each, search F2 and GR-SL
    for ``ups`` in ``fractions x mu_sb eps``."""

    params: ModelParameters
    eps: tuple[float, ...]
    fractions: tuple[float, float]

    def bounds(self, eps: float) -> tuple[float, float]:
        """The ``ups`` search interval at ``eps``."""
        beb = self.params.mu_sb * eps
        return self.fractions[0] * beb, self.fractions[1] * beb


@dataclass(frozen=True)
class StickSlipOutcome:
    """Result of one ``eps`` sample."""

    eps: float
    f2: float
    grsl: float
    status: str
    message: str
    seconds: float


def _outcome(
    task: StickSlipTask, eps: float, limits: periodic.StickSlipLimits, seconds: float
) -> StickSlipOutcome:
    f2 = math.nan if limits.f2 is None else float(limits.f2)
    grsl = math.nan if limits.grsl is None else float(limits.grsl)
    found = not math.isnan(f2), not math.isnan(grsl)
    if all(found):
        return StickSlipOutcome(eps, f2, grsl, SAMPLE_OK, "", seconds)
    bounds = task.bounds(eps)
    if any(found):
        missing = "GR-SL" if found[0] else "F2"
        message = f"{missing} not found for ups in [{bounds[0]:.6g}, {bounds[1]:.6g}]"
        return StickSlipOutcome(eps, f2, grsl, SAMPLE_PARTIAL, message, seconds)
    message = f"no stick-slip cycle for ups in [{bounds[0]:.6g}, {bounds[1]:.6g}]"
    return StickSlipOutcome(eps, math.nan, math.nan, SAMPLE_ABSENT, message, seconds)


def stick_slip_samples(task: StickSlipTask) -> tuple[list[StickSlipOutcome], bool]:
    """F2 and GR-SL along the task's ``eps`` samples (a task for :func:`~.parallel.run_tasks`).

    Uses :func:`.periodic.stick_slip_limits_path`, which starts each grazing orbit from the
    previous one; if that raises, the samples are computed one by one and each failure is
    recorded with its message. Returns the outcomes and whether it was interrupted (then
    the outcomes cover only the first samples).
    """
    system = DrillString(task.params)
    start = time.perf_counter()
    try:
        path = periodic.stick_slip_limits_path(system, "ups", list(task.eps), task.bounds)
    except _NUMERICAL_FAILURES:
        return _one_by_one(task, system)
    each = (time.perf_counter() - start) / max(1, len(path))
    outcomes = [_outcome(task, e, limits, each) for e, limits in zip(task.eps, path, strict=False)]
    return outcomes, len(outcomes) < len(task.eps)


def _one_by_one(task: StickSlipTask, system: DrillString) -> tuple[list[StickSlipOutcome], bool]:
    outcomes: list[StickSlipOutcome] = []
    for eps in task.eps:
        start = time.perf_counter()
        try:
            limits = periodic.stick_slip_limits(system, "ups", eps, task.bounds(eps))
        except KeyboardInterrupt:
            return outcomes, True
        except periodic.OrbitError as error:
            outcomes.append(StickSlipOutcome(
                eps, math.nan, math.nan, SAMPLE_ABSENT, str(error), time.perf_counter() - start
            ))
            continue
        except _NUMERICAL_FAILURES as error:
            outcomes.append(StickSlipOutcome(
                eps, math.nan, math.nan, SAMPLE_FAILED, f"{type(error).__name__}: {error}",
                time.perf_counter() - start,
            ))
            continue
        outcomes.append(_outcome(task, eps, limits, time.perf_counter() - start))
    return outcomes, False


def _check_range(eps_range: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (check_non_negative("eps range", float(e)) for e in eps_range)
    if not lo < hi:
        raise ParameterError(f"the eps range must be increasing, got {eps_range}")
    return lo, hi


@dataclass(frozen=True)
class BoundaryOptions:
    """Sampling and search settings of :func:`compute_boundaries_for_pipes`."""

    closed_form_samples: int = DEFAULT_CLOSED_FORM_SAMPLES
    stick_slip_samples: int = DEFAULT_STICK_SLIP_SAMPLES
    with_stick_slip: bool = True
    search_fractions: tuple[float, float] = DEFAULT_SEARCH_FRACTIONS
    samples_per_task: int = 7  # consecutive eps samples continued from each other in one task

    def __post_init__(self) -> None:
        for name, least in (
            ("closed_form_samples", 2), ("stick_slip_samples", 2), ("samples_per_task", 1)
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"{name} must be an integer >= {least}, got {value!r}")
        low, high = (check_non_negative("search fraction", f) for f in self.search_fractions)
        if not 0.0 < low < high:
            raise ParameterError(
                f"search fractions must satisfy 0 < a < b, got {self.search_fractions}"
            )


@dataclass
class _StickSlipRun:
    """The outcomes of every stick-slip task of one computation, by ``(n, eps)``."""

    outcomes: dict[tuple[int, float], StickSlipOutcome]
    interrupted: bool
    seconds: float


def _run_stick_slip(
    tasks: list[StickSlipTask], total: int, plan: Executor, progress: ProgressCallback | None
) -> _StickSlipRun:
    """Run the tasks; a ``KeyboardInterrupt`` keeps the outcomes received so far."""
    run = _StickSlipRun({}, False, 0.0)
    started = time.perf_counter()
    try:
        if progress is not None:
            progress(0, total, f"{len(tasks)} tasks on {plan.describe()}")
        for index, (rows, stopped) in run_tasks(stick_slip_samples, tasks, plan):
            task = tasks[index]
            for row in rows:
                run.outcomes[task.params.n_pipes, row.eps] = row
                if progress is not None:
                    progress(
                        len(run.outcomes), total,
                        f"n = {task.params.n_pipes}, eps = {row.eps:g}: {row.status}"
                        f" ({row.seconds:.1f} s)",
                    )
            if stopped:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        run.interrupted = True
    run.seconds = time.perf_counter() - started
    return run


def _samples(
    run: _StickSlipRun, n: int, grid: FloatArray, fractions: tuple[float, float]
) -> tuple[StickSlipSamples, float]:
    """The stick-slip samples of pipe count ``n`` and their summed compute seconds."""
    found = [run.outcomes.get((n, float(e))) for e in grid]
    samples = StickSlipSamples(
        grid.copy(),
        np.array([r.f2 if r else math.nan for r in found]),
        np.array([r.grsl if r else math.nan for r in found]),
        tuple(r.status if r else SAMPLE_NOT_COMPUTED for r in found),
        tuple(r.message if r else "" for r in found),
        "analysis.periodic.stick_slip_limits_path(system, 'ups', eps samples, bounds),"
        f" bounds = ({fractions[0]:g}, {fractions[1]:g}) x mu_sb eps",
    )
    return samples, sum(r.seconds for r in found if r is not None)


def compute_boundaries_for_pipes(
    params: ModelParameters,
    pipe_counts: Sequence[int],
    eps_range: tuple[float, float],
    options: BoundaryOptions | None = None,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
    command: str = "",
) -> dict[int, Boundaries]:
    """The curves for every pipe count in ``pipe_counts``, over ``eps_range``.

    The stick-slip samples of all pipe counts are independent tasks run by ``executor``
    (every local core by default, or a Dask cluster). A ``KeyboardInterrupt`` stops the
    computation but keeps every sample already computed: the remaining ones get status
    ``not_computed`` and the provenance says ``interrupted``. With
    ``with_stick_slip=False`` F2 and GR-SL are left out and listed as missing.
    """
    settings = options or BoundaryOptions()
    lo, hi = _check_range(eps_range)
    plan = executor or Executor()
    fractions = (settings.search_fractions[0], settings.search_fractions[1])
    counts = sorted(set(pipe_counts))
    if not counts:
        raise ParameterError("give at least one pipe count")
    family = {n: params.with_pipes(n) for n in counts}
    where = f"{plan.describe()}; load average {os.getloadavg()[0]:.2f} at the start"
    started = time.perf_counter()
    q_hopf: dict[int, float] = {}
    closed: dict[int, dict[str, Curve]] = {}
    dense = np.linspace(lo, hi, settings.closed_form_samples)
    for n, member in family.items():
        q_hopf[n] = hopf_friction_slope(DrillString(member))
        closed[n] = closed_form_curves(member, q_hopf[n], dense)
    closed_seconds = time.perf_counter() - started

    grid = np.linspace(lo, hi, settings.stick_slip_samples)
    size = settings.samples_per_task
    tasks = [
        StickSlipTask(member, tuple(float(e) for e in grid[i : i + size]), fractions)
        for member in family.values()
        for i in range(0, grid.size, size)
    ]
    run = _StickSlipRun({}, False, 0.0)
    if settings.with_stick_slip:
        run = _run_stick_slip(tasks, len(family) * grid.size, plan, progress)

    results = {}
    for n, member in family.items():
        samples, cpu_seconds = None, 0.0
        if settings.with_stick_slip:
            samples, cpu_seconds = _samples(run, n, grid, fractions)
        timing = {
            "closed_form_curves": closed_seconds / len(family),
            "stick_slip_samples_summed": cpu_seconds,
            "stick_slip_wall_all_pipe_counts": run.seconds,
            "total_wall_all_pipe_counts": time.perf_counter() - started,
        }
        results[n] = Boundaries(
            member, (lo, hi), q_hopf[n], closed[n], samples, SIScale(),
            Provenance.now(command, timing, where, run.interrupted),
            search_fractions=fractions,
        )
    return results


def compute_boundaries(
    params: ModelParameters,
    eps_range: tuple[float, float],
    options: BoundaryOptions | None = None,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
    command: str = "",
) -> Boundaries:
    """The curves for ``params.n_pipes`` (see :func:`compute_boundaries_for_pipes`)."""
    found = compute_boundaries_for_pipes(
        params, [params.n_pipes], eps_range, options, executor, progress, command
    )
    return found[params.n_pipes]
