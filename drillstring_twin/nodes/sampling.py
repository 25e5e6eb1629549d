"""The newest sample of fast streams, read when the node wants it.

``joint_states``, ``bit_torque`` and ``/clock`` come at the twin's step rate (kHz at high
real-time factors); a Python callback per message costs about half a core here. A
:class:`LatestSamples` puts their subscriptions on a hidden helper node that no executor
spins: DDS keeps the newest sample of each (best effort, keep last 1; a reliable
publisher serves it), and :meth:`LatestSamples.poll` hands what is there to the
callbacks, so the stream wakes nothing in between. The advisor and the live view read
the twin this way.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""Only the newest sample waits (a reliable publisher also serves best effort)."""


class LatestSamples:
    """A hidden helper node ``_<owner>_<suffix>`` whose subscriptions keep their newest
    sample until :meth:`poll`."""

    def __init__(self, owner: Node, suffix: str) -> None:
        self.node = Node(
            f"_{owner.get_name()}_{suffix}", context=owner.context,
            namespace=owner.get_namespace(), start_parameter_services=False,
        )
        self._executor = SingleThreadedExecutor(context=owner.context)
        self._executor.add_node(self.node)
        self._streams = 0

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[Any], None]) -> None:
        """Keep the newest ``msg_type`` sample of ``topic`` for ``callback``."""
        self.node.create_subscription(msg_type, topic, callback, LATEST_QOS)
        self._streams += 1

    def poll(self) -> None:
        """Hand each stream's newest sample, if a new one came, to its callback."""
        for _ in range(self._streams):  # one callback per stream at most: each keeps one
            self._executor.spin_once(timeout_sec=0.0)

    def destroy(self) -> None:
        """Stop the helper node."""
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
