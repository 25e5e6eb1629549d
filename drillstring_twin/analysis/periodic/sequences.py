"""Stick-slip families through changes of their segment sequence, and branch switching at
period doubling (COCO's view of a hybrid periodic orbit as a list of segments).

A family of :class:`~.shooting.StickSlipProblem` cycles is continued piece by piece. A
piece ends at a terminal event that changes the sequence, and the next piece starts there
with the new sequence:

* **GR**, the bit speed grazes 0 inside a slip phase: at that instant the bit stops with the
  reaction at break-away, so the slip phase splits there and a stick phase of zero length
  is inserted (``s -> s + 1`` stick phases per period);
* **GR-SL** with ``s > 1``, a stick phase shrinks to zero: the two slip phases around it
  merge (``s -> s - 1``);
* a slip phase shrinks to zero (``s > 1``; the piece cannot go on, as a slip phase has no
  negative length): the two stick phases around it merge (``s -> s - 1``). The merged
  stick phase touches break-away inside, a BA point of the shorter sequence;
* **BA**, the reaction touches break-away inside a stick phase: a short slip phase is born
  there (``s -> s + 1``). A slip phase of length 0 makes the problem degenerate (its stop
  condition vanishes to second order), so the new piece starts just past BA
  (:data:`BA_OFFSET`): where the old, now virtual, cycle's reaction first reaches
  break-away the bit slips until it stops, and the stick goes on after that.

When a vanishing phase is next to the section, the section moves to another break-away.
Backward slip is not followed: a cycle whose reaction reaches backward break-away is not
admissible, and its piece ends there.

At a period-doubling point PD the cycle traversed twice solves the problem with ``2 s``
stick phases, and there the Jacobian of the doubled problem has a two-dimensional null
space: the doubled branch leaves along the null vector that breaks the symmetry of the two
halves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ...model import variational as var
from ..continuation import (
    BifurcationPoint,
    Branch,
    ContinuationOptions,
    Progress,
    PseudoArclength,
    continuation,
)
from .branches import Seed, orbit_continuation_options
from .segments import slip_field, slip_segment, stick_command
from .shooting import StickSlipProblem

FloatArray = NDArray[np.float64]

MAX_PIECES = 8
"""Pieces of one family (segment-sequence changes plus one) before the continuation stops."""

START_STEP = 1e-4
"""A new piece starts this far (along its unit tangent in ``(u, p)``) from the sequence
change or branch point."""

DIP_SAMPLES = 200
"""Pieces of a slip phase sampled to find the time of its bit-speed minimum."""

BA_OFFSET = 1e-6
"""At a BA point the new piece is started this far (relative) past it in the swept command,
where the old cycle's reaction crosses break-away inside the stick phase."""

BURST_STEP = 1e-4
"""Step (nondimensional time) of the search for the end of the slip burst born at BA."""

VANISHING_SLIP = 1e-4
"""A piece that ends with a slip phase shorter than this (nondimensional time) ends where
that slip phase vanishes."""


@dataclass(frozen=True)
class FamilyPiece:
    """One piece of a family: its branch, its problem (``problem.stick_phases`` stick
    phases per period) and the sequence change it starts at ("" for the first piece)."""

    branch: Branch
    problem: StickSlipProblem
    start: str = ""


@dataclass(frozen=True)
class Family:
    """A family of stick-slip cycles, continued through its segment-sequence changes."""

    pieces: tuple[FamilyPiece, ...]
    message: str  # why the last piece ended, or why the next could not start


# -- starts on a branch ---------------------------------------------------------------------------
def null_vectors(problem: StickSlipProblem, u: FloatArray, p: float, count: int) -> FloatArray:
    """The ``count`` right singular vectors of ``[dF/du, dF/dp]`` with the smallest singular
    values (columns; in ``(u, p)``)."""
    lin = problem.linearise(u, p)
    matrix = np.column_stack([lin.jacobian, lin.param_derivative])
    _, _, vh = np.linalg.svd(matrix)
    return np.asarray(vh[-count:].T, dtype=np.float64)


def corrected(
    problem: StickSlipProblem, guess: FloatArray, normal: FloatArray, tol: float = 1e-10
) -> FloatArray | None:
    """``guess`` in ``(u, p)`` corrected by Newton onto ``F = 0`` within the hyperplane
    through it normal to ``normal`` (None: no convergence)."""
    z = guess.copy()
    for _ in range(15):
        try:
            lin = problem.linearise(z[:-1], float(z[-1]))
        except (ArithmeticError, ValueError):
            return None
        along = float(normal @ (z - guess))
        if float(np.max(np.abs(lin.residual))) < tol and abs(along) < tol:
            return z
        matrix = np.vstack([np.column_stack([lin.jacobian, lin.param_derivative]), normal])
        try:
            z = z - np.linalg.solve(matrix, np.append(lin.residual, along))
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(z)):
            return None
    return None


