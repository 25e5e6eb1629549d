"""Command flood against the simulator node (issue 9): does it stay bounded and keep its pace?

Three processes on this machine (loopback DDS, discovery range LOCALHOST): the simulator
(its console module, real-time factor 1, 100 Hz), a flooder that publishes surface-torque
commands at ``--rate`` (default 10 kHz) for ``--seconds`` (default 60), and this process,
which subscribes to ``joint_states`` and ``/diagnostics`` and reads the simulator's RSS
from /proc. Two floods: into the running simulator, then into the paused one (resumed
after the flood). Printed, as ratios against this run's own baseline:

- publish rate of ``joint_states`` during and after each flood / before the first;
- RSS of the simulator at the end / before, and its peak / before;
- the largest ``queued_commands`` seen, and how the commands sent were accounted for
  (applied, dropped, lost as the node counts them, and never accounted for);
- with ``--rates``, a short flood at each rate and the fraction of commands that reached
  the node (the command rate it sustains).

    .venv/bin/python bench/bench_flood.py [--seconds 60] [--rate 10000] [--rates 1000 5000]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy starts
os.environ.setdefault("ROS_DOMAIN_ID", "118")

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from drillstring_twin.nodes.interface import (
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    SIMULATOR_NODE_NAME,
    STATE_QOS,
    SURFACE_TORQUE_TOPIC,
)

STARTUP_TIMEOUT_S = 120.0
BATCH_S = 1e-3
"""The flooder publishes the commands due every millisecond in one burst."""


def flood(rate: float, seconds: float) -> None:
    """The flooder process: publish at ``rate`` for ``seconds``; print what was sent (JSON)."""
    context = Context()
    rclpy.init(context=context)
    node = Node("bench_flooder", context=context)
    publisher = node.create_publisher(Float64, SURFACE_TORQUE_TOPIC, COMMAND_QOS)
    deadline = time.monotonic() + 60.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    message = Float64()
    sent = 0
    start = time.perf_counter()
    end = start + seconds
    while True:
        now = time.perf_counter()
        if now >= end:
            break
        due = int((now - start) * rate)
        while sent < due:
            message.data = 3000.0 + (sent % 1000)  # within the default limits
            publisher.publish(message)
            sent += 1
        time.sleep(BATCH_S)
    elapsed = time.perf_counter() - start
    print(json.dumps({"sent": sent, "seconds": elapsed}), flush=True)
    node.destroy_node()
    rclpy.shutdown(context=context)


def _rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


@dataclass
class Monitor:
    """This process's view of the simulator."""

    pid: int
    arrivals: list[float] = field(default_factory=list)
    diagnostics: dict[str, str] = field(default_factory=dict)
    max_queued: int = 0
    peak_rss: int = 0

    def on_joints(self, message: JointState) -> None:
        self.arrivals.append(time.perf_counter())

    def on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name.startswith(SIMULATOR_NODE_NAME):
                self.diagnostics.update({kv.key: kv.value for kv in status.values})
        self.max_queued = max(self.max_queued, int(self.diagnostics.get("queued_commands", 0)))

    def rate(self, since: float, until: float) -> float:
        """joint_states per wall second received in [since, until)."""
        count = sum(1 for t in self.arrivals if since <= t < until)
        return count / (until - since)

    def counter(self, key: str) -> int:
        return int(self.diagnostics.get(key, "0"))


