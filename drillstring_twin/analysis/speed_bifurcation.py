"""One-parameter bifurcation diagrams of a string driven by the top drive's speed loop.

For a path (a :class:`~.periodic.SpeedPath`: the weight on bit ``eps`` at a fixed setpoint,
or the setpoint at a fixed ``eps``) the diagram holds

- the held rotation (every disk at the setpoint ``Omega``, so its eq. (9) measure is
  ``Omega``; :func:`~drillstring_twin.model.speed_equilibria.held_rotation`) with its
  stability from the model, the Hopf point H where it loses stability (closed form:
  :func:`~.periodic.held_hopf_value`) and the motor limit ML where the motor can no longer
  hold the setpoint (:func:`~drillstring_twin.model.speed_equilibria.motor_limit_wob`);
- the stuck string the saturated motor cannot break away
  (:func:`~drillstring_twin.model.speed_equilibria.held_sticking`), from BEB
  (``max_torque = mu_sb eps``) on;
- the torsional cycles born at H, continued until they graze (GR-SL), and the stick-slip
  cycles continued from the grazing orbit (or both ways from a simulated cycle when no
  Hopf point is in range) with their folds (F2 ends the stable stick-slip cycles), torus
  TR and period-doubling PD points, as in :mod:`.bifurcation`.

Values are nondimensional, and in SI in the JSON and the picture: the setpoint and the
bit speed in rad/s and rpm, the weight on bit in N.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..model import DrillString, HybridState, Mode, ParameterError, SIScale, simulate
from ..model.parameters import RPM_PER_RAD_S
from ..model.speed_equilibria import held_rotation, held_sticking, motor_limit_wob
from .bifurcation import (
    BifurcationDiagram,
    DiagramBranch,
    DiagramPoint,
    PlotAxes,
    check_bounds,
    periodic_branches,
)
from .periodic import OrbitError, OrbitOptions, SpeedPath, held_hopf_value
from .periodic.segments import kernel_state
from .periodic.shooting import check_path
from .progress import ProgressCallback, Stages
from .speed_verification import wound_up

FloatArray = NDArray[np.float64]

EQUILIBRIUM_SAMPLES = 600
"""Points of the sampled held rotation and sticking branches."""
PEAK_SAMPLES = 100
"""Samples per slip phase from which an orbit's peak bit speed is taken."""
SPEED_DIAGRAM_STAGES = 4
"""Stages of a diagram's progress: the held equilibria, the torsional oscillations, the
stick-slip cycles, the peak bit speeds."""


@dataclass
class SpeedBifurcationDiagram(BifurcationDiagram):
    """A diagram of a speed-driven string: :class:`~.bifurcation.BifurcationDiagram` with
    the SI scale, the controller and the rig it was computed for."""

    scale: SIScale = field(default_factory=SIScale)
    controller: str = ""
    rig: str = ""

    @property
    def fixed_name(self) -> str:
        """The command held fixed."""
        return "setpoint" if self.vary == "eps" else "eps"

    def param_to_si(self, value: float) -> float:
        """The swept command in SI: the weight on bit in N, or the setpoint in rad/s."""
        if self.vary == "eps":
            return self.scale.wob_to_si(value)
        return self.scale.speed_to_si(value)

    def fixed_si(self) -> dict[str, float]:
        """The fixed command in SI."""
        if self.vary == "eps":
            rad_s = self.scale.speed_to_si(self.fixed)
            return {"setpoint_rad_s": rad_s, "setpoint_rpm": rad_s * RPM_PER_RAD_S}
        return {"wob_n": self.scale.wob_to_si(self.fixed)}

    def _si_fields(self, param: float, measure: float, peak: float | None) -> dict[str, Any]:
        fields: dict[str, Any] = {"param_si": self.param_to_si(param)}
        if self.vary == "setpoint":
            fields["param_rpm"] = fields["param_si"] * RPM_PER_RAD_S
        bit = self.scale.speed_to_si(measure)
        fields.update(measure_rad_s=bit, measure_rpm=bit * RPM_PER_RAD_S)
        top = None if peak is None else self.scale.speed_to_si(peak)
        fields.update(
            peak=peak, peak_rad_s=top, peak_rpm=None if top is None else top * RPM_PER_RAD_S
        )
        return fields

    def to_json(self) -> dict[str, Any]:
        """The JSON document of ``bifurcation --drive speed``: the torque mode's document
        plus the drive, controller, rig, SI units and, on every point, its SI values."""
        document = super().to_json()
        param_unit = "N" if self.vary == "eps" else "rad/s"
        low, high = self.bounds
        document.update(
            drive="speed",
            controller=self.controller,
            rig=self.rig,
            fixed_si=self.fixed_si(),
            range_si=[self.param_to_si(low), self.param_to_si(high)],
            units={
                "param_si": param_unit, "measure_rad_s": "rad/s", "measure_rpm": "rpm",
                "peak_rad_s": "rad/s", "peak_rpm": "rpm",
            },
            peak="highest bit speed on the orbit (nondimensional); the held rotation's is "
            "the setpoint, the stuck string's 0; null where not computed",
        )
        for branch, record in zip(self.branches, document["branches"], strict=True):
            peaks = [None] * branch.param.size if branch.peak is None else branch.peak.tolist()
            for entry, peak in zip(record["points"], peaks, strict=True):
                entry.update(self._si_fields(entry["param"], entry["measure"], peak))
        for point, entry in zip(self.points, document["points"], strict=True):
            entry.update(self._si_fields(point.value, point.measure, point.peak))
        return document

    def axes(self) -> PlotAxes:
        """The picture in rpm and kN."""
        speed_rpm = self.scale.speed_unit * RPM_PER_RAD_S
        if self.vary == "eps":
            rad_s = self.scale.speed_to_si(self.fixed)
            fixed = f"setpoint {rad_s * RPM_PER_RAD_S:.4g} rpm ({rad_s:.4g} rad/s)"
            label, factor = "weight on bit (kN)", self.scale.wob_unit / 1e3
        else:
            fixed = f"WOB {self.scale.wob_to_si(self.fixed) / 1e3:.4g} kN"
            label, factor = "setpoint (rpm)", speed_rpm
        title = f"{self.rig or 'string'}, n = {self.n_pipes}, {self.controller}, {fixed}"
        return PlotAxes(label, "peak bit speed (rpm)", title, factor, speed_rpm, peak=True)


