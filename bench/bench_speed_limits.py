"""Cost of the closed loop's stick-slip windows, cold against warm, as ratios, per rig.

For each case (a rig, a controller, setpoints in rpm and WOB bounds in kN) this computes the
windows along the setpoints with warm starts (:func:`speed_stick_slip_windows`) and, at the
first ``--cold`` setpoints, each window from scratch (:func:`speed_stick_slip_window`). It
prints the windows (F2 and top in kN, and how the lower end was found), CPU seconds
(``time.process_time``, robust to other processes on a shared machine) per window cold and
warm, and their ratio. The machine's load (``os.getloadavg``) is printed beside them.

Usage: ``.venv/bin/python bench/bench_speed_limits.py [--case paper] [--cold 2]``
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path
from typing import NamedTuple

from drillstring_twin.analysis.periodic import (
    SpeedWindow,
    speed_stick_slip_window,
    speed_stick_slip_windows,
)
from drillstring_twin.model import DrillString, Rig, load_rig, override_rig

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


class Case(NamedTuple):
    rig: Rig
    controller: str
    rpms: tuple[float, ...]
    bounds_kn: tuple[float, float]


def _cases() -> dict[str, Case]:
    paper = load_rig(RIGS / "paper.yaml")
    land = load_rig(RIGS / "land_3000m.yaml")
    paper_rpm = tuple(r / paper.si_scale().speed_from_si(RPM) for r in (0.25, 0.5, 0.75, 1.0))
    return {
        "paper": Case(paper, "stiff_pi", paper_rpm, (3.2, 4.75)),
        "paper10": Case(override_rig(paper, {"pipe_elements": 10}), "stiff_pi", paper_rpm,
                        (3.2, 4.75)),
        "land": Case(land, "stiff_pi", (40.0, 45.0, 50.0, 55.0), (15.0, 40.0)),
    }


def _kn(rig: Rig, eps: float | None) -> str:
    return "-" if eps is None else f"{rig.si_scale().wob_to_si(eps) / 1e3:.3f}"


def _line(rig: Rig, rpm: float, window: SpeedWindow) -> str:
    return (f"  {rpm:7.2f} rpm  {window.status:8s} F2 {_kn(rig, window.f2):>9s} kN "
            f"({window.f2_type or '-'})  top {_kn(rig, window.top):>9s} kN")


def run(name: str, case: Case, n_cold: int) -> None:
    scale = case.rig.si_scale()
    system = DrillString(case.rig.model_parameters(),
                         case.rig.design_top_drive(case.controller).speed_loop(scale))
    setpoints = [scale.speed_from_si(r * RPM) for r in case.rpms]
    bounds = tuple(scale.wob_from_si(b * 1e3) for b in case.bounds_kn)
    assert len(bounds) == 2
    print(f"{name}: {case.controller}, n = {case.rig.pipe_elements}, WOB {case.bounds_kn} kN")
    start = time.process_time()
    warm = speed_stick_slip_windows(system, setpoints, (bounds[0], bounds[1]))
    warm_time = time.process_time() - start
    for rpm, window in zip(case.rpms, warm, strict=True):
        print(_line(case.rig, rpm, window))
    cold_times = []
    for rpm, setpoint, walked in list(zip(case.rpms, setpoints, warm, strict=True))[:n_cold]:
        start = time.process_time()
        window = speed_stick_slip_window(system, setpoint, (bounds[0], bounds[1]))
        cold_times.append(time.process_time() - start)
        same = window.f2 == walked.f2 or (
            window.f2 is not None and walked.f2 is not None
            and abs(window.f2 - walked.f2) <= 1e-6 * abs(window.f2)
        )
        print(f"  cold at {rpm:.2f} rpm: F2 {_kn(case.rig, window.f2)} kN, same as warm: {same}")
    per_warm = warm_time / len(setpoints)
    per_cold = sum(cold_times) / max(1, len(cold_times))
    print(f"  CPU s per window: walk {per_warm:.1f} (first one cold), cold {per_cold:.1f}, "
          f"ratio walk/cold {per_warm / per_cold:.2f}; load {os.getloadavg()[0]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cases = _cases()
    parser.add_argument("--case", choices=sorted(cases), action="append")
    parser.add_argument("--cold", type=int, default=2, help="setpoints also computed cold")
    args = parser.parse_args()
    for name in args.case or sorted(cases):
        run(name, cases[name], args.cold)


if __name__ == "__main__":
    main()
