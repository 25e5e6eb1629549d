"""Soak run of the model: many simulated hours at real-time factor 0 under a changing profile.

The model's :class:`~drillstring_twin.model.Stepper` drives ``n = 10`` pipes through a
repeating cycle of surface-torque and WOB steps and ramps that crosses the regimes of
Fig. 6/7 (constant rotation, stick-slip, bit sticking). The bit speed is sampled every
``--sample-s`` simulated seconds and classified over windows of ``--window-s`` seconds
(``model.classify``, as the simulator node does). Checked and printed:

- no NaN/inf in the state at any sample;
- resident memory (RSS) flat: sampled over the run, growth after the first cycle in MB and
  as a ratio, against ``--max-rss-growth-mb`` and ``--max-rss-ratio``;
- energy balance: drive work = viscous dissipation + friction work + change of stored
  energy (the kernel's work integrals), per cycle and over the whole run, each residual
  relative to the drive work of that span, at most ``--energy-rtol`` (1e-9);
- the regime classifier: at the end of every phase the label is the one the phase is
  built to reach, so the labels change as the profile crosses the regimes.

Exit status 0 when every requirement holds, 1 when one fails, 2 for bad arguments.
``--hours`` shortens the run (default 24); ``--json -`` writes the summary as JSON to
standard output (human text goes to standard error).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from drillstring_twin.model import (
    DrillString,
    HybridState,
    ModelParameters,
    OperatingPoint,
    Regime,
    SIScale,
    Stepper,
    classify,
    initial_state,
)

N_PIPES = 10


@dataclass(frozen=True)
class Phase:
    """Commands (nondimensional) held, or ramped linearly from the previous phase's end,
    for ``duration_s`` simulated seconds; ``expected`` is the regime at the phase's end."""

    name: str
    duration_s: float
    ups: float
    eps: float
    ramp: bool
    expected: Regime


# One cycle, 4400 simulated seconds (73 min); every phase dwells long enough to settle.
# n = 10 boundaries (MODEL_NOTES.md, Fig. 6 at ups = 140 and Fig. 7 at eps = 180):
# bit sticking exists for ups <= mu_sb eps (BEB); stable stick-slip for ups between
# the fold F2 (about 128.2) and grazing-sliding GR-SL (140.8) at eps = 180.
CYCLE = (
    Phase("rotation, ups 150 eps 170", 600.0, 150.0, 170.0, False, Regime.CONSTANT_ROTATION),
    Phase("WOB ramp to 260 (beyond F1)", 600.0, 150.0, 260.0, True, Regime.BIT_STICKING),
    Phase("stuck at WOB 260", 300.0, 150.0, 260.0, False, Regime.BIT_STICKING),
    Phase("WOB 180, torque 137 (above break-away)", 900.0, 137.0, 180.0, False, Regime.STICK_SLIP),
    Phase("torque ramp to 139", 600.0, 139.0, 180.0, True, Regime.STICK_SLIP),
    Phase("torque step 150 (beyond GR-SL)", 400.0, 150.0, 180.0, False, Regime.CONSTANT_ROTATION),
    Phase("torque step 110 (below F1 and F2)", 600.0, 110.0, 180.0, False, Regime.BIT_STICKING),
    Phase("torque step 150 (beyond BEB)", 400.0, 150.0, 180.0, False, Regime.CONSTANT_ROTATION),
)


def rss_mb() -> float:
    """Current resident set size in MB (Linux /proc; the peak from getrusage elsewhere)."""
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def energy_residual(
    system: DrillString, start: HybridState, end: HybridState
) -> tuple[float, float]:
    """(drive work over the span, residual drive - dissipation - friction - stored change)."""
    drive0, viscous0, friction0 = system.work_integrals(start.y)
    drive1, viscous1, friction1 = system.work_integrals(end.y)
    drive = drive1 - drive0
    stored = system.stored_energy(end.y) - system.stored_energy(start.y)
    return drive, drive - (viscous1 - viscous0) - (friction1 - friction0) - stored


