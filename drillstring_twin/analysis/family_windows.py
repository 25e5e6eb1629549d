"""Every stable stick-slip family at a point, continued: each cycle of a census
(:mod:`.families`, by simulation) is shot with its own segment sequence and continued both
ways along one command (:func:`~.periodic.cycle_window`), through its sequence changes, to
where it is born and dies on that path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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
    path = CommandPath(vary, census.point.ups if vary == "eps" else census.point.eps)
    windows = []
    stages = Stages(progress, len(census.families))
    for number, cycle in enumerate(census.families, start=1):
        problem = StickSlipProblem(system, path, stick_phases=cycle.stick_phases)
        try:
            window = cycle_window(
                problem, cycle.unknowns, value, (low, high), progress=stages.note
            )
        except (OrbitError, ArithmeticError, ValueError) as error:
            windows.append(FamilyWindow(cycle, None, str(error)))
        else:
            windows.append(FamilyWindow(cycle, window))
        stages.finish(f"family {number} continued")
    return windows
