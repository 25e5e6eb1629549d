"""The model state of a running string from what it publishes: disk angles and speeds.

``joint_states`` carries each disk's absolute angle and speed, table to bit
(:mod:`drillstring_twin.nodes.simulator_messages`). The twists are the angle differences
``theta_i - theta_{i+1}`` (:mod:`.layout`), the bit angle is the last angle, and the bit's
mode follows from its speed: a stuck bit publishes exactly 0 (the stick flow, eq. (7),
holds it there), a slipping one its signed speed.

A speed loop's three states are not published. They are estimated so that the motor
torque (the ``rotary_table`` effort) is reproduced: the band-passed torque at 0, the
high-pass's slow state at the top link's torque (the filters at rest), and the integral
from ``tau_m = Kp e + Ki int e`` (:func:`.kernel.motor_torque`); with the motor at a limit
(0 or its maximum) the demand is not observed, and the integral is the anti-windup's rest
``tau_m / Ki``. Without integral action (``Ki = 0``) the torque follows from the state and
is not used. Their transients are lost; a prediction from the estimate is exact only
once the loop has settled.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import kernel
from .hybrid import DrillString, HybridState, Mode
from .parameters import ParameterError


def _finite_vector(name: str, values: ArrayLike, size: int) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (size,):
        raise ParameterError(f"{name}: expected {size} values, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{name} must be finite (they hold NaN or infinity)")
    return array


def measured_state(
    system: DrillString,
    angles: ArrayLike,
    speeds: ArrayLike,
    motor_torque: float | None = None,
    setpoint: float | None = None,
) -> HybridState:
    """The state of ``system`` with these absolute ``angles`` and ``speeds`` (table to bit,
    nondimensional); a speed-driven string also takes its ``motor_torque`` and ``setpoint``
    (see the module docstring). ParameterError for values that are no state of it."""
    n = system.n_disks
    theta = _finite_vector("angles", angles, n)
    w = _finite_vector("speeds", speeds, n)
    mode = Mode.STICK
    if w[-1] != 0.0:
        mode = Mode.SLIP_FORWARD if w[-1] > 0.0 else Mode.SLIP_BACKWARD
    if system.loop is None:
        if motor_torque is not None or setpoint is not None:
            raise ParameterError("a torque-driven string has no motor torque or setpoint state")
        return HybridState(system.make_state(theta[:-1] - theta[1:], w, theta[-1]), mode)
    if motor_torque is None or setpoint is None:
        raise ParameterError("a speed-driven string needs its motor torque and setpoint")
    loop, layout = system.kernel_loop, system.layout
    assert loop is not None
    for name, value, high in (("motor torque", motor_torque, loop.max_torque),
                              ("setpoint", setpoint, math.inf)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"the {name} must be a number, got {value!r}")
        if not (math.isfinite(value) and 0.0 <= value <= high):
            raise ParameterError(
                f"the {name} {value!r} is outside [0, {high:g}] (or not finite)"
            )
    y = system.make_state(theta[:-1] - theta[1:], w, theta[-1], setpoint=setpoint)
    y[layout.loop + 1] = kernel.top_link_torque(y, system.kernel)
    if loop.ki > 0.0:
        error, _, _ = kernel.motor_torque(y, system.kernel, loop)
        saturated = motor_torque <= 0.0 or motor_torque >= loop.max_torque
        # at a limit the demand is not observed: take the anti-windup's rest, where the
        # back-calculation holds the demand at the limit plus Kp e (int e = tau_m / Ki)
        y[layout.loop] = (motor_torque - (0.0 if saturated else loop.kp * error)) / loop.ki
    return HybridState(y, mode)
