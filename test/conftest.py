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

import itertools
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

# Before anything can import rclpy: Jazzy's default discovery range is the subnet.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

# Domain ids 1..101 (the range whose ports stay clear of the ephemeral ones), without the
# default 42 that ./run.sh and interactive sessions use.
_DOMAIN_IDS = tuple(d for d in range(1, 102) if d != 42)
_module_counter = itertools.count()


def _next_domain_id() -> int:
    """A domain id distinct for each call in this process, spread by process id."""
    return _DOMAIN_IDS[(os.getpid() * 7 + next(_module_counter)) % len(_DOMAIN_IDS)]


@pytest.fixture(scope="module")
def ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID of this test module's own, also set in os.environ while it runs."""
    domain_id = _next_domain_id()
    with pytest.MonkeyPatch.context() as patch:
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
