"""The ``recorder`` node: records the twin's topics to a rosbag2 bag (MCAP, Jazzy metadata).

Subscribes to each topic serialized (``raw=True``, nothing decoded) as soon as a publisher
appears, with a QoS that matches every publisher's offer (reliable only if all offer it,
transient-local only if all offer it, as ``ros2 bag record`` does), and records the offered
profiles. A writer thread owns the file (:class:`drillstring_twin.bags.BagWriter`); the
recorder only hands messages over, and drops (and counts) what arrives while the writer
is ``max_backlog`` messages behind. SIGINT or SIGTERM close the bag cleanly.

Receiving: one executor wake-up per message costs about 0.3 ms of CPU here, which would
cap the recorder near 3 kHz. So the subscriptions live on a helper node that no executor
spins, and a timer takes every queued message of each of them every ``DRAIN_PERIOD``
through rclpy's semi-internal ``Subscription.handle.take_message`` (the call the executor
itself makes). If that call is not there or has another signature (probed at start-up),
or with ``drain_queues:=false``, the subscriptions are spun by the executor instead, one
callback per message (public API; ``bench/bench_recorder.py --paths`` compares the two).

    recorder --ros-args -p output:=bags/run1 -p compression:=zstd
"""

from __future__ import annotations

import dataclasses
import importlib
import signal
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    NameValidationException,
    ParameterException,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import try_shutdown
from std_msgs.msg import String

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
    ADVISORY_TOPIC,
    BIT_TORQUE_TOPIC,
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    PREDICTION_TOPIC,
    RECOMMENDED_SURFACE_SPEED_TOPIC,
    RECOMMENDED_SURFACE_TORQUE_TOPIC,
    RECOMMENDED_WOB_TOPIC,
    REGIME_TOPIC,
    SURFACE_SPEED_TOPIC,
    SURFACE_TORQUE_TOPIC,
    WOB_TOPIC,
)
from .parameter_spec import Apply, ParameterSpec, ParameterValue
from .parameters import ParameterGate
from .runtime import spin_until_shutdown

RECORDER_NODE_NAME = "drillstring_recorder"
DEFAULT_TOPICS = (
    JOINT_STATES_TOPIC,
    BIT_TORQUE_TOPIC,
    REGIME_TOPIC,
    SURFACE_TORQUE_TOPIC,
    SURFACE_SPEED_TOPIC,
    WOB_TOPIC,
    DIAGNOSTICS_TOPIC,
    CLOCK_TOPIC,
    ADVISORY_TOPIC,
    RECOMMENDED_SURFACE_TORQUE_TOPIC,
    RECOMMENDED_SURFACE_SPEED_TOPIC,
    RECOMMENDED_WOB_TOPIC,
    PREDICTION_TOPIC,
)
SUBSCRIPTION_DEPTH = 1000
"""Keep-last depth of every subscription: 1 s at 1 kHz of slack if the recorder stalls."""
DISCOVERY_PERIOD = 0.1
"""Seconds between looks at the ROS graph for publishers on topics not recorded yet."""
DRAIN_PERIOD = 0.02
"""Seconds between two takes of every subscription's queue (20 ms: 20 messages at 1 kHz)."""
HEALTH_PERIOD = 1.0
BACKLOG_WARNING = 10_000
DROPPED_KEY = "drillstring_recorder.dropped_messages"
"""``custom_data`` key in metadata.yaml: messages dropped with the writer at its backlog
limit (per topic: this key + ``.`` + topic name)."""


def _start_up(name: str, default: ParameterValue, unit: str, description: str,
              **limits: Any) -> ParameterSpec:  # fmt: skip
    return ParameterSpec(name, default, unit, description, apply=Apply.START_UP, **limits)


