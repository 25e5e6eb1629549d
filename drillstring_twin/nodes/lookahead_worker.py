"""The advisor's look-ahead worker: predictions and escape plans off the executor's thread.

The node hands the worker a :class:`Job` (the live state, the commands in force, what the
map claims there, and whether an escape plan is wanted) whenever it has a newer one; the
worker keeps only the latest job, so it never falls behind the twin. For each job it runs
:func:`~drillstring_twin.analysis.lookahead.predict` and, when a plan is wanted and none
exists for these commands, :func:`~drillstring_twin.analysis.escape.plan_escape` (a
maneuver the stepper did not confirm is not kept: none is offered then). The
numba kernels release the GIL, so the executor goes on publishing meanwhile, and they run
on one thread here, leaving the other core to the twin and the executor (on the 2-core
reference machine the parallel batches made the advisory's p99 latency 13x and the
simulator's pacing lateness 5x what they are without the look-ahead). Results are
read with :meth:`LookAheadWorker.results`. Nothing here imports ROS.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Hashable
from dataclasses import dataclass

from drillstring_twin.analysis.escape import Maneuver, ManeuverLimits, plan_escape
from drillstring_twin.analysis.lookahead import Prediction, PredictionSettings, predict
from drillstring_twin.model import Commands, DrillString, HybridState, ParameterError
from drillstring_twin.model._jit import kernel_threads


@dataclass(frozen=True)
class Job:
    """One request: predict from ``state`` at ``point``; plan an escape too if ``plan``.

    ``key`` names the commands and string the plan is for (a plan stays valid while the
    key does: the search makes it work from every phase of the current motion)."""

    system: DrillString
    state: HybridState
    point: Commands
    attractors: frozenset[str] | None
    settings: PredictionSettings
    limits: ManeuverLimits
    plan: bool
    key: Hashable
    state_time_s: float


@dataclass(frozen=True)
class Plan:
    """The outcome of a planning run for ``key``: the maneuver, or None with the reason."""

    key: Hashable
    maneuver: Maneuver | None
    reason: str
    compute_s: float


@dataclass(frozen=True)
class Results:
    """What the worker has made so far (None before the first), and how many of each."""

    prediction: Prediction | None
    prediction_job: Job | None
    plan: Plan | None
    planning: bool
    predictions: int
    failures: int
    last_failure: str


class LookAheadWorker:
    """A daemon thread serving the latest :class:`Job` (module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Condition()
        self._job: Job | None = None
        self._stopping = False
        self._prediction: Prediction | None = None
        self._prediction_job: Job | None = None
        self._plan: Plan | None = None
        self._planning = False
        self._predictions = 0
        self._failures = 0
        self._last_failure = ""
        self._thread = threading.Thread(target=self._run, name="lookahead", daemon=True)
        self._thread.start()

    def submit(self, job: Job) -> None:
        """Replace the pending job (if any) by ``job``."""
        with self._lock:
            self._job = job
            self._lock.notify()

    def forget_plan(self) -> None:
        """Drop the current plan (it failed, or the commands moved on)."""
        with self._lock:
            self._plan = None

    def results(self) -> Results:
        """A consistent snapshot of the results."""
        with self._lock:
            return Results(
                self._prediction, self._prediction_job, self._plan, self._planning,
                self._predictions, self._failures, self._last_failure,
            )

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread after its current job."""
        with self._lock:
            self._stopping = True
            self._lock.notify()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        with kernel_threads(1):  # one core for the look-ahead, the other for twin and node
            while True:
                with self._lock:
                    while self._job is None and not self._stopping:
                        self._lock.wait()
                    if self._stopping:
                        return
                    job, self._job = self._job, None
                    assert job is not None
                self._serve(job)

    def _serve(self, job: Job) -> None:
        try:
            prediction = predict(job.system, job.state, job.point, job.settings, job.attractors)
        except (ParameterError, ValueError) as error:
            self._fail(f"prediction failed: {error}")
            return
        with self._lock:
            self._prediction, self._prediction_job = prediction, job
            self._predictions += 1
            wanted = job.plan and (self._plan is None or self._plan.key != job.key)
            self._planning = wanted
        if not wanted:
            return
        started = time.perf_counter()
        try:
            maneuver = plan_escape(
                job.system, job.state, job.point, job.limits, None, job.attractors
            )
            reason = "" if maneuver is not None else (
                "no maneuver within the command limits reaches constant rotation"
            )
            if maneuver is not None and not maneuver.confirmed:  # offered only if confirmed
                maneuver, reason = None, (
                    "the cheapest maneuver found did not pass its check with the stepper"
                )
        except (ParameterError, ValueError) as error:
            maneuver, reason = None, f"planning failed: {error}"
        with self._lock:
            self._plan = Plan(job.key, maneuver, reason, time.perf_counter() - started)
            self._planning = False

    def _fail(self, reason: str) -> None:
        with self._lock:
            self._failures += 1
            self._last_failure = reason
