"""Progress of the long commands on standard error: a tqdm bar on a terminal, lines elsewhere.

``boundaries``, ``basins``, ``bifurcation`` and ``reproduce`` hand a :class:`ProgressDisplay`
to the analysis as its progress callback (:data:`.analysis.progress.ProgressCallback`).
This is the one module that owns the terminal's progress, and the one that imports tqdm.

On a terminal the display is a tqdm bar. Elsewhere (a log file, a pipe, CI) tqdm would
redraw its bar in place with carriage returns, which a log keeps as one ever-growing line;
so there the display prints whole lines itself, ``boundaries: 3/20 samples (15 %), 42 s,
00:56 left; n = 1, eps = 170: ok``, at most one per :data:`LINE_INTERVAL` seconds unless
another :data:`LINE_STEP_PERCENT` is done, and always the last. The lines are formatted by
tqdm's own ``format_meter``, so that both read alike and the time left is tqdm's estimate.
Both write to standard error only: with ``--json -`` standard output stays pure JSON.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from types import TracebackType
from typing import Any, TextIO, cast

from tqdm import tqdm  # type: ignore[import-untyped]  # no stubs shipped

LINE_INTERVAL = 5.0
"""Seconds between two plain progress lines (unless a step or the end is reached)."""
LINE_STEP_PERCENT = 10.0
"""A plain line is printed whenever another this many percent are done."""
BAR_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}{postfix}]"
BAR_FORMAT_NO_ESTIMATE = "{l_bar}{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}{postfix}]"
LINE_FORMAT = "{desc}: {n_fmt}/{total_fmt} {unit} ({percentage:.0f} %), {elapsed_s:.0f} s"
NOTE_REFRESH = 0.5
"""Seconds between two redraws of the bar for a new note alone."""
NOTE_SHARE = 3
"""The note after the bar takes at most a third of the terminal's width (tqdm would shrink
the bar to nothing for a longer one)."""


FALLBACK_SIZE = (80, 24)
"""Columns and lines assumed on a terminal that does not tell its size (tqdm would show no
bar at all on a pseudo-terminal of 0 x 0, as some containers give)."""


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def _has_size(stream: TextIO) -> bool:
    """Whether the terminal tells a size of at least one column and one line."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError):
        return False
    return size.columns > 0 and size.lines > 0


class ProgressDisplay:
    """A progress callback ``(done, total, note)`` that shows ``command``'s progress in
    ``unit`` (plural: "samples", "cells", "stages") on ``stream`` (standard error).

    The bar or the lines start at the first call, so a command that reports nothing shows
    nothing; with ``enabled=False`` (``--quiet``) nothing is ever shown. Use it as a context
    manager: leaving closes the bar, or prints the last state if no line showed it yet
    (an interrupted run says where it stopped). ``estimate=False`` leaves out the time
    left, for units of unequal size (a diagram's stages). ``clock`` is for tests.
    """

    def __init__(
        self,
        command: str,
        unit: str,
        *,
        enabled: bool = True,
        estimate: bool = True,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.command = command
        self.unit = unit
        self.enabled = enabled
        self.estimate = estimate
        self.stream = stream if stream is not None else sys.stderr
        self._clock = clock
        self._started: float | None = None
        self._bar: Any = None
        self._state = (0, 0, "")
        self._printed: tuple[int, int, str] | None = None
        self._last_line = -math.inf
        self._last_step = -1
        self._last_refresh = -math.inf

    def __call__(self, done: int, total: int, note: str = "") -> None:
        """Show that ``done`` of ``total`` units are finished, the last with ``note``."""
        if not self.enabled:
            return
        now = self._clock()
        if self._started is None:
            self._started = now
            if _is_terminal(self.stream):
                sized = _has_size(self.stream)
                columns, lines = (None, None) if sized else FALLBACK_SIZE
                self._bar = tqdm(
                    total=total, desc=self.command, unit=self.unit, file=self.stream,
                    bar_format=BAR_FORMAT if self.estimate else BAR_FORMAT_NO_ESTIMATE,
                    leave=True, mininterval=0.5,
                    dynamic_ncols=sized, ncols=columns, nrows=lines,
                )
        self._state = (done, total, note)
        if self._bar is not None:
            self._draw(done, total, note, now)
        elif self._line_due(done, total, now):
            self._print_line(now)

    def _draw(self, done: int, total: int, note: str, now: float) -> None:
        bar = self._bar
        if total != bar.total:
            bar.total = total
        width = (bar.ncols or FALLBACK_SIZE[0]) // NOTE_SHARE
        short = note if len(note) <= width else note[: width - 3] + "..."
        bar.set_postfix_str(short, refresh=False)
        if done != bar.n:
            bar.update(done - bar.n)  # tqdm redraws at most every mininterval
        elif now - self._last_refresh >= NOTE_REFRESH:
            bar.refresh()
        else:
            return
        self._last_refresh = now

    def _line_due(self, done: int, total: int, now: float) -> bool:
        step = int(self._percent(done, total) // LINE_STEP_PERCENT)
        finished = done >= total and self._printed != self._state
        return (
            self._printed is None or finished or step > self._last_step
            or now - self._last_line >= LINE_INTERVAL
        )

    @staticmethod
    def _percent(done: int, total: int) -> float:
        return 100.0 if total <= 0 else 100.0 * min(done, total) / total

    def line(self, now: float) -> str:
        """The plain line of the last state reported, as of ``now`` on the clock."""
        done, total, note = self._state
        elapsed = now - (self._started if self._started is not None else now)
        running = self.estimate and 0 < done < total
        text: str = tqdm.format_meter(
            done, total, elapsed, prefix=self.command, unit=self.unit,
            bar_format=LINE_FORMAT + (", {remaining} left" if running else ""),
        )
        return f"{text}; {note}" if note else text

    def _print_line(self, now: float) -> None:
        done, total, _ = self._state
        self._printed = self._state
        self._last_line = now
        self._last_step = int(self._percent(done, total) // LINE_STEP_PERCENT)
        print(self.line(now), file=self.stream, flush=True)

    def paused(self) -> AbstractContextManager[None]:
        """A context in which other output can be printed: the bar is cleared and then
        drawn again below it (the lines need no pause)."""
        if self._bar is None:
            return nullcontext()
        return cast(AbstractContextManager[None], tqdm.external_write_mode(file=self.stream))

    def close(self) -> None:
        """Close the bar, or print the last state if no line showed it."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self._started is not None and self._printed != self._state:
            self._print_line(self._clock())

    def __enter__(self) -> ProgressDisplay:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