def start_after_change(
    problem: StickSlipProblem, u: FloatArray, p: float, preferred: Callable[[FloatArray], float],
    tangent: FloatArray | None = None,
) -> Seed | None:
    """A start of ``problem`` at a segment-sequence change or a branch point ``(u, p)``: a
    step of :data:`START_STEP` along ``tangent`` (default: the branch tangent there), first
    the way ``preferred(tangent)`` is positive, then the other way, corrected onto the
    branch where it is admissible (a stick phase of length 0, or a slip phase grazing 0, is
    on the edge of the admissible set; at a branch point the step leaves the old branch).
    None: neither way is admissible."""
    z = np.append(u, p)
    if tangent is None:
        tangent = null_vectors(problem, u, p, 1)[:, 0]
    if preferred(tangent) < 0.0:
        tangent = -tangent
    for way in (tangent, -tangent):
        x = corrected(problem, z + START_STEP * way, way)
        if x is None:
            continue
        analysis = problem.analyse(x[:-1], float(x[-1]), problem.linearise(x[:-1], float(x[-1])))
        if analysis.admissible:
            return Seed(x[:-1], float(x[-1]), way)
    return None


# -- sequence changes ----------------------------------------------------------------------------
def dip_time(problem: StickSlipProblem, start: FloatArray, duration: float, p: float) -> float:
    """Time of the lowest interior minimum of the bit speed in the slip phase of
    ``duration`` from ``start`` (ValueError where the bit speed has none)."""
    system, point = problem.system, problem.path.point(p)
    bit = problem.layout.bit_speed
    piece = duration / DIP_SAMPLES
    states = [start]
    for _ in range(DIP_SAMPLES):
        end = slip_segment(system, states[-1], piece, point, var.PARAM_NONE, problem.step).end
        states.append(end)
    speeds = np.array([x[bit] for x in states])
    interior = [
        i for i in range(1, DIP_SAMPLES)
        if speeds[i] <= speeds[i - 1] and speeds[i] <= speeds[i + 1]
    ]
    if not interior:
        raise ValueError("the bit speed has no interior minimum in this slip phase")
    lowest = min(interior, key=lambda i: speeds[i])

    def acceleration(t: float) -> float:
        x = states[lowest - 1]
        if t > 0.0:
            x = slip_segment(system, x, t, point, var.PARAM_NONE, problem.step).end
        return float(slip_field(system, x, point)[bit])

    low, high = 0.0, 2.0 * piece
    if acceleration(low) * acceleration(high) > 0.0:
        return lowest * piece  # a flat minimum: the sample is as good as a root
    return (lowest - 1) * piece + float(brentq(acceleration, low, high, xtol=1e-12))


def inserted_stick_phase(
    problem: StickSlipProblem, end: BifurcationPoint
) -> tuple[StickSlipProblem, Seed] | None:
    """The cycle at the GR point ``end`` with a stick phase of zero length where a slip
    phase grazes 0, as a start for the problem with one stick phase more (None: no
    admissible start)."""
    u, p = end.state, end.value
    phases = problem.phases(u, p)
    durations = list(problem.durations(u))
    j = int(np.argmin([phase.slip.interior_minimum for phase in phases]))
    split = dip_time(problem, phases[j].start, float(durations[2 * j]), p)
    durations[2 * j : 2 * j + 1] = [split, 0.0, durations[2 * j] - split]
    new_stick = problem.k + 2 * j + 1

    def growing_stick(tangent: FloatArray) -> float:
        return float(tangent[new_stick])

    return _with_phases(problem, u[: problem.k], durations, p, growing_stick)


def _rotated(
    problem: StickSlipProblem, u: FloatArray, p: float, first: int
) -> tuple[FloatArray, FloatArray]:
    """The section state and the (slip, stick) duration pairs of the cycle ``(u, p)`` with
    its section moved to the break-away that starts phase ``first``."""
    pairs = problem.durations(u).reshape(-1, 2)
    order = [(first + i) % len(pairs) for i in range(len(pairs))]
    start = problem.phases(u, p)[first].start
    return problem.layout.stick_part(start), pairs[order].copy()


def _onwards(sign: float) -> Callable[[FloatArray], float]:
    """Prefers the tangent that moves the swept command the way ``sign``."""

    def onwards(tangent: FloatArray) -> float:
        return float(tangent[-1]) * sign

    return onwards


