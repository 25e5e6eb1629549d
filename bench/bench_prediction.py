"""Benchmark of the look-ahead prediction (issue 13): wall time of an ensemble against n.

Target (issue 13): 64 members over a 60 s horizon for n = 10 in under 50 ms of wall time
on this 2-core machine. For the paper's string with n pipes (``drill_string(n)``) at the
P1 point of Fig. 8 (``ups = 168, eps = 235``; the shipped boundary file of every n here
claims stick-slip, constant rotation and bit sticking there), :func:`analysis.lookahead.
predict` runs with 64 members, the truth check's noise (twists 1e-3, speeds 1e-2) and a
60 s horizon, from

* a stick-slip state (a start of the basin slice that simulation takes into stick-slip,
  advanced 20 ``T_slow`` onto its cycle) and from the stable rotation ``x_c``, both with
  ``horizon_limit = horizon`` (no member followed past 60 s);
* the same stick-slip state with the 600 s horizon limit of the twin;
* and, as the work the target names, one ``advance_batch`` of the 64 members over the full
  60 s (no member decided early).

Printed: the median wall time of ``--repeats`` runs (after a warm-up, which compiles the
numba kernels) in ms; its ratio to a baseline measured in the same process, one
trajectory advanced 60 s with n = 10 (``advance_batch`` of one state); the exponent ``b``
of a least-squares fit ``time ~ n^b``; whether n = 10 meets 50 ms (information, not an
assertion: the machine is shared); and the load.

    .venv/bin/python bench/bench_prediction.py [--pipes 1 5 10 20 40] [--repeats 7]
        [--json -]

``--json -`` writes only JSON to standard output (the table goes to standard error).
Exit codes: 0 done, 2 bad arguments, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drillstring_twin.analysis.basins import slice_states, slowest_stick_period
from drillstring_twin.analysis.lookahead import PredictionSettings, ensemble, predict
from drillstring_twin.model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    SIScale,
    advance_batch,
    drill_string,
    stable_rotation,
)

POINT = OperatingPoint(ups=168.0, eps=235.0)  # P1 of Fig. 8
MEMBERS = 64
TARGET_MS = 50.0  # issue 13, n = 10
SCALE = SIScale()
HORIZON = SCALE.time_from_si(60.0)
LIMIT = SCALE.time_from_si(600.0)
NOISE = {"twist_noise": 1e-3, "speed_noise": 1e-2}
SETTLE_PERIODS = 20.0  # T_slow onto the stick-slip cycle
SLICE_SPEEDS = (0.3, 0.1, 0.5, 0.7)  # times w_c: tried in turn for a stick-slip start
SLICE_TWISTS = (0.3, 0.8, 0.0)


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def machine_load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def stick_slip_state(system: DrillString) -> HybridState:
    """A state on the stick-slip cycle at P1: the first slice start whose bit stops at
    least twice in each of two windows of 3 ``T_slow`` after 20 ``T_slow``."""
    rotation = stable_rotation(system, POINT)
    assert rotation is not None
    speeds = np.repeat(np.array(SLICE_SPEEDS) * rotation.speed, len(SLICE_TWISTS))
    twists = np.tile(np.array(SLICE_TWISTS), len(SLICE_SPEEDS))
    states, modes = slice_states(system, POINT, speeds, twists)
    period = slowest_stick_period(system)
    settled = advance_batch(system, states, modes, POINT, SETTLE_PERIODS * period)
    first = advance_batch(system, settled.y, settled.mode, POINT, 3.0 * period)
    last = advance_batch(system, first.y, first.mode, POINT, 3.0 * period)
    stops = int(EventKind.STOP)
    cycling = (first.event_counts[:, stops] >= 2) & (last.event_counts[:, stops] >= 2)
    if not np.any(cycling):
        raise RuntimeError(f"no slice start reached stick-slip with n = {system.params.n_pipes}")
    k = int(np.argmax(cycling))
    return HybridState(last.y[k], Mode(int(last.mode[k])))


def median_ms(run: Callable[[], object], repeats: int) -> float:
    """Median wall time in ms of ``repeats`` calls, after one warm-up call."""
    run()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(1e3 * (time.perf_counter() - started))
    return statistics.median(times)


def baseline_ms(repeats: int) -> float:
    """One trajectory advanced 60 s with n = 10 (at P1, from the stable rotation)."""
    system = drill_string(10)
    rotation = stable_rotation(system, POINT)
    assert rotation is not None
    states, modes = rotation.state.y[None, :], np.array([int(rotation.state.mode)])
    return median_ms(lambda: advance_batch(system, states, modes, POINT, HORIZON), repeats)


def bench_pipes(n: int, repeats: int) -> dict[str, float | str]:
    """The cases of the module docstring for ``n`` pipes (ms, and what the predictions said)."""
    system = drill_string(n)
    rotation = stable_rotation(system, POINT)
    assert rotation is not None
    cycling = stick_slip_state(system)
    fixed = PredictionSettings(horizon=HORIZON, members=MEMBERS, **NOISE)
    limited = PredictionSettings(horizon=HORIZON, horizon_limit=LIMIT, members=MEMBERS, **NOISE)
    row: dict[str, float | str] = {"n": n}
    for name, state, settings in (("stick_slip", cycling, fixed), ("rotation", rotation.state,
                                  fixed), ("stick_slip_limit_600s", cycling, limited)):
        row[f"{name}_ms"] = median_ms(lambda s=state, t=settings: predict(system, s, POINT, t),
                                      repeats)
        prediction = predict(system, state, POINT, settings)
        row[f"{name}_predicted"] = str(prediction.predicted_attractor)
        row[f"{name}_followed_s"] = SCALE.time_to_si(prediction.horizon)
    members, modes = ensemble(system, cycling, fixed)
    row["full_batch_ms"] = median_ms(
        lambda: advance_batch(system, members, modes, POINT, HORIZON, fixed.max_step), repeats
    )
    return row


def exponent(pipes: list[int], times: list[float]) -> float:
    """``b`` of the least-squares fit ``log t = a + b log n``."""
    if len(pipes) < 2:
        return math.nan
    slope, _ = np.polyfit(np.log(pipes), np.log(times), 1)
    return float(slope)


CASES = ("stick_slip", "rotation", "stick_slip_limit_600s", "full_batch")


def report(summary: dict[str, object]) -> str:
    rows = summary["rows"]
    assert isinstance(rows, list)
    base = float(summary["baseline_ms"])  # type: ignore[arg-type]
    lines = [
        f"look-ahead prediction, {MEMBERS} members, 60 s horizon, P1 (ups 168, eps 235); "
        f"median of {summary['repeats']} runs, wall ms [x baseline: one trajectory, n = 10, "
        f"60 s = {base:.3f} ms]",
        f"{'n':>4} | {'stick-slip':>17} | {'rotation':>17} | {'stick-slip, 600 s':>17} "
        f"{'followed':>9} | {'64 x 60 s batch':>17}",
    ]
    for row in rows:
        cells = [f"{row[f'{c}_ms']:8.2f} [{row[f'{c}_ms'] / base:6.1f}]" for c in CASES]
        lines.append(f"{row['n']:>4} | {cells[0]:>17} | {cells[1]:>17} | {cells[2]:>17} "
                     f"{row['stick_slip_limit_600s_followed_s']:>8.0f}s | {cells[3]:>17}")
    exponents = summary["exponents"]
    assert isinstance(exponents, dict)
    lines.append("fitted exponent b of time ~ n^b: " + ", ".join(
        f"{c} {b:.2f}" for c, b in exponents.items()))
    lines.append("predicted: " + "; ".join(
        f"n={row['n']}: {row['stick_slip_predicted']} / {row['rotation_predicted']}"
        for row in rows))
    target = summary["n10_target"]
    if isinstance(target, dict):
        lines.append(
            f"target n = 10 under {TARGET_MS:g} ms: stick-slip {target['stick_slip_ms']:.1f} ms, "
            f"rotation {target['rotation_ms']:.1f} ms, full 64 x 60 s batch "
            f"{target['full_batch_ms']:.1f} ms: {'met' if target['met'] else 'NOT met'} "
            "(information; the machine is shared)"
        )
    lines.append(f"{summary['load_before']} (before), {summary['load_after']} (after)")
    return "\n".join(lines)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pipes", type=int, nargs="+", default=[1, 5, 10, 20, 40])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", metavar="FILE", help="write the summary as JSON ('-': stdout)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or any(n < 1 for n in args.pipes):
        parser.error("--repeats and --pipes must be >= 1")
    return args


def run(args: argparse.Namespace) -> dict[str, object]:
    load_before = machine_load()
    log(f"bench_prediction: n = {args.pipes}, {args.repeats} repeats; {load_before}")
    base = baseline_ms(args.repeats)
    rows = []
    for n in args.pipes:
        rows.append(bench_pipes(n, args.repeats))
        log(f"  n = {n} done")
    pipes = [int(row["n"]) for row in rows]
    exponents = {c: exponent(pipes, [float(row[f"{c}_ms"]) for row in rows]) for c in CASES}
    n10 = next((row for row in rows if row["n"] == 10), None)
    target: dict[str, object] | None = None
    if n10 is not None:
        worst = max(float(n10["stick_slip_ms"]), float(n10["rotation_ms"]),
                    float(n10["full_batch_ms"]))
        target = {"stick_slip_ms": n10["stick_slip_ms"], "rotation_ms": n10["rotation_ms"],
                  "full_batch_ms": n10["full_batch_ms"], "target_ms": TARGET_MS,
                  "met": worst < TARGET_MS}
    return {
        "members": MEMBERS, "horizon_s": 60.0, "horizon_limit_s": 600.0,
        "point": {"ups": POINT.ups, "eps": POINT.eps}, "repeats": args.repeats,
        "baseline": "advance_batch of one trajectory, n = 10, 60 s", "baseline_ms": base,
        "rows": rows, "exponents": exponents, "n10_target": target,
        "load_before": load_before, "load_after": machine_load(),
    }


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        summary = run(args)
    except KeyboardInterrupt:
        log("bench_prediction: interrupted")
        return 130
    log(report(summary))
    if args.json == "-":
        json.dump(summary, sys.stdout, indent=1)
        sys.stdout.write("\n")
    elif args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
