"""Benchmark of the simulator node's real-time behaviour (issue 3).

For each real-time factor the simulator runs as its own process (n = 10 pipes, publishing
at 100 Hz of simulated time); this process subscribes to ``joint_states`` and
``/diagnostics`` and publishes surface-torque commands a few times a second, each with a
unique value, to time how long a command takes to show up in the published state (the
rotary table's effort is the applied torque). Printed per factor:

- achieved publish rate (wall Hz, at the subscriber and as the node reports it) and its
  deviation from the requested rate;
- period jitter: |arrival interval - nominal period| at the subscriber, p50/p99/max, and
  the node's own lateness against its deadlines (p50/p99/max);
- messages lost (gaps in the stamps);
- command-to-state latency: end to end (publish here -> first state reflecting it here)
  and as the node measures it (arrival -> publication), p50/p99/max;
- the node's command counters (applied, dropped from its bounded queue, lost in the
  middleware); bench/bench_flood.py floods it;
- CPU share of the simulator process (percent of one core) and of this process.

Targets (issue 3): rate within 0.5 % and p99 jitter under 2 ms at factors 1 and 10.

    .venv/bin/python bench/bench_simulator.py [--factors 1 10 100] [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy starts
os.environ.setdefault("ROS_DOMAIN_ID", "119")

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from drillstring_twin.nodes.interface import COMMAND_QOS, DIAGNOSTICS_QOS, STATE_QOS

TICKS_PER_SECOND = os.sysconf("SC_CLK_TCK")


def _cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process, from /proc."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_SECOND


@dataclass
class Recording:
    """What the subscriber saw."""

    arrivals: list[float] = field(default_factory=list)
    stamps: list[float] = field(default_factory=list)
    efforts: list[float] = field(default_factory=list)
    diagnostics: dict[str, str] = field(default_factory=dict)


def _percentiles(values: np.ndarray) -> str:
    if values.size == 0:
        return "     n/a"
    p50, p99 = np.percentile(values, [50, 99])
    return f"{p50:7.3f} / {p99:7.3f} / {values.max():7.3f}"


def run_factor(factor: float, seconds: float, n_pipes: int, rate_hz: float) -> None:
    """Run the simulator at ``factor`` and print the measurements."""
    command = [
        sys.executable, "-P", "-m", "drillstring_twin.nodes.simulator", "--ros-args",
        "-p", f"n_pipes:={n_pipes}", "-p", f"publish_rate_hz:={float(rate_hz)!r}",
        "-p", f"real_time_factor:={float(factor)!r}", "-p", "initial_state:=rotating",
        "--log-level", "warn",
    ]
    process = subprocess.Popen(command)
    context = Context()
    rclpy.init(context=context)
    node = Node("bench_simulator", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    recording = Recording()

    def on_joints(message: JointState) -> None:
        recording.arrivals.append(time.perf_counter())
        recording.stamps.append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)
        recording.efforts.append(message.effort[0])

    def on_diagnostics(message: DiagnosticArray) -> None:
        for status in message.status:
            recording.diagnostics.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(JointState, "joint_states", on_joints, STATE_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, DIAGNOSTICS_QOS)
    torque = node.create_publisher(Float64, "cmd/surface_torque", COMMAND_QOS)
    try:
        deadline = time.monotonic() + 120.0
        while not recording.arrivals or torque.get_subscription_count() == 0:
            if time.monotonic() > deadline or process.poll() is not None:
                raise RuntimeError("the simulator did not start")
            executor.spin_once(timeout_sec=0.05)
        warm_up_end = time.monotonic() + 3.0
        while time.monotonic() < warm_up_end:
            executor.spin_once(timeout_sec=0.01)
        recording.arrivals.clear()
        recording.stamps.clear()
        recording.efforts.clear()
        sent: dict[float, float] = {}
        cpu0, wall0, own0 = _cpu_seconds(process.pid), time.perf_counter(), time.process_time()
        next_command = wall0 + 0.1
        end = wall0 + seconds
        k = 0
        while time.perf_counter() < end:
            now = time.perf_counter()
            if now >= next_command:
                k += 1
                value = 3191.2 + 0.001 * k
                sent[value] = time.perf_counter()
                torque.publish(Float64(data=value))
                next_command = now + 0.2 + 0.05 * (k % 3)  # not locked to the step phase
            executor.spin_once(timeout_sec=0.002)
        wall = time.perf_counter() - wall0
        cpu = _cpu_seconds(process.pid) - cpu0
        own = time.process_time() - own0
        diagnostics_until = time.monotonic() + 1.5
        while time.monotonic() < diagnostics_until:
            executor.spin_once(timeout_sec=0.05)
    finally:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=20)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)

    arrivals = np.array(recording.arrivals)
    stamps = np.array(recording.stamps)
    period_wall = 1.0 / (rate_hz * factor)
    requested = rate_hz * factor
    achieved = (arrivals.size - 1) / (arrivals[-1] - arrivals[0])
    jitter_ms = 1e3 * np.abs(np.diff(arrivals) - period_wall)
    expected_count = round((stamps[-1] - stamps[0]) * rate_hz) + 1
    lost = expected_count - stamps.size
    first_seen: dict[float, float] = {}
    for arrival, effort in zip(recording.arrivals, recording.efforts, strict=True):
        first_seen.setdefault(effort, arrival)
    latency_ms = np.array(
        [1e3 * (first_seen[v] - t) for v, t in sent.items() if v in first_seen]
    )
    d = recording.diagnostics
    print(f"real-time factor {factor:g}: requested {requested:g} Hz wall, {seconds:g} s")
    print(
        f"  achieved rate      {achieved:10.2f} Hz at the subscriber "
        f"({100 * (achieved / requested - 1):+.3f} %), node reports "
        f"{float(d.get('achieved_publish_rate_hz_wall', 'nan')):.2f} Hz, real-time factor "
        f"{float(d.get('achieved_real_time_factor', 'nan')):.4g}"
    )
    print(f"  period jitter ms   p50/p99/max {_percentiles(jitter_ms)}  (subscriber)")
    print(
        f"  node lateness ms   p50/p99/max {float(d.get('lateness_p50_ms', 'nan')):7.3f} / "
        f"{float(d.get('lateness_p99_ms', 'nan')):7.3f} / "
        f"{float(d.get('lateness_max_ms', 'nan')):7.3f}; overruns {d.get('step_overruns')}, "
        f"resyncs {d.get('resyncs')}"
    )
    print(f"  messages lost      {lost} of {expected_count}")
    print(
        f"  command latency ms p50/p99/max {_percentiles(latency_ms)}  end to end "
        f"({latency_ms.size} of {len(sent)} seen); node: "
        f"{float(d.get('command_latency_p50_ms', 'nan')):.3f} / "
        f"{float(d.get('command_latency_p99_ms', 'nan')):.3f} / "
        f"{float(d.get('command_latency_max_ms', 'nan')):.3f}"
    )
    print(
        f"  commands (node)    applied {d.get('applied_commands')}, dropped "
        f"{d.get('dropped_commands')}, lost {d.get('lost_commands')}, queued at the end "
        f"{d.get('queued_commands')}"
    )
    print(
        f"  CPU share          simulator {100 * cpu / wall:5.1f} % of a core, "
        f"benchmark {100 * own / wall:5.1f} %"
    )


def main() -> None:
    """Parse the options, run every factor."""
    parser = argparse.ArgumentParser(description="simulator node real-time benchmark")
    parser.add_argument("--factors", type=float, nargs="+", default=[1.0, 10.0, 100.0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured wall seconds")
    parser.add_argument("--n-pipes", type=int, default=10)
    parser.add_argument("--rate", type=float, default=100.0, help="publish rate, simulated Hz")
    options = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}, "
          f"{os.cpu_count()} cores, n = {options.n_pipes}, {options.rate:g} Hz simulated")
    for factor in options.factors:
        run_factor(factor, options.seconds, options.n_pipes, options.rate)


if __name__ == "__main__":
    main()