def _with_phases(
    problem: StickSlipProblem, section: FloatArray, durations: list[float],
    p: float, preferred: Callable[[FloatArray], float],
) -> tuple[StickSlipProblem, Seed] | None:
    """The problem with ``len(durations) / 2`` stick phases and its start at the guess
    ``(section, durations)``."""
    changed = StickSlipProblem(
        problem.system, problem.path, problem.options, len(durations) // 2
    )
    guess = np.concatenate([section, durations])
    seed = start_after_change(changed, guess, p, preferred)
    return None if seed is None else (changed, seed)


def removed_stick_phase(
    problem: StickSlipProblem, end: BifurcationPoint, sign: float
) -> tuple[StickSlipProblem, Seed] | None:
    """The cycle at the GR-SL point ``end`` (a stick phase of zero length, ``s > 1``) with
    the slip phases around that stick phase merged, as a start for the problem with one
    stick phase less, going on the way ``sign`` of the swept command (None: no admissible
    start)."""
    u, p = end.state, end.value
    vanishing = int(np.argmin(problem.durations(u)[1::2]))
    # phase 0 after the rotation holds the vanishing stick phase (it does not end the cycle)
    section, pairs = _rotated(problem, u, p, vanishing)
    merged = [pairs[0, 0] + pairs[1, 0], *pairs[1:].ravel()[1:]]

    return _with_phases(problem, section, merged, p, _onwards(sign))


def merged_stick_phases(
    problem: StickSlipProblem, u: FloatArray, p: float, sign: float
) -> tuple[StickSlipProblem, Seed] | None:
    """The cycle ``(u, p)`` whose shortest slip phase (``s > 1``) has nearly vanished, with
    the stick phases around it merged, as a start for the problem with one stick phase
    less, going on the way ``sign`` of the swept command (None: no admissible start)."""
    vanishing = int(np.argmin(problem.durations(u)[0::2]))
    # the section after the vanishing phase: the merged stick phase then ends the cycle
    section, pairs = _rotated(problem, u, p, (vanishing + 1) % problem.stick_phases)
    merged = [*pairs[:-2].ravel(), pairs[-2, 0], pairs[-2, 1] + pairs[-1, 1]]

    return _with_phases(problem, section, merged, p, _onwards(sign))


def at_fixed_command(
    problem: StickSlipProblem, u: FloatArray, p: float, tol: float = 1e-10
) -> FloatArray | None:
    """``u`` corrected by Newton at the fixed command ``p`` (None: no convergence)."""
    x = u.copy()
    for _ in range(20):
        try:
            lin = problem.linearise(x, p)
            if float(np.max(np.abs(lin.residual))) < tol:
                return x
            x = x - np.linalg.solve(lin.jacobian, lin.residual)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError):
            return None
    return None


def burst_time(problem: StickSlipProblem, start: FloatArray, p: float, horizon: float) -> (
    float | None
):
    """How long the bit slips from break-away at ``start`` until it stops again (None: not
    within ``horizon``), in steps of :data:`BURST_STEP`."""
    point, bit = problem.path.point(p), problem.layout.bit_speed
    x, elapsed = start, 0.0
    while elapsed < horizon:
        x = slip_segment(problem.system, x, BURST_STEP, point, var.PARAM_NONE, problem.step).end
        elapsed += BURST_STEP
        if x[bit] <= 0.0:
            return elapsed
    return None


def inserted_slip_phase(
    problem: StickSlipProblem, end: BifurcationPoint, sign: float
) -> tuple[StickSlipProblem, Seed] | None:
    """The cycle just past the BA point ``end`` (the way ``sign`` of the swept command),
    with the slip burst where the reaction first reaches break-away inside a stick phase,
    as a start for the problem with one stick phase more (None: no admissible start)."""
    p = end.value + sign * BA_OFFSET * max(1.0, abs(end.value))
    virtual = at_fixed_command(problem, end.state, p)
    if virtual is None:
        return None
    phases, durations = problem.phases(virtual, p), list(problem.durations(virtual))
    command = stick_command(problem.path.point(p))
    break_away = problem.system.params.mu_sb * problem.path.point(p).eps
    stops = [problem.layout.stick_part(phase.slip.end) for phase in phases]
    peaks = [
        problem.stick.reaction_extremes(stop, durations[2 * i + 1], command)[0]
        for i, stop in enumerate(stops)
    ]
    j = int(np.argmax(peaks))
    stick = durations[2 * j + 1]
    first = problem.stick.break_away_time(stops[j], command, break_away, horizon=stick)
    if first is None:
        return None
    released = problem.stick.flow(stops[j], first, command)[0]
    burst = burst_time(problem, problem.layout.with_bit_speed(released), p, stick - first)
    if burst is None:
        return None
    durations[2 * j + 1 : 2 * j + 2] = [first, burst, stick - first - burst]
    grown = StickSlipProblem(
        problem.system, problem.path, problem.options, problem.stick_phases + 1
    )
    x = at_fixed_command(grown, np.concatenate([virtual[: problem.k], durations]), p)
    if x is None or not grown.analyse(x, p, grown.linearise(x, p)).admissible:
        return None
    tangent = null_vectors(grown, x, p, 1)[:, 0]
    return grown, Seed(x, p, tangent if tangent[-1] * sign >= 0.0 else -tangent)