RECORDER_SPECS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in (
        _start_up(
            "output", "", "path",
            "bag directory to create (must not exist); default bags/drillstring_<date>_<time>",
        ),
        _start_up(
            "topics", DEFAULT_TOPICS, "-",
            "topics to record (relative names resolve in the node's namespace)",
        ),
        _start_up(
            "compression", "none", "-", "MCAP chunk compression",
            choices=tuple(sorted(COMPRESSIONS)),
        ),
        _start_up(
            "chunk_size", DEFAULT_CHUNK_SIZE, "bytes",
            "MCAP chunk size (a chunk also closes chunk_interval after it opened)",
            low=1024, high=1 << 30,
        ),
        _start_up(
            "chunk_interval", DEFAULT_CHUNK_INTERVAL, "s",
            "seconds after which an open chunk is written out: at most this much is lost "
            "if the recorder is killed", low=0.01, high=60.0,
        ),
        _start_up(
            "max_backlog", 100_000, "messages",
            "messages handed to the bag writer and not yet written, at most; what arrives "
            "beyond is dropped, counted, logged and noted in metadata.yaml custom_data",
            low=100, high=10_000_000,
        ),
        _start_up(
            "drain_queues", True, "-",
            "take queued messages on a timer through rclpy's semi-internal take_message "
            "(false: one executor callback per message, public API)",
        ),
    )
}
"""Every parameter of the recorder (all read-only: set at start)."""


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


def _refusal(values: Mapping[str, ParameterValue]) -> str | None:
    """Why a set of recorder parameter values is refused, or None."""
    for name, spec in RECORDER_SPECS.items():
        reason = spec.refusal(values[name])
        if reason is not None:
            return reason
    if not values["topics"]:
        return "topics must name at least one topic"
    return None


@dataclass(frozen=True)
class RecorderSettings:
    """A validated set of recorder parameters (see :data:`RECORDER_SPECS`)."""

    output: str
    topics: tuple[str, ...]
    compression: str
    chunk_size: int
    chunk_interval: float
    max_backlog: int
    drain_queues: bool

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> RecorderSettings:
        """Validate the values; raise BagError with the reason."""
        reason = _refusal(values)
        if reason is None and not values["output"]:
            reason = "output must name a bag directory"
        if reason is not None:
            raise BagError(reason)
        return cls(**{**{name: values[name] for name in RECORDER_SPECS},
                      "topics": tuple(values["topics"])})  # fmt: skip


Take = Callable[[], "tuple[bytes, dict[str, Any]] | None"]
"""Takes one queued message (serialized bytes, message info) of a subscription, or None."""


def queued_taker(subscription: Subscription) -> Take:
    """A :data:`Take` for ``subscription`` (created with ``raw=True``) through rclpy's
    semi-internal ``handle.take_message``; AttributeError when rclpy has no such call.
    (A changed signature shows as TypeError when it is called.)"""
    handle = subscription.handle
    take_message = handle.take_message
    msg_type = subscription.msg_type

    def take() -> tuple[bytes, dict[str, Any]] | None:
        with handle:
            taken: tuple[bytes, dict[str, Any]] | None = take_message(msg_type, True)
            return taken

    return take


class TopicRecorder:
    """One recorded topic: hands its messages to the writer unless the writer is
    ``max_backlog`` messages behind; then the message is dropped and counted."""

    def __init__(self, writer: BagWriter, handle: int, max_backlog: int) -> None:
        self._writer = writer
        self._handle = handle
        self._max_backlog = max_backlog
        self.received = 0
        self.dropped = 0
        self.take: Take | None = None

    def __call__(self, data: bytes, info: dict[str, Any]) -> None:
        """Record one message (the subscription callback of the public path)."""
        self.received += 1
        if self._writer.backlog >= self._max_backlog:
            self.dropped += 1
            return
        self._writer.write(
            self._handle,
            info.get("received_timestamp") or time.time_ns(),
            info.get("source_timestamp") or 0,
            data,
            info.get("publication_sequence_number") or 0,
        )

    def drain(self) -> None:
        """Record every message queued now (at most one queue depth)."""
        assert self.take is not None
        for _ in range(SUBSCRIPTION_DEPTH):
            taken = self.take()
            if taken is None:
                return
            self(*taken)


