"""Closed forms of the H, F1 and BEB curves of Fig. 8: ``ups`` over ``eps`` for one pipe count.

- **H** (Hopf) and **F1** (fold of the rotating equilibria). At a rotating equilibrium the
  slip Jacobian depends on the operating point only through the friction slope
  ``q = -dT_b/dw = eps (mu_sb - mu_cb) a exp(-a w)`` (eq. (4)); the fold is where
  ``q = zeta_rt + zeta_rb`` and the Hopf point where ``q = q_H(n)``
  (:func:`~drillstring_twin.model.hopf_friction_slope`). Solving ``q(w) = q`` for ``w`` and
  putting ``w`` into the constant-rotation equation of Section 4.1,
  ``(zeta_rt + zeta_rb) w + [mu_cb + (mu_sb - mu_cb) exp(-a w)] eps = ups``, gives
  ``ups = (zeta_rt + zeta_rb) w + mu_cb eps + q / a`` with
  ``w = ln(eps (mu_sb - mu_cb) a / q) / a``, defined for ``eps > q / ((mu_sb - mu_cb) a)``,
  where the curve starts on BEB.
- **BEB** (boundary-equilibrium bifurcation): ``ups = mu_sb eps`` (the sticking
  equilibrium ``x_bs`` exists for ``ups <= mu_sb eps``, eq. (8)).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import ModelParameters

FloatArray = NDArray[np.float64]

CLOSED_FORM_CURVES = ("H", "F1", "BEB")
DEFAULT_CLOSED_FORM_SAMPLES = 251  # eps samples of each closed-form curve in a file


def total_damping(params: ModelParameters) -> float:
    """``zeta_rt + zeta_rb``: the friction slope ``q`` of the fold F1."""
    return params.zeta_rt + params.zeta_rb


def rotation_branch_torque(params: ModelParameters, eps: ArrayLike, slope: float) -> FloatArray:
    """``ups`` at which the rotating equilibrium has friction slope ``q = slope`` (closed
    form in the module docstring); NaN where no equilibrium with ``w > 0`` has that slope."""
    e = np.asarray(eps, dtype=np.float64)
    a = params.friction_decay
    weakening = (params.mu_sb - params.mu_cb) * a
    out = np.full(e.shape, np.nan)
    if a <= 0.0 or weakening <= 0.0 or slope <= 0.0:
        return out
    exists = e * weakening > slope
    w = np.log(e[exists] * weakening / slope) / a
    out[exists] = total_damping(params) * w + params.mu_cb * e[exists] + slope / a
    return out


def stability_slope(params: ModelParameters, q_hopf: float) -> float:
    """Friction slope below which a rotating equilibrium is stable: ``min(q_H, q_F1)``
    (above ``q_F1`` a real eigenvalue is positive, above ``q_H`` a complex pair)."""
    return min(q_hopf, total_damping(params))


def beb_torque(params: ModelParameters, eps: ArrayLike) -> FloatArray:
    """The BEB line ``ups = mu_sb eps``."""
    return params.mu_sb * np.asarray(eps, dtype=np.float64)


def rotation_threshold(params: ModelParameters, q_hopf: float, eps: ArrayLike) -> FloatArray:
    """Torque above which a stable constant rotation exists at ``eps``: the rotating branch
    at the stability slope, or BEB where that branch does not exist."""
    lower = rotation_branch_torque(params, eps, stability_slope(params, q_hopf))
    return np.where(np.isnan(lower), beb_torque(params, eps), lower)


def closed_form_torque(
    params: ModelParameters, q_hopf: float, name: str, eps: ArrayLike
) -> FloatArray:
    """``ups`` of the closed-form curve ``name`` (one of :data:`CLOSED_FORM_CURVES`) at ``eps``."""
    if name == "H":
        return rotation_branch_torque(params, eps, q_hopf)
    if name == "F1":
        return rotation_branch_torque(params, eps, total_damping(params))
    if name == "BEB":
        return beb_torque(params, eps)
    raise ValueError(f"{name!r} is not a closed-form curve {CLOSED_FORM_CURVES}")


CLOSED_FORM_METHODS = {
    "F1": "closed form, friction slope q = zeta_rt + zeta_rb",
    "BEB": "ups = mu_sb eps",
}
"""The ``method`` text of F1 and BEB; H's names its slope (:func:`closed_form_method`)."""


def closed_form_method(name: str, q_hopf: float) -> str:
    """The ``method`` text recorded with a closed-form curve."""
    if name == "H":
        return f"closed form, friction slope q_H = {q_hopf:.12g}"
    return CLOSED_FORM_METHODS[name]
