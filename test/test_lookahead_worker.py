"""The advisor's look-ahead worker without ROS: a job gives a prediction and, when asked,
an escape plan for the job's commands; failures are counted, not raised."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from drillstring_twin.analysis.escape import ManeuverLimits
from drillstring_twin.analysis.lookahead import PredictionSettings
from drillstring_twin.model import HybridState, OperatingPoint, drill_string, sticking_state
from drillstring_twin.nodes.lookahead_worker import Job, LookAheadWorker, Results

FIG4 = OperatingPoint(ups=129.42, eps=170.0)  # tristable (Fig. 4 sweep, 1 pipe)
SYSTEM = drill_string(1)
SETTINGS = PredictionSettings(horizon=10.0, horizon_limit=100.0, members=16)
LIMITS = ManeuverLimits(max_ups=800.0, min_eps=0.0, max_setpoint=0.0, max_duration=10.0)


@pytest.fixture
def worker() -> Iterator[LookAheadWorker]:
    running = LookAheadWorker()
    try:
        yield running
    finally:
        running.stop()


def _job(state: HybridState, plan: bool, limits: ManeuverLimits = LIMITS) -> Job:
    return Job(SYSTEM, state, FIG4, None, SETTINGS, limits, plan, ("fig4", limits), 1.0)


def _wait(worker: LookAheadWorker, done: Callable[[Results], bool]) -> Results:
    deadline = time.monotonic() + 120.0  # a bound for a broken worker, not a speed test
    while not done(results := worker.results()):
        assert time.monotonic() < deadline, "the worker did not get there"
        time.sleep(0.01)
    return results


def test_a_job_gives_a_prediction_and_a_plan_for_its_commands(worker: LookAheadWorker) -> None:
    worker.submit(_job(sticking_state(SYSTEM, FIG4.ups), plan=True))
    results = _wait(worker, lambda r: r.plan is not None)
    assert results.prediction is not None and results.prediction.predicted_attractor == (
        "bit_sticking")
    assert results.predictions == 1 and results.failures == 0 and not results.planning
    assert results.plan is not None and results.plan.key == ("fig4", LIMITS)
    maneuver = results.plan.maneuver
    assert maneuver is not None and maneuver.confirmed, results.plan.reason
    assert results.plan.compute_s > 0.0
    worker.submit(_job(sticking_state(SYSTEM, FIG4.ups), plan=True))  # same key: no replan
    results = _wait(worker, lambda r: r.predictions == 2)
    assert results.plan is not None and results.plan.maneuver == maneuver
    worker.forget_plan()
    assert worker.results().plan is None


def test_no_maneuver_within_tight_limits_is_a_reason_not_an_error(
    worker: LookAheadWorker,
) -> None:
    tight = ManeuverLimits(max_ups=FIG4.ups + 1e-3, min_eps=FIG4.eps - 1e-3, max_setpoint=0.0,
                           max_duration=0.01)
    worker.submit(_job(sticking_state(SYSTEM, FIG4.ups), plan=True, limits=tight))
    results = _wait(worker, lambda r: r.plan is not None)
    assert results.plan is not None and results.plan.maneuver is None
    assert results.plan.reason.startswith("no maneuver within the command limits")


def test_a_state_of_another_string_is_counted_as_a_failure(worker: LookAheadWorker) -> None:
    wrong = HybridState(np.zeros(3), sticking_state(SYSTEM, FIG4.ups).mode)
    worker.submit(_job(wrong, plan=True))
    results = _wait(worker, lambda r: r.failures == 1)
    assert results.prediction is None and results.plan is None
    assert results.last_failure.startswith("prediction failed: ")
