"""Basins of attraction on a 2D slice of initial conditions (Fig. 5 of the paper).

The slice (the paper does not state its axes; this one contains both equilibria):

- x axis, initial **rigid-rotation speed** ``w0``: every disk starts turning at ``w0``;
- y axis, initial **twist scale** ``s``: every link starts with twist ``s ups / k_link``,
  so ``s = 1`` is the twist of the sticking equilibrium ``x_bs`` and ``s = 0`` an untwisted
  string.

The sticking equilibrium is the point ``(0, 1)`` and the constant-rotation equilibrium
``x_c`` (twists ``(ups - zeta_rt w_c) / k``) the point ``(w_c, 1 - zeta_rt w_c / ups)``. The
bit starts in forward slip when ``w0 > 0`` and stuck when ``w0 = 0``.

Each initial condition is integrated with :func:`~drillstring_twin.model.advance_batch`
(numba, parallel over trajectories) for a transient, then for two further windows whose
event counts (by kind, per trajectory) classify it:

- ``stick_slip``: both windows hold a stop and a break-away;
- ``bit_sticking``: no event in the last window and the bit stuck at its end;
- ``constant_rotation``: no event in the last window and the state within
  ``rotation_tolerance`` (relative) of the stable rotating equilibrium;
- ``unresolved``: anything else (still settling, torsional oscillation without sticking,
  Zeno chatter).

Default durations scale with the slowest oscillation period of the stuck string
(``T_slow``, about 3.0 for n = 1 and 14.8 for n = 10): transient ``20 T_slow``, windows
``3 T_slow`` each. Cells still unresolved are integrated for another transient, up to
``extensions`` times (escapes from an equilibrium just past its Hopf point are slow).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..model import (
    DrillString,
    EventKind,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    advance_batch,
    rotating_state,
    stable_rotation,
    sticking_state,
)
from ..model.equilibria import sticking_exists
from ..model.parameters import check_finite, check_positive
from ..output import save_figure
from .boundaries import ROTATION, STICK_SLIP, STICKING
from .parallel import Executor, run_tasks
from .progress import ProgressCallback

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

UNRESOLVED = "unresolved"
BASIN_LABELS = (ROTATION, STICK_SLIP, STICKING, UNRESOLVED)
"""Cell labels; a cell's code is its index here, ``NOT_COMPUTED`` if it was not reached."""
NOT_COMPUTED = -1
ZENO = -2  # internal: an event limit was hit (Zeno chatter); reported as unresolved

DEFAULT_MAX_STEP = 5e-3
DEFAULT_CHUNK = 256

_KERNEL_LOCK = threading.Lock()
"""Serialises numba-parallel batches within one process (threads of a Dask worker)."""


def slowest_stick_period(system: DrillString) -> float:
    """``T_slow``: the longest oscillation period of the stuck string (eq. (7))."""
    eigenvalues = np.linalg.eigvals(system.stick_matrix())
    frequencies = np.abs(eigenvalues.imag)
    return float(2.0 * math.pi / np.min(frequencies[frequencies > 1e-9]))


