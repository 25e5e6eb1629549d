"""Model parameters of the lumped drill string (Table 1 of Liu et al. 2019) and SI scaling.

All model quantities are nondimensional, as in eq. (3) of the paper. The friction decay
rate ``friction_decay`` is the rate ``a`` in ``exp(-a |w|)`` of eq. (4); the paper prints
``delta_b / lambda = 6.07`` but its own numbers require ``a = 0.14`` (see MODEL_NOTES.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
"""Revolutions per minute in one rad/s: how drillers read speeds."""
RAD_S_PER_RPM = 1.0 / RPM_PER_RAD_S
"""rad/s in one revolution per minute."""


class ParameterError(ValueError):
    """A model parameter has the wrong type or lies outside its valid range."""


def _check_real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    real = float(value)
    if not math.isfinite(real):
        raise ParameterError(f"{name} must be finite, got {real}")
    return real


def check_positive(name: str, value: Any) -> float:
    """Return ``value`` as a float, raising ParameterError unless it is finite and > 0."""
    real = _check_real(name, value)
    if real <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {real}")
    return real


def check_non_negative(name: str, value: Any) -> float:
    """Return ``value`` as a float, raising ParameterError unless it is finite and >= 0."""
    real = _check_real(name, value)
    if real < 0.0:
        raise ParameterError(f"{name} must be >= 0, got {real}")
    return real


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, raising ParameterError unless it is a finite real number."""
    return _check_real(name, value)


def check_pipe_count(value: Any) -> int:
    """Return the pipe count, raising ParameterError unless it is an integer >= 1."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f"n_pipes must be an integer, got {type(value).__name__} {value!r}")
    if value < 1:
        raise ParameterError(f"n_pipes must be >= 1, got {value}")
    return value


def command_refusal(
    name: str, value: Any, unit: str, low: float, high: float, non_negative: bool = False
) -> str | None:
    """Why a command ``value`` (in ``unit``) is refused, or None: not a number, not finite,
    negative where it must not be (the weight on bit), or outside ``[low, high]``.
    Commands are refused, never clamped."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{name} command {value!r} is not a number"
    if not math.isfinite(value):
        return f"{name} command {value} is not finite"
    if non_negative and value < 0.0:
        return f"{name} command {value:g} {unit} is negative"
    if value < low:
        return f"{name} command {value:g} {unit} is below the limit {low:g} {unit}"
    if value > high:
        return f"{name} command {value:g} {unit} is above the limit {high:g} {unit}"
    return None


_POSITIVE = ("gamma_p", "gamma_r", "gamma_b", "beta_p", "beta_r", "beta_b", "mu_sb")
_NON_NEGATIVE = ("zeta_r", "zeta_b", "zeta_rt", "zeta_rb", "mu_cb", "friction_decay")


@dataclass(frozen=True)
class ModelParameters:
    """Nondimensional parameters of eq. (3)-(8); defaults are Table 1.

    Inertias are relative to the rotary table (``J0 = 1``); the pipe links have unit
    damping (``c_p`` is the damping scale) and stiffness ``beta_p``.
    """

    n_pipes: int = 1
    gamma_p: float = 3.08
    gamma_r: float = 0.82
    gamma_b: float = 0.49
    zeta_r: float = 1.27
    zeta_b: float = 1.20
    zeta_rt: float = 2.73
    zeta_rb: float = 0.53
    beta_p: float = 28.31
    beta_r: float = 43.68
    beta_b: float = 36.80
    mu_cb: float = 0.45
    mu_sb: float = 0.8
    friction_decay: float = 0.14

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_pipes", check_pipe_count(self.n_pipes))
        for name in _POSITIVE:
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in _NON_NEGATIVE:
            object.__setattr__(self, name, check_non_negative(name, getattr(self, name)))
        if self.mu_cb > self.mu_sb:
            raise ParameterError(
                f"mu_cb ({self.mu_cb}) must not exceed mu_sb ({self.mu_sb}): "
                "kinetic friction above static friction is not a Stribeck law"
            )

    @property
    def n_disks(self) -> int:
        """Number of disks: rotary table, ``n_pipes`` pipes, collar and bit."""
        return self.n_pipes + 3

    def with_pipes(self, n_pipes: int) -> ModelParameters:
        """The same string with another number of pipes."""
        return replace(self, n_pipes=n_pipes)

    def as_dict(self) -> dict[str, float | int]:
        """Every parameter by name (for files that must record what they were computed with)."""
        return {field.name: getattr(self, field.name) for field in fields(self)}

    def break_away_torque(self, eps: float) -> float:
        """Static friction torque ``mu_sb * eps`` (the break-away torque T0 of eq. (6))."""
        return self.mu_sb * eps

    def friction_torque(self, speed: float, eps: float) -> float:
        """Slip friction torque of eq. (4), sign-symmetric in the bit speed (``speed != 0``)."""
        magnitude = (
            self.mu_cb + (self.mu_sb - self.mu_cb) * math.exp(-self.friction_decay * abs(speed))
        ) * eps
        return math.copysign(magnitude, speed)


