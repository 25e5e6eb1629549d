"""The simulator's regime tracking: a sliding window of bit speeds classified every few steps."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drillstring_twin.model import RegimeReport, classify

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


class RegimeTracker:
    """Bit speeds (rad/s) at the publish rate, classified every ``stride`` samples."""

    def __init__(self, samples: int, stride: int, sample_period_s: float) -> None:
        self.window = SampleWindow(samples)
        self.stride = stride
        self.sample_period_s = sample_period_s
        self.report: RegimeReport | None = None
        self._since_classified = 0

    def restart(self, samples: int, stride: int, sample_period_s: float) -> None:
        """Forget the samples (after a reset, or when units or spacing change)."""
        self.window = SampleWindow(samples)
        self.stride, self.sample_period_s = stride, sample_period_s
        self._since_classified = 0

    def resize(self, samples: int, stride: int) -> None:
        """Keep the latest samples in a window of another length."""
        self.window = self.window.resized(samples)
        self.stride = stride

    def add(self, bit_speed: float) -> bool:
        """Add a sample; True when the classified regime changed."""
        self.window.append(bit_speed)
        self._since_classified += 1
        if self._since_classified < self.stride or len(self.window) < 2:
            return False  # (one sample says nothing about a regime)
        self._since_classified = 0
        previous = self.report.regime if self.report is not None else None
        self.report = classify(self.window.values(), self.sample_period_s, previous=previous)
        return self.report.regime != previous
