"""One-parameter bifurcation diagrams of the drill string (Fig. 4, 6 and 7 of the paper).

For a path (``n`` pipes, ``vary`` eps or ups, the other command fixed, a range) the diagram
holds the constant-rotation and sticking equilibria with H, F1 and BEB
(:func:`..model.equilibrium_branch`), the torsional oscillations continued from H until
they graze (GR-SL), and the stick-slip cycles continued from the grazing orbit (or from a
simulated cycle) through their folds to where they end. Every point carries the eq. (9)
measure (mean bit speed) and its stability; the special points are H, F1, BEB, GR-SL, the
fold F2 ending the stable stick-slip cycles, other folds of cycles F, torus TR and period
doubling PD.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from ..model import DrillString, HybridState, ParameterError, equilibrium_branch
from ..output import save_figure
from .continuation import Branch, Progress
from .periodic import (
    CommandPath,
    OrbitError,
    OrbitOptions,
    OrbitPath,
    Seed,
    SpeedSweepParameter,
    StickSlipProblem,
    SweepParameter,
    doubled_seed,
    grazing_point,
    grazing_seed,
    simulation_seed,
    stable_fold,
    stick_slip_family,
    torsional_branch,
)
from .progress import ProgressCallback, Stages

FloatArray = NDArray[np.float64]

DIAGRAM_POINT_TYPES = ("H", "F1", "BEB", "ML", "F2", "F", "GR-SL", "TR", "PD")
"""ML (the motor limit, where the speed loop can no longer hold its setpoint) is found only
under a speed loop (:mod:`.speed_bifurcation`)."""

DIAGRAM_STAGES = 3
"""Stages of a diagram's progress: the equilibria, the torsional oscillations, the
stick-slip cycles."""


class PlotAxes(NamedTuple):
    """Labels and scale factors of a diagram's picture (values drawn times the factor)."""

    param_label: str
    measure_label: str
    title: str
    param_factor: float
    measure_factor: float
    peak: bool = False  # draw the peak bit speed instead of the eq. (9) measure


@dataclass(frozen=True)
class DiagramBranch:
    """A branch of the diagram: parameter values, eq. (9) measure and stability per point."""

    name: str  # rotation, sticking, torsional, stick_slip
    param: FloatArray
    measure: FloatArray
    stable: NDArray[np.bool_]
    message: str = ""
    peak: FloatArray | None = None  # peak bit speed per point, where computed
    stick_phases: int | None = None  # stick phases per period of a stick-slip branch


@dataclass(frozen=True)
class DiagramPoint:
    """A special point of the diagram on branch ``branch``."""

    type: str
    param: str
    value: float
    measure: float
    branch: str
    refined: bool = True
    peak: float | None = None  # peak bit speed, where computed


@dataclass
class BifurcationDiagram:
    """All branches and special points of one path of the torque-driven string
    (:class:`~.speed_bifurcation.SpeedBifurcationDiagram` for a speed-driven one)."""

    n_pipes: int
    vary: SweepParameter | SpeedSweepParameter
    fixed: float
    bounds: tuple[float, float]
    branches: list[DiagramBranch] = field(default_factory=list)
    points: list[DiagramPoint] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    interrupted: bool = False
    continuation_branches: dict[str, Branch] = field(default_factory=dict)

    @property
    def fixed_name(self) -> str:
        """The command held fixed."""
        return "ups" if self.vary == "eps" else "eps"

    def axes(self) -> PlotAxes:
        """How :func:`plot_diagram` draws the diagram (nondimensional)."""
        return PlotAxes(
            self.vary, "M_wb: mean bit speed, eq. (9)",
            f"n = {self.n_pipes}, {self.fixed_name} = {self.fixed:g}", 1.0, 1.0,
        )

    def point_values(self, kind: str) -> list[float]:
        """Parameter values of the special points of one type, ascending."""
        return sorted(p.value for p in self.points if p.type == kind)

    def to_json(self) -> dict[str, Any]:
        """The JSON document of the ``bifurcation`` command."""
        return {
            "n_pipes": self.n_pipes,
            "vary": self.vary,
            self.fixed_name: self.fixed,
            "range": list(self.bounds),
            "measure": "mean bit speed over a period, eq. (9) (nondimensional)",
            "branches": [
                {
                    "name": b.name,
                    "message": b.message,
                    **({} if b.stick_phases is None else {"stick_phases": b.stick_phases}),
                    "points": [
                        {"param": float(x), "measure": float(y), "stable": bool(s)}
                        for x, y, s in zip(b.param, b.measure, b.stable, strict=True)
                    ],
                }
                for b in self.branches
            ],
            "points": [
                {
                    "type": p.type, "param": p.param, "value": p.value, "measure": p.measure,
                    "branch": p.branch, "refined": p.refined,
                }
                for p in self.points
            ],
            "messages": self.messages,
            "interrupted": self.interrupted,
        }


