"""The simulator's regime tracking: a sliding window of bit speeds classified every few steps."""

from __future__ import annotations

from drillstring_twin.model import RegimeReport, classify

from .simulator_window import SampleWindow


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
