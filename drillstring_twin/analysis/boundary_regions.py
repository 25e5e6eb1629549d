"""The region rules of Fig. 8: which attractors coexist at ``(eps, ups)``, and the region's name.

Attractors at ``(eps, ups)`` with ``ups >= 0`` (forward drilling):

- ``bit_sticking`` while ``ups <= mu_sb eps`` (BEB);
- ``constant_rotation`` while ``ups`` is above the lower end of the stable rotating branch:
  the H curve (the F1 curve instead when ``q_H >= zeta_rt + zeta_rb``), or BEB where that
  curve does not exist (``eps`` so small that every rotating equilibrium is stable);
- ``stick_slip`` while ``ups`` lies strictly between F2 and GR-SL.

The set names the region (:data:`REGION_NAMES`): ``monostable_rotation``,
``bistable_rotation_sticking``, ``tristable``, ``bistable_stick_slip_sticking``,
``monostable_sticking``, and, where the curves allow them, ``bistable_rotation_stick_slip``
and ``monostable_stick_slip``. :func:`attractor_masks` is the one implementation of these
rules, vectorised, used for a single point and for a whole grid alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import ModelParameters, Regime
from .boundary_closed_form import beb_torque, rotation_threshold

BoolArray = NDArray[np.bool_]

ROTATION = Regime.CONSTANT_ROTATION
STICK_SLIP = Regime.STICK_SLIP
STICKING = Regime.BIT_STICKING
ATTRACTORS = (ROTATION, STICK_SLIP, STICKING)

REGION_NAMES: dict[frozenset[Regime], str] = {
    frozenset({ROTATION}): "monostable_rotation",
    frozenset({ROTATION, STICKING}): "bistable_rotation_sticking",
    frozenset({ROTATION, STICK_SLIP, STICKING}): "tristable",
    frozenset({STICK_SLIP, STICKING}): "bistable_stick_slip_sticking",
    frozenset({STICKING}): "monostable_sticking",
    frozenset({ROTATION, STICK_SLIP}): "bistable_rotation_stick_slip",
    frozenset({STICK_SLIP}): "monostable_stick_slip",
    frozenset(): "no_attractor",
}

REGION_RULES = {
    STICKING.value: "ups <= BEB(eps) = mu_sb eps",
    ROTATION.value: "ups > H(eps) (F1(eps) if q_H >= q_F1); ups > BEB(eps) where that "
    "curve does not exist",
    STICK_SLIP.value: "min(F2, GR-SL)(eps) < ups < max(F2, GR-SL)(eps), linear between samples",
    "regions": "the set of attractors names the region: {rotation} monostable_rotation, "
    "{rotation, sticking} bistable_rotation_sticking, {all three} tristable, "
    "{stick_slip, sticking} bistable_stick_slip_sticking, {sticking} monostable_sticking, "
    "{rotation, stick_slip} bistable_rotation_stick_slip, {stick_slip} monostable_stick_slip",
}
"""The rules above as text, recorded in every boundary file."""


@dataclass(frozen=True)
class StickSlipWindow:
    """Lower and upper ``ups`` of the stable stick-slip window per ``eps`` (NaN: none)."""

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @classmethod
    def at(cls, window: tuple[float, float] | None) -> StickSlipWindow:
        """The window at one ``eps``: ``(lower, upper)``, or None where there is none."""
        lower, upper = (np.nan, np.nan) if window is None else window
        return cls(np.array(lower, dtype=np.float64), np.array(upper, dtype=np.float64))


@dataclass(frozen=True)
class AttractorMasks:
    """Where each attractor exists, on the broadcast shape of ``eps`` and ``ups``."""

    rotation: BoolArray
    stick_slip: BoolArray
    sticking: BoolArray

    def at(self, index: tuple[int, ...] = ()) -> frozenset[Regime]:
        """The attractors present at one element (``()`` for masks of a single point)."""
        present = (
            (ROTATION, self.rotation), (STICK_SLIP, self.stick_slip), (STICKING, self.sticking)
        )
        return frozenset(label for label, mask in present if bool(mask[index]))


def attractor_masks(
    params: ModelParameters,
    q_hopf: float,
    eps: ArrayLike,
    ups: ArrayLike,
    window: StickSlipWindow,
) -> AttractorMasks:
    """The rules of the module docstring at ``(eps, ups)`` (numpy broadcasting: a point, or
    ``eps`` as a row and ``ups`` as a column for a grid); ``window`` broadcasts like ``eps``."""
    e = np.asarray(eps, dtype=np.float64)
    u = np.asarray(ups, dtype=np.float64)
    return AttractorMasks(
        rotation=np.asarray(u > rotation_threshold(params, q_hopf, e)),
        stick_slip=np.asarray((window.lower < u) & (u < window.upper)),
        sticking=np.asarray(u <= beb_torque(params, e)),
    )


def region_name(attractors: frozenset[Regime]) -> str:
    """The name of the region where exactly ``attractors`` coexist."""
    return REGION_NAMES[attractors]


def region_codes(masks: AttractorMasks, order: list[str]) -> NDArray[np.int64]:
    """Index into ``order`` (a list holding every region name) of the region at each element."""
    lookup = np.empty(8, dtype=np.int64)
    for attractors, name in REGION_NAMES.items():
        lookup[_bits(*(label in attractors for label in ATTRACTORS))] = order.index(name)
    bits = _bits(masks.rotation, masks.stick_slip, masks.sticking)
    return np.asarray(lookup[bits], dtype=np.int64)


def _bits(rotation: ArrayLike, stick_slip: ArrayLike, sticking: ArrayLike) -> NDArray[np.int64]:
    """A region's attractor set as a 3-bit code (rotation 1, stick-slip 2, sticking 4)."""
    return (
        np.asarray(rotation, dtype=np.int64)
        + 2 * np.asarray(stick_slip, dtype=np.int64)
        + 4 * np.asarray(sticking, dtype=np.int64)
    )
