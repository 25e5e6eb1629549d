"""Bags of the twin's runs: rosbag2 directories with MCAP storage and Jazzy metadata.

Writing (:class:`BagWriter`, used by the ``recorder`` node), repairing a bag whose
recorder was killed and reading it back (info, plot, the replay plan). Storage only:
nothing here imports rclpy, a ROS message package or :mod:`drillstring_twin.nodes`
(test/test_bags.py checks). The ``drillstring-twin bag`` subcommands are in
:mod:`drillstring_twin.bag_cli`; the replay through a simulator node is in
:mod:`drillstring_twin.nodes.replay`.
"""

from .metadata import BagError, QosProfile, TopicInfo, qos_profile, read_metadata
from .process import RecorderProcess
from .repair import RepairReport, repair_bag
from .writer import (
    COMPRESSIONS,
    DEFAULT_CHUNK_INTERVAL,
    DEFAULT_CHUNK_SIZE,
    BagSummary,
    BagWriter,
)

__all__ = [
    "COMPRESSIONS",
    "DEFAULT_CHUNK_INTERVAL",
    "DEFAULT_CHUNK_SIZE",
    "BagError",
    "BagSummary",
    "BagWriter",
    "QosProfile",
    "RecorderProcess",
    "RepairReport",
    "TopicInfo",
    "qos_profile",
    "read_metadata",
    "repair_bag",
]
