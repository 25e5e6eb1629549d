"""The ``recorder`` node: records the twin's topics to a rosbag2 bag (MCAP, Jazzy metadata).

Subscribes to each topic serialized (``raw=True``, nothing decoded) as soon as a publisher
appears, with a QoS that matches every publisher's offer (reliable only if all offer it,
transient-local only if all offer it, as ``ros2 bag record`` does), and records the offered
profiles. A writer thread owns the file (:class:`drillstring_twin.bags.BagWriter`); the
callbacks only enqueue. SIGINT or SIGTERM close the bag cleanly.

    recorder --ros-args -p output:=bags/run1 -p compression:=zstd
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import try_shutdown

from drillstring_twin.bags import (
    COMPRESSIONS,
    DEFAULT_CHUNK_INTERVAL,
    DEFAULT_CHUNK_SIZE,
    BagError,
    BagSummary,
    BagWriter,
    QosProfile,
    TopicInfo,
    qos_profile,
)

from .interface import (
    BIT_TORQUE_TOPIC,
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    REGIME_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)

RECORDER_NODE_NAME = "drillstring_recorder"
DEFAULT_TOPICS = [
    JOINT_STATES_TOPIC,
    BIT_TORQUE_TOPIC,
    REGIME_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
    DIAGNOSTICS_TOPIC,
    CLOCK_TOPIC,
    "advisory",
    "advisor/recommended_surface_torque",
    "advisor/recommended_wob",
]
SUBSCRIPTION_DEPTH = 1000
"""Keep-last depth of every subscription: 1 s at 1 kHz of slack if the executor stalls."""
DISCOVERY_PERIOD = 0.1
"""Seconds between looks at the ROS graph for publishers on topics not recorded yet."""
BURST = 1000
"""Most messages one callback takes from its subscription before it yields to the others."""
HEALTH_PERIOD = 1.0
BACKLOG_WARNING = 10_000


class RecorderError(RuntimeError):
    """The bag cannot be written any more (disk full, I/O error)."""


def default_output(now: datetime | None = None) -> str:
    """The default bag directory, ``bags/drillstring_YYYYmmdd_HHMMSS``."""
    return f"bags/drillstring_{(now or datetime.now()):%Y%m%d_%H%M%S}"


def message_class(type_name: str) -> Any:
    """The Python class of a ROS message type ``pkg/msg/Name``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def offered_profile(qos: QoSProfile) -> QosProfile:
    """An endpoint's offered QoS in Jazzy's metadata layout."""
    return qos_profile(
        history=qos.history.name.lower(),
        depth=qos.depth,
        reliability=qos.reliability.name.lower(),
        durability=qos.durability.name.lower(),
        deadline_ns=qos.deadline.nanoseconds,
        lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=qos.liveliness.name.lower(),
        liveliness_lease_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def requested_qos(offers: list[QoSProfile]) -> QoSProfile:
    """A subscription QoS compatible with every offer, as ``ros2 bag record`` adapts it."""
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _read_only(description: str, **ranges: Any) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=True, **ranges)


class _Receiver:
    """Subscription callback: hands the message, and any others already waiting, to the writer.

    The executor wakes up once per message, which costs far more than the message itself;
    taking the queued messages of the same subscription right away (as the executor would,
    through the same ``take_message`` call) lets one wake-up serve a burst.
    """

    def __init__(self, writer: BagWriter, handle: int, msg_type: Any) -> None:
        self._write = writer.write
        self._handle = handle
        self._msg_type = msg_type
        self.subscription: Any = None

    def _store(self, data: bytes, info: dict[str, Any]) -> None:
        self._write(
            self._handle,
            info.get("received_timestamp") or time.time_ns(),
            info.get("source_timestamp") or 0,
            data,
            info.get("publication_sequence_number") or 0,
        )

    def __call__(self, data: bytes, info: dict[str, Any]) -> None:
        self._store(data, info)
        handle = self.subscription.handle
        with handle:
            for _ in range(BURST):
                taken = handle.take_message(self._msg_type, True)
                if taken is None:
                    return
                self._store(*taken)