class Recorder(Node):
    """Records the configured topics into one bag until it is closed."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(RECORDER_NODE_NAME, **kwargs)
        self._logger = self.get_logger()  # type: ignore[no-untyped-call]
        specs = dict(RECORDER_SPECS)
        specs["output"] = dataclasses.replace(specs["output"], default=default_output())
        self._parameter_gate = ParameterGate(self, specs, _refusal, self._accept, self._refuse)
        settings = RecorderSettings.from_values(self._parameter_gate.values)
        self._max_backlog = settings.max_backlog
        self._wanted = list(dict.fromkeys(self.resolve_topic_name(t) for t in settings.topics))
        compression, chunk_size = settings.compression, settings.chunk_size
        chunk_interval = settings.chunk_interval
        # the subscriptions' node: never spun when its queues are drained on the timer
        self._receiver = Node(
            f"_{self.get_name()}_receiver", context=self.context,
            namespace=self.get_namespace(), start_parameter_services=False,
        )
        self.drains_queues = settings.drain_queues and self._probe_take()
        self._writer = BagWriter(Path(settings.output), compression, chunk_size, chunk_interval)
        self._recorded: dict[str, tuple[Subscription, TopicRecorder]] = {}
        self._rejected: set[str] = set()
        self._last_backlog_warning = 0.0
        self._reported_drops = 0
        self._discovery = self.create_timer(DISCOVERY_PERIOD, self._discover)
        self.create_timer(HEALTH_PERIOD, self._check_health)
        if self.drains_queues:
            self.create_timer(DRAIN_PERIOD, self._drain)
        self._logger.info(
            f"recording to {self._writer.path} (compression {compression}, chunks of "
            f"{chunk_size} bytes or {chunk_interval:g} s, at most {self._max_backlog} "
            f"messages behind); topics: {', '.join(self._wanted)}"
        )
        self._discover()

    @property
    def receiver_node(self) -> Node:
        """The node of the subscriptions: add it to the executor unless the recorder
        drains the queues itself (:attr:`drains_queues`)."""
        return self._receiver

    @property
    def wanted_topics(self) -> list[str]:
        """The fully qualified names of the topics to record."""
        return list(self._wanted)

    @property
    def topic_counts(self) -> dict[str, tuple[int, int]]:
        """Per recorded topic: (messages received, messages dropped)."""
        return {t: (r.received, r.dropped) for t, (_, r) in self._recorded.items()}

    def _accept(self, values: Mapping[str, ParameterValue], changed: list[Parameter]) -> None:
        """Nothing to do: every parameter is read-only."""

    def _refuse(self, reason: str) -> None:
        self._logger.warning(f"parameter change refused: {reason}")

    def _probe_take(self) -> bool:
        """Whether rclpy's take_message works as :func:`queued_taker` expects."""
        probe = self._receiver.create_subscription(
            String, "~/_take_probe", lambda message: None, 1, raw=True
        )
        try:
            queued_taker(probe)()
        except (AttributeError, TypeError) as error:
            self._logger.warning(
                f"rclpy's Subscription.handle.take_message is not usable ({error!r}): "
                "one executor callback per message instead (public API, slower)"
            )
            return False
        finally:
            self._receiver.destroy_subscription(probe)
        return True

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
        recorder = TopicRecorder(self._writer, handle, self._max_backlog)
        # rclpy passes the message info as well to a callback that takes two arguments
        subscription = self._receiver.create_subscription(
            msg_type, topic, recorder, qos, raw=True  # type: ignore[arg-type]
        )
        if self.drains_queues:
            recorder.take = queued_taker(subscription)
        self._recorded[topic] = (subscription, recorder)
        if len({(q.reliability, q.durability) for q in offers}) > 1:
            self._logger.warning(
                f"publishers of {topic} offer different QoS; subscribed "
                f"{qos.reliability.name.lower()}/{qos.durability.name.lower()} to reach all"
            )
        self._logger.info(
            f"recording {topic} [{type_names[0]}] from {len(publishers)} publisher(s), "
            f"{qos.reliability.name.lower()}/{qos.durability.name.lower()}"
        )

    def _drain(self) -> None:
        for _, recorder in self._recorded.values():
            recorder.drain()

    @property
    def dropped(self) -> int:
        """Messages dropped so far because the writer was ``max_backlog`` behind."""
        return sum(recorder.dropped for _, recorder in self._recorded.values())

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
        dropped = self.dropped
        if dropped > self._reported_drops:
            self._logger.warning(
                f"dropped {dropped - self._reported_drops} messages in the last "
                f"{HEALTH_PERIOD:g} s ({dropped} in all): the bag writer is at its limit of "
                f"{self._max_backlog} messages behind"
            )
            self._reported_drops = dropped

    def close(self) -> BagSummary:
        """Stop subscribing, write everything handed over, and close the bag (with the
        dropped counts in metadata.yaml ``custom_data``)."""
        if self.drains_queues:
            try:
                self._drain()  # what arrived since the last tick
            except RuntimeError:  # (RCLError) rclpy refuses to take after the shutdown
                if self.context.ok():
                    raise
        for subscription, _ in self._recorded.values():
            self._receiver.destroy_subscription(subscription)
        custom_data = {DROPPED_KEY: str(self.dropped)}
        custom_data.update(
            {f"{DROPPED_KEY}.{topic}": str(r.dropped) for topic, (_, r) in self._recorded.items()}
        )
        return self._writer.close(custom_data)

    def destroy_node(self) -> None:
        """Destroy the subscriptions' node too."""
        self._receiver.destroy_node()
        super().destroy_node()  # type: ignore[no-untyped-call]

    def closing_report(self, summary: BagSummary) -> str:
        """What :meth:`close` did, in one line."""
        unseen = [t for t in self._wanted if t not in self._recorded]
        dropped = {t: r.dropped for t, (_, r) in self._recorded.items() if r.dropped}
        return (
            f"closed {summary.path}: {summary.message_count} messages in "
            f"{summary.duration_ns / 1e9:.3f} s on {len(summary.topics)} topics"
            + (
                f"; DROPPED {sum(dropped.values())} (writer {self._max_backlog} behind): "
                + ", ".join(f"{t} {n}" for t, n in dropped.items())
                if dropped
                else "; nothing dropped"
            )
            + (f"; never published: {', '.join(unseen)}" if unseen else "")
        )


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder``: record until SIGINT or SIGTERM, then close the bag.

    The recorder handles the two signals itself instead of rclpy, so that the ROS context
    stays valid until the bag is closed and the nodes are destroyed: with rclpy's handler the
    context was already shut down while the node still logged through it, and rcl's /rosout
    handler complained ("publisher's context is invalid").
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    logger = rclpy.logging.get_logger(RECORDER_NODE_NAME)
    try:
        try:
            recorder = Recorder()
        except (
            BagError, OSError, ParameterException, NameValidationException,
            InvalidParameterValueException, InvalidParameterTypeException,
        ) as error:
            logger.error(f"cannot start: {error}")
            return 2
        except KeyboardInterrupt:  # SIGINT while starting: nothing was recorded yet
            return 130
        executor = SingleThreadedExecutor()
        executor.add_node(recorder)
        if not recorder.drains_queues:
            executor.add_node(recorder.receiver_node)
        stop_requested: list[int] = []

        def request_stop(signum: int, _frame: object) -> None:
            stop_requested.append(signum)
            # a second signal while the bag closes must not cut it short
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)

        signal.signal(signal.SIGINT, request_stop)
        signal.signal(signal.SIGTERM, request_stop)
        status = 0
        try:
            spin_until_shutdown(executor, recorder, done=lambda: bool(stop_requested))
        except RecorderError as error:
            logger.error(str(error))
            status = 1
        except Exception as error:  # keep what was recorded: close the bag below
            logger.error(f"recorder failed: {error!r}")
            status = 1
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            summary = recorder.close()
        except BagError as error:
            summary = None
            logger.error(str(error))
            status = 1
        report = recorder.closing_report(summary) if summary is not None else ""
        executor.shutdown(timeout_sec=1.0)
        recorder.destroy_node()
        if report:
            print(f"[INFO] [{RECORDER_NODE_NAME}]: {report}", file=sys.stderr, flush=True)
        return status
    finally:
        try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
