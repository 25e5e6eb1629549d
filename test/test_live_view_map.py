"""The live view without ROS: its payloads (rpm, NaN as null, the advisory's keys) and its
map state (which map, the trail, when it is drawn again)."""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
from PIL import Image

from drillstring_twin.analysis.twin_inputs import model_values
from drillstring_twin.model import ModelParameters, SIScale
from drillstring_twin.nodes import live_view_channels as channels
from drillstring_twin.nodes.live_view_map import LiveMap, MapSettings
from drillstring_twin.resources import config_file

SIZE = (640, 480)


def published(params: ModelParameters | None = None, **extra: str) -> dict[str, str]:
    """A torque-driven twin's ``model parameters`` status, as the simulator writes it."""
    params = params or ModelParameters()
    values = {key: repr(value) for key, value in model_values(params, SIScale()).items()}
    return values | {"n_pipes": repr(params.n_pipes), "drive_mode": "'torque'"} | extra


def live_map(**settings: float) -> LiveMap:
    return LiveMap(MapSettings(config_file("boundaries"), *SIZE, **settings))  # type: ignore[arg-type]


def test_speeds_are_given_in_rad_s_and_rpm_and_nan_is_null() -> None:
    payload = channels.speed_payload(2_500_000_000, [1.0, 2.0, 3.0, math.nan, -0.5])
    assert payload["timestamp"] == {"sec": 2, "nsec": 500_000_000}
    assert payload["table_rad_s"] == 1.0
    assert payload["table_rpm"] == pytest.approx(60.0 / (2.0 * math.pi))
    assert payload["pipe_rad_s"] == [2.0, 3.0]
    to_rpm = 60.0 / (2.0 * math.pi)
    assert payload["pipe_rpm"] == pytest.approx([2.0 * to_rpm, 3.0 * to_rpm])
    assert payload["collar_rad_s"] is None and payload["collar_rpm"] is None
    assert payload["bit_rpm"] == pytest.approx(-0.5 * to_rpm)
    json.dumps(payload, allow_nan=False)  # valid JSON: no NaN


def test_the_advisory_carries_every_key_as_text_and_numbers_where_they_are_numbers() -> None:
    values = {"region": "tristable", "monostable_margin_nm": "-379.8",
              "margin_GR-SL_nm": "nan", "recommendation": "raise_torque",
              "recommended_surface_torque_nm": "3571.03", "recommended_wob_n": "27692.2"}
    payload = channels.advisory_payload(0, 1, "tristable; raise the torque", values)
    assert (payload["level"], payload["level_value"], payload["region"]) == ("WARN", 1, "tristable")
    assert payload["values"] == values
    assert payload["numbers"] == {"monostable_margin_nm": -379.8, "margin_GR-SL_nm": None,
                                  "recommended_surface_torque_nm": 3571.03,
                                  "recommended_wob_n": 27692.2}
    json.dumps(payload, allow_nan=False)
    assert channels.recommended_point("torque", values) == (27692.2, 3571.03)
    assert channels.recommended_point("speed", values) is None  # no setpoint recommended
    assert channels.recommended_point("torque", {"recommendation": "none"}) is None


def test_every_schema_is_json_with_a_timestamp() -> None:
    topics = [spec.topic for spec in channels.JSON_CHANNELS]
    assert len(set(topics)) == len(topics) and channels.MAP_CHANNEL not in topics
    for spec in channels.JSON_CHANNELS:
        schema = json.loads(spec.schema())
        assert schema["type"] == "object" and "timestamp" in schema["properties"]


def test_commands_know_their_operating_point_only_when_both_values_are_known() -> None:
    commands = channels.Commands(wob_n=20e3)
    assert commands.point is None
    assert channels.Commands(wob_n=20e3, surface_torque_nm=3e3).point == (20e3, 3e3)
    speed = channels.Commands(drive_mode="speed", wob_n=20e3, surface_torque_nm=3e3)
    assert speed.point is None  # the speed plane needs the setpoint
    payload = channels.commands_payload(0, channels.Commands(
        drive_mode="speed", wob_n=20e3, speed_setpoint_rad_s=2 * math.pi))
    assert payload["speed_setpoint_rpm"] == pytest.approx(60.0)
    assert payload["surface_torque_nm"] is None and payload["wob_kn"] == 20.0


