"""Cost of the stick-slip family census (``analysis/families.py``) at P1-P3 of Fig. 8.

For each point (10 pipes), in CPU seconds (``time.process_time``): the batch settling and
classification of ``K`` starts alone (``classify_batch``, what the basins do), the whole
census (settling plus tracing every stick-slip start from break-away to break-away), their
ratio, and the families found.

Usage: ``.venv/bin/python bench/bench_families.py [--starts 64]``
"""

from __future__ import annotations

import argparse
import time

from drillstring_twin.analysis.basins import classify_batch
from drillstring_twin.analysis.families import FamilySettings, spread_starts, stick_slip_families
from drillstring_twin.model import DrillString, ModelParameters, OperatingPoint

POINTS = {"P1": (235.0, 168.0), "P2": (300.0, 215.0), "P3": (368.0, 246.0)}  # (eps, ups)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=64)
    args = parser.parse_args()
    system = DrillString(ModelParameters(n_pipes=10))
    settings = FamilySettings()
    header = f"{'point':<6} {'settle s':>9} {'census s':>9} {'ratio':>6}"
    print(f"{header}  families (s, period, starts)")
    for name, (eps, ups) in POINTS.items():
        point = OperatingPoint(ups=ups, eps=eps)
        states, modes = spread_starts(system, point, args.starts)
        start = time.process_time()
        classify_batch(system, point, states, modes, settings.basin_settings(system))
        settle = time.process_time() - start
        start = time.process_time()
        census = stick_slip_families(system, point, (states, modes), settings)
        whole = time.process_time() - start
        found = ", ".join(
            f"({f.stick_phases}, {f.period:.5f}, {f.starts})" for f in census.families
        )
        print(f"{name:<6} {settle:9.2f} {whole:9.2f} {whole / settle:6.2f}  {found}")


if __name__ == "__main__":
    main()
