"""Benchmark of the two-parameter analysis (issue 4b): Fig. 8 curves and basins throughput.

1. The Fig. 8 curves for n = 10 over eps in [150, 400] (H, F1, BEB in closed form; F2 and
   GR-SL at ``--samples`` eps values from the periodic-orbit machinery), on every local
   core. Goal: under 300 s; printed as the ratio time / 300 s (< 1 meets it).
2. Basins of attraction at the Fig. 5 point (n = 1, eps = 182, ups = 129.42) and at P1 of
   Fig. 8 (n = 10): cells per second and trajectory time units per second, locally and
   (``--dask``) on an in-process Dask LocalCluster on loopback, and the batch kernel's
   throughput against a plain loop over ``Stepper`` (one core, the same arithmetic).
3. The region rules on the shipped n = 10 file: ``region_grid`` on the 300 x 300 grid of
   the Fig. 8 picture, and ``Boundaries.region`` at single points, as calls per second and
   as the ratio grid cell / single point (``--regions-only`` runs only this part).

Prints the machine load before and after. Usage::

    .venv/bin/python bench/bench_analysis_2p.py [--samples 26] [--grid 40 30] [--dask] [--quick]
        [--regions-only]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from drillstring_twin.analysis.basins import (
    BasinSettings,
    compute_basins,
    default_slice,
)
from drillstring_twin.analysis.boundaries import BoundaryOptions, compute_boundaries, region_grid
from drillstring_twin.analysis.boundary_file import read_boundaries
from drillstring_twin.analysis.parallel import Executor
from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    Stepper,
    advance_batch,
)

FIG8_GOAL_S = 300.0
SHIPPED_N10 = Path(__file__).resolve().parents[1] / "config" / "boundaries" / "boundaries_n10.json"


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def bench_fig8(samples: int) -> None:
    """Fig. 8 curves for n = 10."""
    start = time.perf_counter()
    boundaries = compute_boundaries(
        ModelParameters(n_pipes=10), (150.0, 400.0), BoundaryOptions(stick_slip_samples=samples)
    )
    elapsed = time.perf_counter() - start
    assert boundaries.stick_slip is not None
    statuses = {s: boundaries.stick_slip.status.count(s) for s in set(boundaries.stick_slip.status)}
    print(f"Fig. 8 curves, n = 10, eps in [150, 400], {samples} F2/GR-SL samples: "
          f"{elapsed:.1f} s (goal {FIG8_GOAL_S:.0f} s, ratio {elapsed / FIG8_GOAL_S:.3f}); "
          f"samples {statuses}; {boundaries.provenance.executor}")
    for eps, ups in ((235.0, 168.0), (300.0, 215.0), (368.0, 246.0)):
        print(f"  region at (eps {eps:g}, ups {ups:g}): {boundaries.region(eps, ups).name}")


def bench_regions(repeats: int) -> None:
    """``region_grid`` (the picture's grid) against ``Boundaries.region`` at single points."""
    boundaries = read_boundaries(SHIPPED_N10, ModelParameters(n_pipes=10))
    lo, hi = boundaries.eps_range
    eps = np.linspace(lo, hi, 300)
    ups = np.linspace(0.5 * lo, 0.9 * hi, 300)
    start = time.perf_counter()
    for _ in range(repeats):
        codes = region_grid(boundaries, eps, ups)
    grid_s = (time.perf_counter() - start) / repeats
    points = [(float(e), float(u)) for e in eps[::15] for u in ups[::15]]
    start = time.perf_counter()
    for e, u in points:
        boundaries.region(e, u)
    point_s = (time.perf_counter() - start) / len(points)
    cell_s = grid_s / codes.size
    print(f"regions n = 10: region_grid 300 x 300 in {grid_s * 1e3:.1f} ms "
          f"({1.0 / cell_s:.0f} cells/s); region() {1.0 / point_s:.0f} points/s; "
          f"a grid cell costs {cell_s / point_s:.4f} of a single point")


def bench_basins(n: int, point: OperatingPoint, grid: tuple[int, int], dask: bool) -> None:
    """Basins throughput, locally and on a LocalCluster."""
    params = ModelParameters(n_pipes=n)
    system = DrillString(params)
    cells = default_slice(system, point, grid)
    result = compute_basins(params, point, cells)
    print(f"basins n = {n}, eps = {point.eps:g}, ups = {point.ups:g}, grid {grid}: "
          f"{result.seconds:.1f} s, {result.computed_cells / result.seconds:.1f} cells/s, "
          f"{result.throughput():.0f} trajectory units/s ({result.executor}); fractions "
          + ", ".join(f"{k} {v:.3f}" for k, v in result.fractions().items()))
    if dask:
        from distributed import LocalCluster

        with LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=2, threads_per_worker=1, processes=True, protocol="tcp://",
            host="127.0.0.1", scheduler_port=0, dashboard_address=None,
        ) as cluster:
            executor = Executor(scheduler=cluster.scheduler_address)
            on_dask = compute_basins(params, point, cells, BasinSettings(chunk_size=64), executor)
            same = np.array_equal(on_dask.labels, result.labels)
            print(f"  on a LocalCluster (2 worker processes): {on_dask.seconds:.1f} s, "
                  f"{on_dask.throughput():.0f} trajectory units/s, labels equal: {same}")


def bench_kernel(n: int, point: OperatingPoint, batch: int, duration: float) -> None:
    """``advance_batch`` (all cores) against a loop over ``Stepper`` (one core)."""
    system = DrillString(ModelParameters(n_pipes=n))
    cells = default_slice(system, point, (batch // 4, 4))
    states, modes = cells.initial_states(system, point)
    step = BasinSettings().max_step
    start = time.perf_counter()
    advance_batch(system, states, modes, point, duration, step)
    batched = time.perf_counter() - start
    start = time.perf_counter()
    for row, mode in zip(states, modes, strict=True):
        Stepper(system, HybridState(row.copy(), Mode(int(mode))), step).advance(duration, point)
    looped = time.perf_counter() - start
    units = batch * duration
    print(f"kernel n = {n}: advance_batch {units / batched:.0f} units/s, Stepper loop "
          f"{units / looped:.0f} units/s, speed-up {looped / batched:.2f}")


def main() -> None:
    """Run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=26, help="F2/GR-SL eps samples")
    parser.add_argument("--grid", type=int, nargs=2, default=[40, 30])
    parser.add_argument("--dask", action="store_true", help="also time a Dask LocalCluster")
    parser.add_argument("--quick", action="store_true", help="skip the Fig. 8 curves")
    parser.add_argument("--regions-only", action="store_true", help="only the region rules")
    args = parser.parse_args()
    print(_load())
    bench_regions(3)
    if args.regions_only:
        print(_load())
        return
    grid = (args.grid[0], args.grid[1])
    bench_kernel(1, OperatingPoint(ups=129.42, eps=182.0), 64, 50.0)
    bench_basins(1, OperatingPoint(ups=129.42, eps=182.0), grid, args.dask)
    bench_basins(10, OperatingPoint(ups=168.0, eps=235.0), (grid[0] // 2, grid[1] // 2), False)
    if not args.quick:
        bench_fig8(args.samples)
    print(_load())


if __name__ == "__main__":
    main()
