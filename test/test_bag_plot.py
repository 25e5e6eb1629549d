"""``bag plot``'s command panel and advisory band: the readers, the step series, the figure.

Bags are written with :class:`drillstring_twin.bags.BagWriter` (no ROS traffic): 2 s of
joint_states and bit_torque at 100 Hz (stamps 0.01 s apart, log times 10 ms apart, so the
plot's time is the log time since the start), with commands, the simulator's operating point
on /diagnostics and the advisor's advisories and recommendations at chosen times.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from PIL import Image
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from drillstring_twin.bag_cli import register_cli
from drillstring_twin.bags import BagError, BagWriter, TopicInfo, qos_profile
from drillstring_twin.bags.command_series import Timeline, level_changes, read_commands
from drillstring_twin.bags.metadata import INFINITE_NANOSECONDS
from drillstring_twin.bags.plot import command_panel, plot_bag
from drillstring_twin.bags.reading import open_bag, read_advisories
from drillstring_twin.bags.writer import message_definition
from drillstring_twin.plots import CommandPanel, StepLine

JOINTS = ["rotary_table", "pipe_1", "collar", "bit"]
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
STEPS = 200  # joint_states at 0.01 s .. 2.00 s
QOS = qos_profile(
    "unknown", 0, "reliable", "volatile", INFINITE_NANOSECONDS, INFINITE_NANOSECONDS,
    "automatic", INFINITE_NANOSECONDS, False,
)  # fmt: skip
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)

# (plot time s, level byte, region, recommendation)
ADVISORIES = [
    (-0.5, 3, "unknown", "none"),  # before the first joint_states: in force at the start
    (0.2, 1, "tristable", "raise_torque"),
    (0.8, 2, "monostable_sticking", "none"),
    (1.4, 0, "monostable_rotation", "hold"),
]


def log_time(seconds: float) -> int:
    """The log time of plot time ``seconds`` (joint_states: step k at k * 10 ms)."""
    return T0 + round(seconds * 1000) * MS


def diagnostic_status(name: str, values: dict[str, str], level: int = 0) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=bytes([level]), name=name, message="",
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )  # fmt: skip


def write_run(
    path: Path,
    commands: dict[str, Sequence[tuple[float, float]]] = {},  # noqa: B006 (read only)
    statuses: Sequence[tuple[float, DiagnosticStatus]] = (),
    advisories: Sequence[tuple[float, int, str, str]] = (),
) -> Path:
    """A bag of the twin's states with ``commands`` (topic -> (time s, value)) on Float64
    topics, ``/diagnostics`` ``statuses`` and ``advisory`` messages at the times given."""
    writer = BagWriter(path)

    def add(name: str, msgtype: str) -> int:
        return writer.add_topic(TopicInfo(name, msgtype, message_definition(msgtype)[1], [QOS]))

    joints = add("/joint_states", "sensor_msgs/msg/JointState")
    bit = add("/bit_torque", "geometry_msgs/msg/WrenchStamped")
    for step in range(1, STEPS + 1):
        state = JointState(name=JOINTS, position=[0.0] * 4, velocity=[1.0] * 4, effort=[0.0] * 4)
        wrench = WrenchStamped()
        for message in (state, wrench):
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(step * 10 * MS, 10**9)
        wrench.wrench.torque.z, wrench.wrench.force.z = 2000.0, 25_000.0
        writer.write(joints, log_time(step / 100), 0, bytes(serialize_message(state)))
        writer.write(bit, log_time(step / 100), 0, bytes(serialize_message(wrench)))
    for topic, samples in commands.items():
        handle = add(topic, "std_msgs/msg/Float64")
        for at, value in samples:
            writer.write(handle, log_time(at), 0, bytes(serialize_message(Float64(data=value))))
    if statuses:
        handle = add("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for at, status in statuses:
            data = bytes(serialize_message(DiagnosticArray(status=[status])))
            writer.write(handle, log_time(at), 0, data)
    if advisories:
        handle = add("/advisory", "diagnostic_msgs/msg/DiagnosticArray")
        for at, level, region, recommendation in advisories:
            status = diagnostic_status(
                "multistability_advisor: advisory",
                {"region": region, "recommendation": recommendation}, level,
            )  # fmt: skip
            status.message = f"{region}; {recommendation}"
            data = bytes(serialize_message(DiagnosticArray(status=[status])))
            writer.write(handle, log_time(at), 0, data)
    writer.close()
    return path


TORQUE_RUN = {
    "/cmd/wob": [(0.5, 26_000.0), (1.0, 28_000.0), (1.0, 29_000.0), (1.5, 29_000.0)],
    "/cmd/surface_torque": [(0.6, 3200.0), (1.2, 3300.0)],
    "/advisor/recommended_surface_torque": [(0.2, 3400.0), (1.4, 3300.0)],
    "/advisor/recommended_wob": [(0.2, 26_000.0), (1.4, 29_000.0)],
}
REGIME_STATUS = (
    0.1,
    diagnostic_status(
        "drillstring_simulator: regime", {"wob_n": "24000.0", "surface_torque_nm": "3100.0"}
    ),
)


@pytest.fixture(scope="module")
def torque_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(
        tmp_path_factory.mktemp("plot") / "torque", TORQUE_RUN, [REGIME_STATUS], ADVISORIES
    )


def timeline() -> Timeline:
    """The plot's time axis of :func:`write_run`'s bags: the joint_states stamps."""
    steps = np.arange(1, STEPS + 1)
    return Timeline(T0 + steps * 10 * MS, steps / 100)


def panel_of(path: Path) -> CommandPanel | None:
    with open_bag(path) as reader:
        commands = read_commands(reader, path)
        advisories = read_advisories(reader, path)
    return command_panel(commands, advisories, timeline())


def corners(line: StepLine) -> list[tuple[float, float]]:
    """A step line's corners, times rounded to the 10 ms of the bag."""
    time, value = np.asarray(line.time), np.asarray(line.value)
    return [(round(float(t), 3), float(v)) for t, v in zip(time, value, strict=True)]


