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
SURFACE_SPEED_TOPIC = "cmd/surface_speed"
"""The top drive's speed setpoint (std_msgs/Float64, rad/s, REP 103); speed mode only."""
WOB_TOPIC = "cmd/wob"
JOINT_STATES_TOPIC = "joint_states"
BIT_TORQUE_TOPIC = "bit_torque"
REGIME_TOPIC = "regime"
DIAGNOSTICS_TOPIC = "/diagnostics"
CLOCK_TOPIC = "/clock"

SIMULATOR_NODE_NAME = "drillstring_simulator"
SCENARIO_NODE_NAME = "drillstring_scenario"
ADVISOR_NODE_NAME = "multistability_advisor"

MODEL_STATUS_NAME = "model parameters"
"""The simulator's /diagnostics status ``<node name>: model parameters`` holds every model
and SI-scale parameter in force (key: parameter name, value: Python ``repr``)."""

TOP_DRIVE_STATUS_NAME = "top drive"
"""The simulator's /diagnostics status ``<node name>: top drive``: drive mode, controller,
setpoint, motor torque, saturation and the gains in force (speed mode)."""

ADVISORY_TOPIC = "advisory"
RECOMMENDED_SURFACE_TORQUE_TOPIC = "advisor/recommended_surface_torque"
RECOMMENDED_WOB_TOPIC = "advisor/recommended_wob"
RECOMMENDED_SURFACE_SPEED_TOPIC = "advisor/recommended_surface_speed"
"""The advisor's recommended setpoint for a speed-driven twin (std_msgs/Float64, rad/s)."""
PREDICTION_TOPIC = "advisor/prediction"
"""The advisor's look-ahead prediction (diagnostic_msgs/DiagnosticArray, one status)."""
ESCAPE_SERVICE = "advisor/escape"
"""The advisor's escape maneuver (std_srvs/Trigger): carry it out, then restore the commands."""

def _reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """A reliable keep-last profile of ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=durability,
    )


COMMAND_QOS = _reliable(100)
"""Commands: reliable, so that no setpoint is lost; deep enough for bursts."""

STATE_QOS = _reliable(100)
"""State streams (joint_states, bit_torque): reliable with depth 100 (up to kHz rates).
A reliable publisher also serves best-effort (sensor-data) subscribers."""

LATCHED_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
"""Latched state (regime): a late joiner receives the current value."""

DIAGNOSTICS_QOS = _reliable(10)
"""/diagnostics as diagnostic_updater publishes it."""

CLOCK_QOS = _reliable(10)
"""/clock: reliable, which also serves the best-effort subscription of rclpy's TimeSource."""
