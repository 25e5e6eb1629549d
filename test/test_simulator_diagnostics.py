"""The simulator's /diagnostics builder on snapshots made by hand (no ROS graph needed)."""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from drillstring_twin.nodes.simulator_core import Simulation
from drillstring_twin.nodes.simulator_diagnostics import DiagnosticsReport, Snapshot
from drillstring_twin.nodes.simulator_graph import GraphCheck
from drillstring_twin.nodes.simulator_inbox import InboxCounters
from drillstring_twin.nodes.simulator_pacing import Schedule
from drillstring_twin.nodes.simulator_settings import SimulatorSettings, default_values


def _snapshot(simulation: Simulation, wall: float, **changes: Any) -> Snapshot:
    fields: dict[str, Any] = {
        "wall": wall, "stamp": Time(), "simulation": simulation, "paused": False,
        "schedule": Schedule(lambda: 0.0), "latencies": [], "inbox": InboxCounters(),
        "queued_commands": 0, "rejected_parameters": 0, "last_rejection": "",
        "graph": GraphCheck(1, 1),
    }  # fmt: skip
    fields.update(changes)
    return Snapshot(**fields)


def _status(message: DiagnosticArray, name: str) -> Any:
    (status,) = [s for s in message.status if s.name == f"drillstring_simulator: {name}"]
    return status


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_drops_and_losses_warn_once_and_are_reported() -> None:
    simulation = Simulation(SimulatorSettings.from_values(default_values()))
    report = DiagnosticsReport("drillstring_simulator", wall=0.0)
    first = report.build(_snapshot(simulation, 1.0))
    assert _status(first, "input").level == DiagnosticStatus.OK
    counters = InboxCounters(applied=3, superseded_while_paused=5, dropped_queue_full=2,
                             sequence_gaps=7, lost_events=4, lost_events_not_in_gaps=1)
    flooded = report.build(_snapshot(simulation, 2.0, inbox=counters, queued_commands=2))
    status = _status(flooded, "input")
    assert status.level == DiagnosticStatus.WARN
    values = _values(status)
    assert values["dropped_commands"] == "7"
    assert values["dropped_while_paused"] == "5" and values["dropped_queue_full"] == "2"
    assert values["lost_commands"] == "8" and values["lost_sequence_gaps"] == "7"
    assert values["lost_qos_events"] == "4" and values["queued_commands"] == "2"
    assert "7 dropped, 8 lost" in status.message
    calm = report.build(_snapshot(simulation, 3.0, inbox=counters))
    assert _status(calm, "input").level == DiagnosticStatus.OK  # nothing new since


def test_a_second_simulator_warns_in_the_graph_status() -> None:
    simulation = Simulation(SimulatorSettings.from_values(default_values()))
    report = DiagnosticsReport("drillstring_simulator", wall=0.0)
    alone = _status(report.build(_snapshot(simulation, 1.0)), "graph")
    assert alone.level == DiagnosticStatus.OK
    twins = _status(report.build(_snapshot(simulation, 2.0, graph=GraphCheck(2, 2))), "graph")
    assert twins.level == DiagnosticStatus.WARN
    assert "2 nodes share this node's name" in twins.message
    assert "2 publishers on joint_states" in twins.message
    other = GraphCheck(1, 3).problem
    assert other is not None and "2 other(s)" in other and "name" not in other


def test_the_achieved_real_time_factor_is_measured_between_reports() -> None:
    simulation = Simulation(SimulatorSettings.from_values(default_values()))
    report = DiagnosticsReport("drillstring_simulator", wall=10.0)
    for _ in range(50):
        simulation.step()
    values = _values(_status(report.build(_snapshot(simulation, 11.0)), "real time"))
    assert values["achieved_real_time_factor"] == "0.5"  # 0.5 s simulated in 1 s of wall
    assert values["achieved_publish_rate_hz_wall"] == "50"
    assert values["steps"] == "50"
