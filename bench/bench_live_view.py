"""What the live view costs the main job: CPU, and the twin's real-time factor.

Runs the main job (``bench_main_job.run_case``) without the live view, then with
``--live-view`` and a Foxglove client (the ``websockets`` package, subprotocol
``foxglove.sdk.v1``) subscribed to every channel for the whole run, and prints, as ratios
of the second run to the first (both in this process, one after the other, so that they
see the same machine):

- the job's CPU seconds per simulated second, and the live view's own share;
- the simulator's and the advisor's CPU seconds (does the view slow the twin?);
- the achieved real-time factor while the scenario runs;
- what the client received: messages per channel, map images, time messages.

    .venv/bin/python bench/bench_live_view.py [--scenario default] [--port 18765]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

from bench_main_job import Result, run_case
from websockets.exceptions import WebSocketException
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"


class Viewer(threading.Thread):
    """A Foxglove client that connects as soon as the server is up and subscribes to every
    channel advertised; counts what arrives."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.url = f"ws://127.0.0.1:{port}"
        self.stop = threading.Event()
        self.counts: Counter[str] = Counter()
        self.times = 0
        self.bytes = 0

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                with connect(self.url, subprotocols=[SUBPROTOCOL], open_timeout=1.0) as socket:
                    self._follow(socket)
            except (OSError, WebSocketException, TimeoutError):
                time.sleep(0.2)

    def _follow(self, socket: object) -> None:
        topics: dict[int, str] = {}
        while not self.stop.is_set():
            try:
                frame = socket.recv(timeout=0.5)  # type: ignore[attr-defined]
            except TimeoutError:
                continue
            if isinstance(frame, str):
                document = json.loads(frame)
                if document.get("op") == "advertise":
                    subscriptions = []
                    for channel in document["channels"]:
                        subscription = len(topics) + 1
                        topics[subscription] = channel["topic"]
                        subscriptions.append({"id": subscription, "channelId": channel["id"]})
                    socket.send(json.dumps(  # type: ignore[attr-defined]
                        {"op": "subscribe", "subscriptions": subscriptions}))
                continue
            self.bytes += len(frame)
            if frame[0] == 1:
                self.counts[topics[int.from_bytes(frame[1:5], "little")]] += 1
            elif frame[0] == 2:
                self.times += 1


def _per_simulated_s(result: Result, name: str | None = None) -> float:
    cpu = result.cpu_s if name is None else result.processes.get(name, 0.0)
    return cpu / result.simulated_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="default")
    parser.add_argument("--port", type=int, default=18765)
    options = parser.parse_args()
    job = ["--scenario", options.scenario]
    with tempfile.TemporaryDirectory() as work:
        base = run_case("without", [], job, Path(work))
        viewer = Viewer(options.port)
        viewer.start()
        view = run_case("live-view", ["--live-view", "--live-view-port", str(options.port)],
                        job, Path(work))
        viewer.stop.set()
        viewer.join(timeout=5.0)
    if base.status or view.status:
        print(f"a run failed: status {base.status}, {view.status}", file=sys.stderr)
        return 1
    print(f"{'':34} {'without':>10} {'live view':>10} {'ratio':>7}")
    rows = [
        ("job CPU s per simulated s", _per_simulated_s(base), _per_simulated_s(view)),
        ("simulator CPU s per simulated s", _per_simulated_s(base, "simulator"),
         _per_simulated_s(view, "simulator")),
        ("advisor CPU s per simulated s", _per_simulated_s(base, "advisor"),
         _per_simulated_s(view, "advisor")),
        ("cores while running", base.run_cores, view.run_cores),
        ("achieved real-time factor", base.achieved_factor, view.achieved_factor),
    ]
    for label, a, b in rows:
        print(f"{label:34} {a:10.4f} {b:10.4f} {b / a:7.3f}")
    share = view.processes.get("live_view", 0.0)
    print(f"live view's own CPU: {share:.1f} s = {share / view.cpu_s:.1%} of the job's, "
          f"{share / view.wall_s:.3f} cores")
    wall = view.run_wall_s
    print(f"the client received over {wall:.0f} s of the run: "
          + ", ".join(f"{topic} {count} ({count / wall:.1f}/s)"
                      for topic, count in sorted(viewer.counts.items()))
          + f"; {viewer.times} time messages; {viewer.bytes / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