def test_read_advisories_returns_the_levels_regions_and_times_written(torque_run: Path) -> None:
    with open_bag(torque_run) as reader:
        advisories = read_advisories(reader, torque_run)
    assert [(a.level, a.region, a.recommendation) for a in advisories] == [
        ("STALE", "unknown", "none"),
        ("WARN", "tristable", "raise_torque"),
        ("ERROR", "monostable_sticking", "none"),
        ("OK", "monostable_rotation", "hold"),
    ]
    assert [a.log_ns for a in advisories] == [log_time(at) for at, *_ in ADVISORIES]
    assert advisories[1].message == "tristable; raise_torque"
    bands = timeline().bands(level_changes([*advisories, advisories[-1]]))  # a repeat merged
    assert [(round(start, 3), round(end, 3), value) for start, end, value in bands] == [
        (0.01, 0.2, ("STALE", "unknown")),
        (0.2, 0.8, ("WARN", "tristable")),
        (0.8, 1.4, ("ERROR", "monostable_sticking")),
        (1.4, 2.0, ("OK", "monostable_rotation")),
    ]


def test_steps_hold_each_value_until_the_next_over_the_whole_axis() -> None:
    timeline = Timeline(np.array([0, 10, 20, 30]), np.array([0.0, 1.0, 2.0, 3.0]))
    # before the axis (clamped to its start), twice at one time (the last wins), a repeat
    time, value = timeline.steps([-5, 15, 15, 22, 25], [7.0, 1.0, 2.0, 2.0, 4.0], initial=9.0)
    np.testing.assert_allclose(time, [0.0, 1.5, 2.5, 3.0])
    np.testing.assert_allclose(value, [7.0, 2.0, 4.0, 4.0])
    # no value known before the first: NaN (no line) until it; NaN in between breaks it
    time, value = timeline.steps([10, 20], [5.0, math.nan])
    np.testing.assert_allclose(time, [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(value, [math.nan, 5.0, math.nan, math.nan])
    # changes: those overtaken before the axis starts are dropped, the last lasts to its end
    assert timeline.bands([(-9, "a"), (-1, "b"), (25, "c")]) == [(0.0, 2.5, "b"), (2.5, 3.0, "c")]


def test_command_panel_draws_the_commands_from_the_reported_operating_point(
    torque_run: Path,
) -> None:
    panel = panel_of(torque_run)
    assert panel is not None
    assert (panel.left_label, panel.right_label, panel.note) == (
        "WOB [kN]", "surface torque [N m]", ""
    )
    wob, wob_advised = panel.left
    torque, torque_advised = panel.right
    assert (wob.label, wob.recommended, wob_advised.recommended) == ("WOB command", False, True)
    # 24 kN reported by the simulator until the first command, 28 kN overtaken at once
    assert corners(wob) == [(0.01, 24.0), (0.5, 26.0), (1.0, 29.0), (2.0, 29.0)]
    assert corners(torque) == [(0.01, 3100.0), (0.6, 3200.0), (1.2, 3300.0), (2.0, 3300.0)]
    # the recommendation breaks where the advisory had none (ERROR at 0.8 s)
    advised = corners(torque_advised)
    assert [t for t, _ in advised] == [0.01, 0.2, 0.8, 1.4, 2.0]
    assert advised[1:2] == [(0.2, 3400.0)] and advised[3:] == [(1.4, 3300.0), (2.0, 3300.0)]
    assert math.isnan(advised[0][1]) and math.isnan(advised[2][1])


def test_without_a_reported_operating_point_the_line_starts_at_the_first_command(
    tmp_path: Path,
) -> None:
    path = write_run(tmp_path / "bare", {"/cmd/wob": [(0.5, 26_000.0), (0.7, math.nan)]})
    panel = panel_of(path)
    assert panel is not None and panel.right == []
    (wob,) = panel.left
    time, value = corners(wob)[0], corners(wob)[1:]
    assert time[0] == 0.01 and math.isnan(time[1])
    assert value == [(0.5, 26.0), (2.0, 26.0)]  # the NaN command is refused, not drawn
    assert panel.note.startswith("1 refused command")


def test_a_speed_driven_run_shows_the_setpoint_in_rpm(tmp_path: Path) -> None:
    top_drive = diagnostic_status(
        "drillstring_simulator: top drive", {"drive_mode": "speed", "setpoint_command_rad_s": "5.0"}
    )
    regime = diagnostic_status(
        "drillstring_simulator: regime", {"wob_n": "50000.0", "surface_torque_nm": "4100.0"}
    )
    path = write_run(
        tmp_path / "speed",
        {"/cmd/surface_speed": [(1.0, 6.0)], "/advisor/recommended_surface_speed": [(0.3, 7.0)]},
        [(0.1, regime), (0.1, top_drive)],
    )
    panel = panel_of(path)
    assert panel is not None
    assert panel.right_label == "speed setpoint [rpm]"
    setpoint, advised = panel.right
    assert setpoint.label == "speed setpoint command"
    np.testing.assert_allclose(setpoint.value, np.array([5.0, 6.0, 6.0]) * RPM_PER_RAD_S)
    np.testing.assert_allclose(advised.value[1:], [7.0 * RPM_PER_RAD_S] * 2)


def image_height(path: Path) -> int:
    with Image.open(path) as image:
        return int(image.size[1])


def test_plot_adds_the_panels_when_recorded_and_stays_as_before_without(
    torque_run: Path, tmp_path: Path
) -> None:
    png, level = plot_bag(torque_run, tmp_path / "full.png")
    assert level.source == "model defaults"
    plain, _ = plot_bag(write_run(tmp_path / "plain"), tmp_path / "plain.png")
    assert image_height(plain) == 720  # 9 x 6 in at 120 dpi: speeds and torque on bit only
    assert image_height(png) > 1.5 * image_height(plain)  # + commands + advisory band
    advisory_only = write_run(tmp_path / "advisory", advisories=ADVISORIES)
    png, _ = plot_bag(advisory_only, tmp_path / "advisory.png")
    assert image_height(plain) < image_height(png) < image_height(tmp_path / "full.png")


def run_plot(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    register_cli(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["bag", "plot", *argv])
    return int(args.func(args))


def test_an_advisory_of_an_unknown_level_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_run(tmp_path / "bad", advisories=[(0.5, 7, "tristable", "hold")])
    with pytest.raises(BagError, match="level 7, not one of OK/WARN/ERROR/STALE"):
        plot_bag(path, tmp_path / "x.png")
    assert run_plot(str(path), "--png", str(tmp_path / "x.png")) == 1
    error = capsys.readouterr().err
    assert error.startswith("drillstring-twin bag plot: error:") and error.count("\n") == 1
    assert not (tmp_path / "x.png").exists()


def test_an_advisory_without_the_advisors_status_is_refused(tmp_path: Path) -> None:
    path = write_run(tmp_path / "empty_status")
    writer_path = tmp_path / "foreign"
    writer = BagWriter(writer_path)
    msgtype = "diagnostic_msgs/msg/DiagnosticArray"
    handle = writer.add_topic(
        TopicInfo("/advisory", msgtype, message_definition(msgtype)[1], [QOS])
    )
    writer.write(handle, T0, 0, bytes(serialize_message(DiagnosticArray(status=[]))))
    writer.close()
    with open_bag(writer_path) as reader, pytest.raises(BagError, match="holds 0 "):
        read_advisories(reader, writer_path)
    with open_bag(path) as reader:
        assert read_advisories(reader, path) == []
