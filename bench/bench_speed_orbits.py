"""Cost of shooting a stick-slip orbit of the closed loop, as ratios, in one process.

On config/rigs/land_3000m.yaml with stiff_pi at 50 rpm and 50 kN WOB this finds the orbit
(simulation seed, one Newton correction), then times, in CPU seconds (``time.process_time``,
robust to other processes on a shared machine) and as ratios to the baseline, the
simulation of one period of the closed loop (the baseline), one evaluation of the shooting
problem (the slip segment with its 48 + 1 tangent vectors, the stick flow, the Jacobian),
the Floquet analysis, and the slip segment of the torque-driven string of the same rig over
the same time (the open loop's shooting cost: the speed loop's 1 ms low-pass limits the step).

Usage: ``.venv/bin/python bench/bench_speed_orbits.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drillstring_twin.analysis.continuation import ContinuationOptions, Natural, continuation
from drillstring_twin.analysis.periodic import SpeedPath, StickSlipProblem, simulation_seed
from drillstring_twin.analysis.periodic import slip_segment as slip
from drillstring_twin.model import (
    DEFAULT_STEP,
    DrillString,
    OperatingPoint,
    Stepper,
    load_rig,
)
from drillstring_twin.model import variational as var

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


def cpu_seconds(task: Callable[[], object], repeat: int) -> float:
    """Best CPU time of ``repeat`` runs of ``task`` (after one warm-up run)."""
    task()
    best = math.inf
    for _ in range(repeat):
        start = time.process_time()
        task()
        best = min(best, time.process_time() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    rig = load_rig(RIGS / "land_3000m.yaml")
    scale = rig.si_scale()
    system = DrillString(rig.model_parameters(), rig.design_top_drive("stiff_pi").speed_loop(scale))
    path = SpeedPath("eps", scale.speed_from_si(50.0 * RPM))
    eps = scale.wob_from_si(50e3)
    seed = simulation_seed(system, path, eps)
    assert seed is not None, "no stick-slip cycle at 50 rpm, 50 kN"
    problem = StickSlipProblem(system, path)
    solved = continuation(problem, seed.u, seed.p, Natural(), ContinuationOptions(max_steps=1))
    u = solved.points[0].state
    orbit = problem.orbit(u, eps)
    point = orbit.point
    hybrid = orbit.hybrid_state(system)
    open_loop = DrillString(rig.model_parameters())
    x_open = open_loop.reduced(hybrid.y)[: open_loop.layout.reduced_size].copy()
    torque = OperatingPoint(float(open_loop.link_torques(open_loop.layout.kernel_state(x_open))[0]),
                            eps)

    def one_period() -> None:
        Stepper(system, hybrid).advance(orbit.period, point)

    calls = [0]

    def shooting() -> None:
        calls[0] += 1  # a new eps each call: not the cached evaluation
        problem.linearise(u, eps * (1.0 + 1e-12 * calls[0]))

    def floquet() -> None:
        problem.analyse(u, eps, problem.linearise(u, eps))

    def open_slip() -> None:
        slip(open_loop, x_open, float(u[-2]), torque, var.PARAM_EPS, DEFAULT_STEP)

    timings = {
        "simulate one period (baseline)": cpu_seconds(one_period, args.repeat),
        "shooting evaluation (linearise)": cpu_seconds(shooting, args.repeat),
        "Floquet analysis (analyse)": cpu_seconds(floquet, args.repeat),
        "torque-driven slip segment, same T1": cpu_seconds(open_slip, args.repeat),
    }
    base = timings["simulate one period (baseline)"]
    print(f"orbit: period {orbit.period:.9f}, multipliers {np.abs(orbit.multipliers[:3])}")
    for name, seconds in timings.items():
        print(f"{name:40s} {seconds / base:8.2f} x baseline")
    open_loop_cost = timings["torque-driven slip segment, same T1"]
    ratio = timings["shooting evaluation (linearise)"] / open_loop_cost
    print(f"baseline {base * 1e3:.2f} CPU ms; shooting, closed loop / open loop: {ratio:.1f}")
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
