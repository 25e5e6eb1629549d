"""The advisor node's speed mode: commands, map and outputs for a speed-driven twin.

When the twin's ``model parameters`` status says ``drive_mode`` ``'speed'``, the advisor
(:mod:`.advisor`) hands its assessment to :class:`SpeedMode`: it follows
``cmd/surface_speed`` (rad/s) and ``cmd/wob``, picks the closed-loop map of the twin's rig,
pipe count and controller (:class:`~drillstring_twin.analysis.speed_advice.SpeedBoundaryLibrary`,
from ``boundaries_path``), and publishes the recommended setpoint on
``advisor/recommended_surface_speed`` (std_msgs/Float64, rad/s) beside
``advisor/recommended_wob``; with ``auto_apply`` it steps ``cmd/surface_speed`` and
``cmd/wob`` towards the recommendation at ``speed_rate_limit_rad_s2`` and
``wob_rate_limit_n_s``. The analysis is :mod:`~drillstring_twin.analysis.speed_advice`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from std_msgs.msg import Float64

from drillstring_twin.analysis.advice import Command
from drillstring_twin.analysis.speed_advice import (
    SpeedAdvice,
    SpeedAdviceSettings,
    SpeedBoundaryLibrary,
    SpeedCommand,
    advise,
    auto_apply_step,
)
from drillstring_twin.analysis.twin_inputs import SpeedTwin, speed_twin
from drillstring_twin.model import ParameterError

from .interface import (
    COMMAND_QOS,
    LATCHED_QOS,
    RECOMMENDED_SURFACE_SPEED_TOPIC,
    SURFACE_SPEED_TOPIC,
)
from .parameter_spec import Apply, ParameterSpec

if TYPE_CHECKING:
    from .advisor import AdvisorNode

SPEED_SPECS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in (
        ParameterSpec(
            "margin_speed_rad_s", 0.5, "rad/s",
            "setpoint margin the recommendation keeps from the edge of monostable rotation "
            "(speed-driven twin)", 0.0, 100.0, apply=Apply.NEXT_ADVISORY,
        ),
        ParameterSpec(
            "speed_rate_limit_rad_s2", 0.2, "rad/s^2",
            "fastest change of the surface speed command with auto_apply (speed-driven "
            "twin)", 1e-4, 1e3, apply=Apply.NEXT_ADVISORY,
        ),
    )
}
"""The advisor's own parameters for a speed-driven twin."""


@dataclass(frozen=True)
class SpeedConfig:
    """The validated advisor parameters of the speed mode."""

    settings: SpeedAdviceSettings
    initial_command: SpeedCommand
    speed_rate_limit_rad_s2: float

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SpeedConfig:
        """Validate them (after the advisor's own checks); ParameterError with the reason."""
        settings = SpeedAdviceSettings(
            values["margin_speed_rad_s"], values["margin_wob_n"],
            values["max_surface_speed_rad_s"], values["min_wob_n"], values["max_wob_n"],
        )
        initial = SpeedCommand(values["initial_surface_speed_rad_s"], values["initial_wob_n"])
        reason = settings.command_refusal(initial.surface_speed_rad_s, initial.wob_n)
        if reason is not None:
            raise ParameterError(f"initial command: {reason}")
        return cls(settings, initial, values["speed_rate_limit_rad_s2"])

OWN_ECHOES = 1000
"""Setpoints this node published whose echo on cmd/surface_speed is still expected."""


