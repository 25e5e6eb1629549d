"""Assembly of the torsional chain: table, pipes, collar, bit (the matrices of eq. (3)).

The string is a chain of disks joined by links, each link carrying a damping and a
stiffness (openTorsion-style element assembly). The friction at the bit is not part of
the chain; see :mod:`drillstring_twin.model.hybrid`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .parameters import ModelParameters

FloatArray = NDArray[np.float64]


def disk_names(n_pipes: int) -> list[str]:
    """Names top to bottom: ``rotary_table``, ``pipe_1`` ... ``pipe_n``, ``collar``, ``bit``."""
    return ["rotary_table", *(f"pipe_{i}" for i in range(1, n_pipes + 1)), "collar", "bit"]


@dataclass(frozen=True)
class Chain:
    """Disk inertias, link damping/stiffness and damping to ground, top (table) to bottom (bit).

    Link ``i`` joins disk ``i`` and disk ``i + 1``; its twist is ``theta_i - theta_{i+1}``.
    """

    inertia: FloatArray  # (N,)
    link_damping: FloatArray  # (N - 1,)
    link_stiffness: FloatArray  # (N - 1,)
    ground_damping: FloatArray  # (N,)
    names: tuple[str, ...]

    @classmethod
    def from_parameters(cls, params: ModelParameters) -> Chain:
        """Build the chain of Fig. 2(b): table, ``n`` pipes, collar and bit."""
        n = params.n_pipes
        inertia = np.array([1.0, *([params.gamma_p] * n), params.gamma_r, params.gamma_b])
        link_damping = np.array([*([1.0] * n), params.zeta_r, params.zeta_b])
        link_stiffness = np.array([*([params.beta_p] * n), params.beta_r, params.beta_b])
        ground_damping = np.zeros(n + 3)
        ground_damping[0] = params.zeta_rt
        ground_damping[-1] = params.zeta_rb
        return cls(inertia, link_damping, link_stiffness, ground_damping, tuple(disk_names(n)))

    @property
    def n_disks(self) -> int:
        """Number of disks ``N = n + 3``."""
        return int(self.inertia.size)

    def difference_matrix(self) -> FloatArray:
        """``D`` with ``(D theta)_i = theta_i - theta_{i+1}``, shape ``(N - 1, N)``."""
        n = self.n_disks
        d = np.zeros((n - 1, n))
        idx = np.arange(n - 1)
        d[idx, idx] = 1.0
        d[idx, idx + 1] = -1.0
        return d

    def inertia_matrix(self) -> FloatArray:
        """``J`` of eq. (3)."""
        return np.diag(self.inertia)

    def damping_matrix(self) -> FloatArray:
        """``C`` of eq. (3): ``D^T diag(c) D + diag(ground)``."""
        d = self.difference_matrix()
        return d.T @ np.diag(self.link_damping) @ d + np.diag(self.ground_damping)

    def stiffness_matrix(self) -> FloatArray:
        """``K`` of eq. (3): ``D^T diag(k) D``."""
        d = self.difference_matrix()
        return d.T @ np.diag(self.link_stiffness) @ d
