"""Where the configuration files are found: the ament index, else the interpreter's
prefix, else the source tree (drillstring_twin.resources)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from drillstring_twin import resources


def _without_ament_index(monkeypatch: pytest.MonkeyPatch) -> None:
    # a None entry in sys.modules makes `import ament_index_python.packages` raise ImportError
    monkeypatch.setitem(sys.modules, "ament_index_python", None)
    monkeypatch.setitem(sys.modules, "ament_index_python.packages", None)


def test_the_installed_share_directory_holds_the_configuration() -> None:
    share = resources.share_directory()
    assert share.name == "drillstring_twin"
    assert resources.config_file("simulator.yaml").is_file()
    assert resources.config_file("scenarios", "default.yaml").is_file()


def test_without_an_ament_index_the_interpreter_prefix_is_used(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _without_ament_index(monkeypatch)
    (tmp_path / "share" / "drillstring_twin").mkdir(parents=True)
    monkeypatch.setattr(resources.sys, "prefix", str(tmp_path))
    share = tmp_path / "share" / "drillstring_twin"
    assert resources.share_directory() == share
    assert resources.config_file("a.yaml") == share / "config" / "a.yaml"


def test_without_index_or_prefix_the_tree_around_the_package_is_used(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _without_ament_index(monkeypatch)
    monkeypatch.setattr(resources.sys, "prefix", str(tmp_path))  # no share/ there
    expected = Path(resources.__file__).resolve().parents[1]
    assert resources.share_directory() == expected
    assert (expected / "drillstring_twin" / "resources.py").is_file()
