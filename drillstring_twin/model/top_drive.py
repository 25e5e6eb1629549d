"""The top drive's speed loop and the stick-slip mitigation controllers, in SI and scaled.

Structure after Aarsnes, di Meglio & Shor, "Benchmarking of industrial stick-slip
mitigation controllers", IFAC-PapersOnLine 51(8), 2018 (the structure the open simulators
Simulator4nDOF and DrillPyze also use). The top drive is the chain's top disk (inertia
``I_TD = J0``) and the motor torque ``tau_m`` drives it::

    I_TD dw_TD/dt = tau_m - tau_pipe                      (with the table's ground damping)
    e     = Omega_sp - w_TD - Z BP(s) tau_pipe,  BP(s) = t_hp s / (t_hp s + 1) / (t_lp s + 1)
    tau_m = sat(Kp e + Ki integral(e)),  sat = clip to [0, max_torque]

``tau_pipe`` is the torque in the top link. The anti-windup is back-calculation (Astrom &
Hagglund, Advanced PID Control, 2006, sec. 3.5) with the tracking time ``Kp / Ki``: the
integral runs at ``e + (tau_m - tau_demand) / Kp``, so that in saturation ``Ki integral``
tracks the limit. The setpoint ``Omega_sp`` is rate-limited (``speed_ramp``).

Gains (:func:`controller_gains`), with ``zeta`` the characteristic torsional impedance of
the drill pipe and ``f1`` the string's first torsional natural frequency (top fixed):

==============  ==============  ======================  ==================================
controller      Kp              Ki                      Z
==============  ==============  ======================  ==================================
``stiff_pi``    ``100 zeta``    ``5 I_TD``              0
``soft_torque`` ``4 zeta``      ``(2 pi f1)^2 I_TD``    0
``z_torque``    ``100 zeta``    ``5 I_TD``              ``1 / zeta``, t_hp 10 s, t_lp 1 ms
==============  ==============  ======================  ==================================

SoftTorque's ``Ki`` cancels the reactance of ``C(s) = Kp + Ki/s + I_TD s`` at ``f1``, so the
reflection coefficient ``|(C - zeta)/(C + zeta)|`` of the top is smallest there
(:func:`reflection_coefficient`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Literal, get_args

from .modes import characteristic_impedance, first_natural_frequency
from .parameters import (
    ModelParameters,
    ParameterError,
    SIScale,
    check_non_negative,
    check_positive,
)

ControllerName = Literal["stiff_pi", "soft_torque", "z_torque"]
CONTROLLERS: tuple[ControllerName, ...] = get_args(ControllerName)
DriveMode = Literal["torque", "speed"]
DRIVE_MODES: tuple[DriveMode, ...] = get_args(DriveMode)

STIFF_KP_PER_IMPEDANCE = 100.0
STIFF_KI_PER_INERTIA = 5.0  # 1/s^2
SOFT_KP_PER_IMPEDANCE = 4.0
HIGH_PASS_S = 10.0  # ZTorque's band-pass (Aarsnes et al. 2018)
LOW_PASS_S = 1e-3

DEFAULT_MAX_TORQUE_NM = 60e3
"""Motor torque limit (about 60 kN m in the open peers; MODEL_NOTES)."""
DEFAULT_SPEED_RAMP_RAD_S2 = 2.0
"""Setpoint rate limit (our choice: about 19 rpm/s, 0 to 60 rpm in 3.1 s)."""


def check_controller(name: object) -> ControllerName:
    """``name`` as a controller name; ParameterError naming the choices otherwise."""
    for controller in CONTROLLERS:
        if name == controller:
            return controller
    raise ParameterError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")


def check_drive_mode(name: object) -> DriveMode:
    """``name`` as a drive mode; ParameterError naming the choices otherwise."""
    for mode in DRIVE_MODES:
        if name == mode:
            return mode
    raise ParameterError(f"drive mode must be one of {', '.join(DRIVE_MODES)}, got {name!r}")


@dataclass(frozen=True)
class ControllerGains:
    """The speed loop's gains in SI units."""

    kp_nms_per_rad: float  # Kp, N m s/rad
    ki_nm_per_rad: float  # Ki, N m/rad
    impedance_gain: float  # Z, rad/s per N m
    high_pass_s: float  # t_hp of the band-pass on tau_pipe
    low_pass_s: float  # t_lp of the band-pass on tau_pipe

    def __post_init__(self) -> None:
        for field in fields(self):
            check = check_positive if field.name in _POSITIVE_GAINS else check_non_negative
            object.__setattr__(self, field.name, check(field.name, getattr(self, field.name)))


_POSITIVE_GAINS = ("kp_nms_per_rad", "high_pass_s", "low_pass_s")
GAIN_NAMES: tuple[str, ...] = tuple(field.name for field in fields(ControllerGains))


