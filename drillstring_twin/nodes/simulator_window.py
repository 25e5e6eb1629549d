"""A fixed-capacity sliding window of floats: regime samples, latency and lateness statistics."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class SampleWindow:
    """A fixed-capacity sliding window of floats with a contiguous, ordered view."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._buffer = np.zeros(2 * capacity)
        self._next = 0
        self._count = 0

    def append(self, value: float) -> None:
        """Add a sample, dropping the oldest when full."""
        self._buffer[self._next] = value
        self._buffer[self._next + self.capacity] = value
        self._next = (self._next + 1) % self.capacity
        self._count = min(self._count + 1, self.capacity)

    def __len__(self) -> int:
        return self._count

    def values(self) -> FloatArray:
        """The samples, oldest first (a view)."""
        if self._count < self.capacity:
            return self._buffer[: self._count]
        return self._buffer[self._next : self._next + self.capacity]

    def resized(self, capacity: int) -> SampleWindow:
        """A window of another capacity holding the latest samples of this one."""
        window = SampleWindow(capacity)
        for value in self.values()[-capacity:]:
            window.append(float(value))
        return window
