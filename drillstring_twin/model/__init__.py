"""The model layer: parameters, rigs, chain, state layout, hybrid stick/slip system, top drive
and its controllers, steppers, equilibria (torque- and speed-driven), regime, natural
frequencies.

Pure numpy/scipy (numba optional); nothing here imports ROS.
"""

from .chain import Chain, disk_names
from .equilibria import (
    INITIAL_STATES,
    Equilibrium,
    EquilibriumBranch,
    SpecialPoint,
    equilibria,
    equilibrium_branch,
    hopf_friction_slope,
    initial_state,
    rotating_state,
    rotation_speeds,
    stable_rotation,
    sticking_state,
)
from .hybrid import Commands, DrillString, EventKind, HybridState, Mode, OperatingPoint, SpeedPoint
from .layout import StateLayout, state_layout
from .measurement import measured_state
from .modes import characteristic_impedance, first_natural_frequency, natural_frequencies
from .parameters import ModelParameters, ParameterError, SIScale
from .pipes import change_pipe_count
from .regime import Regime, RegimeReport, RegimeThresholds, classify, stick_slip_severity
from .rig import Rig
from .rig_file import RigFileError, load_rig, override_rig
from .speed_equilibria import held_equilibria, held_rotation, held_sticking
from .stepper import (
    DEFAULT_STEP,
    BatchResult,
    Event,
    Stepper,
    Trajectory,
    ZenoError,
    advance_batch,
    drill_string,
    simulate,
)
from .top_drive import (
    CONTROLLERS,
    DRIVE_MODES,
    ControllerGains,
    ControllerName,
    DriveMode,
    SpeedLoop,
    TopDrive,
    controller_gains,
    design_top_drive,
    reflection_coefficient,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_STEP",
    "DRIVE_MODES",
    "INITIAL_STATES",
    "BatchResult",
    "Chain",
    "Commands",
    "ControllerGains",
    "ControllerName",
    "DrillString",
    "DriveMode",
    "Equilibrium",
    "EquilibriumBranch",
    "Event",
    "EventKind",
    "HybridState",
    "Mode",
    "ModelParameters",
    "OperatingPoint",
    "ParameterError",
    "Regime",
    "RegimeReport",
    "RegimeThresholds",
    "Rig",
    "RigFileError",
    "SIScale",
    "SpecialPoint",
    "SpeedLoop",
    "SpeedPoint",
    "StateLayout",
    "Stepper",
    "TopDrive",
    "Trajectory",
    "ZenoError",
    "advance_batch",
    "change_pipe_count",
    "characteristic_impedance",
    "classify",
    "controller_gains",
    "design_top_drive",
    "disk_names",
    "drill_string",
    "equilibria",
    "equilibrium_branch",
    "first_natural_frequency",
    "held_equilibria",
    "held_rotation",
    "held_sticking",
    "hopf_friction_slope",
    "initial_state",
    "load_rig",
    "measured_state",
    "natural_frequencies",
    "override_rig",
    "reflection_coefficient",
    "rotating_state",
    "rotation_speeds",
    "simulate",
    "stable_rotation",
    "state_layout",
    "stick_slip_severity",
    "sticking_state",
]
