"""What a speed-driven string settles on, simulated: one start per attractor a map claims,
and a spread of starts to check a map's attractor set against (the truth checks).

Starts (:func:`speed_starts`), all at the commanded setpoint unless named otherwise:

- ``rest``: untwisted and at rest, the setpoint ramped up from 0 (a driller's start-up);
- ``rotation``: the held rotation with every speed 1 % higher (where it exists);
- ``sudden``: untwisted and at rest with the setpoint already in force (the top drive
  jumps to speed);
- ``unwound``: the held rotation's twists with the bit stopped (a stick phase begins);
- ``wound``: every disk at rest, each link wound to 98 % of break-away (``mu_sb eps``,
  eq. (8), at most the motor's limit) and the motor holding that torque: the large swing
  that follows finds a stable stick-slip cycle wherever one attracts it;
- ``descended``: where the string ends after runs from ``wound`` at a WOB 30 % higher,
  lowered in stages to the commanded one, as when a driller in stick-slip lowers the WOB:
  near the end of the stick-slip window, where a cycle's basin is thin, this start follows
  the cycle's branch down;
- ``sticking``: the held sticking with every twist 2 % lower (where it exists).

Each run is simulated for ``duration_s`` and its last quarter classified by
:func:`..model.classify`; a run still ``transient`` there is run on once more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    ParameterError,
    Regime,
    SIScale,
    SpeedPoint,
    classify,
    initial_state,
    simulate,
)
from ..model.parameters import check_positive
from ..model.speed_equilibria import held_rotation, held_sticking
from ..model.top_drive import SpeedLoop

ROTATION_KICK = 1.01
STICKING_RELIEF = 0.98
WOUND_FRACTION = 0.98  # of break-away: exactly at it the bit would chatter at the start
DESCENT_FACTOR = 1.3
DESCENT_STAGES = 6


@dataclass(frozen=True)
class SpeedRunSettings:
    """How long each start is simulated (s) and how finely it is sampled (s)."""

    duration_s: float = 300.0
    output_interval_s: float = 0.02

    def __post_init__(self) -> None:
        for name in ("duration_s", "output_interval_s"):
            check_positive(name, getattr(self, name))


def speed_starts(system: DrillString, point: SpeedPoint) -> dict[str, HybridState]:
    """The spread of starts of the module docstring (those that exist at ``point``)."""
    starts = {"rest": initial_state(system, point, "rest")}
    layout = system.layout
    try:
        rotation = held_rotation(system, point)
    except ParameterError:
        rotation = None
    if rotation is not None:
        kicked = rotation.state.copy()
        system.speeds(kicked.y)[:] *= ROTATION_KICK
        starts["rotation"] = kicked
        unwound = rotation.state.copy()
        unwound.y[layout.bit_speed] = 0.0
        starts["unwound"] = HybridState(unwound.y, Mode.STICK)
    starts["wound"] = wound_up(system, point)
    sudden = initial_state(system, point, "rest").copy()
    sudden.y[layout.setpoint] = point.setpoint
    starts["sudden"] = sudden
    sticking = held_sticking(system, point)
    if sticking is not None:
        relieved = sticking.state.copy()
        system.twists(relieved.y)[:] *= STICKING_RELIEF
        starts["sticking"] = relieved
    return starts


def wound_up(system: DrillString, point: SpeedPoint) -> HybridState:
    """The ``wound`` start of the module docstring."""
    loop = system.loop
    if loop is None:
        raise ParameterError("a wound-up start needs a speed-driven string")
    torque = WOUND_FRACTION * min(system.params.mu_sb * point.eps, loop.max_torque)
    integral = torque / loop.ki if loop.ki > 0.0 else 0.0
    y = system.make_state(
        np.full(system.n_disks - 1, torque) / system.chain.link_stiffness,
        np.zeros(system.n_disks),
        loop_states=np.array([integral, torque, 0.0]),
        setpoint=point.setpoint,
    )
    return HybridState(y, Mode.STICK)


def proposed_starts(
    system: DrillString, point: SpeedPoint, attractors: frozenset[Regime], scale: SIScale
) -> dict[str, HybridState]:
    """One start per claimed attractor (for ``region --verify``): the rotation start for
    rotation, the descended start for stick-slip, the relieved sticking for sticking."""
    starts = speed_starts(system, point)
    if Regime.STICK_SLIP in attractors:
        starts["descended"] = descended_start(system, point, scale)
    chosen = {
        Regime.CONSTANT_ROTATION: "rotation", Regime.STICK_SLIP: "descended",
        Regime.BIT_STICKING: "sticking",
    }
    return {
        label.value: starts[chosen[label]] for label in attractors if chosen[label] in starts
    }


def reached_regime(
    system: DrillString, point: SpeedPoint, start: HybridState, scale: SIScale,
    settings: SpeedRunSettings | None = None,
) -> Regime:
    """The regime the run from ``start`` settles on (module docstring)."""
    rules = settings or SpeedRunSettings()
    interval = scale.time_from_si(rules.output_interval_s)
    duration = scale.time_from_si(rules.duration_s)
    state = start
    report = None
    for _ in range(2):
        run = simulate(system, state, point, state.time + duration, interval)
        if run.status != 0:
            raise ParameterError(f"the run from this start failed: {run.message}")
        window = run.t >= run.t[-1] - 0.25 * duration
        report = classify(run.bit_speed[window], interval)
        if report.regime != Regime.TRANSIENT:
            break
        state = run.final
    assert report is not None
    return report.regime


def descended_start(
    system: DrillString, point: SpeedPoint, scale: SIScale,
    settings: SpeedRunSettings | None = None,
) -> HybridState:
    """The ``descended`` start of the module docstring: the WOB lowered in
    :data:`DESCENT_STAGES` equal stages, each run for a share of ``duration_s``, so the
    string follows the branch of cycles it is on."""
    rules = settings or SpeedRunSettings()
    interval = scale.time_from_si(rules.output_interval_s)
    stage = scale.time_from_si(rules.duration_s) / DESCENT_STAGES
    factors = np.linspace(DESCENT_FACTOR, 1.0, DESCENT_STAGES + 1)[:-1]
    state = wound_up(system, SpeedPoint(point.setpoint, DESCENT_FACTOR * point.eps))
    for factor in factors:
        above = SpeedPoint(point.setpoint, float(factor) * point.eps)
        run = simulate(system, state, above, state.time + stage, interval)
        if run.status != 0:
            raise ParameterError(f"the run to the descended start failed: {run.message}")
        state = run.final
    return HybridState(state.y.copy(), state.mode, 0.0)


def reached_attractors(
    system: DrillString, point: SpeedPoint, scale: SIScale,
    settings: SpeedRunSettings | None = None,
) -> dict[str, Regime]:
    """The regime reached from every start of the module docstring."""
    starts = speed_starts(system, point)
    starts["descended"] = descended_start(system, point, scale, settings)
    return {
        name: reached_regime(system, point, start, scale, settings)
        for name, start in starts.items()
    }


RunTask = tuple[ModelParameters, SpeedLoop, SpeedPoint, SIScale, SpeedRunSettings]
"""What :func:`reached_attractors_task` takes: the string, its loop, the commands, the SI
scale and the run settings (picklable, for :func:`.parallel.run_tasks`)."""


def reached_attractors_task(task: RunTask) -> dict[str, Regime]:
    """:func:`reached_attractors` as a task for :func:`.parallel.run_tasks`."""
    params, loop, point, scale, settings = task
    return reached_attractors(DrillString(params, loop), point, scale, settings)
