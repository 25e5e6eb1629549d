"""Cost of the torque-driven stick-slip analysis against the pipe count n (issue 15).

The paper's string (Table 1) with n = 5, 10, 20, 40, 100 pipes at eps = 200, ups searched in
(0.6, 1.2) x mu_sb eps as the boundary files do. For each n, in CPU seconds
(``time.process_time``, robust to other processes on a shared machine):

1. ``limits``: F2 and GR-SL at that eps (``stick_slip_limits``: Hopf, torsional orbits,
   grazing, stick-slip orbits to F2), one sample of a boundary file;
2. ``shoot``: one evaluation of the stick-slip shooting problem (slip segment with its
   ``m + 1`` tangent vectors, stick flow, Jacobian) and its Floquet analysis, at the grazing
   orbit;
3. ``shoot 2e-3``: the same with the slip steps of 2e-3 used before the orbit step
   (``ORBIT_STEP``), the baseline measured in this process, and the ratio.

Then the exponent ``k`` of a power law ``time ~ n^k`` fitted to each column, and (unless
``--skip-diagram``) the n = 20 diagram of issue 15 (ups in [130, 165], eps = 200; goal: under
30 s wall). The machine load is printed before and after.

Usage: ``.venv/bin/python bench/bench_scaling.py [--n 5 10 20 40 100] [--skip-diagram]``
"""

from __future__ import annotations

import os

# one OpenBLAS thread, as the package sets it, before numpy is loaded (here numpy comes
# first: with two threads on two busy cores the n >= 20 rows were 10-20x slower)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from collections.abc import Callable

import numpy as np
from bench_speed_orbits import cpu_seconds

from drillstring_twin.analysis.bifurcation import bifurcation_diagram
from drillstring_twin.analysis.periodic import (
    CommandPath,
    OrbitOptions,
    StickSlipProblem,
    grazing_point,
    grazing_seed,
    stick_slip_limits,
    torsional_branch,
)
from drillstring_twin.model import DEFAULT_STEP, DrillString, ModelParameters

EPS = 200.0
DIAGRAM_GOAL = 30.0


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def _shooting(problem: StickSlipProblem, u: np.ndarray, p: float) -> Callable[[], object]:
    calls = [0]

    def evaluate() -> object:
        calls[0] += 1  # a new parameter each call: not the cached evaluation
        value = p * (1.0 + 1e-13 * calls[0])
        return problem.analyse(u, value, problem.linearise(u, value))

    return evaluate


def _row(n: int, repeat: int) -> tuple[float, float, float, float]:
    """(limits, shoot, shoot at 2e-3, period) CPU seconds of one pipe count."""
    system = DrillString(ModelParameters(n_pipes=n))
    beb = system.params.mu_sb * EPS
    bounds = (0.6 * beb, 1.2 * beb)
    start = time.process_time()
    limits = stick_slip_limits(system, "ups", EPS, bounds)
    limits_cpu = time.process_time() - start
    path = CommandPath("ups", EPS)
    torsional, problem = torsional_branch(system, path, bounds)
    grazing = grazing_point(torsional)
    if grazing is None:
        raise SystemExit(f"n = {n}: no grazing orbit at eps = {EPS:g}")
    seed = grazing_seed(grazing, problem.layout)
    fast = StickSlipProblem(system, path)
    former = StickSlipProblem(system, path, OrbitOptions(max_step=DEFAULT_STEP))
    shoot = cpu_seconds(_shooting(fast, seed.u, seed.p), repeat)
    shoot_former = cpu_seconds(_shooting(former, seed.u, seed.p), repeat)
    period = float(seed.u[-2] + seed.u[-1])
    print(
        f"n = {n:3d} (m = {problem.layout.reduced_size:3d}): limits {limits_cpu:7.2f} s "
        f"(F2 {limits.f2:.6f}, GR-SL {limits.grsl:.6f}); shoot {shoot * 1e3:8.2f} ms, "
        f"at 2e-3 steps {shoot_former * 1e3:8.2f} ms (ratio {shoot_former / shoot:5.2f}); "
        f"period {period:.4f}",
        flush=True,
    )
    return limits_cpu, shoot, shoot_former, period


def _exponent(counts: list[int], seconds: list[float]) -> float:
    """``k`` of the least-squares fit ``log t = k log n + c``."""
    return float(np.polyfit(np.log(counts), np.log(seconds), 1)[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[5, 10, 20, 40, 100])
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--skip-diagram", action="store_true", help="leave out the n = 20 diagram")
    args = parser.parse_args()
    print(f"before: {_load()}")
    _row(1, 1)  # load the compiled kernels (numba cache), as a long-running process would
    rows = [_row(n, args.repeat) for n in args.n]
    if len(args.n) >= 2:
        columns = list(zip(*rows, strict=True))
        names = ("limits", "shoot", "shoot at 2e-3 steps", "period")
        fits = ", ".join(
            f"{name} ~ n^{_exponent(args.n, list(column)):.2f}"
            for name, column in zip(names, columns, strict=True)
        )
        print(f"fitted over n = {args.n}: {fits}")
    if not args.skip_diagram:
        system = DrillString(ModelParameters(n_pipes=20))
        start, cpu = time.perf_counter(), time.process_time()
        diagram = bifurcation_diagram(system, "ups", EPS, (130.0, 165.0))
        elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
        points = sum(len(b.param) for b in diagram.branches)
        print(
            f"n = 20 diagram, ups in [130, 165], eps = {EPS:g}: {elapsed:.2f} s wall, "
            f"{cpu:.2f} s cpu (ratio {elapsed / DIAGRAM_GOAL:.3f} of the {DIAGRAM_GOAL:g} s goal; "
            f"{points} points, {len(diagram.points)} special points)"
        )
    print(f"after:  {_load()}")


if __name__ == "__main__":
    main()
