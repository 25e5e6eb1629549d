"""How the long analyses report progress: ``done`` of ``total`` units, and a short note.

The analysis layer never owns the terminal. A long computation (boundaries, basins,
bifurcation diagrams) takes an optional :data:`ProgressCallback` and calls it in the
caller's process whenever a unit of work is finished: an eps sample or a setpoint of a
boundary map, a chunk of basin cells, a stage of a diagram. Work run in other processes
or on a Dask cluster is counted here, from the finished tasks (:func:`.parallel.run_tasks`
yields them). A run reports ``(0, total)`` when its counted work starts; ``done`` never
decreases, and a run that is not interrupted ends with ``done == total``. The command line
turns the calls into a bar or lines (:mod:`drillstring_twin.progress_bar`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

ProgressCallback = Callable[[int, int, str], None]
"""``progress(done, total, note)``: ``done`` of ``total`` units finished; ``note`` says
what was done last (it may change while ``done`` stays)."""


def part_of(
    progress: ProgressCallback, part: int, parts: int, label: str = ""
) -> ProgressCallback:
    """The callback for run ``part`` (from 0) of ``parts`` runs of equal size, reporting
    into ``progress`` as one run of ``parts`` times the units (e.g. the diagrams of
    ``reproduce``), its notes after ``label``."""

    def report(done: int, total: int, note: str) -> None:
        text = f"{label}: {note}" if label and note else label or note
        progress(part * total + done, parts * total, text)

    return report


@dataclass
class Stages:
    """Progress over the ``total`` stages of one computation (e.g. equilibria, torsional
    and stick-slip branches of a diagram): :meth:`note` passes a stage's messages on
    (a :data:`.continuation.Progress`), :meth:`finish` counts a stage as done."""

    progress: ProgressCallback | None
    total: int
    done: int = 0

    def __post_init__(self) -> None:
        self.note("")

    def note(self, message: str) -> None:
        """Report ``message`` about the stage under way (``done`` unchanged)."""
        if self.progress is not None:
            self.progress(self.done, self.total, message)

    def finish(self, message: str, through: int | None = None) -> None:
        """Count the stage under way as done (or every stage up to ``through``)."""
        self.done = min(self.total, self.done + 1 if through is None else max(self.done, through))
        self.note(message)
