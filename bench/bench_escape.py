"""Benchmark of the escape planner (issue 13): ``analysis.escape.plan_escape`` with its default
settings, timed against one 64-member, 60-s look-ahead prediction (``analysis.lookahead.
predict``, horizon limit 6 T_slow) from the same state, in the same process, per pipe count.

Cases: n = 1 from the sticking equilibrium of the Fig. 4 sweep (ups 129.42, eps 170,
tristable); n = 10 and 20 from stick-slip at P1 of Fig. 8 (ups 168, eps 235), reached from
the slice start (w0 = 2, s = 0.3) after five T_slow. Limits: torque up to twice the
command, WOB down to 0, pulses up to 2 T_slow. Printed per case: the maneuver, its cost,
whether the stepper confirmed it, the median wall time of plan (on one thread, the
default ``serial``) and of prediction (numba's threads) over ``--repeats`` runs (after one
warm-up) and their ratio; the machine's load beside them.

    .venv/bin/python bench/bench_escape.py [--pipes 1 10 20] [--repeats 3] [--json -]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from drillstring_twin.analysis.basins import slice_states, slowest_stick_period
from drillstring_twin.analysis.escape import ManeuverLimits, plan_escape
from drillstring_twin.analysis.lookahead import PredictionSettings, predict
from drillstring_twin.model import (
    HybridState,
    Mode,
    OperatingPoint,
    SIScale,
    advance_batch,
    classify,
    drill_string,
    simulate,
    sticking_state,
)

SCALE = SIScale()


def _case(n_pipes: int) -> tuple[Any, HybridState, OperatingPoint, str]:
    system = drill_string(n_pipes)
    if n_pipes == 1:
        point = OperatingPoint(ups=129.42, eps=170.0)
        return system, sticking_state(system, point.ups), point, "sticking (Fig. 4, eps 170)"
    point = OperatingPoint(ups=168.0, eps=235.0)
    period = slowest_stick_period(system)
    states, modes = slice_states(system, point, np.array([2.0]), np.array([0.3]))
    result = advance_batch(system, states, modes, point, 5.0 * period)
    state = HybridState(result.y[0], Mode(int(result.mode[0])))
    window = simulate(system, state, point, 2.0 * period, period / 400)
    regime = classify(window.bit_speed, period / 400).regime.value
    return system, state, point, f"{regime} (P1)"


def _median_time(repeats: int, run: Any) -> tuple[float, Any]:
    run()  # warm-up: compiled kernels, cached certificates
    times, value = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        value = run()
        times.append(time.perf_counter() - started)
    return statistics.median(times), value


def bench(n_pipes: int, repeats: int) -> dict[str, Any]:
    """One case: the maneuver, the timings and their ratio."""
    system, state, point, start = _case(n_pipes)
    period = slowest_stick_period(system)
    limits = ManeuverLimits(2.0 * point.ups, 0.0, 0.0, 2.0 * period)
    plan_s, maneuver = _median_time(repeats, lambda: plan_escape(system, state, point, limits))
    settings = PredictionSettings(horizon=SCALE.time_from_si(60.0), horizon_limit=6.0 * period)
    predict_s, _ = _median_time(repeats, lambda: predict(system, state, point, settings))
    return {
        "n_pipes": n_pipes,
        "start": start,
        "maneuver": None if maneuver is None else maneuver.describe(SCALE),
        "kind": None if maneuver is None else maneuver.kind,
        "cost": None if maneuver is None else maneuver.cost,
        "confirmed": None if maneuver is None else maneuver.confirmed,
        "plan_s": plan_s,
        "predict_s": predict_s,
        "ratio_plan_to_predict": plan_s / predict_s,
        "load": os.getloadavg()[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pipes", type=int, nargs="+", default=[1, 10, 20])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON ('-': stdout)")
    args = parser.parse_args()
    if args.repeats < 1 or any(n < 1 for n in args.pipes):
        parser.error("--repeats and --pipes must be >= 1")
    rows = []
    for n_pipes in args.pipes:
        row = bench(n_pipes, args.repeats)
        rows.append(row)
        print(f"n = {n_pipes:2d} from {row['start']}: {row['maneuver']} (cost {row['cost']}, "
              f"confirmed {row['confirmed']}); plan {row['plan_s']:.3f} s, prediction "
              f"{row['predict_s']:.3f} s, ratio {row['ratio_plan_to_predict']:.1f}; "
              f"load {row['load']:.2f}", file=sys.stderr)
    if args.json == "-":
        json.dump(rows, sys.stdout, indent=1)
        sys.stdout.write("\n")
    elif args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
