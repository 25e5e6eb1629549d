"""Computing the closed loop's boundaries in the (setpoint, WOB) plane for a rig and a
controller: the closed forms H, ML and SAT, and the stick-slip window F2, GR-SL, TOP on a
setpoint grid from :func:`~.periodic.speed_limits.speed_stick_slip_windows`.

The maps shipped with the package (:data:`SHIPPED_SPEED_MAPS`) cover the rigs of
``config/rigs`` for each controller, one file per rig, pipe count and controller, named by
:func:`speed_boundary_name`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model import DrillString, ParameterError, Rig
from ..model.parameters import RAD_S_PER_RPM, check_positive
from ..model.top_drive import TopDrive
from .boundary_model import SAMPLE_NOT_COMPUTED
from .periodic.speed_limits import SpeedWindow, speed_stick_slip_windows
from .progress import ProgressCallback
from .provenance import Provenance
from .speed_boundary_model import SpeedBoundaries, SpeedWindowSamples


@dataclass(frozen=True)
class SpeedMapRange:
    """The part of the (setpoint, WOB) plane a map covers, in rpm and N, and the number of
    setpoint samples of the stick-slip window."""

    setpoint_rpm: tuple[float, float]
    wob_n: tuple[float, float]
    samples: int = 16

    def __post_init__(self) -> None:
        for name in ("setpoint_rpm", "wob_n"):
            low, high = (check_positive(name, v) for v in getattr(self, name))
            if not low < high:
                raise ParameterError(f"{name} must be (low, high) with low < high")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 2:
            raise ParameterError(f"samples must be an integer >= 2, got {self.samples!r}")

    def setpoints_rad_s(self) -> np.ndarray:
        """The setpoint samples in rad/s, equally spaced in rpm."""
        low, high = self.setpoint_rpm
        return np.linspace(low, high, self.samples) * RAD_S_PER_RPM


SHIPPED_SPEED_MAPS: dict[tuple[str, int], SpeedMapRange] = {
    ("paper", 1): SpeedMapRange((5.0, 60.0), (2e3, 60e3)),
    ("paper", 10): SpeedMapRange((5.0, 60.0), (2e3, 60e3)),
    ("land_3000m", 20): SpeedMapRange((10.0, 160.0), (5e3, 200e3)),
}
"""The shipped closed-loop maps: (rig name, pipe count) -> the plane they cover."""


def speed_boundary_name(rig_name: str, n_pipes: int, controller: str) -> str:
    """The file name of a closed-loop map: ``speed_<rig>_n<N>_<controller>.json``."""
    return f"speed_{rig_name}_n{n_pipes}_{controller}.json"


def speed_boundary_path(directory: Path, rig_name: str, n_pipes: int, controller: str) -> Path:
    """Where the map of a rig, pipe count and controller lives under ``directory``."""
    return directory / speed_boundary_name(rig_name, n_pipes, controller)


def _window_samples(
    setpoints: np.ndarray, windows: list[SpeedWindow], method: str
) -> SpeedWindowSamples:
    """The samples of the windows computed (the rest ``not_computed`` after Ctrl-C)."""
    rows = list(windows) + [None] * (setpoints.size - len(windows))

    def value(row: SpeedWindow | None, name: str) -> float:
        found = None if row is None else getattr(row, name)
        return math.nan if found is None else float(found)

    return SpeedWindowSamples(
        setpoints.copy(),
        np.array([value(r, "f2") for r in rows]),
        np.array([value(r, "grsl") for r in rows]),
        np.array([value(r, "top") for r in rows]),
        tuple(SAMPLE_NOT_COMPUTED if r is None else r.status for r in rows),
        tuple("" if r is None else r.message for r in rows),
        method,
    )


def compute_speed_boundaries(
    rig: Rig,
    top_drive: TopDrive,
    plane: SpeedMapRange,
    *,
    with_stick_slip: bool = True,
    progress: ProgressCallback | None = None,
    command: str = "",
) -> SpeedBoundaries:
    """The closed-loop map of ``rig`` under ``top_drive`` over ``plane`` (``progress``
    counts the setpoints whose stick-slip window is done).

    Ctrl-C stops the stick-slip windows and keeps those computed: the others get status
    ``not_computed`` and the provenance says ``interrupted``.
    """
    scale = rig.si_scale()
    params = rig.model_parameters()
    setpoint_rad_s = plane.setpoints_rad_s()
    setpoints = np.array([scale.speed_from_si(w) for w in setpoint_rad_s])
    eps_range = (scale.wob_from_si(plane.wob_n[0]), scale.wob_from_si(plane.wob_n[1]))
    started = time.perf_counter()
    where = f"this process; load average {os.getloadavg()[0]:.2f} at the start"
    samples = None
    interrupted = False
    if with_stick_slip:
        system = DrillString(params, top_drive.speed_loop(scale))
        windows = speed_stick_slip_windows(system, list(setpoints), eps_range, progress=progress)
        interrupted = len(windows) < setpoints.size
        samples = _window_samples(
            setpoints, windows,
            "analysis.periodic.speed_stick_slip_windows(system, setpoints, eps_range)",
        )
    timing = {"total_wall": time.perf_counter() - started}
    return SpeedBoundaries(
        rig.name, params, scale, top_drive, (float(setpoints[0]), float(setpoints[-1])),
        eps_range, samples, Provenance.now(command, timing, where, interrupted),
    )
