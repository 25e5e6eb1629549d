"""The state the simulator node steps, without ROS: model, stepper, commands, simulated clock.

:class:`Simulation` applies commands, advances :class:`~drillstring_twin.model.Stepper` by
one publish interval per step, tracks the regime, switches to newly accepted settings
between steps (rebuilding what they change; a pipe-count change maps the state with
:func:`~drillstring_twin.model.change_pipe_count`; a new speed loop, controller or gains
takes over bumplessly with :meth:`~drillstring_twin.model.DrillString.switch_loop`) and
resets. It owns no physics and no threads: the node holds a lock around every call.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from drillstring_twin.model import (
    Commands,
    DrillString,
    HybridState,
    Stepper,
    ZenoError,
    change_pipe_count,
)
from drillstring_twin.model.layout import FloatArray

from .simulator_inbox import Command
from .simulator_regime import RegimeTracker
from .simulator_settings import SimulatorSettings


@dataclass(frozen=True)
class SettingsSwitch:
    """What switching settings changed that the node must act on."""

    pacing_changed: bool
    pipe_change: str | None
    loop_change: str | None = None


class Simulation:
    """The simulated drill string at the commands in force; see the module docstring."""

    def __init__(self, settings: SimulatorSettings) -> None:
        self.settings = settings
        self.accepted = settings
        self.system = settings.drill_string()
        self.stepper = Stepper(
            self.system, settings.initial_hybrid_state(self.system), settings.integration_step
        )
        self.surface_torque_nm = settings.initial_surface_torque_nm
        self.wob_n = settings.initial_wob_n
        self.surface_speed_rad_s = settings.drive.initial_surface_speed_rad_s
        self.point = self._commands()
        self.clock_ns = 0
        self.steps = 0
        self.zeno_errors = 0
        self.pipe_changes = 0
        self.last_pipe_change = ""
        self.loop_changes = 0
        self.last_loop_change = ""
        self.regime = RegimeTracker(
            settings.regime_samples, settings.regime_stride, 1.0 / settings.publish_rate_hz
        )
        # load the compiled kernels now, not in the first paced step (on a throwaway copy)
        Stepper(self.system, self.stepper.state, settings.integration_step).advance(
            1e-6, self.point
        )

    @property
    def state(self) -> HybridState:
        """The current hybrid state (nondimensional)."""
        return self.stepper.state

    @property
    def drive_torque_nm(self) -> float:
        """The torque driving the top disk (N m): the surface torque command, or in speed
        mode the top drive's motor torque."""
        if self.system.loop is None:
            return self.surface_torque_nm
        return self.settings.scale.torque_to_si(self.system.motor_torque(self.state.y))

    @property
    def drive_torque(self) -> float:
        """:attr:`drive_torque_nm` nondimensional (``ups`` when torque-driven)."""
        return self.system.drive_torque(self.state.y, self.point)

    def _commands(self) -> Commands:
        return self.settings.commands(self.surface_torque_nm, self.wob_n, self.surface_speed_rad_s)

    def apply(self, commands: Iterable[Command]) -> None:
        """Put commands in force, in arrival order (the last of each kind wins)."""
        changed = False
        for command in commands:
            if command.kind == "surface_torque":
                self.surface_torque_nm = command.value
            elif command.kind == "surface_speed":
                self.surface_speed_rad_s = command.value
            else:
                self.wob_n = command.value
            changed = True
        if changed:
            self.point = self._commands()

    def step(self) -> bool:
        """Advance one publish interval; True when the classified regime changed.

        Raises ZenoError (counted; state, clock and regime unchanged) when the model
        refuses the step.
        """
        settings = self.settings
        interval = settings.scale.time_from_si(1e-9 * settings.publish_period_ns)
        try:
            self.stepper.advance(interval, self.point)
        except ZenoError:
            self.zeno_errors += 1
            raise
        self.clock_ns += settings.publish_period_ns
        self.steps += 1
        bit_speed = settings.scale.speed_to_si(float(self.system.bit_speed(self.state.y)))
        return self.regime.add(bit_speed)

    def reset(self) -> None:
        """Return to the initial state and commands; simulated time keeps running.

        Raises ParameterError (state kept) when the initial state does not exist.
        """
        settings = self.settings
        initial = settings.initial_hybrid_state(self.system)
        self.stepper = Stepper(
            self.system, HybridState(initial.y, initial.mode, self.state.time),
            settings.integration_step,
        )
        self.surface_torque_nm = settings.initial_surface_torque_nm
        self.wob_n = settings.initial_wob_n
        self.surface_speed_rad_s = settings.drive.initial_surface_speed_rad_s
        self.point = self._commands()
        self._restart_regime()

    def switch_settings(self) -> SettingsSwitch | None:
        """Switch to the accepted settings, if new: rebuild what they change."""
        new, old = self.accepted, self.settings
        if new is old:
            return None
        state = self.state
        pipe_change = loop_change = None
        new_loop = new.speed_loop
        loop_changed = new_loop != self.system.loop
        if new.model != old.model or loop_changed:
            system = DrillString(new.model, self.system.loop)
            if new.model.n_pipes != old.model.n_pipes:  # carries the loop's states along
                state = change_pipe_count(self.system, state, system)
                pipe_change = self._record_pipe_change(old, new.model.n_pipes, state, system)
            if new_loop is not None and loop_changed:
                system, y = system.switch_loop(state.y, new_loop)
                state = HybridState(y, state.mode, state.time)
                loop_change = self._record_loop_change(old, new, system, y)
            self.system = system
        if new.model != old.model or loop_changed or new.integration_step != old.integration_step:
            self.stepper = Stepper(self.system, state, new.integration_step)
        self.settings = new
        if new.scale != old.scale or new.publish_rate_hz != old.publish_rate_hz:
            self._restart_regime()  # samples would mix units or spacing
        else:
            if new.regime_samples != old.regime_samples:
                self.regime.resize(new.regime_samples, new.regime_stride)
            self.regime.stride = new.regime_stride
        self.point = self._commands()
        pacing_changed = (
            new.real_time_factor != old.real_time_factor
            or new.publish_rate_hz != old.publish_rate_hz
        )
        return SettingsSwitch(pacing_changed, pipe_change, loop_change)

    def _restart_regime(self) -> None:
        settings = self.settings
        self.regime.restart(
            settings.regime_samples, settings.regime_stride, 1.0 / settings.publish_rate_hz
        )

    def _record_loop_change(
        self, old: SimulatorSettings, new: SimulatorSettings, system: DrillString, y: FloatArray
    ) -> str:
        what = (
            f"controller {old.drive.controller} -> {new.drive.controller}"
            if new.drive.controller != old.drive.controller
            else f"{new.drive.controller} gains or limits changed"
        )
        torque = new.scale.torque_to_si(system.motor_torque(y))
        message = (
            f"top drive {what} at t = {1e-9 * self.clock_ns:.3f} s: bumpless, the motor "
            f"torque goes on at {torque:.6g} N m"
        )
        self.loop_changes += 1
        self.last_loop_change = message
        return message

    def _record_pipe_change(
        self, old: SimulatorSettings, new_n: int, state: HybridState, system: DrillString
    ) -> str:
        old_n = old.model.n_pipes
        speed = old.scale.speed_to_si(float(system.speeds(state.y)[0]))
        when = f"t = {1e-9 * self.clock_ns:.3f} s"
        if new_n > old_n:
            what = (
                f"{new_n - old_n} pipe(s) inserted below the rotary table with zero twist at "
                f"the table's speed {speed:.4g} rad/s"
            )
        else:
            what = (
                f"{old_n - new_n} top pipe(s) removed; their twist was merged into the "
                "table's link (the other disks keep their angles)"
            )
        message = f"n_pipes {old_n} -> {new_n} at {when}: {what}"
        self.pipe_changes += 1
        self.last_pipe_change = message
        return message
