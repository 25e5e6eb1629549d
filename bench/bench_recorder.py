"""Sustained recording rate and loss of the ``recorder`` at 1, 5 and 20 kHz aggregate.

Each case runs bench/load_publisher.py with K JointState topics (n = 10, 13 joints) at
1 kHz each (K = 1, 5, 20; up to 10 topics per publisher process, each paced with absolute
deadlines) and the recorder on them as separate processes, for --duration seconds.
Printed per case: the rate actually published, the rate recorded, messages lost
(published, not in the bag), gaps (numbers missing below the highest recorded one, plus
duplicates: loss in mid-stream, not at the end), the recorder's CPU
share of one core, its CPU per recorded message and the bag's size.

Each case runs on both receive paths of the recorder (``--paths``): ``internal`` (the
default: queues drained on a timer through rclpy's semi-internal ``take_message``) and
``public`` (``drain_queues:=false``: one executor callback per message, public API); the
last column is the public path's CPU per message over the internal one's (same run).

    ROS_DOMAIN_ID=123 .venv/bin/python bench/bench_recorder.py --duration 10
    ROS_DOMAIN_ID=123 .venv/bin/python bench/bench_recorder.py --topics 20 --compression none
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from drillstring_twin.bags import RecorderProcess

HERE = Path(__file__).resolve().parent
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
TOPICS_PER_PUBLISHER = 10
"""One Python publisher process manages about 16 kHz here: 20 kHz takes two."""


def _cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def _recorder_pid(bag: Path) -> int:
    """The pid of the recorder writing ``bag`` (found through its open MCAP file)."""
    target = str(next(bag.glob("*.mcap")).resolve())
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if any(os.readlink(fd) == target for fd in (proc / "fd").iterdir()):
                return int(proc.name)
        except OSError:
            continue
    raise RuntimeError(f"no process has {target} open")


def _sequence_check(bag: Path) -> tuple[dict[str, int], int]:
    """Messages per topic in the bag, and duplicated or out-of-order sequence numbers."""
    counts: dict[str, int] = {}
    seen: dict[str, set[int]] = {}
    bad = 0
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            seq = int(reader.deserialize(raw, connection.msgtype).header.frame_id)
            numbers = seen.setdefault(connection.topic, set())
            bad += seq in numbers
            numbers.add(seq)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    gaps = sum(max(s) + 1 - len(s) for s in seen.values())
    return counts, bad + gaps


def _start_publisher(topics: int, first_topic: int, duration: float) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(HERE / "load_publisher.py"), "--rate", "1000",
         "--joint-topics", str(topics), "--first-topic", str(first_topic),
         "--duration", str(duration)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip


PATHS = {"internal": [], "public": ["-p", "drain_queues:=false"]}
"""The recorder's receive paths and the arguments that select them."""


def run_case(
    topics: int, duration: float, compression: str, path: str, work: Path
) -> dict[str, Any]:
    bag = work / f"bench_{topics}k_{compression}_{path}"
    names = ["joint_states"] if topics == 1 else [f"load_{k}/joint_states" for k in range(topics)]
    log = (work / f"{bag.name}.log").open("wb")
    shares = [
        min(TOPICS_PER_PUBLISHER, topics - first)
        for first in range(0, topics, TOPICS_PER_PUBLISHER)
    ]
    with RecorderProcess(
        bag, topics=names, compression=compression, ros_args=PATHS[path], log=log
    ):
        publishers = [
            _start_publisher(share, TOPICS_PER_PUBLISHER * i, duration)
            for i, share in enumerate(shares)
        ]
        for publisher in publishers:
            assert publisher.stdout is not None
            json.loads(publisher.stdout.readline())  # started
        pid = _recorder_pid(bag)
        cpu_start, wall_start = _cpu_seconds(pid), time.perf_counter()
        reports = [json.loads(p.stdout.readline()) for p in publishers if p.stdout is not None]
        cpu = (_cpu_seconds(pid) - cpu_start) / (time.perf_counter() - wall_start)
        for publisher in publishers:
            publisher.wait(30)
    log.close()
    recorded, sequence_errors = _sequence_check(bag)
    published = sum(sum(report["counts"].values()) for report in reports)
    elapsed = max(report["elapsed_s"] for report in reports)
    kept = sum(recorded.values())
    return {
        "topics": topics,
        "compression": compression,
        "published_hz": published / elapsed,
        "recorded_hz": kept / elapsed,
        "published": published,
        "lost": published - kept,
        "sequence_errors": sequence_errors,
        "recorder_cpu": cpu,
        "cpu_per_message_us": 1e6 * cpu * elapsed / max(kept, 1),
        "bag_mib": sum(f.stat().st_size for f in bag.iterdir()) / 2**20,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per case")
    parser.add_argument("--topics", type=int, nargs="+", default=[1, 5, 20])
    parser.add_argument("--compression", nargs="+", default=["none", "zstd"])
    parser.add_argument("--paths", nargs="+", default=list(PATHS), choices=list(PATHS))
    args = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores shared with others)")
    print(f"{'aggregate':>9} {'comp':>5} {'path':>8} {'published':>12} {'recorded':>12} "
          f"{'lost':>6} {'gaps':>7} {'rec CPU':>8} {'us/msg':>7} {'bag':>9} "
          f"{'ratio':>6}")  # fmt: skip
    with tempfile.TemporaryDirectory() as work:
        for topics in args.topics:
            for compression in args.compression:
                first: float | None = None
                for path in args.paths:
                    row = run_case(topics, args.duration, compression, path, Path(work))
                    per_message = row["cpu_per_message_us"]
                    first = per_message if first is None else first
                    print(
                        f"{topics:>7} k {compression:>5} {path:>8} {row['published_hz']:>9.0f} Hz "
                        f"{row['recorded_hz']:>9.0f} Hz {row['lost']:>6} "
                        f"{row['sequence_errors']:>7} {100 * row['recorder_cpu']:>7.0f}% "
                        f"{per_message:>7.0f} {row['bag_mib']:>5.1f} MiB "
                        f"{per_message / first:>6.2f}",
                        flush=True,
                    )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
