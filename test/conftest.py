"""Shared fixtures; also keeps DDS discovery on this machine for every test.

Tests that use rclpy MUST request the ``ros_domain_id`` fixture (directly or through a
fixture of their own) before they create a context, so that test processes running at
the same time do not see each other's nodes::

    def test_talker(ros_domain_id: int) -> None:
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=ros_domain_id)
        ...

The fixture also sets ``ROS_DOMAIN_ID`` in ``os.environ`` for the module, so that
subprocesses started by the test (nodes, the command line) join the same domain.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

# Before anything can import rclpy: Jazzy's default discovery range is the subnet.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Before numpy loads: one OpenBLAS thread, as the package sets for the command line and the
# nodes (drillstring_twin/__init__.py), which the tests would otherwise import after numpy.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# Domain ids 1..101 (the range whose ports stay clear of the ephemeral ones), without the
# default 42 that ./run.sh and interactive sessions use.
_DOMAIN_IDS = tuple(d for d in range(1, 102) if d != 42)
_module_counter = itertools.count()


@contextmanager
def _claimed_domain_id() -> Iterator[int]:
    """A domain id that no other test process on this machine holds while the block runs.

    Each id has a lock file in the temporary directory; the first id whose lock can be
    taken without waiting is ours until the block ends (the lock dies with the process,
    so a killed run leaves nothing behind). The search starts at an offset spread by
    process id, so concurrent processes rarely try the same ids first.
    """
    start = os.getpid() * 7 + next(_module_counter)
    lock_dir = Path(tempfile.gettempdir())
    for k in range(len(_DOMAIN_IDS)):
        domain_id = _DOMAIN_IDS[(start + k) % len(_DOMAIN_IDS)]
        handle = open(lock_dir / f"drillstring_twin-ros-domain-{domain_id}.lock", "a")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield domain_id
        finally:
            handle.close()  # releases the lock
        return
    raise RuntimeError(f"all {len(_DOMAIN_IDS)} test ROS domain ids are held by other processes")


@pytest.fixture(scope="module")
def ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test module's own, also set in os.environ while it runs.

    No other test process on this machine uses the same id at the same time (see
    :func:`_claimed_domain_id`), so suites may run side by side.
    """
    with _claimed_domain_id() as domain_id, pytest.MonkeyPatch.context() as patch:
        patch.setenv("ROS_DOMAIN_ID", str(domain_id))
        patch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        yield domain_id


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository (source tree) root."""
    return Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def venv_bin() -> Path:
    """The bin directory of the running interpreter's environment (sys.prefix/bin)."""
    return Path(sys.prefix) / "bin"


PACKAGE = "drillstring_twin"
# What colcon needs to build the package from a source checkout.
PACKAGE_FILES = ("package.xml", "setup.py", "setup.cfg", "README.md")
PACKAGE_DIRS = ("resource", PACKAGE, "config")


@dataclass(frozen=True)
class ColconBuild:
    """Outcome of ``colcon build`` of a copy of the package sources."""

    root: Path
    returncode: int
    output: str

    @property
    def prefix(self) -> Path:
        """The package's install prefix, ``install/drillstring_twin``."""
        return self.root / "install" / PACKAGE

    def environment(self) -> dict[str, str]:
        """os.environ plus what sourcing the install tree would set for Python and ament."""
        env = dict(os.environ)
        site_packages = sorted(self.prefix.glob("lib/python3*/site-packages"))
        assert len(site_packages) == 1, site_packages
        for name, entry in (("PYTHONPATH", site_packages[0]), ("AMENT_PREFIX_PATH", self.prefix)):
            env[name] = os.pathsep.join([str(entry), *filter(None, [os.environ.get(name)])])
        return env


def _copy_package_sources(repo_root: Path, destination: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    destination.mkdir(parents=True)
    for name in PACKAGE_FILES:
        shutil.copy2(repo_root / name, destination / name)
    for name in PACKAGE_DIRS:
        shutil.copytree(repo_root / name, destination / name, ignore=ignore)


@pytest.fixture(scope="session")
def colcon_build(repo_root: Path, tmp_path_factory: pytest.TempPathFactory) -> ColconBuild:
    """One ``colcon build`` per test session, shared by the tests of the install tree."""
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.is_file(), f"colcon is not installed next to {sys.executable}"
    root = tmp_path_factory.mktemp("colcon")
    source = root / "src"
    _copy_package_sources(repo_root, source / PACKAGE)
    env = dict(os.environ)
    env["COLCON_HOME"] = str(root / "colcon_home")  # no user defaults or mixins
    build = subprocess.run(
        [
            str(colcon),
            "--log-base",
            str(root / "log"),
            "build",
            "--base-paths",
            str(source),
            "--build-base",
            str(root / "build"),
            "--install-base",
            str(root / "install"),
            "--event-handlers",
            "console_direct+",
        ],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    return ColconBuild(root, build.returncode, build.stdout + build.stderr)
