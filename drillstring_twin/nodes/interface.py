"""The ROS interface of the twin: topic names and the QoS chosen for each of them.

Names are relative, so a namespace (``-r __ns:=/rig1``) or a remapping moves them; only
``/clock`` and ``/diagnostics`` are absolute, as ROS tools expect them there.
"""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

SURFACE_TORQUE_TOPIC = "cmd/surface_torque"
WOB_TOPIC = "cmd/wob"
JOINT_STATES_TOPIC = "joint_states"
BIT_TORQUE_TOPIC = "bit_torque"
REGIME_TOPIC = "regime"
DIAGNOSTICS_TOPIC = "/diagnostics"
CLOCK_TOPIC = "/clock"

SIMULATOR_NODE_NAME = "drillstring_simulator"
SCENARIO_NODE_NAME = "drillstring_scenario"
ADVISOR_NODE_NAME = "multistability_advisor"

ADVISORY_TOPIC = "advisory"
RECOMMENDED_SURFACE_TORQUE_TOPIC = "advisor/recommended_surface_torque"
RECOMMENDED_WOB_TOPIC = "advisor/recommended_wob"

COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Commands: reliable, so that no setpoint is lost; deep enough for bursts."""

STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""State streams (joint_states, bit_torque): reliable with depth 100 (up to kHz rates).
A reliable publisher also serves best-effort (sensor-data) subscribers."""

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Latched state (regime): a late joiner receives the current value."""

DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""/diagnostics as diagnostic_updater publishes it."""

CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""/clock: reliable, which also serves the best-effort subscription of rclpy's TimeSource."""
