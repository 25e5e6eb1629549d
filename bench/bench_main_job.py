"""CPU and real-time factor of the main job (``./run.sh``): every process it starts.

Runs ``python -m drillstring_twin.nodes.main_job`` once per case as a child of this
process and measures:

- CPU seconds: user + system time of the whole job (the main job and every process it
  started, from ``getrusage(RUSAGE_CHILDREN)`` once the job has been waited for), and per
  process (the last ``/proc/<pid>/stat`` sample of each, every 0.25 s; the few
  milliseconds after a process's last sample are missing from its share);
- cores: CPU seconds / wall seconds of the job (the issue's target: below 1.5 of the 2);
- the achieved real-time factor: simulated seconds / wall seconds of the scenario
  (from its summary JSON, start to end of the profile);
- the same while the scenario runs (from its "scenario started" line to its summary, at
  the 0.25 s resolution of the samples): start-up and the bag report excluded;
- CPU seconds per simulated second, and its ratio to the first case.

On a machine shared with other work, wall time (and with it the achieved factor and the
cores) depends on the load; CPU seconds per simulated second is the primary number.

    .venv/bin/python bench/bench_main_job.py                      # the default job
    .venv/bin/python bench/bench_main_job.py --scenario wob_steps --cases default 100hz
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")

CASES: dict[str, list[str]] = {
    "default": [],
    "100hz": ["-p", "publish_rate_hz:=100.0"],
    "no-bag": ["--bag", ""],
}
"""Named argument sets for the main job (``100hz``: the state rate before the job set its
own publish rate; ``no-bag``: without the recorder)."""


@dataclass
class Sample:
    """CPU seconds of one process at its last sample, and what it is."""

    name: str
    cpu_s: float


@dataclass
class Result:
    """One run of the job."""

    case: str
    status: int
    wall_s: float
    cpu_s: float
    simulated_s: float
    scenario_wall_s: float
    run_wall_s: float
    run_cpu_s: float
    processes: dict[str, float] = field(default_factory=dict)

    @property
    def cores(self) -> float:
        return self.cpu_s / self.wall_s

    @property
    def run_cores(self) -> float:
        """Cores while the scenario runs (start-up and the bag report excluded)."""
        return self.run_cpu_s / self.run_wall_s

    @property
    def achieved_factor(self) -> float:
        return self.simulated_s / self.scenario_wall_s if self.scenario_wall_s > 0 else 0.0

    @property
    def cpu_per_simulated_s(self) -> float:
        return self.cpu_s / self.simulated_s if self.simulated_s > 0 else float("nan")


def _stat(pid: int) -> tuple[int, float] | None:
    """(parent pid, user + system CPU seconds) of a live process, None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[1]), (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def _name(pid: int) -> str:
    """``main_job``, ``simulator``, ...: the module a job process runs."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    for word in argv:
        if word.startswith(b"drillstring_twin.nodes."):
            return word.decode().rsplit(".", 1)[1]
    return Path(argv[0].decode()).name if argv and argv[0] else str(pid)


def _descendants(root: int) -> list[int]:
    """``root`` and every live process below it."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            stat = _stat(int(entry.name))
            if stat is not None:
                parents[int(entry.name)] = stat[0]
    found, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, parent in parents.items() if parent in frontier]
        found += frontier
    return found


PHASE_MARKS = {"start": "scenario started", "end": "Scenario '"}
"""Lines of the job's output that end its start-up and its run."""


def _watch(
    root: int, log: Path, samples: dict[int, Sample], marks: dict[str, tuple[float, float]],
    stop: threading.Event,
) -> None:
    """Sample the CPU time of every job process until ``stop``; note when a phase mark
    appears in the log: (wall time, CPU seconds of all job processes so far)."""
    while not stop.wait(0.25):
        for pid in _descendants(root):
            stat = _stat(pid)
            if stat is None:
                continue
            if pid not in samples:
                samples[pid] = Sample(_name(pid), stat[1])
            samples[pid].cpu_s = stat[1]
        text = log.read_text(errors="replace")
        for phase, mark in PHASE_MARKS.items():
            if phase not in marks and mark in text:
                marks[phase] = (time.perf_counter(), sum(s.cpu_s for s in samples.values()))


