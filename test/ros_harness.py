"""What the in-process node tests share: a private rclpy Context, an executor on it, a
probe node for publishing inputs and recording outputs, and spin helpers."""

from __future__ import annotations

import time
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class RosHarness:
    """A Context of its own (``domain_id``), a single-threaded executor and a probe node."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.probe = Node("probe", context=self.context)
        self.executor.add_node(self.probe)

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0) -> None:
        """Spin until ``condition()`` holds; fail the test after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, "timed out waiting for a condition"
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall-clock time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def shutdown(self) -> None:
        """Stop the executor, destroy the probe and shut the context down."""
        self.executor.shutdown()
        self.probe.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.shutdown(context=self.context)