def speed_bifurcation_diagram(
    system: DrillString,
    path: SpeedPath,
    bounds: Sequence[float],
    scale: SIScale,
    *,
    rig: str = "",
    orbit_options: OrbitOptions | None = None,
    progress: ProgressCallback | None = None,
) -> SpeedBifurcationDiagram:
    """The full one-parameter diagram of a speed-driven string along ``path`` (values
    nondimensional; ``scale`` gives them in SI). Ctrl-C returns the part computed so far
    (``interrupted`` is then set). ``progress`` counts :data:`SPEED_DIAGRAM_STAGES`."""
    check_path(system, path)
    window = check_bounds(bounds)
    loop = system.loop
    assert loop is not None  # check_path: a speed-driven string
    diagram = SpeedBifurcationDiagram(
        system.params.n_pipes, path.vary, path.fixed, window, scale=scale,
        controller=loop.controller, rig=rig,
    )
    try:
        stages = Stages(progress, SPEED_DIAGRAM_STAGES)
        unheld = _held_equilibria(system, path, window, diagram)
        stages.finish("held equilibria")
        candidates = _simulation_candidates(window, unheld)
        periodic_branches(
            system, path, window, diagram, candidates, orbit_options, stages,
            also_simulate=True, simulation_start=lambda value: wound_up_start(system, path, value),
        )
        if not diagram.interrupted:  # an interrupted diagram is written without peaks
            stages.finish("stick-slip cycles", through=SPEED_DIAGRAM_STAGES - 1)
            _add_peaks(system, path, diagram)
            stages.finish("peak bit speeds")
    except KeyboardInterrupt:
        diagram.interrupted = True
        diagram.messages.append("interrupted")
    diagram.points.sort(key=lambda p: p.value)
    return diagram


def _held_equilibria(
    system: DrillString, path: SpeedPath, window: tuple[float, float],
    diagram: SpeedBifurcationDiagram,
) -> list[float]:
    """The sampled held rotation and sticking branches, with H, ML and BEB, added to
    ``diagram``; returns the sampled values with no stable held rotation."""
    rotation: list[tuple[float, float, bool]] = []
    sticking: list[tuple[float, bool]] = []
    unheld: list[float] = []
    for value in np.linspace(*window, EQUILIBRIUM_SAMPLES):
        point = path.point(float(value))
        if point.setpoint > 0.0:
            try:
                held = held_rotation(system, point)
            except ParameterError:
                pass  # beyond the motor limit (or no integral action): no held rotation
            else:
                rotation.append((float(value), point.setpoint, held.stable))
                if held.stable:
                    continue
            unheld.append(float(value))
        stuck = held_sticking(system, point)
        if stuck is not None:
            sticking.append((float(value), stuck.stable))
    diagram.branches.append(
        DiagramBranch(
            "rotation", np.array([r[0] for r in rotation]), np.array([r[1] for r in rotation]),
            np.array([r[2] for r in rotation], dtype=bool),
        )
    )
    diagram.branches.append(
        DiagramBranch(
            "sticking", np.array([s[0] for s in sticking]), np.zeros(len(sticking)),
            np.array([s[1] for s in sticking], dtype=bool),
        )
    )
    if not rotation:
        diagram.messages.append("rotation: the motor cannot hold the setpoint anywhere in range")
    low, high = window
    try:
        hopf = held_hopf_value(system, path)
    except OrbitError as error:
        diagram.messages.append(f"rotation: {error}")
    else:
        if low <= hopf <= high:
            diagram.points.append(_held_point("H", path, hopf, "rotation"))
    for limit in _motor_limits(system, path, window):
        diagram.points.append(_held_point("ML", path, limit, "rotation"))
    loop = system.loop
    assert loop is not None
    break_away = loop.max_torque / system.params.mu_sb  # eps where sticking begins
    if path.vary == "eps" and low <= break_away <= high:
        diagram.points.append(DiagramPoint("BEB", "eps", break_away, 0.0, "sticking"))
    return unheld


