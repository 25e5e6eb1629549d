"""``drillstring-twin bag replay``: drive a fresh simulator with a bag's commands; compare.

A :class:`~drillstring_twin.nodes.simulator.SimulatorNode` runs in this process at
real-time factor 0 and is stepped explicitly (``step_once``), so the replay is
deterministic. The recorded commands (``cmd/surface_torque``, ``cmd/wob``) go to it over
its own subscriptions, each before the step in which the recorded simulator applied it:
the step of the first ``joint_states`` message the recorder received after the command,
corrected by a step when the applied values the simulator published (the table effort of
``joint_states``, the WOB of ``bit_torque``) show it took effect one step off. The
replayed ``joint_states`` are compared with the recorded ones at the same simulated time.

What the bag does not hold is taken from the simulator's defaults, except: the number of
pipes (the joint names), the publish rate (the stamps), the commands in force at the first
recorded state (its table effort and the WOB of ``bit_torque``) and the initial state
(whichever of rest, rotating and sticking reproduces the first recorded state best).
The replay runs in a private namespace without ``/clock``, so a twin running on the same
ROS domain neither disturbs it nor sees it.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .metadata import BagError
from .reading import (
    SURFACE_TORQUE_COMMAND,
    WOB_COMMAND,
    JointSeries,
    ScalarSeries,
    WrenchSeries,
    open_bag,
    read_bit_torque,
    read_joint_states,
    read_scalar,
)

INITIAL_STATES = ("rest", "rotating", "sticking")
DELIVERY_TIMEOUT_S = 5.0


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


@dataclass
class _Plan:
    """The recorded run reduced to what the replay needs."""

    joints: JointSeries
    steps: np.ndarray  # simulator step index of each recorded state
    period_ns: int
    initial_torque: float
    initial_wob: float
    recorded_wob: np.ndarray  # WOB applied at each recorded state (nan if unknown)
    commands: dict[int, list[tuple[str, float]]]  # step -> commands to queue before it
    before_first: int
    after_last: int
    notes: list[str]


def _pairs(series: ScalarSeries) -> tuple[list[int], list[float]]:
    return series.log_ns.tolist(), series.value.tolist()


def _effect_index(applied: np.ndarray, value: float, guess: int) -> int:
    """The recorded sample at which a command took effect.

    ``guess`` is the first sample the recorder received after the command. The simulator
    may have applied it one step later (it arrived while that step ran) or, with delivery
    jitter, one earlier; the applied values it published (the table effort, the WOB of
    bit_torque) show which: the sample where the applied value changes to ``value``. A
    command that changes nothing visible (same value, or rejected) keeps the guess.
    """
    for index in range(max(guess - 1, 1), min(guess + 3, applied.size)):
        if applied[index] == value and applied[index - 1] != value:
            return index
    return guess


def _plan(
    joints: JointSeries, wrench: WrenchSeries, torque: ScalarSeries, wob: ScalarSeries
) -> _Plan:
    notes = []
    wrench_stamps = np.rint(wrench.stamp_s * 1e9).astype(np.int64).tolist()
    by_stamp = dict(zip(wrench_stamps, wrench.force_z, strict=True))
    known = [int(s) in by_stamp for s in np.rint(joints.stamp_s * 1e9).astype(np.int64)]
    if not any(known):
        raise BagError("no bit_torque message has the stamp of a joint_states message")
    first = known.index(True)
    if first:
        joints = joints.tail(first)
        notes.append(
            f"the first {first} joint_states have no bit_torque with their stamp (the recorder "
            "subscribed to bit_torque later); the replay starts after them"
        )
    stamps_ns = np.rint(joints.stamp_s * 1e9).astype(np.int64)
    if stamps_ns.size < 2 or np.any(np.diff(stamps_ns) <= 0):
        raise BagError(
            "joint_states stamps do not increase (was the simulator reset or run with "
            "another clock?); the replay needs one continuous run"
        )
    period_ns = int(np.median(np.diff(stamps_ns)))
    steps = np.rint(stamps_ns / period_ns).astype(np.int64)
    if steps[0] < 1:
        raise BagError("the first joint_states stamp is not after the simulator's start")
    if not np.allclose(steps * period_ns, stamps_ns, atol=period_ns * 1e-3):
        notes.append("the stamps are not on one publish grid (did the publish rate change?)")
    if steps[0] > 1:
        notes.append(
            f"the bag starts at simulated t = {stamps_ns[0] / 1e9:.3f} s, after the simulator's "
            "start; the commands before it are taken as those in force at the first state"
        )
    recorded_wob = np.array([by_stamp.get(int(s), np.nan) for s in stamps_ns])
    merged = sorted(
        [(int(t), 0, "surface_torque", float(v)) for t, v in zip(*_pairs(torque), strict=True)]
        + [(int(t), 1, "wob", float(v)) for t, v in zip(*_pairs(wob), strict=True)]
    )
    applied = {"surface_torque": joints.effort[:, 0], "wob": recorded_wob}
    commands: dict[int, list[tuple[str, float]]] = {}
    before_first = after_last = 0
    for log_ns, _, kind, value in merged:
        guess = int(np.searchsorted(joints.log_ns, log_ns, side="right"))
        index = _effect_index(applied[kind], value, guess)
        if index == 0:
            before_first += 1  # its effect is part of the state the replay starts from
        elif index == joints.log_ns.size:
            after_last += 1
        else:
            commands.setdefault(int(steps[index]), []).append((kind, value))
    return _Plan(
        joints=joints,
        steps=steps,
        period_ns=period_ns,
        initial_torque=float(joints.effort[0, 0]),
        initial_wob=float(recorded_wob[0]),
        recorded_wob=recorded_wob,
        commands=commands,
        before_first=before_first,
        after_last=after_last,
        notes=notes,
    )


class _Harness:
    """A fresh simulator node plus a helper node that commands it and listens to it."""

    def __init__(self, context: Any, namespace: str, parameters: dict[str, Any]) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from drillstring_twin.nodes import interface
        from drillstring_twin.nodes.simulator import SimulatorNode
        from drillstring_twin.nodes.simulator_settings import PARAMETER_SPECS, SimulatorSettings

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

    def _wait(self, done: Any, failure: str) -> None:
        import time

        deadline = time.monotonic() + DELIVERY_TIMEOUT_S
        while not done():
            if time.monotonic() > deadline:
                raise BagError(f"replay: {failure} within {DELIVERY_TIMEOUT_S} s")
            self.executor.spin_once(timeout_sec=0.01)

    def command(self, commands: list[tuple[str, float]]) -> None:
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


def _parameters(plan: _Plan, initial_state: str) -> dict[str, Any]:
    rate = 1e9 / plan.period_ns
    return {
        "n_pipes": len(plan.joints.names) - 3,
        "publish_rate_hz": rate,
        "real_time_factor": 0.0,
        "publish_clock": False,
        "initial_state": initial_state,
        "initial_surface_torque_nm": plan.initial_torque,
        "initial_wob_n": plan.initial_wob,
        "regime_update_hz": min(10.0, rate),
    }


def _start(context: Any, namespace: str, plan: _Plan) -> tuple[_Harness, str, list[str]]:
    """The harness whose initial state best reproduces the first recorded state."""
    from rclpy.exceptions import ParameterException

    from drillstring_twin.model import ParameterError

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


def replay_bag(path: Path, namespace: str | None = None) -> ReplayResult:
    """Replay the commands of bag ``path`` through a fresh simulator; compare the states."""
    with open_bag(path) as reader:
        joints = read_joint_states(reader, path, namespace)
        wrench = read_bit_torque(reader, path, namespace)
        torque = read_scalar(reader, path, SURFACE_TORQUE_COMMAND, namespace)
        wob = read_scalar(reader, path, WOB_COMMAND, namespace)
    plan = _plan(joints, wrench, torque, wob)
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
        publish_rate_hz=1e9 / plan.period_ns,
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


def _run(harness: _Harness, plan: _Plan) -> tuple[np.ndarray, np.ndarray, int]:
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
