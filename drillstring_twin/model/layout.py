"""The named layout of the kernel state vector: where twists, speeds, bit angle and work live.

For ``N`` disks the state ``y`` of the torque-driven string (length ``2 N + 3``) is::

    y[0 : N-1]     twists   d_i = theta_i - theta_{i+1}   (table ... collar-bit)
    y[N-1 : 2N-1]  speeds   w_i = theta_i'                (table, pipes, collar, bit)
    y[2N-1]        bit angle theta_b
    y[2N]          work done by the drive torque on the table      (int tau w_0)
    y[2N+1]        energy dissipated by viscous damping            (int sum c dw^2)
    y[2N+2]        work done by the bit friction                   (int T_b w_b)

A string driven by a top drive's speed loop (:mod:`.top_drive`) has four states more
(length ``2 N + 7``): the loop's three after the bit speed, and its ramped setpoint after
the bit angle::

    y[2N-1]        integral of the speed error               (int e)
    y[2N]          slow low-pass of the top-link torque       (the high-pass's state)
    y[2N+1]        band-passed top-link torque BP(s) tau_pipe
    y[2N+2]        bit angle theta_b
    y[2N+3]        speed setpoint Omega_sp (ramped)
    y[2N+4 : ]     the three work integrals (the drive work is the motor's)

The first ``reduced_size`` entries are the **reduced state**, the states the dynamics
depend on at fixed commands (the bit angle and the work integrals only accumulate, the
setpoint is a command); the shooting problems and the variational equations work in it,
with the same offsets. The **stick state** is the reduced state without the bit speed (a
stuck bit does not move).

:class:`StateLayout` is a named tuple of plain ints, so the compiled kernels take it as one
argument and read its fields; every kernel and shooting problem follows its offsets.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._jit import jit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

N_WORK_INTEGRALS = 3
"""Drive work, viscous dissipation, friction work."""

N_LOOP_STATES = 3
"""Speed-loop states: error integral, high-pass state, band-passed top-link torque."""


class StateLayout(NamedTuple):
    """Offsets into the kernel state vector (plain ints: usable inside numba kernels).

    Twists start at offset 0; the speeds run from ``speeds`` (the table) to ``bit_speed``.
    The properties (slices, index arrays) are for Python code only.
    """

    n_disks: int
    speeds: int  # offset of the first speed (the rotary table); also the number of twists
    bit_speed: int  # index of the bit speed
    loop: int  # offset of the speed-loop states (-1: torque-driven, no loop)
    reduced_size: int  # length of the reduced state (twists, speeds, loop states)
    bit_angle: int  # index of the bit angle
    setpoint: int  # index of the ramped speed setpoint (-1: torque-driven)
    work: int  # offset of the work integrals
    size: int  # length of the kernel state vector

    @property
    def twist_slice(self) -> slice:
        """The link twists, table-pipe 1 ... collar-bit."""
        return slice(0, self.speeds)

    @property
    def speed_slice(self) -> slice:
        """The disk speeds, table to bit."""
        return slice(self.speeds, self.bit_speed + 1)

    @property
    def has_speed_loop(self) -> bool:
        """Whether the state holds a top drive's speed loop."""
        return self.loop >= 0

    @property
    def loop_slice(self) -> slice:
        """The speed-loop states (empty when torque-driven)."""
        if self.loop < 0:
            return slice(0, 0)
        return slice(self.loop, self.loop + N_LOOP_STATES)

    @property
    def reduced_slice(self) -> slice:
        """The reduced state inside the kernel state."""
        return slice(0, self.reduced_size)

    @property
    def work_slice(self) -> slice:
        """The (drive, viscous, friction) work integrals."""
        return slice(self.work, self.work + N_WORK_INTEGRALS)

    @property
    def stick_size(self) -> int:
        """Length of the stick state (the reduced state without the bit speed)."""
        return self.reduced_size - 1

    @property
    def stick_indices(self) -> IntArray:
        """Indices of the stick state inside the reduced state."""
        return np.delete(np.arange(self.reduced_size), self.bit_speed)

    def stick_part(self, x: FloatArray) -> FloatArray:
        """The stick state of the reduced state ``x`` (last axis): ``x`` without the bit speed."""
        return np.delete(x, self.bit_speed, axis=-1)

    def with_bit_speed(self, z: FloatArray, bit_speed: float = 0.0) -> FloatArray:
        """The reduced state of the stick state ``z`` with the bit speed put back."""
        return np.insert(z, self.bit_speed, bit_speed)

    def kernel_state(self, x: FloatArray, setpoint: float = 0.0) -> FloatArray:
        """A kernel state from the reduced state ``x``, with zero bit angle and work (and the
        speed setpoint ``setpoint`` when the string has a speed loop)."""
        y = np.zeros(self.size)
        y[: self.reduced_size] = x
        if self.setpoint >= 0:
            y[self.setpoint] = setpoint
        return y


@jit
def state_layout(n_disks: int, speed_loop: bool = False) -> StateLayout:
    """The layout of the kernel state of a string of ``n_disks`` disks, driven by torque or
    (``speed_loop``) by a top drive's speed loop."""
    bit_speed = 2 * n_disks - 2
    n_loop = N_LOOP_STATES if speed_loop else 0
    reduced = bit_speed + 1 + n_loop
    after_angle = reduced + 1 + (1 if speed_loop else 0)
    return StateLayout(
        n_disks=n_disks,
        speeds=n_disks - 1,
        bit_speed=bit_speed,
        loop=bit_speed + 1 if speed_loop else -1,
        reduced_size=reduced,
        bit_angle=reduced,
        setpoint=reduced + 1 if speed_loop else -1,
        work=after_angle,
        size=after_angle + N_WORK_INTEGRALS,
    )