def _periodic_branch(name: str, branch: Branch, stick_phases: int | None) -> DiagramBranch:
    return DiagramBranch(
        name,
        branch.params,
        branch.monitor("measure") if branch.points else np.zeros(0),
        np.array([bool(p.stable) for p in branch.points], dtype=bool),
        branch.message,
        stick_phases=stick_phases,
    )


def _periodic_points(name: str, branch: Branch) -> list[DiagramPoint]:
    """Special points of a periodic branch in the diagram's vocabulary (F2 named)."""
    f2 = stable_fold(branch)
    points = []
    for special in branch.special_points:
        label = special.type
        if label == "F" and special is f2:
            label = "F2"
        if label not in DIAGRAM_POINT_TYPES:
            continue  # segment-structure ends (GR, BA) are reported as branch messages
        points.append(
            DiagramPoint(
                label, special.param, special.value, float(special.monitors["measure"]), name,
                special.refined,
            )
        )
    return points


def check_bounds(bounds: Sequence[float]) -> tuple[float, float]:
    """The range of a diagram: two different finite numbers >= 0, ascending."""
    if len(bounds) != 2:
        raise ParameterError(f"the range must be two numbers, got {bounds}")
    low, high = sorted(float(b) for b in bounds)
    if not (math.isfinite(low) and math.isfinite(high)) or low == high or low < 0.0:
        raise ParameterError(f"the range must be two different finite numbers >= 0, got {bounds}")
    return low, high


def bifurcation_diagram(
    system: DrillString,
    vary: SweepParameter,
    fixed: float,
    bounds: Sequence[float],
    *,
    orbit_options: OrbitOptions | None = None,
    progress: ProgressCallback | None = None,
    period_doubling: bool = False,
) -> BifurcationDiagram:
    """The full one-parameter diagram of a path; Ctrl-C returns the part computed so far
    (``interrupted`` is then set). ``progress`` counts its :data:`DIAGRAM_STAGES`, with the
    continuation's steps as notes. With ``period_doubling`` the doubled branches from every
    PD point of the stick-slip families are followed too (:func:`doubled_branches`)."""
    path = CommandPath(vary, fixed)
    window = check_bounds(bounds)
    diagram = BifurcationDiagram(system.params.n_pipes, vary, path.fixed, window)
    try:
        stages = Stages(progress, DIAGRAM_STAGES)
        _equilibria(system, path, window, diagram)
        stages.finish("equilibria")
        marks = {p.type: p.value for p in diagram.points}
        low, high = window
        a, b = marks.get("BEB", low), marks.get("H", high)
        # a simulated cycle is looked for between BEB and H (the window where it usually lives)
        candidates = [float(np.clip(a + f * (b - a), low, high)) for f in (0.5, 0.3, 0.7)]
        periodic_branches(system, path, window, diagram, candidates, orbit_options, stages)
        if period_doubling and not diagram.interrupted:
            doubled_branches(system, path, window, diagram, orbit_options, stages.note)
        if not diagram.interrupted:
            stages.finish("stick-slip cycles", through=DIAGRAM_STAGES)
    except KeyboardInterrupt:
        diagram.interrupted = True
        diagram.messages.append("interrupted")
    diagram.points.sort(key=lambda p: p.value)
    return diagram


def _equilibria(
    system: DrillString, path: CommandPath, window: tuple[float, float], diagram: BifurcationDiagram
) -> None:
    equilibria = equilibrium_branch(system, path.vary, path.fixed, window, n_samples=600)
    rotation = equilibria.rotation
    diagram.branches.append(
        DiagramBranch("rotation", rotation[:, 0], rotation[:, 1], rotation[:, 2] > 0.5)
    )
    sticking = equilibria.sticking
    diagram.branches.append(
        DiagramBranch(
            "sticking", sticking[:, 0], np.zeros(sticking.shape[0]), sticking[:, 1] > 0.5
        )
    )
    for special in equilibria.special_points:
        branch = "sticking" if special.type == "BEB" else "rotation"
        diagram.points.append(
            DiagramPoint(special.type, special.param, special.value, special.speed, branch)
        )


