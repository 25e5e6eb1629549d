"""The simulator node's parameters: one table of specifications and their validation.

Each :class:`ParameterSpec` is the single source of a parameter's name, default, unit,
range and when a change takes effect; the node builds its ROS parameter descriptors from
it, the README documents it, and :meth:`SimulatorSettings.from_values` validates a full set
of values against it (plus the model's own checks, :class:`ModelParameters` and
:class:`SIScale`). Nothing here imports ROS.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import Any

from drillstring_twin.model import (
    DEFAULT_STEP,
    Commands,
    DrillString,
    HybridState,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    Rig,
    SIScale,
    SpeedLoop,
    SpeedPoint,
    TopDrive,
    initial_state,
)
from drillstring_twin.model.equilibria import InitialStateName
from drillstring_twin.model.parameters import command_refusal

from .parameter_spec import Apply, ParameterSpec, ParameterValue
from .simulator_drive import DRIVE_SPECS, DriveSettings, string_parameters


class InitialState(StrEnum):
    """Initial states the simulator starts from (and returns to on reset)."""

    REST = "rest"
    ROTATING = "rotating"
    STICKING = "sticking"


_MODEL_INITIAL_STATES: dict[InitialState, InitialStateName] = {
    InitialState.REST: "rest",
    InitialState.ROTATING: "rotating",
    InitialState.STICKING: "sticking",
}

# Default commands: the operating point of Fig. 3 (ups = 129.42, eps = 174.72) in SI units
# with the default SIScale (24.658 N m and 158.49 N per nondimensional unit).
DEFAULT_SURFACE_TORQUE_NM = 3191.2
DEFAULT_WOB_N = 27692.2

_MODEL_UNITS = {
    "n_pipes": "pipes",
    "friction_decay": "1 per unit of nondimensional speed",
}
_MODEL_DESCRIPTIONS = {
    "n_pipes": "number of drill pipes between the rotary table and the collar",
    "gamma_p": "pipe inertia / rotary-table inertia (Table 1)",
    "gamma_r": "collar inertia / rotary-table inertia (Table 1)",
    "gamma_b": "bit inertia / rotary-table inertia (Table 1)",
    "zeta_r": "pipe-collar link damping (Table 1)",
    "zeta_b": "collar-bit link damping (Table 1)",
    "zeta_rt": "rotary-table damping to ground (Table 1)",
    "zeta_rb": "bit damping to ground (Table 1)",
    "beta_p": "pipe link stiffness (Table 1)",
    "beta_r": "pipe-collar link stiffness (Table 1)",
    "beta_b": "collar-bit link stiffness (Table 1)",
    "mu_cb": "Coulomb (kinetic) friction coefficient of the bit, eq. (4) (Table 1)",
    "mu_sb": "static friction coefficient of the bit, eq. (4) (Table 1)",
    "friction_decay": "friction decay rate a in exp(-a |w|), eq. (4); see MODEL_NOTES",
}
_MODEL_HIGH = {"n_pipes": 200.0, "mu_cb": 10.0, "mu_sb": 10.0, "friction_decay": 100.0}

_SCALE_UNITS = {"table_inertia": "kg m^2", "pipe_damping": "N m s/rad", "bit_radius": "m"}
_SCALE_DESCRIPTIONS = {
    "table_inertia": "J0, rotary-table inertia: the SI inertia scale",
    "pipe_damping": "c_p, pipe link damping: the SI damping scale",
    "bit_radius": "R_b, bit radius: converts WOB to the torque scale",
}
_SCALE_RANGE = {
    "table_inertia": (1e-3, 1e7),
    "pipe_damping": (1e-3, 1e7),
    "bit_radius": (1e-3, 10.0),
}


def _model_specs() -> list[ParameterSpec]:
    defaults = ModelParameters()
    specs = []
    for field in fields(ModelParameters):
        default = getattr(defaults, field.name)
        specs.append(
            ParameterSpec(
                field.name,
                default,
                _MODEL_UNITS.get(field.name, "1 (nondimensional)"),
                _MODEL_DESCRIPTIONS[field.name],
                low=1 if field.name == "n_pipes" else 0.0,
                high=_MODEL_HIGH.get(field.name, 1000.0),
            )
        )
    return specs


def _scale_specs() -> list[ParameterSpec]:
    defaults = SIScale()
    return [
        ParameterSpec(
            field.name,
            float(getattr(defaults, field.name)),
            _SCALE_UNITS[field.name],
            _SCALE_DESCRIPTIONS[field.name],
            *_SCALE_RANGE[field.name],
        )
        for field in fields(SIScale)
    ]


_NODE_SPECS = [
    ParameterSpec(
        "integration_step", DEFAULT_STEP, "1 (nondimensional time)",
        "largest integration step of the model's stepper (Stepper max_step)", 1e-6, 0.1,
    ),
    ParameterSpec(
        "publish_rate_hz", 100.0, "Hz of simulated time",
        "state publishing rate; the model advances one publish interval per step", 1.0, 10000.0,
    ),
    ParameterSpec(
        "real_time_factor", 1.0, "1",
        "simulated seconds per wall second; 0 = as fast as possible", 0.0, 10000.0,
    ),
    ParameterSpec("publish_clock", True, "-", "publish /clock (simulated time)"),
    ParameterSpec(
        "start_paused", False, "-", "start paused (resume with ~/pause false)",
        apply=Apply.START_UP,
    ),
    ParameterSpec(
        "initial_state", InitialState.REST.value, "-",
        "state at start and reset: rest, rotating (the stable constant rotation at the "
        "initial commands) or sticking (the bit-sticking equilibrium)",
        choices=tuple(s.value for s in InitialState), apply=Apply.NEXT_RESET,
    ),
    ParameterSpec(
        "initial_surface_torque_nm", DEFAULT_SURFACE_TORQUE_NM, "N m",
        "surface torque command at start and reset", -1e6, 1e6, apply=Apply.NEXT_RESET,
    ),
    ParameterSpec(
        "initial_wob_n", DEFAULT_WOB_N, "N",
        "weight-on-bit command at start and reset", 0.0, 1e7, apply=Apply.NEXT_RESET,
    ),
    ParameterSpec(
        "min_surface_torque_nm", 0.0, "N m",
        "smallest accepted surface torque command", -1e6, 1e6,
    ),
    ParameterSpec(
        "max_surface_torque_nm", 20000.0, "N m",
        "largest accepted surface torque command", -1e6, 1e6,
    ),
    ParameterSpec("min_wob_n", 0.0, "N", "smallest accepted WOB command", 0.0, 1e7),
    ParameterSpec("max_wob_n", 150000.0, "N", "largest accepted WOB command", 0.0, 1e7),
    ParameterSpec(
        "regime_window_s", 20.0, "s of simulated time",
        "length of the bit-speed window the regime is classified over", 0.1, 3600.0,
    ),
    ParameterSpec(
        "regime_update_hz", 10.0, "Hz of simulated time",
        "how often the window is classified (at most publish_rate_hz)", 0.01, 10000.0,
    ),
]

PARAMETER_SPECS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in [*_model_specs(), *_scale_specs(), *_NODE_SPECS, *DRIVE_SPECS]
}
"""Every parameter of the simulator node, by name (model, SI scales, node, drive)."""

COMMAND_UNITS = {"surface_torque": "N m", "wob": "N", "surface_speed": "rad/s"}
"""The command kinds and their units."""

_DRIVE_COMMAND = {"surface_torque": "torque", "surface_speed": "speed"}
"""The command kinds that only one drive mode takes (the WOB applies in both)."""


def default_values() -> dict[str, ParameterValue]:
    """The default value of every parameter."""
    return {name: spec.default for name, spec in PARAMETER_SPECS.items()}


@dataclass(frozen=True)
class SimulatorSettings:
    """A validated, consistent set of simulator parameters."""

    model: ModelParameters
    scale: SIScale
    integration_step: float
    publish_rate_hz: float
    real_time_factor: float
    publish_clock: bool
    start_paused: bool
    initial_state: InitialState
    initial_surface_torque_nm: float
    initial_wob_n: float
    min_surface_torque_nm: float
    max_surface_torque_nm: float
    min_wob_n: float
    max_wob_n: float
    regime_window_s: float
    regime_update_hz: float
    drive: DriveSettings
    rig: Rig | None
    top_drive: TopDrive | None  # speed mode: the top drive in force (None: torque-driven)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SimulatorSettings:
        """Validate a complete set of values; raise ParameterError with the reason."""
        missing = sorted(set(PARAMETER_SPECS) - set(values))
        if missing:
            raise ParameterError(f"missing parameters: {', '.join(missing)}")
        for name, spec in PARAMETER_SPECS.items():
            reason = spec.refusal(values[name])
            if reason is not None:
                raise ParameterError(reason)
        model, scale, rig = string_parameters(values)
        drive = DriveSettings.from_values(values, rig)
        settings = cls(
            model=model,
            scale=scale,
            integration_step=values["integration_step"],
            publish_rate_hz=values["publish_rate_hz"],
            real_time_factor=values["real_time_factor"],
            publish_clock=values["publish_clock"],
            start_paused=values["start_paused"],
            initial_state=InitialState(values["initial_state"]),
            initial_surface_torque_nm=values["initial_surface_torque_nm"],
            initial_wob_n=values["initial_wob_n"],
            min_surface_torque_nm=values["min_surface_torque_nm"],
            max_surface_torque_nm=values["max_surface_torque_nm"],
            min_wob_n=values["min_wob_n"],
            max_wob_n=values["max_wob_n"],
            regime_window_s=values["regime_window_s"],
            regime_update_hz=values["regime_update_hz"],
            drive=drive,
            rig=rig,
            top_drive=drive.top_drive(model, scale),
        )
        settings._check_consistency()
        return settings

    def _check_consistency(self) -> None:
        if self.min_surface_torque_nm > self.max_surface_torque_nm:
            raise ParameterError(
                f"min_surface_torque_nm ({self.min_surface_torque_nm:g}) must not exceed "
                f"max_surface_torque_nm ({self.max_surface_torque_nm:g})"
            )
        if self.min_wob_n > self.max_wob_n:
            raise ParameterError(
                f"min_wob_n ({self.min_wob_n:g}) must not exceed max_wob_n ({self.max_wob_n:g})"
            )
        if self.regime_update_hz > self.publish_rate_hz:
            raise ParameterError(
                f"regime_update_hz ({self.regime_update_hz:g}) must not exceed "
                f"publish_rate_hz ({self.publish_rate_hz:g}): the window is sampled at "
                "the publish rate"
            )
        for kind, value in (
            ("surface_torque", self.initial_surface_torque_nm),
            ("wob", self.initial_wob_n),
            ("surface_speed", self.drive.initial_surface_speed_rad_s),
        ):
            reason = self.limit_refusal(kind, value)
            if reason is not None:
                raise ParameterError(f"initial command: {reason}")
        if self.regime_samples < 2:
            raise ParameterError(
                f"regime_window_s ({self.regime_window_s:g} s) must hold at least two "
                f"samples at publish_rate_hz ({self.publish_rate_hz:g})"
            )
        self.initial_hybrid_state(self.drill_string())  # raises if it does not exist

    def change_refusal(self, new: SimulatorSettings) -> str | None:
        """Why a live change from these settings to ``new`` is refused, or None.

        Refused: a drive-mode change, the top drive's settings in torque mode, and a
        pipe-count change with a rig (it would re-discretise the string; set it at start).
        """
        reason = self.drive.change_refusal(new.drive)
        if reason is None and new.model.n_pipes != self.model.n_pipes and self.rig is not None:
            reason = (
                f"n_pipes changes live only without a rig: with the rig {self.rig.name!r} "
                "it re-discretises the string (and its SI scale); set it at start"
            )
        return reason

    # -- derived quantities ------------------------------------------------------------
    @property
    def publish_period_ns(self) -> int:
        """Publish interval in nanoseconds of simulated time."""
        return max(1, round(1e9 / self.publish_rate_hz))

    @property
    def regime_samples(self) -> int:
        """Number of bit-speed samples in the regime window."""
        return round(self.regime_window_s * self.publish_rate_hz)

    @property
    def regime_stride(self) -> int:
        """Classify the window every this many samples."""
        return max(1, round(self.publish_rate_hz / self.regime_update_hz))

    @property
    def speed_loop(self) -> SpeedLoop | None:
        """The top drive's speed loop in the model's units (None when torque-driven)."""
        return None if self.top_drive is None else self.top_drive.speed_loop(self.scale)

    def drill_string(self) -> DrillString:
        """The model these settings run: torque-driven, or driven by the speed loop."""
        return DrillString(self.model, self.speed_loop)

    def model_values(self) -> dict[str, int | float | str]:
        """Every model and SI-scale parameter in force, by its parameter name.

        The simulator publishes these in ``/diagnostics`` (status ``model parameters``,
        values as ``repr``) so that a consumer such as the advisor can check that it
        analyses the model the twin runs. With a rig they are the rig's derived values.
        In speed mode they also hold the rig's name (``rig``, '' for none) and the top
        drive in force: ``top_drive_controller``, every gain (``top_drive_<gain>``) and
        ``top_drive_max_torque_nm``, ``top_drive_speed_ramp_rad_s2`` (never -1), which
        select the advisor's closed-loop map.
        """
        values: dict[str, int | float | str] = {}
        for group in (self.model, self.scale):
            values.update({f.name: getattr(group, f.name) for f in fields(group)})
        top = self.top_drive
        if top is not None:
            values["rig"] = self.rig.name if self.rig is not None else ""
            values["top_drive_controller"] = top.controller
            values.update({
                f"top_drive_{f.name}": getattr(top.gains, f.name) for f in fields(top.gains)
            })
            values["top_drive_max_torque_nm"] = top.max_torque_nm
            values["top_drive_speed_ramp_rad_s2"] = top.speed_ramp_rad_s2
        return values

    def operating_point(self, surface_torque_nm: float, wob_n: float) -> OperatingPoint:
        """Nondimensional commands from SI ones."""
        return OperatingPoint(
            ups=self.scale.torque_from_si(surface_torque_nm), eps=self.scale.wob_from_si(wob_n)
        )

    def commands(
        self, surface_torque_nm: float, wob_n: float, surface_speed_rad_s: float
    ) -> Commands:
        """The model's commands in the drive mode: torque and WOB, or setpoint and WOB."""
        if self.drive.mode == "torque":
            return self.operating_point(surface_torque_nm, wob_n)
        return SpeedPoint(
            setpoint=self.scale.speed_from_si(surface_speed_rad_s),
            eps=self.scale.wob_from_si(wob_n),
        )

    def drive_mode_refusal(self, kind: str) -> str | None:
        """Why a command of ``kind`` is refused in this drive mode (the other mode's), or None."""
        mode = _DRIVE_COMMAND.get(kind)
        if mode is None or mode == self.drive.mode:
            return None
        wanted = next(k for k, m in _DRIVE_COMMAND.items() if m == self.drive.mode)
        return (
            f"{kind} commands apply only in {mode} mode; drive_mode is {self.drive.mode} "
            f"(send {wanted})"
        )

    def command_refusal(self, kind: str, value: float) -> str | None:
        """Why a command is refused (the other drive mode's, not finite, outside the
        configured limits), or None."""
        return self.drive_mode_refusal(kind) or self.limit_refusal(kind, value)

    def limit_refusal(self, kind: str, value: float) -> str | None:
        """Why a command value is refused (not finite, outside the configured limits)."""
        if kind == "surface_torque":
            low, high = self.min_surface_torque_nm, self.max_surface_torque_nm
        elif kind == "wob":
            low, high = self.min_wob_n, self.max_wob_n
        elif kind == "surface_speed":
            low, high = 0.0, self.drive.max_surface_speed_rad_s
        else:
            raise ValueError(f"unknown command kind {kind!r}")
        return command_refusal(
            kind, value, COMMAND_UNITS[kind], low, high, non_negative=kind != "surface_torque"
        )

    def initial_hybrid_state(self, system: DrillString) -> HybridState:
        """The configured initial state for ``system`` at the initial commands (time 0).

        The state is the model's :func:`~drillstring_twin.model.initial_state`; raises
        ParameterError, naming the SI commands, when it does not exist there.
        """
        point = self.commands(
            self.initial_surface_torque_nm, self.initial_wob_n,
            self.drive.initial_surface_speed_rad_s,
        )
        if isinstance(point, SpeedPoint):
            at = f"{self.drive.initial_surface_speed_rad_s:g} rad/s, {self.initial_wob_n:g} N"
        else:
            at = f"{self.initial_surface_torque_nm:g} N m, {self.initial_wob_n:g} N"
        try:
            return initial_state(system, point, _MODEL_INITIAL_STATES[self.initial_state])
        except ParameterError as error:
            raise ParameterError(
                f"initial_state '{self.initial_state.value}' at {at}: {error}"
            ) from None