def test_nothing_is_drawn_until_the_twin_and_its_pipe_count_are_known() -> None:
    view = live_map()
    assert view.draw(0.0) is None and "model parameters" in view.status
    view.observe_twin(published())
    assert view.draw(1.0) is None and "pipe count" in view.status
    view.set_pipe_count(1)
    png = view.draw(2.0)
    assert png is not None and view.status.startswith("torque-driven twin, n = 1")
    assert Image.open(io.BytesIO(png)).size == SIZE


def test_boundary_files_of_another_model_give_no_map_and_say_why() -> None:
    view = live_map()
    view.observe_twin(published(ModelParameters(mu_sb=0.81)))
    view.set_pipe_count(1)
    assert view.draw(0.0) is None
    assert view.status.startswith("no map:") and "mu_sb" in view.status


def test_a_speed_driven_twin_without_its_map_says_which_map_is_missing(tmp_path: Path) -> None:
    view = LiveMap(MapSettings(tmp_path, *SIZE))
    view.observe_twin(published(drive_mode="'speed'", rig="'land_3000m'"))
    view.set_pipe_count(20)
    assert view.draw(0.0) is None and view.status.startswith("no map:")


def test_the_trail_keeps_trail_s_of_changes_and_the_map_is_drawn_at_most_at_its_rate() -> None:
    view = live_map(trail_s=100.0, min_interval_s=0.5)
    view.observe_twin(published())
    view.set_pipe_count(1)
    view.draw(0.0)
    assert not view.due(10.0)  # nothing changed
    view.move(0.0, (20e3, 3000.0))
    view.move(5.0, (20e3, 3000.0))  # the same point: no new trail point
    view.move(50.0, (25e3, 3000.0))
    assert view.trail == [(20e3, 3000.0), (25e3, 3000.0)]
    assert view.due(10.0) and not view.due(0.2)  # changed, but drawn 0.2 s ago
    view.move(120.0, (30e3, 3100.0))  # the first point is now 120 s old
    assert view.trail == [(25e3, 3000.0), (30e3, 3100.0)]
    before = view.drawings
    assert view.draw(10.0) is not None and view.drawings == before + 1
    assert not view.due(20.0)
    view.recommend((30e3, 3600.0))
    assert view.due(20.0)


def _layout_paths(node: object) -> Iterator[str]:
    """Every message path and topic a layout's panels read."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("value", "path", "topicPath", "imageTopic") and isinstance(value, str):
                yield value
            else:
                yield from _layout_paths(value)
    elif isinstance(node, list):
        for item in node:
            yield from _layout_paths(item)


def test_the_shipped_layout_reads_only_channels_and_fields_the_live_view_serves() -> None:
    layout = json.loads(config_file("foxglove", "driller.json").read_text())
    schemas = {
        spec.topic: json.loads(spec.schema())["properties"] for spec in channels.JSON_CHANNELS
    }
    panels = set(layout["configById"])
    assert {"Plot", "StateTransitions", "Image", "Indicator"} <= {p.split("!")[0] for p in panels}
    paths = list(_layout_paths(layout["configById"]))
    assert channels.MAP_CHANNEL in paths and "/drillstring/speed.bit_rpm" in paths
    for path in paths:
        if path == channels.MAP_CHANNEL:
            continue
        topic, _, field = path.partition(".")
        assert topic in schemas, f"{path}: no such channel"
        assert field.split(".")[0] in schemas[topic], f"{path}: no such field"
    mosaic = json.dumps(layout["layout"])
    assert all(f'"{panel}"' in mosaic for panel in panels)  # every panel is placed
