"""How a computed record (a boundary file, its stick-slip families) was produced."""

from __future__ import annotations

import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from typing import Any


def package_version() -> str:
    """The installed version of this package (``unknown`` when not installed)."""
    try:
        return version("drillstring_twin")
    except PackageNotFoundError:
        return "unknown"


@dataclass(frozen=True)
class Provenance:
    """How a set of boundaries was produced."""

    command: str
    package_version: str
    created_utc: str
    computation_time_s: dict[str, float]
    executor: str = ""
    interrupted: bool = False

    @classmethod
    def now(
        cls, command: str, computation_time_s: dict[str, float], executor: str = "",
        interrupted: bool = False,
    ) -> Provenance:
        """Provenance of boundaries made now by this package."""
        created = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        return cls(command, package_version(), created, computation_time_s, executor, interrupted)


def provenance_record(provenance: Provenance) -> dict[str, Any]:
    """The ``provenance`` record of a file (boundary files of either drive mode, and their
    stick-slip families)."""
    return {
        "command": provenance.command,
        "package_version": provenance.package_version,
        "created_utc": provenance.created_utc,
        "computation_time_s": dict(provenance.computation_time_s),
        "executor": provenance.executor,
        "interrupted": provenance.interrupted,
    }