def run_case(case: str, arguments: list[str], job_arguments: list[str], work: Path) -> Result:
    """Run the main job once with ``arguments`` and measure it."""
    summary = work / f"{case}_summary.json"
    argv = [
        sys.executable, "-P", "-m", "drillstring_twin.nodes.main_job",
        "--summary-json", str(summary), "--bag", str(work / f"{case}_bag"),
        *job_arguments, *arguments,
    ]  # fmt: skip
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    log_path = work / f"{case}.log"
    log = log_path.open("w")
    job = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, text=True)
    samples: dict[int, Sample] = {}
    marks: dict[str, tuple[float, float]] = {}
    stop = threading.Event()
    watcher = threading.Thread(
        target=_watch, args=(job.pid, log_path, samples, marks, stop), daemon=True
    )
    watcher.start()
    status = job.wait()
    wall = time.perf_counter() - start
    stop.set()
    watcher.join()
    log.close()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    record = json.loads(summary.read_text()) if summary.exists() else {}
    processes: dict[str, float] = {}
    for sample in samples.values():
        processes[sample.name] = processes.get(sample.name, 0.0) + sample.cpu_s
    run_wall, run_cpu = math.nan, math.nan
    if "start" in marks and "end" in marks:
        run_wall = marks["end"][0] - marks["start"][0]
        run_cpu = marks["end"][1] - marks["start"][1]
    return Result(
        case, status, wall, cpu, float(record.get("simulated_s", 0.0)),
        float(record.get("wall_s", 0.0)), run_wall, run_cpu, processes,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="default", help="the main job's --scenario")
    parser.add_argument(
        "--real-time-factor", type=float, default=None,
        help="the main job's --real-time-factor (default: its own choice, --wall-time 60)",
    )
    parser.add_argument("--cases", nargs="+", default=["default"], choices=sorted(CASES))
    parser.add_argument(
        "--job-args", nargs=argparse.REMAINDER, default=[],
        help="further main-job arguments for every case (last: takes the rest of the line)",
    )
    parser.add_argument("--keep", action="store_true", help="keep the logs, bags and summaries")
    options = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    job_arguments = ["--scenario", options.scenario, *options.job_args]
    if options.real_time_factor is not None:
        job_arguments += ["--real-time-factor", repr(options.real_time_factor)]
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores, shared)", flush=True)
    work = Path(tempfile.mkdtemp(prefix="bench_main_job_"))
    results = []
    for case in options.cases:
        result = run_case(case, CASES[case], job_arguments, work)
        results.append(result)
        shares = ", ".join(
            f"{name} {cpu:.1f}" for name, cpu in sorted(result.processes.items())
        )
        print(
            f"{case:>8}: exit {result.status}, {result.simulated_s:.0f} s simulated in "
            f"{result.scenario_wall_s:.1f} s (achieved factor {result.achieved_factor:.3g}); "
            f"job {result.wall_s:.1f} s wall, {result.cpu_s:.1f} CPU s = "
            f"{result.cores:.2f} cores (while the scenario runs: {result.run_cpu_s:.1f} CPU s "
            f"in {result.run_wall_s:.1f} s = {result.run_cores:.2f} cores), "
            f"{1e3 * result.cpu_per_simulated_s:.1f} CPU ms per "
            f"simulated s (x{result.cpu_per_simulated_s / results[0].cpu_per_simulated_s:.2f}"
            f" of {results[0].case})\n          CPU s per process: {shares}",
            flush=True,
        )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if options.keep:
        print(f"kept in {work}")
    else:
        shutil.rmtree(work)
    return 0 if all(result.status == 0 for result in results) else 1


if __name__ == "__main__":
    sys.exit(main())