def periodic_branches(
    system: DrillString,
    path: OrbitPath,
    window: tuple[float, float],
    diagram: BifurcationDiagram,
    candidates: Sequence[float],
    orbit_options: OrbitOptions | None,
    stages: Stages,
    also_simulate: bool = False,
    simulation_start: Callable[[float], HybridState] | None = None,
) -> None:
    """The torsional branch from H to GR-SL and the stick-slip branch from the grazing orbit,
    recorded into ``diagram``. Without a grazing orbit (or with ``also_simulate``) also both
    ways from a cycle simulated at the first of ``candidates`` that reaches one (from rest,
    then from ``simulation_start(value)`` if given), unless it lies on a known branch.
    ``stages`` gets the continuation's steps as notes and counts the torsional branch done."""
    seed: Seed | None = None
    try:
        torsional, problem = torsional_branch(
            system, path, window, orbit_options=orbit_options, progress=stages.note
        )
    except OrbitError as error:
        diagram.messages.append(f"torsional oscillations: {error}")
    else:
        record_periodic(diagram, "torsional", torsional)
        grazing = grazing_point(torsional)
        if grazing is not None:
            seed = grazing_seed(grazing, problem.layout)
    if diagram.interrupted:
        return
    stages.finish("torsional oscillations")
    if seed is None:
        diagram.messages.append("stick-slip: no grazing orbit; starting from a simulated cycle")
    else:
        _stick_slip(system, path, window, diagram, seed, orbit_options, stages.note)
        if diagram.interrupted or not also_simulate:
            return
    simulated = _simulated(system, path, candidates, simulation_start)
    if simulated is None:
        diagram.messages.append("stick-slip: no stick-slip cycle found by simulation")
    elif _on_known_branch(diagram, simulated):
        diagram.messages.append(
            f"stick-slip: the cycle simulated at {path.vary} = {simulated.p:.6g} lies on the "
            "branch from grazing"
        )
    else:
        for start in (simulated, Seed(simulated.u, simulated.p, -simulated.direction)):
            _stick_slip(system, path, window, diagram, start, orbit_options, stages.note)
            if diagram.interrupted:
                return


