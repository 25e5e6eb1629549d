"""Look-ahead: where the rig is heading from its live state, by ensemble simulation.

The ensemble is the live state and ``members - 1`` copies perturbed by the measurement
noise (normal, independent per twist and per speed; a stuck bit stays stuck, a slipping
bit whose perturbed speed changes sign starts stuck). It is advanced at fixed commands with
:func:`~drillstring_twin.model.advance_batch` over the horizon in ``chunks`` equal pieces,
and after each piece every member not yet decided is judged (:class:`Fates`):

- ``constant_rotation``: slipping and inside the stable rotation's certified ellipsoid;
- ``bit_sticking``: stuck and inside the stuck equilibrium's certified ellipsoid;
- ``stick_slip``: not certified, and stopping over at least :data:`CYCLE_SPAN` slow periods;
- ``unresolved``: not decided by the horizon limit.

Members not decided at the horizon go on, piece by piece, up to the horizon limit: a
60 s horizon is shorter than one stick-slip period of the paper's string with 10 pipes
(about 90 s), and a release from a stick phase into rotation takes several.

**Certified ellipsoids.** For a stable equilibrium ``x*`` whose mode's flow is (close to)
``dx/dt = A (x - x*)``, ``P`` solves the Lyapunov equation ``A^T P + P A = -I`` and every
level set ``{(x - x*)^T P (x - x*) <= c}`` is invariant under that flow. ``c`` is the
largest level inside every constraint ``|g . (x - x*)| <= m`` of the equilibrium:
``c = min m^2 / (g^T P^-1 g)``. The stuck string's flow is linear (eq. (7)); its constraint
is the break-away ``|tau_r| < mu_sb eps`` (eq. (8)), so a member inside stays stuck for
ever: the label is exact. The rotation's is the linearisation (slip matrix at the friction
slope ``q``, Section 4.1); its constraint keeps the bit speed within
:data:`ROTATION_SPEED_MARGIN` of its equilibrium value, which bounds the nonlinearity of
eq. (4). Its invariance is that of the linear flow: right next to the Hopf point, where
the ellipsoid is thin and the decay slow, trajectories of eq. (5) from its edge overshoot
the level by a few per cent (1.3 % at 0.01 % below eps_H, n = 1) while they converge.
Under a speed loop the motor must also stay off its limits (it follows the demand at the
held rotation and sits at its maximum at the held sticking).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_continuous_lyapunov

from ..model import (
    Commands,
    DrillString,
    Equilibrium,
    EventKind,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    SpeedLoop,
    SpeedPoint,
    advance_batch,
    held_rotation,
    held_sticking,
    stable_rotation,
    sticking_state,
)
from ..model.equilibria import sticking_exists
from ..model.parameters import check_non_negative, check_positive
from .basins import BASIN_LABELS, UNRESOLVED, count_events, slowest_stick_period
from .boundaries import ROTATION, STICK_SLIP, STICKING

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FATES = BASIN_LABELS
"""Member labels (those of the basins); a member's code is its index here."""

ROTATION_SPEED_MARGIN = 0.25
"""Inside the rotation's certified ellipsoid the bit speed stays within this fraction of
its equilibrium value."""

CYCLE_SPAN = 0.5
"""An uncertified member counts as stick-slip once its stops span this many slowest stick
periods ``T_slow`` (:func:`~.basins.slowest_stick_period`): a whole-string stick-slip
cycle is at least that long, while the bursts of stops that often precede a release into
rotation (the bit's own mode, about 6 s for 10 pipes) are shorter."""

PREDICTION_STEP = 1e-2
"""Integration step of the ensemble (nondimensional time; Dormand-Prince 5, events
located exactly): 100 steps per time unit, about 600 per slowest period of 10 pipes."""


@dataclass(frozen=True)
class Ellipsoid:
    """A certified ellipsoid around an equilibrium: the states ``x`` (the mode's part of the
    reduced state, at ``indices``) with ``(x - centre)^T matrix (x - centre) <= level``."""

    indices: IntArray
    centre: FloatArray
    matrix: FloatArray
    level: float

    def contains(self, states: FloatArray) -> NDArray[np.bool_]:
        """Which rows of the kernel states lie inside."""
        offset = states[:, self.indices] - self.centre
        values = np.einsum("bi,ij,bj->b", offset, self.matrix, offset)
        return np.asarray(values <= self.level, dtype=np.bool_)


def certified_ellipsoid(
    jacobian: FloatArray, centre: FloatArray, indices: IntArray,
    constraints: list[tuple[FloatArray, float]],
) -> Ellipsoid | None:
    """The largest Lyapunov level set of ``jacobian`` inside every ``(gradient, margin)``
    constraint (module docstring); None if the jacobian is not stable or a margin is not
    positive."""
    if np.max(np.linalg.eigvals(jacobian).real) >= 0.0:
        return None
    if any(margin <= 0.0 for _, margin in constraints):
        return None
    matrix = np.asarray(
        solve_continuous_lyapunov(jacobian.T, -np.eye(jacobian.shape[0])), dtype=np.float64
    )
    inverse = np.linalg.inv(matrix)
    level = min(margin**2 / float(g @ inverse @ g) for g, margin in constraints)
    arrays = (np.array(indices), np.array(centre, dtype=np.float64), matrix)
    for array in arrays:
        array.flags.writeable = False  # shared by the cache
    return Ellipsoid(*arrays, level)


