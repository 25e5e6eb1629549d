"""Load for the recorder: numbered messages on the twin's topics, paced by absolute deadlines.

Every message carries its sequence number (``header.frame_id`` of stamped messages, the
value of ``Float64`` commands, the ``/clock`` time in ms, the regime index in a cycle), so
a bag can be checked for completeness. Waits until every topic has a subscriber, prints a
JSON line with the start time, publishes for ``--duration`` seconds, and prints a JSON
line with the number of messages published per topic and the achieved rates. Used by
test/test_recorder.py and bench/bench_recorder.py; QoS as the simulator offers it
(drillstring_twin.nodes.interface).

    python bench/load_publisher.py --rate 1000 --joint-topics 1 --twin-topics --duration 3
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from drillstring_twin.nodes import interface

REGIME_CYCLE = ("transient", "constant_rotation", "stick_slip", "bit_sticking")
SLOW_RATE_HZ = 1.0  # regime and /diagnostics
COMMAND_RATE_HZ = 10.0


class _Stream:
    """One topic: a publisher, its rate and a message factory from the sequence number."""

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: Any, rate_hz: float,
                 make: Any) -> None:  # fmt: skip
        self.publisher = node.create_publisher(msg_type, topic, qos)
        self.topic = node.resolve_topic_name(topic)
        self.period = 1.0 / rate_hz
        self.make = make
        self.count = 0

    def publish_due(self, elapsed: float) -> None:
        while self.count * self.period <= elapsed:
            self.publisher.publish(self.make(self.count))
            self.count += 1


def _stamp(seconds: float) -> Time:
    sec, nanosec = divmod(round(seconds * 1e9), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _streams(node: Node, args: argparse.Namespace) -> list[_Stream]:
    # the simulator's joint names (drillstring_twin.model.disk_names, not imported: numba
    # would add seconds to the start-up)
    names = ["rotary_table", *(f"pipe_{i}" for i in range(1, args.n_pipes + 1)), "collar", "bit"]
    values = [0.1 * i for i in range(len(names))]

    def joint_state(seq: int) -> JointState:
        message = JointState(name=names, position=values, velocity=values, effort=values)
        message.header.stamp = _stamp(seq / args.rate)
        message.header.frame_id = str(seq)
        return message

    topics = (
        [interface.JOINT_STATES_TOPIC]
        if args.joint_topics == 1
        else [
            f"load_{k}/{interface.JOINT_STATES_TOPIC}"
            for k in range(args.first_topic, args.first_topic + args.joint_topics)
        ]
    )
    streams = [
        _Stream(node, JointState, t, interface.STATE_QOS, args.rate, joint_state) for t in topics
    ]
    if args.twin_topics:

        def wrench(seq: int) -> WrenchStamped:
            message = WrenchStamped()
            message.header.stamp = _stamp(seq / args.rate)
            message.header.frame_id = str(seq)
            message.wrench.force.z = 27692.2
            message.wrench.torque.z = 1000.0
            return message

        def diagnostics(seq: int) -> DiagnosticArray:
            message = DiagnosticArray()
            message.header.frame_id = str(seq)
            return message

        streams += [
            _Stream(node, WrenchStamped, interface.BIT_TORQUE_TOPIC, interface.STATE_QOS,
                    args.rate, wrench),
            _Stream(node, Clock, interface.CLOCK_TOPIC, interface.CLOCK_QOS, args.rate,
                    lambda seq: Clock(clock=_stamp(seq / 1000.0))),
            _Stream(node, String, interface.REGIME_TOPIC, interface.LATCHED_QOS, SLOW_RATE_HZ,
                    lambda seq: String(data=REGIME_CYCLE[seq % len(REGIME_CYCLE)])),
            _Stream(node, DiagnosticArray, interface.DIAGNOSTICS_TOPIC,
                    interface.DIAGNOSTICS_QOS, SLOW_RATE_HZ, diagnostics),
            _Stream(node, Float64, interface.SURFACE_TORQUE_TOPIC, interface.COMMAND_QOS,
                    COMMAND_RATE_HZ, lambda seq: Float64(data=float(seq))),
            _Stream(node, Float64, interface.WOB_TOPIC, interface.COMMAND_QOS,
                    COMMAND_RATE_HZ, lambda seq: Float64(data=float(seq))),
        ]  # fmt: skip
    return streams


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="Hz per joint_states topic")
    parser.add_argument("--joint-topics", type=int, default=1, help="number of JointState topics")
    parser.add_argument("--first-topic", type=int, default=0, help="k of the first load_k topic")
    parser.add_argument("--n-pipes", type=int, default=10, help="pipes (joints = n + 3)")
    parser.add_argument("--twin-topics", action="store_true", help="also the twin's other topics")
    parser.add_argument("--duration", type=float, default=3.0, help="seconds of publishing")
    parser.add_argument("--wait", type=float, default=30.0, help="seconds to wait for subscribers")
    parser.add_argument("--tick", type=float, default=1e-3, help="pacing period in seconds")
    args = parser.parse_args()
    rclpy.init()
    node = Node("load_publisher")
    streams = _streams(node, args)
    deadline = time.monotonic() + args.wait
    while not all(s.publisher.get_subscription_count() > 0 for s in streams):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber on every topic"}), flush=True)
            return 1
        time.sleep(0.01)
    start_ns = time.time_ns()
    start = time.perf_counter()
    print(json.dumps({"started_ns": start_ns}), flush=True)
    tick = 0
    while True:
        elapsed = time.perf_counter() - start
        if elapsed >= args.duration:
            break
        for stream in streams:
            stream.publish_due(elapsed)
        tick += 1
        pause = start + tick * args.tick - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
    elapsed = time.perf_counter() - start
    time.sleep(0.5)  # let reliable delivery finish before the publishers go away
    print(json.dumps({
        "start_ns": start_ns,
        "elapsed_s": elapsed,
        "counts": {s.topic: s.count for s in streams},
        "rates_hz": {s.topic: s.count / elapsed for s in streams},
    }), flush=True)  # fmt: skip
    node.destroy_node()  # type: ignore[no-untyped-call]
    try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