@dataclass
class Soak:
    """State and findings of one soak run."""

    system: DrillString
    scale: SIScale
    sample_s: float
    window_samples: int
    stepper: Stepper
    window: list[float]
    regime: Regime | None = None
    samples: int = 0
    non_finite: int = 0
    events: int = 0

    def run_phase(self, phase: Phase, start: OperatingPoint) -> None:
        """Advance through ``phase``, classifying every full window of bit speed samples."""
        n_samples = max(1, round(phase.duration_s / self.sample_s))
        interval = self.scale.time_from_si(self.sample_s)
        for k in range(1, n_samples + 1):
            if phase.ramp:
                f = k / n_samples
                point = OperatingPoint(
                    start.ups + f * (phase.ups - start.ups), start.eps + f * (phase.eps - start.eps)
                )
            else:
                point = OperatingPoint(phase.ups, phase.eps)
            self.events += len(self.stepper.advance(interval, point))
            y = self.stepper.state.y
            self.samples += 1
            if not np.all(np.isfinite(y)):
                self.non_finite += 1
            self.window.append(float(self.system.bit_speed(y)))
            if len(self.window) == self.window_samples:
                self.regime = classify(self.window, self.sample_s, previous=self.regime).regime
                self.window.clear()


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hours", type=float, default=24.0, help="simulated hours (default 24)")
    parser.add_argument("--sample-s", type=float, default=0.1, help="sample spacing, s (0.1)")
    parser.add_argument("--window-s", type=float, default=20.0, help="regime window, s (20)")
    parser.add_argument("--rss-samples", type=int, default=24, help="RSS samples (24)")
    parser.add_argument("--max-rss-growth-mb", type=float, default=20.0)
    parser.add_argument("--max-rss-ratio", type=float, default=1.10)
    parser.add_argument("--energy-rtol", type=float, default=1e-9)
    parser.add_argument("--json", metavar="FILE", help="write the summary as JSON ('-': stdout)")
    args = parser.parse_args(argv)
    positive = ("hours", "sample_s", "window_s", "max_rss_growth_mb", "max_rss_ratio")
    for name in (*positive, "energy_rtol"):
        value = getattr(args, name)
        if not math.isfinite(value) or value <= 0.0:
            parser.error(f"--{name.replace('_', '-')} must be a positive number, got {value}")
    if args.rss_samples < 2:
        parser.error("--rss-samples must be >= 2")
    if args.window_s < 2 * args.sample_s:
        parser.error("--window-s must hold at least two samples")
    return args