@dataclass(frozen=True)
class Certificates:
    """The certified ellipsoids of the stable rotation and of the stuck string at one
    operating point (None where that equilibrium does not exist or is unstable)."""

    rotation: Ellipsoid | None
    sticking: Ellipsoid | None


def _rotation_ellipsoid(
    system: DrillString, equilibrium: Equilibrium, eps: float
) -> Ellipsoid | None:
    layout = system.layout
    reduced = np.arange(layout.reduced_size)
    y = equilibrium.state.y
    bit = np.zeros(layout.reduced_size)
    bit[layout.bit_speed] = 1.0
    constraints = [(bit, ROTATION_SPEED_MARGIN * equilibrium.speed)]
    if system.loop is not None:
        motor = system.motor_torque(y)
        constraints.append((system.demand_gradient(), min(motor, system.loop.max_torque - motor)))
    q = system.friction_slope(equilibrium.speed, eps)
    return certified_ellipsoid(system.slip_matrix(q), y[reduced], reduced, constraints)


def _sticking_ellipsoid(
    system: DrillString, equilibrium: HybridState, eps: float
) -> Ellipsoid | None:
    layout = system.layout
    keep = layout.stick_indices
    y = equilibrium.y
    static = system.params.mu_sb * eps
    constraints = [(system.reaction_gradient()[keep], static - abs(system.reaction_torque(y)))]
    saturated = False
    if system.loop is not None:
        saturated = system.motor_saturated(y)
        demand = float(system.demand_gradient() @ y[: layout.reduced_size])
        demand += system.loop.kp * system.setpoint(y)
        constraints.append((system.demand_gradient()[keep], demand - system.loop.max_torque))
    jacobian = system.slip_matrix(0.0, motor_saturated=saturated)[np.ix_(keep, keep)]
    return certified_ellipsoid(jacobian, y[keep], keep, constraints)


def certificates(system: DrillString, point: Commands) -> Certificates:
    """The certified ellipsoids at ``point`` (cached: the advisor asks at every prediction)."""
    system.check_commands(point)
    return _certificates_cached(system.params, system.loop, point)


@lru_cache(maxsize=64)
def _certificates_cached(
    params: ModelParameters, loop: SpeedLoop | None, point: Commands
) -> Certificates:
    system = DrillString(params, loop)
    if isinstance(point, OperatingPoint):
        rotation = stable_rotation(system, point)
        sticking = sticking_state(system, point.ups) if sticking_exists(system, point) else None
    else:
        rotation = _held_rotation_or_none(system, point)
        held = held_sticking(system, point)
        sticking = held.state if held is not None and held.stable else None
    return Certificates(
        None if rotation is None else _rotation_ellipsoid(system, rotation, point.eps),
        None if sticking is None else _sticking_ellipsoid(system, sticking, point.eps),
    )


def _held_rotation_or_none(system: DrillString, point: SpeedPoint) -> Equilibrium | None:
    try:
        rotation = held_rotation(system, point)
    except ParameterError:
        return None
    return rotation if rotation.stable else None


@dataclass(frozen=True)
class PredictionSettings:
    """The ensemble (nondimensional units): the ``horizon`` every member is followed over
    (unless decided earlier) in ``chunks`` pieces, the ``horizon_limit`` the undecided ones
    go on to (None: the horizon), ``members`` (the first is the state itself), the noise's
    standard deviations of each twist and each speed, and the random ``seed``."""

    horizon: float
    horizon_limit: float | None = None
    members: int = 64
    twist_noise: float = 0.0
    speed_noise: float = 0.0
    chunks: int = 12
    seed: int = 0
    max_step: float = PREDICTION_STEP

    @property
    def limit(self) -> float:
        """The horizon limit in force."""
        return self.horizon if self.horizon_limit is None else self.horizon_limit

    def __post_init__(self) -> None:
        check_positive("horizon", self.horizon)
        limit = self.horizon_limit
        if limit is not None and check_positive("horizon_limit", limit) < self.horizon:
            raise ParameterError(
                f"horizon_limit {self.horizon_limit} is below the horizon {self.horizon}"
            )
        check_non_negative("twist_noise", self.twist_noise)
        check_non_negative("speed_noise", self.speed_noise)
        check_positive("max_step", self.max_step)
        for name, least in (("members", 1), ("chunks", 1), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"{name} must be an integer >= {least}, got {value!r}")


