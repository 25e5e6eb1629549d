"""The simulator's drive parameters: drive mode, rig, top drive controller, gains and limits.

The paper's string is torque-driven (``drive_mode`` ``torque``: ``cmd/surface_torque``
drives the rotary table). In ``speed`` mode a top drive's speed loop
(:mod:`drillstring_twin.model.top_drive`) drives it instead and follows
``cmd/surface_speed``. A ``rig`` (a rig file, or the name of a shipped one) sets every model
and SI-scale parameter: :func:`string_parameters` says how it combines with the single
parameters. Nothing here imports ROS; the physics (gains, loop, motor torque) is the
model's.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from drillstring_twin.model import (
    CONTROLLERS,
    DRIVE_MODES,
    ControllerName,
    DriveMode,
    ModelParameters,
    ParameterError,
    Rig,
    SIScale,
    TopDrive,
    design_top_drive,
    load_rig,
    override_rig,
)
from drillstring_twin.model.rig_file import DERIVED_FROM
from drillstring_twin.model.top_drive import (
    DEFAULT_MAX_TORQUE_NM,
    DEFAULT_SPEED_RAMP_RAD_S2,
    GAIN_NAMES,
    check_controller,
    check_drive_mode,
)

from ..resources import config_file
from .parameter_spec import Apply, ParameterSpec

DESIGNED = -1.0
"""The value of a gain or limit parameter that means "the design's value"."""

GAIN_PREFIX = "top_drive_"
"""A gain's parameter name is this prefix and the model's gain name (:data:`GAIN_NAMES`)."""

_GAIN_UNITS = {
    "kp_nms_per_rad": ("N m s/rad", "proportional gain Kp"),
    "ki_nm_per_rad": ("N m/rad", "integral gain Ki"),
    "impedance_gain": ("rad/s per N m", "ZTorque's impedance gain Z on the band-passed top "
                       "torque (0 = none)"),
    "high_pass_s": ("s", "time constant of the band-pass's high-pass on the top torque"),
    "low_pass_s": ("s", "time constant of the band-pass's low-pass on the top torque"),
}

DRIVE_SPECS = [
    ParameterSpec(
        "drive_mode", "torque", "-",
        "what drives the top disk: torque (the paper's model: cmd/surface_torque is the "
        "rotary table's torque) or speed (a top drive's speed loop follows "
        "cmd/surface_speed; joint_states' rotary_table effort is then the motor torque)",
        choices=DRIVE_MODES, apply=Apply.START_UP,
    ),
    ParameterSpec(
        "rig", "", "-",
        "a rig file (a path ending in .yaml) or the name of a shipped rig (paper, "
        "land_3000m); empty = no rig. A rig sets every model and SI-scale parameter; "
        "n_pipes away from its default 1 overrides the rig's pipe_elements; any other "
        "model or SI-scale parameter away from its default is refused (change the rig file)",
        apply=Apply.START_UP,
    ),
    ParameterSpec(
        "top_drive_controller", "stiff_pi", "-",
        "the top drive's speed controller (speed mode only); a switch is bumpless "
        "(the motor torque goes on unchanged)",
        choices=CONTROLLERS,
    ),
    *(
        ParameterSpec(
            GAIN_PREFIX + name, DESIGNED, unit,
            f"{what} (speed mode only; a change is bumpless); -1 = the controller's design "
            "from the string (any other negative value is refused)",
            DESIGNED, 1e12,
        )
        for name, (unit, what) in _GAIN_UNITS.items()
    ),
    ParameterSpec(
        "top_drive_max_torque_nm", DESIGNED, "N m",
        f"the motor's torque limit (speed mode); -1 = the rig's, else "
        f"{DEFAULT_MAX_TORQUE_NM:g}", DESIGNED, 1e9,
    ),
    ParameterSpec(
        "top_drive_speed_ramp_rad_s2", DESIGNED, "rad/s^2",
        f"the setpoint's rate limit (speed mode); -1 = the rig's, else "
        f"{DEFAULT_SPEED_RAMP_RAD_S2:g}", DESIGNED, 1e6,
    ),
    ParameterSpec(
        "initial_surface_speed_rad_s", 0.0, "rad/s",
        "top drive speed setpoint at start and reset (speed mode; REP 103: rad/s)",
        0.0, 1e4, apply=Apply.NEXT_RESET,
    ),
    ParameterSpec(
        "max_surface_speed_rad_s", 30.0, "rad/s",
        "largest accepted surface speed command (speed mode; negative ones are refused)",
        0.0, 1e4,
    ),
]
"""The drive's parameters (the simulator's table includes them)."""

_STRING_DEFAULTS: dict[str, Any] = {
    f.name: getattr(group, f.name)
    for group in (ModelParameters(), SIScale())
    for f in fields(group)
}


@functools.lru_cache(maxsize=8)
def resolve_rig(name: str) -> Rig | None:
    """The rig named by the ``rig`` parameter: None for "", a file for a path (``/`` or
    ending in ``.yaml``/``.yml``), else the shipped rig of that name; ParameterError
    (RigFileError for a bad file) otherwise."""
    if name == "":
        return None
    if "/" in name or name.endswith((".yaml", ".yml")):
        return load_rig(Path(name).expanduser())
    path = config_file("rigs", name + ".yaml")
    if not path.is_file():
        shipped = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ParameterError(
            f"rig {name!r}: no shipped rig of that name (shipped: {', '.join(shipped)}); "
            "give a rig file as a path ending in .yaml"
        )
    return load_rig(path)


def string_parameters(values: Mapping[str, Any]) -> tuple[ModelParameters, SIScale, Rig | None]:
    """The model and SI-scale parameters in force, and the rig they come from (if any).

    Without a rig they are the single parameters. With one they are the rig's;
    ``n_pipes`` away from its default (1) sets the rig's ``pipe_elements`` (the CLI's
    ``--n``), and any other model or SI-scale parameter away from its default is a
    conflict (ParameterError naming the rig keys it is derived from).
    """
    rig = resolve_rig(values["rig"])
    if rig is None:
        model = ModelParameters(**{f.name: values[f.name] for f in fields(ModelParameters)})
        return model, SIScale(**{f.name: values[f.name] for f in fields(SIScale)}), None
    for name, default in _STRING_DEFAULTS.items():
        if name != "n_pipes" and values[name] != default:
            raise ParameterError(
                f"{name} = {values[name]!r}: derived from the rig {rig.name!r} "
                f"({DERIVED_FROM[name]}); change the rig file"
            )
    if values["n_pipes"] != _STRING_DEFAULTS["n_pipes"]:
        rig = override_rig(rig, {"pipe_elements": values["n_pipes"]})
    return rig.model_parameters(), rig.si_scale(), rig


@dataclass(frozen=True)
class DriveSettings:
    """The validated drive parameters (SI)."""

    mode: DriveMode
    controller: ControllerName
    gain_overrides: tuple[tuple[str, float], ...]  # (model gain name, value), in GAIN_NAMES order
    max_torque_nm: float
    speed_ramp_rad_s2: float
    initial_surface_speed_rad_s: float
    max_surface_speed_rad_s: float

    @classmethod
    def from_values(cls, values: Mapping[str, Any], rig: Rig | None) -> DriveSettings:
        """The drive settings of ``values`` (limits -1: the rig's, else the defaults)."""
        for spec in DRIVE_SPECS:
            value = values[spec.name]
            if spec.default == DESIGNED and value != DESIGNED and value < 0.0:
                raise ParameterError(
                    f"{spec.name} must be -1 (the design's value) or >= 0, got {value:g}"
                )
        overrides = tuple(
            (name, float(values[GAIN_PREFIX + name]))
            for name in GAIN_NAMES
            if values[GAIN_PREFIX + name] != DESIGNED
        )
        limits = rig.top_drive if rig is not None else None
        max_torque = values["top_drive_max_torque_nm"]
        ramp = values["top_drive_speed_ramp_rad_s2"]
        return cls(
            mode=check_drive_mode(values["drive_mode"]),
            controller=check_controller(values["top_drive_controller"]),
            gain_overrides=overrides,
            max_torque_nm=(
                max_torque if max_torque != DESIGNED
                else limits.max_torque_nm if limits else DEFAULT_MAX_TORQUE_NM
            ),
            speed_ramp_rad_s2=(
                ramp if ramp != DESIGNED
                else limits.speed_ramp_rad_s2 if limits else DEFAULT_SPEED_RAMP_RAD_S2
            ),
            initial_surface_speed_rad_s=values["initial_surface_speed_rad_s"],
            max_surface_speed_rad_s=values["max_surface_speed_rad_s"],
        )

    def top_drive(self, model: ModelParameters, scale: SIScale) -> TopDrive | None:
        """The top drive of the string (speed mode; None in torque mode), gains designed by
        the model and the overridden ones replaced; ParameterError for a bad gain or limit."""
        if self.mode == "torque":
            return None
        try:
            return design_top_drive(
                self.controller, model, scale, dict(self.gain_overrides),
                self.max_torque_nm, self.speed_ramp_rad_s2,
            )
        except ParameterError as error:
            raise ParameterError(f"top drive: {error}") from None

    def change_refusal(self, new: DriveSettings) -> str | None:
        """Why a live change from these settings to ``new`` is refused, or None."""
        if new.mode != self.mode:
            return f"drive_mode is read-only: it applies at start-up only (it is {self.mode})"
        if self.mode == "torque":
            changed = [
                name for name in ("controller", "gain_overrides", "max_torque_nm",
                                  "speed_ramp_rad_s2")
                if getattr(new, name) != getattr(self, name)
            ]
            if changed:
                return (
                    "the top drive's controller, gains and limits change only in speed mode "
                    "(drive_mode is torque)"
                )
        return None
