"""Benchmark of the advisor's look-ahead running beside a real-time twin (issue 13).

The simulator (10 pipes, real-time factor 1, torque 168 and WOB 245 in the paper's units:
stick-slip from rest, inside the tristable window of Fig. 8) and the advisor run as their
own processes, the advisor once with ``lookahead`` on and once off. This process listens
for ``--seconds`` of wall time and sends WOB commands (alternating between two values
inside the window, one every 0.2 s) to time the advisory. Printed per run:

- ``advisor/prediction`` messages per wall second, and new predictions per wall second
  (the ``predictions`` counter), with their ``compute_ms`` (p50 / p99);
- the age of the predicted state on arrival (the twin's ``/clock`` minus ``state_time_s``);
- the advisory's latency after a WOB command (p50 / p99 ms) and the simulator's pacing
  lateness p99 (its ``/diagnostics``), each as a ratio of the run with the look-ahead to
  the run without it (1.0: the look-ahead costs the twin and the advisory nothing).

    .venv/bin/python bench/bench_lookahead.py [--seconds 20] [--json -]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from typing import Any

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # before rclpy starts
os.environ.setdefault("ROS_DOMAIN_ID", "133")

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from drillstring_twin.model import SIScale
from drillstring_twin.nodes.interface import (
    ADVISORY_TOPIC,
    CLOCK_QOS,
    CLOCK_TOPIC,
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    DIAGNOSTICS_TOPIC,
    LATCHED_QOS,
    PREDICTION_TOPIC,
    WOB_TOPIC,
)
from drillstring_twin.resources import config_file

SCALE = SIScale()
TORQUE_NM = SCALE.torque_to_si(168.0)
WOB_N = SCALE.wob_to_si(245.0)
PROBE_WOBS = (SCALE.wob_to_si(244.0), SCALE.wob_to_si(244.5))


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _process(module: str, *parameters: str) -> subprocess.Popen[bytes]:
    arguments = [sys.executable, "-P", "-m", f"drillstring_twin.nodes.{module}", "--ros-args",
                 "--params-file", str(config_file("simulator.yaml")), "--log-level", "error"]
    for parameter in parameters:
        arguments += ["-p", parameter]
    return subprocess.Popen(arguments, env=dict(os.environ), stdout=subprocess.DEVNULL)


def run(lookahead: bool, seconds: float) -> dict[str, Any]:
    """One run (module docstring); the measured values."""
    common = ("n_pipes:=10", f"initial_surface_torque_nm:={TORQUE_NM!r}",
              f"initial_wob_n:={WOB_N!r}")
    simulator = _process("simulator", *common, "initial_state:=rest", "real_time_factor:=1.0")
    advisor = _process("advisor", *common, f"lookahead:={'true' if lookahead else 'false'}")
    context = Context()
    rclpy.init(context=context)
    node = Node("lookahead_bench", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    twin_time = [float("nan")]
    predictions: list[tuple[float, dict[str, str]]] = []
    advisories: dict[str, float] = {}
    lateness: list[float] = []

    def on_prediction(message: DiagnosticArray) -> None:
        values = {kv.key: kv.value for kv in message.status[0].values}
        predictions.append((twin_time[0], values))

    def on_advisory(message: DiagnosticArray) -> None:
        values = {kv.key: kv.value for kv in message.status[0].values}
        advisories.setdefault(values.get("wob_n", ""), time.perf_counter())

    def on_diagnostics(message: DiagnosticArray) -> None:
        for status in message.status:
            for kv in status.values:
                if kv.key == "lateness_p99_ms":
                    lateness.append(float(kv.value))

    def on_clock(message: Clock) -> None:
        twin_time[0] = message.clock.sec + 1e-9 * message.clock.nanosec

    node.create_subscription(DiagnosticArray, PREDICTION_TOPIC, on_prediction, DIAGNOSTICS_QOS)
    node.create_subscription(DiagnosticArray, ADVISORY_TOPIC, on_advisory, LATCHED_QOS)
    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diagnostics, DIAGNOSTICS_QOS)
    node.create_subscription(Clock, CLOCK_TOPIC, on_clock, CLOCK_QOS)
    wob_pub = node.create_publisher(Float64, WOB_TOPIC, COMMAND_QOS)
    latencies = []
    try:
        deadline = time.monotonic() + 30.0
        while wob_pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        start = time.monotonic()
        sent: dict[str, float] = {}
        k = 0
        while time.monotonic() - start < seconds:
            wob = PROBE_WOBS[k % 2] + 1e-3 * k  # a new value every time (never coalesced)
            key = f"{wob:.9g}"
            sent[key] = time.perf_counter()
            wob_pub.publish(Float64(data=wob))
            k += 1
            until = time.monotonic() + 0.2
            while time.monotonic() < until:
                executor.spin_once(timeout_sec=0.005)
        latencies = [1e3 * (advisories[key] - t) for key, t in sent.items() if key in advisories]
        elapsed = time.monotonic() - start
    finally:
        for process in (advisor, simulator):
            process.send_signal(signal.SIGINT)
        for process in (advisor, simulator):
            process.wait(timeout=15)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    made = [int(v["predictions"]) for _, v in predictions if v.get("predictions", "0") != "0"]
    computed = [float(v["compute_ms"]) for _, v in predictions if "compute_ms" in v]
    ages = [t - float(v["state_time_s"]) for t, v in predictions if "state_time_s" in v]
    return {
        "lookahead": lookahead,
        "prediction_messages_per_s": len(predictions) / elapsed,
        "new_predictions_per_s": (max(made) - min(made)) / elapsed if made else 0.0,
        "compute_ms_p50_p99": list(np.percentile(computed, [50, 99])) if computed else None,
        "state_age_s_p50": float(np.median(ages)) if ages else None,
        "advisory_latency_ms_p50_p99": list(np.percentile(latencies, [50, 99])),
        "simulator_lateness_p99_ms": lateness[-1] if lateness else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON ('-': stdout)")
    options = parser.parse_args()
    _log(f"load average before: {os.getloadavg()}")
    runs = [run(True, options.seconds), run(False, options.seconds)]
    on, off = runs
    ratios = {
        "advisory_latency_p99": on["advisory_latency_ms_p50_p99"][1]
        / off["advisory_latency_ms_p50_p99"][1],
        "simulator_lateness_p99": (on["simulator_lateness_p99_ms"] or float("nan"))
        / (off["simulator_lateness_p99_ms"] or float("nan")),
    }
    for result in runs:
        _log(json.dumps(result))
    _log(f"with / without the look-ahead: advisory latency p99 "
         f"{ratios['advisory_latency_p99']:.2f}x, simulator lateness p99 "
         f"{ratios['simulator_lateness_p99']:.2f}x")
    _log(f"load average after: {os.getloadavg()}")
    if options.json:
        text = json.dumps({"runs": runs, "ratios": ratios}, indent=2)
        if options.json == "-":
            print(text)
        else:
            with open(options.json, "w", encoding="utf-8") as file:
                file.write(text + "\n")


if __name__ == "__main__":
    main()