def ensemble(
    system: DrillString, state: HybridState, settings: PredictionSettings
) -> tuple[FloatArray, IntArray]:
    """Kernel states and modes of the ensemble around ``state`` (module docstring)."""
    system.check_state(state.y, state.mode)
    layout = system.layout
    rng = np.random.default_rng(settings.seed)
    states = np.tile(state.y, (settings.members, 1))
    modes = np.full(settings.members, int(state.mode), dtype=np.int64)
    others = states[1:]
    others[:, layout.twist_slice] += settings.twist_noise * rng.standard_normal(
        (settings.members - 1, layout.speeds)
    )
    moving = layout.n_disks - (1 if state.mode == Mode.STICK else 0)
    others[:, layout.speeds : layout.speeds + moving] += settings.speed_noise * (
        rng.standard_normal((settings.members - 1, moving))
    )
    if state.mode != Mode.STICK:
        reversed_ = others[:, layout.bit_speed] * int(state.mode) <= 0.0
        others[reversed_, layout.bit_speed] = 0.0
        modes[1:][reversed_] = int(Mode.STICK)
    return states, modes


@dataclass(frozen=True)
class Fates:
    """Each member's label (index into :data:`FATES`) and the time it settled (the end of
    the piece in which it was certified, or its first stop for stick-slip; NaN if
    unresolved), nondimensional."""

    codes: IntArray
    settle_times: FloatArray
    simulated: float  # how far the undecided members were followed

    def fraction(self, label: str) -> float:
        """The fraction of members with ``label``."""
        return float(np.mean(self.codes == FATES.index(label)))


def follow(
    system: DrillString, states: FloatArray, modes: IntArray, point: Commands,
    settings: PredictionSettings, attractors: frozenset[str] | None = None,
) -> Fates:
    """Advance the members piece by piece, in place (``states`` and ``modes`` end where each
    member was last followed to), and judge them (module docstring), never beyond the
    horizon limit: a member is
    decided once certified, or once its stops span :data:`CYCLE_SPAN`; the undecided ones
    go on up to the horizon limit. ``attractors``, the labels a boundary map claims at
    ``point`` (None: unknown), rules out stick-slip where the map has no stable cycle: a
    member still stopping there is in transit."""
    found = certificates(system, point)
    cycles_possible = attractors is None or STICK_SLIP in attractors
    members = states.shape[0]
    codes = np.full(members, FATES.index(UNRESOLVED), dtype=np.int64)
    settled = np.full(members, math.nan)
    first_stop = np.full(members, math.nan)
    last_stop = np.full(members, math.nan)
    span = CYCLE_SPAN * slowest_stick_period(system)
    active = np.arange(members)
    piece = settings.horizon / settings.chunks
    elapsed = 0.0
    limit = settings.limit
    while active.size and elapsed < limit * (1.0 - 1e-12):
        step = min(piece, limit - elapsed)
        result = advance_batch(
            system, states[active], modes[active], point, step, settings.max_step
        )
        elapsed += step
        states[active], modes[active] = result.y, result.mode
        stopped = active[count_events(result.event_counts, EventKind.STOP) > 0]
        first_stop[stopped[np.isnan(first_stop[stopped])]] = elapsed
        last_stop[stopped] = elapsed
        for label, ellipsoid, mode in (
            (ROTATION, found.rotation, Mode.SLIP_FORWARD),
            (STICKING, found.sticking, Mode.STICK),
        ):
            if ellipsoid is not None:
                inside = (result.mode == int(mode)) & ellipsoid.contains(result.y)
                codes[active[inside]] = FATES.index(label)
                settled[active[inside]] = elapsed
        cycling = active[
            cycles_possible
            & (last_stop[active] - first_stop[active] >= span)
            & (codes[active] == FATES.index(UNRESOLVED))
        ]
        codes[cycling] = FATES.index(STICK_SLIP)
        settled[cycling] = first_stop[cycling]
        active = active[codes[active] == FATES.index(UNRESOLVED)]
    return Fates(codes, settled, elapsed)


@dataclass(frozen=True)
class Prediction:
    """Where the ensemble went: the most frequent label, the fraction of members with each
    label, the median settling time of the members with the predicted label (NaN when it is
    unresolved), and what it took: the horizon asked for, how far the last undecided members
    were followed (nondimensional), the members and the wall seconds."""

    predicted_attractor: str
    probabilities: dict[str, float]
    time_to_settle: float
    horizon: float
    followed: float
    members: int
    compute_s: float


def predict(
    system: DrillString, state: HybridState, point: Commands, settings: PredictionSettings,
    attractors: frozenset[str] | None = None,
) -> Prediction:
    """Predict the attractor the string reaches from ``state`` at fixed commands ``point``
    (``attractors``: what a boundary map claims there, see :func:`follow`).

    A speed-driven state must hold the commanded setpoint (a batch has no ramp)."""
    started = time.perf_counter()
    states, modes = ensemble(system, state, settings)
    fates = follow(system, states, modes, point, settings, attractors)
    probabilities = {label: fates.fraction(label) for label in FATES}
    predicted = max(FATES, key=lambda label: probabilities[label])
    times = fates.settle_times[fates.codes == FATES.index(predicted)]
    settle = float(np.median(times)) if predicted != UNRESOLVED and times.size else math.nan
    return Prediction(
        predicted, probabilities, settle, settings.horizon, fates.simulated, settings.members,
        time.perf_counter() - started,
    )