def soak(args: argparse.Namespace) -> dict[str, object]:
    """Run the soak; return the summary with a ``failures`` list (empty when all holds)."""
    system = DrillString(ModelParameters(N_PIPES))
    scale = SIScale()
    first = CYCLE[0]
    start = initial_state(system, OperatingPoint(first.ups, first.eps), "rotating")
    runner = Soak(
        system, scale, args.sample_s, round(args.window_s / args.sample_s), Stepper(system, start),
        [],
    )
    total_s = args.hours * 3600.0
    cycle_s = sum(p.duration_s for p in CYCLE)
    rss_every_s = total_s / args.rss_samples
    rss: list[tuple[float, float]] = [(0.0, rss_mb())]
    labels: Counter[str] = Counter()
    expected_labels: set[str] = set()  # the regimes of the phases completed
    mismatches: list[str] = []
    worst_cycle_residual = 0.0
    transitions = 0
    previous_label: Regime | None = None
    elapsed_s = 0.0
    cycles = 0
    rss_after_first_cycle: float | None = None
    wall_start = time.perf_counter()
    command = OperatingPoint(first.ups, first.eps)
    while elapsed_s < total_s - 1e-9:
        cycle_start = runner.stepper.state.copy()
        for phase in CYCLE:
            duration = min(phase.duration_s, total_s - elapsed_s)
            if duration <= 0.0:
                break
            partial = duration < phase.duration_s  # the run ends inside this phase
            runner.run_phase(replace(phase, duration_s=duration), command)
            command = OperatingPoint(phase.ups, phase.eps)
            elapsed_s += duration
            if runner.regime is not None:
                labels[runner.regime.value] += 1
                if previous_label is not None and runner.regime != previous_label:
                    transitions += 1
                previous_label = runner.regime
            if not partial:
                expected_labels.add(phase.expected.value)
            if not partial and runner.regime != phase.expected:
                mismatches.append(
                    f"cycle {cycles + 1}, '{phase.name}': {runner.regime} "
                    f"(expected {phase.expected})"
                )
            if elapsed_s >= len(rss) * rss_every_s - 1e-9:
                rss.append((elapsed_s, rss_mb()))
        cycles += 1
        drive, residual = energy_residual(system, cycle_start, runner.stepper.state)
        worst_cycle_residual = max(worst_cycle_residual, abs(residual) / abs(drive))
        if rss_after_first_cycle is None:
            rss_after_first_cycle = rss_mb()
    wall_s = time.perf_counter() - wall_start
    if rss[-1][0] < elapsed_s:
        rss.append((elapsed_s, rss_mb()))
    total_drive, total_residual = energy_residual(system, start, runner.stepper.state)
    base = rss_after_first_cycle if rss_after_first_cycle is not None else rss[0][1]
    peak_after = max(value for t, value in rss if t >= min(cycle_s, elapsed_s))
    growth_mb = rss[-1][1] - base
    ratio = peak_after / base
    failures: list[str] = []
    if runner.non_finite:
        failures.append(f"{runner.non_finite} samples with NaN/inf in the state")
    if growth_mb > args.max_rss_growth_mb or ratio > args.max_rss_ratio:
        failures.append(
            f"RSS grew {growth_mb:.1f} MB (ratio {ratio:.3f}) after the first cycle; limits "
            f"{args.max_rss_growth_mb} MB, {args.max_rss_ratio}"
        )
    total_rel = abs(total_residual) / abs(total_drive)
    if max(worst_cycle_residual, total_rel) > args.energy_rtol:
        failures.append(
            f"energy balance off by {max(worst_cycle_residual, total_rel):.3g} of the drive work "
            f"(limit {args.energy_rtol:g})"
        )
    failures.extend(f"regime {m}" for m in mismatches)
    if not expected_labels <= set(labels) or (len(expected_labels) > 1 and transitions == 0):
        failures.append(
            f"the regime labels did not follow the profile: seen {dict(labels)}, "
            f"expected {sorted(expected_labels)}"
        )
    return {
        "n_pipes": N_PIPES,
        "simulated_hours": elapsed_s / 3600.0,
        "cycles": elapsed_s / cycle_s,
        "samples": runner.samples,
        "events": runner.events,
        "wall_s": wall_s,
        "simulated_s_per_wall_s": elapsed_s / wall_s,
        "non_finite_samples": runner.non_finite,
        "rss_mb": [[round(t / 3600.0, 3), round(v, 2)] for t, v in rss],
        "rss_growth_mb": growth_mb,
        "rss_ratio": ratio,
        "energy_drive_work": total_drive,
        "energy_residual_total_rel": total_rel,
        "energy_residual_worst_cycle_rel": worst_cycle_residual,
        "regime_labels_at_phase_ends": dict(labels),
        "regime_transitions": transitions,
        "regime_mismatches": mismatches,
        "failures": failures,
    }


def report(summary: dict[str, object]) -> str:
    """Human-readable summary."""
    rss = summary["rss_mb"]
    assert isinstance(rss, list)
    lines = [
        f"soak: n = {summary['n_pipes']}, {summary['simulated_hours']:.2f} simulated h "
        f"({summary['cycles']:.2f} cycles, {summary['samples']} samples, "
        f"{summary['events']} events) "
        f"in {summary['wall_s']:.1f} s wall ({summary['simulated_s_per_wall_s']:.0f}x real time)",
        f"  NaN/inf samples: {summary['non_finite_samples']}",
        "  RSS MB over the run (h, MB): " + ", ".join(f"{t:g}:{v:.1f}" for t, v in rss),
        f"  RSS growth after the first cycle: {summary['rss_growth_mb']:+.2f} MB, "
        f"peak/base ratio {summary['rss_ratio']:.4f}",
        "  energy balance residual / drive work: "
        f"total {summary['energy_residual_total_rel']:.2e}, "
        f"worst cycle {summary['energy_residual_worst_cycle_rel']:.2e} "
        f"(drive work {summary['energy_drive_work']:.4g})",
        f"  regime at phase ends: {summary['regime_labels_at_phase_ends']}, "
        f"{summary['regime_transitions']} changes",
    ]
    failures = summary["failures"]
    assert isinstance(failures, list)
    lines += [f"  FAIL: {f}" for f in failures] or ["  all requirements hold"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    print(f"soak: {args.hours:g} simulated h, n = {N_PIPES}, factor 0 ...", file=sys.stderr)
    summary = soak(args)
    print(report(summary), file=sys.stderr)
    if args.json == "-":
        json.dump(summary, sys.stdout, indent=1)
        sys.stdout.write("\n")
    elif args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1) + "\n")
    return 1 if summary["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