@dataclass(frozen=True)
class SIScale:
    """Scales between the nondimensional model and SI units (section 2.2 of the paper).

    ``tau = (c_p / J0) t``, ``w = (J0 / c_p) dphi/dt``, ``ups = J0 u / c_p**2`` and
    ``eps = J0 R_b W_b / c_p**2``. Defaults: the rig of Navarro-Lopez & Cortes (2007),
    ``J0 = 930 kg m^2``, ``k_p = 698.063 N m/rad`` so ``c_p = sqrt(J0 k_p / beta_p)``,
    ``R_b = 0.155575 m``.
    """

    table_inertia: float = 930.0  # J0, kg m^2
    pipe_damping: float = math.sqrt(930.0 * 698.063 / 28.31)  # c_p, N m s/rad
    bit_radius: float = 0.155575  # R_b, m

    def __post_init__(self) -> None:
        for field in fields(self):
            value = check_positive(field.name, getattr(self, field.name))
            object.__setattr__(self, field.name, value)

    @property
    def time_unit(self) -> float:
        """Seconds per unit of nondimensional time, ``J0 / c_p``."""
        return self.table_inertia / self.pipe_damping

    @property
    def speed_unit(self) -> float:
        """rad/s per unit of nondimensional angular speed, ``c_p / J0``."""
        return self.pipe_damping / self.table_inertia

    @property
    def torque_unit(self) -> float:
        """N m per unit of nondimensional torque, ``c_p**2 / J0``."""
        return self.pipe_damping**2 / self.table_inertia

    @property
    def wob_unit(self) -> float:
        """N per unit of nondimensional weight on bit, ``c_p**2 / (J0 R_b)``."""
        return self.torque_unit / self.bit_radius

    def time_to_si(self, tau: float) -> float:
        """Nondimensional time to seconds."""
        return tau * self.time_unit

    def time_from_si(self, seconds: float) -> float:
        """Seconds to nondimensional time."""
        return seconds / self.time_unit

    def speed_to_si(self, w: float) -> float:
        """Nondimensional angular speed to rad/s."""
        return w * self.speed_unit

    def speed_from_si(self, rad_per_s: float) -> float:
        """rad/s to nondimensional angular speed."""
        return rad_per_s / self.speed_unit

    def torque_to_si(self, ups: float) -> float:
        """Nondimensional torque (``ups``, torque on bit) to N m."""
        return ups * self.torque_unit

    def torque_from_si(self, newton_metre: float) -> float:
        """N m to nondimensional torque."""
        return newton_metre / self.torque_unit

    def wob_to_si(self, eps: float) -> float:
        """Nondimensional weight on bit ``eps`` to N."""
        return eps * self.wob_unit

    def wob_from_si(self, newton: float) -> float:
        """N to nondimensional weight on bit ``eps``."""
        return newton / self.wob_unit
