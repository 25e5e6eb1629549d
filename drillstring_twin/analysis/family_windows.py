"""Every stable stick-slip family at a point, continued: each cycle of a census
(:mod:`.families`, by simulation) is shot with its own segment sequence and continued both
ways along one command (:func:`~.periodic.cycle_window`), through its sequence changes, to
where it is born and dies on that path; :func:`family_curve` tracks those two ends along
ups over a list of eps values (the family's birth and death curves in the Fig. 8 plane).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model import DrillString, ParameterError
from .families import FamilyCensus, StickSlipCycle
from .periodic import (
    CommandPath,
    CycleWindow,
    OrbitError,
    StickSlipProblem,
    SweepParameter,
    cycle_window,
)
from .progress import ProgressCallback, Stages

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FamilyWindow:
    """One family of a census with its stable window along the path (None, with the
    reason in ``error``, when its cycle could not be shot or continued)."""

    cycle: StickSlipCycle
    window: CycleWindow | None
    error: str = ""

    def to_document(self) -> dict[str, Any]:
        """JSON-ready summary (the window's ends: value, kind, stick phases there)."""
        if self.window is None:
            return {"window": None, "error": self.error}
        return {
            "window": {
                side: {"value": end.value, "kind": end.kind, "stick_phases": end.stick_phases}
                for side, end in (("low", self.window.low), ("high", self.window.high))
            },
            "shot_period": self.window.period,
        }


def family_windows(
    system: DrillString,
    census: FamilyCensus,
    vary: SweepParameter,
    bounds: tuple[float, float],
    progress: ProgressCallback | None = None,
) -> list[FamilyWindow]:
    """The stable window of every family of ``census`` along ``vary`` (the other command
    fixed at the census point) within ``bounds``, which must hold the census point;
    ``progress`` counts the families, with the continuation's steps as notes."""
    value = census.point.eps if vary == "eps" else census.point.ups
    low, high = sorted(bounds)
    if not low <= value <= high:
        raise ParameterError(
            f"the range [{low:g}, {high:g}] must hold the census point ({vary} = {value:g})"
        )
    windows = []
    stages = Stages(progress, len(census.families))
    for number, cycle in enumerate(census.families, start=1):
        windows.append(family_window(system, cycle, vary, (low, high), stages.note))
        stages.finish(f"family {number} continued")
    return windows


def family_window(
    system: DrillString,
    cycle: StickSlipCycle,
    vary: SweepParameter,
    bounds: tuple[float, float],
    note: Callable[[str], None] | None = None,
) -> FamilyWindow:
    """The stable window of ``cycle``'s family along ``vary`` from its census point (the
    other command fixed there), within ``bounds``; ``note`` gets the continuation's steps."""
    point = cycle.point
    path = CommandPath(vary, point.ups if vary == "eps" else point.eps)
    problem = StickSlipProblem(system, path, stick_phases=cycle.stick_phases)
    value = point.eps if vary == "eps" else point.ups
    try:
        window = cycle_window(problem, cycle.unknowns, value, bounds, progress=note)
    except (OrbitError, ArithmeticError, ValueError) as error:
        return FamilyWindow(cycle, None, str(error))
    return FamilyWindow(cycle, window)


@dataclass(frozen=True)
class CurveRow:
    """A family's stable window along ups at one eps (None where it was not found)."""

    eps: float
    window: CycleWindow | None

    @property
    def middle_period(self) -> float:
        """The period of the window's stable cycle nearest its middle (NaN: no window)."""
        if self.window is None:
            return float("nan")
        _, u, phases = _middle_cycle(self.window)
        return float(np.sum(u[u.size - 2 * phases :]))


def _middle_cycle(window: CycleWindow) -> tuple[float, FloatArray, int]:
    """The stable cycle of ``window``'s continuations nearest the middle of the window: its
    ups, unknowns and stick phases."""
    middle = 0.5 * (window.low.value + window.high.value)
    best: tuple[float, FloatArray, int] | None = None
    for family in window.families:
        for piece in family.pieces:
            for point in piece.branch.points:
                nearer = best is None or abs(point.param - middle) < abs(best[0] - middle)
                if point.stable and nearer:
                    best = (point.param, point.state, piece.problem.stick_phases)
    assert best is not None  # the window's start cycle is stable
    return best


TRACK_HALVINGS = 4
"""A step in eps that loses the family is halved up to this many times (to 1/16)."""


def _tracked(
    system: DrillString, window: CycleWindow, eps_from: float, eps_to: float,
    ups_bounds: tuple[float, float], halvings: int = TRACK_HALVINGS,
) -> CycleWindow | None:
    """The family's window at ``eps_to`` from its ``window`` at ``eps_from``: the cycle
    nearest the middle of the window, corrected at ``eps_to`` and continued; where that
    fails, through the midpoint of the step (``halvings`` times at most)."""
    ups, u, phases = _middle_cycle(window)
    try:
        return cycle_window(
            StickSlipProblem(system, CommandPath("ups", eps_to), stick_phases=phases),
            u, ups, ups_bounds,
        )
    except (OrbitError, ArithmeticError, ValueError):
        if halvings == 0:
            return None
    middle = _tracked(system, window, eps_from, 0.5 * (eps_from + eps_to), ups_bounds,
                      halvings - 1)
    if middle is None:
        return None
    return _tracked(system, middle, 0.5 * (eps_from + eps_to), eps_to, ups_bounds,
                    halvings - 1)


def family_curve(
    system: DrillString,
    found: FamilyWindow,
    eps_values: Sequence[float],
    ups_bounds: tuple[float, float],
) -> list[CurveRow]:
    """The stable windows along ups of a family of :func:`family_windows` (continued along
    ups at its census point) at every eps of ``eps_values``, tracked from the census point
    outwards (:func:`_tracked`: the family's cycle nearest the middle of the last window,
    corrected at the next eps and continued, the step halved where that fails). A row is
    None from the first eps where tracking fails on: the family dies before it, or it moves
    too fast for a sixteenth of the step (the rows cannot tell which); every row is None
    when the family could not be continued at its census point."""
    eps0 = found.cycle.point.eps
    rows: dict[float, CycleWindow | None] = {eps0: found.window}
    for side in (sorted(e for e in eps_values if e > eps0),
                 sorted((e for e in eps_values if e < eps0), reverse=True)):
        window, last = found.window, eps0
        for eps in side:
            if window is not None:
                window = _tracked(system, window, last, eps, ups_bounds)
                last = eps
            rows[eps] = window
    return [CurveRow(eps, rows[eps]) for eps in sorted(rows)]