def controller_gains(
    controller: ControllerName,
    impedance: float,
    inertia: float,
    f1_hz: float,
    overrides: Mapping[str, float] | None = None,
) -> ControllerGains:
    """The gains of ``controller`` for a pipe of impedance ``zeta`` (N m s/rad), a top drive
    of inertia ``I_TD`` (kg m^2) and a string of first mode ``f1`` (Hz); see the module doc.

    ``overrides`` replaces single gains by name (:data:`GAIN_NAMES`), all validated.
    """
    check_controller(controller)
    zeta = check_positive("impedance", impedance)
    inertia = check_positive("inertia", inertia)
    f1 = check_positive("f1_hz", f1_hz)
    if controller == "soft_torque":
        kp, ki = SOFT_KP_PER_IMPEDANCE * zeta, (2.0 * math.pi * f1) ** 2 * inertia
    else:
        kp, ki = STIFF_KP_PER_IMPEDANCE * zeta, STIFF_KI_PER_INERTIA * inertia
    z = 1.0 / zeta if controller == "z_torque" else 0.0
    gains = ControllerGains(kp, ki, z, HIGH_PASS_S, LOW_PASS_S)
    extra = dict(overrides or {})
    unknown = sorted(name for name in extra if name not in GAIN_NAMES)
    if unknown:
        raise ParameterError(f"unknown gains {', '.join(unknown)} (known: {', '.join(GAIN_NAMES)})")
    return replace(gains, **extra)


def reflection_coefficient(
    gains: ControllerGains, inertia: float, impedance: float, frequency_hz: float
) -> float:
    """``|(C - zeta) / (C + zeta)|`` at ``s = 2 pi i f`` with ``C(s) = Kp + Ki/s + I_TD s``:
    how much of a torsional wave arriving at the top is reflected back down."""
    s = 2j * math.pi * check_positive("frequency_hz", frequency_hz)
    c = gains.kp_nms_per_rad + gains.ki_nm_per_rad / s + inertia * s
    return float(abs((c - impedance) / (c + impedance)))


@dataclass(frozen=True)
class SpeedLoop:
    """The speed loop in the model's nondimensional units (eq. (3) scaling), as the kernel
    takes it. Build it with :meth:`TopDrive.speed_loop`."""

    controller: ControllerName
    kp: float  # damping units, c_p
    ki: float  # stiffness units, c_p^2 / J0
    impedance_gain: float  # 1 / c_p
    high_pass_time: float
    low_pass_time: float
    max_torque: float
    speed_ramp: float  # speed per unit time

    def __post_init__(self) -> None:
        check_controller(self.controller)
        for name in ("kp", "high_pass_time", "low_pass_time", "max_torque", "speed_ramp"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("ki", "impedance_gain"):
            object.__setattr__(self, name, check_non_negative(name, getattr(self, name)))


@dataclass(frozen=True)
class TopDrive:
    """A top drive in SI: its controller and gains, torque limit and setpoint ramp."""

    controller: ControllerName
    gains: ControllerGains
    max_torque_nm: float = DEFAULT_MAX_TORQUE_NM
    speed_ramp_rad_s2: float = DEFAULT_SPEED_RAMP_RAD_S2

    def __post_init__(self) -> None:
        check_controller(self.controller)
        if not isinstance(self.gains, ControllerGains):
            raise ParameterError("gains must be ControllerGains")
        for name in ("max_torque_nm", "speed_ramp_rad_s2"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))

    def speed_loop(self, scale: SIScale) -> SpeedLoop:
        """The loop in the model's units for the SI scale ``scale`` (``J0`` must be I_TD)."""
        g = self.gains
        damping_unit = scale.torque_unit / scale.speed_unit  # c_p
        stiffness_unit = scale.torque_unit  # torque per rad
        return SpeedLoop(
            controller=self.controller,
            kp=g.kp_nms_per_rad / damping_unit,
            ki=g.ki_nm_per_rad / stiffness_unit,
            impedance_gain=g.impedance_gain * damping_unit,
            high_pass_time=scale.time_from_si(g.high_pass_s),
            low_pass_time=scale.time_from_si(g.low_pass_s),
            max_torque=scale.torque_from_si(self.max_torque_nm),
            speed_ramp=self.speed_ramp_rad_s2 * scale.time_unit / scale.speed_unit,
        )


def design_top_drive(
    controller: ControllerName,
    params: ModelParameters,
    scale: SIScale,
    gain_overrides: Mapping[str, float] | None = None,
    max_torque_nm: float = DEFAULT_MAX_TORQUE_NM,
    speed_ramp_rad_s2: float = DEFAULT_SPEED_RAMP_RAD_S2,
) -> TopDrive:
    """The top drive of the string ``params`` at ``scale``: ``I_TD = J0``, ``zeta`` of its
    pipe elements and ``f1`` with the top fixed, all computed from the model."""
    gains = controller_gains(
        controller,
        characteristic_impedance(params, scale),
        scale.table_inertia,
        first_natural_frequency(params, scale, "fixed"),
        gain_overrides,
    )
    return TopDrive(controller, gains, max_torque_nm, speed_ramp_rad_s2)
