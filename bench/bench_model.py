"""Benchmark of the model kernel against an event-driven ``solve_ivp`` baseline (issue 2).

For n = 1, 10 and 100 pipes, at an operating point with stable stick-slip, this script
simulates ``--duration`` (default 1000) nondimensional time units starting on the attractor
and prints the throughput of

* the baseline: ``scipy.integrate.solve_ivp`` (DOP853, rtol = atol = 1e-10), event-driven
  (terminal events for the bit stopping and for break-away), the stick mode handled by
  switching the vector field (written below, independent of the kernel);
* our kernel (:class:`drillstring_twin.model.Stepper`), at the largest step of a ladder whose
  stick-slip period error is no larger than the baseline's, and at the default step;
* the batch mode (:func:`drillstring_twin.model.advance_batch`), per trajectory.

Both period errors are measured against a reference run of the kernel with a step of
``DEFAULT_STEP / 8`` (cross-checked against ``solve_ivp`` at rtol 1e-13 for n = 1 and 10).
The period is the mean spacing of the break-away events over the run. Single runs are timed
by CPU time (robust to other processes on a shared machine) and by wall clock; the batch by
wall clock (it runs on all cores) and by CPU time. It also prints the time a fresh process
needs to import the model and run its first step (numba cache warm and cold) and the load.

Usage: ``.venv/bin/python bench/bench_model.py [--duration 1000] [--batch 128] [--quick]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from drillstring_twin.model import (
    DEFAULT_STEP,
    DrillString,
    EventKind,
    HybridState,
    Mode,
    OperatingPoint,
    SIScale,
    Stepper,
    advance_batch,
    drill_string,
)

FloatArray = NDArray[np.float64]

# Stick-slip operating points (nondimensional ups, eps) and a warm-up to reach the attractor
CASES = {
    1: (OperatingPoint(ups=129.42, eps=174.72), 60.0),  # Fig. 3
    10: (OperatingPoint(ups=140.0, eps=190.0), 100.0),  # Fig. 6, P2 (GR-SL 178.85 < eps < F2)
    100: (OperatingPoint(ups=140.0, eps=195.0), 1500.0),  # found by a sweep from rest
}
STEP_LADDER = (0.04, 0.032, 0.025, 0.02, 0.016, 0.0125, 0.01, 0.008, 0.00625, 0.005, 0.004,
               0.0032, 0.0025, 0.002)
BASELINE_RTOL = 1e-10


# --- the baseline ----------------------------------------------------------------------
class ScipyBaseline:
    """Event-driven ``solve_ivp`` of eq. (5)-(8) on the reduced state (twists, speeds)."""

    def __init__(self, system: DrillString, point: OperatingPoint, rtol: float) -> None:
        chain = system.chain
        p = system.params
        n = system.n_disks
        self.n = n
        self.rtol = rtol
        self.point = point
        d = chain.difference_matrix()
        inv_j = np.diag(1.0 / chain.inertia)
        a = np.zeros((2 * n - 1, 2 * n - 1))
        a[: n - 1, n - 1 :] = d
        a[n - 1 :, : n - 1] = -inv_j @ d.T @ np.diag(chain.link_stiffness)
        a[n - 1 :, n - 1 :] = -inv_j @ chain.damping_matrix()
        self.slip_matrix = a
        self.stick_matrix = np.ascontiguousarray(a[: 2 * n - 2, : 2 * n - 2])
        self.drive = np.zeros(2 * n - 1)
        self.drive[n - 1] = point.ups  # the table has unit inertia
        self.inv_bit_inertia = 1.0 / chain.inertia[-1]
        self.friction = (p.mu_cb, p.mu_sb, p.friction_decay)
        self.zeta_b = chain.link_damping[-1]
        self.beta_b = chain.link_stiffness[-1]
        self.break_away = p.mu_sb * point.eps

    def slip_field(self, mode: int) -> object:
        """Eq. (5) with the friction of eq. (4) continued smoothly past w_b = 0."""
        a, drive, bit = self.slip_matrix, self.drive, 2 * self.n - 2
        mu_c, mu_s, decay = self.friction
        eps, inv_gb = self.point.eps, self.inv_bit_inertia

        def field(_t: float, z: FloatArray) -> FloatArray:
            dz = a @ z + drive
            slip = mode * z[bit]
            dz[bit] -= mode * (mu_c + (mu_s - mu_c) * math.exp(-decay * slip)) * eps * inv_gb
            return dz

        return field

    def stick_field(self) -> object:
        """Eq. (7): the bit at rest."""
        a, drive, m = self.stick_matrix, self.drive[:-1], 2 * self.n - 2

        def field(_t: float, z: FloatArray) -> FloatArray:
            dz = np.zeros(m + 1)
            dz[:m] = a @ z[:m] + drive
            return dz

        return field

    def reaction(self, z: FloatArray) -> float:
        """Eq. (8) with the bit at rest."""
        return float(self.zeta_b * z[2 * self.n - 3] + self.beta_b * z[self.n - 2])

    def run(self, z0: FloatArray, mode: int, duration: float) -> tuple[FloatArray, list[float]]:
        """Integrate over ``duration``; return the final state and the break-away times."""
        bit = 2 * self.n - 2
        z, t = z0.copy(), 0.0
        breakaways: list[float] = []

        def stop(_t: float, y: FloatArray) -> float:
            return float(y[bit])

        def forward(_t: float, y: FloatArray) -> float:
            return self.reaction(y) - self.break_away

        def backward(_t: float, y: FloatArray) -> float:
            return self.reaction(y) + self.break_away

        for event in (stop, forward, backward):
            event.terminal = True  # type: ignore[attr-defined]
        forward.direction = 1  # type: ignore[attr-defined]
        backward.direction = -1  # type: ignore[attr-defined]
        fields = {1: self.slip_field(1), -1: self.slip_field(-1), 0: self.stick_field()}
        while t < duration:
            if mode == 0:
                events = [forward, backward]
            else:
                stop.direction = -mode  # type: ignore[attr-defined]
                events = [stop]
            sol = solve_ivp(
                fields[mode], (t, duration), z, method="DOP853", rtol=self.rtol,
                atol=self.rtol, events=events,
            )
            z, t = sol.y[:, -1].copy(), float(sol.t[-1])
            if sol.status != 1:
                break
            hit = next(i for i, times in enumerate(sol.t_events) if times.size)
            z = sol.y_events[hit][0].copy()
            t = float(sol.t_events[hit][0])
            z[bit] = 0.0
            if mode == 0:
                mode = 1 if hit == 0 else -1
                if mode == 1:
                    breakaways.append(t)
            else:
                tau = self.reaction(z)
                if mode * tau < self.break_away:
                    mode = -mode if -mode * tau >= self.break_away else 0
        return z, breakaways


# --- measurements ----------------------------------------------------------------------
def mean_period(breakaways: list[float] | FloatArray) -> float:
    times = np.asarray(breakaways)
    if times.size < 3:
        return math.nan
    return float((times[-1] - times[0]) / (times.size - 1))


@dataclass(frozen=True)
class Clock:
    """Wall and CPU seconds of one measurement (CPU time: this process, all its threads)."""

    wall: float
    cpu: float

    @staticmethod
    def start() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    @classmethod
    def since(cls, began: tuple[float, float]) -> Clock:
        return cls(time.perf_counter() - began[0], time.process_time() - began[1])


def kernel_run(
    system: DrillString, start: HybridState, point: OperatingPoint, duration: float, step: float
) -> tuple[Clock, list[float], HybridState]:
    """(time taken, break-away times, final state) of one Stepper.advance over duration."""
    stepper = Stepper(system, start, max_step=step, event_limit=1_000_000)
    began = Clock.start()
    events = stepper.advance(duration, point)
    clock = Clock.since(began)
    return clock, [e.time for e in events if e.kind == EventKind.BREAKAWAY_FORWARD], stepper.state


def warm_state(system: DrillString, point: OperatingPoint, warmup: float) -> HybridState:
    """A state on the stick-slip attractor: ``warmup`` time units after rest."""
    n = system.n_disks
    rest = HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)
    _, _, state = kernel_run(system, rest, point, warmup, DEFAULT_STEP / 2)
    return HybridState(state.y.copy(), state.mode, 0.0)


@dataclass
class CaseResult:
    """Rates in time units per second, by wall clock and by CPU time."""

    n_pipes: int
    point: OperatingPoint
    period: float
    baseline: Clock
    baseline_error: float
    step: float
    step_error: float
    at_step: Clock
    default_error: float
    at_default: Clock
    batch_size: int
    batch_units: float  # time units of all trajectories together
    batch: Clock
    duration: float


def bench_case(n_pipes: int, duration: float, batch_size: int, batch_duration: float,
               quick: bool) -> CaseResult:
    point, warmup = CASES[n_pipes]
    system = drill_string(n_pipes)
    start = warm_state(system, point, warmup)
    print(f"\n== n = {n_pipes}: ups = {point.ups}, eps = {point.eps}; {duration:g} time units "
          f"from a state {warmup:g} units after rest (mode {start.mode.name})", flush=True)

    _, ref_breaks, _ = kernel_run(system, start, point, duration, DEFAULT_STEP / 8)
    reference = mean_period(ref_breaks)
    print(f"reference (step {DEFAULT_STEP / 8:g}): period {reference:.12f}, "
          f"{len(ref_breaks)} cycles", flush=True)

    if n_pipes <= 10 and not quick:
        short = min(duration, 100.0)
        _, short_ref, _ = kernel_run(system, start, point, short, DEFAULT_STEP / 8)
        tight = ScipyBaseline(system, point, 1e-13)
        _, tight_breaks = tight.run(system.reduced(start.y), int(start.mode), short)
        check = abs(mean_period(tight_breaks) - mean_period(short_ref))
        print(f"  check over {short:g} units: |reference - solve_ivp(rtol 1e-13)| period = "
              f"{check:.2e}", flush=True)

    baseline = ScipyBaseline(system, point, BASELINE_RTOL)
    began = Clock.start()
    _, base_breaks = baseline.run(system.reduced(start.y), int(start.mode), duration)
    base_clock = Clock.since(began)
    base_error = abs(mean_period(base_breaks) - reference)
    print(f"baseline solve_ivp DOP853 rtol {BASELINE_RTOL:g}: {base_clock.wall:.2f} s wall, "
          f"{base_clock.cpu:.2f} s CPU, period error {base_error:.2e}", flush=True)

    def period_error(step: float) -> float:
        _, breaks, _ = kernel_run(system, start, point, duration, step)
        return abs(mean_period(breaks) - reference)

    # the largest step of the ladder within the baseline's error, then the step between it
    # and the previous rung that the 5th-order law predicts, if it is within too
    chosen, chosen_error = STEP_LADDER[-1], math.nan
    previous: tuple[float, float] | None = None
    print("  step ladder (period error):", end="")
    for step in STEP_LADDER:
        error = period_error(step)
        print(f" {step:g}: {error:.1e}", end="", flush=True)
        if error <= base_error:
            chosen, chosen_error = step, error
            break
        previous = (step, error)
    if previous is not None and chosen_error <= base_error:
        predicted = previous[0] * (base_error / previous[1]) ** 0.2
        if chosen < predicted < previous[0]:
            error = period_error(predicted)
            print(f" | predicted {predicted:.5f}: {error:.1e}", end="")
            if error <= base_error:
                chosen, chosen_error = predicted, error
    print()
    runs = [kernel_run(system, start, point, duration, chosen)[0] for _ in range(3)]
    step_clock = Clock(min(c.wall for c in runs), min(c.cpu for c in runs))
    default_clock, default_breaks, _ = kernel_run(system, start, point, duration, DEFAULT_STEP)
    default_error = abs(mean_period(default_breaks) - reference)

    rng = np.random.default_rng(n_pipes)
    n = system.n_disks
    states = np.tile(start.y, (batch_size, 1))
    states[:, : 2 * n - 2] *= 1.0 + 1e-3 * rng.standard_normal((batch_size, 2 * n - 2))
    modes = np.full(batch_size, int(start.mode))
    advance_batch(system, states[:2], modes[:2], point, 0.01, max_step=chosen)  # load the cache
    began = Clock.start()
    result = advance_batch(system, states, modes, point, batch_duration, max_step=chosen,
                           event_limit=max(10_000, round(10 * batch_duration)))
    batch_clock = Clock.since(began)
    cycles = result.event_counts[:, int(EventKind.BREAKAWAY_FORWARD)]
    assert np.all(result.status == 0)
    print(f"  batch: {batch_size} trajectories x {batch_duration:g} units in "
          f"{batch_clock.wall:.2f} s wall ({batch_clock.cpu:.2f} s CPU), break-aways per "
          f"trajectory {cycles.min()}..{cycles.max()}", flush=True)
    return CaseResult(
        n_pipes, point, reference, base_clock, base_error, chosen, chosen_error, step_clock,
        default_error, default_clock, batch_size, batch_size * batch_duration, batch_clock,
        duration,
    )


_STARTUP = """
import json, sys, time
began = time.perf_counter()
import numpy as np
from drillstring_twin.model import (HybridState, Mode, OperatingPoint, Stepper, advance_batch,
    drill_string)