@dataclass(frozen=True)
class BasinSettings:
    """Durations (nondimensional time; None: the defaults of the module docstring), step
    and tolerances of the classification."""

    transient: float | None = None
    window: float | None = None
    max_step: float = DEFAULT_MAX_STEP
    rotation_tolerance: float = 1e-3
    chunk_size: int = DEFAULT_CHUNK
    extensions: int = 4

    def __post_init__(self) -> None:
        for name in ("transient", "window"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_positive("max_step", self.max_step)
        check_positive("rotation_tolerance", self.rotation_tolerance)
        for name, least in (("chunk_size", 1), ("extensions", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"{name} must be an integer >= {least}, got {value!r}")

    def durations(self, system: DrillString) -> tuple[float, float]:
        """``(transient, window)`` for this string."""
        period = slowest_stick_period(system)
        transient = self.transient if self.transient is not None else 20.0 * period
        window = self.window if self.window is not None else 3.0 * period
        return transient, window


@dataclass(frozen=True)
class BasinSlice:
    """A grid over the slice of the module docstring: ``shape = (n_speeds, n_twists)``."""

    speed_range: tuple[float, float]
    twist_range: tuple[float, float]
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        for name in ("speed_range", "twist_range"):
            lo, hi = (check_finite(name, v) for v in getattr(self, name))
            if not lo < hi:
                raise ParameterError(f"{name} must be increasing, got {getattr(self, name)}")
            object.__setattr__(self, name, (lo, hi))
        if self.speed_range[0] < 0.0:
            raise ParameterError(f"initial speeds must be >= 0, got {self.speed_range}")
        if len(self.shape) != 2 or any(
            isinstance(k, bool) or not isinstance(k, int) or k < 2 for k in self.shape
        ):
            raise ParameterError(f"shape must be two integers >= 2, got {self.shape}")

    @property
    def speeds(self) -> FloatArray:
        """Initial rigid-rotation speeds (x axis)."""
        return np.linspace(*self.speed_range, self.shape[0])

    @property
    def twist_scales(self) -> FloatArray:
        """Initial twist scales (y axis)."""
        return np.linspace(*self.twist_range, self.shape[1])

    def initial_states(
        self, system: DrillString, point: OperatingPoint
    ) -> tuple[FloatArray, IntArray]:
        """Kernel states and modes of every cell, row-major over (twist scale, speed)."""
        speed, scale = np.meshgrid(self.speeds, self.twist_scales)
        return slice_states(system, point, speed.ravel(), scale.ravel())


def slice_states(
    system: DrillString, point: OperatingPoint, speeds: FloatArray, twist_scales: FloatArray
) -> tuple[FloatArray, IntArray]:
    """States at slice coordinates ``(w0, s)`` (module docstring) and their modes."""
    layout = system.layout
    states = np.zeros((speeds.size, layout.size))
    sticking_twists = point.ups / system.chain.link_stiffness
    states[:, layout.twist_slice] = twist_scales[:, None] * sticking_twists
    states[:, layout.speed_slice] = speeds[:, None]
    modes = np.where(speeds > 0.0, int(Mode.SLIP_FORWARD), int(Mode.STICK)).astype(np.int64)
    return states, modes


def slice_coordinates(system: DrillString, state: HybridState, ups: float) -> tuple[float, float]:
    """``(w0, s)`` of a state of rigid rotation with twists proportional to ``ups / k``."""
    twist = float(system.twists(state.y)[0])
    return float(system.speeds(state.y)[0]), twist * float(system.chain.link_stiffness[0]) / ups


# ---------------------------------------------------------------------------------------
# Classification
# ---------------------------------------------------------------------------------------
def count_events(events: IntArray, *kinds: EventKind) -> IntArray:
    """Per trajectory, the events of ``kinds`` in a batch's ``event_counts``."""
    return np.asarray(np.sum(events[:, [int(k) for k in kinds]], axis=1), dtype=np.int64)


def _classify_windows(
    system: DrillString,
    point: OperatingPoint,
    states: FloatArray,
    modes: IntArray,
    settings: BasinSettings,
    duration: float,
) -> tuple[IntArray, FloatArray, IntArray]:
    """Advance by ``duration`` then two windows; classify from the windows' events."""
    _, window = settings.durations(system)
    with _KERNEL_LOCK:
        settled = advance_batch(system, states, modes, point, duration, settings.max_step)
        first = advance_batch(system, settled.y, settled.mode, point, window, settings.max_step)
        last = advance_batch(system, first.y, first.mode, point, window, settings.max_step)
    cycling = [
        (count_events(r.event_counts, EventKind.STOP) > 0)
        & (count_events(
            r.event_counts, EventKind.BREAKAWAY_FORWARD, EventKind.BREAKAWAY_BACKWARD
        ) > 0)
        for r in (first, last)
    ]
    quiet = last.event_counts.sum(axis=1) == 0
    codes = np.full(states.shape[0], BASIN_LABELS.index(UNRESOLVED), dtype=np.int64)
    codes[cycling[0] & cycling[1]] = BASIN_LABELS.index(STICK_SLIP)
    codes[quiet & (last.mode == int(Mode.STICK))] = BASIN_LABELS.index(STICKING)
    rotation = stable_rotation(system, point)
    if rotation is not None:
        target = system.reduced(rotation.state.y)
        distance = np.max(np.abs(system.reduced(last.y) - target), axis=1)
        near = distance <= settings.rotation_tolerance * max(1.0, float(np.max(np.abs(target))))
        codes[quiet & (last.mode == int(Mode.SLIP_FORWARD)) & near] = BASIN_LABELS.index(ROTATION)
    failed = (settled.status != 0) | (first.status != 0) | (last.status != 0)
    codes[failed] = ZENO
    return codes, last.y, last.mode


class Classification(NamedTuple):
    """Outcome of :func:`classify_batch`: codes index :data:`BASIN_LABELS`."""

    codes: IntArray
    states: FloatArray  # final kernel states
    modes: IntArray  # final modes
    integrated: float  # trajectory time units integrated, summed over the rows


def classify_batch(
    system: DrillString,
    point: OperatingPoint,
    states: FloatArray,
    modes: IntArray,
    settings: BasinSettings,
) -> Classification:
    """Integrate and classify every row (module docstring).

    Rows still unresolved after the transient are integrated for another transient, up to
    ``settings.extensions`` times (slow escapes, e.g. from the rotation just past Hopf).
    """
    transient, window = settings.durations(system)
    codes, final, final_modes = _classify_windows(
        system, point, states, modes, settings, transient
    )
    integrated = states.shape[0] * (transient + 2.0 * window)
    for _ in range(settings.extensions):
        again = np.nonzero(codes == BASIN_LABELS.index(UNRESOLVED))[0]
        if again.size == 0:
            break
        codes[again], final[again], final_modes[again] = _classify_windows(
            system, point, final[again], final_modes[again], settings, transient
        )
        integrated += again.size * (transient + 2.0 * window)
    codes[codes == ZENO] = BASIN_LABELS.index(UNRESOLVED)
    return Classification(codes, final, final_modes, integrated)


def reached_attractor(
    system: DrillString,
    point: OperatingPoint,
    state: HybridState,
    settings: BasinSettings | None = None,
) -> str:
    """Label of the attractor that the trajectory from ``state`` reaches."""
    outcome = classify_batch(
        system, point, state.y[None, :], np.array([int(state.mode)], dtype=np.int64),
        settings or BasinSettings(),
    )
    return BASIN_LABELS[int(outcome.codes[0])]


# ---------------------------------------------------------------------------------------
# Basins
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BasinTask:
    """One chunk of cells (a task for :func:`~.parallel.run_tasks`)."""

    params: ModelParameters
    point: OperatingPoint
    states: FloatArray
    modes: IntArray
    settings: BasinSettings


def basin_chunk(task: BasinTask) -> tuple[IntArray, float]:
    """Labels of one chunk of cells and the trajectory time integrated."""
    system = DrillString(task.params)
    outcome = classify_batch(system, task.point, task.states, task.modes, task.settings)
    return outcome.codes, outcome.integrated


@dataclass
class BasinResult:
    """Labels on the grid, ``labels[i_twist, i_speed]`` (codes of :data:`BASIN_LABELS`)."""

    params: ModelParameters
    point: OperatingPoint
    grid: BasinSlice
    settings: BasinSettings
    labels: IntArray
    seconds: float
    integrated: float
    executor: str
    interrupted: bool = False
    markers: dict[str, tuple[float, float]] = field(default_factory=dict)

    def fractions(self) -> dict[str, float]:
        """Fraction of the computed cells in each class."""
        computed = self.labels[self.labels != NOT_COMPUTED]
        total = max(1, computed.size)
        return {label: float(np.sum(computed == k)) / total for k, label in enumerate(BASIN_LABELS)}

    @property
    def computed_cells(self) -> int:
        """Number of cells classified (fewer than the grid after an interrupt)."""
        return int(np.sum(self.labels != NOT_COMPUTED))

    def throughput(self) -> float:
        """Trajectory time units integrated per wall-clock second."""
        return self.integrated / max(self.seconds, 1e-12)

    def to_document(self) -> dict[str, Any]:
        """JSON-ready summary (labels as lists of names per row of twist scale)."""
        transient, window = self.settings.durations(DrillString(self.params))
        names = [*BASIN_LABELS]
        return {
            "slice": {
                "x": "initial rigid-rotation speed w0 of every disk (nondimensional)",
                "y": "initial twist scale s: twist of each link = s ups / k_link",
                "speeds": self.grid.speeds.tolist(),
                "twist_scales": self.grid.twist_scales.tolist(),
            },
            "n_pipes": self.params.n_pipes,
            "eps": self.point.eps,
            "ups": self.point.ups,
            "transient": transient,
            "window": window,
            "max_step": self.settings.max_step,
            "labels": [
                [names[c] if c != NOT_COMPUTED else "not_computed" for c in row]
                for row in self.labels.tolist()
            ],
            "fractions": self.fractions(),
            "computed_cells": self.computed_cells,
            "seconds": self.seconds,
            "trajectory_units_per_second": self.throughput(),
            "executor": self.executor,
            "interrupted": self.interrupted,
            "equilibria_in_slice": {k: list(v) for k, v in self.markers.items()},
        }


def compute_basins(
    params: ModelParameters,
    point: OperatingPoint,
    grid: BasinSlice,
    settings: BasinSettings | None = None,
    executor: Executor | None = None,
    progress: ProgressCallback | None = None,
) -> BasinResult:
    """Classify every cell of ``grid`` at ``point``.

    Locally the chunks run one after the other in this process, each on every core
    (numba ``prange``); with ``Executor(scheduler=...)`` they run on the Dask cluster. A
    ``KeyboardInterrupt`` keeps the chunks already done (the rest stay ``NOT_COMPUTED``,
    ``interrupted`` is set).
    """
    rules = settings or BasinSettings()
    plan = executor or Executor(local="inline")
    system = DrillString(params)
    states, modes = grid.initial_states(system, point)
    size = rules.chunk_size
    tasks = [
        BasinTask(params, point, states[i : i + size], modes[i : i + size], rules)
        for i in range(0, states.shape[0], size)
    ]
    flat = np.full(states.shape[0], NOT_COMPUTED, dtype=np.int64)
    started = time.perf_counter()
    interrupted = False
    done = 0
    integrated = 0.0
    try:
        if progress is not None:
            progress(0, flat.size, f"{len(tasks)} chunks on {plan.describe()}")
        for index, (codes, units) in run_tasks(basin_chunk, tasks, plan):
            flat[index * size : index * size + codes.size] = codes
            done += codes.size
            integrated += units
            if progress is not None:
                progress(done, flat.size, f"chunk {index + 1} of {len(tasks)}")
    except KeyboardInterrupt:
        interrupted = True
    markers: dict[str, tuple[float, float]] = (
        {STICKING: (0.0, 1.0)} if sticking_exists(system, point) else {}
    )
    rotation = stable_rotation(system, point)
    if rotation is not None:
        markers[ROTATION] = slice_coordinates(system, rotation.state, point.ups)
    return BasinResult(
        params, point, grid, rules, flat.reshape(grid.shape[1], grid.shape[0]),
        time.perf_counter() - started, integrated, plan.describe(), interrupted, markers,
    )


def default_slice(system: DrillString, point: OperatingPoint, shape: tuple[int, int]) -> BasinSlice:
    """Speeds from 0 to twice the rotation speed (or the no-friction speed), twists 0 to 1.5."""
    rotation = stable_rotation(system, point)
    p = system.params
    reference = rotation.speed if rotation is not None else point.ups / (p.zeta_rt + p.zeta_rb)
    return BasinSlice((0.0, 2.0 * max(reference, 1.0)), (0.0, 1.5), shape)


# ---------------------------------------------------------------------------------------
# Initial conditions that reach each attractor
# ---------------------------------------------------------------------------------------
def propose_initial_conditions(
    system: DrillString,
    point: OperatingPoint,
    settings: BasinSettings | None = None,
    search_shape: tuple[int, int] = (8, 6),
) -> dict[str, HybridState]:
    """One initial condition per attractor found at ``point``.

    ``constant_rotation``: the stable rotating equilibrium with every speed 1 % higher;
    ``bit_sticking``: the sticking equilibrium with every twist 2 % lower; ``stick_slip``:
    a point on a stick-slip orbit, the end state of a trajectory from the slice grid
    ``search_shape`` (:func:`default_slice`) that the classification labels stick-slip.
    """
    rules = settings or BasinSettings()
    found: dict[str, HybridState] = {}
    rotation = stable_rotation(system, point)
    if rotation is not None:
        state = rotating_state(system, rotation.speed, point.ups)
        speeds = system.speeds(state.y)
        speeds *= 1.01
        found[ROTATION] = state
    if sticking_exists(system, point):
        state = sticking_state(system, point.ups)
        twists = system.twists(state.y)
        twists *= 0.98
        found[STICKING] = state
    states, modes = default_slice(system, point, search_shape).initial_states(system, point)
    outcome = classify_batch(system, point, states, modes, rules)
    cycling = np.nonzero(outcome.codes == BASIN_LABELS.index(STICK_SLIP))[0]
    if cycling.size:
        row = outcome.states[cycling[0]]
        y = system.make_state(system.twists(row).copy(), system.speeds(row).copy())
        found[STICK_SLIP] = HybridState(y, Mode(int(outcome.modes[cycling[0]])))
    return found


# ---------------------------------------------------------------------------------------
# Picture
# ---------------------------------------------------------------------------------------
BASIN_COLOURS = {
    ROTATION: "#1f5fbf",
    STICK_SLIP: "#d62728",
    STICKING: "#2ca02c",
    UNRESOLVED: "#9e9e9e",
}


def plot_basins(result: BasinResult, path: str | Path) -> Path:
    """Fig. 5-style picture of the basins, with the equilibria marked (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colours = ["#ffffff", *(BASIN_COLOURS[label] for label in BASIN_LABELS)]
    figure, axes = plt.subplots(figsize=(7.0, 5.2))
    speeds, scales = result.grid.speeds, result.grid.twist_scales
    half_x = 0.5 * (speeds[1] - speeds[0])
    half_y = 0.5 * (scales[1] - scales[0])
    axes.imshow(
        result.labels + 1, origin="lower", aspect="auto", interpolation="nearest",
        cmap=ListedColormap(colours), vmin=0, vmax=len(colours) - 1,
        extent=(speeds[0] - half_x, speeds[-1] + half_x, scales[0] - half_y, scales[-1] + half_y),
    )
    for label, (x, y) in result.markers.items():
        axes.plot(x, y, marker="*", markersize=14, color="white", markeredgecolor="black")
        axes.annotate(f"{label} equilibrium", (x, y), textcoords="offset points", xytext=(6, 6))
    fractions = result.fractions()
    axes.legend(
        handles=[
            Patch(color=BASIN_COLOURS[label], label=f"{label} {100 * fractions[label]:.1f} %")
            for label in BASIN_LABELS
        ],
        loc="upper right", fontsize=8,
    )
    axes.set_xlabel("initial rigid-rotation speed $w_0$ (nondimensional)")
    axes.set_ylabel(r"initial twist scale $s$ (twist $= s\,\upsilon / k$)")
    status = " (interrupted)" if result.interrupted else ""
    axes.set_title(
        f"Basins of attraction, n = {result.params.n_pipes}, eps = {result.point.eps:g}, "
        f"ups = {result.point.ups:g}{status}"
    )
    return save_figure(figure, path)
