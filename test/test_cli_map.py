"""``drillstring-twin map``: the picture it writes, the run's path it reads from a bag, and
its one-line errors (exit code 2) for bad arguments and bad bags."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from PIL import Image
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from test_bags import topic  # the bag tests' topic with the recorder's reliable QoS

from drillstring_twin.bags import BagWriter
from drillstring_twin.cli import main
from drillstring_twin.cli_map import BagInputError, read_run_path
from drillstring_twin.cli_simulate import rig_argument
from drillstring_twin.model import ModelParameters, SIScale, disk_names, override_rig
from drillstring_twin.region_map import CURRENT_COLOUR

T0 = 1_700_000_000_000_000_000
SECOND = 1_000_000_000
SIZE = ("640", "480")


def float64(value: float) -> bytes:
    return bytes(serialize_message(Float64(data=value)))


def diagnostics(start: tuple[float, float] | None, model: dict[str, object]) -> bytes:
    """The simulator's regime status (the operating point) and model parameters status."""
    statuses = [DiagnosticStatus(name="drillstring_simulator: model parameters", values=[
        KeyValue(key=key, value=repr(value)) for key, value in model.items()])]
    if start is not None:
        statuses.append(DiagnosticStatus(name="drillstring_simulator: regime", values=[
            KeyValue(key="wob_n", value=f"{start[0]:.9g}"),
            KeyValue(key="surface_torque_nm", value=f"{start[1]:.9g}"),
        ]))
    return bytes(serialize_message(DiagnosticArray(status=statuses)))


def speed_twin_status(rig_name: str, pipes: int) -> dict[str, object]:
    """What a speed-driven simulator of a shipped rig publishes as its model (stiff PI)."""
    rig = override_rig(rig_argument(rig_name), {"pipe_elements": pipes})
    top_drive = rig.design_top_drive("stiff_pi")
    return {
        **asdict(rig.model_parameters()), **asdict(rig.si_scale()), "drive_mode": "speed",
        "rig": rig.name, "top_drive_controller": top_drive.controller,
        **{f"top_drive_{k}": v for k, v in asdict(top_drive.gains).items()},
        "top_drive_max_torque_nm": top_drive.max_torque_nm,
        "top_drive_speed_ramp_rad_s2": top_drive.speed_ramp_rad_s2,
    }


