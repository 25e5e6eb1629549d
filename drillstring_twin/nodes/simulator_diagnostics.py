"""The simulator's /diagnostics message: regime, real time, input, model parameters, graph,
top drive.

:class:`DiagnosticsReport` turns a :class:`Snapshot` of the node (taken under its lock)
into a ``DiagnosticArray``; it remembers the previous report to give the real-time factor
and publish rate achieved since then.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from drillstring_twin.model import Regime
from drillstring_twin.model.parameters import RPM_PER_RAD_S
from drillstring_twin.model.top_drive import GAIN_NAMES

from .interface import MODEL_STATUS_NAME, TOP_DRIVE_STATUS_NAME
from .simulator_core import Simulation
from .simulator_graph import GraphCheck
from .simulator_inbox import InboxCounters
from .simulator_pacing import Schedule

_WARN_REGIMES = (Regime.STICK_SLIP, Regime.BIT_STICKING)

HARDWARE_ID = "drillstring"



@dataclass(frozen=True)
class Snapshot:
    """Everything a report needs, read under the node's lock."""

    wall: float
    stamp: TimeMsg
    simulation: Simulation
    paused: bool
    schedule: Schedule
    latencies: Iterable[float]
    inbox: InboxCounters
    queued_commands: int
    rejected_parameters: int
    last_rejection: str
    graph: GraphCheck


def diagnostic_text(value: object) -> str:
    """A diagnostic value as text (floats to 9 significant digits)."""
    return f"{value:.9g}" if isinstance(value, float) else str(value)


def percentiles_ms(samples: Iterable[float]) -> tuple[float, float, float]:
    """(p50, p99, max) of samples in seconds, in milliseconds; NaN when there are none."""
    values = np.fromiter(samples, dtype=np.float64)
    if values.size == 0:
        return math.nan, math.nan, math.nan
    p50, p99 = np.percentile(values, [50.0, 99.0])
    return 1e3 * float(p50), 1e3 * float(p99), 1e3 * float(values.max())


