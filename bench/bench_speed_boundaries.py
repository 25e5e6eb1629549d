"""Cost of a closed-loop boundary file for each shipped rig and controller, as ratios, in
one process.

The baseline is the simulation of 300 s of ``land_3000m`` from rest under ``stiff_pi`` at
50 rpm and 50 kN (one run of the ``controllers`` sweep). Each shipped map
(:data:`~drillstring_twin.analysis.speed_boundary_compute.SHIPPED_SPEED_MAPS`) is then
computed once per controller; CPU seconds (``time.process_time``, robust to other processes
on a shared machine) and wall seconds are printed with the ratio to the baseline.

Usage: ``.venv/bin/python bench/bench_speed_boundaries.py [--rig paper] [--controller
stiff_pi] [--samples K]`` (default: every shipped map, every controller: minutes).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

from drillstring_twin.analysis.controllers import ControllerRun, SweepSettings, run_controller
from drillstring_twin.analysis.speed_boundary_compute import (
    SHIPPED_SPEED_MAPS,
    SpeedMapRange,
    compute_speed_boundaries,
)
from drillstring_twin.model import CONTROLLERS, load_rig, override_rig

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


def _timed(task: Callable[[], object]) -> tuple[float, float]:
    """CPU and wall seconds of ``task()``."""
    cpu, wall = time.process_time(), time.perf_counter()
    task()
    return time.process_time() - cpu, time.perf_counter() - wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rig", help="only this shipped rig")
    parser.add_argument("--controller", choices=CONTROLLERS, help="only this controller")
    parser.add_argument("--samples", type=int, help="setpoint samples (default: the map's)")
    args = parser.parse_args()
    land = load_rig(RIGS / "land_3000m.yaml")
    run = ControllerRun("stiff_pi", 50.0 * RPM, 50e3)
    run_controller(land, run, SweepSettings())  # compile
    base_cpu, base_wall = _timed(lambda: run_controller(land, run, SweepSettings()))
    print(f"load average {os.getloadavg()[0]:.2f}; baseline (300 s of land_3000m): "
          f"{base_cpu:.2f} CPU s, {base_wall:.2f} wall s")
    print(f"{'rig':<12}{'n':>4} {'controller':<12}{'CPU s':>9}{'x base':>9}{'wall s':>9}"
          f"{'samples ok/absent':>19}")
    for (name, n), shipped in SHIPPED_SPEED_MAPS.items():
        if args.rig and name != args.rig:
            continue
        rig = override_rig(load_rig(RIGS / f"{name}.yaml"), {"pipe_elements": n})
        plane = shipped
        if args.samples:
            plane = SpeedMapRange(shipped.setpoint_rpm, shipped.wob_n, args.samples)
        for controller in CONTROLLERS:
            if args.controller and controller != args.controller:
                continue
            cpu, wall = time.process_time(), time.perf_counter()
            found = compute_speed_boundaries(rig, rig.design_top_drive(controller), plane)
            cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
            samples = found.stick_slip
            assert samples is not None
            ok = sum(s == "ok" for s in samples.status)
            absent = sum(s == "absent" for s in samples.status)
            print(f"{name:<12}{n:>4} {controller:<12}{cpu:>9.1f}{cpu / base_cpu:>9.0f}"
                  f"{wall:>9.1f}{f'{ok}/{absent} of {len(samples.status)}':>19}")

if __name__ == "__main__":
    main()
