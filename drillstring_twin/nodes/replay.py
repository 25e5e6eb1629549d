"""``drillstring-twin bag replay``: drive a fresh simulator with a bag's commands; compare.

A :class:`~drillstring_twin.nodes.simulator.SimulatorNode` runs in this process at
real-time factor 0 and is stepped explicitly (``step_once``), so the replay is
deterministic. The plan (:func:`drillstring_twin.bags.replay.read_replay_plan`) says
which recorded command goes before which step; the commands go to the simulator over its
own subscriptions, and the replayed ``joint_states`` are compared with the recorded ones
at the same simulated time.

The parameters come from the plan (pipe count, publish rate, the commands in force at the
first recorded state) and the simulator's defaults; the initial state is whichever of
rest, rotating and sticking reproduces the first recorded state best. The replay runs in
a private namespace without ``/clock``, so a twin running on the same ROS domain neither
disturbs it nor sees it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drillstring_twin.bags import BagError
from drillstring_twin.bags.replay import Command, ReplayPlan, read_replay_plan
from drillstring_twin.model import ParameterError

from . import interface

INITIAL_STATES = ("rest", "rotating", "sticking")
DELIVERY_TIMEOUT_S = 5.0
"""Longest wait for a message between two nodes of this process (not a rate: the replay
waits for each message it needs, so a loaded machine makes it slower, never different)."""


@dataclass
class ReplayResult:
    """How far the replayed joint states are from the recorded ones."""

    bag: str
    engine: str
    samples_compared: int
    steps: int
    publish_rate_hz: float
    initial_state: str
    initial_surface_torque_nm: float
    initial_wob_n: float
    commands_fed: int
    commands_before_first_state: int
    commands_after_last_state: int
    commands_rejected: int  # refused by the simulator's validation, as they were when recorded
    command_mismatch_steps: int  # steps where replay and recording applied different commands
    max_speed_error: float  # rad/s, over all joints and samples
    rms_speed_error: float
    max_angle_error: float  # rad
    max_speed_error_by_joint: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def describe(self) -> str:
        """The text ``bag replay`` prints."""
        lines = [
            f"replay of {self.bag} through {self.engine}",
            f"  {self.steps} steps at {self.publish_rate_hz:g} Hz (simulated), "
            f"{self.samples_compared} recorded states compared",
            f"  initial state {self.initial_state!r}, commands at start "
            f"{self.initial_surface_torque_nm:g} N m, {self.initial_wob_n:g} N",
            f"  commands fed: {self.commands_fed} (before the first recorded state: "
            f"{self.commands_before_first_state}, after the last: "
            f"{self.commands_after_last_state}; rejected as invalid: {self.commands_rejected})",
            f"  steps where the applied command differs from the recording: "
            f"{self.command_mismatch_steps}",
            f"  joint speed difference: max {self.max_speed_error:.6g} rad/s, "
            f"RMS {self.rms_speed_error:.6g} rad/s",
            f"  joint angle difference: max {self.max_angle_error:.6g} rad",
            "  max speed difference by joint: "
            + ", ".join(f"{k} {v:.3g}" for k, v in self.max_speed_error_by_joint.items()),
        ]
        lines += [f"  note: {note}" for note in self.notes]
        return "\n".join(lines)


class _Harness:
    """A fresh simulator node plus a helper node that commands it and listens to it."""

    def __init__(self, context: Any, namespace: str, parameters: dict[str, Any]) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from .simulator import SimulatorNode
        from .simulator_settings import PARAMETER_SPECS, SimulatorSettings

        private = [
            "--ros-args", "-r", f"__ns:={namespace}",
            "-r", f"{interface.CLOCK_TOPIC}:={namespace}/clock",
            "-r", f"{interface.DIAGNOSTICS_TOPIC}:={namespace}/diagnostics",
        ]  # fmt: skip
        # the simulator's own validation tells which commands it will queue and which refuse
        self._settings = SimulatorSettings.from_values(
            {**{name: spec.default for name, spec in PARAMETER_SPECS.items()}, **parameters}
        )
        self.rejected = 0
        self.simulator = SimulatorNode(
            context=context,
            cli_args=private,
            parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()],
        )
        self.helper = Node("drillstring_replay", context=context, cli_args=private)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.simulator)
        self.executor.add_node(self.helper)
        self._float64 = Float64
        self.publishers = {
            "surface_torque": self.helper.create_publisher(
                Float64, interface.SURFACE_TORQUE_TOPIC, interface.COMMAND_QOS
            ),
            "wob": self.helper.create_publisher(
                Float64, interface.WOB_TOPIC, interface.COMMAND_QOS
            ),
        }
        self.states: dict[int, tuple[Any, Any, Any]] = {}
        self.wobs: dict[int, float] = {}

        def on_joints(message: Any) -> None:
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            self.states[stamp] = (message.position, message.velocity, message.effort)

        def on_wrench(message: Any) -> None:
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            self.wobs[stamp] = message.wrench.force.z

        self.helper.create_subscription(
            JointState, interface.JOINT_STATES_TOPIC, on_joints, interface.STATE_QOS
        )
        self.helper.create_subscription(
            WrenchStamped, interface.BIT_TORQUE_TOPIC, on_wrench, interface.STATE_QOS
        )
        self._wait(
            lambda: all(p.get_subscription_count() > 0 for p in self.publishers.values())
            and self.helper.count_publishers(f"{namespace}/{interface.JOINT_STATES_TOPIC}") > 0
            and self.helper.count_publishers(f"{namespace}/{interface.BIT_TORQUE_TOPIC}") > 0,
            "the replay nodes did not discover each other",
        )

    def _wait(self, done: Callable[[], bool], failure: str) -> None:
        deadline = time.monotonic() + DELIVERY_TIMEOUT_S
        while not done():
            if time.monotonic() > deadline:
                raise BagError(f"replay: {failure} within {DELIVERY_TIMEOUT_S} s")
            self.executor.spin_once(timeout_sec=0.01)

    def command(self, commands: list[Command]) -> None:
        """Send ``commands`` in order; wait until the simulator has queued the valid ones."""
        valid = [self._settings.command_refusal(kind, value) is None for kind, value in commands]
        self.rejected += valid.count(False)
        target = self.simulator.queued_commands + valid.count(True)
        for kind, value in commands:
            self.publishers[kind].publish(self._float64(data=value))
        self._wait(
            lambda: self.simulator.queued_commands >= target,
            "the simulator did not receive the commands",
        )

    def step(self, stamp_ns: int, keep: bool) -> None:
        """One simulator step; with ``keep``, wait for its joint_states and bit_torque."""
        if not self.simulator.step_once():
            raise BagError(f"replay: the model refused the step to t = {stamp_ns / 1e9:.3f} s")
        if keep:
            self._wait(
                lambda: stamp_ns in self.states and stamp_ns in self.wobs,
                f"the replayed state at t = {stamp_ns / 1e9:.3f} s did not arrive",
            )
        else:
            self.executor.spin_once(timeout_sec=0.0)
            self.states.clear()
            self.wobs.clear()

    def destroy(self) -> None:
        self.executor.shutdown()
        self.simulator.destroy_node()
        self.helper.destroy_node()


def _parameters(plan: ReplayPlan, initial_state: str) -> dict[str, Any]:
    rate = plan.publish_rate_hz
    return {
        "n_pipes": plan.n_pipes,
        "publish_rate_hz": rate,
        "real_time_factor": 0.0,
        "publish_clock": False,
        "initial_state": initial_state,
        "initial_surface_torque_nm": plan.initial_torque,
        "initial_wob_n": plan.initial_wob,
        "regime_update_hz": min(10.0, rate),
    }


def _start(context: Any, namespace: str, plan: ReplayPlan) -> tuple[_Harness, str, list[str]]:
    """The harness whose initial state best reproduces the first recorded state."""
    from rclpy.exceptions import ParameterException

    first = int(plan.steps[0])
    best: tuple[float, _Harness, str] | None = None
    notes = []
    for candidate in INITIAL_STATES:
        try:
            harness = _Harness(context, f"{namespace}_{candidate}", _parameters(plan, candidate))
        except (ParameterError, ParameterException) as error:
            notes.append(f"initial state {candidate!r} is not possible here: {error}")
            continue
        for step in range(1, first + 1):
            harness.step(step * plan.period_ns, keep=step == first)
        velocity = np.asarray(harness.states[first * plan.period_ns][1])
        difference = float(np.max(np.abs(velocity - plan.joints.velocity[0])))
        if best is None or difference < best[0]:
            if best is not None:
                best[1].destroy()
            best = (difference, harness, candidate)
        else:
            harness.destroy()
    if best is None:
        raise BagError("replay: the simulator accepts none of the initial states")
    return best[1], best[2], notes


def _run(harness: _Harness, plan: ReplayPlan) -> tuple[np.ndarray, np.ndarray, int]:
    """Step from the first recorded state to the last; the replayed samples and mismatches."""
    joints = plan.joints
    recorded = {int(step): i for i, step in enumerate(plan.steps)}
    velocity = np.full_like(joints.velocity, np.nan)
    position = np.full_like(joints.position, np.nan)
    mismatches = 0

    def take(step: int, index: int) -> None:
        nonlocal mismatches
        stamp = step * plan.period_ns
        replay_position, replay_velocity, replay_effort = harness.states.pop(stamp)
        replay_wob = harness.wobs.pop(stamp)
        position[index] = replay_position
        velocity[index] = replay_velocity
        recorded_wob = plan.recorded_wob[index]
        if replay_effort[0] != joints.effort[index, 0] or (
            not np.isnan(recorded_wob) and replay_wob != recorded_wob
        ):
            mismatches += 1

    take(int(plan.steps[0]), 0)
    for step in range(int(plan.steps[0]) + 1, int(plan.steps[-1]) + 1):
        if step in plan.commands:
            harness.command(plan.commands[step])
        index = recorded.get(step)
        harness.step(step * plan.period_ns, keep=index is not None)
        if index is not None:
            take(step, index)
    return velocity, position, mismatches


def replay_bag(path: Path, namespace: str | None = None) -> ReplayResult:
    """Replay the commands of bag ``path`` through a fresh simulator; compare the states."""
    plan = read_replay_plan(path, namespace)
    joints = plan.joints

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.utilities import try_shutdown

    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        harness, initial_state, notes = _start(context, f"/drillstring_replay_{os.getpid()}", plan)
        try:
            replayed_velocity, replayed_position, mismatches = _run(harness, plan)
            rejected = harness.rejected
        finally:
            harness.destroy()
    finally:
        try_shutdown(context=context)
    speed_error = np.abs(replayed_velocity - joints.velocity)
    return ReplayResult(
        bag=str(path),
        engine="the simulator node (in this process, real-time factor 0, stepped explicitly)",
        samples_compared=int(joints.velocity.shape[0]),
        steps=int(plan.steps[-1]),
        publish_rate_hz=plan.publish_rate_hz,
        initial_state=initial_state,
        initial_surface_torque_nm=plan.initial_torque,
        initial_wob_n=plan.initial_wob,
        commands_fed=sum(len(c) for c in plan.commands.values()),
        commands_before_first_state=plan.before_first,
        commands_after_last_state=plan.after_last,
        commands_rejected=rejected,
        command_mismatch_steps=mismatches,
        max_speed_error=float(speed_error.max()),
        rms_speed_error=float(np.sqrt(np.mean(speed_error**2))),
        max_angle_error=float(np.max(np.abs(replayed_position - joints.position))),
        max_speed_error_by_joint={
            name: float(speed_error[:, i].max()) for i, name in enumerate(joints.names)
        },
        notes=plan.notes + notes,
    )
