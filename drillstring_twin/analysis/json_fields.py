"""Typed, field-named checks of the values of a parsed JSON document."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class FieldError(ValueError):
    """A value of a JSON document is missing or malformed; ``field`` names it (dotted)."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


def shown(value: Any) -> str:
    """``repr(value)``, cut to 40 characters for an error message."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def first_non_finite(value: Any, where: str = "") -> str | None:
    """Dotted name of the first NaN or infinite number in a JSON value, or None."""
    if isinstance(value, float) and not math.isfinite(value):
        return where
    children: Any = ()
    if isinstance(value, dict):
        children = value.items()
    elif isinstance(value, list):
        children = enumerate(value)
    for key, child in children:
        name = f"{where}[{key}]" if isinstance(key, int) else f"{where}.{key}".lstrip(".")
        found = first_non_finite(child, name)
        if found is not None:
            return found
    return None


class FieldReader:
    """Typed access to the values of a parsed JSON document.

    Each method checks one value and returns it typed, or raises :class:`FieldError` naming
    ``field``. :attr:`field` remembers the field last opened with :meth:`get`, so that a
    caller can name it when a later computation on its value fails.
    """

    def __init__(self) -> None:
        self.field = ""

    def get(self, record: dict[str, Any], key: str, where: str = "") -> Any:
        """``record[key]``, the field ``where.key``."""
        self.field = f"{where}.{key}" if where else key
        if key not in record:
            raise FieldError(self.field, "missing")
        return record[key]

    def object(self, value: Any, field: str) -> dict[str, Any]:
        """A JSON object."""
        if not isinstance(value, dict):
            raise FieldError(field, f"must be an object, not {type(value).__name__}")
        return value

    def list(self, value: Any, field: str, size: int | None = None) -> list[Any]:
        """A JSON list (of ``size`` entries when given)."""
        if not isinstance(value, list):
            raise FieldError(field, f"must be a list, not {type(value).__name__}")
        if size is not None and len(value) != size:
            raise FieldError(field, f"must have {size} entries, not {len(value)}")
        return value

    def text(self, value: Any, field: str) -> str:
        """A string."""
        if not isinstance(value, str):
            raise FieldError(field, f"must be text, not {type(value).__name__}")
        return value

    def flag(self, value: Any, field: str) -> bool:
        """``true`` or ``false``."""
        if not isinstance(value, bool):
            raise FieldError(field, f"must be true or false, not {shown(value)}")
        return value

    def integer(self, value: Any, field: str, least: int, most: int) -> int:
        """An integer in ``[least, most]`` (not a boolean)."""
        if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
            raise FieldError(field, f"must be an integer in [{least}, {most}], not {shown(value)}")
        return value

    def number(self, value: Any, field: str) -> float:
        """A finite number (not a boolean)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FieldError(field, f"{shown(value)} is not a finite number")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise FieldError(field, "is not a finite number")
        return number

    def numbers(self, value: Any, field: str, allow_null: bool) -> np.ndarray[Any, Any]:
        """A list of finite numbers as an array (``null`` read as NaN when ``allow_null``)."""
        items = self.list(value, field)
        out = np.empty(len(items))
        for i, v in enumerate(items):
            out[i] = math.nan if v is None and allow_null else self.number(v, f"{field}[{i}]")
        return out

    def strings(self, value: Any, field: str, size: int) -> tuple[str, ...]:
        """A list of ``size`` strings."""
        items = self.list(value, field, size)
        return tuple(self.text(v, f"{field}[{i}]") for i, v in enumerate(items))
