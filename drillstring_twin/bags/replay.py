"""The bag side of ``drillstring-twin bag replay``: a recorded run reduced to a replay plan.

No ROS here: :func:`read_replay_plan` reads the recorded states and commands and works out
at which simulator step each command took effect; :mod:`drillstring_twin.nodes.replay`
drives a fresh simulator node with the plan and compares.

The step of a command is the step of the first ``joint_states`` message the recorder
received after it, corrected when the applied values the simulator published
(the table effort of ``joint_states``, the WOB of ``bit_torque``) show it took effect some
steps off. What the bag does not hold is left to the simulator's defaults, except: the
number of pipes (the joint names), the publish rate (the stamps) and the commands in force
at the first recorded state (its table effort and the WOB of ``bit_torque``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drillstring_twin.model import ParameterError
from drillstring_twin.model.pipes import pipe_count

from .metadata import BagError
from .reading import (
    SURFACE_SPEED_COMMAND,
    SURFACE_TORQUE_COMMAND,
    WOB_COMMAND,
    FloatArray,
    IntArray,
    JointSeries,
    ScalarSeries,
    WrenchSeries,
    open_bag,
    read_bit_torque,
    read_joint_states,
    read_scalar,
)

Command = tuple[str, float]
"""``("surface_torque", N m)`` or ``("wob", N)``."""


@dataclass
class ReplayPlan:
    """The recorded run reduced to what the replay needs."""

    joints: JointSeries  # the recorded states the replay is compared with
    n_pipes: int
    steps: IntArray  # simulator step index of each recorded state
    period_ns: int
    initial_torque: float
    initial_wob: float
    recorded_wob: FloatArray  # WOB applied at each recorded state (nan if unknown)
    commands: dict[int, list[Command]]  # step -> commands to queue before it
    before_first: int
    after_last: int
    notes: list[str]

    @property
    def publish_rate_hz(self) -> float:
        return 1e9 / self.period_ns


def _pairs(series: ScalarSeries) -> tuple[list[int], list[float]]:
    return series.log_ns.tolist(), series.value.tolist()


def _effect_indices(applied: FloatArray, guesses: list[int], values: list[float]) -> list[int]:
    """The recorded sample at which each command of one kind took effect.

    ``guesses`` (in the order the recorder logged the commands) are the first samples the
    recorder received after each command. On a loaded machine the simulator may apply a
    command several steps before or after that guess, because the command and the states
    reach the recorder by different topics. Only command k can change the applied value
    (the table effort, the WOB of bit_torque) between the effect of command k - 1 and the
    guess of command k + 1, so its effect is the change of the applied value to its value
    nearest the guess in that range. A command that changes nothing visible (same value,
    or rejected) keeps its guess.
    """
    effects: list[int] = []
    for k, (guess, value) in enumerate(zip(guesses, values, strict=True)):
        low = effects[-1] + 1 if effects else 1
        high = min(guesses[k + 1] if k + 1 < len(guesses) else applied.size, applied.size)
        changes = [
            index
            for index in range(low, high)
            if applied[index] == value and applied[index - 1] != value
        ]
        if changes:
            effects.append(min(changes, key=lambda index: (abs(index - guess), index)))
        else:
            effects.append(max(guess, effects[-1] if effects else 0))
    return effects


def _stamps_ns(stamp_s: FloatArray) -> IntArray:
    return np.rint(stamp_s * 1e9).astype(np.int64)


def plan_replay(
    joints: JointSeries, wrench: WrenchSeries, torque: ScalarSeries, wob: ScalarSeries
) -> ReplayPlan:
    """The plan of a recorded run; BagError if the recording cannot be replayed."""
    try:
        n_pipes = pipe_count(joints.names)
    except ParameterError as error:
        raise BagError(f"joint_states: {error}") from error
    if not (np.all(np.isfinite(joints.stamp_s)) and np.all(np.isfinite(wrench.stamp_s))):
        raise BagError("joint_states or bit_torque has a stamp that is not a finite time")
    notes = []
    by_stamp = dict(zip(_stamps_ns(wrench.stamp_s).tolist(), wrench.force_z, strict=True))
    known = [int(s) in by_stamp for s in _stamps_ns(joints.stamp_s)]
    if not any(known):
        raise BagError("no bit_torque message has the stamp of a joint_states message")
    first = known.index(True)
    if first:
        joints = joints.tail(first)
        notes.append(
            f"the first {first} joint_states have no bit_torque with their stamp (the recorder "
            "subscribed to bit_torque later); the replay starts after them"
        )
    stamps_ns = _stamps_ns(joints.stamp_s)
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
    effects: list[tuple[int, int, str, float]] = []
    for kind in ("surface_torque", "wob"):
        mine = [(log_ns, value) for log_ns, _, k, value in merged if k == kind]
        guesses = [int(np.searchsorted(joints.log_ns, t, side="right")) for t, _ in mine]
        values = [value for _, value in mine]
        for (log_ns, value), index in zip(
            mine, _effect_indices(applied[kind], guesses, values), strict=True
        ):
            effects.append((index, log_ns, kind, value))
    commands: dict[int, list[Command]] = {}
    before_first = after_last = 0
    for index, _, kind, value in sorted(effects):
        if index == 0:
            before_first += 1  # its effect is part of the state the replay starts from
        elif index == joints.log_ns.size:
            after_last += 1
        else:
            commands.setdefault(int(steps[index]), []).append((kind, value))
    return ReplayPlan(
        joints=joints,
        n_pipes=n_pipes,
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


def read_replay_plan(path: Path, namespace: str | None = None) -> ReplayPlan:
    """Read bag ``path`` and plan its replay (BagError if it cannot be read or replayed)."""
    with open_bag(path) as reader:
        speed = read_scalar(reader, path, SURFACE_SPEED_COMMAND, namespace)
        if speed.value.size:
            raise BagError(
                f"{path}: the bag holds {speed.value.size} {SURFACE_SPEED_COMMAND} commands: "
                "it records a speed-driven run, and the replay drives a torque-driven "
                "simulator only (not supported yet)"
            )
        joints = read_joint_states(reader, path, namespace)
        wrench = read_bit_torque(reader, path, namespace)
        torque = read_scalar(reader, path, SURFACE_TORQUE_COMMAND, namespace)
        wob = read_scalar(reader, path, WOB_COMMAND, namespace)
    return plan_replay(joints, wrench, torque, wob)