class DiagnosticsReport:
    """Builds the node's /diagnostics messages (statuses named ``<node name>: <status>``)."""

    def __init__(self, node_name: str, wall: float) -> None:
        self.prefix = node_name
        self._last = (wall, 0, 0, 0)  # wall, clock ns, steps, overruns
        self._last_refused = 0

    def build(self, snap: Snapshot) -> DiagnosticArray:
        """The message for ``snap`` (and remember it as the previous report)."""
        statuses = [
            self._regime(snap),
            self._timing(snap),
            self._input(snap),
            self._model(snap),
            self._graph(snap),
            self._top_drive(snap),
        ]
        message = DiagnosticArray(status=statuses)
        message.header.stamp = snap.stamp
        return message

    def _status(
        self, name: str, level: bytes, message: str, values: dict[str, Any]
    ) -> DiagnosticStatus:
        return DiagnosticStatus(
            level=level, name=f"{self.prefix}: {name}", message=message, hardware_id=HARDWARE_ID,
            values=[KeyValue(key=k, value=diagnostic_text(v)) for k, v in values.items()],
        )

    def _regime(self, snap: Snapshot) -> DiagnosticStatus:
        simulation = snap.simulation
        report = simulation.regime.report
        regime = report.regime if report is not None else Regime.TRANSIENT
        return self._status(
            "regime",
            DiagnosticStatus.WARN if regime in _WARN_REGIMES else DiagnosticStatus.OK,
            regime.value,
            {
                "regime": regime.value,
                "ssi": report.ssi if report else math.nan,
                "stick_fraction": report.stick_fraction if report else math.nan,
                "period_s": report.period if report else math.nan,
                "mean_bit_speed_rad_s": report.mean_speed if report else math.nan,
                "surface_torque_nm": simulation.drive_torque_nm,
                "wob_n": simulation.wob_n,
                "ups": simulation.drive_torque,
                "eps": simulation.point.eps,
                "n_pipes": simulation.settings.model.n_pipes,
                "sim_time_s": 1e-9 * simulation.clock_ns,
                "paused": snap.paused,
                "pipe_changes": simulation.pipe_changes,
                "last_pipe_change": simulation.last_pipe_change,
            },
        )

    def _timing(self, snap: Snapshot) -> DiagnosticStatus:
        simulation, schedule = snap.simulation, snap.schedule
        settings = simulation.settings
        clock_ns, steps, overruns = simulation.clock_ns, simulation.steps, schedule.overruns
        last_wall, last_ns, last_steps, last_overruns = self._last
        elapsed = max(snap.wall - last_wall, 1e-9)
        achieved_rtf = 1e-9 * (clock_ns - last_ns) / elapsed
        achieved_rate = (steps - last_steps) / elapsed
        self._last = (snap.wall, clock_ns, steps, overruns)
        requested = settings.real_time_factor
        slow = requested > 0.0 and not snap.paused and achieved_rtf < 0.95 * requested
        late = overruns > last_overruns
        lateness = percentiles_ms(schedule.lateness_values())
        latency = percentiles_ms(snap.latencies)
        level = DiagnosticStatus.WARN if (slow or late) else DiagnosticStatus.OK
        if simulation.zeno_errors:
            level = DiagnosticStatus.ERROR
        return self._status(
            "real time",
            level,
            f"achieved real-time factor {achieved_rtf:.3g} (requested {requested:g})",
            {
                "requested_real_time_factor": requested,
                "achieved_real_time_factor": achieved_rtf,
                "requested_publish_rate_hz_wall": settings.publish_rate_hz * requested,
                "achieved_publish_rate_hz_wall": achieved_rate,
                "steps": steps,
                "step_overruns": overruns,
                "resyncs": schedule.resyncs,
                "zeno_errors": simulation.zeno_errors,
                "lateness_p50_ms": lateness[0],
                "lateness_p99_ms": lateness[1],
                "lateness_max_ms": lateness[2],
                "command_latency_p50_ms": latency[0],
                "command_latency_p99_ms": latency[1],
                "command_latency_max_ms": latency[2],
            },
        )

    def _input(self, snap: Snapshot) -> DiagnosticStatus:
        counters = snap.inbox
        rejected = sum(counters.rejected.values())
        refused = rejected + counters.dropped + counters.lost
        level = DiagnosticStatus.WARN if refused > self._last_refused else DiagnosticStatus.OK
        self._last_refused = refused
        return self._status(
            "input",
            level,
            f"{counters.applied} commands applied, {rejected} rejected, "
            f"{counters.dropped} dropped, {counters.lost} lost",
            {
                "applied_commands": counters.applied,
                "queued_commands": snap.queued_commands,
                "rejected_commands": rejected,
                "rejected_surface_torque": counters.rejected["surface_torque"],
                "rejected_wob": counters.rejected["wob"],
                "rejected_surface_speed": counters.rejected["surface_speed"],
                "rejected_wrong_drive_mode": counters.rejected_wrong_drive_mode,
                "dropped_commands": counters.dropped,
                "dropped_while_paused": counters.superseded_while_paused,
                "dropped_queue_full": counters.dropped_queue_full,
                "lost_commands": counters.lost,
                "lost_sequence_gaps": counters.sequence_gaps,
                "lost_qos_events": counters.lost_events,
                "lost_qos_events_not_in_gaps": counters.lost_events_not_in_gaps,
                "rejected_parameters": snap.rejected_parameters,
                "last_rejection": snap.last_rejection,
            },
        )

    def _model(self, snap: Snapshot) -> DiagnosticStatus:
        settings = snap.simulation.settings
        values: dict[str, object] = {**settings.model_values(), "drive_mode": settings.drive.mode}
        return DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f"{self.prefix}: {MODEL_STATUS_NAME}",
            message="model and SI-scale parameters in force", hardware_id=HARDWARE_ID,
            values=[KeyValue(key=k, value=repr(v)) for k, v in values.items()],
        )

    def _graph(self, snap: Snapshot) -> DiagnosticStatus:
        graph = snap.graph
        problem = graph.problem
        return self._status(
            "graph",
            DiagnosticStatus.WARN if problem else DiagnosticStatus.OK,
            problem or "this node is the only simulator on its topics",
            {
                "nodes_with_this_name": graph.nodes_with_this_name,
                "joint_states_publishers": graph.joint_states_publishers,
            },
        )

    def _top_drive(self, snap: Snapshot) -> DiagnosticStatus:
        simulation = snap.simulation
        settings = simulation.settings
        top_drive, system = settings.top_drive, simulation.system
        if top_drive is None or system.loop is None:
            return self._status(
                TOP_DRIVE_STATUS_NAME, DiagnosticStatus.OK, "torque-driven (no top drive loop)",
                {"drive_mode": "torque"},
            )
        y = simulation.state.y
        ramped = settings.scale.speed_to_si(system.setpoint(y))
        commanded = simulation.surface_speed_rad_s
        saturated = system.motor_saturated(y)
        motor = simulation.drive_torque_nm
        gains = {name: getattr(top_drive.gains, name) for name in GAIN_NAMES}
        return self._status(
            TOP_DRIVE_STATUS_NAME,
            DiagnosticStatus.WARN if saturated else DiagnosticStatus.OK,
            f"{top_drive.controller}: setpoint {commanded:.4g} rad/s, motor torque "
            f"{motor:.4g} N m" + (" (saturated)" if saturated else ""),
            {
                "drive_mode": "speed",
                "controller": top_drive.controller,
                "setpoint_command_rad_s": commanded,
                "setpoint_command_rpm": commanded * RPM_PER_RAD_S,
                "setpoint_ramped_rad_s": ramped,
                "setpoint_ramped_rpm": ramped * RPM_PER_RAD_S,
                "motor_torque_nm": motor,
                "motor_saturated": saturated,
                "max_torque_nm": top_drive.max_torque_nm,
                "speed_ramp_rad_s2": top_drive.speed_ramp_rad_s2,
                **gains,
                "loop_changes": simulation.loop_changes,
                "last_loop_change": simulation.last_loop_change,
            },
        )
