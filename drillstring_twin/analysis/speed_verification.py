"""What a speed-driven string settles on, simulated: one start per attractor a map claims,
and a spread of starts to check a map's attractor set against (the truth checks).

Starts (:func:`speed_starts`), all at the commanded setpoint unless named otherwise:

- ``rest``: untwisted and at rest, the setpoint ramped up from 0 (a driller's start-up);
- ``rotation``: the held rotation with every speed 1 % higher (where it exists);
- ``sudden``: untwisted and at rest with the setpoint already in force (the top drive
  jumps to speed);
- ``unwound``: the held rotation's twists with the bit stopped (a stick phase begins);
- ``sticking``: the held sticking with every twist 2 % lower (where it exists).

Each run is simulated for ``duration_s`` and its last quarter classified by
:func:`..model.classify`; a run still ``transient`` there is run on once more.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..model import (
    DrillString,
    HybridState,
    Mode,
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

ROTATION_KICK = 1.01
STICKING_RELIEF = 0.98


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
    sudden = initial_state(system, point, "rest").copy()
    sudden.y[layout.setpoint] = point.setpoint
    starts["sudden"] = sudden
    sticking = held_sticking(system, point)
    if sticking is not None:
        relieved = sticking.state.copy()
        system.twists(relieved.y)[:] *= STICKING_RELIEF
        starts["sticking"] = relieved
    return starts


def proposed_starts(
    system: DrillString, point: SpeedPoint, attractors: frozenset[Regime]
) -> dict[str, HybridState]:
    """One start per claimed attractor (for ``region --verify``): the rotation start for
    rotation, the start-up from rest for stick-slip, the relieved sticking for sticking."""
    starts = speed_starts(system, point)
    chosen = {
        Regime.CONSTANT_ROTATION: "rotation", Regime.STICK_SLIP: "rest",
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


def reached_attractors(
    system: DrillString, point: SpeedPoint, scale: SIScale,
    settings: SpeedRunSettings | None = None,
) -> dict[str, Regime]:
    """The regime reached from every start of :func:`speed_starts`."""
    return {
        name: reached_regime(system, point, start, scale, settings)
        for name, start in speed_starts(system, point).items()
    }
