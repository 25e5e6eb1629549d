"""The advisor node's parameters: their specs and the validated :class:`AdvisorConfig`.

The model parameters, SI scales, command limits and initial commands have the simulator's
names and defaults (:data:`~.simulator_settings.PARAMETER_SPECS`); the advisor's own
follow, with those of its speed mode (:data:`.advisor_speed.SPEED_SPECS`) and of its
look-ahead (:data:`.advisor_lookahead.LOOKAHEAD_SPECS`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from drillstring_twin.analysis.advice import AdviceSettings, Command
from drillstring_twin.model import ModelParameters, ParameterError, SIScale

from ..resources import config_file
from .advisor_lookahead import LOOKAHEAD_SPECS, LookAheadConfig
from .advisor_speed import SPEED_SPECS, SpeedConfig
from .parameter_spec import Apply, ParameterSpec, ParameterValue
from .simulator_settings import PARAMETER_SPECS

_MODEL_NAMES = tuple(f.name for f in fields(ModelParameters) if f.name != "n_pipes")
_SCALE_NAMES = tuple(f.name for f in fields(SIScale))
_LIMIT_NAMES = ("min_surface_torque_nm", "max_surface_torque_nm", "min_wob_n", "max_wob_n")
_INITIAL_NAMES = ("initial_surface_torque_nm", "initial_wob_n", "initial_surface_speed_rad_s")

ADVISOR_SPECS: dict[str, ParameterSpec] = {
    name: replace(PARAMETER_SPECS[name], apply=Apply.NEXT_ADVISORY)
    for name in _MODEL_NAMES + _SCALE_NAMES + _LIMIT_NAMES + ("max_surface_speed_rad_s",)
} | {
    name: replace(PARAMETER_SPECS[name], apply=Apply.START_UP) for name in _INITIAL_NAMES
} | {
    spec.name: spec
    for spec in (
        ParameterSpec(
            "boundaries_path", str(config_file("boundaries")), "-",
            "boundary file, or a directory whose *.json files are used (one per pipe count)",
            apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "margin_torque_nm", 100.0, "N m",
            "torque margin the recommendation keeps above the monostable-rotation boundary",
            0.0, 1e5, apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "margin_wob_n", 1000.0, "N",
            "WOB margin the recommendation keeps from the monostable-rotation boundary",
            0.0, 1e6, apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "auto_apply", False, "-",
            "publish the recommendation on cmd/surface_torque and cmd/wob (rate limited)",
            apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "torque_rate_limit_nm_s", 50.0, "N m/s",
            "fastest change of the surface torque command with auto_apply", 1e-3, 1e6,
            apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "wob_rate_limit_n_s", 500.0, "N/s",
            "fastest change of the WOB command with auto_apply", 1e-3, 1e7,
            apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "auto_apply_rate_hz", 10.0, "Hz of the node's clock",
            "how often auto_apply publishes a step towards the recommendation", 0.1, 1000.0,
            apply=Apply.START_UP,
        ),
        ParameterSpec(
            "summary_json", "", "-",
            "at exit, also write the level/region changes to this JSON file ('' for none, "
            "'-' for standard output)", apply=Apply.START_UP,
        ),
        ParameterSpec(
            "history_limit", 1000, "changes",
            "changes of level or region kept for the exit summary (the first half and the "
            "latest half; those between are counted)", 2, 1_000_000, apply=Apply.START_UP,
        ),
    )
} | SPEED_SPECS | LOOKAHEAD_SPECS
"""Every parameter of the advisor node: the simulator's model, scale, limit and
initial-command parameters (same specs; the initial commands at start-up only) and the
advisor's own (those for a speed-driven twin in :data:`.advisor_speed.SPEED_SPECS`, those of
the look-ahead in :data:`.advisor_lookahead.LOOKAHEAD_SPECS`)."""


@dataclass(frozen=True)
class AdvisorConfig:
    """A validated set of advisor parameters."""

    params: ModelParameters  # n_pipes is a placeholder: the pipe count follows joint_states
    scale: SIScale
    settings: AdviceSettings
    boundaries_path: str
    initial_command: Command
    auto_apply: bool
    torque_rate_limit_nm_s: float
    wob_rate_limit_n_s: float
    auto_apply_rate_hz: float
    summary_json: str
    history_limit: int
    speed: SpeedConfig
    lookahead: LookAheadConfig

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> AdvisorConfig:
        """Validate a complete set of values; raise ParameterError with the reason."""
        for name, spec in ADVISOR_SPECS.items():
            reason = spec.refusal(values[name])
            if reason is not None:
                raise ParameterError(reason)
        settings = AdviceSettings(
            values["margin_torque_nm"], values["margin_wob_n"],
            *(values[name] for name in _LIMIT_NAMES),
        )
        initial = Command(values["initial_surface_torque_nm"], values["initial_wob_n"])
        reason = settings.command_refusal(initial.surface_torque_nm, initial.wob_n)
        if reason is not None:
            raise ParameterError(f"initial command: {reason}")
        if not str(values["boundaries_path"]).strip():
            raise ParameterError("boundaries_path must not be empty")
        return cls(
            ModelParameters(**{name: values[name] for name in _MODEL_NAMES}),
            SIScale(**{name: values[name] for name in _SCALE_NAMES}),
            settings, str(values["boundaries_path"]), initial, values["auto_apply"],
            values["torque_rate_limit_nm_s"], values["wob_rate_limit_n_s"],
            values["auto_apply_rate_hz"], values["summary_json"], values["history_limit"],
            SpeedConfig.from_values(values), LookAheadConfig.from_values(values),
        )


def config_refusal(values: Mapping[str, ParameterValue]) -> str | None:
    """Why a full set of advisor parameter values is refused, or None."""
    try:
        AdvisorConfig.from_values(values)
    except ParameterError as error:
        return str(error)
    return None