def doubled_seed(
    problem: StickSlipProblem, point: BifurcationPoint
) -> tuple[StickSlipProblem, Seed] | None:
    """The start of the period-doubled branch at the PD point ``point``: the cycle twice,
    moved along the null vector of the doubled problem that makes its two halves differ
    most (the old branch, traversed twice, keeps them equal) and corrected onto the new
    branch (None: no admissible start there)."""
    u, p = point.state, point.value
    k = problem.k
    durations = problem.durations(u)
    doubled = StickSlipProblem(
        problem.system, problem.path, problem.options, 2 * problem.stick_phases
    )
    twice = np.concatenate([u[:k], durations, durations])
    null = null_vectors(doubled, twice, p, 2)
    half = durations.size
    halves = null[k : k + half] - null[k + half : k + 2 * half]
    _, _, vh = np.linalg.svd(halves)
    direction = null @ vh[0]
    # orthogonal to the old branch, so that the corrector's hyperplane does not cut it nearby
    old = null_vectors(problem, u, p, 1)[:, 0]
    old_twice = np.concatenate([old[:k], old[k:-1], old[k:-1], old[-1:]])
    old_twice /= np.linalg.norm(old_twice)
    direction -= old_twice * float(old_twice @ direction)
    direction /= np.linalg.norm(direction)

    def any_way(tangent: FloatArray) -> float:
        return 1.0

    seed = start_after_change(doubled, twice, p, any_way, direction)
    return None if seed is None else (doubled, seed)


# -- families ------------------------------------------------------------------------------------
def stick_slip_family(
    problem: StickSlipProblem,
    seed: Seed,
    bounds: tuple[float, float],
    options: ContinuationOptions | None = None,
    progress: Progress | None = None,
    until: Callable[[Branch], bool] | None = None,
    max_pieces: int = MAX_PIECES,
) -> Family:
    """Continue from ``seed`` on ``problem``, through every segment-sequence change, until a
    piece ends for another reason or ``max_pieces`` pieces are done."""
    settings = options or orbit_continuation_options(bounds)
    pieces: list[FamilyPiece] = []
    start = ""
    while True:
        branch = continuation(
            problem, seed.u, seed.p, PseudoArclength(), settings, direction=seed.direction,
            name=f"stick_slip ({problem.stick_phases} stick phases)", progress=progress,
            until=until,
        )
        pieces.append(FamilyPiece(branch, problem, start))
        if branch.interrupted or not branch.points or len(pieces) >= max_pieces:
            return Family(tuple(pieces), branch.message)
        try:
            step = _sequence_change(problem, branch)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as error:
            return Family(
                tuple(pieces),
                f"{branch.message}; the changed segment sequence could not start: {error}",
            )
        if step is None:
            return Family(tuple(pieces), branch.message)
        start, change = step
        if change is None:
            return Family(
                tuple(pieces),
                f"{branch.message}; no admissible cycle with the changed segment sequence there",
            )
        problem, seed = change


def _sequence_change(
    problem: StickSlipProblem, branch: Branch
) -> tuple[str, tuple[StickSlipProblem, Seed] | None] | None:
    """The change of segment sequence that ended ``branch`` (what happened, and the next
    piece's problem and start, None if it has no admissible start), or None when the
    branch ended for another reason."""
    last = branch.points[-1]
    sign = float(np.sign(last.tangent_param)) or 1.0
    end = branch.special_points[-1] if branch.message.startswith("stopped at") else None
    where = f"{problem.param_name} = {last.param:.10g}"
    if problem.stick_phases > 1 and last.monitors["shortest_slip"] < VANISHING_SLIP:
        return (
            f"a slip phase vanished at {where}: the stick phases around it merged",
            merged_stick_phases(problem, last.state, last.param, sign),
        )
    if end is None:
        return None
    if end.type == "GR":
        return (
            f"GR at {where}: a stick phase begins where the bit speed grazed 0",
            inserted_stick_phase(problem, end),
        )
    if end.type == "BA":
        return (
            f"BA at {where}: a slip burst begins inside the stick phase",
            inserted_slip_phase(problem, end, sign),
        )
    if end.type == "GR-SL" and problem.stick_phases > 1:
        return (
            f"GR-SL at {where}: a stick phase vanished, its slip phases merged",
            removed_stick_phase(problem, end, sign),
        )
    return None
