"""Benchmark of the one-parameter bifurcation analysis (issue 4a).

1. The whole Fig. 4 diagram (n = 1, ups = 129.42, eps in [150, 195]: equilibria, torsional
   and stick-slip branches, all special points). Goal: under 10 s.
2. The whole Fig. 6 diagram (n = 10, ups = 140, eps in [150, 230]). Goal: under 30 s.
3. The Fig. 7 diagram (n = 10, eps = 180, ups in [115, 150]); no goal, reported.
4. F2 and GR-SL along eps in [150, 400] for n = 10 (``stick_slip_limits_path``, the
   periodic-orbit part of the Fig. 8 curves, one core). Goal for the whole Fig. 8: 300 s.

Each line prints the wall-clock and CPU time and the wall-clock ratio to the goal (< 1 meets
it). The machine load is
printed before and after. Usage::

    .venv/bin/python bench/bench_analysis.py [--samples 26] [--skip-fig8]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from drillstring_twin.analysis.bifurcation import PAPER_CASES, bifurcation_diagram, checked_value
from drillstring_twin.analysis.periodic import stick_slip_limits_path
from drillstring_twin.model import DrillString, ModelParameters

GOALS = {"Fig. 4": 10.0, "Fig. 6": 30.0}
FIG8_GOAL = 300.0


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=26, help="eps samples for item 4")
    parser.add_argument("--skip-fig8", action="store_true", help="leave out item 4")
    args = parser.parse_args()
    print(f"before: {_load()}")
    # load the compiled kernels once (numba cache), as a long-running process would have
    DrillString(ModelParameters(n_pipes=1))
    bifurcation_diagram(DrillString(ModelParameters(n_pipes=1)), "eps", 129.42, (175.0, 176.0))
    for case in PAPER_CASES:
        system = DrillString(ModelParameters(n_pipes=case.n_pipes))
        start, cpu = time.perf_counter(), time.process_time()
        diagram = bifurcation_diagram(system, case.vary, case.fixed, case.bounds)
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
        values = ", ".join(
            f"{kind} {value:.3f}" if (value := checked_value(diagram, kind)) is not None
            else f"{kind} missing"
            for kind in case.checked
        )
        goal = GOALS.get(case.figure)
        ratio = f"ratio {elapsed / goal:.3f} of {goal:g} s" if goal else "no goal"
        points = sum(len(b.param) for b in diagram.branches)
        print(
            f"{case.figure} diagram: {elapsed:7.2f} s wall, {cpu:6.2f} s cpu  "
            f"({ratio}; {points} points; {values})"
        )
    if not args.skip_fig8:
        system = DrillString(ModelParameters(n_pipes=10))
        eps = np.linspace(150.0, 400.0, args.samples)
        start, cpu = time.perf_counter(), time.process_time()
        limits = stick_slip_limits_path(
            system, "ups", list(eps), lambda e: (0.55 * e, 0.85 * e)
        )
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
        found = sum(1 for f2, grsl in limits if f2 is not None and grsl is not None)
        print(
            f"Fig. 8 F2 + GR-SL, n = 10, {args.samples} eps in [150, 400]: {elapsed:7.2f} s "
            f"wall, {cpu:6.2f} s cpu "
            f"(ratio {elapsed / FIG8_GOAL:.3f} of {FIG8_GOAL:g} s; both found at {found})"
        )
    print(f"after:  {_load()}")


if __name__ == "__main__":
    main()
