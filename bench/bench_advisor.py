"""Benchmark of the advisor's latency: command change -> advisory reflecting it (issue 5).

The advisor runs as its own process (the installed boundary files, the simulator's
``config/simulator.yaml``). This process tells it the pipe count (one ``joint_states``
message), then publishes surface-torque commands, each with a new value and each after
the previous advisory arrived (so that none is coalesced), and times from ``publish`` to
the arrival of the advisory whose ``surface_torque_nm`` is that value. The values sweep
across the regions of the plane (monostable rotation, bistable, tristable, sticking), so
every kind of assessment is timed. Before that it publishes the simulator's default
model parameters on /diagnostics (as the twin does), so the advisor takes the path it takes
with a twin: the parameters checked and matching. Printed per pipe count (10 is a shipped
file, 3 is interpolated): p50/p99/max end-to-end latency in ms (DDS both ways included),
the time of the advice alone (``analysis.advice.advise`` in this process), and the ratio
of the end-to-end p50 to that baseline (how much of the latency is transport and node).

Target (issue 5): under 10 ms.

    .venv/bin/python bench/bench_advisor.py [--changes 200] [--pipes 1 3 10]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy starts
os.environ.setdefault("ROS_DOMAIN_ID", "132")

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from drillstring_twin.analysis.advice import (
    AdviceSettings,
    BoundaryLibrary,
    Command,
    advise,
    twin_model_check,
)
from drillstring_twin.analysis.twin_inputs import PipeCountTracker
from drillstring_twin.model import ModelParameters, SIScale, disk_names
from drillstring_twin.nodes.interface import (
    ADVISORY_TOPIC,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    MODEL_STATUS_NAME,
    SIMULATOR_NODE_NAME,
    STATE_QOS,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from drillstring_twin.nodes.simulator_settings import SimulatorSettings, default_values
from drillstring_twin.resources import config_file

PROBE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
WOB_N = 27692.2


def _percentiles(values: np.ndarray) -> str:
    p50, p99 = np.percentile(values, [50, 99])
    return f"{p50:6.2f} / {p99:6.2f} / {values.max():6.2f} ms"


def _torques(count: int) -> list[float]:
    """Distinct torques sweeping 2500..4000 N m at 27.7 kN (sticking to monostable)."""
    sweep = np.linspace(2500.0, 4000.0, count)
    return [float(v) for v in sweep]


def _model_values() -> dict[str, str]:
    """What the simulator on its defaults publishes as its model parameters."""
    settings = SimulatorSettings.from_values(default_values())
    return {name: repr(value) for name, value in settings.model_values().items()}


def assessment_times(n_pipes: int, torques: list[float]) -> np.ndarray:
    """Milliseconds per ``advise`` call in this process, for the same commands."""
    library = BoundaryLibrary(config_file("boundaries"), ModelParameters())
    scale, settings = SIScale(), AdviceSettings()
    twin = twin_model_check(_model_values(), "bench", scale, library)
    pipes = PipeCountTracker()
    pipes.observe(disk_names(n_pipes))
    library.select(n_pipes)  # (the node caches it too)
    times = []
    for torque in torques:
        start = time.perf_counter()
        advise(library, twin, pipes, scale, settings, Command(torque, WOB_N), "stick_slip")
        times.append(1e3 * (time.perf_counter() - start))
    return np.array(times)


def measure(n_pipes: int, changes: int) -> np.ndarray:
    """End-to-end latencies (ms) of ``changes`` command changes with ``n_pipes`` pipes."""
    advisor = subprocess.Popen(
        [sys.executable, "-P", "-m", "drillstring_twin.nodes.advisor", "--ros-args",
         "--params-file", str(config_file("simulator.yaml")), "--log-level", "error"],
        env=dict(os.environ), stdout=subprocess.DEVNULL,  # (its exit report)
    )
    context = Context()
    rclpy.init(context=context)
    node = Node("advisor_bench", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    arrivals: dict[str, float] = {}

    def on_advisory(message: DiagnosticArray) -> None:
        values = {kv.key: kv.value for kv in message.status[0].values}
        arrivals.setdefault(values["surface_torque_nm"], time.perf_counter())
        arrivals.setdefault(f"n={values['n_pipes']}", time.perf_counter())
        arrivals.setdefault(f"twin={values['twin_model_parameters']}", time.perf_counter())

    node.create_subscription(DiagnosticArray, ADVISORY_TOPIC, on_advisory, PROBE_QOS)
    torque_pub = node.create_publisher(Float64, SURFACE_TORQUE_TOPIC, COMMAND_QOS)
    joints_pub = node.create_publisher(JointState, JOINT_STATES_TOPIC, STATE_QOS)
    wob_pub = node.create_publisher(Float64, WOB_TOPIC, COMMAND_QOS)
    diagnostics_pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
    model_status = DiagnosticArray(status=[DiagnosticStatus(
        name=f"{SIMULATOR_NODE_NAME}: {MODEL_STATUS_NAME}",
        values=[KeyValue(key=k, value=v) for k, v in _model_values().items()],
    )])

    def spin_until(condition: object, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():  # type: ignore[operator]
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.001)
        return True

    latencies = []
    try:
        assert spin_until(lambda: torque_pub.get_subscription_count() > 0
                          and joints_pub.get_subscription_count() > 0, 30.0), "no advisor"
        for _ in range(100):  # as the simulator does, until the advisor has matched
            joints_pub.publish(JointState(name=disk_names(n_pipes)))
            if spin_until(lambda: f"n={n_pipes}" in arrivals, 0.1):
                break
        assert f"n={n_pipes}" in arrivals, "the advisor did not take the pipe count"
        for _ in range(100):
            diagnostics_pub.publish(model_status)
            if spin_until(lambda: "twin=match" in arrivals, 0.1):
                break
        assert "twin=match" in arrivals, "the advisor did not take the model parameters"
        wob_pub.publish(Float64(data=WOB_N))
        time.sleep(0.05)
        for torque in _torques(changes):
            key = f"{torque:.9g}"
            sent = time.perf_counter()
            torque_pub.publish(Float64(data=torque))
            assert spin_until(lambda k=key: k in arrivals, 5.0), f"no advisory for {key}"
            latencies.append(1e3 * (arrivals[key] - sent))
            spin_until(lambda: False, 0.015)  # keep changes apart (no coalescing)
    finally:
        advisor.send_signal(signal.SIGINT)
        advisor.wait(timeout=10)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return np.array(latencies)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=200)
    parser.add_argument("--pipes", type=int, nargs="+", default=[1, 3, 10])
    options = parser.parse_args()
    print(f"load average before: {os.getloadavg()}")
    print("pipes  end-to-end p50 / p99 / max           advise() alone p50 / p99 / max"
          "      e2e/alone p50")
    for n_pipes in options.pipes:
        latencies = measure(n_pipes, options.changes)
        alone = assessment_times(n_pipes, _torques(options.changes))
        ratio = np.percentile(latencies, 50) / np.percentile(alone, 50)
        verdict = "OK" if np.percentile(latencies, 99) < 10.0 else "ABOVE TARGET"
        print(f"{n_pipes:5d}  {_percentiles(latencies)}   {_percentiles(alone)}   "
              f"{ratio:6.1f}x  (p99 target < 10 ms: {verdict})")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
