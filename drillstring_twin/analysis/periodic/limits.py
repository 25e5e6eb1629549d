"""The stable stick-slip window on a command path: its fold F2 and grazing point GR-SL, for
one path or along a list of fixed values with warm starts (the curves of Fig. 8).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ...model import (
    DrillString,
    equilibrium_branch,
)
from ..continuation import (
    BifurcationPoint,
    Branch,
    BranchPoint,
    ContinuationOptions,
    Progress,
    PseudoArclength,
    continuation,
)
from .branches import (
    Seed,
    grazing_seed,
    hopf_seed,
    orbit_continuation_options,
    simulation_seed,
    stick_slip_branch,
)
from .segments import OrbitError, OrbitOptions
from .shooting import CommandPath, SweepParameter, TorsionalProblem

FloatArray = NDArray[np.float64]


class StickSlipLimits(NamedTuple):
    """The two ends of the stable stick-slip window on a one-parameter path."""

    f2: float | None  # fold of cycles ending the stable stick-slip branch
    grsl: float | None  # grazing-sliding point: the stick phase shrinks to zero


def stable_fold(branch: Branch) -> BifurcationPoint | None:
    """``F2``: the first fold of the branch where stable cycles turn unstable (stable just
    before it, unstable just after it, in the branch's direction). Folds where cycles gain
    stability, as just beyond grazing for large ``eps`` in Fig. 8, are not F2."""
    points = branch.points
    for special in branch.special_points:
        k = special.index
        if special.type == "F" and 0 < k < len(points) - 1:
            before, after = points[k - 1], points[k + 1]
            if before.stable and not after.stable:
                return special
    return None


def _interrupted(branch: Branch) -> None:
    if branch.interrupted:
        raise KeyboardInterrupt(branch.message)


def grazing_point(branch: Branch) -> BranchPoint | None:
    """The refined GR-SL point that ended a torsional branch."""
    if branch.special_points and branch.special_points[-1].type == "GR-SL":
        return branch.points[branch.special_points[-1].index]
    return None


def _solve_grazing(
    problem: TorsionalProblem, state: FloatArray, param: float, tol: float = 1e-9,
    max_iter: int = 12,
) -> BranchPoint | None:
    """Newton on the grazing orbit (a torsional orbit whose minimum bit speed is 0) from a
    nearby guess: unknowns state, period and the swept command."""
    bit = problem.layout.bit_speed
    z = np.append(state, param)
    for _ in range(max_iter):
        try:
            lin = problem.linearise(z[:-1], float(z[-1]))
        except (ArithmeticError, ValueError):
            return None
        residual = np.append(lin.residual, z[bit])
        if not np.all(np.isfinite(residual)):
            return None
        if float(np.max(np.abs(residual))) <= tol:
            analysis = problem.analyse(z[:-1], float(z[-1]), lin)
            if not analysis.admissible:
                return None
            n_unstable = int(np.sum(np.abs(analysis.spectrum) > 1.0))
            return BranchPoint(
                float(z[-1]), z[:-1].copy(), n_unstable == 0, n_unstable, analysis.spectrum,
                dict(analysis.monitors), math.nan,
            )
        row = np.zeros(z.size)
        row[bit] = 1.0
        matrix = np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), row])
        try:
            z = z + np.linalg.solve(matrix, -residual)
        except np.linalg.LinAlgError:
            return None
    return None


def _simulated_seed(
    system: DrillString, path: CommandPath, bounds: tuple[float, float]
) -> Seed | None:
    """A stick-slip cycle found by simulation from rest at a few commands between the
    boundary-equilibrium and Hopf points (clipped to ``bounds``)."""
    low, high = sorted(bounds)
    equilibria = equilibrium_branch(system, path.vary, path.fixed, (low, high))
    marks = {s.type: s.value for s in equilibria.special_points}
    a = marks.get("BEB", low)
    b = marks.get("H", high)
    for fraction in (0.5, 0.3, 0.7, 0.15, 0.85):
        value = float(np.clip(a + fraction * (b - a), low, high))
        seed = simulation_seed(system, path, value)
        if seed is not None:
            return seed
    return None


@dataclass(frozen=True)
class _Fold:
    """F2 with what a warm start at a neighbouring fixed value needs."""

    point: BranchPoint
    direction: FloatArray  # unit chord of the branch through the fold, in (u, p)


def _limit_options(bounds: tuple[float, float], **changes: float) -> ContinuationOptions:
    """Continuation options for the limits: only folds and events are located."""
    settings: dict[str, float] = {"ds_max": 3.0}
    settings.update(changes)
    return orbit_continuation_options(bounds, detect_bifurcations=False, **settings)


def _fold_of(branch: Branch) -> _Fold | None:
    """F2 of a branch as a warm-start record."""
    special = stable_fold(branch)
    if special is None:
        return None
    k = special.index
    before, after = branch.points[k - 1], branch.points[k + 1]
    chord = np.append(after.state - before.state, after.param - before.param)
    return _Fold(branch.points[k], chord / float(np.linalg.norm(chord)))


def _fold_from_seed(
    system: DrillString,
    path: CommandPath,
    bounds: tuple[float, float],
    seed: Seed,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> _Fold | None:
    """F2 on the stick-slip branch continued from ``seed``, or None."""
    branch, _ = stick_slip_branch(
        system, path, bounds, seed, _limit_options(bounds), orbit_options, progress,
        until=lambda b: stable_fold(b) is not None,
    )
    _interrupted(branch)
    return _fold_of(branch)


def _fold_near(
    system: DrillString,
    path: CommandPath,
    bounds: tuple[float, float],
    guess: FloatArray,
    direction: FloatArray,
    orbit_options: OrbitOptions | None,
) -> _Fold | None:
    """F2 near a predicted fold point ``guess`` (in ``(u, p)``): a short continuation each
    way from it, along the previous fold's chord ``direction``."""
    options = _limit_options(bounds, ds=0.05, ds_max=0.4, max_steps=12)
    for sign in (1.0, -1.0):
        branch, _ = stick_slip_branch(
            system, path, bounds, Seed(guess[:-1], float(guess[-1]), sign * direction),
            options, orbit_options, until=lambda b: stable_fold(b) is not None,
        )
        _interrupted(branch)
        fold = _fold_of(branch)
        if fold is not None:
            return fold
        folds = [s for s in branch.special_points if s.type == "F"]
        if folds:
            # the fold passed the other way: continue back through it
            reverse = _fold_of(_reversed(branch))
            if reverse is not None:
                return reverse
    return None


def _reversed(branch: Branch) -> Branch:
    """The same branch traversed the other way."""
    n = len(branch.points)
    flipped = Branch(branch.name, branch.param, list(reversed(branch.points)))
    flipped.special_points = [
        BifurcationPoint(s.type, s.param, s.value, s.state, s.monitors, s.refined, n - 1 - s.index)
        for s in reversed(branch.special_points)
    ]
    return flipped


@dataclass(frozen=True)
class _LimitsResult:
    limits: StickSlipLimits
    grazing: BranchPoint | None
    fold: _Fold | None


def _cold_limits(
    system: DrillString,
    path: CommandPath,
    bounds: tuple[float, float],
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> _LimitsResult:
    """F2 and GR-SL from scratch: Hopf -> torsional orbits -> grazing -> stick-slip -> F2."""
    grazing = None
    try:
        seed = hopf_seed(system, path, bounds, orbit_options)
        problem = TorsionalProblem(system, path, orbit_options)
        branch = continuation(
            problem, seed.u, seed.p, PseudoArclength(),
            _limit_options(bounds, detect_folds=False), direction=seed.direction,
            name="torsional", progress=progress,
        )
        _interrupted(branch)
        grazing = grazing_point(branch)
    except OrbitError:
        pass
    if grazing is not None:
        fold = _fold_from_seed(
            system, path, bounds, grazing_seed(grazing, system.layout), orbit_options, progress
        )
        return _LimitsResult(
            StickSlipLimits(None if fold is None else fold.point.param, grazing.param),
            grazing, fold,
        )
    simulated = _simulated_seed(system, path, bounds)
    if simulated is None:
        raise OrbitError(
            f"no stick-slip cycle found for {path.vary} in {bounds} at fixed {path.fixed}"
        )
    fold = _fold_from_seed(system, path, bounds, simulated, orbit_options, progress)
    if fold is None:
        backwards = Seed(simulated.u, simulated.p, -simulated.direction)
        fold = _fold_from_seed(system, path, bounds, backwards, orbit_options, progress)
    return _LimitsResult(
        StickSlipLimits(None if fold is None else fold.point.param, None), None, fold
    )


def stick_slip_limits(
    system: DrillString,
    vary: SweepParameter,
    fixed: float,
    bounds: tuple[float, float],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> StickSlipLimits:
    """F2 and GR-SL of the stick-slip branch for one path (``vary`` = ``"eps"`` at
    ``ups = fixed``, or ``"ups"`` at ``eps = fixed``), searched inside ``bounds``.

    The torsional oscillations are continued from the Hopf point to grazing (GR-SL); the
    stick-slip cycles from the grazing orbit until the first fold where stable cycles turn
    unstable (F2). Without a Hopf point or grazing inside ``bounds``, the stick-slip branch
    starts from a simulated cycle. Returns ``StickSlipLimits(f2, grsl)`` (unpacks as a
    pair); a value is ``None`` when that point was not found inside ``bounds``. Raises
    ``OrbitError`` when no stick-slip cycle can be found at all, ``KeyboardInterrupt`` when
    interrupted. For many fixed values use :func:`stick_slip_limits_path` (warm starts).
    """
    return _cold_limits(system, CommandPath(vary, fixed), bounds, orbit_options, progress).limits


def _extrapolate(
    history: Sequence[tuple[float, FloatArray]], fixed: float
) -> FloatArray | None:
    """Linear extrapolation in the fixed value of the last two solutions (or the last)."""
    if not history:
        return None
    if len(history) == 1:
        return history[-1][1].copy()
    (f0, z0), (f1, z1) = history[-2], history[-1]
    return np.asarray(z1 + (z1 - z0) * (fixed - f1) / (f1 - f0))


def _warm_limits(
    system: DrillString,
    path: CommandPath,
    bounds: tuple[float, float],
    grazing_guess: FloatArray,
    fold_guess: FloatArray | None,
    fold_direction: FloatArray | None,
    orbit_options: OrbitOptions | None,
) -> _LimitsResult | None:
    """F2 and GR-SL from predicted grazing and fold solutions; None if they do not
    converge (the caller then starts from scratch)."""
    problem = TorsionalProblem(system, path, orbit_options)
    grazing = _solve_grazing(problem, grazing_guess[:-1], float(grazing_guess[-1]))
    if grazing is None or not min(bounds) <= grazing.param <= max(bounds):
        return None
    fold = None
    if fold_guess is not None and fold_direction is not None:
        fold = _fold_near(system, path, bounds, fold_guess, fold_direction, orbit_options)
    if fold is None:
        seed = grazing_seed(grazing, system.layout)
        fold = _fold_from_seed(system, path, bounds, seed, orbit_options, None)
    return _LimitsResult(
        StickSlipLimits(None if fold is None else fold.point.param, grazing.param), grazing, fold
    )


def stick_slip_limits_path(
    system: DrillString,
    vary: SweepParameter,
    fixed_values: Sequence[float],
    bounds: tuple[float, float] | Callable[[float], tuple[float, float]],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> list[StickSlipLimits]:
    """:func:`stick_slip_limits` along a list of fixed values (a two-parameter sweep, as for
    the curves of Fig. 8): the grazing orbit and F2 are predicted from the previous fixed
    values and corrected, with a fresh start whenever that fails.

    ``bounds`` is one interval or a function of the fixed value. A value where no
    stick-slip cycle is found gives ``(None, None)``. Ctrl-C returns the values computed so
    far (a shorter list).
    """
    results: list[StickSlipLimits] = []
    grazings: list[tuple[float, FloatArray]] = []
    folds: list[tuple[float, FloatArray]] = []
    fold_direction: FloatArray | None = None
    try:
        for fixed in fixed_values:
            window = bounds(fixed) if callable(bounds) else bounds
            path = CommandPath(vary, fixed)
            result = None
            grazing_guess = _extrapolate(grazings, fixed)
            if grazing_guess is not None:
                result = _warm_limits(
                    system, path, window, grazing_guess, _extrapolate(folds, fixed),
                    fold_direction, orbit_options,
                )
            if result is None:
                grazings, folds = [], []
                try:
                    result = _cold_limits(system, path, window, orbit_options, None)
                except OrbitError:
                    result = _LimitsResult(StickSlipLimits(None, None), None, None)
            if result.grazing is not None:
                grazings.append((fixed, np.append(result.grazing.state, result.grazing.param)))
            else:
                grazings = []
            if result.fold is not None:
                point = result.fold.point
                folds.append((fixed, np.append(point.state, point.param)))
                fold_direction = result.fold.direction
            else:
                folds, fold_direction = [], None
            results.append(result.limits)
            if progress is not None:
                f2, grsl = result.limits
                progress(f"fixed {path.fixed:g}: F2 {f2}, GR-SL {grsl} ({path.vary})")
    except KeyboardInterrupt:
        pass
    return results
