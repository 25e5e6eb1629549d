"""Writing results: JSON documents, progress lines and matplotlib figures (for every tool).

Imports nothing of the package, so the model, the analysis and the command line can use it.
The command line's rule: with ``--json -`` standard output carries the JSON document only,
and every human line (summary, progress, notes) goes to standard error (:func:`text_stream`).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

STDOUT = "-"
"""The JSON target that means standard output."""


def _strict_json(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _strict_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_strict_json(item) for item in value]
    return value


def write_json(document: dict[str, Any], target: str, *, indent: int | None = 2) -> None:
    """Write ``document`` to the file ``target``, or to standard output for ``-``.

    Undefined numbers (NaN, infinity) are written as ``null``, so that any JSON reader
    accepts the result; folders are created as needed.
    """
    text = json.dumps(_strict_json(document), indent=indent, allow_nan=False)
    if target == STDOUT:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    else:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        Path(target).write_text(text + "\n")


def text_stream(json_target: str | None) -> TextIO:
    """Where human-readable lines go: standard error while the JSON uses standard output."""
    return sys.stderr if json_target == STDOUT else sys.stdout


class ProgressLines:
    """Progress lines on standard error, at most one per ``interval`` seconds of wall clock
    (the first one and forced ones always); nothing when not ``enabled``."""

    def __init__(self, enabled: bool = True, prefix: str = "", interval: float = 0.5) -> None:
        self.enabled = enabled
        self.prefix = prefix
        self.interval = interval
        self._last: float | None = None

    def __call__(self, message: str, *, force: bool = False) -> None:
        """Print ``message`` unless a line was printed less than ``interval`` ago."""
        now = time.monotonic()
        due = self._last is None or now - self._last >= self.interval
        if self.enabled and (force or due):
            self._last = now
            print(f"{self.prefix}{message}", file=sys.stderr, flush=True)

    def counted(self, done: int, total: int, message: str) -> None:
        """``[done/total] message``; the last one (``done >= total``) always."""
        self(f"[{done}/{total}] {message}", force=done >= total)


def save_figure(figure: Any, path: str | Path) -> Path:
    """Save a matplotlib figure (tight layout, 120 dpi), creating folders; close it."""
    import matplotlib.pyplot as plt

    figure.tight_layout()
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=120)
    plt.close(figure)
    return target
