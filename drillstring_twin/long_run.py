"""A ``simulate`` run of any length in bounded memory, for the command line.

The run advances in pieces (:func:`model.stepper.simulate_pieces`) and keeps only

- the *window*: the last samples covering at least the regime window, from which the regime,
  the period and the eq. (9) mean bit speed are computed exactly as from the whole run;
- the *record*: every ``stride``-th sample, for the plot, at most ``record_samples`` of them
  (the stride doubles whenever the record would grow past that);
- the newest ``kept_events`` events, and the count of all of them.

Between pieces a ``KeyboardInterrupt`` (Ctrl-C) can stop the run promptly, and a progress
callback reports the time reached.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .model import Commands, DrillString, Event, HybridState, Trajectory
from .model.stepper import DEFAULT_STEP, simulate_pieces

BYTES_PER_VALUE = 8


@dataclass(frozen=True)
class RunLimits:
    """How much a run keeps (defaults: a few tens of MB at most, whatever its length)."""

    piece_intervals: int = 2_000
    window_bytes: int = 64 * 2**20
    record_samples: int = 100_000
    kept_events: int = 10_000

    def window_samples(self, system: DrillString) -> int:
        """The most window samples that fit in ``window_bytes``."""
        return self.window_bytes // sample_bytes(system)


def sample_bytes(system: DrillString) -> int:
    """Memory of one kept sample: its state, time and mode."""
    return BYTES_PER_VALUE * (system.state_size + 2)


@dataclass
class LongRun:
    """What a bounded run kept; ``window`` and ``record`` are trajectories of kept samples."""

    window: Trajectory
    record: Trajectory | None
    stride: int
    events: list[Event]
    event_count: int

    @property
    def events_omitted(self) -> int:
        """Events not in ``events`` (the earliest ones) because of ``kept_events``."""
        return self.event_count - len(self.events)


def _joined(pieces: list[Trajectory], template: Trajectory) -> Trajectory:
    """One trajectory of consecutive pieces (each piece after the first starts with the
    last sample of the one before, which is kept once)."""
    first, *rest = pieces
    return Trajectory(
        np.concatenate([first.t, *(p.t[1:] for p in rest)]),
        np.concatenate([first.y, *(p.y[1:] for p in rest)]),
        np.concatenate([first.mode, *(p.mode[1:] for p in rest)]),
        [event for piece in pieces for event in piece.events],
        template.system, template.point, template.final, template.status, template.message,
    )


class _Record:
    """Every ``stride``-th sample of the run, at most ``limit`` of them, in fixed buffers."""

    def __init__(self, limit: int, state_size: int) -> None:
        self.limit = max(2, limit)
        self.stride = 1
        self.size = 0
        self.t = np.empty(self.limit)
        self.y = np.empty((self.limit, state_size))
        self.mode = np.empty(self.limit, dtype=np.int64)

    def add(self, piece: Trajectory, first_index: int, skip_first: bool) -> None:
        """Add the samples of ``piece``, whose first sample has the run index
        ``first_index`` (skipped if the record already has it)."""
        index = 1 if skip_first else 0
        while True:
            index += (-(first_index + index)) % self.stride  # the next multiple of the stride
            if index >= piece.t.size:
                return
            if self.size == self.limit:
                self._thin()
                continue
            self.t[self.size] = piece.t[index]
            self.y[self.size] = piece.y[index]
            self.mode[self.size] = piece.mode[index]
            self.size += 1
            index += 1

    def _thin(self) -> None:
        """Keep every other sample: the kept run indices 0, s, 2s, ... become 0, 2s, 4s, ..."""
        kept = (self.size + 1) // 2
        for buffer in (self.t, self.y, self.mode):
            buffer[:kept] = buffer[: self.size : 2]
        self.size = kept
        self.stride *= 2

    def trajectory(self, template: Trajectory) -> Trajectory:
        """The recorded samples as a trajectory (without events)."""
        return Trajectory(
            self.t[: self.size].copy(), self.y[: self.size].copy(),
            self.mode[: self.size].copy(), [], template.system, template.point,
            template.final, template.status, template.message,
        )


def run_bounded(
    system: DrillString,
    start: HybridState,
    point: Commands,
    t_end: float,
    window: float,
    *,
    output_interval: float = 0.01,
    max_step: float = DEFAULT_STEP,
    keep_record: bool = False,
    limits: RunLimits | None = None,
    progress: Callable[[float], None] | None = None,
) -> LongRun:
    """Simulate from ``start`` to ``t_end`` as :func:`model.simulate` does, keeping the samples
    of the last ``window`` (and, with ``keep_record``, the thinned record); ``progress`` is
    called with the time reached after each piece."""
    rules = limits or RunLimits()
    kept: deque[Trajectory] = deque()
    record = _Record(rules.record_samples, system.state_size) if keep_record else None
    events: deque[Event] = deque(maxlen=rules.kept_events)
    event_count = 0
    next_index = 0
    piece = None
    for piece in simulate_pieces(
        system, start, point, t_end, output_interval, max_step, rules.piece_intervals
    ):
        kept.append(piece)
        # drop the oldest piece once the next one starts before the window
        while len(kept) > 1 and kept[1].t[0] < piece.t[-1] - window:
            kept.popleft()
        if record is not None:
            record.add(piece, next_index, skip_first=next_index > 0)
        next_index += piece.t.size - 1
        events.extend(piece.events)
        event_count += len(piece.events)
        if progress is not None:
            progress(float(piece.t[-1]))
    assert piece is not None  # simulate_pieces yields at least one piece
    return LongRun(
        _joined(list(kept), piece),
        None if record is None else record.trajectory(piece),
        1 if record is None else record.stride,
        list(events),
        event_count,
    )
