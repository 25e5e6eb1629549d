"""The hybrid drill-string system of eq. (3)-(8): modes, states, linearisations.

:class:`DrillString` binds the model parameters to the compiled kernel of
:mod:`drillstring_twin.model.kernel` (as one :class:`~.kernel.KernelSystem`) and to the
state layout of :mod:`drillstring_twin.model.layout`, and offers the quantities a user asks
of a state: absolute angles, the torque on bit, stored energy and the work integrals.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from . import kernel
from .chain import Chain
from .layout import StateLayout, state_layout
from .parameters import ModelParameters, check_finite, check_non_negative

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
class DrillString:
    """The lumped model of ``n`` pipes plus rotary table, collar and bit."""

    params: ModelParameters
    chain: Chain = field(init=False)
    layout: StateLayout = field(init=False, repr=False)  # where each part of a state lives
    kernel: kernel.KernelSystem = field(init=False, repr=False)  # what the kernels take

    def __post_init__(self) -> None:
        chain = Chain.from_parameters(self.params)
        layout = state_layout(chain.n_disks)
        p = self.params
        compiled = kernel.KernelSystem(
            1.0 / chain.inertia, chain.link_damping, chain.link_stiffness, chain.ground_damping,
            float(p.mu_cb), float(p.mu_sb), float(p.friction_decay),
        )
        object.__setattr__(self, "chain", chain)
        object.__setattr__(self, "layout", layout)
        object.__setattr__(self, "kernel", compiled)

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
        self, twists: FloatArray, speeds: FloatArray, bit_angle: float = 0.0
    ) -> FloatArray:
        """Kernel state vector from twists and speeds, with zero work integrals."""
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

    def to_paper_state(self, y: FloatArray) -> FloatArray:
        """The state ``x = [w_0, d_0, w_1, d_1, ..., w_r, d_r, w_b]`` of Section 4.1."""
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
        return kernel.reaction_gradient(self.kernel)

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

    def vector_field(self, y: FloatArray, mode: Mode, point: OperatingPoint) -> FloatArray:
        """``dy/dtau`` of eq. (5) in slip or eq. (7) in stick."""
        out = np.empty_like(y)
        kernel.vector_field(y, int(mode), point.ups, point.eps, self.kernel, out)
        return out

    # -- linearisations ----------------------------------------------------------------
    def slip_matrix(self, friction_slope: float) -> FloatArray:
        """Jacobian of the slip flow in the reduced state (twists, speeds).

        ``friction_slope = -dT_b/dw_b`` at the linearisation point (the ``q`` of the notes):
        it enters as negative damping on the bit. The matrix depends on nothing else.
        """
        c = self.chain
        twists, speeds = self.layout.twist_slice, self.layout.speed_slice
        d = c.difference_matrix()
        inv_j = np.diag(self.kernel.inv_inertia)
        damping = c.damping_matrix().copy()
        damping[-1, -1] -= friction_slope  # the bit's own damping
        a = np.zeros((self.layout.reduced_size, self.layout.reduced_size))
        a[twists, speeds] = d
        a[speeds, twists] = -inv_j @ d.T @ np.diag(c.link_stiffness)
        a[speeds, speeds] = -inv_j @ damping
        return a

    def stick_matrix(self) -> FloatArray:
        """Matrix of the linear stick flow (eq. (7)) in the stick state (twists, speeds
        without the bit's)."""
        keep = self.layout.stick_indices
        return self.slip_matrix(0.0)[np.ix_(keep, keep)]

    def friction_slope(self, speed: float, eps: float) -> float:
        """``q = -dT_b/dw = eps (mu_sb - mu_cb) a exp(-a |w|)`` for slip at ``speed``."""
        p = self.params
        return float(
            kernel.friction_slope(abs(speed), eps, p.mu_cb, p.mu_sb, p.friction_decay)
        )
