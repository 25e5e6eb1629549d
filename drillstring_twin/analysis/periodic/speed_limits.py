"""The stable stick-slip window of a speed-driven string at a fixed speed setpoint: the WOB
interval ``[f2, top]`` where a stable one-stick cycle (slip, then one stick phase) exists,
for one setpoint or along a list of setpoints with warm starts.

At a fixed setpoint ``Omega`` the closed loop's Hopf WOB grows like ``exp(a Omega)`` (far
beyond the motor's limit above about 60 rpm on land_3000m), so the route of
:mod:`.limits` (Hopf -> torsional orbits -> grazing -> stick-slip) is not taken. Instead:

1. **A cycle.** Simulation from rest at ``eps = bounds[1]``, then at lower WOBs
   (``_SEED_FRACTIONS`` of the bounds in ``log eps``), until a run settles on stick-slip
   that the shooting problem corrects to a stable one-stick cycle. No run settles on
   stick-slip: ``absent``; runs do, but none corrects (the motor saturates in the stick
   phase, as for soft_torque at 200 kN on land_3000m, or the cycle has another shape):
   ``failed``, the message says why at each tried WOB.
2. **Its lower end** (``f2``). A bisection in ``log eps`` (``_BISECTIONS`` halvings) for the
   lowest WOB where a run started on the lowest cycle found so far settles on a stable
   cycle. From there GR-SL (stick time 0) is first solved for directly (Newton with ``eps``
   free), and taken when it converges below to a stable admissible orbit; otherwise the
   branch is continued down to where its stable part ends: a
   fold where the cycles turn unstable (``F``, the F2 of Fig. 8), another loss of stability
   (``PD``, ``TR``, ``BP``, or ``stability`` when no special point was located), ``MS`` (the
   motor saturates inside the stick phase), or a terminal event of the one-stick cycle
   while stable (``BA``: the reaction reaches break-away inside the stick phase, ``GR-SL``,
   ``BEB``, ``GR``). After an event a run from the last cycle just below it often settles
   on another stable one-stick cycle (on land_3000m with stiff_pi at 50 rpm the branch from
   above meets BA at 22.55 kN, and the window ends at a fold at 22.35 kN); the search goes
   on from there. :attr:`SpeedWindow.f2_type` names the end; stable down to ``bounds[0]``
   is ``partial``.
3. **Its upper end** (``top``), checked cheaply: a stable cycle at ``bounds[1]`` (the
   start itself, or a run from it) means ``top = None`` -- stable up to the bound; a loss
   of stability in between that is regained before ``bounds[1]`` is not seen. Otherwise
   the branch is continued up from the cycle found until its stable part ends as in 2 (a
   motor saturating in the stick phase is the usual end).
4. **GR-SL of the unstable cycles beyond the fold** is not continued to (it would double
   the cost); ``grsl`` is set only when the stable branch itself ends at grazing.

Along setpoints (:func:`speed_stick_slip_windows`) the lower end is extrapolated from the
previous two setpoints; runs from the previous setpoint's cycle at 3 %, 10 %, 30 %, 80 %
above that prediction (or at ``bounds[1]``) until one settles on a stable cycle bracket the
end with the last that did not, and ``_WARM_BISECTIONS`` halvings of that bracket give the
start of step 2; when that fails the setpoint starts cold.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ...model import DrillString, HybridState, ParameterError
from ..continuation import (
    Branch,
    BranchPoint,
    Linearisation,
    Progress,
    PseudoArclength,
    continuation,
    count_unstable,
)
from ..progress import ProgressCallback
from .branches import orbit_continuation_options, simulation_seed
from .cycle_windows import LOSS_TYPES
from .limits import _extrapolate, _interrupted
from .segments import MotorSaturationError, OrbitOptions
from .shooting import SpeedPath, StickSlipProblem

FloatArray = NDArray[np.float64]

SPEED_WINDOW_OK, SPEED_WINDOW_ABSENT, SPEED_WINDOW_PARTIAL, SPEED_WINDOW_FAILED = (
    "ok", "absent", "partial", "failed",
)
_EVENT_TYPES = ("BA", "GR-SL", "BEB", "GR")  # the stick-slip problem's terminal events
# trial Newton steps may leave the orbit's domain (overflowing propagators): such steps
# fail and are retried shorter, so numpy's warnings about them are noise
_NOT_SETTLED = "the run did not settle on stick-slip"
_SATURATION = "MS"  # the motor saturates inside the stick phase
_SEED_FRACTIONS = (1.0, 0.9, 0.8, 0.6, 0.35, 0.2, 0.1)  # of bounds (log eps) tried for a cycle
_BISECTIONS = 7  # halvings of the lower bracket (in log eps) before the continuation
_WARM_BISECTIONS = 4  # the same between the warm trials that failed and succeeded
_RESTARTS = 3  # restarts below an event ending the stable one-stick branch (BA)
_RESTART_STEP = 2e-3  # relative WOB below the event where the restart is simulated
_WARM_MARGINS = (0.03, 0.1, 0.3, 0.8)  # relative WOB above the predicted end tried warm


class SpeedWindow(NamedTuple):
    """The stable stick-slip window at one setpoint (nondimensional ``eps``)."""

    status: str  # ok: f2 found; absent: no stick-slip in bounds; partial: f2 outside; failed
    f2: float | None  # where the stable branch ends going down in eps (see f2_type)
    grsl: float | None  # grazing, when the stable branch itself ends there; else None
    top: float | None  # where the stable branch ends going up; None: stable to bounds[1]
    message: str
    f2_type: str | None = None  # F (fold), PD, TR, BP, BA, GR-SL, BEB, GR or MS


# -- checks ---------------------------------------------------------------------------------
def _check_system(system: DrillString) -> None:
    if system.loop is None:
        raise ParameterError(
            "the speed stick-slip window needs a speed-driven string (DrillString(params, "
            "loop)); this one is torque-driven: use stick_slip_limits"
        )


def _check_setpoint(setpoint: float) -> float:
    value = float(setpoint)
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(
            f"the speed setpoint must be a finite number above 0, got {setpoint!r}"
        )
    return value


def _check_bounds(bounds: tuple[float, float]) -> tuple[float, float]:
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError) as error:
        raise ParameterError(f"the WOB bounds must be two numbers, got {bounds!r}") from error
    if not (math.isfinite(low) and math.isfinite(high)) or not 0.0 < low < high:
        raise ParameterError(
            "the WOB bounds must be finite with 0 < low < high (nondimensional eps), "
            f"got {bounds!r}"
        )
    return low, high


# -- the shooting problem, remembering a saturating motor -----------------------------------
class _WatchedProblem(StickSlipProblem):
    """The stick-slip problem, remembering the WOB where the motor last saturated in the
    stick phase (a continuation sees only a failed Newton step)."""

    saturated_at: float | None = None

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        try:
            return super().linearise(u, p)
        except MotorSaturationError:
            self.saturated_at = p
            raise


@dataclass(frozen=True)
class _End:
    """Where a stable branch ends, with the last stable point before it."""

    value: float
    kind: str
    inside: BranchPoint


def _branch_end(branch: Branch, problem: _WatchedProblem) -> _End | None:
    """The end of the stable part of ``branch`` (from a stable first point), or None when the
    branch stayed stable (it reached its bound, or stopped for a reason the caller reads in
    ``branch.message``)."""
    points = branch.points
    first_unstable = next((k for k, p in enumerate(points) if not p.stable), None)
    if first_unstable is not None:
        k = first_unstable
        losses = [
            s for s in branch.special_points if s.type in LOSS_TYPES and k - 1 <= s.index <= k
        ]
        if losses:
            return _End(losses[0].value, losses[0].type, points[k - 1])
        value = 0.5 * (points[k - 1].param + points[k].param)
        return _End(value, "stability", points[k - 1])
    if branch.message.startswith("stopped at") and branch.special_points:
        last = branch.special_points[-1]
        if last.type in _EVENT_TYPES:
            return _End(last.value, last.type, points[-1])
    if branch.message.startswith("lost the branch") and problem.saturated_at is not None:
        value = points[-1].param
        return _End(value, _SATURATION, points[-1])
    return None


def _stable_run(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    start: BranchPoint,
    going_up: bool,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
    ds_max: float = 3.0,
) -> tuple[Branch, _WatchedProblem]:
    """The branch through the cycle ``start`` continued up or down in ``eps`` until its
    stable part ends (or a bound)."""
    problem = _WatchedProblem(system, path, orbit_options)
    direction = np.zeros(start.state.size + 1)
    direction[-1] = 1.0 if going_up else -1.0
    options = orbit_continuation_options(
        bounds, ds=min(0.2, ds_max), ds_max=ds_max, max_steps=300, refine_tol=1e-3,
        refine_max_iter=4,
    )
    branch = continuation(
        problem, start.state, start.param, PseudoArclength(), options, direction=direction,
        name="stick_slip", progress=progress,
        until=lambda b: _branch_end(b, problem) is not None,
    )
    _interrupted(branch)
    return branch, problem


# -- cycles ----------------------------------------------------------------------------------
class _Cycle(NamedTuple):
    """A corrected stable one-stick cycle and its section state (to simulate from)."""

    point: BranchPoint
    state: HybridState


def _corrected(
    system: DrillString,
    path: SpeedPath,
    u: FloatArray,
    eps: float,
    orbit_options: OrbitOptions | None,
    max_iter: int = 12,
) -> tuple[_Cycle | None, str]:
    """Newton at fixed ``eps`` on the stick-slip cycle from ``u``: the converged, admissible,
    stable cycle, or None and why not."""
    problem = StickSlipProblem(system, path, orbit_options)
    u = np.array(u, dtype=float)
    for _ in range(max_iter):
        try:
            lin = problem.linearise(u, eps)
        except MotorSaturationError:
            return None, "the motor saturates in the stick phase"
        except (ArithmeticError, ValueError) as error:
            return None, f"the cycle is not defined: {error}"
        if not np.all(np.isfinite(lin.residual)):
            return None, "the residual is not finite"
        if float(np.max(np.abs(lin.residual))) <= 1e-9:
            analysis = problem.analyse(u, eps, lin)
            if not analysis.admissible:
                return None, f"not a one-stick cycle: {analysis.reason}"
            n_unstable = count_unstable(analysis.spectrum, "multipliers")
            if n_unstable:
                return None, "the cycle is unstable"
            point = BranchPoint(
                eps, u.copy(), True, 0, analysis.spectrum, dict(analysis.monitors), math.nan
            )
            return _Cycle(point, problem.orbit(u, eps).hybrid_state(system)), ""
        try:
            u = u + np.linalg.solve(lin.jacobian, -lin.residual)
        except np.linalg.LinAlgError:
            return None, "singular Jacobian"
    return None, f"Newton did not converge in {max_iter} iterations"


def _simulated_cycle(
    system: DrillString,
    path: SpeedPath,
    eps: float,
    orbit_options: OrbitOptions | None,
    initial: HybridState | None = None,
) -> tuple[_Cycle | None, str]:
    """The stable one-stick cycle a simulation (from rest, or from ``initial``) settles on
    at ``eps``, corrected; or None and why not."""
    seed = simulation_seed(system, path, eps, initial)
    if seed is None:
        return None, _NOT_SETTLED
    return _corrected(system, path, seed.u, eps, orbit_options)


def _seed_values(bounds: tuple[float, float]) -> list[float]:
    low, high = bounds
    return [low * (high / low) ** f for f in _SEED_FRACTIONS]


def _cold_cycle(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    orbit_options: OrbitOptions | None,
) -> tuple[_Cycle | None, list[str]]:
    """A stable cycle by simulation from rest, at the highest of the tried WOBs where one is
    found; and notes on the WOBs that failed."""
    notes: list[str] = []
    for eps in _seed_values(bounds):
        cycle, reason = _simulated_cycle(system, path, eps, orbit_options)
        if cycle is not None:
            return cycle, notes
        notes.append(f"eps {eps:.6g}: {reason}")
    return None, notes


def _bisect_lower(
    system: DrillString,
    path: SpeedPath,
    low: float,
    cycle: _Cycle,
    orbit_options: OrbitOptions | None,
    halvings: int,
) -> _Cycle:
    """Bisection in ``log eps`` between ``low`` and the stable ``cycle`` for the lowest WOB
    where a run started on the lowest cycle found so far settles on a stable one-stick
    cycle; returns that cycle."""
    low_log, high_log = math.log(low), math.log(cycle.point.param)
    for _ in range(halvings):
        middle = 0.5 * (low_log + high_log)
        found, _ = _simulated_cycle(system, path, math.exp(middle), orbit_options, cycle.state)
        if found is None:
            low_log = middle
        else:
            cycle, high_log = found, middle
    return cycle


# -- one window ------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Result:
    window: SpeedWindow
    start: _Cycle | None  # the stable cycle the lower end was continued from (warm starts)


def _top(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    cycle: _Cycle,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> tuple[float | None, str]:
    """The upper end of the window and how it was found (see the module doc)."""
    if cycle.point.param == bounds[1]:
        return None, "stable at the upper bound"
    at_top, _ = _simulated_cycle(system, path, bounds[1], orbit_options, cycle.state)
    if at_top is not None:
        return None, "stable at the upper bound"
    branch, problem = _stable_run(
        system, path, bounds, cycle.point, True, orbit_options, progress
    )
    end = _branch_end(branch, problem)
    if end is None:
        return None, f"stable going up ({branch.message})"
    return end.value, f"top {end.kind}"


def _grazing_below(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    cycle: _Cycle,
    orbit_options: OrbitOptions | None,
    max_iter: int = 10,
) -> _End | None:
    """GR-SL solved directly from the stable cycle ``cycle``: Newton on the cycle with its
    stick time ``T2 = 0`` and ``eps`` free. Accepted only if it converges below ``cycle``
    inside ``bounds`` to an admissible orbit that is still stable (not the grazing of the
    unstable cycles beyond a fold); None otherwise (the caller then continues the branch)."""
    problem = StickSlipProblem(system, path, orbit_options)
    stick_time = problem.k + 1
    z = np.append(cycle.point.state, cycle.point.param)
    row = np.zeros(z.size)
    row[stick_time] = 1.0
    for _ in range(max_iter):
        try:
            lin = problem.linearise(z[:-1], float(z[-1]))
        except (ArithmeticError, ValueError):
            return None
        residual = np.append(lin.residual, z[stick_time])
        if not np.all(np.isfinite(residual)):
            return None
        if float(np.max(np.abs(residual))) <= 1e-9:
            break
        matrix = np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), row])
        try:
            z = z + np.linalg.solve(matrix, -residual)
        except np.linalg.LinAlgError:
            return None
    else:
        return None
    eps = float(z[-1])
    if not bounds[0] <= eps < cycle.point.param:
        return None
    analysis = problem.analyse(z[:-1], eps, lin)
    if not analysis.admissible or count_unstable(analysis.spectrum, "multipliers"):
        return None
    return _End(eps, "GR-SL", cycle.point)


def _lower(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    start: _Cycle,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> tuple[_End | None, str]:
    """The lower end of the window below the stable cycle ``start`` and the branch's message.

    Where the one-stick branch ends at an event while stable (``BA``: the cycle changes its
    stick phase), a run from its last cycle just below the event may settle on another
    stable one-stick cycle; the search goes on from there (at most ``_RESTARTS`` times)."""
    grazing = _grazing_below(system, path, bounds, start, orbit_options)
    if grazing is not None:
        return grazing, "GR-SL solved from the cycle above it"
    cycle = start
    for _ in range(_RESTARTS + 1):
        branch, problem = _stable_run(
            system, path, bounds, cycle.point, False, orbit_options, progress, ds_max=1.0
        )
        end = _branch_end(branch, problem)
        if end is None or end.kind not in _EVENT_TYPES:
            return end, branch.message
        state = problem.orbit(end.inside.state, end.inside.param).hybrid_state(system)
        below = end.value * (1.0 - _RESTART_STEP)
        if below <= bounds[0]:
            return end, branch.message
        found, _ = _simulated_cycle(system, path, below, orbit_options, state)
        if found is None:
            return end, branch.message
        cycle = found
    return end, branch.message


def _window(
    lower: _End | None, message: str, top: float | None, top_note: str, bounds: tuple[float, float]
) -> SpeedWindow:
    if lower is not None:
        grsl = lower.value if lower.kind == "GR-SL" else None
        return SpeedWindow(
            SPEED_WINDOW_OK, lower.value, grsl, top, f"F2 {lower.kind}; {top_note}", lower.kind
        )
    if message.startswith("reached the bound"):
        return SpeedWindow(
            SPEED_WINDOW_PARTIAL, None, None, top,
            f"stable down to the lower bound {bounds[0]:.6g}; {top_note}",
        )
    return SpeedWindow(SPEED_WINDOW_FAILED, None, None, top, f"going down: {message}")


def _cold_window(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> _Result:
    cycle, notes = _cold_cycle(system, path, bounds, orbit_options)
    if cycle is None:
        detail = "; ".join(notes)
        if any(_NOT_SETTLED not in note for note in notes):
            # runs did settle on stick-slip, but not on a cycle this layer computes
            message = f"stick-slip found in {bounds}, but no stable one-stick cycle ({detail})"
            return _Result(SpeedWindow(SPEED_WINDOW_FAILED, None, None, None, message), None)
        message = f"no stick-slip found in {bounds} ({detail})"
        return _Result(SpeedWindow(SPEED_WINDOW_ABSENT, None, None, None, message), None)
    top, note = _top(system, path, bounds, cycle, orbit_options, progress)
    at_bound, _ = _simulated_cycle(system, path, bounds[0], orbit_options, cycle.state)
    if at_bound is not None:
        message = f"reached the bound {path.vary} = {bounds[0]:.10g}"
        return _Result(_window(None, message, top, note, bounds), at_bound)
    lowest = _bisect_lower(system, path, bounds[0], cycle, orbit_options, _BISECTIONS)
    lower, message = _lower(system, path, bounds, lowest, orbit_options, progress)
    return _Result(_window(lower, message, top, note, bounds), lowest)


def speed_stick_slip_window(
    system: DrillString,
    setpoint: float,
    bounds: tuple[float, float],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: Progress | None = None,
) -> SpeedWindow:
    """The stable stick-slip window of the speed-driven ``system`` at the nondimensional
    speed ``setpoint``, searched for ``eps`` in ``bounds`` (see the module doc for the
    method). ParameterError on a torque-driven string, a setpoint not above 0, or bounds that
    are not ``0 < low < high``; KeyboardInterrupt when interrupted."""
    _check_system(system)
    path = SpeedPath("eps", _check_setpoint(setpoint))
    checked = _check_bounds(bounds)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _cold_window(system, path, checked, orbit_options, progress).window


# -- along setpoints -------------------------------------------------------------------------
def _warm_window(
    system: DrillString,
    path: SpeedPath,
    bounds: tuple[float, float],
    previous: _Cycle,
    predicted: float,
    orbit_options: OrbitOptions | None,
) -> _Result | None:
    """The window from the previous setpoint's cycle ``previous`` and a predicted lower end
    ``predicted``: a run from that cycle a little above the prediction, corrected, then
    continued down. None when no margin gives a stable cycle or the branch does not end
    going down (the caller then starts cold)."""
    cycle = None
    below = max(bounds[0], predicted / (1.0 + _WARM_MARGINS[1]))  # guessed below the end
    for margin in _WARM_MARGINS:  # the last trial is at the upper bound at most
        eps = min(max(predicted * (1.0 + margin), bounds[0]), bounds[1])
        cycle, _ = _simulated_cycle(system, path, eps, orbit_options, previous.state)
        if cycle is not None or eps == bounds[1]:
            break
        below = eps
    if cycle is None:
        return None
    if below < cycle.point.param:
        cycle = _bisect_lower(system, path, below, cycle, orbit_options, _WARM_BISECTIONS)
    lower, message = _lower(system, path, bounds, cycle, orbit_options, None)
    if lower is None and not message.startswith("reached the bound"):
        return None
    top, note = _top(system, path, bounds, cycle, orbit_options, None)
    return _Result(_window(lower, message, top, note, bounds), cycle)


def _predicted_end(ends: Sequence[tuple[float, float]], setpoint: float) -> float | None:
    """The lower end at ``setpoint`` extrapolated linearly from the last two (or the last)."""
    guess = _extrapolate([(s, np.array([e])) for s, e in ends], setpoint)
    return None if guess is None else float(guess[0])


def speed_stick_slip_windows(
    system: DrillString,
    setpoints: Sequence[float],
    bounds: tuple[float, float] | Callable[[float], tuple[float, float]],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: ProgressCallback | None = None,
) -> list[SpeedWindow]:
    """:func:`speed_stick_slip_window` at each of ``setpoints`` (in the order given), each
    started from the previous setpoint's cycle just above the lower end extrapolated from the
    previous two, cold when that fails. ``bounds`` is one interval or a function of the
    setpoint. Ctrl-C returns the windows computed so far (a shorter list). ``progress``
    counts the setpoints done."""
    _check_system(system)
    checked = [_check_setpoint(s) for s in setpoints]
    results: list[SpeedWindow] = []
    ends: list[tuple[float, float]] = []
    previous: _Cycle | None = None
    try:
        if progress is not None:
            progress(0, len(checked), "")
        for setpoint in checked:
            window = _check_bounds(bounds(setpoint) if callable(bounds) else bounds)
            path = SpeedPath("eps", setpoint)
            predicted = _predicted_end(ends, setpoint)
            result, how = None, "warm"
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                if previous is not None and predicted is not None:
                    result = _warm_window(
                        system, path, window, previous, predicted, orbit_options
                    )
                if result is None:
                    how, ends = "cold", []
                    result = _cold_window(system, path, window, orbit_options, None)
            f2 = result.window.f2
            if f2 is not None and result.start is not None:
                ends.append((setpoint, f2))
                previous = result.start
            else:
                ends, previous = [], None
            results.append(result.window)
            if progress is not None:
                w = result.window
                progress(
                    len(results), len(checked),
                    f"setpoint {setpoint:g} ({how}): {w.status}, F2 {w.f2}, top {w.top}",
                )
    except KeyboardInterrupt:
        pass
    return results


__all__ = [
    "SPEED_WINDOW_ABSENT",
    "SPEED_WINDOW_FAILED",
    "SPEED_WINDOW_OK",
    "SPEED_WINDOW_PARTIAL",
    "SpeedWindow",
    "speed_stick_slip_window",
    "speed_stick_slip_windows",
]