imported = time.perf_counter()
system = drill_string(10)
n = system.n_disks
state = HybridState(system.make_state(np.zeros(n - 1), np.zeros(n)), Mode.STICK)
Stepper(system, state).advance(0.01, OperatingPoint(140.0, 190.0))
stepped = time.perf_counter()
advance_batch(system, state.y[None, :], np.zeros(1, dtype=np.int64), OperatingPoint(140.0, 190.0),
              0.01)
batched = time.perf_counter()
json.dump({"import": imported - began, "first_step": stepped - imported,
           "first_batch": batched - stepped}, sys.stdout)
"""


def startup_times(cache_dir: str | None) -> dict[str, float]:
    """Import and first-call times of a fresh process (its total wall time included)."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    began = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _STARTUP], capture_output=True, text=True,
                          env=env, check=True, timeout=600)
    times: dict[str, float] = json.loads(done.stdout)
    times["process"] = time.perf_counter() - began
    return times


def machine_load() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "load average: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=1000.0)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--batch-duration", type=float, default=250.0)
    parser.add_argument("--pipes", type=int, nargs="+", default=[1, 10, 100],
                        choices=sorted(CASES))
    parser.add_argument("--quick", action="store_true",
                        help="skip the cold-cache compile and the solve_ivp reference check")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores; {machine_load()}")
    print(f"NUMBA_CACHE_DIR = {os.environ.get('NUMBA_CACHE_DIR', '(numba default)')}")

    warm = startup_times(None)
    print(f"fresh process, warm cache: import {warm['import']:.2f} s, first Stepper.advance "
          f"{warm['first_step']:.2f} s, first advance_batch {warm['first_batch']:.2f} s, "
          f"whole process {warm['process']:.2f} s")
    if not args.quick:
        with tempfile.TemporaryDirectory() as cold_dir:
            cold = startup_times(cold_dir)
        print(f"fresh process, cold cache (compile): import {cold['import']:.2f} s, first "
              f"Stepper.advance {cold['first_step']:.2f} s, first advance_batch "
              f"{cold['first_batch']:.2f} s, whole process {cold['process']:.2f} s")

    results = [bench_case(n, args.duration, args.batch, args.batch_duration, args.quick)
               for n in args.pipes]
    real_time = SIScale().time_unit
    print(f"\nThroughput in time units per second; x real = factor over real time with 1 unit = "
          f"{real_time:.4f} s; err = |mean stick-slip period - reference|. Single runs: rates by "
          "CPU time (robust to other load), wall-clock rates in brackets. Batch: per trajectory, "
          f"by wall clock on {os.cpu_count()} cores [by CPU time, i.e. per busy core].")
    header = (f"{'n':>4} {'ups':>7} {'eps':>7} {'period':>9} | {'baseline':>15} {'err':>7} | "
              f"{'step':>7} {'err':>7} {'units/s':>15} {'x base':>6} {'x real':>7} | "
              f"{'default':>13} {'err':>7} | {'batch/traj':>15} {'x base':>6}")
    print(header)
    print("-" * len(header))

    def rates(units: float, clock: Clock) -> tuple[float, float]:
        return units / clock.cpu, units / clock.wall

    for r in results:
        base_cpu, base_wall = rates(r.duration, r.baseline)
        step_cpu, step_wall = rates(r.duration, r.at_step)
        default_cpu, default_wall = rates(r.duration, r.at_default)
        batch_cpu, batch_wall = rates(r.batch_units, r.batch)
        print(f"{r.n_pipes:>4} {r.point.ups:>7.2f} {r.point.eps:>7.2f} {r.period:>9.6f} | "
              f"{base_cpu:>6.0f} [{base_wall:>6.0f}] {r.baseline_error:>7.1e} | {r.step:>7.3g} "
              f"{r.step_error:>7.1e} {step_cpu:>6.0f} [{step_wall:>6.0f}] "
              f"{step_cpu / base_cpu:>6.1f} {step_cpu * real_time:>7.0f} | "
              f"{default_cpu:>5.0f} [{default_wall:>5.0f}] {r.default_error:>7.1e} | "
              f"{batch_wall:>6.0f} [{batch_cpu:>6.0f}] {batch_wall / base_cpu:>6.1f}")
    print(f"(default = DEFAULT_STEP {DEFAULT_STEP:g}; batch = {args.batch} trajectories)")
    by_n = {r.n_pipes: r for r in results}
    print("\nTargets:")
    if 10 in by_n:
        r = by_n[10]
        ratio = r.baseline.cpu / r.at_step.cpu
        wall_ratio = r.baseline.wall / r.at_step.wall
        print(f"  single n=10 >= 10x baseline: {ratio:.1f}x by CPU time ({wall_ratio:.1f}x by "
              f"wall clock)  {'met' if ratio >= 10 else 'MISSED'}")
        ratio = r.batch_units / r.batch.wall / (r.duration / r.baseline.cpu)
        print(f"  batch n=10 >= 20x baseline per trajectory: {ratio:.1f}x (batch wall clock vs "
              f"baseline CPU time)  {'met' if ratio >= 20 else 'MISSED'}")
    if 100 in by_n:
        r = by_n[100]
        factor = r.duration / r.at_step.cpu * real_time
        wall_factor = r.duration / r.at_step.wall * real_time
        print(f"  n=100 > 1000x real time: {factor:.0f}x by CPU time ({wall_factor:.0f}x by wall "
              f"clock)  {'met' if min(factor, wall_factor) > 1000 else 'MISSED'}")
    print(f"  node start with a warm cache < 2 s: {warm['process']:.2f} s  "
          f"{'met' if warm['process'] < 2.0 else 'MISSED'}")
    print(f"\nmachine after the run: {machine_load()}")


if __name__ == "__main__":
    main()
