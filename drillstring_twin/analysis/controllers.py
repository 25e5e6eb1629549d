"""The stick-slip map of the top drive's controllers: each controller over a sweep of speed
setpoints and weights on bit, from rest, on one rig.

Every run starts at rest (setpoint ramped up from 0 at the rig's ``speed_ramp_rad_s2``),
is simulated for ``duration_s`` and judged over its last ``window_s``: the regime by
:func:`model.classify` (whose stick-slip severity index ``SSI = (max - min) / (2 |mean|)``
of the bit speed is the map's value), the eq. (9) mean bit speed and the peak motor torque.
Uses only the model; the runs are independent tasks for :func:`.parallel.run_tasks`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..model import (
    ControllerName,
    DrillString,
    ParameterError,
    Regime,
    Rig,
    SpeedPoint,
    classify,
    initial_state,
    simulate,
)
from ..model.parameters import RAD_S_PER_RPM, RPM_PER_RAD_S, check_non_negative, check_positive
from ..model.top_drive import check_controller
from .parallel import Executor, run_tasks

DEFAULT_DURATION_S = 300.0
"""Simulated seconds per run: the slowest start-ups (stiff PI at 30 rpm) have settled into
their cycle well before the last quarter (see the README's stick-slip map)."""
DEFAULT_WINDOW_FRACTION = 0.25
"""The regime window: the last quarter of the run, as ``simulate`` takes by default."""
OUTPUT_INTERVAL_S = 0.02
"""Sampling of the bit speed: about 250 samples per period of the first mode of a 3000 m
string (0.2 Hz), so that every stick phase is sampled."""


@dataclass(frozen=True)
class SweepSettings:
    """How long each run is simulated and over which final window it is judged (s)."""

    duration_s: float = DEFAULT_DURATION_S
    window_s: float = DEFAULT_DURATION_S * DEFAULT_WINDOW_FRACTION
    output_interval_s: float = OUTPUT_INTERVAL_S

    def __post_init__(self) -> None:
        for name in ("duration_s", "window_s", "output_interval_s"):
            check_positive(name, getattr(self, name))
        if self.window_s > self.duration_s:
            raise ParameterError(
                f"window_s ({self.window_s:g}) must be at most duration_s ({self.duration_s:g})"
            )
        if self.window_s < 2.0 * self.output_interval_s:
            raise ParameterError("window_s must hold at least two samples (output_interval_s)")


@dataclass(frozen=True)
class ControllerRun:
    """One point of the sweep: a controller at a speed setpoint (rad/s) and WOB (N)."""

    controller: ControllerName
    speed_rad_s: float
    wob_n: float

    def __post_init__(self) -> None:
        check_controller(self.controller)
        check_non_negative("speed_rad_s", self.speed_rad_s)
        check_non_negative("wob_n", self.wob_n)


@dataclass(frozen=True)
class ControllerRow:
    """The outcome of a :class:`ControllerRun` over the final window (SI units)."""

    controller: ControllerName
    speed_rad_s: float
    wob_n: float
    regime: Regime
    ssi: float
    mean_bit_speed_rad_s: float
    peak_motor_torque_nm: float

    def as_json(self) -> dict[str, object]:
        """The row as a JSON object (the regime by its label; NaN is written as null)."""
        return {
            "controller": self.controller,
            "speed_rad_s": self.speed_rad_s,
            "wob_n": self.wob_n,
            "regime": self.regime.value,
            "ssi": self.ssi,
            "mean_bit_speed_rad_s": self.mean_bit_speed_rad_s,
            "peak_motor_torque_nm": self.peak_motor_torque_nm,
        }


def run_controller(rig: Rig, run: ControllerRun, settings: SweepSettings) -> ControllerRow:
    """Simulate ``run`` on ``rig`` from rest and judge its final window."""
    scale = rig.si_scale()
    loop = rig.design_top_drive(run.controller).speed_loop(scale)
    system = DrillString(rig.model_parameters(), loop)
    point = SpeedPoint(scale.speed_from_si(run.speed_rad_s), scale.wob_from_si(run.wob_n))
    interval = scale.time_from_si(settings.output_interval_s)
    t_end = scale.time_from_si(settings.duration_s)
    trajectory = simulate(system, initial_state(system, point, "rest"), point, t_end, interval)
    if trajectory.status != 0:
        raise RuntimeError(f"{run.controller} at {run.speed_rad_s:g} rad/s: {trajectory.message}")
    t_from = trajectory.t[-1] - scale.time_from_si(settings.window_s)
    window = trajectory.t >= t_from - 1e-9 * interval
    report = classify(trajectory.bit_speed[window], interval)
    motor = trajectory.motor_torque()[window]
    return ControllerRow(
        controller=run.controller,
        speed_rad_s=run.speed_rad_s,
        wob_n=run.wob_n,
        regime=report.regime,
        ssi=report.ssi,
        mean_bit_speed_rad_s=scale.speed_to_si(trajectory.mean_bit_speed(t_from)),
        peak_motor_torque_nm=scale.torque_to_si(float(np.max(motor))),
    )


def sweep_runs(
    controllers: Sequence[ControllerName], speeds_rad_s: Sequence[float], wobs_n: Sequence[float]
) -> list[ControllerRun]:
    """Every (controller, setpoint, WOB), WOB outermost, then controller, then setpoint."""
    for name, values in (("controllers", controllers), ("speeds", speeds_rad_s), ("WOBs", wobs_n)):
        if not values:
            raise ParameterError(f"the sweep needs at least one of its {name}")
    return [
        ControllerRun(controller, float(speed), float(wob))
        for wob in wobs_n
        for controller in controllers
        for speed in speeds_rad_s
    ]


def _run_task(task: tuple[Rig, ControllerRun, SweepSettings]) -> ControllerRow:
    return run_controller(*task)


def compare_controllers(
    rig: Rig,
    runs: Sequence[ControllerRun],
    settings: SweepSettings | None = None,
    executor: Executor | None = None,
    progress: Callable[[int, int, ControllerRow], None] | None = None,
) -> list[ControllerRow]:
    """The rows of every run in the order of ``runs``; ``progress(done, total, row)`` after
    each one finishes. Runs inline unless ``executor`` says otherwise."""
    plan = settings or SweepSettings()
    tasks = [(rig, run, plan) for run in runs]
    rows: list[ControllerRow | None] = [None] * len(tasks)
    for done, (index, row) in enumerate(
        run_tasks(_run_task, tasks, executor or Executor(local="inline")), start=1
    ):
        rows[index] = row
        if progress is not None:
            progress(done, len(tasks), row)
    return [row for row in rows if row is not None]


def rpm(speed_rad_s: float) -> float:
    """Revolutions per minute of an angular speed in rad/s."""
    return speed_rad_s * RPM_PER_RAD_S


def rad_s(speed_rpm: float) -> float:
    """rad/s of an angular speed in revolutions per minute."""
    return speed_rpm * RAD_S_PER_RPM
