"""JSON and figure output (drillstring_twin.output, drillstring_twin.plots)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from drillstring_twin import output, plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_json_to_standard_output_is_only_the_document(capsys: pytest.CaptureFixture[str]) -> None:
    output.write_json({"regime": "stick_slip", "period": 12.5, "events": [1, 2]}, "-")
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {"regime": "stick_slip", "period": 12.5, "events": [1, 2]}
    assert captured.out.endswith("}\n")
    assert captured.err == ""


def test_json_to_a_file_creates_its_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "a" / "b" / "result.json"
    output.write_json({"n": 3}, str(target))
    assert json.loads(target.read_text()) == {"n": 3}
    assert capsys.readouterr().out == ""


def test_json_refuses_what_json_cannot_hold(tmp_path: Path) -> None:
    with pytest.raises(TypeError):
        output.write_json({"bad": object()}, str(tmp_path / "x.json"))
    assert not (tmp_path / "x.json").exists()


def test_save_figure_writes_a_png_and_closes_the_figure(tmp_path: Path) -> None:
    figure, axis = plt.subplots()
    axis.plot([0, 1], [1, 0])
    number = figure.number
    saved = output.save_figure(figure, tmp_path / "deep" / "fig.png")
    assert saved == tmp_path / "deep" / "fig.png"
    assert saved.read_bytes().startswith(PNG_MAGIC)
    assert number not in plt.get_fignums()


@pytest.mark.parametrize(
    ("name", "colour"),
    [("rotary_table", "black"), ("pipe", "tab:blue"), ("pipe7", "tab:blue"), ("bit", "tab:green"),
     ("collar", "tab:red"), ("unknown", "grey")],
)
def test_disk_colours(name: str, colour: str) -> None:
    assert plots._disk_colour(name) == colour


def _capture_figure(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """Replace plots.save_figure by one that records the figure's texts before saving."""
    seen: dict[str, Any] = {}

    def record(figure: Any, path: str | Path) -> Path:
        upper, lower = figure.axes
        seen["upper_legend"] = [t.get_text() for t in upper.get_legend().get_texts()]
        seen["lower_legend"] = [t.get_text() for t in lower.get_legend().get_texts()]
        seen["title"] = upper.get_title()
        seen["xlabel"] = lower.get_xlabel()
        seen["lines"] = {line.get_label(): line.get_color() for line in upper.get_lines()}
        seen["static"] = lower.get_lines()[1].get_ydata()
        seen["bands"] = len(upper.patches)
        return output.save_figure(figure, path)

    monkeypatch.setattr(plots, "save_figure", record)
    return seen


def test_time_response_with_regime_bands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _capture_figure(monkeypatch)
    t = np.linspace(0.0, 10.0, 50)
    path = plots.time_response(
        tmp_path / "response.png", t,
        {"rotary_table": np.ones_like(t), "pipe1": 0.5 * t, "bit": np.sin(t)},
        np.cos(t), 3.0, regimes=[(0.0, 4.0, "constant_rotation"), (4.0, 6.0, "stick_slip"),
                                 (6.0, 10.0, "constant_rotation")],
        title="Fig. 3", time_label="t [s]",
    )
    assert path.read_bytes().startswith(PNG_MAGIC)
    # disks, then each regime once, in order of first appearance
    assert seen["upper_legend"] == [
        "rotary_table", "pipe1", "bit", "constant_rotation", "stick_slip"
    ]
    assert seen["lower_legend"] == ["torque on bit", "static friction (break-away)"]
    assert seen["lines"] == {"rotary_table": "black", "pipe1": "tab:blue", "bit": "tab:green"}
    assert seen["bands"] == 3
    assert seen["title"] == "Fig. 3"
    assert seen["xlabel"] == "t [s]"
    np.testing.assert_array_equal(seen["static"], np.full(t.shape, 3.0))  # scalar broadcast


def test_time_response_without_regimes_takes_a_varying_static_level(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _capture_figure(monkeypatch)
    t = np.arange(5.0)
    plots.time_response(tmp_path / "r.png", t, {"bit": t}, t, 2.0 * t)
    assert seen["upper_legend"] == ["bit"]
    assert seen["bands"] == 0
    assert seen["title"] == ""
    assert seen["xlabel"] == "nondimensional time"
    np.testing.assert_array_equal(seen["static"], 2.0 * t)