class SpeedMode:
    """The advisor's state and outputs for a speed-driven twin (module docstring)."""

    def __init__(
        self, node: AdvisorNode, torque_command: Command, command_source: str,
        setpoint_seen: float | None,
    ) -> None:
        """Start from the torque mode's WOB and the last setpoint seen (if any)."""
        self._node = node
        self._logger = node.get_logger()  # type: ignore[no-untyped-call]
        self.command = replace(node.config.speed.initial_command, wob_n=torque_command.wob_n)
        self.command_source = command_source
        self.rejected: str | None = None
        self.twin: SpeedTwin | None = None
        self.twin_problem: str | None = None
        self.library = self.load_library()
        self._own: deque[float] = deque(maxlen=OWN_ECHOES)
        self._rec_speed_pub = node.create_publisher(
            Float64, RECOMMENDED_SURFACE_SPEED_TOPIC, LATCHED_QOS
        )
        self._speed_pub = node.create_publisher(Float64, SURFACE_SPEED_TOPIC, COMMAND_QOS)
        if setpoint_seen is not None:
            self.on_speed(setpoint_seen)

    def load_library(self) -> SpeedBoundaryLibrary:
        """(Re)load the closed-loop maps of ``boundaries_path``, logging the problems."""
        library = SpeedBoundaryLibrary(self._node.config.boundaries_path)
        for problem in library.problems:
            self._logger.error(problem)
        self.library = library
        return library

    def observe_twin(self, published: Mapping[str, str], source: str) -> bool:
        """Read the twin's status; whether what is known of it changed."""
        try:
            twin, problem = speed_twin(published), None
        except ParameterError as error:
            twin, problem = None, f"the twin's status ({source}) is unusable: {error}"
        if (twin, problem) == (self.twin, self.twin_problem):
            return False
        self.twin, self.twin_problem = twin, problem
        if problem is not None:
            self._logger.error(problem)
        elif twin is not None:
            self._logger.info(
                f"speed-driven twin: rig {twin.rig_name!r}, n = {twin.params.n_pipes}, "
                f"controller {twin.top_drive.controller}"
            )
        return True

    def summary(self) -> str:
        """One line for the advisory's ``twin_model_parameters``."""
        if self.twin_problem is not None:
            return self.twin_problem
        if self.twin is None:
            return "unknown"
        top = self.twin.top_drive
        return (f"speed-driven: rig {self.twin.rig_name!r}, n = {self.twin.params.n_pipes}, "
                f"{top.controller}")

    # -- commands ------------------------------------------------------------------------
    def on_speed(self, value: float) -> None:
        """A setpoint on cmd/surface_speed (its own echoes ignored)."""
        if value in self._own:
            while self._own.popleft() != value:
                pass
            return
        self.on_command(replace(self.command, surface_speed_rad_s=value))

    def on_command(self, candidate: SpeedCommand) -> None:
        """A new command from the topics: validated, then assessed (or rejected, logged)."""
        node = self._node
        reason = node.config.speed.settings.command_refusal(
            candidate.surface_speed_rad_s, candidate.wob_n
        )
        node.note_command(reason)
        if reason is not None:
            self.rejected = reason
        elif candidate == self.command and self.rejected is None:
            return
        else:
            self.command, self.rejected = candidate, None
            self.command_source = "cmd topics"
            node.foreign_command()
        node.changed()

    # -- assessment and output -----------------------------------------------------------
    def advise(self, observed_regime: str) -> SpeedAdvice:
        """The assessment of the current inputs."""
        node = self._node
        return advise(
            self.library, self.twin, self.twin_problem, node.pipes, node.config.speed.settings,
            self.command, observed_regime, self.rejected,
        )

    def publish_setpoint(self, setpoint_rad_s: float) -> None:
        """Publish the recommended setpoint (the node publishes the WOB)."""
        self._rec_speed_pub.publish(Float64(data=setpoint_rad_s))

    def auto_apply_step(self, advice: SpeedAdvice, elapsed_s: float, period_s: float) -> None:
        """One rate-limited step of the commands towards the recommendation."""
        if advice.recommendation is None:
            return
        config = self._node.config
        step = auto_apply_step(
            self.command, advice.recommendation.command, elapsed_s, period_s,
            config.speed.speed_rate_limit_rad_s2, config.wob_rate_limit_n_s,
        )
        if step != self.command:
            self.apply_own_command(step, "advisor (auto_apply)")

    def apply_own_command(self, command: SpeedCommand, source: str) -> None:
        """Publish a command of the advisor's (the axes that change; echoes ignored)."""
        if command.surface_speed_rad_s != self.command.surface_speed_rad_s:
            self._own.append(command.surface_speed_rad_s)
            self._speed_pub.publish(Float64(data=command.surface_speed_rad_s))
        if command.wob_n != self.command.wob_n:
            self._node.publish_wob(command.wob_n)
        self.command, self.rejected = command, None
        self.command_source = source
        self._node.changed()
