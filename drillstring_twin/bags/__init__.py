"""Bags of the twin's runs: rosbag2 directories with MCAP storage and Jazzy metadata.

Writing (:class:`BagWriter`, used by the ``recorder`` node), repairing a bag whose
recorder was killed, reading it back (info, plot, replay) and the ``drillstring-twin bag``
subcommands (:func:`register_cli`). Nothing here imports ROS except the replay through the
simulator node.
"""

from .cli import register_cli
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
    "register_cli",
    "repair_bag",
]
