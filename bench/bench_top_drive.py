"""Cost of the top drive's speed loop against the torque-driven string, in one process.

For each shipped rig this simulates the same stretch of real time from rest, once
torque-driven (the paper's drive, at the surface torque the speed loop's held rotation
needs) and once under each controller at a setpoint, and prints the CPU time of each run as
a ratio to the torque-driven run, with the integration steps each took. The speed loop's
1 ms low-pass limits its step (``DrillString.stable_step``), so the ratio is mostly the
ratio of steps. CPU time (``time.process_time``) is robust to other processes on a shared
machine; the load average is printed too.

Usage: ``.venv/bin/python bench/bench_top_drive.py [--seconds 300] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

from drillstring_twin.model import (
    CONTROLLERS,
    DEFAULT_STEP,
    Commands,
    DrillString,
    OperatingPoint,
    SpeedPoint,
    held_rotation,
    initial_state,
    load_rig,
    simulate,
)

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


def cpu_seconds(system: DrillString, point: Commands, t_end: float, repeat: int) -> float:
    """Best CPU time of ``repeat`` runs from rest to ``t_end`` (after one warm-up run)."""
    start = initial_state(system, point, "rest")
    simulate(system, start, point, min(t_end, 1.0))  # compile and warm up
    best = math.inf
    for _ in range(repeat):
        began = time.process_time()
        simulate(system, start, point, t_end, 0.05)
        best = min(best, time.process_time() - began)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="simulated real time")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--rpm", type=float, default=120.0, help="setpoint")
    parser.add_argument("--wob-n", type=float, default=50e3)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; {args.seconds:g} s simulated, from rest")
    for name in ("paper", "land_3000m"):
        rig = load_rig(RIGS / f"{name}.yaml")
        params, scale = rig.model_parameters(), rig.si_scale()
        t_end = scale.time_from_si(args.seconds)
        speed = SpeedPoint(scale.speed_from_si(args.rpm * RPM), scale.wob_from_si(args.wob_n))
        stiff = DrillString(params, rig.design_top_drive("stiff_pi").speed_loop(scale))
        ups = stiff.motor_torque(held_rotation(stiff, speed).state.y)
        torque_system = DrillString(params)
        baseline = cpu_seconds(torque_system, OperatingPoint(ups, speed.eps), t_end, args.repeat)
        steps = math.ceil(t_end / DEFAULT_STEP)
        print(f"{name}: torque-driven {baseline:.3f} s CPU, {steps} steps (ratio 1)")
        for controller in CONTROLLERS:
            system = DrillString(params, rig.design_top_drive(controller).speed_loop(scale))
            cost = cpu_seconds(system, speed, t_end, args.repeat)
            steps = math.ceil(t_end / min(DEFAULT_STEP, system.stable_step))
            print(f"  {controller:12s} ratio {cost / baseline:5.2f}, {steps} steps")


if __name__ == "__main__":
    main()
