"""The advisor's record of what it said: the changes of its level or region, bounded.

Kept for the exit summary (:func:`format_history`, :meth:`ChangeHistory.record` for JSON);
a long run keeps its first and its latest changes and counts those dropped in between.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

from ..model.parameters import RPM_PER_RAD_S
from .advice import Advice, Level


@dataclass(frozen=True)
class AdvisoryChange:
    """A change of the advisory's level or region, at the twin's time (NaN: not known);
    a speed-driven twin's has its setpoint and no surface torque (NaN), a torque-driven
    one's the reverse."""

    time_s: float
    level: str
    region: str
    observed_regime: str
    surface_torque_nm: float
    wob_n: float
    message: str
    surface_speed_rad_s: float = math.nan


class ChangeHistory:
    """The changes of the advisory's level or region, in bounded memory.

    The first ``limit // 2`` changes and the latest ``limit - limit // 2`` are kept; those
    in between are dropped and counted (:attr:`dropped`).
    """

    def __init__(self, limit: int) -> None:
        if limit < 2:
            raise ValueError(f"the history limit must be at least 2, got {limit}")
        self._head: list[AdvisoryChange] = []
        self.head_size = limit // 2
        self._tail: deque[AdvisoryChange] = deque(maxlen=limit - self.head_size)
        self._last: tuple[Level, str] | None = None
        self.total = 0

    @property
    def dropped(self) -> int:
        """Changes recorded but no longer kept."""
        return self.total - len(self._head) - len(self._tail)

    @property
    def changes(self) -> list[AdvisoryChange]:
        """The changes kept, oldest first (the gap, if any, after the first half)."""
        return [*self._head, *self._tail]

    def observe(
        self, advice: Advice, time_s: float, surface_speed_rad_s: float = math.nan
    ) -> bool:
        """Record ``advice`` (with the setpoint of a speed-driven twin) if its level or
        region differs from the last; whether it did."""
        key = (advice.level, advice.region)
        if key == self._last:
            return False
        self._last = key
        change = AdvisoryChange(
            time_s, advice.level.name, advice.region, advice.observed_regime,
            advice.command.surface_torque_nm, advice.command.wob_n, advice.message,
            surface_speed_rad_s,
        )
        self.total += 1
        if len(self._head) < self.head_size:
            self._head.append(change)
        else:
            self._tail.append(change)
        return True

    def record(self) -> dict[str, object]:
        """The history as JSON data (a time, torque or setpoint not known is null)."""
        changes = []
        for change in self.changes:
            entry: dict[str, object] = asdict(change)
            for key in ("time_s", "surface_torque_nm", "surface_speed_rad_s"):
                if math.isnan(getattr(change, key)):
                    entry[key] = None
            changes.append(entry)
        return {"changes": changes, "changes_total": self.total,
                "changes_dropped": self.dropped}


def format_history(history: ChangeHistory, who: str) -> str:
    """What ``who`` said during a run: one line per change of level or region kept."""
    lines = [f"Advisor ({who}): {history.total} changes of level or region "
             "(at the twin's simulated time, to within the joint_states sampling)"]
    changes = history.changes
    for k, change in enumerate(changes):
        if history.dropped and k == history.head_size:
            lines.append(f"  ... {history.dropped} changes dropped (bounded memory) ...")
        when = f"{change.time_s:8.1f} s" if math.isfinite(change.time_s) else f"{'-':>8} s"
        drive = f"torque {change.surface_torque_nm:7.1f} N m"
        if math.isnan(change.surface_torque_nm) and not math.isnan(change.surface_speed_rad_s):
            drive = f"speed {change.surface_speed_rad_s * RPM_PER_RAD_S:7.1f} rpm"
        lines.append(
            f"  {when}  {change.level:<5s} {change.region:<28s} "
            f"{drive}, WOB {change.wob_n / 1e3:6.2f} kN: {change.message}"
        )
    if changes:
        last = changes[-1]
        lines.append(f"Final advisory: {last.level} {last.region}")
    return "\n".join(lines)
