"""Torsional natural frequencies and the characteristic impedance of the chain of eq. (3).

The frequencies are those of the undamped chain (``J theta'' + K theta = 0``) with the bit
free (friction is not part of the chain). The top is either **fixed**, the default, as for a
stiff speed loop that holds the top drive at its set speed (so oscillations reflect there:
the fixed-free string of ``f1 = c / (4 L)``), or **free**, as for a top drive without speed
control (its inertia then takes part; the rigid-body mode at 0 Hz is left out).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy.linalg import eigh

from .chain import Chain, FloatArray
from .parameters import ModelParameters, SIScale, check_positive

TopEnd = Literal["fixed", "free"]


def natural_frequencies(
    params: ModelParameters, scale: SIScale, top: TopEnd = "fixed"
) -> FloatArray:
    """Undamped torsional natural frequencies (Hz), ascending, from the generalized
    eigenproblem ``K v = omega^2 J v`` of the nondimensional chain, in SI by ``scale``."""
    chain = Chain.from_parameters(params)
    inertia = chain.inertia_matrix()
    stiffness = chain.stiffness_matrix()
    if top == "fixed":
        inertia, stiffness = inertia[1:, 1:], stiffness[1:, 1:]
    elif top != "free":
        raise ValueError(f"top must be 'fixed' or 'free', got {top!r}")
    squared = eigh(stiffness, inertia, eigvals_only=True)
    if top == "free":
        squared = squared[1:]  # the rigid-body mode
    omega = np.sqrt(np.clip(squared, 0.0, None))
    return np.asarray(omega / (2.0 * math.pi * scale.time_unit), dtype=np.float64)


def first_natural_frequency(
    params: ModelParameters, scale: SIScale, top: TopEnd = "fixed"
) -> float:
    """``f1`` (Hz): the lowest torsional natural frequency (see :func:`natural_frequencies`)."""
    return float(natural_frequencies(params, scale, top)[0])


def characteristic_impedance(params: ModelParameters, scale: SIScale) -> float:
    """Torsional impedance of a pipe element, ``zeta = sqrt(k J)`` (N m s/rad).

    With ``J = gamma_p J0`` and ``k = beta_p c_p^2 / J0`` it is ``c_p sqrt(gamma_p beta_p)``;
    for a steel tube it equals the continuous ``rho Ip c`` whatever the element length.
    """
    return scale.pipe_damping * math.sqrt(params.gamma_p * params.beta_p)


def fixed_free_frequency(length_m: float, wave_speed: float) -> float:
    """First natural frequency ``c / (4 L)`` (Hz) of a uniform shaft fixed at one end."""
    return check_positive("wave_speed", wave_speed) / (4.0 * check_positive("length_m", length_m))