def _held_point(kind: str, path: SpeedPath, value: float, branch: str) -> DiagramPoint:
    return DiagramPoint(kind, path.vary, value, path.point(value).setpoint, branch)


def _motor_limits(
    system: DrillString, path: SpeedPath, window: tuple[float, float]
) -> list[float]:
    """Where the held rotation meets the motor's torque limit in ``window``."""
    if path.vary == "eps":
        limit = motor_limit_wob(system, path.fixed)
        return [limit] if window[0] <= limit <= window[1] else []

    def margin(setpoint: float) -> float:
        return motor_limit_wob(system, setpoint) - path.fixed

    grid = np.linspace(*window, EQUILIBRIUM_SAMPLES)
    values = np.array([margin(float(w)) for w in grid])
    limits = []
    for k in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0.0)[0]:
        limits.append(float(brentq(margin, grid[k], grid[k + 1], xtol=1e-12)))
    return limits


def _simulation_candidates(window: tuple[float, float], unheld: list[float]) -> list[float]:
    """Where to look for a stick-slip cycle by simulation when no grazing orbit starts the
    branch: the middle, lower and upper parts of the ``unheld`` values (no stable held
    rotation there), then of the whole window."""
    low, high = window
    candidates = [float(np.quantile(unheld, f)) for f in (0.5, 0.3, 0.7)] if unheld else []
    return candidates + [low + f * (high - low) for f in (0.5, 0.25, 0.75)]


def wound_up_start(system: DrillString, path: SpeedPath, value: float) -> HybridState:
    """The bit stuck with the string wound up to break-away (each link carrying
    ``mu_sb eps``, eq. (8)) and the loop's motor holding that torque, at ``value`` of the
    swept command: a start that stick-slips wherever a stable stick-slip cycle attracts the
    large swing that follows (from rest the ramped setpoint often settles on the rotation)."""
    return wound_up(system, path.point(value))


def peak_bit_speed(system: DrillString, path: SpeedPath, kind: str, state: FloatArray,
                   value: float) -> float:
    """The highest bit speed on the orbit ``state`` (unknowns of the ``kind`` "torsional" or
    "stick_slip" shooting problem) at ``value`` of the swept command, sampled from a
    simulation of its slip phase (:data:`PEAK_SAMPLES` samples)."""
    layout = system.layout
    if kind == "torsional":
        m = layout.reduced_size
        start, slip_time = state[:m], float(state[m])
    else:
        k = layout.stick_size
        start, slip_time = layout.with_bit_speed(state[:k]), float(state[k])
    start = start.copy()
    # a grazing orbit's lowest bit speed is 0 to rounding (-1e-14 is not backward slip)
    start[layout.bit_speed] = max(0.0, float(start[layout.bit_speed]))
    point = path.point(value)
    run = simulate(
        system, HybridState(kernel_state(system, start, point), Mode.SLIP_FORWARD), point,
        slip_time, output_interval=slip_time / PEAK_SAMPLES,
    )
    return float(np.max(run.bit_speed))


def _add_peaks(system: DrillString, path: SpeedPath, diagram: SpeedBifurcationDiagram) -> None:
    """Every branch and point with its peak bit speed: under the loop's integral action an
    orbit's eq. (9) mean bit speed is the setpoint (while the motor does not saturate), so
    the picture draws the peak instead."""
    computed = diagram.continuation_branches
    for index, branch in enumerate(diagram.branches):
        if branch.name in computed:
            kind = "torsional" if branch.name == "torsional" else "stick_slip"
            peaks = [peak_bit_speed(system, path, kind, p.state, p.param)
                     for p in computed[branch.name].points]
            peak = np.array(peaks)
        else:  # held rotation at the setpoint, or the stuck string
            peak = branch.measure.copy()
        diagram.branches[index] = replace(branch, peak=peak)
    for index, point in enumerate(diagram.points):
        level = point.measure
        if point.branch in computed:
            kind = "torsional" if point.branch == "torsional" else "stick_slip"
            special = next(
                s for s in computed[point.branch].special_points if s.value == point.value
            )
            level = peak_bit_speed(system, path, kind, special.state, special.value)
        diagram.points[index] = replace(point, peak=level)
