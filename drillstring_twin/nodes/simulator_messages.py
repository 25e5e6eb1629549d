"""The simulator's state messages (/clock, joint_states, bit_torque) in SI, reused between steps.

Effort in ``joint_states`` (N m): ``rotary_table`` the applied surface torque (in speed
mode the top drive's motor torque); ``pipe_i`` and ``collar`` the torque transmitted by
the link below the disk (stiffness times twist plus damping times speed difference);
``bit`` the torque on bit (friction in slip, eq. (4); reaction in stick, eq. (8)).
Stamps are simulated time, the same as ``/clock``.
"""

from __future__ import annotations

import array

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from drillstring_twin.model import disk_names

from .simulator_core import Simulation


def stamp(nanoseconds: int) -> TimeMsg:
    """A ROS time from nanoseconds."""
    return TimeMsg(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


class StateMessages:
    """The three state messages, filled in place from a :class:`Simulation` (no allocation
    of messages per step)."""

    def __init__(self, n_pipes: int) -> None:
        self.joints = JointState(name=disk_names(n_pipes))
        self.wrench = WrenchStamped()
        self.wrench.header.frame_id = "bit"
        self.clock = Clock()

    def fill(self, simulation: Simulation) -> None:
        """Fill every message with the simulation's current state, stamped with its clock."""
        scale = simulation.settings.scale
        system = simulation.system
        state = simulation.state
        if len(self.joints.name) != system.n_disks:
            self.joints.name = disk_names(simulation.settings.model.n_pipes)
        sec, nanosec = divmod(simulation.clock_ns, 1_000_000_000)
        self.clock.clock.sec, self.clock.clock.nanosec = sec, nanosec
        bit_torque = scale.torque_to_si(
            system.bit_torque(state.y, state.mode, simulation.point.eps)
        )
        effort = np.empty(system.n_disks)
        effort[0] = simulation.drive_torque_nm
        effort[1:-1] = system.link_torques(state.y)[1:] * scale.torque_unit
        effort[-1] = bit_torque
        joints = self.joints
        joints.header.stamp.sec, joints.header.stamp.nanosec = sec, nanosec
        joints.position = array.array("d", system.angles(state.y).tobytes())
        joints.velocity = array.array("d", (system.speeds(state.y) * scale.speed_unit).tobytes())
        joints.effort = array.array("d", effort.tobytes())
        wrench = self.wrench
        wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, nanosec
        wrench.wrench.force.z = simulation.wob_n
        wrench.wrench.torque.z = bit_torque
