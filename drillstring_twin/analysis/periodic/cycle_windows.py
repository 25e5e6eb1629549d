"""The stable window of one stick-slip family along a command path: from a stable cycle
(found by simulation, with any number of stick phases per period) the family is continued
both ways through its segment-sequence changes (:func:`~.sequences.stick_slip_family`)
until it loses stability; the two ends are where the family is born and dies on the path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..continuation import Branch, ContinuationOptions, Progress
from .branches import Seed, orbit_continuation_options
from .segments import OrbitError
from .sequences import Family, at_fixed_command, stick_slip_family
from .shooting import StickSlipProblem

FloatArray = NDArray[np.float64]

LOSS_TYPES = ("F", "PD", "TR", "BP")
"""Special points where cycles lose stability."""


@dataclass(frozen=True)
class WindowEnd:
    """Where a family's stable part ends on one side: the swept command's value, what ends
    it (F, PD, TR, BP where stability is lost; a terminal event such as GR-SL or BEB; the
    range's bound, ``bound``; ``lost`` where the continuation failed), and the stick phases
    of the last stable cycle."""

    value: float
    kind: str
    stick_phases: int


@dataclass(frozen=True)
class CycleWindow:
    """The stable window of the family through one cycle, with both continuations."""

    low: WindowEnd
    high: WindowEnd
    period: float  # of the cycle the window was started from
    stick_phases: int
    families: tuple[Family, Family]  # towards lower and towards higher values


def stick_phases_of(problem_k: int, u: FloatArray) -> int:
    """The stick phases of the stick-slip unknowns ``u`` of a string with ``problem_k``
    stick-state entries (``u = (z, 2 s durations)``)."""
    phases, odd = divmod(u.size - problem_k, 2)
    if odd or phases < 1:
        raise OrbitError(f"{u.size} unknowns are not a stick-slip cycle of this string")
    return phases


def _end(family: Family, bounds: tuple[float, float]) -> WindowEnd:
    """The end of the stable part of ``family`` (which starts stable)."""
    last = family.pieces[0]
    for piece in family.pieces:
        points = piece.branch.points
        unstable = next((i for i, point in enumerate(points) if not point.stable), None)
        if unstable is not None:
            if unstable == 0:
                break  # the piece started unstable: the change before it ended the window
            losses = [
                s for s in piece.branch.special_points
                if s.type in LOSS_TYPES and unstable - 1 <= s.index <= unstable
            ]
            if losses:
                return WindowEnd(losses[0].value, losses[0].type, piece.problem.stick_phases)
            value = 0.5 * (points[unstable - 1].param + points[unstable].param)
            return WindowEnd(value, "stability", piece.problem.stick_phases)
        last = piece
    branch = last.branch
    value = branch.points[-1].param if branch.points else float("nan")
    if branch.message.startswith("stopped at") and branch.special_points:
        kind = branch.special_points[-1].type
    elif branch.message.startswith("reached the bound"):
        kind = "bound"
        value = min(bounds, key=lambda b: abs(b - value))
    else:
        kind = "lost"
    return WindowEnd(value, kind, last.problem.stick_phases)


def cycle_window(
    problem: StickSlipProblem,
    u: FloatArray,
    p: float,
    bounds: tuple[float, float],
    options: ContinuationOptions | None = None,
    progress: Progress | None = None,
) -> CycleWindow:
    """The stable window of the family through the cycle ``(u, p)`` of ``problem`` (whose
    ``stick_phases`` must match ``u``); each way the continuation stops where the family loses
    stability. OrbitError when the cycle does not converge at ``p`` or is not stable
    there."""
    phases = stick_phases_of(problem.k, u)
    if phases != problem.stick_phases:
        raise OrbitError(
            f"the cycle has {phases} stick phases, the problem {problem.stick_phases}"
        )
    x = at_fixed_command(problem, u, p)
    if x is None:
        raise OrbitError(f"the cycle did not converge at {problem.param_name} = {p:.6g}")
    analysis = problem.analyse(x, p, problem.linearise(x, p))
    if not analysis.admissible:
        raise OrbitError(f"the cycle is not admissible: {analysis.reason}")
    if not np.all(np.abs(analysis.spectrum) < 1.0):
        raise OrbitError(
            f"the cycle is not stable (largest multiplier "
            f"{float(np.max(np.abs(analysis.spectrum))):.4g})"
        )
    settings = options or orbit_continuation_options(bounds)

    def lost_stability(branch: Branch) -> bool:
        return bool(branch.points) and not branch.points[-1].stable

    families = []
    for sign in (-1.0, 1.0):
        direction = np.zeros(x.size + 1)
        direction[-1] = sign
        families.append(
            stick_slip_family(
                problem, Seed(x, p, direction), bounds, settings, progress, lost_stability
            )
        )
    low, high = (_end(family, bounds) for family in families)
    return CycleWindow(
        low, high, float(analysis.monitors["period"]), problem.stick_phases,
        (families[0], families[1]),
    )