class Bench:
    """The simulator process, this process's node and the helpers of the phases."""

    def __init__(self) -> None:
        self.process = subprocess.Popen([
            sys.executable, "-P", "-m", "drillstring_twin.nodes.simulator", "--ros-args",
            "-p", "initial_state:=rotating", "--log-level", "warn",
        ])  # fmt: skip
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("bench_flood", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.monitor = Monitor(self.process.pid)
        self.node.create_subscription(
            JointState, JOINT_STATES_TOPIC, self.monitor.on_joints, STATE_QOS
        )
        self.node.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self.monitor.on_diagnostics, DIAGNOSTICS_QOS
        )
        self.pause_client = self.node.create_client(SetBool, f"/{SIMULATOR_NODE_NAME}/pause")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
            self.monitor.peak_rss = max(self.monitor.peak_rss, _rss_kib(self.process.pid))

    def wait_started(self) -> None:
        end = time.monotonic() + STARTUP_TIMEOUT_S
        while not self.monitor.arrivals or not self.monitor.diagnostics:
            if time.monotonic() > end or self.process.poll() is not None:
                raise RuntimeError("the simulator did not start")
            self.executor.spin_once(timeout_sec=0.05)

    def pause(self, paused: bool) -> None:
        if not self.pause_client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError("no pause service")
        future = self.pause_client.call_async(SetBool.Request(data=paused))
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)

    def flood(self, rate: float, seconds: float) -> dict[str, float]:
        """Run a flooder process while spinning; return what it sent."""
        flooder = subprocess.Popen(
            [sys.executable, "-P", __file__, "--flooder", "--rate", str(rate),
             "--seconds", str(seconds)],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        while flooder.poll() is None:
            self.spin_for(0.1)
        output = flooder.communicate()[0]
        return dict(json.loads(output.strip().splitlines()[-1]))

    def close(self) -> None:
        self.process.send_signal(signal.SIGINT)
        self.process.wait(timeout=20)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _accounting(bench: Bench, before: dict[str, int], sent: int) -> str:
    m = bench.monitor
    delta = {k: m.counter(k) - v for k, v in before.items()}
    received = delta["applied_commands"] + delta["dropped_commands"] + m.counter(
        "queued_commands"
    )
    unaccounted = sent - received - delta["lost_commands"]
    return (
        f"sent {sent}: received {received} ({received / sent:.3f}; applied "
        f"{delta['applied_commands']}, dropped {delta['dropped_commands']}), counted lost "
        f"{delta['lost_commands']} ({delta['lost_commands'] / sent:.3f}: sequence gaps "
        f"{delta['lost_sequence_gaps']}, message_lost events {delta['lost_qos_events']}), "
        "never accounted "
        f"for {unaccounted} ({unaccounted / sent:.3f})"
    )


_KEYS = (
    "applied_commands", "dropped_commands", "lost_commands", "lost_sequence_gaps",
    "lost_qos_events",
)


def run_phase(bench: Bench, label: str, rate: float, seconds: float, baseline: float) -> None:
    """A flood into the running or paused simulator, and the state afterwards."""
    m = bench.monitor
    paused = label == "paused"
    bench.spin_for(1.5)  # a fresh /diagnostics
    before = {k: m.counter(k) for k in _KEYS}
    rss_before = _rss_kib(bench.process.pid)
    m.peak_rss, m.max_queued = rss_before, 0
    if paused:
        bench.pause(True)
    start = time.perf_counter()
    sent = bench.flood(rate, seconds)
    stop = time.perf_counter()
    during = m.rate(start + 1.0, stop)
    if paused:
        bench.spin_for(1.5)  # the paused queue as the next /diagnostics reports it
        queued_paused = m.max_queued
        bench.pause(False)
    bench.spin_for(2.0)
    settled = time.perf_counter()
    bench.spin_for(5.0)
    after = m.rate(settled, time.perf_counter())
    rss_after = _rss_kib(bench.process.pid)
    print(f"flood into the {label} simulator: {sent['sent']} commands in "
          f"{sent['seconds']:.1f} s ({sent['sent'] / sent['seconds']:.0f} /s requested {rate:g})")
    if not paused:
        print(f"  joint_states rate during flood / before   {during / baseline:6.3f}")
    print(f"  joint_states rate after flood / before    {after / baseline:6.3f}")
    print(f"  RSS after / before                        {rss_after / rss_before:6.3f} "
          f"(peak / before {m.peak_rss / rss_before:.3f}; {rss_before / 1024:.0f} MiB before)")
    if paused:
        print(f"  largest queue while paused                {queued_paused}")
    print(f"  largest queue reported                    {m.max_queued}")
    print(f"  {_accounting(bench, before, int(sent['sent']))}")
    print(f"  command latency p50/p99/max ms (node)     {m.diagnostics['command_latency_p50_ms']}"
          f" / {m.diagnostics['command_latency_p99_ms']} / "
          f"{m.diagnostics['command_latency_max_ms']}")


def run_rates(bench: Bench, rates: list[float], seconds: float) -> None:
    """Short floods at each rate: the fraction of commands that reached the node."""
    print(f"sustained command rate ({seconds:g} s per rate, running simulator):")
    for rate in rates:
        bench.spin_for(1.5)
        before = {k: bench.monitor.counter(k) for k in _KEYS}
        sent = bench.flood(rate, seconds)
        bench.spin_for(1.5)
        print(f"  {rate:8.0f} /s  {_accounting(bench, before, int(sent['sent']))}")


def main() -> None:
    """Parse the options; run the flooder, or the whole benchmark."""
    parser = argparse.ArgumentParser(description="command flood against the simulator")
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each flood")
    parser.add_argument("--rate", type=float, default=10000.0, help="commands per second")
    parser.add_argument("--rates", type=float, nargs="*", default=[],
                        help="also measure the delivered fraction at these rates (5 s each)")
    parser.add_argument("--flooder", action="store_true", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.flooder:
        flood(options.rate, options.seconds)
        return
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}, "
          f"{os.cpu_count()} cores; simulator at real-time factor 1, 100 Hz")
    bench = Bench()
    try:
        bench.wait_started()
        bench.spin_for(3.0)  # warm up
        start = time.perf_counter()
        bench.spin_for(5.0)
        baseline = bench.monitor.rate(start, time.perf_counter())
        print(f"baseline joint_states rate {baseline:.1f} /s (requested 100)")
        run_phase(bench, "running", options.rate, options.seconds, baseline)
        run_phase(bench, "paused", options.rate, options.seconds, baseline)
        if options.rates:
            run_rates(bench, options.rates, 5.0)
    finally:
        bench.close()


if __name__ == "__main__":
    main()
