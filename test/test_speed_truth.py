"""Truth check of the shipped closed-loop maps: along a WOB sweep and a setpoint sweep on
each shipped rig, for each controller, the attractor set a map claims equals the set that
simulation reaches from a spread of starts (analysis.speed_verification.speed_starts).

The sweeps cross the map through the middle of its setpoint range (WOB sweep) and at a
third of its WOB range (setpoint sweep); on each, one point is taken in the middle of every
region the line crosses (where the region is wide enough to keep a margin from its edges),
so every region boundary the line meets is checked from both sides.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.boundary_model import BoundaryCoverageError
from drillstring_twin.analysis.parallel import Executor, run_tasks
from drillstring_twin.analysis.speed_boundary_compute import (
    SHIPPED_SPEED_MAPS,
    speed_boundary_name,
)
from drillstring_twin.analysis.speed_boundary_file import SpeedBoundaryKey, read_speed_boundaries
from drillstring_twin.analysis.speed_boundary_model import SpeedBoundaries
from drillstring_twin.analysis.speed_verification import (
    SpeedRunSettings,
    reached_attractors_task,
)
from drillstring_twin.model import CONTROLLERS, Regime, SpeedPoint, load_rig, override_rig

ROOT = Path(__file__).resolve().parents[1]
LINE_POINTS = 121  # where the regions along a line are looked up
UNKNOWN = "unknown"
MIN_RUN = 5  # samples of a region along the line for a point in its middle
RUNS = SpeedRunSettings(duration_s=240.0)


def _map(rig_name: str, n: int, controller: str) -> SpeedBoundaries:
    rig = override_rig(load_rig(ROOT / "config" / "rigs" / f"{rig_name}.yaml"),
                       {"pipe_elements": n})
    top_drive = rig.design_top_drive(controller)  # type: ignore[arg-type]
    key = SpeedBoundaryKey(rig.name, rig.model_parameters(), top_drive)
    path = ROOT / "config" / "boundaries" / speed_boundary_name(rig_name, n, controller)
    return read_speed_boundaries(path, key)


def _region_middles(names: list[str], values: np.ndarray) -> list[float]:
    """The middle of every run of equal region names along ``values`` (wide runs only)."""
    middles = []
    start = 0
    for k in range(1, len(names) + 1):
        if k == len(names) or names[k] != names[start]:
            lo, hi = values[start], values[k - 1]
            if k - start >= MIN_RUN:
                middles.append(float(0.5 * (lo + hi)))
            start = k
    return middles


def _sweep_points(boundaries: SpeedBoundaries) -> list[SpeedPoint]:
    """One point per region on the WOB sweep and on the setpoint sweep."""
    w_lo, w_hi = boundaries.setpoint_range
    e_lo, e_hi = boundaries.eps_range
    mid_setpoint = 0.5 * (w_lo + w_hi)
    fixed_eps = e_lo + (e_hi - e_lo) / 3.0
    eps_line = np.linspace(e_lo, e_hi, LINE_POINTS)
    speed_line = np.linspace(w_lo, w_hi, LINE_POINTS)
    points = [
        SpeedPoint(mid_setpoint, e) for e in _region_middles(
            [_region(boundaries, mid_setpoint, float(e)) for e in eps_line], eps_line
        )
    ]
    points += [
        SpeedPoint(w, fixed_eps) for w in _region_middles(
            [_region(boundaries, float(w), fixed_eps) for w in speed_line], speed_line
        )
    ]
    return [p for p in points if _region(boundaries, p.setpoint, p.eps) != UNKNOWN]


def _region(boundaries: SpeedBoundaries, setpoint: float, eps: float) -> str:
    """The region's name, or ``unknown`` where the map cannot answer."""
    try:
        return boundaries.region(setpoint, eps).name
    except BoundaryCoverageError:
        return UNKNOWN


CASES = [
    (rig, n, controller)
    for (rig, n) in SHIPPED_SPEED_MAPS
    for controller in CONTROLLERS
]


@pytest.fixture(scope="module")
def reached() -> dict[tuple[str, int, str], list[tuple[SpeedPoint, dict[str, Regime]]]]:
    """Every case's sweep points and what simulation reaches there, run on both cores."""
    cases, tasks = [], []
    for case in CASES:
        boundaries = _map(*case)
        loop = boundaries.system.loop
        assert loop is not None
        for point in _sweep_points(boundaries):
            cases.append((case, point))
            tasks.append((boundaries.params, loop, point, boundaries.si_scale, RUNS))
    found: dict[tuple[str, int, str], list[tuple[SpeedPoint, dict[str, Regime]]]] = {
        case: [] for case in CASES
    }
    executor = Executor(local="processes", workers=2)
    for index, regimes in sorted(run_tasks(reached_attractors_task, tasks, executor)):
        case, point = cases[index]
        found[case].append((point, regimes))
    return found


@pytest.mark.parametrize(("rig_name", "n", "controller"), CASES)
def test_the_claimed_attractors_are_what_simulation_reaches(
    rig_name: str, n: int, controller: str,
    reached: dict[tuple[str, int, str], list[tuple[SpeedPoint, dict[str, Regime]]]],
) -> None:
    boundaries = _map(rig_name, n, controller)
    scale = boundaries.si_scale
    runs = reached[rig_name, n, controller]  # where the map answers (not where it says unknown)
    assert runs
    for point, regimes in runs:
        claimed = {a.value for a in boundaries.attractors(point.setpoint, point.eps)}
        found = {regime.value for regime in regimes.values()}
        rpm = scale.speed_to_si(point.setpoint) * 60.0 / (2.0 * math.pi)
        wob = scale.wob_to_si(point.eps)
        where = f"{rig_name} n={n} {controller} at {rpm:.1f} rpm, {wob:.0f} N"
        assert found == claimed, f"{where}: map {sorted(claimed)}, simulation {regimes}"
