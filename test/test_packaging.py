"""The package is laid out as ament_python expects, by pip and by colcon."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest
from conftest import ColconBuild

PACKAGE = "drillstring_twin"
EXECUTABLE = "drillstring-twin"

REQUIRED_EXEC_DEPENDS = {
    "rclpy",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "std_srvs",
    "rosgraph_msgs",
    "rcl_interfaces",
    "builtin_interfaces",
    "python3-numpy",
    "python3-scipy",
    "python3-yaml",
    "python3-matplotlib",
    "python3-numba",
}


def _parse_package_xml(path: Path) -> ElementTree.Element:
    return ElementTree.parse(path).getroot()


def test_package_xml_lists_dependencies(repo_root: Path) -> None:
    root = _parse_package_xml(repo_root / "package.xml")
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    assert root.findtext("version") == "0.1.0"
    assert root.findtext("license") == "Apache-2.0"
    assert root.findtext("export/build_type") == "ament_python"
    exec_depends = {element.text for element in root.iter("exec_depend")}
    assert exec_depends >= REQUIRED_EXEC_DEPENDS, REQUIRED_EXEC_DEPENDS - exec_depends
    assert "python3-pytest" in {element.text for element in root.iter("test_depend")}


def test_installed_version_matches_package_xml(repo_root: Path) -> None:
    version = _parse_package_xml(repo_root / "package.xml").findtext("version")
    assert importlib.metadata.version(PACKAGE) == version


def test_installed_share_files(repo_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    prefix = Path(sys.prefix)
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file(), f"no ament resource marker at {marker} (editable install?)"
    installed_xml = prefix / "share" / PACKAGE / "package.xml"
    assert installed_xml.is_file()
    assert installed_xml.read_bytes() == (repo_root / "package.xml").read_bytes()

    for source in sorted((repo_root / "config").rglob("*")):
        if source.is_file() and not source.name.startswith("."):
            relative = source.relative_to(repo_root)
            assert (prefix / "share" / PACKAGE / relative).is_file(), relative

    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return  # no ament_index_python here: the files above are what it would read
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    share = Path(get_package_share_directory(PACKAGE))
    assert share.resolve() == (prefix / "share" / PACKAGE).resolve()


def test_colcon_build(colcon_build: ColconBuild) -> None:
    assert colcon_build.returncode == 0, colcon_build.output

    prefix = colcon_build.prefix
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file()
    assert (prefix / "share" / PACKAGE / "package.xml").is_file()
    executable = prefix / "lib" / PACKAGE / EXECUTABLE
    assert executable.is_file(), f"no {executable}"
    for node in ("simulator", "scenario", "advisor", "recorder", "live_view"):
        assert (prefix / "lib" / PACKAGE / node).is_file(), f"no {node} for ros2 run"

    result = subprocess.run(
        [str(executable), "--help"],
        cwd=colcon_build.root,
        env=colcon_build.environment(),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "simulate" in result.stdout