class Recorder(Node):
    """Records the configured topics into one bag until it is closed."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(RECORDER_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        output = self.declare_parameter(
            "output", default_output(), _read_only("bag directory to create (must not exist)")
        ).value
        topics = self.declare_parameter(
            "topics",
            DEFAULT_TOPICS,
            _read_only("topics to record (relative names resolve in the node's namespace)"),
        ).value
        compression = self.declare_parameter(
            "compression",
            "none",
            _read_only(f"MCAP chunk compression: {' or '.join(sorted(COMPRESSIONS))}"),
        ).value
        chunk_size = self.declare_parameter(
            "chunk_size",
            DEFAULT_CHUNK_SIZE,
            _read_only(
                "MCAP chunk size in bytes (a chunk also closes chunk_interval after it opened)",
                integer_range=[IntegerRange(from_value=1024, to_value=1 << 30, step=1)],
            ),
        ).value
        chunk_interval = self.declare_parameter(
            "chunk_interval",
            DEFAULT_CHUNK_INTERVAL,
            _read_only(
                "seconds after which an open chunk is written out: at most this much is lost "
                "if the recorder is killed",
                floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0)],
            ),
        ).value
        if not output:
            raise BagError("output must name a bag directory")
        if not topics:
            raise BagError("topics must name at least one topic")
        self._wanted = list(dict.fromkeys(self.resolve_topic_name(name) for name in topics))
        self._writer = BagWriter(Path(output), compression, chunk_size, chunk_interval)
        self._recorded: dict[str, Any] = {}
        self._rejected: set[str] = set()
        self._last_backlog_warning = 0.0
        self._discovery = self.create_timer(DISCOVERY_PERIOD, self._discover)
        self.create_timer(HEALTH_PERIOD, self._check_health)
        self._logger.info(
            f"recording to {self._writer.path} (compression {compression}, chunks of "
            f"{chunk_size} bytes or {chunk_interval:g} s); topics: {', '.join(self._wanted)}"
        )
        self._discover()

    @property
    def wanted_topics(self) -> list[str]:
        """The fully qualified names of the topics to record."""
        return list(self._wanted)

    def _discover(self) -> None:
        """Subscribe to wanted topics that have publishers now."""
        missing = [t for t in self._wanted if t not in self._recorded and t not in self._rejected]
        if not missing:
            self._discovery.cancel()
            return
        types = dict(self.get_topic_names_and_types())
        for topic in missing:
            if topic in types:
                self._record(topic, types[topic])

    def _record(self, topic: str, type_names: list[str]) -> None:
        publishers = self.get_publishers_info_by_topic(topic)
        if not publishers:
            return  # only subscriptions so far: wait for a publisher's offer
        if len(type_names) > 1:
            self._logger.warning(f"{topic} has several types {type_names}; recording none")
            self._rejected.add(topic)
            return
        offers = [info.qos_profile for info in publishers]
        try:
            handle = self._writer.add_topic(
                TopicInfo(
                    name=topic,
                    type=type_names[0],
                    type_hash=str(publishers[0].topic_type_hash),
                    offered_qos_profiles=[offered_profile(q) for q in offers],
                )
            )
            msg_type = message_class(type_names[0])
        except (BagError, ImportError, AttributeError, ValueError) as error:
            self._logger.error(f"cannot record {topic}: {error}")
            self._rejected.add(topic)
            return
        qos = requested_qos(offers)
        receiver = _Receiver(self._writer, handle, msg_type)
        # rclpy passes the message info as well to a callback that takes two arguments
        receiver.subscription = self.create_subscription(
            msg_type, topic, receiver, qos, raw=True  # type: ignore[arg-type]
        )
        self._recorded[topic] = receiver.subscription
        if len({(q.reliability, q.durability) for q in offers}) > 1:
            self._logger.warning(
                f"publishers of {topic} offer different QoS; subscribed "
                f"{qos.reliability.name.lower()}/{qos.durability.name.lower()} to reach all"
            )
        self._logger.info(
            f"recording {topic} [{type_names[0]}] from {len(publishers)} publisher(s), "
            f"{qos.reliability.name.lower()}/{qos.durability.name.lower()}"
        )

    def _check_health(self) -> None:
        if self._writer.error is not None:
            raise RecorderError(
                f"writing {self._writer.storage_path} failed: {self._writer.error}"
            )
        backlog = self._writer.backlog
        now = time.monotonic()
        if backlog > BACKLOG_WARNING and now - self._last_backlog_warning > 10.0:
            self._last_backlog_warning = now
            self._logger.warning(f"the bag writer is {backlog} messages behind")

    def close(self) -> BagSummary:
        """Stop subscribing, write everything received, and close the bag."""
        for subscription in self._recorded.values():
            self.destroy_subscription(subscription)
        summary = self._writer.close()
        unseen = [t for t in self._wanted if t not in self._recorded]
        self._logger.info(
            f"closed {summary.path}: {summary.message_count} messages in "
            f"{summary.duration_ns / 1e9:.3f} s on {len(summary.topics)} topics"
            + (f"; never published: {', '.join(unseen)}" if unseen else "")
        )
        return summary


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder``: record until SIGINT or SIGTERM, then close the bag."""
    rclpy.init(args=args)
    logger = rclpy.logging.get_logger(RECORDER_NODE_NAME)
    try:
        try:
            recorder = Recorder()
        except (BagError, OSError, ParameterException, NameValidationException) as error:
            logger.error(f"cannot start: {error}")
            return 2
        status = 0
        try:
            rclpy.spin(recorder)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except RecorderError as error:
            logger.error(str(error))
            status = 1
        except RuntimeError as error:
            # SIGINT/SIGTERM may shut the context down while the executor builds its wait
            # set: rclpy then raises RCLError (a RuntimeError), a normal stop
            if recorder.context.ok():
                logger.error(f"recorder failed: {error!r}")
                status = 1
        except Exception as error:  # keep what was recorded: close the bag below
            logger.error(f"recorder failed: {error!r}")
            status = 1
        # A second Ctrl-C must not cut the bag short while it is being closed.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            recorder.close()
        except BagError as error:
            logger.error(str(error))
            status = 1
        recorder.destroy_node()  # type: ignore[no-untyped-call]
        return status
    finally:
        try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
