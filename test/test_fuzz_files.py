"""Damaged files fed to every file reader of the package (property-based, hypothesis).

- Bags: the MCAP file truncated at any offset, with bytes flipped, or empty, and its
  ``metadata.yaml`` missing, cut, replaced by random bytes or with one value changed.
  ``drillstring-twin bag info|plot|repair`` (in-process through ``cli.main``) and the
  replay's bag reading end with exit code 0 or 1 and a one-line error, never another
  exception; ``repair`` never loses bytes: the damaged file and metadata are still on disk
  afterwards, byte for byte, and what it recovers is a gap-free prefix of the recording.
  A few cases run ``drillstring-twin`` as a subprocess to show that no traceback appears.
- Boundary files (``analysis.boundary_file.read_boundaries``): cut, flipped, random, or
  with one value changed and the hashes recomputed (so the check goes past the hash):
  a result or a ``BoundaryFileError``, nothing else.
- Scenario profiles (``nodes.scenario.ScenarioProfile.load``): the same with YAML: a
  profile or a ``ProfileError``.

Example counts are bounded and the examples derandomized, so the suite stays fast and
gives the same result on every run.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader

from drillstring_twin import cli
from drillstring_twin.analysis.boundary_file import (
    BoundaryFileError,
    read_boundaries,
    sha256_of,
)
from drillstring_twin.bags import BagError, BagWriter, TopicInfo, qos_profile
from drillstring_twin.bags.metadata import INFINITE_NANOSECONDS
from drillstring_twin.bags.replay import read_replay_plan
from drillstring_twin.bags.writer import message_definition
from drillstring_twin.model import disk_names
from drillstring_twin.nodes.scenario import ProfileError, ScenarioProfile

FUZZ = settings(
    max_examples=35,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
SAMPLES = 300
JOINTS = disk_names(2)
QOS = qos_profile(
    "keep_last", 10, "reliable", "volatile", INFINITE_NANOSECONDS, INFINITE_NANOSECONDS,
    "automatic", INFINITE_NANOSECONDS, False,
)  # fmt: skip
ERROR_PREFIX = "drillstring-twin bag {}: error: "


# ---------------------------------------------------------------------------------------
# Generic damage
# ---------------------------------------------------------------------------------------
JSON_SCALARS = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.integers(min_value=10**300, max_value=10**400)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
)
KEYS = st.text(max_size=6) | st.integers() | st.booleans() | st.none()
JSON_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=8,
)
YAML_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(KEYS, inner, max_size=4),
    max_leaves=8,
)


def mutate(draw: Callable[..., Any], document: Any, values: st.SearchStrategy[Any]) -> None:
    """Replace, delete or add one value of ``document`` (a dict/list tree), at any depth."""
    node = document
    while isinstance(node, (dict, list)) and node:
        key: Any = (
            draw(st.sampled_from(sorted(node, key=str)))
            if isinstance(node, dict)
            else draw(st.integers(0, len(node) - 1))
        )
        child = node[key]
        if isinstance(child, (dict, list)) and child and draw(st.booleans()):
            node = child
            continue
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "delete":
            del node[key]
        elif action == "add" and isinstance(node, dict):
            node[draw(KEYS)] = draw(values)
        elif action == "add":
            node.insert(key, draw(values))
        else:
            node[key] = draw(values)
        return


def offsets(size: int) -> st.SearchStrategy[int]:
    """Offsets into ``size`` bytes, spread over the whole file (not crowded near 0)."""
    return st.floats(0.0, 1.0).map(lambda fraction: min(size - 1, int(fraction * size)))


@st.composite
def damaged_bytes(draw: Callable[..., Any], original: bytes) -> bytes:
    """``original`` cut at any offset, with 1-8 bytes flipped, empty, or random."""
    kind = draw(st.sampled_from(["truncate", "truncate", "flip", "flip", "empty", "random"]))
    if kind == "truncate":
        return original[: draw(offsets(len(original)))]
    if kind == "flip":
        data = bytearray(original)
        for _ in range(draw(st.integers(1, 8))):
            data[draw(offsets(len(data)))] ^= draw(st.integers(1, 255))
        return bytes(data)
    if kind == "empty":
        return b""
    return bytes(draw(st.binary(max_size=400)))


# ---------------------------------------------------------------------------------------
# Bags
# ---------------------------------------------------------------------------------------
def _stamped(message: Any, seq: int) -> Any:
    message.header.stamp.sec, message.header.stamp.nanosec = divmod((seq + 1) * MS, 10**9)
    message.header.frame_id = str(seq)
    return message


def write_fuzz_bag(path: Path) -> None:
    """A replayable-looking run: joint_states and bit_torque each ms, commands, regimes."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String

    def topic(name: str, msgtype: str) -> TopicInfo:
        return TopicInfo(name, msgtype, message_definition(msgtype)[1], [QOS])

    writer = BagWriter(path, chunk_size=16 * 1024)
    joints = writer.add_topic(topic("/joint_states", "sensor_msgs/msg/JointState"))
    bit = writer.add_topic(topic("/bit_torque", "geometry_msgs/msg/WrenchStamped"))
    regime = writer.add_topic(topic("/regime", "std_msgs/msg/String"))
    wob = writer.add_topic(topic("/cmd/wob", "std_msgs/msg/Float64"))
    for seq in range(SAMPLES):
        log = T0 + seq * MS
        state = JointState(
            name=JOINTS, position=[0.001 * seq] * 5, velocity=[1.0] * 5, effort=[3000.0] * 5
        )
        writer.write(joints, log, log, bytes(serialize_message(_stamped(state, seq))))
        wrench = WrenchStamped()
        wrench.wrench.force.z = 30000.0 if seq < 150 else 31000.0
        writer.write(bit, log, log, bytes(serialize_message(_stamped(wrench, seq))))
        if seq in (0, 100, 200):
            text = String(data=("transient", "constant_rotation", "stick_slip")[seq // 100])
            writer.write(regime, log, log, bytes(serialize_message(text)))
        if seq == 149:
            writer.write(wob, log + MS // 2, log, bytes(serialize_message(Float64(data=31000.0))))
    writer.close()


@pytest.fixture(scope="module")
def fuzz_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fuzz") / "run"
    write_fuzz_bag(path)
    return path


@st.composite
def damaged_metadata(draw: Callable[..., Any], original: bytes) -> bytes | None:
    """metadata.yaml as it was, missing (None), cut, random, or with one value changed."""
    kind = draw(st.sampled_from(["intact", "intact", "missing", "cut", "random", "changed"]))
    if kind == "intact":
        return original
    if kind == "missing":
        return None
    if kind == "cut":
        return original[: draw(offsets(len(original)))]
    if kind == "random":
        return bytes(draw(st.binary(max_size=300)))
    document = yaml.safe_load(original)
    mutate(draw, document, YAML_VALUES)
    return yaml.safe_dump(document).encode()


@st.composite
def bag_damage(
    draw: Callable[..., Any], storage: bytes, metadata: bytes
) -> tuple[bytes, bytes | None]:
    """A damaged MCAP file (or the intact one) and a damaged metadata.yaml (or none)."""
    mcap = storage if draw(st.integers(0, 2)) == 0 else draw(damaged_bytes(storage))
    meta = draw(damaged_metadata(metadata))
    if mcap == storage and meta == metadata:  # nothing damaged: damage the file
        mcap = storage[: draw(offsets(len(storage)))]
    return mcap, meta


@contextlib.contextmanager
def damaged_copy(source: Path, damage: tuple[bytes, bytes | None]) -> Iterator[Path]:
    """A copy of bag ``source`` with ``damage`` applied, in a directory of its own."""
    with tempfile.TemporaryDirectory(prefix="fuzz_bag_") as folder:
        bag = Path(folder) / source.name
        bag.mkdir()
        mcap, meta = damage
        (bag / f"{source.name}_0.mcap").write_bytes(mcap)
        if meta is not None:
            (bag / "metadata.yaml").write_bytes(meta)
        yield bag


def bag_base(bag: Path) -> tuple[bytes, bytes]:
    return (bag / f"{bag.name}_0.mcap").read_bytes(), (bag / "metadata.yaml").read_bytes()


def run_bag(*argv: str) -> tuple[int, str, str]:
    """``drillstring-twin bag ARGV`` in this process: exit code, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["bag", *argv])
    return code, out.getvalue(), err.getvalue()


def assert_clean_failure(command: str, code: int, err: str) -> None:
    """Exit code 1 with one error line naming the command (and no traceback)."""
    assert code == 1, err
    assert ERROR_PREFIX.format(command) in err, err
    assert "Traceback" not in err


def snapshot(folder: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in folder.iterdir() if path.is_file()}


def joint_sequences(bag: Path) -> list[int]:
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == "/joint_states"]
        return [
            int(reader.deserialize(raw, c.msgtype).header.frame_id)
            for c, _, raw in reader.messages(connections=connections)
        ]


def test_the_undamaged_fuzz_bag_passes_every_tool(fuzz_bag: Path, tmp_path: Path) -> None:
    """The base of the damage below: every tool accepts it (so a failure is the damage)."""
    assert run_bag("info", str(fuzz_bag))[0] == 0
    assert run_bag("plot", str(fuzz_bag), "--png", str(tmp_path / "p.png"))[0] == 0
    assert run_bag("repair", str(fuzz_bag))[0] == 0
    plan = read_replay_plan(fuzz_bag)
    assert (plan.n_pipes, plan.steps[0], plan.commands) == (2, 1, {151: [("wob", 31000.0)]})


def test_info_on_damaged_bags(fuzz_bag: Path) -> None:
    storage, metadata = bag_base(fuzz_bag)

    @FUZZ
    @given(damage=bag_damage(storage, metadata))
    def check(damage: tuple[bytes, bytes | None]) -> None:
        with damaged_copy(fuzz_bag, damage) as bag:
            for extra in ((), ("--no-verify",)):
                code, out, err = run_bag("info", str(bag), *extra)
                event(f"info{''.join(extra)} exit {code}")
                if code:
                    assert_clean_failure("info", code, err)
                    assert not out
                else:
                    assert out.startswith("bag:")

    check()


def test_repair_on_damaged_bags_loses_nothing(fuzz_bag: Path) -> None:
    storage, metadata = bag_base(fuzz_bag)

    @FUZZ
    @given(damage=bag_damage(storage, metadata))
    def check(damage: tuple[bytes, bytes | None]) -> None:
        mcap, meta = damage
        with damaged_copy(fuzz_bag, damage) as bag:
            before = snapshot(bag)
            code, out, err = run_bag("repair", str(bag))
            after = snapshot(bag)
            event(f"repair exit {code}" + (" (rewrote the file)" if "rewrote" in out else ""))
            if code:
                assert_clean_failure("repair", code, err)
                assert after == before  # a failed repair changes nothing
                return
            kept = list(after.values())
            assert mcap in kept  # the damaged file, byte for byte
            assert meta is None or meta in kept
            assert run_bag("info", str(bag))[0] == 0
            sequences = joint_sequences(bag)
            assert sequences == list(range(len(sequences)))  # a gap-free prefix
            again, out, _ = run_bag("repair", str(bag))
            assert again == 0 and "nothing to repair" in out
            assert snapshot(bag) == after

    check()


def test_plot_on_damaged_bags(fuzz_bag: Path) -> None:
    storage, metadata = bag_base(fuzz_bag)

    @settings(FUZZ, max_examples=25)
    @given(damage=bag_damage(storage, metadata))
    def check(damage: tuple[bytes, bytes | None]) -> None:
        with damaged_copy(fuzz_bag, damage) as bag:
            png = bag.parent / "plot.png"
            code, _, err = run_bag("plot", str(bag), "--png", str(png))
            event(f"plot exit {code}")
            if code:
                assert_clean_failure("plot", code, err)
                assert not png.exists()
            else:
                assert png.stat().st_size > 10_000

    check()


def test_replay_reading_of_damaged_bags(fuzz_bag: Path) -> None:
    """The replay's bag side: a plan or a BagError; then `bag replay` fails before ROS."""
    storage, metadata = bag_base(fuzz_bag)

    @FUZZ
    @given(damage=bag_damage(storage, metadata))
    def check(damage: tuple[bytes, bytes | None]) -> None:
        with damaged_copy(fuzz_bag, damage) as bag:
            try:
                plan = read_replay_plan(bag)
            except BagError as error:
                event("replay plan: BagError")
                code, out, err = run_bag("replay", str(bag))
                assert_clean_failure("replay", code, err)
                assert str(error) in err and not out
            else:  # what survived is a prefix of the recording
                event("replay plan: planned")
                assert plan.n_pipes == 2 and plan.steps[0] == 1
                assert plan.steps.tolist() == list(range(1, plan.steps.size + 1))

    check()


def test_the_command_line_prints_no_traceback_for_damaged_bags(
    fuzz_bag: Path, tmp_path: Path, venv_bin: Path
) -> None:
    """As users run it: a separate process, stderr has the one error line only."""
    storage, _ = bag_base(fuzz_bag)
    cut = tmp_path / "cut"
    shutil.copytree(fuzz_bag, cut)
    (cut / "run_0.mcap").write_bytes(storage[: len(storage) // 3])
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "empty_0.mcap").write_bytes(b"")
    no_metadata = tmp_path / "no_metadata"
    shutil.copytree(fuzz_bag, no_metadata)
    (no_metadata / "metadata.yaml").unlink()
    for command, bag, words in (
        ("info", cut, "truncated or corrupt"),
        ("repair", empty, "no message could be recovered"),
        ("replay", no_metadata, "has no metadata.yaml"),
    ):
        done = subprocess.run(
            [str(venv_bin / "drillstring-twin"), "bag", command, str(bag)],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert done.returncode == 1, done.stderr
        assert "Traceback" not in done.stderr
        assert ERROR_PREFIX.format(command) + str(bag) in done.stderr or (
            ERROR_PREFIX.format(command) in done.stderr
        )
        assert words in done.stderr


# ---------------------------------------------------------------------------------------
# Boundary files
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def boundary_text(repo_root: Path) -> bytes:
    return (repo_root / "config" / "boundaries" / "boundaries_n1.json").read_bytes()


@st.composite
def changed_boundary_document(draw: Callable[..., Any], original: bytes) -> bytes:
    """One value changed or deleted, then the content (and parameter) hashes recomputed."""
    document = json.loads(original)
    document.pop("content_sha256")
    mutate(draw, document, JSON_VALUES)
    with contextlib.suppress(ValueError, TypeError):
        if draw(st.booleans()) and isinstance(document.get("model_parameters"), dict):
            document["model_parameters_sha256"] = sha256_of(document["model_parameters"])
    with contextlib.suppress(ValueError, TypeError):  # NaN and infinity cannot be hashed
        document["content_sha256"] = sha256_of(document)
    return json.dumps(document).encode()


def test_read_boundaries_on_damaged_files(boundary_text: bytes, tmp_path: Path) -> None:
    assert read_boundaries_or_error(boundary_text, tmp_path / "intact.json") is None

    @settings(FUZZ, max_examples=50)
    @example(text=b'{"format": ' + b"9" * 5000 + b"}")  # more digits than Python converts
    @example(text=b"[" * 100_000 + b"]" * 100_000)  # nested deeper than the recursion limit
    @given(
        text=damaged_bytes(boundary_text)
        | changed_boundary_document(boundary_text)
        | st.binary(max_size=100).map(lambda b: b"\xff\xfe" + b)
    )
    def check(text: bytes) -> None:
        error = read_boundaries_or_error(text, tmp_path / "damaged.json")
        assert error is None or str(error).startswith(f"boundary file {tmp_path}")

    check()


def read_boundaries_or_error(text: bytes, path: Path) -> BoundaryFileError | None:
    """Write ``text`` to ``path`` and read it; the BoundaryFileError, or None if it reads."""
    path.write_bytes(text)
    try:
        read_boundaries(path)
    except BoundaryFileError as error:
        return error
    return None


# ---------------------------------------------------------------------------------------
# Scenario profiles
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def profile_text(repo_root: Path) -> bytes:
    return (repo_root / "config" / "scenarios" / "default.yaml").read_bytes()


@st.composite
def changed_profile(draw: Callable[..., Any], original: bytes) -> bytes:
    document = yaml.safe_load(original)
    mutate(draw, document, YAML_VALUES)
    return yaml.safe_dump(document).encode()


def test_scenario_profiles_on_damaged_files(profile_text: bytes, tmp_path: Path) -> None:
    path = tmp_path / "profile.yaml"
    path.write_bytes(profile_text)
    assert ScenarioProfile.load(path).name == "fig4_wob_sweep"

    @settings(FUZZ, max_examples=50)
    @example(text=b"duration_s: " + b"9" * 5000)  # more digits than Python converts
    @example(text=b"[" * 100_000 + b"]" * 100_000)  # nested deeper than the recursion limit
    @given(text=damaged_bytes(profile_text) | changed_profile(profile_text))
    def check(text: bytes) -> None:
        path.write_bytes(text)
        try:
            profile = ScenarioProfile.load(path)
        except ProfileError as error:
            assert str(error).startswith(f"{path}") or "cannot read the profile" in str(error)
        else:
            assert profile.duration_s > 0

    check()


def test_read_boundaries_refuses_an_absurd_pipe_count(boundary_text: bytes, tmp_path: Path) -> None:
    document = json.loads(boundary_text)
    document.pop("content_sha256")
    document["n_pipes"] = 2**40
    document["content_sha256"] = sha256_of(document)
    error = read_boundaries_or_error(json.dumps(document).encode(), tmp_path / "huge.json")
    assert error is not None and "n_pipes" in str(error)