def write_bag(path: Path, commands: dict[str, list[tuple[float, float]]], pipes: int = 10,
              start: tuple[float, float] | None = (30e3, 3000.0),
              model: dict[str, object] | None = None) -> None:
    """joint_states (``pipes`` pipes), /diagnostics at 0.5 s (the first operating point,
    the ``model`` status if given) and ``commands``: topic -> [(seconds, value)]."""
    writer = BagWriter(path)

    def add(name: str, msgtype: str) -> int:
        return writer.add_topic(topic(name, msgtype))

    joints = add("/joint_states", "sensor_msgs/msg/JointState")
    names = disk_names(pipes)
    state = JointState(name=names, position=[0.0] * len(names), velocity=[1.0] * len(names),
                       effort=[0.0] * len(names))
    for k in range(3):
        writer.write(joints, T0 + k * SECOND, T0 + k * SECOND, bytes(serialize_message(state)))
    if start is not None or model:
        status = add("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        writer.write(status, T0 + SECOND // 2, T0, diagnostics(start, model or {}))
    for name, samples in commands.items():
        handle = add(name, "std_msgs/msg/Float64")
        for seconds, value in samples:
            at = T0 + round(seconds * SECOND)
            writer.write(handle, at, at, float64(value))
    writer.close()


COMMANDS = {
    "/cmd/wob": [(1.0, 40e3), (3.0, 50e3), (3.5, math.nan)],
    "/cmd/surface_torque": [(2.0, 5000.0), (4.0, 6500.0)],
    "/advisor/recommended_wob": [(2.5, 45e3), (4.5, 48e3)],
    "/advisor/recommended_surface_torque": [(2.5, 9000.0), (4.5, 9200.0)],
}


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("map") / "run"
    write_bag(path, COMMANDS)
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(["map", *argv])
    captured = capsys.readouterr()
    assert captured.out == ""  # messages go to standard error
    return code, captured.err


def test_path_is_the_commands_in_force_from_the_first_operating_point(bag: Path) -> None:
    found = read_run_path(bag)
    assert found.drive == "torque" and found.n_pipes == 10
    assert found.points == [(30e3, 3000.0), (40e3, 3000.0), (40e3, 5000.0), (50e3, 5000.0),
                            (50e3, 6500.0)]
    assert found.recommended == (48e3, 9200.0)
    assert found.notes == ["1 non-finite command(s) left out (the simulator refuses them)"]


def test_without_diagnostics_the_path_starts_when_both_commands_are_known(
    tmp_path: Path,
) -> None:
    write_bag(tmp_path / "bare", {"/cmd/wob": [(1.0, 40e3)],
                                  "/cmd/surface_torque": [(2.0, 5000.0), (3.0, 6000.0)]},
              start=None)
    found = read_run_path(tmp_path / "bare")
    assert found.points == [(40e3, 5000.0), (40e3, 6000.0)]
    assert found.recommended is None


def test_map_writes_a_png_of_the_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> (
    None
):
    out = tmp_path / "map.png"
    code, err = run(capsys, "--n", "10", "--png", str(out), "--size", *SIZE)
    assert code == 0, err
    assert Image.open(out).size == (640, 480)
    assert "n = 10" in err


def test_bag_path_is_drawn(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> (
    None
):
    plain, overlaid = tmp_path / "plain.png", tmp_path / "bag.png"
    assert run(capsys, "--n", "10", "--png", str(plain), "--size", *SIZE)[0] == 0
    code, err = run(capsys, "--bag", str(bag), "--png", str(overlaid), "--size", *SIZE)
    assert code == 0, err
    assert "1 non-finite command(s) left out" in err and "5 commands" in err

    def disc_pixels(path: Path) -> int:
        picture = np.asarray(Image.open(path).convert("RGB"))
        return int(np.all(picture == CURRENT_COLOUR, axis=-1).sum())

    assert disc_pixels(overlaid) > disc_pixels(plain) + 20  # the end's disc and the path


def test_another_pipe_count_than_the_bag_warns(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run(capsys, "--n", "5", "--bag", str(bag), "--png", str(tmp_path / "m.png"),
                    "--size", *SIZE)
    assert code == 0
    assert "the bag's run has n = 10 pipes" in err and "--n 5" in err


@pytest.mark.parametrize("argv, message", [
    (("--n", "0"), "argument --n: must be >= 1"),
    (("--n", "ten"), "argument --n: expected a whole number"),
    ((), "argument --n: required without --bag"),
    (("--n", "10", "--wob-range-n", "50000", "20000"), "argument --wob-range-n"),
    (("--n", "10", "--size", "100", "80"), "size"),
    (("--n", "10", "--boundaries", "/no/such/dir"), "does not exist"),
    (("--n", "10", "--controller", "z_torque"), "argument --controller: only with --drive speed"),
    (("--drive", "speed", "--n", "10"), "argument --rig: required with --drive speed"),
    (("--drive", "speed", "--rig", "paper", "--torque-range-nm", "1", "2"),
     "argument --torque-range-nm: only with --drive torque"),
])
def test_bad_arguments_are_one_line_errors(
    argv: tuple[str, ...], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run(capsys, *argv, "--png", str(tmp_path / "m.png"))
    assert code == 2
    assert message in err.strip().splitlines()[-1]
    assert "Traceback" not in err
    assert not (tmp_path / "m.png").exists()


def test_bad_bags_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> (
    None
):
    write_bag(tmp_path / "quiet", {})
    damaged = tmp_path / "damaged"
    write_bag(damaged, COMMANDS)
    storage = damaged / "damaged_0.mcap"
    storage.write_bytes(storage.read_bytes()[:300])
    for bag, message, expected in ((tmp_path / "missing", "does not exist", 1),
                                   (tmp_path / "quiet", "holds no commands", 2),
                                   (damaged, "cannot read the bag", 1)):
        code, err = run(capsys, "--n", "10", "--bag", str(bag), "--png", str(tmp_path / "m.png"))
        assert code == expected, err  # a bag that cannot be read: 1, as for `bag`
        assert len(err.strip().splitlines()) == 1 and message in err
    with pytest.raises(BagInputError):
        read_run_path(tmp_path / "quiet")


def test_a_speed_driven_bag_is_drawn_on_the_speed_plane(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "speed"
    write_bag(bag, {"/cmd/wob": [(1.0, 20e3)], "/cmd/surface_speed": [(1.0, 2.0), (2.0, 3.0)]},
              pipes=10, start=None)
    out = tmp_path / "speed.png"
    code, err = run(capsys, "--bag", str(bag), "--drive", "torque", "--png", str(out))
    assert code == 2 and "speed-driven run" in err
    code, err = run(capsys, "--bag", str(bag), "--png", str(out))
    assert code == 2 and "--rig" in err  # the bag publishes no twin
    code, err = run(capsys, "--bag", str(bag), "--rig", "paper", "--png", str(out),
                    "--size", *SIZE)
    assert code == 0, err
    assert "n = 10 pipes, paper, speed drive (stiff_pi)" in err  # the bag's pipe count
    assert Image.open(out).size == (640, 480)


def test_a_speed_driven_bag_brings_its_twin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> (
    None
):
    bag = tmp_path / "speed"
    write_bag(bag, {"/cmd/wob": [(1.0, 20e3)], "/cmd/surface_speed": [(1.0, 2.0)]}, pipes=1,
              start=None, model=speed_twin_status("paper", 1))
    code, err = run(capsys, "--bag", str(bag), "--png", str(tmp_path / "m.png"), "--size", *SIZE)
    assert code == 0, err
    assert "n = 1 pipes, paper, speed drive (stiff_pi)" in err


def test_a_bag_of_another_model_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "other"
    model = {**asdict(ModelParameters(n_pipes=10)), **asdict(SIScale()), "mu_cb": 0.44}
    write_bag(bag, COMMANDS, model=model)
    code, err = run(capsys, "--bag", str(bag), "--png", str(tmp_path / "m.png"), "--size", *SIZE)
    assert code == 0, err
    assert "the bag's twin differs from the boundary files" in err and "mu_cb" in err
    write_bag(tmp_path / "same", COMMANDS, model={**model, "mu_cb": ModelParameters().mu_cb})
    code, err = run(capsys, "--bag", str(tmp_path / "same"), "--png", str(tmp_path / "m.png"),
                    "--size", *SIZE)
    assert code == 0 and "differs" not in err