def _stick_slip(
    system: DrillString,
    path: OrbitPath,
    window: tuple[float, float],
    diagram: BifurcationDiagram,
    start: Seed,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> None:
    """One family of stick-slip cycles through its segment-sequence changes
    (:func:`~.periodic.stick_slip_family`), named ``stick_slip``, ``stick_slip_2``, ... in
    order; its later pieces are ``<name>/2``, ``<name>/3``, ... with their stick phases per
    period."""
    family = stick_slip_family(
        StickSlipProblem(system, path, orbit_options), start, window, progress=progress
    )
    count = sum(
        name.startswith("stick_slip") and "/" not in name
        for name in diagram.continuation_branches
    )
    name = "stick_slip" if count == 0 else f"stick_slip_{count + 1}"
    for index, piece in enumerate(family.pieces):
        piece_name = name if index == 0 else f"{name}/{index + 1}"
        if piece.start:
            diagram.messages.append(f"{piece_name}: starts where {piece.start}")
        record_periodic(diagram, piece_name, piece.branch, piece.problem.stick_phases)
    if family.message != family.pieces[-1].branch.message:
        diagram.messages.append(f"{name}: {family.message}")


DOUBLED_PIECES = 4
"""Pieces of a period-doubled family the diagram follows."""


def doubled_branches(
    system: DrillString,
    path: CommandPath,
    window: tuple[float, float],
    diagram: BifurcationDiagram,
    orbit_options: OrbitOptions | None,
    progress: Progress | None,
) -> None:
    """From every PD point of the stick-slip families in ``diagram``, the period-doubled
    family (:func:`~.periodic.doubled_seed`), up to :data:`DOUBLED_PIECES` pieces, named
    ``<piece>_pd1``, ``<piece>_pd2``, ... (its later pieces ``<name>/2``, ...)."""
    pieces = [
        b for b in diagram.branches
        if b.name.startswith("stick_slip") and "_pd" not in b.name and b.stick_phases
    ]
    for piece in pieces:
        problem = StickSlipProblem(system, path, orbit_options, piece.stick_phases or 1)
        branch = diagram.continuation_branches[piece.name]
        for number, pd in enumerate((s for s in branch.special_points if s.type == "PD"), 1):
            name = f"{piece.name}_pd{number}"
            start = doubled_seed(problem, pd)
            if start is None:
                diagram.messages.append(
                    f"{name}: no admissible doubled cycle next to PD, {path.vary} = "
                    f"{pd.value:.10g}"
                )
                continue
            family = stick_slip_family(
                start[0], start[1], window, progress=progress, max_pieces=DOUBLED_PIECES
            )
            for index, doubled in enumerate(family.pieces):
                if doubled.start:
                    diagram.messages.append(
                        f"{name if index == 0 else f'{name}/{index + 1}'}: starts where "
                        f"{doubled.start}"
                    )
                record_periodic(
                    diagram, name if index == 0 else f"{name}/{index + 1}", doubled.branch,
                    doubled.problem.stick_phases,
                )
            if diagram.interrupted:
                return


def _on_known_branch(diagram: BifurcationDiagram, seed: Seed, tolerance: float = 1e-2) -> bool:
    """Whether a stick-slip branch of ``diagram`` passes through the cycle ``seed``: its
    period, interpolated between two points that bracket the seed's parameter, within
    ``tolerance`` (relative)."""
    period = float(seed.u[-2] + seed.u[-1])
    for name, branch in diagram.continuation_branches.items():
        if not name.startswith("stick_slip") or len(branch.points) < 2:
            continue
        params, periods = branch.params, branch.monitor("period")
        for k in range(params.size - 1):
            a, b = params[k], params[k + 1]
            if min(a, b) <= seed.p <= max(a, b) and a != b:
                known = periods[k] + (seed.p - a) / (b - a) * (periods[k + 1] - periods[k])
                if abs(known - period) <= tolerance * period:
                    return True
    return False


def _simulated(
    system: DrillString,
    path: OrbitPath,
    candidates: Sequence[float],
    start: Callable[[float], HybridState] | None,
) -> Seed | None:
    """The stick-slip cycle simulated at the first of ``candidates`` that reaches one."""
    for value in candidates:
        seed = simulation_seed(system, path, value)
        if seed is None and start is not None:
            seed = simulation_seed(system, path, value, start(value))
        if seed is not None:
            return seed
    return None


def record_periodic(
    diagram: BifurcationDiagram, name: str, branch: Branch, stick_phases: int | None = None
) -> None:
    """Add a periodic branch (of cycles with ``stick_phases`` stick phases per period), its
    special points and its messages to ``diagram``."""
    diagram.continuation_branches[name] = branch
    diagram.branches.append(_periodic_branch(name, branch, stick_phases))
    points = _periodic_points(name, branch)
    if name != "torsional":
        # GR-SL is where both periodic branches meet: keep one record of it
        known = [p.value for p in diagram.points if p.type == "GR-SL"]
        points = [
            p for p in points
            if not (p.type == "GR-SL" and any(abs(p.value - v) < 1e-6 for v in known))
        ]
    diagram.points += points
    diagram.messages.append(f"{name}: {branch.message}")
    diagram.messages += [f"{name}: {f.reason}" for f in branch.failures]
    if branch.interrupted:
        diagram.interrupted = True


def plot_diagram(diagram: BifurcationDiagram, path: str | Path) -> Path:
    """Fig. 4-style picture: stable branches solid, unstable dashed, special points labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {
        "rotation": "black", "sticking": "tab:blue", "stick_slip": "tab:green",
        "stick_slip_2": "tab:green", "torsional": "tab:red",
    }
    look = diagram.axes()
    x, y = look.param_factor, look.measure_factor
    figure, axes = plt.subplots(figsize=(9, 6))
    for branch in diagram.branches:
        if branch.param.size == 0:
            continue
        height = branch.peak if look.peak and branch.peak is not None else branch.measure
        default = "tab:green" if branch.name.startswith("stick_slip") else "grey"
        colour = colours.get(branch.name, default)
        breaks = np.nonzero(np.diff(branch.stable.astype(int)))[0] + 1
        starts = [0, *breaks.tolist()]
        ends = [*breaks.tolist(), branch.param.size]
        for start, end in zip(starts, ends, strict=True):
            stop = min(end + 1, branch.param.size)  # overlap one point to join the pieces
            axes.plot(
                x * branch.param[start:stop], y * height[start:stop], color=colour,
                linestyle="-" if branch.stable[start] else "--", linewidth=1.6,
            )
        axes.plot([], [], color=colour, label=branch.name.replace("_", "-"))
    labelled: list[tuple[str, float, float]] = []
    span = max(1e-9, diagram.bounds[1] - diagram.bounds[0])
    for point in diagram.points:
        level = point.peak if look.peak and point.peak is not None else point.measure
        axes.plot(x * point.value, y * level, "o", color="black", markersize=4)
        if any(
            t == point.type and abs(v - point.value) < 1e-3 * span and abs(m - level) < 0.05
            for t, v, m in labelled
        ):
            continue  # the same point on two branches (BEB): one label
        labelled.append((point.type, point.value, level))
        axes.annotate(
            point.type, (x * point.value, y * level), textcoords="offset points",
            xytext=(4, 6), fontsize=8,
        )
    axes.set_xlabel(look.param_label)
    axes.set_ylabel(look.measure_label)
    axes.set_title(f"{look.title} (stable solid, unstable dashed)")
    axes.set_xlim(x * diagram.bounds[0], x * diagram.bounds[1])
    axes.legend(loc="best", fontsize=8)
    axes.grid(True, alpha=0.3)
    return save_figure(figure, path)


@dataclass(frozen=True)
class PaperCase:
    """A one-parameter diagram of the paper with its reported bifurcation values.

    Of the ``unstable`` values, ``may_be_absent`` ones are shown absent, with the branches
    through them, and ``not_in_model`` ones (no point of their type in this model) are shown
    with the evidence of :func:`absence_evidence`, when no computed point is matched."""

    figure: str
    n_pipes: int
    vary: SweepParameter
    fixed: float
    bounds: tuple[float, float]
    checked: dict[str, float]  # H, F1, BEB, F2, GR-SL: within 1 % (MODEL_NOTES.md)
    unstable: dict[str, tuple[float, ...]]  # TR and other folds, on unstable branches
    may_be_absent: tuple[float, ...] = ()
    not_in_model: tuple[float, ...] = ()  # Fig. 6's TR4: see README, "Why TR4 is not ..."


PAPER_CASES = (
    PaperCase(
        "Fig. 4", 1, "eps", 129.42, (150.0, 195.0),
        {"H": 181.39, "F1": 183.21, "BEB": 161.98, "F2": 183.82, "GR-SL": 165.62},
        {"TR": (), "F": ()},
    ),
    PaperCase(
        "Fig. 6", 10, "eps", 140.0, (150.0, 230.0),
        {"H": 199.32, "F1": 202.34, "BEB": 175.0, "F2": 199.25, "GR-SL": 178.85},
        {"TR": (198.87, 196.07, 180.83, 178.94), "F": (177.78,)},
        may_be_absent=(177.78,), not_in_model=(178.94,),
    ),
    PaperCase(
        "Fig. 7", 10, "ups", 180.0, (115.0, 150.0),
        {"H": 128.95, "F1": 127.25, "BEB": 144.0, "F2": 128.15, "GR-SL": 140.78},
        {"TR": (139.48, 140.56, 134.01), "F": (141.17, 133.15, 133.78, 134.26)},
    ),
)
"""The targets of MODEL_NOTES.md (the paper's Section 4)."""

PRIMARY_BRANCHES = ("rotation", "sticking", "torsional", "stick_slip")
"""The branches the checked points H, F1, BEB, F2 and GR-SL are read from."""

MATCH_WINDOW = 0.05
"""A paper value on an unstable branch is matched to a computed point within this
(relative) distance at most."""


def checked_value(diagram: BifurcationDiagram, kind: str) -> float | None:
    """The computed value compared with the paper for one of H, F1, BEB, F2, GR-SL (the
    BEB of the equilibria; otherwise the first point of the type on the equilibria, the
    torsional branch or the first stick-slip branch)."""
    candidates = [
        p for p in diagram.points
        if p.type == kind and p.branch in PRIMARY_BRANCHES
        and (kind != "BEB" or p.branch == "sticking")
    ]
    return candidates[0].value if candidates else None


class Match(NamedTuple):
    """A paper value on an unstable branch and the computed point matched to it."""

    paper: float
    point: DiagramPoint | None  # None: no point of the type within MATCH_WINDOW


def matched_points(diagram: BifurcationDiagram, kind: str, values: Sequence[float]) -> list[Match]:
    """Each paper value of ``kind`` (TR, or F for folds other than F2) matched one to one to
    a computed point of that type on a periodic branch within :data:`MATCH_WINDOW`, the
    assignment with the least sum of relative distances
    (``scipy.optimize.linear_sum_assignment``)."""
    f2 = checked_value(diagram, "F2")
    candidates = [
        p for p in diagram.points
        if (p.branch.startswith("stick_slip") or p.branch == "torsional")
        and (p.type == kind or (kind == "F" and p.type == "F2" and p.value != f2))
    ]
    if not values or not candidates:
        return [Match(value, None) for value in values]
    distance = np.array([[abs(p.value - v) / v for p in candidates] for v in values])
    outside = distance > MATCH_WINDOW
    rows, columns = linear_sum_assignment(np.where(outside, 1e6, distance))
    chosen = {
        int(i): candidates[int(j)] for i, j in zip(rows, columns, strict=True) if not outside[i, j]
    }
    return [Match(value, chosen.get(i)) for i, value in enumerate(values)]


def branch_through(diagram: BifurcationDiagram, value: float) -> list[tuple[str, float, bool]]:
    """Where the stick-slip branches pass the parameter ``value``: (branch, eq. (9) measure,
    stable) at each crossing, interpolated between the two points around it."""
    crossings = []
    for branch in diagram.branches:
        if not branch.name.startswith("stick_slip"):
            continue
        for k in range(branch.param.size - 1):
            a, b = float(branch.param[k]), float(branch.param[k + 1])
            if a != b and min(a, b) <= value <= max(a, b):
                t = (value - a) / (b - a)
                level = float(branch.measure[k] + t * (branch.measure[k + 1] - branch.measure[k]))
                crossings.append((branch.name, level, bool(branch.stable[k])))
    return crossings


class Passing(NamedTuple):
    """Where a periodic branch passes a parameter value, with its Floquet multipliers."""

    branch: str
    measure: float  # eq. (9), interpolated between the two points around the value
    stable: bool
    outside: tuple[int, int]  # multipliers outside the unit circle at those two points
    nearest: float  # |mu| of the multiplier nearest the unit circle, at the nearer point


def spectrum_through(diagram: BifurcationDiagram, value: float) -> list[Passing]:
    """Every crossing of the parameter ``value`` by a periodic branch (torsional or
    stick-slip) of ``diagram``, with the multipliers of the points on either side."""
    passings = []
    for name, branch in diagram.continuation_branches.items():
        for a, b in zip(branch.points[:-1], branch.points[1:], strict=True):
            if a.param == b.param or not min(a.param, b.param) <= value <= max(a.param, b.param):
                continue
            t = (value - a.param) / (b.param - a.param)
            level = a.monitors["measure"] + t * (b.monitors["measure"] - a.monitors["measure"])
            near = a if abs(a.param - value) <= abs(b.param - value) else b
            modulus = np.abs(near.spectrum)
            passings.append(Passing(
                name, float(level), bool(near.stable), (a.n_unstable, b.n_unstable),
                float(modulus[np.argmin(np.abs(modulus - 1.0))]) if modulus.size else math.nan,
            ))
    return passings


class Absence(NamedTuple):
    """The evidence that a paper value has no point of its type in this model."""

    passings: list[Passing]  # the periodic branches through the value
    nearest: list[tuple[DiagramPoint, float | None]]  # each with its paper value, if matched
    holds: bool  # a branch passes, and on none does a multiplier cross the unit circle there


def absence_evidence(
    diagram: BifurcationDiagram, value: float, matches: Sequence[Match]
) -> Absence:
    """Why ``value``, matched to no computed point (every point of its type within
    :data:`MATCH_WINDOW` is matched to another paper value), is not in this model: the
    multipliers of the periodic branches through it (:func:`spectrum_through`; it holds
    where the number outside the unit circle is the same on both sides at every passing),
    and the nearest computed point of each type within :data:`MATCH_WINDOW`."""
    passings = spectrum_through(diagram, value)
    matched = {id(m.point): m.paper for m in matches if m.point is not None}
    nearest = []
    for kind in dict.fromkeys(p.type for p in diagram.points):
        point = min((p for p in diagram.points if p.type == kind),
                    key=lambda p: abs(p.value - value))
        if abs(point.value - value) <= MATCH_WINDOW * value:
            nearest.append((point, matched.get(id(point))))
    nearest.sort(key=lambda item: abs(item[0].value - value))
    holds = bool(passings) and all(p.outside[0] == p.outside[1] for p in passings)
    return Absence(passings, nearest, holds)
