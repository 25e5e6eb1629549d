"""Periodic orbits of the hybrid drill string (stick-slip cycles and torsional oscillations):
the public names of the modules below, in one place.

A periodic orbit is a sequence of (mode, event) segments, as in COCO's hybrid toolbox.
:mod:`.segments` integrates and records segments, :mod:`.shooting` states the shooting
problems, :mod:`.branches` seeds and continues branches of orbits, :mod:`.sequences`
continues stick-slip families through changes of their segment sequence, and :mod:`.limits`
finds the stable stick-slip window (F2, GR-SL); :mod:`.speed_limits` the window of a
speed-driven string at a fixed setpoint.
"""

from .branches import (
    Seed,
    grazing_seed,
    held_hopf_seed,
    held_hopf_value,
    hopf_seed,
    hopf_setpoint,
    orbit_continuation_options,
    simulation_seed,
    stick_slip_branch,
    torsional_branch,
)
from .cycle_windows import CycleWindow, WindowEnd, cycle_window, stick_phases_of
from .limits import (
    StickSlipLimits,
    grazing_point,
    stable_fold,
    stick_slip_limits,
    stick_slip_limits_path,
)
from .segments import (
    LinearStickFlow,
    LoopStickFlow,
    MotorSaturationError,
    OrbitError,
    OrbitOptions,
    OrbitSegment,
    PeriodicOrbit,
    SlipSegment,
    StickFlow,
    slip_segment,
    stick_flow,
)
from .sequences import Family, FamilyPiece, doubled_seed, stick_slip_family
from .shooting import (
    CommandPath,
    OrbitPath,
    SpeedPath,
    SpeedSweepParameter,
    StickSlipProblem,
    SweepParameter,
    TorsionalProblem,
)
from .speed_limits import (
    SPEED_WINDOW_ABSENT,
    SPEED_WINDOW_FAILED,
    SPEED_WINDOW_OK,
    SPEED_WINDOW_PARTIAL,
    SpeedWindow,
    speed_stick_slip_window,
    speed_stick_slip_windows,
)

__all__ = [
    "SPEED_WINDOW_ABSENT",
    "SPEED_WINDOW_FAILED",
    "SPEED_WINDOW_OK",
    "SPEED_WINDOW_PARTIAL",
    "CommandPath",
    "CycleWindow",
    "Family",
    "FamilyPiece",
    "LinearStickFlow",
    "LoopStickFlow",
    "MotorSaturationError",
    "OrbitError",
    "OrbitOptions",
    "OrbitPath",
    "OrbitSegment",
    "PeriodicOrbit",
    "Seed",
    "SlipSegment",
    "SpeedPath",
    "SpeedSweepParameter",
    "SpeedWindow",
    "StickFlow",
    "StickSlipLimits",
    "StickSlipProblem",
    "SweepParameter",
    "TorsionalProblem",
    "WindowEnd",
    "cycle_window",
    "doubled_seed",
    "grazing_point",
    "grazing_seed",
    "held_hopf_seed",
    "held_hopf_value",
    "hopf_seed",
    "hopf_setpoint",
    "orbit_continuation_options",
    "simulation_seed",
    "slip_segment",
    "speed_stick_slip_window",
    "speed_stick_slip_windows",
    "stable_fold",
    "stick_flow",
    "stick_phases_of",
    "stick_slip_branch",
    "stick_slip_family",
    "stick_slip_limits",
    "stick_slip_limits_path",
    "torsional_branch",
]
