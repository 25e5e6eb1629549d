"""The hybrid drill-string system of eq. (3)-(8): modes, states, linearisations.

:class:`DrillString` binds the model parameters (and, for a speed-driven string, the top
drive's speed loop of :mod:`.top_drive`) to the compiled kernel of
:mod:`drillstring_twin.model.kernel` (as one :class:`~.kernel.KernelSystem`) and to the
state layout of :mod:`drillstring_twin.model.layout`, and offers the quantities a user asks
of a state: absolute angles, the torque on bit, the motor torque, stored energy and the
work integrals.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from . import kernel
from .chain import Chain
from .kernel import LoopGains
from .layout import StateLayout, state_layout
from .parameters import ModelParameters, ParameterError, check_finite, check_non_negative
from .top_drive import DriveMode, SpeedLoop

FloatArray = NDArray[np.float64]


class Mode(IntEnum):
    """Mode of the hybrid system (Section 3 of the paper)."""

    SLIP_BACKWARD = kernel.SLIP_BACKWARD
    STICK = kernel.STICK
    SLIP_FORWARD = kernel.SLIP_FORWARD


class EventKind(IntEnum):
    """Kinds of mode switches written to the event log."""

    STOP = kernel.EVENT_STOP
    BREAKAWAY_FORWARD = kernel.EVENT_BREAKAWAY_FORWARD
    BREAKAWAY_BACKWARD = kernel.EVENT_BREAKAWAY_BACKWARD
    REVERSAL = kernel.EVENT_REVERSAL
    GRAZE = kernel.EVENT_GRAZE
    FAILED_BREAKAWAY = kernel.EVENT_FAILED_BREAKAWAY


@dataclass
class HybridState:
    """A point of the hybrid flow: kernel state vector ``y``, mode and time ``tau``."""

    y: FloatArray
    mode: Mode
    time: float = 0.0

    def copy(self) -> HybridState:
        """An independent copy."""
        return HybridState(self.y.copy(), self.mode, self.time)


@dataclass(frozen=True)
class OperatingPoint:
    """Commands in nondimensional units: drive torque ``ups`` and weight on bit ``eps``."""

    ups: float
    eps: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "ups", check_finite("ups", self.ups))
        object.__setattr__(self, "eps", check_non_negative("eps", self.eps))


@dataclass(frozen=True)
class SpeedPoint:
    """Commands of a speed-driven string, nondimensional: the top drive's speed setpoint
    ``setpoint`` (>= 0: the motor turns forwards only) and weight on bit ``eps``."""

    setpoint: float
    eps: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "setpoint", check_non_negative("setpoint", self.setpoint))
        object.__setattr__(self, "eps", check_non_negative("eps", self.eps))


Commands = OperatingPoint | SpeedPoint
"""The commands of either drive: torque and WOB, or speed setpoint and WOB."""


@dataclass(frozen=True)
class DrillString:
    """The lumped model of ``n`` pipes plus rotary table (or top drive), collar and bit,
    driven by a torque command or, with ``loop``, by a top drive's speed loop."""

    params: ModelParameters
    loop: SpeedLoop | None = None
    chain: Chain = field(init=False)
    layout: StateLayout = field(init=False, repr=False)  # where each part of a state lives
    kernel: kernel.KernelSystem = field(init=False, repr=False)  # what the kernels take
    kernel_loop: LoopGains | None = field(init=False, repr=False)  # and the speed loop

    def __post_init__(self) -> None:
        if self.loop is not None and not isinstance(self.loop, SpeedLoop):
            raise ParameterError(f"loop must be a SpeedLoop or None, got {self.loop!r}")
        chain = Chain.from_parameters(self.params)
        layout = state_layout(chain.n_disks, self.loop is not None)
        p = self.params
        compiled = kernel.KernelSystem(
            1.0 / chain.inertia, chain.link_damping, chain.link_stiffness, chain.ground_damping,
            float(p.mu_cb), float(p.mu_sb), float(p.friction_decay),
        )
        loop = self.loop
        gains = None
        if loop is not None:
            gains = LoopGains(
                loop.kp, loop.ki, loop.impedance_gain, 1.0 / loop.high_pass_time,
                1.0 / loop.low_pass_time, loop.max_torque,
            )
        object.__setattr__(self, "kernel_loop", gains)
        object.__setattr__(self, "chain", chain)
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "kernel", compiled)

    @property
    def drive_mode(self) -> DriveMode:
        """``"speed"`` with a speed loop, else ``"torque"``."""
        return "torque" if self.loop is None else "speed"

    def with_loop(self, loop: SpeedLoop | None) -> DrillString:
        """The same string with another speed loop (or none)."""
        return DrillString(self.params, loop)

    def switch_loop(self, y: FloatArray, loop: SpeedLoop) -> tuple[DrillString, FloatArray]:
        """The string under another speed loop, and the state ``y`` with the loop's integral
        set so that the motor torque goes on unchanged (bumpless transfer).

        The new demand equals the old motor torque (clipped to the new limit); without
        integral action (``Ki = 0``) the integral is kept and the torque may jump.
        """
        self._require_loop("switching the speed loop")
        new = self.with_loop(loop)
        y = y.copy()
        torque = min(self.motor_torque(y), loop.max_torque)
        if loop.ki > 0.0:
            assert new.kernel_loop is not None
            error, _, _ = kernel.motor_torque(y, new.kernel, new.kernel_loop)
            integral = self.layout.loop
            y[integral] = (torque - loop.kp * error) / loop.ki
        return new, y

    def check_commands(self, commands: Commands) -> None:
        """ParameterError unless ``commands`` are of this string's drive (torque or speed)."""
        wanted = OperatingPoint if self.loop is None else SpeedPoint
        if not isinstance(commands, wanted):
            raise ParameterError(
                f"a {self.drive_mode}-driven string takes {wanted.__name__} commands, "
                f"got {type(commands).__name__}"
            )

    # -- state layout ----------------------------------------------------------------
    @property
    def n_disks(self) -> int:
        """Number of disks ``N``."""
        return self.chain.n_disks

    @property
    def state_size(self) -> int:
        """Length of the kernel state vector."""
        return self.layout.size

    def twists(self, y: FloatArray) -> FloatArray:
        """Link twists ``theta_i - theta_{i+1}`` (view)."""
        return y[..., self.layout.twist_slice]

    def speeds(self, y: FloatArray) -> FloatArray:
        """Disk angular speeds, table to bit (view)."""
        return y[..., self.layout.speed_slice]

    def bit_speed(self, y: FloatArray) -> FloatArray | float:
        """Angular speed of the bit."""
        return y[..., self.layout.bit_speed]

    def bit_angle(self, y: FloatArray) -> FloatArray | float:
        """Absolute angle of the bit."""
        return y[..., self.layout.bit_angle]

    def angles(self, y: FloatArray) -> FloatArray:
        """Absolute disk angles, table to bit: the bit angle plus the twists below each disk."""
        twists = self.twists(y)
        below = np.cumsum(twists[..., ::-1], axis=-1)[..., ::-1]
        bit = np.asarray(self.bit_angle(y))[..., None]
        return np.concatenate([bit + below, bit], axis=-1)

    def reduced(self, y: FloatArray) -> FloatArray:
        """The reduced state (twists and speeds): the state the dynamics depend on (view)."""
        return y[..., self.layout.reduced_slice]

    def make_state(
        self,
        twists: FloatArray,
        speeds: FloatArray,
        bit_angle: float = 0.0,
        loop_states: FloatArray | None = None,
        setpoint: float = 0.0,
    ) -> FloatArray:
        """Kernel state vector from twists and speeds, with zero work integrals; a speed-driven
        string also takes its loop states (default zeros) and its ramped setpoint."""
        n = self.n_disks
        twists = np.asarray(twists, dtype=np.float64)
        speeds = np.asarray(speeds, dtype=np.float64)
        if twists.shape != (n - 1,) or speeds.shape != (n,):
            raise ValueError(f"expected {n - 1} twists and {n} speeds for {n} disks")
        if not (np.all(np.isfinite(twists)) and np.all(np.isfinite(speeds))):
            raise ValueError("twists and speeds must be finite")
        layout = self.layout
        y = np.zeros(layout.size)
        y[layout.twist_slice] = twists
        y[layout.speed_slice] = speeds
        y[layout.bit_angle] = bit_angle
        if layout.has_speed_loop:
            if loop_states is not None:
                y[layout.loop_slice] = loop_states
            y[layout.setpoint] = check_non_negative("setpoint", setpoint)
        elif loop_states is not None:
            raise ValueError("a torque-driven string has no speed-loop states")
        if not np.all(np.isfinite(y)):
            raise ValueError("the speed-loop states must be finite")
        return y

    def check_state(self, y: FloatArray, mode: Mode) -> None:
        """Raise ValueError unless ``y`` is a finite state of this string consistent with
        ``mode``: a stuck bit does not move, a slipping bit does not turn against its mode."""
        if y.shape != (self.state_size,):
            raise ValueError(f"state has shape {y.shape}, expected ({self.state_size},)")
        if not np.all(np.isfinite(y)):
            raise ValueError("the state must be finite (it holds NaN or infinity)")
        speed = float(self.bit_speed(y))
        if mode == Mode.STICK and speed != 0.0:
            raise ValueError(f"a stuck bit has zero speed, got bit speed {speed}")
        if mode != Mode.STICK and int(mode) * speed < 0.0:
            raise ValueError(f"the bit turns against its slip mode {mode.name}: speed {speed}")
        if self.layout.has_speed_loop and y[self.layout.setpoint] < 0.0:
            raise ValueError(f"the speed setpoint must be >= 0, got {y[self.layout.setpoint]}")

    def to_paper_state(self, y: FloatArray) -> FloatArray:
        """The state ``x = [w_0, d_0, w_1, d_1, ..., w_r, d_r, w_b]`` of Section 4.1."""
        if self.layout.has_speed_loop:
            raise ValueError("the paper's state is that of the torque-driven string")
        x = np.empty(self.layout.reduced_size)
        x[0::2] = self.speeds(y)
        x[1::2] = self.twists(y)
        return x

    # -- physics of a state ------------------------------------------------------------
    def reaction_torque(self, y: FloatArray) -> float:
        """Reaction torque on the bit ``tau_r`` of eq. (4) and (8)."""
        return float(kernel.reaction_torque(y, self.kernel))

    def reaction_gradient(self) -> FloatArray:
        """Gradient of the reaction torque ``tau_r`` (linear) in the reduced state."""
        return kernel.reaction_gradient(self.kernel, self.kernel_loop)

    def bit_torque(self, y: FloatArray, mode: Mode, eps: float) -> float:
        """Torque on bit: the friction torque in slip (eq. (4)), the reaction in stick (eq. (8))."""
        if mode == Mode.STICK:
            return self.reaction_torque(y)
        p = self.params
        speed = float(self.bit_speed(y))
        return int(mode) * float(
            kernel.friction_magnitude(abs(speed), eps, p.mu_cb, p.mu_sb, p.friction_decay)
        )

    def link_torques(self, y: FloatArray) -> FloatArray:
        """Torque transmitted by each link, ``k d + c (w_i - w_{i+1})``."""
        c = self.chain
        speeds = self.speeds(y)
        return c.link_stiffness * self.twists(y) + c.link_damping * (speeds[:-1] - speeds[1:])

    def stored_energy(self, y: FloatArray) -> float:
        """Kinetic plus elastic energy ``1/2 w^T J w + 1/2 sum k d^2``."""
        c = self.chain
        return 0.5 * float(
            np.dot(c.inertia, self.speeds(y) ** 2) + np.dot(c.link_stiffness, self.twists(y) ** 2)
        )

    def work_integrals(self, y: FloatArray) -> tuple[float, float, float]:
        """(drive work, viscous dissipation, friction work) accumulated since the state's start."""
        drive, viscous, friction = y[self.layout.work_slice]
        return float(drive), float(viscous), float(friction)

    def set_work_integrals(self, y: FloatArray, work: tuple[float, float, float]) -> None:
        """Overwrite the (drive, viscous, friction) work integrals of ``y`` in place."""
        y[self.layout.work_slice] = work

    def motor_torque(self, y: FloatArray) -> float:
        """The top drive's motor torque (speed loop only): the demand clipped to its limits."""
        self._require_loop("the motor torque")
        assert self.kernel_loop is not None
        return float(kernel.motor_torque(y, self.kernel, self.kernel_loop)[2])

    def motor_saturated(self, y: FloatArray) -> bool:
        """Whether the motor torque is at a limit (0 or the maximum) rather than the demand."""
        self._require_loop("the motor saturation")
        assert self.kernel_loop is not None
        _, demand, motor = kernel.motor_torque(y, self.kernel, self.kernel_loop)
        return bool(demand != motor)

    def setpoint(self, y: FloatArray) -> float:
        """The ramped speed setpoint in force (speed loop only)."""
        self._require_loop("the speed setpoint")
        return float(y[self.layout.setpoint])

    def drive_torque(self, y: FloatArray, commands: Commands) -> float:
        """The torque driving the top disk: ``ups``, or the motor torque of the speed loop."""
        self.check_commands(commands)
        if isinstance(commands, OperatingPoint):
            return commands.ups
        return self.motor_torque(y)

    def _require_loop(self, what: str) -> None:
        if self.loop is None:
            raise ParameterError(f"{what} exists only for a speed-driven string")

    def vector_field(
        self, y: FloatArray, mode: Mode, commands: Commands, ramp: float = 0.0
    ) -> FloatArray:
        """``dy/dtau`` of eq. (5) in slip or eq. (7) in stick; a speed-driven string takes its
        setpoint from the state, which changes at the rate ``ramp``."""
        self.check_commands(commands)
        drive = commands.ups if isinstance(commands, OperatingPoint) else ramp
        out = np.empty_like(y)
        kernel.vector_field(y, int(mode), drive, commands.eps, self.kernel, self.kernel_loop, out)
        return out

    # -- linearisations ----------------------------------------------------------------
    def slip_matrix(self, friction_slope: float, motor_saturated: bool = False) -> FloatArray:
        """Jacobian of the slip flow in the reduced state (twists, speeds, loop states).

        ``friction_slope = -dT_b/dw_b`` at the linearisation point (the ``q`` of the notes):
        it enters as negative damping on the bit. The torque-driven matrix depends on nothing
        else; a speed loop adds its rows, with the motor torque either following the demand
        or (``motor_saturated``) fixed at a limit.
        """
        c = self.chain
        layout = self.layout
        twists, speeds = layout.twist_slice, layout.speed_slice
        d = c.difference_matrix()
        inv_j = np.diag(self.kernel.inv_inertia)
        damping = c.damping_matrix().copy()
        damping[-1, -1] -= friction_slope  # the bit's own damping
        a = np.zeros((layout.reduced_size, layout.reduced_size))
        a[twists, speeds] = d
        a[speeds, twists] = -inv_j @ d.T @ np.diag(c.link_stiffness)
        a[speeds, speeds] = -inv_j @ damping
        if self.loop is not None:
            self._add_loop_rows(a, motor_saturated)
        return a

    def _add_loop_rows(self, a: FloatArray, motor_saturated: bool) -> None:
        """The speed loop's part of the slip Jacobian (see :func:`.kernel.motor_torque`)."""
        loop, layout = self.kernel_loop, self.layout
        assert loop is not None
        table = layout.speeds
        integral, slow, band = layout.loop, layout.loop + 1, layout.loop + 2
        pipe = np.zeros(layout.reduced_size)  # gradient of the top link's torque
        pipe[0] = self.chain.link_stiffness[0]
        pipe[table] = self.chain.link_damping[0]
        pipe[table + 1] = -self.chain.link_damping[0]
        error, demand = self._loop_gradients()
        if motor_saturated:
            a[integral] = error - demand / loop.kp  # back-calculation: e + (tau_m - demand)/Kp
        else:
            a[table] += demand * self.kernel.inv_inertia[0]
            a[integral] = error
        a[slow] = pipe * loop.high_pass_rate
        a[slow, slow] -= loop.high_pass_rate
        a[band] = pipe * loop.low_pass_rate
        a[band, slow] -= loop.low_pass_rate
        a[band, band] -= loop.low_pass_rate

    def _loop_gradients(self) -> tuple[FloatArray, FloatArray]:
        """Gradients in the reduced state of the speed error ``e`` and of the demanded torque
        ``Kp e + Ki int e`` (both also grow with the setpoint, at rates 1 and ``Kp``)."""
        self._require_loop("the speed loop's gradients")
        loop, layout = self.kernel_loop, self.layout
        assert loop is not None
        error = np.zeros(layout.reduced_size)
        error[layout.speeds] = -1.0
        error[layout.loop + 2] = -loop.impedance_gain
        demand = loop.kp * error
        demand[layout.loop] += loop.ki
        return error, demand

    def demand_gradient(self) -> FloatArray:
        """Gradient of the speed loop's demanded torque in the reduced state (its derivative
        in the setpoint is ``Kp``)."""
        return self._loop_gradients()[1]

    def setpoint_forcing(self) -> FloatArray:
        """``d(x')/d(setpoint)`` of the reduced flow while the motor follows the demand: the
        demand's ``Kp`` on the table and the error's 1 in the integral."""
        self._require_loop("the setpoint's forcing")
        assert self.kernel_loop is not None
        forcing = np.zeros(self.layout.reduced_size)
        forcing[self.layout.speeds] = self.kernel.inv_inertia[0] * self.kernel_loop.kp
        forcing[self.layout.loop] = 1.0
        return forcing

    @property
    def stable_step(self) -> float:
        """Longest integration step the explicit method takes on this string: unlimited
        (inf) when torque-driven; with a speed loop, ``1 / rho`` for the spectral radius
        ``rho`` of the unsaturated loop's slip Jacobian (its 1 ms low-pass is far faster than
        the string)."""
        if self.loop is None:
            return float("inf")
        radius = float(np.max(np.abs(np.linalg.eigvals(self.slip_matrix(0.0)))))
        return 1.0 / radius

    def stick_matrix(self) -> FloatArray:
        """Matrix of the linear stick flow (eq. (7)) in the stick state (twists, speeds
        without the bit's)."""
        keep = self.layout.stick_indices
        return self.slip_matrix(0.0)[np.ix_(keep, keep)]

    def friction_slope(self, speed: float, eps: float) -> float:
        """``q = -dT_b/dw = eps (mu_sb - mu_cb) a exp(-a |w|)`` for slip at ``speed``."""
        p = self.params
        return float(kernel.friction_slope(abs(speed), eps, p.mu_cb, p.mu_sb, p.friction_decay))
