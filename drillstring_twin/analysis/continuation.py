"""Pseudo-arclength continuation of ``F(u, p) = 0``, after BifurcationKit's split into a
problem (what to solve), an algorithm (how to step) and options (how far, how finely).

A problem supplies ``F``, ``dF/du`` and ``dF/dp`` at a point and, for a converged point,
its spectrum (equilibrium eigenvalues or Floquet multipliers), named monitor values and
whether the point is admissible. :func:`continuation` returns a :class:`Branch`: converged
points only, with stability and monitors, the special points it detected and refined
(folds ``F`` from the sign of ``dp/ds``; stability changes classified from the spectrum:
``H``/``BP`` for eigenvalues, ``TR``/``PD``/``BP`` for multipliers; events where a monitor
crosses a level, as in COCO), and every Newton failure with the parameter value where it
happened. A run interrupted by Ctrl-C returns what it has computed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
SpectrumKind = Literal["eigenvalues", "multipliers", "none"]
Progress = Callable[[str], None]

_REAL_TOL = 1e-7  # |Im| below this (relative) counts as a real eigenvalue/multiplier


class Linearisation(NamedTuple):
    """``F(u, p)``, ``dF/du`` and ``dF/dp`` at one point."""

    residual: FloatArray
    jacobian: FloatArray
    param_derivative: FloatArray


@dataclass(frozen=True)
class PointAnalysis:
    """What a problem says about a converged point."""

    spectrum: ComplexArray = field(default_factory=lambda: np.zeros(0, dtype=complex))
    monitors: Mapping[str, float] = field(default_factory=dict)
    admissible: bool = True
    reason: str = ""


@dataclass(frozen=True)
class MonitorEvent:
    """A special point where monitor ``monitor`` crosses ``level`` (COCO-style event).

    A terminal event ends the branch at the refined point.
    """

    type: str
    monitor: str
    level: float = 0.0
    terminal: bool = False


class ContinuationProblem(Protocol):
    """``F(u, p) = 0`` with its linearisation and the analysis of converged points."""

    @property
    def param_name(self) -> str:
        """Name of the continuation parameter ``p``."""
        ...

    @property
    def spectrum_kind(self) -> SpectrumKind:
        """How the spectrum decides stability."""
        ...

    @property
    def events(self) -> Sequence[MonitorEvent]:
        """Monitor events to detect."""
        ...

    def linearise(self, u: FloatArray, p: float) -> Linearisation:
        """``F``, ``dF/du``, ``dF/dp`` at ``(u, p)``; raise ``ArithmeticError`` or
        ``ValueError`` where ``F`` is not defined."""
        ...

    def analyse(self, u: FloatArray, p: float, linearisation: Linearisation) -> PointAnalysis:
        """Spectrum, monitors and admissibility of the converged point ``(u, p)``."""
        ...


@dataclass(frozen=True)
class PseudoArclength:
    """Tangent predictor, corrector on the hyperplane normal to the tangent.

    The arclength norm is ``theta |du|^2 + (1 - theta) dp^2``.
    """

    theta: float = 0.5


@dataclass(frozen=True)
class Natural:
    """Parameter stepping: predictor ``(u, p + ds)``, corrector at fixed ``p``; stops at folds."""


Algorithm = PseudoArclength | Natural


@dataclass(frozen=True)
class ContinuationOptions:
    """Step bounds, tolerances and detection switches."""

    ds: float = 0.05
    ds_min: float = 1e-5
    ds_max: float = 1.0
    max_steps: int = 400
    param_min: float = -math.inf
    param_max: float = math.inf
    newton_tol: float = 1e-9
    newton_max_iter: int = 10
    max_turn: float = 0.6  # radians between successive tangents before a step is retried
    grow: float = 1.5
    shrink: float = 0.5
    detect_folds: bool = True
    detect_bifurcations: bool = True
    detect_events: bool = True
    refine_tol: float = 1e-10  # arclength width of the final bracket of a special point
    refine_max_iter: int = 40

    def __post_init__(self) -> None:
        if not 0.0 < self.ds_min <= abs(self.ds) <= self.ds_max:
            raise ValueError(f"need 0 < ds_min <= |ds| <= ds_max, got {self}")
        if self.max_steps < 1 or self.newton_max_iter < 1:
            raise ValueError("max_steps and newton_max_iter must be >= 1")
        if not self.param_min < self.param_max:
            raise ValueError(f"param_min {self.param_min} must be below param_max {self.param_max}")


@dataclass(frozen=True)
class BranchPoint:
    """A converged point of a branch."""

    param: float
    state: FloatArray
    stable: bool | None
    n_unstable: int
    spectrum: ComplexArray
    monitors: Mapping[str, float]
    tangent_param: float  # dp/ds of the unit tangent at this point


@dataclass(frozen=True)
class BifurcationPoint:
    """A special point: ``type`` (F, H, TR, PD, BP or an event's type) where parameter
    ``param`` equals ``value``, with the converged ``state``. ``refined`` is false when the
    bracket could not be narrowed to the tolerance (the point is then the best converged
    point of the bracket)."""

    type: str
    param: str
    value: float
    state: FloatArray
    monitors: Mapping[str, float]
    refined: bool
    index: int  # position of the point in Branch.points


@dataclass(frozen=True)
class Failure:
    """A Newton failure or a lost branch, at the last converged parameter value."""

    param: float
    reason: str


@dataclass
class Branch:
    """Result of :func:`continuation`: converged points in order, special points, failures."""

    name: str
    param: str
    points: list[BranchPoint] = field(default_factory=list)
    special_points: list[BifurcationPoint] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    message: str = ""
    interrupted: bool = False

    @property
    def params(self) -> FloatArray:
        """Parameter values of the points."""
        return np.array([point.param for point in self.points])

    def monitor(self, name: str) -> FloatArray:
        """Values of one monitor along the branch."""
        return np.array([point.monitors[name] for point in self.points])


# -- spectra ------------------------------------------------------------------------------
def count_unstable(spectrum: ComplexArray, kind: SpectrumKind) -> int:
    """Eigenvalues with positive real part, or multipliers outside the unit circle."""
    if kind == "eigenvalues":
        return int(np.sum(spectrum.real > 0.0))
    if kind == "multipliers":
        return int(np.sum(np.abs(spectrum) > 1.0))
    return 0


def _is_real(values: ComplexArray) -> NDArray[np.bool_]:
    return np.abs(values.imag) <= _REAL_TOL * np.maximum(1.0, np.abs(values))


class _Test(NamedTuple):
    value: float  # changes sign at the crossing
    genuine: bool  # the factor nearest to zero is of the kind the label names


def _product_test(genuine: Sequence[float], other: Sequence[float]) -> _Test:
    """Sign of the product of all factors, magnitude of the smallest one."""
    factors = np.array([*genuine, *other], dtype=float)
    if factors.size == 0:
        return _Test(1.0, False)
    sign = -1.0 if int(np.sum(factors < 0.0)) % 2 else 1.0
    nearest = int(np.argmin(np.abs(factors)))
    return _Test(sign * float(abs(factors[nearest])), nearest < len(genuine))


def bifurcation_tests(spectrum: ComplexArray, kind: SpectrumKind) -> dict[str, _Test]:
    """Test functions of the stability boundary, smooth along a branch.

    Multipliers: ``TR`` from ``prod_{i<j} (mu_i mu_j - 1)`` (zero on a complex pair on the
    unit circle, or at a neutral saddle of two reciprocal real multipliers, which is not
    ``genuine``), ``PD`` from ``prod (1 + mu)``, ``BP`` from ``prod (mu - 1)``.
    Eigenvalues: ``H`` from ``prod_{i<j} (lambda_i + lambda_j)``, ``BP`` from ``prod lambda``.
    Each value has the sign of its product and the size of the factor nearest to zero, so
    collisions of eigenvalues on the real axis do not change its sign.
    """
    real = _is_real(spectrum)
    reals = np.sort(spectrum[real].real)
    upper = spectrum[~real & (spectrum.imag > 0.0)]
    i, j = np.triu_indices(reals.size, k=1)
    if kind == "eigenvalues":
        return {
            "H": _product_test(list(2.0 * upper.real), list(reals[i] + reals[j])),
            "BP": _product_test(list(reals), []),
        }
    if kind == "multipliers":
        return {
            "TR": _product_test(list(np.abs(upper) ** 2 - 1.0), list(reals[i] * reals[j] - 1.0)),
            "PD": _product_test(list(1.0 + reals), []),
            "BP": _product_test(list(reals - 1.0), []),
        }
    return {}


# -- the continuation ---------------------------------------------------------------------
@dataclass
class _Solution:
    """A converged point with everything the stepping needs."""

    z: FloatArray  # (u, p)
    linearisation: Linearisation
    tangent: FloatArray
    analysis: PointAnalysis
    n_unstable: int
    iterations: int
    tests: dict[str, _Test]


class _Stepper:
    """The state of one continuation run."""

    def __init__(
        self,
        problem: ContinuationProblem,
        algorithm: Algorithm,
        options: ContinuationOptions,
    ) -> None:
        self.problem = problem
        self.algorithm = algorithm
        self.options = options
        theta = algorithm.theta if isinstance(algorithm, PseudoArclength) else 0.5
        self.theta = theta

    # -- linear algebra ------------------------------------------------------------------
    def weighted(self, v: FloatArray) -> FloatArray:
        """``W v`` for the arclength inner product ``<a, b> = a^T W b``."""
        w = v * self.theta
        w[-1] = v[-1] * (1.0 - self.theta)
        return w

    def norm(self, v: FloatArray) -> float:
        return math.sqrt(float(np.dot(v, self.weighted(v))))

    def bordered(self, lin: Linearisation, row: FloatArray) -> FloatArray:
        """The Jacobian of ``F`` in ``(u, p)`` with ``row`` appended."""
        return np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), row])

    def tangent(self, lin: Linearisation, previous: FloatArray) -> FloatArray:
        """Unit tangent of the branch, oriented along ``previous``."""
        rhs = np.zeros(previous.size)
        rhs[-1] = 1.0
        t = np.asarray(
            np.linalg.solve(self.bordered(lin, self.weighted(previous)), rhs), dtype=np.float64
        )
        if not np.all(np.isfinite(t)):
            raise np.linalg.LinAlgError("singular bordered Jacobian")
        t /= self.norm(t)
        if float(np.dot(t, self.weighted(previous))) < 0.0:
            t = -t
        return t

    # -- Newton --------------------------------------------------------------------------
    def newton(
        self, z_guess: FloatArray, normal: FloatArray | None
    ) -> tuple[FloatArray, Linearisation, int] | str:
        """Correct ``z_guess`` onto ``F = 0``: on the hyperplane through it normal to
        ``normal`` (weighted), or at fixed ``p`` when ``normal`` is None.

        Returns the converged point, its linearisation and the iteration count, or a
        reason for failure.
        """
        z = z_guess.copy()
        tol = self.options.newton_tol
        first = math.inf
        for iteration in range(self.options.newton_max_iter + 1):
            try:
                lin = self.problem.linearise(z[:-1], float(z[-1]))
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as error:
                return f"residual undefined: {error}"
            residual = lin.residual
            if normal is not None:
                constraint = float(np.dot(self.weighted(normal), z - z_guess))
                size = max(float(np.max(np.abs(residual), initial=0.0)), abs(constraint))
            else:
                size = float(np.max(np.abs(residual), initial=0.0))
            if not math.isfinite(size):
                return "residual is not finite"
            if size <= tol:
                return z, lin, iteration
            if iteration == self.options.newton_max_iter:
                break
            if iteration == 0:
                first = size
            elif size > 1e4 * max(first, tol):
                return f"Newton diverged (residual {size:.3g})"
            try:
                if normal is not None:
                    matrix = self.bordered(lin, self.weighted(normal))
                    step = np.linalg.solve(matrix, -np.append(residual, constraint))
                else:
                    step = np.zeros_like(z)
                    step[:-1] = np.linalg.solve(lin.jacobian, -residual)
            except np.linalg.LinAlgError:
                return "singular Jacobian"
            if not np.all(np.isfinite(step)):
                return "singular Jacobian"
            z = z + step
        return f"no convergence in {self.options.newton_max_iter} Newton iterations"

    def solution(
        self, z: FloatArray, lin: Linearisation, previous_tangent: FloatArray, iterations: int
    ) -> _Solution:
        """Tangent and analysis of a converged point."""
        tangent = self.tangent(lin, previous_tangent)
        analysis = self.problem.analyse(z[:-1], float(z[-1]), lin)
        kind = self.problem.spectrum_kind
        n_unstable = count_unstable(analysis.spectrum, kind)
        tests = bifurcation_tests(analysis.spectrum, kind)
        return _Solution(z, lin, tangent, analysis, n_unstable, iterations, tests)

    def point_at(self, base: _Solution, s: float) -> _Solution | None:
        """The branch point at arclength ``s`` from ``base`` (pseudo-arclength corrector)."""
        if isinstance(self.algorithm, Natural):
            guess = base.z.copy()
            guess[-1] += math.copysign(s, base.tangent[-1])
            result = self.newton(guess, None)
        else:
            result = self.newton(base.z + s * base.tangent, base.tangent)
        if isinstance(result, str):
            return None
        z, lin, iterations = result
        try:
            return self.solution(z, lin, base.tangent, iterations)
        except np.linalg.LinAlgError:
            return None


def _branch_point(solution: _Solution, kind: SpectrumKind) -> BranchPoint:
    stable = None if kind == "none" else solution.n_unstable == 0
    return BranchPoint(
        param=float(solution.z[-1]),
        state=solution.z[:-1].copy(),
        stable=stable,
        n_unstable=solution.n_unstable,
        spectrum=solution.analysis.spectrum,
        monitors=dict(solution.analysis.monitors),
        tangent_param=float(solution.tangent[-1]),
    )


@dataclass
class _Candidate:
    type: str
    s: float
    solution: _Solution
    refined: bool
    terminal: bool


def _illinois(
    test: Callable[[float], tuple[float, _Solution] | None],
    s_hi: float,
    g_lo: float,
    g_hi: float,
    lo_solution: _Solution,
    hi_solution: _Solution,
    tol: float,
    max_iter: int,
) -> tuple[float, _Solution, bool]:
    """Zero of ``test`` on ``[0, s_hi]`` (values of opposite sign at the ends) by the
    Illinois method; returns (s, solution at s, converged).

    Where the corrector fails, the bracket is cut there and bisected; an unconverged
    search returns the best point on the side of ``s = 0``.
    """
    lo, hi = 0.0, s_hi
    best_lo, best_hi = lo_solution, hi_solution
    side = 0
    bisect = False
    for _ in range(max_iter):
        if abs(hi - lo) <= tol:
            break
        s = 0.5 * (lo + hi) if bisect else (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not min(lo, hi) < s < max(lo, hi):
            s = 0.5 * (lo + hi)
        evaluated = test(s)
        if evaluated is None:
            hi, bisect = s, True
            continue
        g, solution = evaluated
        if g == 0.0:
            return s, solution, True
        if (g > 0.0) == (g_lo > 0.0):
            lo, g_lo, best_lo = s, g, solution
            if side == -1:
                g_hi *= 0.5
            side = -1
        else:
            hi, g_hi, best_hi = s, g, solution
            bisect = False
            if side == 1:
                g_lo *= 0.5
            side = 1
    converged = abs(hi - lo) <= 10.0 * tol and not bisect
    if converged and abs(g_hi) < abs(g_lo):
        return hi, best_hi, True
    return lo, best_lo, converged


def continuation(
    problem: ContinuationProblem,
    u0: FloatArray,
    p0: float,
    algorithm: Algorithm | None = None,
    options: ContinuationOptions | None = None,
    *,
    direction: FloatArray | None = None,
    name: str = "branch",
    progress: Progress | None = None,
    until: Callable[[Branch], bool] | None = None,
) -> Branch:
    """Continue the solutions of ``problem`` from ``(u0, p0)``.

    ``direction`` (length ``len(u0) + 1``) picks the way to go (default: increasing ``p``,
    or decreasing when ``options.ds < 0``); the start point is corrected on the hyperplane
    normal to it (at fixed ``p`` for the natural algorithm). ``until``, called after every
    step that found special points, ends the run when it returns true.
    """
    algorithm = algorithm or PseudoArclength()
    options = options or ContinuationOptions()
    stepper = _Stepper(problem, algorithm, options)
    kind = problem.spectrum_kind
    branch = Branch(name=name, param=problem.param_name)
    size = np.asarray(u0).size + 1
    if direction is None:
        direction = np.zeros(size)
        direction[-1] = math.copysign(1.0, options.ds)
    direction = np.asarray(direction, dtype=float)
    if direction.shape != (size,) or not np.any(direction):
        raise ValueError(f"direction must be a non-zero vector of length {size}")
    z0 = np.append(np.asarray(u0, dtype=float), float(p0))
    try:
        start = stepper.newton(z0, direction if isinstance(algorithm, PseudoArclength) else None)
        if isinstance(start, str):
            branch.failures.append(Failure(float(p0), f"start point: {start}"))
            branch.message = f"the start point did not converge: {start}"
            return branch
        try:
            current = stepper.solution(start[0], start[1], direction / stepper.norm(direction),
                                       start[2])
        except np.linalg.LinAlgError as error:
            branch.failures.append(Failure(float(p0), f"start point: {error}"))
            branch.message = "the start point is singular"
            return branch
        _run(stepper, branch, current, kind, progress, until)
    except KeyboardInterrupt:
        branch.interrupted = True
        branch.message = f"interrupted after {len(branch.points)} points"
    return branch


def _run(
    stepper: _Stepper,
    branch: Branch,
    current: _Solution,
    kind: SpectrumKind,
    progress: Progress | None,
    until: Callable[[Branch], bool] | None,
) -> None:
    """The stepping loop (fills ``branch`` in place)."""
    options = stepper.options
    if not current.analysis.admissible:
        branch.message = f"the start point is not admissible: {current.analysis.reason}"
        branch.failures.append(Failure(float(current.z[-1]), branch.message))
        return
    branch.points.append(_branch_point(current, kind))
    ds = abs(options.ds)
    first_step = True
    for step in range(options.max_steps):
        p = float(current.z[-1])
        if progress is not None:
            progress(f"{branch.name}: step {step}, {branch.param} = {p:.6g}, ds = {ds:.3g}")
        new = stepper.point_at(current, ds)
        if new is not None:
            turn = float(np.dot(new.tangent, stepper.weighted(current.tangent)))
            if turn < math.cos(options.max_turn) and ds > options.ds_min:
                new = None
        if new is None:
            if ds <= options.ds_min:
                reason = f"Newton failed at ds = {ds:.3g} from {branch.param} = {p:.10g}"
                branch.failures.append(Failure(p, reason))
                branch.message = f"lost the branch: {reason}"
                return
            ds = max(options.ds_min, ds * options.shrink)
            continue
        candidates = _detect(stepper, current, new, ds, kind, skip_start=first_step)
        stop = ""
        for candidate in candidates:
            point = _branch_point(candidate.solution, kind)
            if candidate.s > 0.0:
                branch.points.append(point)
            branch.special_points.append(
                BifurcationPoint(
                    type=candidate.type,
                    param=branch.param,
                    value=point.param,
                    state=point.state,
                    monitors=point.monitors,
                    refined=candidate.refined,
                    index=len(branch.points) - 1,
                )
            )
            if candidate.terminal:
                stop = f"stopped at {candidate.type}, {branch.param} = {point.param:.10g}"
        if stop:
            branch.message = stop
            return
        p_new = float(new.z[-1])
        if not options.param_min <= p_new <= options.param_max:
            bound = options.param_max if p_new > options.param_max else options.param_min
            edge = _refine_bound(stepper, current, new, ds, bound)
            if edge is not None:
                branch.points.append(_branch_point(edge, kind))
            branch.message = f"reached the bound {branch.param} = {bound:.10g}"
            return
        if not new.analysis.admissible:
            reason = f"the solution left the admissible set: {new.analysis.reason}"
            branch.failures.append(Failure(p_new, reason))
            branch.message = f"{reason} ({branch.param} = {p_new:.10g})"
            return
        branch.points.append(_branch_point(new, kind))
        if candidates and until is not None and until(branch):
            branch.message = f"stopped on request after {branch.special_points[-1].type}"
            return
        if new.iterations <= 2:
            ds = min(options.ds_max, ds * options.grow)
        elif new.iterations >= 5:
            ds = max(options.ds_min, ds * options.shrink)
        current = new
        first_step = False
    branch.message = f"reached max_steps = {options.max_steps}"


def _refine_bound(
    stepper: _Stepper, base: _Solution, new: _Solution, ds: float, bound: float
) -> _Solution | None:
    """The branch point where ``p`` equals ``bound``, between ``base`` and ``new``."""

    def test(s: float) -> tuple[float, _Solution] | None:
        solution = stepper.point_at(base, s)
        return None if solution is None else (float(solution.z[-1]) - bound, solution)

    _, solution, converged = _illinois(
        test, ds, float(base.z[-1]) - bound, float(new.z[-1]) - bound, base, new,
        stepper.options.refine_tol, stepper.options.refine_max_iter,
    )
    if not converged or not stepper.options.param_min - 1e-9 <= float(solution.z[-1]) <= (
        stepper.options.param_max + 1e-9
    ):
        return None
    return solution


def _detect(
    stepper: _Stepper,
    base: _Solution,
    new: _Solution,
    ds: float,
    kind: SpectrumKind,
    skip_start: bool,
) -> list[_Candidate]:
    """Special points between ``base`` (arclength 0) and ``new`` (arclength ``ds``), refined
    and ordered along the branch; nothing after the first terminal event."""
    options = stepper.options
    problem = stepper.problem
    tests: list[tuple[str, bool, Callable[[_Solution], float]]] = []
    if options.detect_events:
        for event in problem.events:
            def monitor_test(solution: _Solution, e: MonitorEvent = event) -> float:
                return float(solution.analysis.monitors[e.monitor]) - e.level

            g0, g1 = monitor_test(base), monitor_test(new)
            if skip_start and abs(g0) <= 1e-9:
                continue
            if math.isfinite(g0) and math.isfinite(g1) and (g0 > 0.0) != (g1 > 0.0):
                tests.append((event.type, event.terminal, monitor_test))
    if options.detect_folds and isinstance(stepper.algorithm, PseudoArclength):
        def fold_test(solution: _Solution) -> float:
            return float(solution.tangent[-1])

        flat_start = skip_start and abs(fold_test(base)) <= 1e-6
        if not flat_start and (fold_test(base) > 0.0) != (fold_test(new) > 0.0):
            tests.append(("F", False, fold_test))
    if options.detect_bifurcations:
        fold_found = any(label == "F" for label, _, _ in tests)
        for label in base.tests:
            if label == "BP" and fold_found:
                continue  # the real multiplier (eigenvalue) through 1 (0) at a fold

            def spectrum_test(solution: _Solution, label: str = label) -> float:
                return solution.tests[label].value

            if (spectrum_test(base) > 0.0) != (spectrum_test(new) > 0.0):
                tests.append((label, False, spectrum_test))
    found: list[_Candidate] = []
    for label, terminal, test_function in tests:
        g_lo, g_hi = test_function(base), test_function(new)

        def evaluate(
            s: float, f: Callable[[_Solution], float] = test_function
        ) -> tuple[float, _Solution] | None:
            solution = stepper.point_at(base, s)
            return None if solution is None else (f(solution), solution)

        s, solution, converged = _illinois(
            evaluate, ds, g_lo, g_hi, base, new, options.refine_tol, options.refine_max_iter
        )
        if label in solution.tests and not solution.tests[label].genuine:
            continue  # e.g. a neutral saddle, not a torus point
        if skip_start and s <= 10.0 * options.refine_tol:
            continue  # a property of the start point itself (e.g. a grazing orbit)
        found.append(_Candidate(label, s, solution, converged, terminal))
    found.sort(key=lambda c: c.s)
    ends = [c for c in found if c.terminal]
    if not ends:
        return found
    # the first terminal event ends the step; of terminal events at the same place the one
    # listed first by the problem wins, and a fold there (e.g. at grazing) is the same point
    near = 1e-6 * (1.0 + abs(ds))
    first = ends[0].s
    order = [event.type for event in problem.events]
    end = min(
        (c for c in ends if c.s - first <= near),
        key=lambda c: order.index(c.type) if c.type in order else len(order),
    )
    return [c for c in found if c.s < first - near] + [end]
