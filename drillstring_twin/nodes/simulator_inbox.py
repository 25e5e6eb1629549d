"""The simulator's command inbox: a bounded queue of validated commands and what it counts.

Commands wait here from their arrival until the next step applies them in arrival order.
The queue is bounded: while the simulation is paused only the latest command of each topic
is kept (an older one could never matter: all queued commands apply together at the next
step); while it runs at most :data:`QUEUE_LIMIT` commands wait and the oldest gives way.
Every command that gives way is counted, as is every command the middleware never
delivered: a gap in the publisher's sequence numbers (the subscription's history
overflowed before the executor took the messages, or the publisher's history dropped
them) or a ``message_lost`` QoS event. With Fast DDS (Jazzy wheels) the event reports
only samples the publisher dropped, which the sequence numbers show as well; so events
count as losses only where no sequence gap can: a stream without sequence numbers or a
topic with several publishers.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field

COMMAND_KINDS = ("surface_torque", "wob", "surface_speed")

QUEUE_LIMIT = 1000
"""Commands that may wait for the next step while running (ten publish intervals of a
10 kHz stream at the default 100 Hz): beyond it the oldest is dropped."""


@dataclass(frozen=True)
class Command:
    """A validated command and the wall time it arrived."""

    kind: str
    value: float
    arrival: float


@dataclass
class InboxCounters:
    """What the inbox counts (reported in /diagnostics, status ``input``)."""

    applied: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COMMAND_KINDS, 0))
    rejected_wrong_drive_mode: int = 0  # of those rejected: the other drive mode's command
    superseded_while_paused: int = 0
    dropped_queue_full: int = 0
    sequence_gaps: int = 0
    lost_events: int = 0
    lost_events_not_in_gaps: int = 0

    @property
    def dropped(self) -> int:
        """Commands received and valid but never applied (a newer one took their place)."""
        return self.superseded_while_paused + self.dropped_queue_full

    @property
    def lost(self) -> int:
        """Commands published but never received (middleware counts)."""
        return self.sequence_gaps + self.lost_events_not_in_gaps


class CommandInbox:
    """Thread-safe bounded command queue; see the module docstring."""

    def __init__(self, limit: int = QUEUE_LIMIT) -> None:
        self._lock = threading.Lock()
        self._queue: deque[Command] = deque()
        self._limit = limit
        self._paused = False
        self._last_sequence: dict[str, int] = {}
        self._single_publisher = dict.fromkeys(COMMAND_KINDS, True)
        self.counters = InboxCounters()

    def __len__(self) -> int:
        with self._lock:
            return len(self._queue)

    def set_paused(self, paused: bool) -> None:
        """Switch between the paused bound (one per topic) and the running bound."""
        with self._lock:
            self._paused = paused
            if paused:
                latest = {command.kind: command for command in self._queue}
                kept = [c for c in self._queue if latest[c.kind] is c]
                self.counters.superseded_while_paused += len(self._queue) - len(kept)
                self._queue = deque(kept)

    def offer(self, command: Command, refusal: str | None, wrong_drive_mode: bool = False) -> bool:
        """Queue ``command`` unless ``refusal`` (why it is invalid) is given; True if queued.

        ``wrong_drive_mode``: the refusal is that the command is the other drive mode's.
        """
        with self._lock:
            if refusal is not None:
                self.counters.rejected[command.kind] += 1
                self.counters.rejected_wrong_drive_mode += wrong_drive_mode
                return False
            queue = self._queue
            if self._paused:
                for index, waiting in enumerate(queue):
                    if waiting.kind == command.kind:
                        del queue[index]
                        self.counters.superseded_while_paused += 1
                        break
            elif len(queue) >= self._limit:
                queue.popleft()
                self.counters.dropped_queue_full += 1
            queue.append(command)
            return True

    def take(self) -> list[Command]:
        """Every queued command, oldest first (the caller applies them)."""
        with self._lock:
            commands = list(self._queue)
            self._queue.clear()
            self.counters.applied += len(commands)
            return commands

    # -- commands that never arrived -----------------------------------------------------
    def set_single_publisher(self, kind: str, single: bool) -> None:
        """Whether ``kind`` has one publisher: only then do sequence gaps count as losses
        (the message info carries no publisher id to tell interleaved streams apart)."""
        with self._lock:
            self._single_publisher[kind] = single

    def note_sequence(self, kind: str, sequence: int | None) -> None:
        """Count the messages skipped before this publication sequence number."""
        if sequence is None or sequence <= 0:
            return  # the middleware does not number publications
        with self._lock:
            last = self._last_sequence.get(kind)
            self._last_sequence[kind] = sequence
            if last is not None and sequence > last + 1 and self._single_publisher[kind]:
                self.counters.sequence_gaps += sequence - last - 1

    def note_lost(self, kind: str, count_change: int) -> None:
        """Count messages the middleware reported lost (``message_lost`` event)."""
        with self._lock:
            self.counters.lost_events += count_change
            if kind not in self._last_sequence or not self._single_publisher[kind]:
                self.counters.lost_events_not_in_gaps += count_change

    def snapshot(self) -> tuple[InboxCounters, int]:
        """A copy of the counters and the queue length, consistent with each other."""
        with self._lock:
            counters = InboxCounters(**{**vars(self.counters)})
            counters.rejected = dict(self.counters.rejected)
            return counters, len(self._queue)

