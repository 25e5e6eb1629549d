"""Node parameter specifications: the one table format every node declares from.

A :class:`ParameterSpec` is the single source of a parameter's name, default, unit, range
(numbers) or choices (strings), and when an accepted change takes effect.
:mod:`drillstring_twin.nodes.parameters` turns specs into ROS descriptors and callbacks;
nothing here imports ROS, so settings built on specs can be tested without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

ParameterValue = bool | int | float | str | tuple[str, ...]
"""A parameter's value; a tuple default declares a string array (rclpy returns a list)."""


class Apply(StrEnum):
    """When an accepted parameter change takes effect."""

    NEXT_STEP = "next step"
    NEXT_RESET = "next reset"
    NEXT_ADVISORY = "next advisory"
    START_UP = "start-up only (read-only)"


@dataclass(frozen=True)
class ParameterSpec:
    """A node parameter: default, unit, inclusive range (numbers) or choices (strings)."""

    name: str
    default: ParameterValue
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    apply: Apply = Apply.NEXT_STEP

    def refusal(self, value: Any) -> str | None:
        """Why ``value`` is not acceptable for this parameter (type, range, choice), or None."""
        reason = self.descriptor_refusal(value)
        if reason is None and self.choices and value not in self.choices:
            reason = f"{self.name} must be one of {', '.join(self.choices)}; got {value!r}"
        return reason

    def descriptor_refusal(self, value: Any) -> str | None:
        """What the ROS descriptor refuses (type, finite, range), or None."""
        expected = type(self.default)
        if expected is tuple:
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                return f"{self.name} must be a list of strings, got {value!r}"
            return None
        if type(value) is not expected:  # bool is not int, int is not float (ROS typing)
            return (
                f"{self.name} must be of type {expected.__name__}, "
                f"got {type(value).__name__} {value!r}"
            )
        if isinstance(value, float) and not math.isfinite(value):
            return f"{self.name} must be finite, got {value}"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.low is not None and value < self.low:
                return f"{self.name} must be >= {self.low:g}, got {value:g}"
            if self.high is not None and value > self.high:
                return f"{self.name} must be <= {self.high:g}, got {value:g}"
        return None
