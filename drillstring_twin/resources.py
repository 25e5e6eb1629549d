"""Where the installed configuration files are (``share/drillstring_twin`` on a ROS install)."""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = "drillstring_twin"


def share_directory() -> Path:
    """The package's share directory: from the ament index, else next to the interpreter,
    else the source tree (when run from a checkout without installing)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError):
        pass  # no ament index, AMENT_PREFIX_PATH unset, or the package is not in it
    installed = Path(sys.prefix) / "share" / PACKAGE
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[1]


def config_file(*parts: str) -> Path:
    """A file under the package's ``config`` directory."""
    return share_directory().joinpath("config", *parts)
